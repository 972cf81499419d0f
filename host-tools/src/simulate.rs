//! The paper's C-UTM scenario ("Simulation results", Table 1), driven entirely through the
//! link: UAS submit requests, fly one segment per step along their allocated paths and report
//! progress; the clock ticks from the host. Every decision is the ground station's.
//!
//! Per step `k`: (1) every flight allocated before `k` advances one segment (unless the delay
//! model holds it back) and reports its progress, or its arrival at the goal; (2) `Tick(k)`
//! runs Algorithm 1 (release at `k mod N_T == 0` and at each T_check, then the waiting
//! requests); (3) the requests submitted at `k` go out, in UAS order.

use std::collections::BTreeMap;

use anyhow::{bail, Context};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use skyroad_shared::protocol::{Area, Command, Endpoint, Refusal, Reply, WireEvent};
use skyroad_shared::GraphView;

use crate::link::{Client, Transport};

/// One request of the scenario.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct RequestSpec {
    /// The UAS.
    pub uas: u32,
    /// Step of submission.
    pub t_request: u32,
    /// Start segment.
    pub start: u32,
    /// Goal segment.
    pub goal: u32,
}

/// Scenario settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ScenarioConfig {
    /// UAS (one request each) when requests are drawn at random.
    pub uas: u32,
    /// Steps simulated.
    pub steps: u32,
    /// N_T of the ground station (checked against its hello).
    pub clear_every: u32,
    /// Seed of the random requests and of the delay model.
    pub seed: u64,
    /// Probability per step that a flying UAS is held back (0: always on time).
    pub late_rate: f64,
    /// Byte fault rate of the simulated link (recorded; applied by the link).
    pub fault_rate: f64,
    /// Anomalies: airspace closed for a while.
    #[serde(default)]
    pub closures: Vec<Closure>,
    /// The order the ground station serves waiting requests in (the simulated one; a real
    /// device's is built in). Absent in logs written before it was recorded: overtaking.
    #[serde(default, skip_serializing_if = "QueueOrder::is_overtaking")]
    pub queue: QueueOrder,
    /// How the UAS fly: the paper's one segment a step, or at a speed (the ground station
    /// must run the same; absent: the paper's).
    #[serde(default, skip_serializing_if = "MotionMode::is_paper")]
    pub motion: MotionMode,
    /// Physical motion: each UAS flies at the ground station's maximum speed times
    /// `1 - speed_jitter * u`, u uniform in [0, 1) (0: all at the maximum).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub speed_jitter: f64,
}

fn is_zero(x: &f64) -> bool {
    *x == 0.0
}

/// How the UAS of a scenario fly ([`skyroad_firmware::motion::Motion`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum MotionMode {
    /// One segment a step, progress in segments (the paper's).
    #[default]
    Paper,
    /// At a speed in metres per second, progress in metres; conformance watched.
    Physical,
}

impl MotionMode {
    fn is_paper(&self) -> bool {
        *self == Self::Paper
    }

    /// The supervisor's motion.
    pub fn motion(self) -> skyroad_firmware::motion::Motion {
        use skyroad_firmware::motion::Motion;
        match self {
            Self::Paper => Motion::Paper,
            Self::Physical => Motion::Physical,
        }
    }
}

/// The order waiting requests are served in ([`skyroad_firmware::supervisor::QueuePolicy`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum QueueOrder {
    /// A request is served as soon as it has a path, past earlier ones still waiting.
    #[default]
    Overtaking,
    /// "Strictly based on the time of submission": none is served while an earlier one waits.
    Strict,
}

impl QueueOrder {
    fn is_overtaking(&self) -> bool {
        *self == Self::Overtaking
    }

    /// The supervisor's policy.
    pub fn policy(self) -> skyroad_firmware::supervisor::QueuePolicy {
        use skyroad_firmware::supervisor::QueuePolicy;
        match self {
            Self::Overtaking => QueuePolicy::Overtaking,
            Self::Strict => QueuePolicy::Strict,
        }
    }
}

/// An anomaly: the segments whose centres lie in a box are closed at step `from` and
/// reopened at step `until`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Closure {
    /// Step of closing.
    pub from: u32,
    /// Step of reopening.
    pub until: u32,
    /// Lower corner, metres.
    pub min: [f32; 3],
    /// Upper corner, metres.
    pub max: [f32; 3],
}

impl Closure {
    /// Whether a segment's centre lies in the box (bounds inclusive, as on the device).
    pub fn contains(&self, g: &GraphView<'_>, s: u32) -> bool {
        skyroad_firmware::supervisor::in_box(g, self.min, self.max)(&s)
    }
}

impl std::str::FromStr for Closure {
    type Err = String;

    /// `FROM:UNTIL:x0,y0,z0,x1,y1,z1`.
    fn from_str(s: &str) -> Result<Self, String> {
        let bad = || format!("{s:?}: expected FROM:UNTIL:x0,y0,z0,x1,y1,z1");
        let mut parts = s.split(':');
        let (Some(a), Some(b), Some(c), None) =
            (parts.next(), parts.next(), parts.next(), parts.next())
        else {
            return Err(bad());
        };
        let from: u32 = a.trim().parse().map_err(|_| bad())?;
        let until: u32 = b.trim().parse().map_err(|_| bad())?;
        let v: Vec<f32> = c
            .split(',')
            .map(|x| x.trim().parse::<f32>())
            .collect::<Result<_, _>>()
            .map_err(|_| bad())?;
        if v.len() != 6 || v.iter().any(|x| !x.is_finite()) {
            return Err(bad());
        }
        if until <= from {
            return Err(format!("{s:?}: UNTIL must come after FROM"));
        }
        for (axis, (lo, hi)) in ["x", "y", "z"].iter().zip(v.iter().zip(&v[3..])) {
            if lo > hi {
                return Err(format!(
                    "{s:?}: the box is inverted: {axis}0 = {lo} is above {axis}1 = {hi} \
                     (give the lower corner first)"
                ));
            }
        }
        Ok(Self {
            from,
            until,
            min: [v[0], v[1], v[2]],
            max: [v[3], v[4], v[5]],
        })
    }
}

/// Most UAS in one scenario (`--uas`): their requests and flight log are held in memory.
pub const MAX_UAS: u32 = 1_000_000;
/// Most steps in one scenario (`--steps`): the log keeps a figure per step.
pub const MAX_STEPS: u32 = 10_000_000;

impl ScenarioConfig {
    /// The settings of a simulated ground station that runs this scenario: its N_T, queue
    /// order and motion, the rest the defaults.
    pub fn ground_station(&self) -> skyroad_firmware::Config {
        skyroad_firmware::Config {
            n_t: self.clear_every,
            queue: self.queue.policy(),
            motion: self.motion.motion(),
            ..skyroad_firmware::Config::DEFAULT
        }
    }

    /// Checks the sizes a user can type before anything is allocated for them.
    pub fn check(&self) -> anyhow::Result<()> {
        if self.uas > MAX_UAS {
            bail!("--uas: {} UAS, at most {MAX_UAS} in one scenario", self.uas);
        }
        if self.steps == 0 || self.steps > MAX_STEPS {
            bail!("--steps: {} steps, expected 1..={MAX_STEPS}", self.steps);
        }
        if self.clear_every == 0 {
            bail!("--clear-every must be at least 1");
        }
        if !(0.0..1.0).contains(&self.speed_jitter) {
            bail!("--speed-jitter: {}, expected 0 <= J < 1", self.speed_jitter);
        }
        Ok(())
    }
}

impl Default for ScenarioConfig {
    fn default() -> Self {
        Self {
            uas: 20,
            steps: 500,
            clear_every: 50,
            seed: 1,
            late_rate: 0.0,
            fault_rate: 0.0,
            closures: Vec::new(),
            queue: QueueOrder::Overtaking,
            motion: MotionMode::Paper,
            speed_jitter: 0.0,
        }
    }
}

/// Random requests: start and goal drawn from the largest strongly connected component (so a
/// path exists in the empty airspace), submission steps uniform over the whole run (as the
/// paper's fall anywhere in its 500 steps), and the UAS numbered in the order of their requests
/// (UAS 1 asks first, as in the paper's Table 1; ties in one step keep the draw's order).
pub fn random_requests(
    g: &GraphView<'_>,
    cfg: &ScenarioConfig,
) -> anyhow::Result<Vec<RequestSpec>> {
    cfg.check()?;
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let main: Vec<u32> = (0..g.segment_count())
        .filter(|&s| g.component(s) == Some(0))
        .collect();
    if main.len() < 2 {
        bail!(
            "the graph's largest strongly connected component has {} segment(s) of {}: there is no start and goal to draw (build the graph of a city with room to fly)",
            main.len(),
            g.segment_count()
        );
    }
    let last = cfg.steps.max(1);
    let mut reqs: Vec<RequestSpec> = (0..cfg.uas)
        .map(|uas| {
            let start = main[rng.random_range(0..main.len())];
            let mut goal = start;
            while goal == start && main.len() > 1 {
                goal = main[rng.random_range(0..main.len())];
            }
            RequestSpec {
                uas: uas + 1,
                t_request: rng.random_range(0..last),
                start,
                goal,
            }
        })
        .collect();
    reqs.sort_by_key(|r| (r.t_request, r.uas));
    for (i, r) in reqs.iter_mut().enumerate() {
        r.uas = i as u32 + 1;
    }
    Ok(reqs)
}

/// Reads requests from CSV: a header `uas,t_request,start,goal`, then one request per line.
pub fn read_requests(path: &std::path::Path) -> anyhow::Result<Vec<RequestSpec>> {
    let text = crate::input::read_to_string(path, crate::input::limits::REQUESTS, "requests file")?;
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    match lines.next() {
        Some((_, h))
            if h.split(',')
                .map(str::trim)
                .eq(["uas", "t_request", "start", "goal"]) => {}
        _ => bail!(
            "{}:1: expected the header `uas,t_request,start,goal`",
            path.display()
        ),
    }
    let mut out = Vec::new();
    for (i, line) in lines {
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        if f.len() != 4 {
            bail!(
                "{}:{}: expected 4 fields, got {}",
                path.display(),
                i + 1,
                f.len()
            );
        }
        let num = |k: usize, name: &str| {
            f[k].parse::<u32>().with_context(|| {
                format!(
                    "{}:{}: {name}: expected a non-negative integer, got {:?}",
                    path.display(),
                    i + 1,
                    f[k]
                )
            })
        };
        out.push(RequestSpec {
            uas: num(0, "uas")?,
            t_request: num(1, "t_request")?,
            start: num(2, "start")?,
            goal: num(3, "goal")?,
        });
    }
    if out.len() > MAX_UAS as usize {
        bail!(
            "{}: {} requests, at most {MAX_UAS} in one scenario",
            path.display(),
            out.len()
        );
    }
    let mut seen = std::collections::BTreeSet::new();
    for r in &out {
        if !seen.insert(r.uas) {
            bail!("{}: UAS {} appears twice", path.display(), r.uas);
        }
    }
    out.sort_by_key(|r| (r.t_request, r.uas));
    Ok(out)
}

/// How a flight ended (or where it stands when the run stops).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// Not yet submitted.
    Pending,
    /// Waiting for a path.
    Waiting,
    /// Flying.
    Flying,
    /// Reached its goal.
    Arrived,
    /// Refused.
    Rejected,
}

/// One flight in the log.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FlightLog {
    /// The UAS.
    pub uas: u32,
    /// Step of submission.
    pub t_request: u32,
    /// Start segment.
    pub start: u32,
    /// Goal segment.
    pub goal: u32,
    /// Outcome.
    pub status: Status,
    /// Why it was refused.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
    /// Step of allocation.
    pub t_alloc: Option<u32>,
    /// Allocated path.
    pub path: Vec<u16>,
    /// Rule 1.
    pub t_max: Option<u32>,
    /// Eq. 3.
    pub t_check: Option<u32>,
    /// Step of arrival.
    pub t_arrive: Option<u32>,
    /// The step at which each path segment was completed (for pictures of the run).
    #[serde(default)]
    pub moves: Vec<u32>,
    /// Physical motion: the speed it asked for, cm/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub speed_cm_s: Option<u32>,
    /// Physical motion: each progress report, `[step, metres along the path]` (none on the
    /// steps it was held back, nor on arrival): what the device judged conformance from.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub reported: Vec<(u32, f32)>,
}

/// Kind of a logged event.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EventKind {
    /// A path was reserved.
    Allocate,
    /// Travelled segments left W-bar.
    Release,
    /// A request was refused.
    Reject,
    /// A flight passed its T_check.
    Overdue,
    /// Airspace closed.
    Close,
    /// Airspace reopened.
    Reopen,
    /// A flight fell more than the tolerance behind its plan (physical motion).
    Nonconforming,
    /// A flight fell more than the second limit behind (physical motion).
    Contingent,
    /// A Nonconforming flight caught up (physical motion).
    Conforming,
}

/// One logged event.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EventLog {
    /// Step.
    pub k: u32,
    /// Kind.
    pub kind: EventKind,
    /// The UAS concerned.
    pub uas: Option<u32>,
    /// Segments concerned (the path on allocate; the segments released on release).
    pub segments: Vec<u16>,
}

/// The whole run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SimLog {
    /// CRC of the graph the run used (its `graph.bin` header), so a log is never drawn or
    /// replayed on another graph. Absent in logs written before it was recorded.
    #[serde(default)]
    pub graph_crc: Option<u32>,
    /// Settings.
    pub config: ScenarioConfig,
    /// Flights, by UAS.
    pub flights: Vec<FlightLog>,
    /// Events, in order.
    pub events: Vec<EventLog>,
    /// Reserved segments (W-bar) after each step.
    pub reserved: Vec<u32>,
    /// Physical motion: the ground station's step, milliseconds (absent in the paper's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dt_ms: Option<u32>,
}

impl SimLog {
    /// Flights served (allocated at some point).
    pub fn served(&self) -> usize {
        self.flights.iter().filter(|f| f.t_alloc.is_some()).count()
    }

    /// Flights refused.
    pub fn rejected(&self) -> usize {
        self.flights
            .iter()
            .filter(|f| f.status == Status::Rejected)
            .count()
    }

    /// Mean wait (allocation step minus request step) over served flights.
    pub fn mean_wait(&self) -> f64 {
        mean(&self.waits())
    }

    /// Per served flight, its wait: allocation step minus request step.
    pub(crate) fn waits(&self) -> Vec<u32> {
        self.flights
            .iter()
            .filter_map(|f| f.t_alloc.map(|a| a - f.t_request))
            .collect()
    }

    /// The paper's Table 1 (UAS, T_request, T_max, T_check) with wait and outcome, and totals.
    pub fn table(&self) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        let _ = writeln!(
            s,
            "{:>6} {:>9} {:>6} {:>7} {:>5}  outcome",
            "UAS", "T_request", "T_max", "T_check", "wait"
        );
        let mut rows: Vec<&FlightLog> = self.flights.iter().collect();
        rows.sort_by_key(|f| (f.t_request, f.uas));
        let opt = |v: Option<u32>| v.map_or("-".to_string(), |v| v.to_string());
        for f in rows {
            let outcome = match (f.status, &f.reason) {
                (Status::Rejected, Some(r)) => format!("rejected: {r}"),
                (st, _) => format!("{st:?}").to_lowercase(),
            };
            let _ = writeln!(
                s,
                "{:>6} {:>9} {:>6} {:>7} {:>5}  {}",
                f.uas,
                f.t_request,
                opt(f.t_max),
                opt(f.t_check),
                opt(f.t_alloc.map(|a| a - f.t_request)),
                outcome
            );
        }
        let r = &self.reserved;
        let (max, held) = (r.iter().copied().max().unwrap_or(0), mean(r));
        let waits = self.waits();
        let air: Vec<u32> = self
            .flights
            .iter()
            .filter_map(|f| Some(f.t_arrive? - f.t_alloc?))
            .collect();
        let planned: Vec<u32> = self
            .flights
            .iter()
            .filter(|f| f.t_arrive.is_some())
            .filter_map(|f| f.t_max)
            .collect();
        let _ = writeln!(
            s,
            "served {} of {}, rejected {}, mean wait {:.2} steps (p95 {}); reserved segments: mean {:.1}, max {} ({} segment-steps in all); arrived {}: in the air mean {:.1} steps, p95 {} (their T_max mean {:.1})",
            self.served(),
            self.flights.len(),
            self.rejected(),
            self.mean_wait(),
            p95(&waits),
            held,
            max,
            r.iter().map(|&v| u64::from(v)).sum::<u64>(),
            air.len(),
            mean(&air),
            p95(&air),
            mean(&planned),
        );
        if let Some(dt_ms) = self.dt_ms {
            let _ = writeln!(s, "{}", self.conformance_line(dt_ms));
        }
        s
    }

    /// Physical motion: each arrived flight's time in the air over its straight-line time (the
    /// distance between its start and goal centres at its speed): mean and p95, or `None`
    /// without physical flights.
    pub fn air_over_straight(&self, g: &GraphView<'_>) -> Option<(f64, f64)> {
        let dt_s = f64::from(self.dt_ms?) / 1000.0;
        let mut ratios: Vec<f64> = self
            .flights
            .iter()
            .filter_map(|f| {
                let (a, t, v) = (f.t_alloc?, f.t_arrive?, f64::from(f.speed_cm_s?) / 100.0);
                let (p, q) = (g.center(f.start)?, g.center(f.goal)?);
                let d = f64::from(skyroad_firmware::astar::straight(p, q));
                (d > 0.0 && v > 0.0).then(|| f64::from(t - a) * dt_s / (d / v))
            })
            .collect();
        if ratios.is_empty() {
            return None;
        }
        ratios.sort_by(f64::total_cmp);
        let mean = ratios.iter().sum::<f64>() / ratios.len() as f64;
        Some((mean, p95_of_sorted(&ratios)?))
    }

    /// Physical motion: how many flights stayed conforming, the excursions (a flight falling
    /// Nonconforming) and contingencies, and the excursions per flight hour (time in the air
    /// of every allocated flight, to its arrival or the end of the run).
    pub fn conformance_line(&self, dt_ms: u32) -> String {
        let mut excursions = 0usize;
        let mut contingent = 0usize;
        let mut judged = std::collections::BTreeSet::new();
        for e in &self.events {
            match (e.kind, e.uas) {
                (EventKind::Nonconforming, Some(u)) => {
                    excursions += 1;
                    judged.insert(u);
                }
                (EventKind::Contingent, Some(u)) => {
                    contingent += 1;
                    judged.insert(u);
                }
                _ => {}
            }
        }
        let served = self.served();
        let steps: u64 = self
            .flights
            .iter()
            .filter_map(|f| {
                let a = f.t_alloc?;
                Some(u64::from(
                    f.t_arrive.unwrap_or(self.config.steps).saturating_sub(a),
                ))
            })
            .sum();
        let hours = steps as f64 * f64::from(dt_ms) / 1000.0 / 3600.0;
        format!(
            "conformance: {} of {served} flights conforming throughout ({:.1}%); {excursions} excursions, {contingent} contingent; {:.2} excursions per flight hour ({hours:.2} h in the air)",
            served - judged.len().min(served),
            100.0 * (served - judged.len().min(served)) as f64 / served.max(1) as f64,
            excursions as f64 / hours.max(1e-9),
        )
    }
}

/// The 95th percentile of `v` (nearest rank; 0 when empty).
pub(crate) fn p95(v: &[u32]) -> u32 {
    let mut v = v.to_vec();
    v.sort_unstable();
    p95_of_sorted(&v).unwrap_or(0)
}

/// The 95th percentile of sorted `v` (nearest rank; `None` when empty).
fn p95_of_sorted<T: Copy>(v: &[T]) -> Option<T> {
    percentile_of_sorted(v, 95)
}

/// The `pct`-th percentile of sorted `v` (nearest rank; `None` when empty).
pub(crate) fn percentile_of_sorted<T: Copy>(v: &[T], pct: usize) -> Option<T> {
    let rank = (v.len() * pct).div_ceil(100).max(1);
    v.get(rank - 1).copied()
}

/// The mean of `v` (0 when empty).
pub(crate) fn mean(v: &[u32]) -> f64 {
    v.iter().map(|&x| f64::from(x)).sum::<f64>() / v.len().max(1) as f64
}

struct Flying {
    path: Vec<u16>,
    t_alloc: u32,
    completed: u16,
    released: u16,
    arrived: bool,
    /// Physical motion: metres flown, speed (m/s), the path's length.
    metres: f32,
    speed_m_s: f32,
    length_m: f32,
}

/// Runs the scenario over `client` (a session must not be open yet: this sends hello and
/// checks the ground station runs `g` with N_T = `cfg.clear_every`).
pub fn run<T: Transport>(
    client: &mut Client<T>,
    g: &GraphView<'_>,
    cfg: &ScenarioConfig,
    requests: &[RequestSpec],
) -> anyhow::Result<SimLog> {
    cfg.check()?;
    let hello = client.hello().context("hello")?;
    if hello.graph_crc != g.header().crc || hello.city_hash != g.header().city_hash {
        bail!(
            "the ground station runs another graph (crc {:#010x}, this file {:#010x}): flash the graph given here or pass the one on the device",
            hello.graph_crc,
            g.header().crc
        );
    }
    if hello.n_t != cfg.clear_every {
        bail!(
            "the ground station releases every {} steps, --clear-every asks for {}",
            hello.n_t,
            cfg.clear_every
        );
    }
    let physical = cfg.motion == MotionMode::Physical;
    if hello.time.reservation != skyroad_shared::protocol::WireReservation::WholePath {
        bail!(
            "the ground station reserves in time ({:?}); this scenario runs the paper's whole-path lock (`bench policy` runs both)",
            hello.time.reservation
        );
    }
    let device_physical = hello.time.motion == skyroad_shared::protocol::WireMotion::Physical;
    if physical != device_physical {
        bail!(
            "the ground station runs {} motion, --motion asks for {:?}",
            if device_physical {
                "physical"
            } else {
                "the paper's"
            },
            cfg.motion
        );
    }
    let dt_s = hello.time.dt_ms as f32 / 1000.0;
    // Speeds are drawn from their own stream, so the paper's motion keeps its draws.
    let mut speed_rng = ChaCha8Rng::seed_from_u64(cfg.seed ^ 0x5eed_0000);
    let mut speeds: BTreeMap<u32, u32> = BTreeMap::new();
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed ^ 0xde1a_7000);
    let mut flights: BTreeMap<u32, FlightLog> = requests
        .iter()
        .map(|r| {
            (
                r.uas,
                FlightLog {
                    uas: r.uas,
                    t_request: r.t_request,
                    start: r.start,
                    goal: r.goal,
                    status: Status::Pending,
                    reason: None,
                    t_alloc: None,
                    path: Vec::new(),
                    t_max: None,
                    t_check: None,
                    t_arrive: None,
                    moves: Vec::new(),
                    speed_cm_s: None,
                    reported: Vec::new(),
                },
            )
        })
        .collect();
    let mut flying: BTreeMap<u32, Flying> = BTreeMap::new();
    let mut events = Vec::new();
    let mut reserved_log = Vec::with_capacity(cfg.steps as usize);
    let mut reserved: u32 = 0;
    // Closures covering each segment, as the device counts them.
    let mut closures: BTreeMap<u16, u32> = BTreeMap::new();
    let mut next = 0usize;
    for k in 0..cfg.steps {
        // (1) Movement and progress.
        for (&uas, f) in flying.iter_mut() {
            if f.arrived || f.t_alloc >= k {
                continue;
            }
            if cfg.late_rate > 0.0 && rng.random::<f64>() < cfg.late_rate {
                continue;
            }
            let len = f.path.len() as u16;
            let before = f.completed;
            if physical {
                f.metres = (f.metres + f.speed_m_s * dt_s).min(f.length_m);
                f.completed = if f.metres >= f.length_m {
                    len
                } else {
                    skyroad_firmware::motion::completed_at(g, &f.path, f.metres)
                };
            } else {
                f.completed = (f.completed + 1).min(len);
            }
            let log = flights.get_mut(&uas).context("flight log")?;
            for _ in before..f.completed {
                log.moves.push(k);
            }
            let cmd = if f.completed == len {
                f.arrived = true;
                let fl = flights.get_mut(&uas).context("flight log")?;
                fl.status = Status::Arrived;
                fl.t_arrive = Some(k);
                Command::Arrived { uas }
            } else if physical {
                log.reported.push((k, f.metres));
                Command::ProgressM {
                    uas,
                    metres: f.metres,
                }
            } else {
                Command::Progress {
                    uas,
                    completed: f.completed,
                }
            };
            match client.call(cmd)?.reply {
                Reply::Ack => {}
                other => bail!("step {k}: UAS {uas}: progress refused: {other:?}"),
            }
        }
        // (2) The clock.
        let answer = client.call(Command::Tick { k })?;
        if let Reply::Refused(r) = answer.reply {
            bail!("step {k}: tick refused: {r}");
        }
        for e in answer.events {
            match e {
                WireEvent::Released { uas, from, count } => {
                    let f = flying
                        .get_mut(&uas)
                        .context("release of an unknown flight")?;
                    let segs = f
                        .path
                        .get(usize::from(from)..usize::from(from) + usize::from(count))
                        .context("release beyond the path")?
                        .to_vec();
                    f.released = from + count;
                    reserved -= u32::from(count);
                    events.push(EventLog {
                        k,
                        kind: EventKind::Release,
                        uas: Some(uas),
                        segments: segs,
                    });
                }
                WireEvent::Overdue { uas, .. } => events.push(EventLog {
                    k,
                    kind: EventKind::Overdue,
                    uas: Some(uas),
                    segments: Vec::new(),
                }),
                WireEvent::Allocated {
                    uas,
                    t_alloc,
                    t_max,
                    t_check,
                } => {
                    let path = match client.call(Command::GetFlight { uas })?.reply {
                        Reply::Flight(info) => info.path.to_vec(),
                        other => bail!("step {k}: flight {uas}: {other:?}"),
                    };
                    allocate(
                        &mut flights,
                        &mut flying,
                        &mut events,
                        &mut reserved,
                        uas,
                        (
                            path.clone(),
                            (t_alloc, t_max, t_check),
                            motion_of(g, &path, physical, &speeds, uas),
                        ),
                    )?;
                }
                WireEvent::Rejected { uas, reason } => {
                    let fl = flights.get_mut(&uas).context("unknown UAS")?;
                    fl.status = Status::Rejected;
                    fl.reason = Some(reason.to_string());
                    events.push(EventLog {
                        k,
                        kind: EventKind::Reject,
                        uas: Some(uas),
                        segments: Vec::new(),
                    });
                }
                WireEvent::PathBlocked { .. } => {}
                WireEvent::Retimed { .. } | WireEvent::Conflict { .. } => {
                    bail!("step {k}: a re-timing event from a whole-path ground station: {e:?}")
                }
                WireEvent::Nonconforming { uas, .. }
                | WireEvent::Contingent { uas, .. }
                | WireEvent::Conforming { uas } => events.push(EventLog {
                    k,
                    kind: match e {
                        WireEvent::Nonconforming { .. } => EventKind::Nonconforming,
                        WireEvent::Contingent { .. } => EventKind::Contingent,
                        _ => EventKind::Conforming,
                    },
                    uas: Some(uas),
                    segments: Vec::new(),
                }),
            }
        }
        // A flight leaves once arrived and fully released.
        flying.retain(|_, f| !(f.arrived && usize::from(f.released) == f.path.len()));
        // Anomalies, after the clock: closed from `from`, reopened at `until`. Closures nest
        // on the device (a segment opens when the last closure covering it ends); the log
        // records the segments whose state changed, counted here the same way and checked
        // against the device's own count.
        for c in &cfg.closures {
            let (cmd, kind) = if c.from == k {
                (
                    Command::Close(Area::Box {
                        min: c.min,
                        max: c.max,
                    }),
                    EventKind::Close,
                )
            } else if c.until == k {
                (
                    Command::Reopen(Area::Box {
                        min: c.min,
                        max: c.max,
                    }),
                    EventKind::Reopen,
                )
            } else {
                continue;
            };
            let changed = match client.call(cmd)?.reply {
                Reply::Area { changed } => changed,
                other => bail!("step {k}: closing airspace: {other:?}"),
            };
            let mut segments = Vec::new();
            for s in (0..g.segment_count()).filter(|&s| c.contains(g, s)) {
                let n = closures.entry(s as u16).or_insert(0u32);
                let was = *n > 0;
                *n = if kind == EventKind::Close {
                    *n + 1
                } else {
                    n.saturating_sub(1)
                };
                if was != (*n > 0) {
                    segments.push(s as u16);
                }
            }
            if segments.len() != changed as usize {
                bail!(
                    "step {k}: the ground station changed {changed} segments, this host counts {}: \
                     is it running another graph or an older firmware?",
                    segments.len()
                );
            }
            events.push(EventLog {
                k,
                kind,
                uas: None,
                segments,
            });
        }
        // (3) New requests.
        while let Some(r) = requests.get(next).filter(|r| r.t_request == k) {
            next += 1;
            let cmd = Command::Submit {
                uas: r.uas,
                start: Endpoint::Segment(r.start),
                goal: Endpoint::Segment(r.goal),
                submitted: k,
                speed_cm_s: if physical {
                    let max = f64::from(hello.time.max_speed_cm_s);
                    let v = (max * (1.0 - cfg.speed_jitter * speed_rng.random::<f64>())) as u32;
                    let v = v.clamp(1, hello.time.max_speed_cm_s);
                    speeds.insert(r.uas, v);
                    flights.get_mut(&r.uas).context("unknown UAS")?.speed_cm_s = Some(v);
                    v
                } else {
                    0
                },
                fixed_wing: false,
            };
            let answer = client.call(cmd)?;
            match answer.reply {
                Reply::Allocated {
                    path,
                    t_max,
                    t_check,
                    ..
                } => allocate(
                    &mut flights,
                    &mut flying,
                    &mut events,
                    &mut reserved,
                    r.uas,
                    (
                        path.to_vec(),
                        (k, t_max, t_check),
                        motion_of(g, &path, physical, &speeds, r.uas),
                    ),
                )?,
                Reply::Queued => {
                    flights.get_mut(&r.uas).context("unknown UAS")?.status = Status::Waiting;
                }
                Reply::Rejected(reason) => {
                    let fl = flights.get_mut(&r.uas).context("unknown UAS")?;
                    fl.status = Status::Rejected;
                    fl.reason = Some(reason.to_string());
                    events.push(EventLog {
                        k,
                        kind: EventKind::Reject,
                        uas: Some(r.uas),
                        segments: Vec::new(),
                    });
                }
                Reply::Refused(Refusal::TimeWentBackwards { now }) => {
                    bail!("step {k}: the ground station is already at step {now}: reset it")
                }
                other => bail!("step {k}: UAS {}: unexpected reply {other:?}", r.uas),
            }
        }
        while requests.get(next).is_some_and(|r| r.t_request < k) {
            next += 1;
        }
        reserved_log.push(reserved);
    }
    // The log is only the device's decisions if no event was lost on the way.
    if let Reply::Status(st) = client.call(Command::Status)?.reply {
        if st.lost_events > 0 {
            bail!(
                "the ground station lost {} events (its event queue overflowed): the log is incomplete",
                st.lost_events
            );
        }
    }
    Ok(SimLog {
        graph_crc: Some(g.header().crc),
        config: cfg.clone(),
        flights: flights.into_values().collect(),
        events,
        reserved: reserved_log,
        dt_ms: physical.then_some(hello.time.dt_ms),
    })
}

fn allocate(
    flights: &mut BTreeMap<u32, FlightLog>,
    flying: &mut BTreeMap<u32, Flying>,
    events: &mut Vec<EventLog>,
    reserved: &mut u32,
    uas: u32,
    (path, (t_alloc, t_max, t_check), (speed_m_s, length_m)): Granted,
) -> anyhow::Result<()> {
    let fl = flights
        .get_mut(&uas)
        .context("allocation for an unknown UAS")?;
    fl.status = Status::Flying;
    fl.t_alloc = Some(t_alloc);
    fl.t_max = Some(t_max);
    fl.t_check = Some(t_check);
    fl.path = path.clone();
    *reserved += path.len() as u32;
    events.push(EventLog {
        k: t_alloc,
        kind: EventKind::Allocate,
        uas: Some(uas),
        segments: path.clone(),
    });
    flying.insert(
        uas,
        Flying {
            path,
            t_alloc,
            completed: 0,
            released: 0,
            arrived: false,
            metres: 0.0,
            speed_m_s,
            length_m,
        },
    );
    Ok(())
}

/// What a flight was given: its path, (t_alloc, T_max, T_check), and in physical motion its
/// (speed m/s, path length m).
type Granted = (Vec<u16>, (u32, u32, u32), (f32, f32));

/// Physical motion: the speed (m/s) of `uas` and the length of `path`; (0, 0) in the paper's.
fn motion_of(
    g: &GraphView<'_>,
    path: &[u16],
    physical: bool,
    speeds: &BTreeMap<u32, u32>,
    uas: u32,
) -> (f32, f32) {
    if !physical {
        return (0.0, 0.0);
    }
    let v = speeds.get(&uas).copied().unwrap_or(0) as f32 / 100.0;
    (v, skyroad_firmware::motion::length_m(g, path))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn p95_is_the_nearest_rank() {
        assert_eq!(p95(&[]), 0);
        assert_eq!(p95(&[7]), 7);
        // 20 values 1..=20: rank ceil(0.95 * 20) = 19.
        let v: Vec<u32> = (1..=20).rev().collect();
        assert_eq!(p95(&v), 19);
        // 100 values: rank 95.
        let v: Vec<u32> = (1..=100).collect();
        assert_eq!(p95(&v), 95);
    }
}
