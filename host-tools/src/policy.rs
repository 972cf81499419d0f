//! The paper's whole-path lock against reservations in time, on the same demand (issue 17's
//! `bench policy`).
//!
//! Both run the same Poisson arrivals (random start and goal in the largest component), every
//! UAS at the same speed with 1 s steps, 64 flights at once and waits of up to 50 steps:
//! - `WholePath`: the firmware's supervisor (Algorithm 1) through the in-process link, as
//!   `simulate --motion physical` runs it: a path is held from allocation until the release
//!   after the flight passed each segment.
//! - `TimeWindows`: each request planned by the firmware's SIPP ([`skyroad_firmware::sipp`])
//!   around the windows already held in the firmware's [`ReservationTable`], each segment held
//!   only while the flight is in it, with the headway; a take-off up to 50 steps late is the
//!   wait. The flights fly their plans exactly: this is the policy's capacity, not yet the
//!   supervisor's (which will also re-time late flights).
//!
//! Every `TimeWindows` run is replayed: two flights' windows of one segment are at least the
//! headway apart, or the run fails. Reserved segment-seconds count the windows themselves
//! (where the flight is); the whole-path figure counts every segment held at every step.

use std::collections::{BTreeMap, BinaryHeap};
use std::time::Instant;

use anyhow::{bail, Context};
use rand::{Rng, SeedableRng};
use serde::Serialize;
use skyroad_firmware::reservations::{ReservationTable, ReserveError};
use skyroad_firmware::sipp::{Ask, SippError, SippScratch};
use skyroad_firmware::{Seg, REFERENCE_SEGMENTS};
use skyroad_shared::GraphView;

use crate::link::{Client, SimLink};
use crate::simulate::{
    mean, p95, percentile_of_sorted, MotionMode, RequestSpec, ScenarioConfig, Status,
};

/// Windows the host's table holds at once (the most a `u16`-linked pool can).
pub const WINDOWS: usize = 65_000;
/// SIPP states per search on the host.
pub const STATES: usize = 65_000;
/// Flights at once under both policies (the reference firmware's slots).
pub const FLIGHTS: usize = 64;
/// Longest wait for a take-off, steps (the supervisor's default `max_wait`).
pub const MAX_WAIT: u32 = 50;
/// SIPP's clock, ticks a 1 s step: crossing times rounded up to a tenth of a second, not to
/// a whole step (10 m segments at 10 m/s would otherwise take 2 s each for about 1.1).
pub const TICKS_PER_STEP: u32 = 10;
/// Requests waiting at once (the reference firmware's queue).
pub const QUEUE: usize = 64;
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
) -> anyhow::Result<PolicyFigures> {
    let cfg = ScenarioConfig {
        uas: reqs.len() as u32,
        steps,
        motion: MotionMode::Physical,
        ..ScenarioConfig::default()
    };
    let link = SimLink::new(g, cfg.ground_station(), None)?;
    let mut client = Client::new(link);
    let started = Instant::now();
    let log = crate::simulate::run(&mut client, &g, &cfg, reqs)?;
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
        mean_delay_s: mean(&waits),
        p95_delay_s: p95(&waits),
        completed_per_hour: completed as f64 / (f64::from(steps) / 3600.0),
        segment_seconds_per_flight: held / waits.len().max(1) as f64,
        alloc_us_median: seconds * 1e6 / commands,
        alloc_us_p95: seconds * 1e6 / commands,
    })
}

/// Reservations in time: SIPP around the held windows, each segment held while the flight is
/// in it (plus `headway` steps each side). Replays the windows; an overlap is an error.
pub fn time_windows(
    g: &GraphView<'_>,
    reqs: &[RequestSpec],
    steps: u32,
    headway: u32,
) -> anyhow::Result<PolicyFigures> {
    // The table and the scratch are built in place before they are boxed: 3 MB, more than
    // a test thread's stack.
    std::thread::scope(|scope| {
        std::thread::Builder::new()
            .stack_size(64 << 20)
            .spawn_scoped(scope, || run_time_windows(g, reqs, steps, headway))
            .context("starting the time-windows run")?
            .join()
            .map_err(|_| anyhow::anyhow!("the time-windows run panicked"))?
    })
}

fn run_time_windows(
    g: &GraphView<'_>,
    reqs: &[RequestSpec],
    steps: u32,
    headway: u32,
) -> anyhow::Result<PolicyFigures> {
    if g.segment_count() as usize > REFERENCE_SEGMENTS {
        bail!(
            "the graph has {} segments, the host's reservation table holds {REFERENCE_SEGMENTS}",
            g.segment_count()
        );
    }
    let mut table: Box<ReservationTable<REFERENCE_SEGMENTS, WINDOWS>> =
        Box::new(ReservationTable::new());
    let mut scratch: Box<SippScratch<REFERENCE_SEGMENTS, STATES>> = Box::new(SippScratch::new());
    // Flights in the air: (end of their last window, slot, path).
    let mut ending: BinaryHeap<std::cmp::Reverse<(u32, u8, Vec<Seg>)>> = BinaryHeap::new();
    let mut free_slots: Vec<u8> = (1..=FLIGHTS as u8).rev().collect();
    let (mut served, mut rejected, mut completed) = (0usize, 0usize, 0usize);
    let (mut d, mut us) = (Vec::new(), Vec::new());
    let mut held_ticks = 0u64;
    let mut all: BTreeMap<Seg, Vec<(u32, u32, u32)>> = BTreeMap::new();
    // Step by step, as the supervisor runs: flights leave the table (and free their slot)
    // once the headway after their last window has passed; requests wait in a queue of 64
    // for a free slot, in order, for up to MAX_WAIT steps; a request with a slot is planned
    // at once, and one whose earliest take-off is past its wait is refused (a later try
    // could only find more windows in the way).
    let mut waiting: std::collections::VecDeque<&RequestSpec> = Default::default();
    let mut next = 0usize;
    let tick = |k: u32| k.saturating_mul(TICKS_PER_STEP);
    let headway_ticks = headway * TICKS_PER_STEP;
    for k in 0..steps {
        while let Some(std::cmp::Reverse((end, slot, path))) = ending.peek().cloned() {
            if end + headway_ticks > tick(k) {
                break;
            }
            ending.pop();
            table.release(slot, &path);
            free_slots.push(slot);
        }
        while let Some(r) = reqs.get(next).filter(|r| r.t_request <= k) {
            next += 1;
            if waiting.len() >= QUEUE {
                rejected += 1;
            } else {
                waiting.push_back(r);
            }
        }
        while waiting.front().is_some_and(|r| k - r.t_request > MAX_WAIT) {
            waiting.pop_front();
            rejected += 1;
        }
        while !waiting.is_empty() && !free_slots.is_empty() {
            let (Some(r), Some(slot)) = (waiting.pop_front(), free_slots.pop()) else {
                break;
            };
            let (Ok(start), Ok(goal)) = (Seg::try_from(r.start), Seg::try_from(r.goal)) else {
                bail!("request {}: segment ids past u16", r.uas);
            };
            let deadline = tick(r.t_request + MAX_WAIT);
            let ask = Ask {
                start,
                goal,
                now: tick(k),
                speed_m_s: SPEED_M_S,
                dt_s: 1.0 / TICKS_PER_STEP as f32,
                headway: headway_ticks,
                horizon: deadline.saturating_add(tick(3600)),
                latest_takeoff: deadline,
                hover: true,
            };
            let t = Instant::now();
            let found = scratch.search::<WINDOWS, 1024>(g, &table, &ask, 1_000_000);
            let plan = match found {
                Ok(p) if p.arrive.first().is_some_and(|&t0| t0 <= deadline) => p,
                Ok(_) | Err(SippError::NoPlan) => {
                    rejected += 1;
                    free_slots.push(slot);
                    continue;
                }
                Err(e) => bail!("request {}: SIPP: {e:?}", r.uas),
            };
            // The table holds where the flight is; SIPP keeps `headway` steps clear around
            // every held window, so flights of one segment are `headway` apart.
            match table.reserve(slot, plan.windows(0)) {
                Ok(()) => {}
                Err(ReserveError::PoolFull { .. }) => {
                    rejected += 1;
                    free_slots.push(slot);
                    continue;
                }
                Err(e) => bail!("request {}: the plan's windows were refused: {e:?}", r.uas),
            }
            us.push(t.elapsed().as_secs_f64() * 1e6);
            served += 1;
            d.push((plan.arrive[0] - tick(r.t_request)).div_ceil(TICKS_PER_STEP));
            let arrive = *plan.arrive.last().context("empty plan")?;
            if arrive < tick(steps) {
                completed += 1;
            }
            let mut last_end = 0;
            for (s, a, b) in plan.windows(0) {
                held_ticks += u64::from(b - a);
                last_end = last_end.max(b);
                all.entry(s).or_default().push((a, b, r.uas));
            }
            ending.push(std::cmp::Reverse((last_end, slot, plan.path.to_vec())));
        }
    }
    // The replay: two flights' windows of a segment at least `headway` steps apart (a
    // flight may pass a segment twice, stepping aside to let another by).
    for (s, w) in &mut all {
        w.sort_unstable();
        for (i, &(_, end, uas)) in w.iter().enumerate() {
            let near = w[i + 1..].iter().take_while(|x| x.0 < end + headway_ticks);
            if let Some(x) = near.clone().find(|x| x.2 != uas) {
                bail!(
                    "segment {s}: UAS {uas} holds it until tick {end}, UAS {} from tick {}: closer than the headway of {headway} s",
                    x.2,
                    x.0
                );
            }
        }
    }
    us.sort_by(f64::total_cmp);
    Ok(PolicyFigures {
        policy: "TimeWindows".into(),
        requests: reqs.len(),
        served,
        rejected,
        mean_delay_s: mean(&d),
        p95_delay_s: p95(&d),
        completed_per_hour: completed as f64 / (f64::from(steps) / 3600.0),
        segment_seconds_per_flight: held_ticks as f64
            / f64::from(TICKS_PER_STEP)
            / served.max(1) as f64,
        alloc_us_median: percentile_of_sorted(&us, 50).unwrap_or(0.0),
        alloc_us_p95: percentile_of_sorted(&us, 95).unwrap_or(0.0),
    })
}
