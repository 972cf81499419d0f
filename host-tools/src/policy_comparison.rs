//! The paper's whole-path lock against reservations in time, on the same demand (the
//! `bench policy` comparison), and flying the windows a station gives.
//!
//! Both run the same Poisson arrivals (random start and goal in the largest component), every
//! UAS at the same speed with 1 s steps, the reference firmware's 64 flights at once and waits
//! of up to 50 steps, each through the in-process link to the firmware's supervisor:
//! - `WholePath`: Algorithm 1 as `simulate --motion physical` runs it: a path is held from
//!   allocation until the release after the flight passed each segment.
//! - `TimeWindows`: the supervisor's [`Reservation::TimeWindows`]: each request planned by
//!   SIPP ([`skyroad_firmware::sipp`]) around the windows already held, each segment held only
//!   while the flight is in it, with the headway; a take-off up to 50 steps late is the wait.
//!   The UAS fly the windows they are given ([`fly_in_time`], which runs over any link: the
//!   QEMU test drives the firmware with it), late ones re-timed by the ground station.
//!
//! Every `TimeWindows` run is replayed from what crossed the wire ([`TimedRun::replay`]): two
//! flights' windows of one segment at least the headway apart, and every UAS, at every step,
//! inside its window of the segment it is in; or the run fails. Reserved segment-seconds count
//! the windows themselves (where the flight is); the whole-path figure counts every segment
//! held at every step.

use std::collections::BTreeMap;
use std::time::Instant;

use anyhow::{bail, Context};
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};
use skyroad_firmware::astar::metric;
use skyroad_firmware::Reservation;
use skyroad_shared::protocol::{Command, Endpoint, Reply, WireEvent, WireReservation, WireWindow};
use skyroad_shared::GraphView;

use crate::link::{Client, SimLink, Transport};
use crate::simulate::{
    mean, p95, percentile_of_sorted, MotionMode, RequestSpec, ScenarioConfig, Status,
};

/// How many flights each policy may have at once.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Slots {
    /// The reference firmware's 64 under both: what a ground station built today serves.
    #[default]
    Reference,
    /// Each policy's most, so that the airspace, not the slot table, is what binds: 127
    /// holding whole paths (its owner byte), 254 reserving in time (16 384 windows, 16 384
    /// planner states, host-sized).
    Most,
}

impl Slots {
    /// Slots under each policy: (whole path, in time).
    pub fn flights(self) -> (usize, usize) {
        match self {
            Self::Reference => (
                skyroad_firmware::REFERENCE_FLIGHTS,
                skyroad_firmware::REFERENCE_FLIGHTS,
            ),
            Self::Most => (MOST_WHOLE_PATH, MOST_IN_TIME),
        }
    }
}

const MOST_WHOLE_PATH: usize = skyroad_firmware::supervisor::MAX_FLIGHTS;
const MOST_IN_TIME: usize = skyroad_firmware::supervisor::MAX_FLIGHTS_IN_TIME;
const MOST_WINDOWS: usize = 16_384;
const MOST_STATES: usize = 16_384;
/// Events queued between replies with that many flights (a few per flight and step).
const MOST_EVENTS: usize = 1_024;
/// Longest wait for a take-off, steps (the supervisor's default `max_wait`).
pub const MAX_WAIT: u32 = 50;
/// Ticks of the windows a 1 s step: crossing times rounded up to a tenth of a second, not to
/// a whole step (10 m segments at 10 m/s would otherwise take 2 s each for about 1.1).
pub const TICKS_PER_STEP: u32 = 10;
/// Speed of every UAS, m/s (the supervisor's default maximum).
pub const SPEED_M_S: f32 = 10.0;

/// One policy's figures over a run.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct PolicyFigures {
    /// `WholePath` or `TimeWindows`.
    pub policy: String,
    /// Requests made.
    pub requests: usize,
    /// Served (a path or a plan).
    pub served: usize,
    /// Refused.
    pub rejected: usize,
    /// Of those, how many for each reason.
    pub rejected_by: BTreeMap<String, usize>,
    /// Mean delay to take-off of the served, steps (seconds).
    pub mean_delay_s: f64,
    /// 95th percentile of it.
    pub p95_delay_s: u32,
    /// Flights that reached their goal within the run, per hour.
    pub completed_per_hour: f64,
    /// Segment-seconds reserved per served flight.
    pub segment_seconds_per_flight: f64,
    /// Host microseconds per allocation (search and reservation), median (TimeWindows; the
    /// whole-path run reports its command time).
    pub alloc_us_median: f64,
    /// The same, 95th percentile.
    pub alloc_us_p95: f64,
}

/// Poisson arrivals of `per_hour` requests an hour over `hours`, 1 s steps: starts and goals
/// distinct, in the largest component; UAS numbered in request order.
pub fn poisson_requests(
    g: &GraphView<'_>,
    per_hour: f64,
    hours: f64,
    seed: u64,
) -> anyhow::Result<Vec<RequestSpec>> {
    if !(per_hour > 0.0 && hours > 0.0 && (per_hour * hours) < 1e6) {
        bail!("--demand and --hours must be positive, at most a million requests in all");
    }
    let pool: Vec<u32> = (0..g.segment_count())
        .filter(|&s| g.component(s) == Some(0))
        .collect();
    if pool.len() < 2 {
        bail!("the graph's largest component has fewer than two segments");
    }
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let (steps, rate) = (hours * 3600.0, per_hour / 3600.0);
    let mut t = 0.0f64;
    let mut out = Vec::new();
    loop {
        t += -(1.0 - rng.random::<f64>()).ln() / rate;
        if t >= steps {
            break;
        }
        let start = pool[rng.random_range(0..pool.len())];
        let mut goal = start;
        while goal == start {
            goal = pool[rng.random_range(0..pool.len())];
        }
        out.push(RequestSpec {
            uas: out.len() as u32 + 1,
            t_request: t as u32,
            start,
            goal,
        });
    }
    Ok(out)
}

/// The whole-path lock: the supervisor through the in-process link, physical motion.
pub fn whole_path(
    g: GraphView<'_>,
    reqs: &[RequestSpec],
    steps: u32,
    slots: Slots,
) -> anyhow::Result<PolicyFigures> {
    let cfg = ScenarioConfig {
        uas: reqs.len() as u32,
        steps,
        motion: MotionMode::Physical,
        ..ScenarioConfig::default()
    };
    match slots {
        Slots::Reference => {
            let link = SimLink::new(g, cfg.ground_station(), None)?;
            whole_path_over(Client::new(link), g, reqs, steps, &cfg)
        }
        Slots::Most => {
            let link = SimLink::<MOST_WHOLE_PATH, 4_096, MOST_EVENTS>::with_capacity(
                g,
                cfg.ground_station(),
                None,
            )?;
            whole_path_over(Client::new(link), g, reqs, steps, &cfg)
        }
    }
}

fn whole_path_over<T: Transport>(
    mut client: Client<T>,
    g: GraphView<'_>,
    reqs: &[RequestSpec],
    steps: u32,
    cfg: &ScenarioConfig,
) -> anyhow::Result<PolicyFigures> {
    let started = Instant::now();
    let log = crate::simulate::run(&mut client, &g, cfg, reqs)?;
    let seconds = started.elapsed().as_secs_f64();
    let waits = log.waits();
    let completed = log
        .flights
        .iter()
        .filter(|f| f.status == Status::Arrived)
        .count();
    let held: f64 = log.reserved.iter().map(|&r| f64::from(r)).sum();
    let commands = client.stats().commands.max(1) as f64;
    Ok(PolicyFigures {
        policy: "WholePath".into(),
        requests: reqs.len(),
        served: waits.len(),
        rejected: log.rejected(),
        rejected_by: log.flights.iter().filter_map(|f| f.reason.clone()).fold(
            BTreeMap::new(),
            |mut m, r| {
                *m.entry(r).or_default() += 1;
                m
            },
        ),
        mean_delay_s: mean(&waits),
        p95_delay_s: p95(&waits),
        completed_per_hour: completed as f64 / (f64::from(steps) / 3600.0),
        segment_seconds_per_flight: held / waits.len().max(1) as f64,
        alloc_us_median: seconds * 1e6 / commands,
        alloc_us_p95: seconds * 1e6 / commands,
    })
}

/// Reservations in time: the supervisor's [`Reservation::TimeWindows`] through the
/// in-process link, every UAS flying the windows it was given (and re-given when re-timed).
/// Replays the windows; an overlap closer than the headway, or a UAS found outside its
/// window, is an error.
pub fn time_windows(
    g: &GraphView<'_>,
    reqs: &[RequestSpec],
    steps: u32,
    headway: u32,
    slots: Slots,
) -> anyhow::Result<PolicyFigures> {
    let cfg = time_windows_config(headway);
    let run = match slots {
        Slots::Reference => {
            let mut client = Client::new(SimLink::new(*g, cfg, None)?);
            fly_in_time(&mut client, g, reqs, steps, 0.0, 1, false)?
        }
        Slots::Most => {
            let link =
                SimLink::<MOST_IN_TIME, MOST_WINDOWS, MOST_EVENTS, MOST_STATES>::with_capacity(
                    *g, cfg, None,
                )?;
            fly_in_time(&mut Client::new(link), g, reqs, steps, 0.0, 1, false)?
        }
    };
    run.replay()?;
    Ok(run.figures(reqs.len(), steps))
}

/// The most steps of headway (`--headway-steps`, `bench policy --headway`): ten minutes of
/// 1 s steps.
pub const MAX_HEADWAY_STEPS: u32 = 600;

/// The value parser of a headway option: 1 to [`MAX_HEADWAY_STEPS`] steps.
pub fn headway_steps_parser() -> clap::builder::RangedI64ValueParser<u32> {
    clap::value_parser!(u32).range(1..=i64::from(MAX_HEADWAY_STEPS))
}

/// The ground station `bench policy` runs reserving in time: physical motion in 1 s steps,
/// windows in tenths of a second, `headway` seconds between flights of a segment, waits of
/// up to [`MAX_WAIT`] steps.
pub fn time_windows_config(headway: u32) -> skyroad_firmware::Config {
    skyroad_firmware::Config {
        motion: skyroad_firmware::motion::Motion::Physical,
        reservation: Reservation::TimeWindows {
            tick_ms: 1000 / TICKS_PER_STEP,
            // Past u32 the headway only grows (a segment held for ever), never wraps to a
            // short one; the options keep it to MAX_HEADWAY_STEPS.
            headway_ticks: headway.saturating_mul(TICKS_PER_STEP),
        },
        ..skyroad_firmware::Config::DEFAULT
    }
}

/// What the ground station told of a flight after its allocation, in its events.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FlightChange {
    /// Its windows moved later (it was late and nothing was in the way).
    Retimed,
    /// Late with another flight in the way of re-timing it.
    Conflict,
    /// Behind its plan by more than the tolerance.
    Nonconforming,
    /// Behind by more than the second limit.
    Contingent,
    /// Back within the tolerance.
    Conforming,
}

/// One flight as the host flies it: its path, its windows in ticks (as last told) and the
/// ticks it has fallen behind them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TimedFlight {
    /// The UAS.
    pub uas: u32,
    /// Step of the request.
    pub t_request: u32,
    /// Step of the allocation.
    pub t_alloc: u32,
    /// The ground station's events about it, with their step, in order.
    pub changes: Vec<(u32, FlightChange)>,
    /// The path.
    pub path: Vec<u16>,
    /// Per path segment, the window `[start, end)` held, ticks.
    pub windows: Vec<(u32, u32)>,
    /// Ticks behind the windows (the late model).
    pub lag: u32,
    /// The last distance reported, metres.
    pub reported_m: f32,
    /// Step the arrival was reported.
    pub arrived: Option<u32>,
    /// Per step flown, `(step, path position, window)`: the segment it was in and the window
    /// it held there after the step's re-timing (the ground station learns of a late flight
    /// at the step, so between two steps a flight may fall up to a step behind its window,
    /// which a headway of a step or more covers). A later re-timing never moves a window's
    /// start past the moment: the windows of the segments it may be in keep their start.
    pub track: Vec<(u32, u16, (u32, u32))>,
}

impl TimedFlight {
    /// Where along its path the plan has the flight at tick `t`, metres (`None`: arrived).
    /// The windows give the centre times: reached `T_0 = start_0`, `T_i = end_{i-1}`; left
    /// `D_i = start_{i+1}`; steady speed between (the supervisor's model).
    pub fn metres_at(&self, g: &GraphView<'_>, t: u32) -> Option<f32> {
        let n = self.windows.len();
        let centre = |s: u16| g.center(u32::from(s)).unwrap_or([0.0; 3]);
        let mut along = 0.0f32;
        for j in 0..n.saturating_sub(1) {
            let (leave, reach) = (self.windows[j + 1].0, self.windows[j].1);
            let hop = metric(centre(self.path[j]), centre(self.path[j + 1]));
            if t <= leave {
                return Some(along);
            }
            if t < reach {
                let part = (t - leave) as f32 / (reach - leave).max(1) as f32;
                return Some(along + part * hop);
            }
            along += hop;
        }
        None
    }

    /// Applies a re-timing: the end of window `from` and every later window `ticks` later.
    pub fn retime(&mut self, from: u16, ticks: u32, now: u32) {
        let from = usize::from(from);
        for (j, w) in self.windows.iter_mut().enumerate().skip(from) {
            let keep = j == from || (j == from + 1 && w.0 <= now);
            if !keep {
                w.0 += ticks;
            }
            w.1 += ticks;
        }
        self.lag = self.lag.saturating_sub(ticks);
    }
}

/// Windows in ticks from the wire's gaps and lengths, the first gap counted from `from`.
pub fn windows_from_wire(from: u32, wire: &[WireWindow]) -> Vec<(u32, u32)> {
    let mut at = from;
    wire.iter()
        .map(|w| {
            at += u32::from(w.after);
            (at, at + u32::from(w.ticks))
        })
        .collect()
}

/// A run reserving in time as `simulate --reservation time-windows --log` writes it: what
/// `intents` reads to give each window its own volume.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct TimedLog {
    /// Always `time-windows` (a whole-path log has no such field).
    pub reservation: String,
    /// CRC of the graph the run used.
    pub graph_crc: u32,
    /// Steps run.
    pub steps: u32,
    /// The ground station's step, milliseconds.
    pub dt_ms: u32,
    /// Its tick, milliseconds.
    pub tick_ms: u32,
    /// Its headway, ticks.
    pub headway_ticks: u32,
    /// Every flight allocated, by UAS.
    pub flights: Vec<TimedFlight>,
    /// Requests refused, how many for each reason.
    pub rejected: BTreeMap<String, usize>,
}

/// The `reservation` of a [`TimedLog`].
pub const TIME_WINDOWS_LOG: &str = "time-windows";

/// What a run reserving in time did, from the wire alone.
#[derive(Clone, Debug, Default)]
pub struct TimedRun {
    /// Every flight allocated.
    pub flights: Vec<TimedFlight>,
    /// Requests refused (at once or after waiting), how many for each reason.
    pub reasons: BTreeMap<String, usize>,
    /// Re-timings, and re-timings refused (another flight in the way).
    pub retimed: usize,
    /// UAS reported in conflict (late, and another flight in the way of re-timing them).
    pub conflicted: std::collections::BTreeSet<u32>,
    /// Pairs of flights found closer than the headway on a segment, at the step found.
    pub overlaps: Vec<String>,
    /// Host microseconds of each allocating submit.
    pub alloc_us: Vec<f64>,
    /// Ticks a step.
    pub per_step: u32,
    /// The ground station's tick, milliseconds.
    pub tick_ms: u32,
    /// Its headway, ticks.
    pub headway_ticks: u32,
}

impl TimedRun {
    /// The run as a log of `steps` steps on the graph of CRC `graph_crc`.
    pub fn log(&self, graph_crc: u32, steps: u32) -> TimedLog {
        TimedLog {
            reservation: TIME_WINDOWS_LOG.into(),
            graph_crc,
            steps,
            dt_ms: self.per_step * self.tick_ms,
            tick_ms: self.tick_ms,
            headway_ticks: self.headway_ticks,
            flights: self.flights.clone(),
            rejected: self.reasons.clone(),
        }
    }

    /// Requests refused (at once or after waiting).
    pub fn rejected(&self) -> usize {
        self.reasons.values().sum()
    }

    fn reject(&mut self, reason: skyroad_shared::protocol::RejectReason) {
        *self.reasons.entry(reason.to_string()).or_default() += 1;
    }

    /// The independent check: at every step, two flights' windows of a segment still held
    /// (not ended a headway ago) at least the headway apart ([`TimedRun::overlaps`]); every
    /// flight, at every step it flew, inside the window it held then of the segment it was
    /// in, unless the ground station reported it in conflict
    /// (late with another flight in the way: it is then Nonconforming and flies outside its
    /// windows, which is what the report is for).
    pub fn replay(&self) -> anyhow::Result<()> {
        if let Some(v) = self.overlaps.first() {
            bail!("{v} ({} such in all)", self.overlaps.len());
        }
        for f in &self.flights {
            if self.conflicted.contains(&f.uas) {
                continue;
            }
            for &(k, i, (a, b)) in &f.track {
                let t = k * self.per_step;
                if t < a || t >= b {
                    bail!(
                        "UAS {} at step {k} is in segment {} (path position {i}) outside its window [{a}, {b}) ticks",
                        f.uas,
                        f.path[usize::from(i)]
                    );
                }
                // Later re-timings only lengthen a window the flight was in: its last
                // windows (what it is known by afterwards) still hold every moment.
                let (a, b) = f.windows.get(usize::from(i)).copied().unwrap_or((0, 0));
                if t < a || t >= b {
                    bail!(
                        "UAS {} at step {k} was in segment {} (path position {i}), which its last window [{a}, {b}) ticks leaves out: a re-timing moved the start past the moment",
                        f.uas,
                        f.path[usize::from(i)]
                    );
                }
            }
        }
        Ok(())
    }

    /// The bench's figures.
    pub fn figures(&self, requests: usize, steps: u32) -> PolicyFigures {
        let per_step = self.per_step.max(1);
        let delays: Vec<u32> = self
            .flights
            .iter()
            .map(|f| {
                let takeoff = f.windows.first().map_or(0, |w| w.0);
                takeoff
                    .saturating_sub(f.t_request * per_step)
                    .div_ceil(per_step)
            })
            .collect();
        let completed = self.flights.iter().filter(|f| f.arrived.is_some()).count();
        let held: u64 = self
            .flights
            .iter()
            .flat_map(|f| f.windows.iter().map(|&(a, b)| u64::from(b - a)))
            .sum();
        let mut us = self.alloc_us.clone();
        us.sort_by(f64::total_cmp);
        PolicyFigures {
            policy: "TimeWindows".into(),
            requests,
            served: self.flights.len(),
            rejected: self.rejected(),
            rejected_by: self.reasons.clone(),
            mean_delay_s: mean(&delays),
            p95_delay_s: p95(&delays),
            completed_per_hour: completed as f64 / (f64::from(steps) / 3600.0),
            segment_seconds_per_flight: held as f64
                / f64::from(per_step)
                / self.flights.len().max(1) as f64,
            alloc_us_median: percentile_of_sorted(&us, 50).unwrap_or(0.0),
            alloc_us_p95: percentile_of_sorted(&us, 95).unwrap_or(0.0),
        }
    }
}

/// Records what the ground station told of flight `uas` at step `k` (a flight no longer
/// flying here has nothing more to record).
fn note(flying: &mut BTreeMap<u32, TimedFlight>, uas: u32, k: u32, change: FlightChange) {
    if let Some(f) = flying.get_mut(&uas) {
        f.changes.push((k, change));
    }
}

/// Runs `reqs` against a ground station reserving in time, over any link: per step, each
/// flight reports where its windows have it (held back one step with probability
/// `late_rate`, then flying its re-timed windows), the clock ticks, new requests go out.
/// With `verify`, after every step each flight's windows as this side keeps them (from the
/// allocation and the re-timing events) are checked against the device's `Schedule`.
pub fn fly_in_time<T: Transport>(
    client: &mut Client<T>,
    g: &GraphView<'_>,
    reqs: &[RequestSpec],
    steps: u32,
    late_rate: f64,
    seed: u64,
    verify: bool,
) -> anyhow::Result<TimedRun> {
    let hello = client.hello().context("hello")?;
    let WireReservation::TimeWindows {
        tick_ms,
        headway_ticks,
    } = hello.time.reservation
    else {
        bail!("the ground station holds whole paths; this run reserves in time");
    };
    if tick_ms == 0 || hello.time.dt_ms % tick_ms != 0 {
        bail!("the ground station's tick ({tick_ms} ms) does not divide its step");
    }
    let per_step = hello.time.dt_ms / tick_ms;
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let mut run = TimedRun {
        per_step,
        tick_ms,
        headway_ticks,
        ..TimedRun::default()
    };
    let mut flying: BTreeMap<u32, TimedFlight> = BTreeMap::new();
    let t_request: BTreeMap<u32, u32> = reqs.iter().map(|r| (r.uas, r.t_request)).collect();
    let mut next = 0usize;
    let new_flight =
        |uas: u32, t_alloc: u32, path: Vec<u16>, windows: Vec<(u32, u32)>| TimedFlight {
            uas,
            t_request: t_request.get(&uas).copied().unwrap_or(0),
            t_alloc,
            changes: Vec::new(),
            path,
            windows,
            lag: 0,
            reported_m: 0.0,
            arrived: None,
            track: Vec::new(),
        };
    for k in 0..steps {
        // Who was where this step, checked against the windows after the step's re-timing.
        let mut present: Vec<(u32, u16)> = Vec::new();
        // (1) Where each flight is.
        for f in flying.values_mut().filter(|f| f.arrived.is_none()) {
            let t = (k * per_step).saturating_sub(f.lag);
            let takeoff = f.windows.first().map_or(0, |w| w.0);
            if t > takeoff && late_rate > 0.0 && rng.random::<f64>() < late_rate {
                f.lag += per_step;
            }
            let t = (k * per_step).saturating_sub(f.lag);
            let cmd = match f.metres_at(g, t) {
                Some(m) => {
                    // Never backwards: a window lengthened in place (held) stretches the leg,
                    // and the UAS hovers rather than flies back.
                    let m = m.max(f.reported_m);
                    f.reported_m = m;
                    // On the ground until take-off.
                    if t >= takeoff {
                        let i = skyroad_firmware::motion::completed_at(g, &f.path, m);
                        present.push((f.uas, i.min(f.path.len() as u16 - 1)));
                    }
                    Command::ProgressM {
                        uas: f.uas,
                        metres: m,
                    }
                }
                None => {
                    // Landed at the goal's centre (its window ends a tick after): no
                    // longer in the airspace.
                    f.arrived = Some(k);
                    // The ground station returns the windows it will not enter at this
                    // step's tick (the rest when their headway has passed).
                    let now = k * per_step;
                    for w in f.windows.iter_mut().filter(|w| w.0 > now) {
                        w.1 = w.0;
                    }
                    Command::Arrived { uas: f.uas }
                }
            };
            match client.call(cmd)?.reply {
                Reply::Ack => {}
                other => bail!("step {k}: UAS {}: progress refused: {other:?}", f.uas),
            }
        }
        // (2) The clock.
        let answer = client.call(Command::Tick { k })?;
        if let Reply::Refused(r) = answer.reply {
            bail!("step {k}: tick refused: {r}");
        }
        for e in answer.events {
            match e {
                WireEvent::Allocated { uas, t_alloc, .. } => {
                    let info = match client.call(Command::Schedule { uas })?.reply {
                        Reply::Schedule(info) => info,
                        other => bail!("step {k}: schedule of UAS {uas}: {other:?}"),
                    };
                    let path = match client.call(Command::GetFlight { uas })?.reply {
                        Reply::Flight(info) => info.path.to_vec(),
                        other => bail!("step {k}: flight {uas}: {other:?}"),
                    };
                    let w = windows_from_wire(t_alloc * per_step, &info.windows);
                    flying.insert(uas, new_flight(uas, t_alloc, path, w));
                }
                WireEvent::Retimed { uas, from, ticks } => {
                    run.retimed += 1;
                    let f = flying
                        .get_mut(&uas)
                        .with_context(|| format!("step {k}: re-timing of unknown UAS {uas}"))?;
                    f.retime(from, ticks, k * per_step);
                    f.changes.push((k, FlightChange::Retimed));
                }
                WireEvent::Conflict { uas, .. } => {
                    run.conflicted.insert(uas);
                    note(&mut flying, uas, k, FlightChange::Conflict);
                }
                WireEvent::Nonconforming { uas, .. } => {
                    note(&mut flying, uas, k, FlightChange::Nonconforming)
                }
                WireEvent::Contingent { uas, .. } => {
                    note(&mut flying, uas, k, FlightChange::Contingent)
                }
                WireEvent::Conforming { uas } => {
                    note(&mut flying, uas, k, FlightChange::Conforming)
                }
                WireEvent::Rejected { reason, .. } => run.reject(reason),
                WireEvent::Released { uas, .. } => {
                    if let Some(f) = flying.remove(&uas) {
                        run.flights.push(f);
                    }
                }
                _ => {}
            }
        }
        for (uas, i) in present {
            let f = match flying.get_mut(&uas) {
                Some(f) => f,
                None => run
                    .flights
                    .iter_mut()
                    .rev()
                    .find(|f| f.uas == uas)
                    .context("a flight that was never allocated")?,
            };
            let held = f.windows.get(usize::from(i)).copied().unwrap_or((0, 0));
            f.track.push((k, i, held));
        }
        if verify {
            for f in flying.values() {
                let uas = f.uas;
                let info = match client.call(Command::Schedule { uas })?.reply {
                    Reply::Schedule(info) => info,
                    other => bail!("step {k}: schedule of UAS {uas}: {other:?}"),
                };
                let device = windows_from_wire(info.t_alloc * per_step, &info.windows);
                // Windows that left the device's pool come empty.
                let agree = device.len() == f.windows.len()
                    && device
                        .iter()
                        .zip(&f.windows)
                        .all(|(d, h)| d.0 == d.1 || d == h);
                if !agree {
                    bail!(
                        "step {k}: UAS {uas}: the windows kept here {:?} are not the device's {:?}",
                        f.windows,
                        device
                    );
                }
            }
        }
        // (3) New requests.
        while let Some(r) = reqs.get(next).filter(|r| r.t_request <= k) {
            next += 1;
            let started = Instant::now();
            let answer = client.call(Command::Submit {
                uas: r.uas,
                start: Endpoint::Segment(r.start),
                goal: Endpoint::Segment(r.goal),
                submitted: k,
                speed_cm_s: (SPEED_M_S * 100.0) as u32,
                fixed_wing: false,
            })?;
            match answer.reply {
                Reply::Allocated { path, windows, .. } => {
                    run.alloc_us.push(started.elapsed().as_secs_f64() * 1e6);
                    let w = windows_from_wire(k * per_step, &windows);
                    if w.len() != path.len() {
                        bail!(
                            "step {k}: UAS {}: {} windows for a path of {}",
                            r.uas,
                            w.len(),
                            path.len()
                        );
                    }
                    flying.insert(r.uas, new_flight(r.uas, k, path.to_vec(), w));
                }
                Reply::Queued => {}
                Reply::Rejected(reason) => run.reject(reason),
                other => bail!("step {k}: UAS {}: unexpected reply {other:?}", r.uas),
            }
        }
        // Exclusive windows: of every segment, the windows still held (ended less than a
        // headway ago, or not yet), flight against flight.
        let now = k * per_step;
        let mut held: BTreeMap<u16, Vec<(u32, u32, u32)>> = BTreeMap::new();
        for f in flying.values() {
            for (&s, &(a, b)) in f.path.iter().zip(&f.windows) {
                if b + headway_ticks > now {
                    held.entry(s).or_default().push((a, b, f.uas));
                }
            }
        }
        for (s, w) in &mut held {
            w.sort_unstable();
            for (i, &(_, end, uas)) in w.iter().enumerate() {
                let near = w[i + 1..].iter().take_while(|x| x.0 < end + headway_ticks);
                if let Some(x) = near.clone().find(|x| x.2 != uas) {
                    run.overlaps.push(format!(
                        "step {k}: segment {s}: UAS {uas} holds it until tick {end}, UAS {} from tick {}: closer than the headway of {headway_ticks} ticks",
                        x.2, x.0
                    ));
                }
            }
        }
    }
    // The run is only the device's decisions if no event was lost on the way.
    if let Reply::Status(st) = client.call(Command::Status)?.reply {
        if st.lost_events > 0 {
            bail!(
                "the ground station lost {} events (its event queue overflowed): the run is incomplete",
                st.lost_events
            );
        }
    }
    run.flights.extend(flying.into_values());
    run.flights.sort_by_key(|f| f.uas);
    Ok(run)
}
