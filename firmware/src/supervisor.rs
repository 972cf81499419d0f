//! The C-UTM supervisor: the paper's Algorithm 1 with Rules 1 and 2 and Eq. 3.
//!
//! State: the step `k`; per segment its owner (the allocated set W-bar) and whether it is
//! closed (anomalies, removed from V); the flights; the queue of requests waiting for a path.
//! The accessible set W is every segment neither owned nor closed, and the A* searches the
//! edges between accessible segments (the paper's X).
//!
//! The supervisor does no I/O: commands and the current step come in as arguments, replies
//! come back as values and events go into a caller-provided [`Outbox`].
//!
//! - **Requests** are tried the moment they arrive. One that finds no path now either waits in
//!   the queue (ordered by submission step, ties by arrival) and is retried at every release,
//!   in that order, until `max_wait` steps have passed since its submission, or is rejected at
//!   once ([`NoPathPolicy`]; the default waits [`DEFAULT_MAX_WAIT`] steps). A waiting request
//!   never blocks a later one that can be served: the waiting ones lack a path, not a turn.
//! - **Allocation** reserves every segment of the optimal path; `T_max = ceil(alpha * L)` for a
//!   path of `L` segments (Rule 1; `alpha = 1` is the paper's one step per segment) and the
//!   flight's `T_check = k + T_max` joins the set T_check (Eq. 3).
//! - **Release** (Rule 2): at `k mod N_T == 0` and at every `k` in T_check, the completed
//!   segments of every flight leave W-bar. A flight still flying at or after its T_check is
//!   overdue: its remaining segments stay reserved and an overdue event goes out at that
//!   release and every later one until it arrives or is cancelled.
//! - **Anomalies** close segments (ids or a 3D box); every flight whose remaining path crosses
//!   a newly closed one is told. Closures nest: each segment counts the closures covering it
//!   (at most [`MAX_CLOSURES`]) and is open again only when the last of them is reopened, so
//!   two overlapping anomalies never reopen each other's airspace.
//! - **Time** only moves forward, one release step at a time: [`Supervisor::step`] to the
//!   current step again does nothing, and a jump past a release step is refused with the step
//!   that must come first ([`CommandError::SkipsReleaseStep`]), so no release is ever skipped.
//!
//! Memory: see [`Supervisor::BYTES`]; it is `20 * SEARCH` for the A*'s slots, `2 * SEGS` for
//! the owner/closed byte and the closure count per segment, `2 * POOL` for the path store
//! all flights share, and about 60 bytes per flight ([`ram_bytes`], the one place the formula
//! is written, for sizing before the type exists); with the `time-windows` feature the time
//! work area, 7 bytes per segment and more, shares its bytes with the A*'s.

use heapless::Vec;
use skyroad_shared::graph::RouteMetric;
use skyroad_shared::GraphView;

use crate::astar::{metric, End, SearchError, SearchScratch, Seg};
use crate::motion::{self, Conformance, Motion};
use crate::reservations::{ReservationTable, ReserveError};
use crate::sipp::{Ask, SippError, SippScratch};

/// RAM of a supervisor with these capacities, bytes, before the type exists (`build-graph`
/// prints it for a graph): 2 per segment (the owner/closed byte, the closure count), 20 per
/// search slot, 2 per segment of the path store, 64 per
/// flight, 28 per waiting request (the longest path, `PATH`, costs no RAM: paths share the
/// store). Without the `time-windows` feature (a board's default build): with it the work
/// area is at least 7 bytes a segment. Within 512 bytes and 8 per flight of
/// [`Supervisor::BYTES`] (a test checks it on several configurations).
pub const fn ram_bytes(
    segments: usize,
    flights: usize,
    queue: usize,
    search: usize,
    pool: usize,
) -> usize {
    2 * segments + 20 * search + 2 * pool + flights * 64 + queue * 28
}

/// Discrete time step k.
pub type Tick = u32;
/// Identifier of a UAS (unique among flights in the airspace).
pub type UasId = u32;

/// Default N_T: release every 50 steps, as in the paper's simulation.
pub const DEFAULT_N_T: Tick = 50;
/// Default longest wait of a request that found no path.
pub const DEFAULT_MAX_WAIT: Tick = 50;
/// Owner byte: this bit marks a closed segment; the low 7 bits are the flight slot + 1.
const CLOSED_BIT: u8 = 0x80;
const OWNER_MASK: u8 = 0x7f;
// The reservation policy's seams. The paper's policy (whole path, from allocation to the
// release step after the flight passed) lives in these three functions and in what calls
// them: `reserve` at allocation ([`Supervisor::try_allocate`]), `release` at each release
// step (the travelled part) and at a cancel (all of it), and `accessible` as the search's
// filter. A policy that reserves in time replaces them, not the phases around them.

/// Flight `f`'s path in the path store `paths`.
fn path_in<'a>(paths: &'a [Seg], f: &Flight) -> &'a [Seg] {
    let at = usize::from(f.at);
    paths.get(at..at + usize::from(f.len)).unwrap_or(&[])
}

/// Writes `segs` into the path store `paths` from position `at`.
fn write_run(paths: &mut [Seg], at: usize, segs: &[Seg]) {
    for (d, &s) in paths.iter_mut().skip(at).zip(segs) {
        *d = s;
    }
}

/// Path segments the flights hold in the store: their runs, the one being restored at the
/// length it will have (`restoring`, as [`Supervisor`]'s field).
fn paths_held(flights: &[Option<Flight>], restoring: (u16, u16)) -> usize {
    flights
        .iter()
        .enumerate()
        .filter_map(|(i, f)| Some(usize::from(extent(f.as_ref()?, i, restoring))))
        .sum()
}

/// The run flight `f` in slot `slot` takes in the path store: its path, or the whole length
/// its path will have while it is being restored.
fn extent(f: &Flight, slot: usize, restoring: (u16, u16)) -> u16 {
    if usize::from(restoring.0) == slot + 1 {
        restoring.1.max(f.len)
    } else {
        f.len
    }
}

/// Whether a request refused with `r` waits (as the policy allows) for a path to appear:
/// none was found now, or the search ran out of slots before it could tell (a search that
/// finds no path reaches every segment it can, and the slots are fewer than the segments;
/// as reservations are released the way opens up and the search ends sooner).
fn waits_for_a_path(r: Rejected) -> bool {
    matches!(
        r,
        Rejected::NoPath | Rejected::Search(SearchError::ScratchFull { .. })
    )
}

/// `uas`'s flight, if it is still flying.
fn flying_mut(flights: &mut [Option<Flight>], uas: UasId) -> Result<&mut Flight, CommandError> {
    let f = flights
        .iter_mut()
        .flatten()
        .find(|f| f.request.uas == uas)
        .ok_or(CommandError::UnknownFlight)?;
    if f.done() {
        return Err(CommandError::NotFlying);
    }
    Ok(f)
}

/// Whether segment `s` is in W (neither closed nor held): what the search may use.
fn accessible(owner: &[u8], s: Seg) -> bool {
    owner.get(usize::from(s)) == Some(&0)
}

/// Flight `slot` holds `path` (W-bar gains it).
fn reserve(owner: &mut [u8], slot: usize, path: &[Seg]) {
    for &s in path {
        if let Some(o) = owner.get_mut(usize::from(s)) {
            *o = slot as u8 + 1;
        }
    }
}

/// The segments of `segments` that flight `slot` holds leave W-bar (a closed one stays
/// closed); how many.
fn release(owner: &mut [u8], slot: usize, segments: &[Seg]) -> u16 {
    let tag = slot as u8 + 1;
    let mut freed = 0;
    for &s in segments {
        if let Some(o) = owner.get_mut(usize::from(s)) {
            if *o & OWNER_MASK == tag {
                *o &= CLOSED_BIT;
                freed += 1;
            }
        }
    }
    freed
}

/// What SIPP is asked for `req` at step `k`: take-off from now until the request's wait runs
/// out (`submitted + max_wait`), at the request's speed, in ticks.
fn time_ask(cfg: &Config, k: Tick, ticks_per_step: u32, req: Request) -> Result<Ask, Rejected> {
    let Reservation::TimeWindows {
        tick_ms,
        headway_ticks,
    } = cfg.reservation
    else {
        return Err(Rejected::NoPath);
    };
    let tick = |k: Tick| k.saturating_mul(ticks_per_step);
    let (Ok(start), Ok(goal)) = (Seg::try_from(req.start), Seg::try_from(req.goal)) else {
        let end = if Seg::try_from(req.start).is_err() {
            End::Start
        } else {
            End::Goal
        };
        return Err(Rejected::Search(SearchError::NotASegment(end)));
    };
    let v = match req.speed_cm_s {
        0 => cfg.max_speed_cm_s,
        v => v,
    };
    let now = tick(k);
    let latest_takeoff = tick(req.submitted.saturating_add(cfg.no_path.max_wait())).max(now);
    Ok(Ask {
        start,
        goal,
        now,
        speed_m_s: cm_s(v),
        dt_s: tick_ms as f32 / 1000.0,
        headway: headway_ticks,
        // The search ends sooner on its states and budget; this only keeps sums finite.
        horizon: latest_takeoff.saturating_add(1 << 24),
        latest_takeoff,
        hover: req.airframe.hovers(),
    })
}

/// The event telling that flight `uas`, `late_s` seconds behind, now stands `standing`.
fn standing_event(uas: UasId, standing: Conformance, late_s: f32) -> Event {
    // `as` saturates: the lateness in whole seconds.
    let late_s = late_s as u32;
    match standing {
        Conformance::Nonconforming => Event::Nonconforming { uas, late_s },
        Conformance::Contingent => Event::Contingent { uas, late_s },
        Conformance::Conforming => Event::Conforming { uas },
    }
}

/// cm/s as m/s.
fn cm_s(v: u32) -> f32 {
    v as f32 / 100.0
}

/// Pushes an event; 1 if the outbox was full (the event is lost and counted), else 0.
fn emit(out: &mut dyn Outbox, e: Event) -> u32 {
    u32::from(out.push(e).is_err())
}

/// Most flights the whole-path lock's owner byte can name (7 bits beside the closed bit): a
/// supervisor built with more refuses [`Reservation::WholePath`] at attach
/// ([`CapacityError::Flights`]).
pub const MAX_FLIGHTS: usize = 127;
/// Most flights reserving in time (the window table's owner byte, 0 for none, less one
/// spare). A supervisor with more does not compile:
///
/// ```
/// # use skyroad_firmware::{Config, Supervisor};
/// let ok = Supervisor::<16, 254, 8, 4>::new(Config::DEFAULT);
/// ```
///
/// ```compile_fail
/// # use skyroad_firmware::{Config, Supervisor};
/// let too_many = Supervisor::<16, 255, 8, 4>::new(Config::DEFAULT);
/// ```
pub const MAX_FLIGHTS_IN_TIME: usize = 254;
/// Most closures that may cover one segment at once (a one-byte count); one more is refused
/// with [`CommandError::ClosureLimit`].
pub const MAX_CLOSURES: u8 = u8::MAX;

/// What to do with a request that finds no path now.
///
/// `repr(u32)` fixes the layout (a `u32` tag, `RejectNow` = 0), so [`Config::UNSET`] is all
/// zero bytes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[repr(u32)]
pub enum NoPathPolicy {
    /// Reject it at once.
    RejectNow,
    /// Keep it queued and retry at each release until `max_wait` steps after submission
    /// (`max_wait` 0 is the same as [`NoPathPolicy::RejectNow`]).
    Wait {
        /// Longest wait, steps.
        max_wait: Tick,
    },
}

impl NoPathPolicy {
    /// Steps a request without a path may wait after its submission (0: none, refused at
    /// once).
    pub const fn max_wait(self) -> Tick {
        match self {
            Self::RejectNow => 0,
            Self::Wait { max_wait } => max_wait,
        }
    }
}

/// In which order waiting requests are served.
///
/// `repr(u32)`, `Overtaking` = 0, so [`Config::UNSET`] stays all zero bytes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[repr(u32)]
pub enum QueuePolicy {
    /// A request is served as soon as a path exists for it, even past earlier requests still
    /// waiting for theirs (they keep their place and are tried first at each release).
    #[default]
    Overtaking,
    /// "Strictly based on the time of submission" (the paper): no request is allocated while
    /// one submitted before it is still waiting. A request behind a waiting one is queued at
    /// once, without a search, and judged in its turn (a hopeless one is then rejected with its
    /// reason, as an event); at a release the retries stop at the first request that still
    /// has to wait.
    Strict,
}

/// Supervisor settings.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Config {
    /// N_T, the release period (>= 1).
    pub n_t: Tick,
    /// alpha >= 1: steps allowed per path segment.
    pub alpha: f32,
    /// Requests without a path now.
    pub no_path: NoPathPolicy,
    /// Most A* expansions per search.
    pub search_budget: u32,
    /// The order waiting requests are served in.
    pub queue: QueuePolicy,
    /// How flights move: the paper's one segment a step, or at a speed in seconds
    /// ([`crate::motion`]).
    pub motion: Motion,
    /// A step, milliseconds (physical motion).
    pub dt_ms: u32,
    /// The fastest a request may fly, cm/s (physical motion); a request's speed 0 means this.
    pub max_speed_cm_s: u32,
    /// Seconds behind its plan before a flight is Nonconforming (physical motion).
    pub nonconforming_after_s: u32,
    /// Seconds behind its plan before a flight is Contingent (physical motion; F3548's
    /// maximum recoverable time is 60 s).
    pub contingent_after_s: u32,
    /// How a flight's segments are held: the paper's whole path, or each segment in time.
    pub reservation: Reservation,
}

/// How the segments of an allocated path are held.
///
/// `repr(u32)`, `WholePath` = 0, so [`Config::UNSET`] stays all zero bytes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[repr(u32)]
pub enum Reservation {
    /// The paper's: every segment of the path from allocation until the release step after
    /// the flight passed it (Rule 2).
    #[default]
    WholePath,
    /// Each segment only while the flight is in it, planned by SIPP around the windows
    /// already held ([`crate::sipp`]; physical motion only). Windows are kept in ticks of
    /// `tick_ms` (a divisor of the step, so crossing times are not rounded up to whole
    /// steps), and two flights' windows of one segment are at least `headway_ticks` apart.
    TimeWindows {
        /// A tick of the windows, milliseconds (`dt_ms` a multiple of it).
        tick_ms: u32,
        /// Ticks kept clear between two flights' windows of a segment.
        headway_ticks: u32,
    },
}

impl Config {
    /// The defaults: N_T = 50, alpha = 1, wait up to 50 steps, unbounded search (the graph
    /// bounds it), overtaking, the paper's motion (for physical motion: 1 s steps, 10 m/s at
    /// most, Nonconforming 10 s and Contingent 60 s behind the plan).
    pub const DEFAULT: Self = Self {
        n_t: DEFAULT_N_T,
        alpha: 1.0,
        no_path: NoPathPolicy::Wait {
            max_wait: DEFAULT_MAX_WAIT,
        },
        search_budget: u32::MAX,
        queue: QueuePolicy::Overtaking,
        motion: Motion::Paper,
        dt_ms: 1000,
        max_speed_cm_s: 1000,
        nonconforming_after_s: 10,
        contingent_after_s: 60,
        reservation: Reservation::WholePath,
    };

    /// No settings: all zero bytes, so a supervisor made with it is too and a static holding
    /// one goes in `.bss` (no image of it in flash). [`Supervisor::attach`] refuses it
    /// (N_T = 0); [`Supervisor::attach_with`] gives the real settings.
    pub const UNSET: Self = Self {
        n_t: 0,
        alpha: 0.0,
        no_path: NoPathPolicy::RejectNow,
        search_budget: 0,
        queue: QueuePolicy::Overtaking,
        motion: Motion::Paper,
        dt_ms: 0,
        max_speed_cm_s: 0,
        nonconforming_after_s: 0,
        contingent_after_s: 0,
        reservation: Reservation::WholePath,
    };
}

impl Default for Config {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// A request to use the airspace.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Request {
    /// The UAS.
    pub uas: UasId,
    /// Start segment.
    pub start: u32,
    /// Goal segment.
    pub goal: u32,
    /// Step at which it was submitted.
    pub submitted: Tick,
    /// Speed, cm/s (physical motion; 0: the configured maximum).
    pub speed_cm_s: u32,
    /// Whether it can hover (reservations in time plan waits in the air only for one that
    /// can).
    pub airframe: Airframe,
}

/// Whether a UAS can hover: a multirotor can wait in a segment, a fixed wing cannot. A byte,
/// not a `bool` or an enum, so that an empty flight slot stays all zero bytes (see
/// [`Flight`]'s flags).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[repr(transparent)]
pub struct Airframe(u8);

impl Airframe {
    /// Can hover (the default).
    pub const MULTIROTOR: Self = Self(0);
    /// Cannot: leaves each segment's centre as soon as it reaches it.
    pub const FIXED_WING: Self = Self(1);

    /// Whether it can hover.
    pub const fn hovers(self) -> bool {
        self.0 == 0
    }
}

/// Why a request was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum Rejected {
    /// Every flight slot is in use.
    FlightsFull,
    /// The waiting queue is full.
    QueueFull,
    /// This UAS already has a flight or a waiting request.
    DuplicateUas,
    /// The request's submission step lies in the future.
    SubmittedInFuture,
    /// No path and the policy does not wait (or the wait ran out).
    NoPath,
    /// The search itself refused (segment ids, components, path capacity, budget).
    Search(SearchError),
    /// Faster than the configured maximum (physical motion).
    SpeedAboveMax,
    /// The planner in time refused (states, budget, path capacity; reservations in time).
    Plan(SippError),
    /// The pool of time windows has too few free for the plan (reservations in time).
    WindowsFull,
    /// The path store (`POOL` segments shared by every flight's path) has too little room
    /// left for the path found.
    PathsFull,
}

/// Why a command other than a request was refused. Nothing changed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum CommandError {
    /// No flight of this UAS.
    UnknownFlight,
    /// The flight has arrived or was cancelled.
    NotFlying,
    /// Progress went backwards.
    Backwards {
        /// Segments completed so far.
        completed: u16,
    },
    /// Progress beyond the end of the path.
    BeyondPath {
        /// Path length.
        len: u16,
    },
    /// A segment id outside the graph.
    NotASegment(u32),
    /// The segment is not on the rest of the flight's path.
    NotOnPath(u32),
    /// Time went backwards.
    TimeWentBackwards {
        /// The supervisor's step.
        now: Tick,
    },
    /// The graph given is not the one attached.
    WrongGraph,
    /// A box with a NaN bound, or a minimum above its maximum on some axis.
    BadBox,
    /// The segment is already under [`MAX_CLOSURES`] closures.
    ClosureLimit(u32),
    /// A distance along the path that is not a finite number of metres >= 0.
    BadDistance,
    /// The step asked for lies past a release step that has not run yet: step to it first.
    SkipsReleaseStep {
        /// The release step that must run first.
        next: Tick,
    },
}

/// Capacity problems found when attaching a graph.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum CapacityError {
    /// More segments than `SEGS`.
    Segments {
        /// In the graph.
        graph: u32,
        /// Capacity.
        capacity: usize,
    },
    /// A setting out of range (`n_t == 0`, `alpha < 1` or not finite).
    Config,
    /// More flight slots than the policy can name (the whole-path lock: [`MAX_FLIGHTS`]).
    Flights {
        /// Slots built.
        capacity: usize,
        /// The most the policy can name.
        most: usize,
    },
    /// Reservations in time asked of a supervisor built without the `time-windows` feature,
    /// without a window pool or planner states (`WINDOWS` or `STATES` 0), or without
    /// physical motion, or with a tick that
    /// does not divide the step.
    TimeWindows,
    /// The graph's landmarks were computed under another route metric than the one the
    /// supervisor prices routes with (a format-5 or older file: centre to centre). Their bound
    /// still holds (a centre-to-centre distance is never more than the flown one) but is
    /// looser, and the graph's figures and the search budgets were measured on flown ones: a
    /// stale graph is refused where it would be silently slower. Rebuild it.
    LandmarkMetric,
}

/// Why a restore step was refused ([`Supervisor::restore_clock`],
/// [`Supervisor::restore_flight`], [`Supervisor::restore_waiting`]). Nothing changed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum RestoreError {
    /// The supervisor has state already: the clock is restored first, on a fresh one.
    NotFresh,
    /// The slot is outside the table or holds a flight.
    SlotTaken(usize),
    /// The path store has too little room left for the flight's path.
    PathsFull,
    /// The UAS has a flight or a waiting request already.
    Duplicate,
    /// The path is empty, over the capacity, leaves the graph, does not follow its edges,
    /// or does not run from the request's start to its goal.
    BadPath,
    /// Fields that contradict each other or the settings.
    BadField,
    /// A segment to hold is held by another flight.
    Held {
        /// The segment.
        segment: Seg,
        /// The flight holding it.
        by: UasId,
    },
    /// The waiting queue is full.
    QueueFull,
    /// Reservations in time: the pool has fewer windows free than a step holds.
    PoolFull {
        /// Windows in the step.
        needed: usize,
        /// Free in the pool.
        free: usize,
    },
    /// The flight restored last has not its whole path ([`Supervisor::restore_path`]) or,
    /// reserving in time, its windows yet ([`Supervisor::restore_windows`]), or there is no
    /// such flight to continue.
    Incomplete,
}

/// Removes element `i` of `v`, keeping the order; nothing when there is none. (heapless's
/// `remove` panics past the end: behind the check the compiler drops that path.)
fn remove_at<T, const N: usize>(v: &mut Vec<T, N>, i: usize) {
    if i < v.len() {
        v.remove(i);
    }
}

/// Where a restored flight stood ([`Supervisor::restore_flight`]).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Standing {
    /// Step of allocation.
    pub t_alloc: Tick,
    /// Rule 1.
    pub t_max: Tick,
    /// Eq. 3.
    pub t_check: Tick,
    /// Segments completed.
    pub completed: u16,
    /// Segments released.
    pub released: u16,
    /// The last reported distance, metres (physical motion).
    pub reported_m: f32,
    /// Arrived.
    pub done: bool,
    /// Told overdue.
    pub overdue: bool,
    /// Its standing against its plan.
    pub conformance: Conformance,
    /// Reserving in time: told it could not be re-timed, and not re-timed since.
    pub conflict: bool,
}

impl core::fmt::Display for Rejected {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::FlightsFull => write!(f, "every flight slot is in use"),
            Self::QueueFull => write!(f, "the waiting queue is full"),
            Self::DuplicateUas => write!(f, "this UAS already has a flight or a waiting request"),
            Self::SubmittedInFuture => write!(f, "submission step lies in the future"),
            Self::NoPath => write!(f, "no path through the accessible segments"),
            Self::Search(e) => write!(f, "{e}"),
            Self::SpeedAboveMax => write!(f, "faster than the configured maximum speed"),
            Self::Plan(e) => write!(f, "planning in time: {e:?}"),
            Self::WindowsFull => write!(f, "the pool of time windows is full"),
            Self::PathsFull => write!(f, "the path store is full"),
        }
    }
}

impl core::error::Error for Rejected {}

impl core::fmt::Display for CommandError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::UnknownFlight => write!(f, "no flight of this UAS"),
            Self::NotFlying => write!(f, "the flight has arrived or was cancelled"),
            Self::Backwards { completed } => {
                write!(
                    f,
                    "progress went backwards ({completed} segments already completed)"
                )
            }
            Self::BeyondPath { len } => write!(f, "progress beyond the path of {len} segments"),
            Self::NotASegment(s) => write!(f, "{s} is not a segment"),
            Self::NotOnPath(s) => write!(f, "segment {s} is not on the rest of the path"),
            Self::TimeWentBackwards { now } => write!(f, "time went backwards (now {now})"),
            Self::WrongGraph => write!(f, "not the graph the supervisor was attached to"),
            Self::BadBox => write!(f, "box bounds must be numbers with min <= max"),
            Self::BadDistance => write!(f, "a distance must be a finite number of metres >= 0"),
            Self::ClosureLimit(s) => {
                write!(f, "segment {s} is already under {MAX_CLOSURES} closures")
            }
            Self::SkipsReleaseStep { next } => {
                write!(f, "step {next} is a release step and must run first")
            }
        }
    }
}

impl core::error::Error for CommandError {}

impl core::fmt::Display for CapacityError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Segments { graph, capacity } => write!(
                f,
                "the graph has {graph} segments, the supervisor holds {capacity}; raise SEGS"
            ),
            Self::Config => write!(f, "n_t must be >= 1 and alpha a finite number >= 1"),
            Self::Flights { capacity, most } => write!(
                f,
                "{capacity} flight slots, the whole-path lock names at most {most}"
            ),
            Self::TimeWindows => write!(
                f,
                "reservations in time need physical motion, a tick dividing the step, and a supervisor built with WINDOWS and STATES"
            ),
            Self::LandmarkMetric => write!(
                f,
                "the graph's landmarks were computed centre to centre (graph format 5 or older), not as routes are flown: their bound is looser than the searches were measured with; rebuild the graph with build-graph"
            ),
        }
    }
}

impl core::error::Error for CapacityError {}

/// A flight.
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Flight {
    /// The request it serves.
    pub request: Request,
    /// Where its path (start and goal included) lies in the supervisor's path store:
    /// [`Supervisor::path`].
    at: u16,
    /// Segments on its path.
    len: u16,
    /// Segments completed (reported progress).
    pub completed: u16,
    /// Segments already released (`<= completed`).
    pub released: u16,
    /// Step of allocation.
    pub t_alloc: Tick,
    /// Rule 1.
    pub t_max: Tick,
    /// `t_alloc + t_max` (Eq. 3).
    pub t_check: Tick,
    /// Speed, cm/s (physical motion; 0 in the paper's).
    pub speed_cm_s: u32,
    /// The path's length, metres (physical motion).
    pub length_m: f32,
    /// The last reported distance along the path, metres (physical motion).
    pub reported_m: f32,
    /// [`Flight::DONE`] and [`Flight::OVERDUE`] and the conformance bits: bits of a `u8`, not two `bool`s, so that an
    /// empty flight slot (`None`) is all zero bytes and a supervisor in a static starts in
    /// `.bss` instead of costing its size in flash as a `.data` image (a `bool` would give
    /// `Option` a niche, and `None` the byte 2).
    flags: u8,
}

impl Flight {
    /// Segments on its path, start and goal included ([`Supervisor::path`] has them).
    pub fn path_len(&self) -> u16 {
        self.len
    }

    const DONE: u8 = 1;
    const OVERDUE: u8 = 2;
    const NONCONFORMING: u8 = 4;
    const CONTINGENT: u8 = 8;
    /// A [`Event::Conflict`] was sent since the last successful re-timing.
    const CONFLICT: u8 = 16;

    /// Its standing against its plan (always conforming in the paper's motion).
    pub fn conformance(&self) -> Conformance {
        if self.flags & Self::CONTINGENT != 0 {
            Conformance::Contingent
        } else if self.flags & Self::NONCONFORMING != 0 {
            Conformance::Nonconforming
        } else {
            Conformance::Conforming
        }
    }

    fn set_conformance(&mut self, c: Conformance) {
        self.flags &= !(Self::NONCONFORMING | Self::CONTINGENT);
        self.flags |= match c {
            Conformance::Conforming => 0,
            Conformance::Nonconforming => Self::NONCONFORMING,
            Conformance::Contingent => Self::CONTINGENT,
        };
    }

    /// Arrived (all segments completed) or cancelled.
    pub fn done(&self) -> bool {
        self.flags & Self::DONE != 0
    }

    /// Still flying at or after its T_check.
    pub fn overdue(&self) -> bool {
        self.flags & Self::OVERDUE != 0
    }

    /// Reserving in time: told it could not be re-timed ([`Event::Conflict`]), and not
    /// re-timed since.
    pub fn conflict(&self) -> bool {
        self.flags & Self::CONFLICT != 0
    }
}

/// What the supervisor tells the world outside replies.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Event {
    /// A waiting request got its path.
    Allocated {
        /// The UAS.
        uas: UasId,
        /// Step of allocation.
        t_alloc: Tick,
        /// Rule 1.
        t_max: Tick,
        /// Eq. 3.
        t_check: Tick,
    },
    /// A waiting request gave up.
    Rejected {
        /// The UAS.
        uas: UasId,
        /// Why.
        reason: Rejected,
    },
    /// Completed segments of a flight left W-bar: path positions `from .. from + segments`.
    Released {
        /// The UAS.
        uas: UasId,
        /// Position on the path of the first segment released.
        from: u16,
        /// How many.
        segments: u16,
    },
    /// A flight is still flying at or after its T_check.
    Overdue {
        /// The UAS.
        uas: UasId,
        /// Its T_check.
        t_check: Tick,
    },
    /// A closed segment lies on the remaining path of a flight.
    PathBlocked {
        /// The UAS.
        uas: UasId,
        /// The first closed segment ahead.
        segment: Seg,
    },
    /// A flight fell behind its plan by more than the tolerance (physical motion). It keeps
    /// its reservations.
    Nonconforming {
        /// The UAS.
        uas: UasId,
        /// Seconds behind, rounded down.
        late_s: u32,
    },
    /// A flight fell behind by more than the second limit: for the operator to act.
    Contingent {
        /// The UAS.
        uas: UasId,
        /// Seconds behind, rounded down.
        late_s: u32,
    },
    /// A Nonconforming flight is back within the tolerance.
    Conforming {
        /// The UAS.
        uas: UasId,
    },
    /// Reservations in time: a late flight was re-timed `ticks` later from path position
    /// `from` (the centre it is at, or the first segment of the leg it is on): the end of
    /// that window and every later window (start and end) moved, the segments being free
    /// then.
    Retimed {
        /// The UAS.
        uas: UasId,
        /// First path position moved.
        from: u16,
        /// Ticks later.
        ticks: u32,
    },
    /// Reservations in time: a late flight could not be re-timed, another flight holds a
    /// segment ahead then. It keeps the windows it has and is Nonconforming.
    Conflict {
        /// The UAS.
        uas: UasId,
        /// The segment in the way.
        segment: Seg,
        /// The flight holding it.
        with: UasId,
    },
}

/// Where events go. A full outbox hands the event back; the supervisor counts it as lost in
/// its [`StepReport`] rather than dropping it silently.
pub trait Outbox {
    /// Queues an event.
    fn push(&mut self, e: Event) -> Result<(), Event>;
}

impl<const N: usize> Outbox for Vec<Event, N> {
    fn push(&mut self, e: Event) -> Result<(), Event> {
        Vec::push(self, e)
    }
}

/// The reply to a request.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum RequestReply {
    /// A path was reserved.
    Allocated {
        /// Rule 1.
        t_max: Tick,
        /// Eq. 3.
        t_check: Tick,
        /// Segments on the path.
        len: u16,
    },
    /// No path now; waiting in the queue.
    Queued,
    /// Refused.
    Rejected(Rejected),
}

/// What one call to [`Supervisor::step`] did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct StepReport {
    /// Whether this step was a release step.
    pub released: bool,
    /// Segments returned to W.
    pub segments_released: u32,
    /// Waiting requests served.
    pub served: u32,
    /// Events the outbox could not take.
    pub lost_events: u32,
}

/// What closing or reopening did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct AreaReport {
    /// Segments whose state changed.
    pub changed: u32,
    /// Events the outbox could not take.
    pub lost_events: u32,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Waiting {
    request: Request,
    seq: u32,
}

/// The search's working memory and, for reservations in time, the table of windows: one or
/// the other, so a supervisor able to reserve in time costs no more RAM than the A* scratch
/// when `7 * SEGS + 12 * WINDOWS + 32 * STATES <= 20 * SEARCH` (without the `time-windows`
/// feature the time work area is sized for no segment). `repr(u8)`: the first variant
/// has tag 0, so a fresh supervisor is all zero bytes (`.bss`).
#[derive(Clone)]
#[repr(u8)]
#[allow(clippy::large_enum_variant)]
enum Work<const SEGS: usize, const WINDOWS: usize, const STATES: usize, const SEARCH: usize> {
    /// The paper's whole-path lock: A* over the accessible segments.
    Path(SearchScratch<SEGS, SEARCH>),
    /// Reservations in time.
    #[allow(dead_code, reason = "built in place, by zeroing: Work::zeroed_as")]
    Time(TimeWork<SEGS, WINDOWS, STATES>),
}

impl<const SEGS: usize, const WINDOWS: usize, const STATES: usize, const SEARCH: usize>
    Work<SEGS, WINDOWS, STATES, SEARCH>
{
    /// Switches to the whole-path lock's scratch, in place ([`Work::zeroed_as`]).
    fn become_path(&mut self) {
        self.zeroed_as(false);
    }

    /// Switches to reservations in time, in place ([`Work::zeroed_as`]).
    fn become_time(&mut self) {
        self.zeroed_as(true);
    }

    /// Makes this `Work` the fresh value of `Time` (`time`) or `Path`, in place.
    ///
    /// Safe Rust cannot change an enum's variant in place: `*self = Work::Time(..)` builds the
    /// new value and copies it, and LLVM built it on the stack: a 385 KB start-up frame for
    /// the reference configuration switching to reservations in time, 104 KiB for a
    /// graph-sized A* scratch, inside the link's command handler. A real board's stack (a
    /// NUCLEO-F429ZI's is 64 KiB) does not survive that. Zeroing in place costs no stack.
    #[allow(unsafe_code)]
    fn zeroed_as(&mut self, time: bool) {
        let p: *mut Self = self;
        // SAFETY: `Work` is `repr(u8)`: its layout is a `repr(C)` union of `repr(C)` structs,
        // each a `u8` tag (0 for `Path`, 1 for `Time`: the order of declaration) followed by
        // the variant's field (RFC 2195, "primitive representations"). All zero bytes after
        // the tag are each variant's `new()` value: a new `SearchScratch`, `ReservationTable`
        // and `SippScratch` are all zero bytes (so a supervisor static is in `.bss`; the
        // tests `a_new_scratch_is_all_zero_bytes` of `astar` and `sipp` and
        // `two_bytes_a_segment_and_twelve_a_window` of `reservations` check their `new()`s
        // field by field, and `build-firmware` fails when the supervisor's static needs a
        // `.data` image).
        // The tag written is one of the two. No field owns memory or has drop glue, so overwriting the
        // old value leaks nothing. `p` comes from a `&mut`, valid for `size_of::<Self>()`
        // bytes, and nothing else refers to them meanwhile.
        unsafe {
            core::ptr::write_bytes(p.cast::<u8>(), 0, core::mem::size_of::<Self>());
            p.cast::<u8>().write(u8::from(time));
        }
    }
}

#[derive(Clone)]
#[cfg(feature = "time-windows")]
struct TimeWork<const SEGS: usize, const WINDOWS: usize, const STATES: usize> {
    table: ReservationTable<SEGS, WINDOWS>,
    sipp: SippScratch<SEGS, STATES>,
}

/// Without the `time-windows` feature the same fields, sized for no segment: never used, as
/// attach refuses [`Reservation::TimeWindows`] ([`CapacityError::TimeWindows`]).
#[derive(Clone)]
#[cfg(not(feature = "time-windows"))]
struct TimeWork<const SEGS: usize, const WINDOWS: usize, const STATES: usize> {
    table: ReservationTable<0, WINDOWS>,
    sipp: SippScratch<0, STATES>,
}

/// The supervisor, with its capacities in the type: `SEGS` segments, `FLIGHTS` flights (at
/// most [`MAX_FLIGHTS`]), `PATH` segments per path, `QUEUE` waiting requests, and for
/// reservations in time ([`Reservation::TimeWindows`]) `WINDOWS` windows held at once and
/// `STATES` planner states per search (both 0 by default: whole-path only).
#[derive(Clone)]
pub struct Supervisor<
    const SEGS: usize,
    const FLIGHTS: usize,
    const PATH: usize,
    const QUEUE: usize,
    const WINDOWS: usize = 0,
    const STATES: usize = 0,
    const SEARCH: usize = SEGS,
    const POOL: usize = { crate::REFERENCE_POOL },
> {
    cfg: Config,
    k: Tick,
    graph_crc: Option<u32>,
    /// Segments of the attached graph (`<= SEGS`).
    segments: u32,
    owner: [u8; SEGS],
    /// Closures covering each segment; `owner`'s closed bit is set exactly where this is > 0.
    closures: [u8; SEGS],
    flights: [Option<Flight>; FLIGHTS],
    /// The path store: every flight's path is a run of it ([`Flight`]'s `at` and `len`),
    /// handed out at `paths_end` and packed down when the end lacks room
    /// ([`Supervisor::room_for`]): one store for all instead of `PATH` segments a flight, as
    /// paths are mostly far shorter than the longest one allowed.
    paths: [Seg; POOL],
    /// Runs end below this (with gaps where finished flights were).
    paths_end: u16,
    queue: Vec<Waiting, QUEUE>,
    arrivals: u32,
    /// Ticks of the windows a step (reservations in time; 0 otherwise).
    ticks_per_step: u32,
    /// Restoring: the slot + 1 of the flight whose path is still arriving (0: none), and the
    /// length it will have.
    restoring: (u16, u16),
    /// Restoring in time: the slot + 1 of the flight whose windows are still arriving (0:
    /// none), the next path position, and the start of the last window (the first's is
    /// relative to the allocation step's tick).
    restoring_windows: (u16, u16, Tick),
    work: Work<SEGS, WINDOWS, STATES, SEARCH>,
}

impl<
        const SEGS: usize,
        const FLIGHTS: usize,
        const PATH: usize,
        const QUEUE: usize,
        const WINDOWS: usize,
        const STATES: usize,
        const SEARCH: usize,
        const POOL: usize,
    > Supervisor<SEGS, FLIGHTS, PATH, QUEUE, WINDOWS, STATES, SEARCH, POOL>
{
    /// RAM taken by this configuration, bytes.
    pub const BYTES: usize = core::mem::size_of::<Self>();

    const NO_FLIGHT: Option<Flight> = None;

    /// `FLIGHTS` at most [`MAX_FLIGHTS_IN_TIME`], checked when the type is built (a
    /// configuration above it does not compile); [`MAX_FLIGHTS`] for the whole-path lock,
    /// checked at attach.
    const FLIGHTS_FIT: () = assert!(
        FLIGHTS <= MAX_FLIGHTS_IN_TIME,
        "FLIGHTS above MAX_FLIGHTS_IN_TIME (254)"
    );
    /// The path store is indexed by `u16`.
    const POOL_FITS: () = assert!(POOL <= u16::MAX as usize, "POOL above 65 535");

    /// A supervisor at k = 0 with everything accessible (`const`: it can live in a static).
    /// Call [`Supervisor::attach`] before use.
    pub const fn new(cfg: Config) -> Self {
        #[allow(clippy::let_unit_value)]
        let () = Self::FLIGHTS_FIT;
        #[allow(clippy::let_unit_value)]
        let () = Self::POOL_FITS;
        Self {
            cfg,
            k: 0,
            graph_crc: None,
            segments: 0,
            owner: [0; SEGS],
            closures: [0; SEGS],
            flights: [Self::NO_FLIGHT; FLIGHTS],
            paths: [0; POOL],
            paths_end: 0,
            queue: Vec::new(),
            arrivals: 0,
            ticks_per_step: 0,
            restoring: (0, 0),
            restoring_windows: (0, 0, 0),
            work: Work::Path(SearchScratch::new()),
        }
    }

    /// [`Supervisor::attach`] with new settings (which replace the old ones only if the
    /// graph and they are accepted).
    pub fn attach_with(&mut self, g: &GraphView<'_>, cfg: Config) -> Result<(), CapacityError> {
        let old = core::mem::replace(&mut self.cfg, cfg);
        let r = self.attach(g);
        if r.is_err() {
            self.cfg = old;
        }
        r
    }

    /// Checks that the graph fits the capacities and the settings are sane, and resets the
    /// state to Algorithm 1's initial conditions (k = 0, W-bar empty, W = V, T_check empty).
    pub fn attach(&mut self, g: &GraphView<'_>) -> Result<(), CapacityError> {
        if g.segment_count() as usize > SEGS || g.segment_count() > u32::from(u16::MAX) {
            return Err(CapacityError::Segments {
                graph: g.segment_count(),
                capacity: SEGS,
            });
        }
        if g.landmarks()
            .is_some_and(|l| l.metric() != RouteMetric::Flown)
        {
            return Err(CapacityError::LandmarkMetric);
        }
        if self.cfg.n_t == 0 || !(self.cfg.alpha >= 1.0 && self.cfg.alpha.is_finite()) {
            return Err(CapacityError::Config);
        }
        let c = &self.cfg;
        if c.motion == Motion::Physical
            && (c.dt_ms == 0
                || c.max_speed_cm_s == 0
                || c.contingent_after_s < c.nonconforming_after_s)
        {
            return Err(CapacityError::Config);
        }
        self.ticks_per_step = match c.reservation {
            Reservation::WholePath if FLIGHTS > MAX_FLIGHTS => {
                return Err(CapacityError::Flights {
                    capacity: FLIGHTS,
                    most: MAX_FLIGHTS,
                })
            }
            Reservation::WholePath => 0,
            Reservation::TimeWindows { tick_ms, .. } => {
                if !cfg!(feature = "time-windows")
                    || WINDOWS == 0
                    || STATES == 0
                    || c.motion != Motion::Physical
                    || tick_ms == 0
                    || c.dt_ms % tick_ms != 0
                {
                    return Err(CapacityError::TimeWindows);
                }
                c.dt_ms / tick_ms
            }
        };
        match (&mut self.work, c.reservation) {
            (Work::Path(_), Reservation::WholePath)
            | (Work::Time(_), Reservation::TimeWindows { .. }) => {}
            (w, Reservation::WholePath) => w.become_path(),
            (w, Reservation::TimeWindows { .. }) => w.become_time(),
        }
        if let Work::Time(t) = &mut self.work {
            t.table.clear();
        }
        self.k = 0;
        self.owner = [0; SEGS];
        self.closures = [0; SEGS];
        self.flights = [Self::NO_FLIGHT; FLIGHTS];
        self.paths_end = 0;
        self.queue.clear();
        self.arrivals = 0;
        self.restoring = (0, 0);
        self.restoring_windows = (0, 0, 0);
        self.graph_crc = Some(g.header().crc);
        self.segments = g.segment_count();
        Ok(())
    }

    fn check_graph(&self, g: &GraphView<'_>) -> Result<(), CommandError> {
        if self.graph_crc == Some(g.header().crc) {
            Ok(())
        } else {
            Err(CommandError::WrongGraph)
        }
    }

    /// The current step.
    pub fn now(&self) -> Tick {
        self.k
    }

    /// The settings.
    pub fn config(&self) -> &Config {
        &self.cfg
    }

    /// The flights in the airspace (or arrived and not yet fully released).
    pub fn flights(&self) -> impl Iterator<Item = &Flight> {
        self.flights.iter().flatten()
    }

    /// The flight of a UAS.
    pub fn flight(&self, uas: UasId) -> Option<&Flight> {
        self.flights().find(|f| f.request.uas == uas)
    }

    /// Flight `f`'s path, start and goal included (empty for a flight of another
    /// supervisor).
    pub fn path(&self, f: &Flight) -> &[Seg] {
        path_in(&self.paths, f)
    }

    /// Path segments the flights hold in the store, of `POOL`.
    pub fn paths_held(&self) -> usize {
        paths_held(&self.flights, self.restoring)
    }

    /// Room for a path of `len` segments at the store's end, after packing the flights' paths
    /// down if the end lacks it; `None` (nothing changed but the packing) if the store
    /// cannot hold it.
    fn room_for(&mut self, len: usize) -> Option<u16> {
        if usize::from(self.paths_end) + len > POOL {
            self.pack_paths();
        }
        let at = usize::from(self.paths_end);
        if at + len > POOL {
            return None;
        }
        self.paths_end = (at + len) as u16;
        Some(at as u16)
    }

    /// Moves every flight's run down to the start of the store, in store order, closing the
    /// gaps finished flights left: O(FLIGHTS^2 + POOL), once in a while (the store's end
    /// moves only up between packings).
    fn pack_paths(&mut self) {
        let restoring = self.restoring;
        // Runs are disjoint; each moves down to `end`, lowest first, so a forward copy
        // never overwrites a run not yet moved. `floor`: runs that started below it moved.
        let (mut floor, mut end) = (0usize, 0usize);
        loop {
            let mut lowest: Option<(usize, usize)> = None;
            for (i, f) in self.flights.iter().enumerate() {
                if let Some(f) = f {
                    let a = usize::from(f.at);
                    if a >= floor && lowest.is_none_or(|(b, _)| a < b) {
                        lowest = Some((a, i));
                    }
                }
            }
            let Some((a, i)) = lowest else { break };
            let Some(Some(f)) = self.flights.get_mut(i) else {
                break;
            };
            let n = usize::from(extent(f, i, restoring));
            for j in 0..n {
                let v = self.paths.get(a + j).copied().unwrap_or(0);
                if let Some(d) = self.paths.get_mut(end + j) {
                    *d = v;
                }
            }
            f.at = end as u16;
            floor = a + 1;
            end += n;
        }
        self.paths_end = end as u16;
    }

    /// Requests waiting for a path, in the order they will be retried.
    pub fn waiting(&self) -> impl Iterator<Item = &Request> {
        self.queue.iter().map(|w| &w.request)
    }

    /// The flight holding a segment, if any (W-bar; reserving in time: the flight whose
    /// window covers the current step's tick).
    pub fn owner_of(&self, s: Seg) -> Option<UasId> {
        let o = match &self.work {
            Work::Path(_) => self.owner.get(usize::from(s)).copied().unwrap_or(0) & OWNER_MASK,
            Work::Time(t) => {
                let now = self.ticks(self.k);
                t.table
                    .windows(s)
                    .find(|w| w.start <= now && now < w.end)
                    .map_or(0, |w| w.owner)
            }
        };
        self.uas_of_tag(o)
    }

    /// The UAS of the flight an owner tag names (slot + 1; 0 names none).
    fn uas_of_tag(&self, tag: u8) -> Option<UasId> {
        self.flights
            .get(usize::from(tag).checked_sub(1)?)
            .and_then(Option::as_ref)
            .map(|f| f.request.uas)
    }

    /// Whether a segment is closed (removed from V).
    pub fn is_closed(&self, s: Seg) -> bool {
        self.owner
            .get(usize::from(s))
            .is_some_and(|o| o & CLOSED_BIT != 0)
    }

    /// How many closures cover a segment (0: open).
    pub fn closures_of(&self, s: Seg) -> u8 {
        self.closures.get(usize::from(s)).copied().unwrap_or(0)
    }

    /// Whether a segment is accessible (in W): neither held (reserving in time: at the
    /// current step) nor closed.
    pub fn is_accessible(&self, s: Seg) -> bool {
        match &self.work {
            Work::Path(_) => accessible(&self.owner, s),
            Work::Time(_) => !self.is_closed(s) && self.owner_of(s).is_none(),
        }
    }

    /// Whether `k` is a release step: `k mod N_T == 0` or `k` in T_check.
    pub fn is_release_step(&self, k: Tick) -> bool {
        k.checked_rem(self.cfg.n_t) == Some(0) || self.flights().any(|f| f.t_check == k)
    }

    /// The first release step after the current one: the next multiple of N_T or the
    /// nearest later T_check, whichever comes first (`None` past the end of time).
    pub fn next_release_step(&self) -> Option<Tick> {
        let n_t = self.cfg.n_t.max(1);
        let periodic = (self.k / n_t)
            .checked_add(1)
            .and_then(|m| m.checked_mul(n_t));
        let check = self
            .flights()
            .map(|f| f.t_check)
            .filter(|&t| t > self.k)
            .min();
        match (periodic, check) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        }
    }

    fn slot_of(&self, uas: UasId) -> Option<usize> {
        self.flights
            .iter()
            .position(|f| f.as_ref().is_some_and(|f| f.request.uas == uas))
    }

    /// A request arrives (at the current step). Tried at once; see the module docs.
    pub fn submit(
        &mut self,
        g: &GraphView<'_>,
        req: Request,
    ) -> Result<RequestReply, CommandError> {
        self.check_graph(g)?;
        if req.submitted > self.k {
            return Ok(RequestReply::Rejected(Rejected::SubmittedInFuture));
        }
        if self.slot_of(req.uas).is_some() || self.queue.iter().any(|w| w.request.uas == req.uas) {
            return Ok(RequestReply::Rejected(Rejected::DuplicateUas));
        }
        if self.cfg.motion == Motion::Physical && req.speed_cm_s > self.cfg.max_speed_cm_s {
            return Ok(RequestReply::Rejected(Rejected::SpeedAboveMax));
        }
        let w = Waiting {
            request: req,
            seq: self.arrivals,
        };
        // Waiting requests are sorted by (submission step, arrival): the first is the earliest.
        let key = |w: &Waiting| (w.request.submitted, w.seq);
        if self.cfg.queue == QueuePolicy::Strict
            && self.queue.first().is_some_and(|q| key(q) < key(&w))
        {
            // An earlier request still waits: this one waits behind it.
            return Ok(self.enqueue(w));
        }
        match self.try_allocate(g, req) {
            Ok((t_max, t_check, len)) => Ok(RequestReply::Allocated {
                t_max,
                t_check,
                len,
            }),
            // A full flight table is refused at once (FlightsFull: retry later); only a
            // request that lacks a path waits for one.
            // A wait of 0 steps is no wait: refused at once, as the hello's `max_wait: 0`
            // tells the host.
            Err(r) if waits_for_a_path(r) && self.cfg.no_path.max_wait() == 0 => {
                Ok(RequestReply::Rejected(r))
            }
            Err(r) if waits_for_a_path(r) => Ok(self.enqueue(w)),
            Err(r) => Ok(RequestReply::Rejected(r)),
        }
    }

    /// Queues `w` after every earlier request; refused when the queue is full.
    fn enqueue(&mut self, w: Waiting) -> RequestReply {
        let key = |w: &Waiting| (w.request.submitted, w.seq);
        let at = self
            .queue
            .iter()
            .position(|q| key(q) > key(&w))
            .unwrap_or(self.queue.len());
        if self.queue.insert(at, w).is_err() {
            return RequestReply::Rejected(Rejected::QueueFull);
        }
        self.arrivals = self.arrivals.wrapping_add(1);
        RequestReply::Queued
    }

    /// A* and reservation; on any error nothing changed.
    fn try_allocate(
        &mut self,
        g: &GraphView<'_>,
        req: Request,
    ) -> Result<(Tick, Tick, u16), Rejected> {
        let slot = self
            .flights
            .iter()
            .position(Option::is_none)
            .ok_or(Rejected::FlightsFull)?;
        let mut path: Vec<Seg, PATH> = Vec::new();
        let owner = &self.owner;
        let mut planned_ticks = 0;
        match &mut self.work {
            Work::Path(scratch) => match scratch.search(
                g,
                req.start,
                req.goal,
                |s| accessible(owner, s),
                self.cfg.search_budget,
                &mut path,
            ) {
                Ok(_) => {}
                Err(SearchError::NoPath) => return Err(Rejected::NoPath),
                // A held start or goal may free up later: treat like no path now.
                Err(SearchError::Inaccessible(End::Start | End::Goal)) if !self.closed_end(req) => {
                    return Err(Rejected::NoPath)
                }
                Err(e) => return Err(Rejected::Search(e)),
            },
            Work::Time(t) => {
                let ask = time_ask(&self.cfg, self.k, self.ticks_per_step, req)?;
                let open = |s: Seg| {
                    owner
                        .get(usize::from(s))
                        .is_some_and(|o| o & CLOSED_BIT == 0)
                };
                let plan = match t.sipp.search::<WINDOWS, PATH>(
                    g,
                    &t.table,
                    &ask,
                    open,
                    self.cfg.search_budget,
                ) {
                    Ok(p) => p,
                    Err(SippError::NoPlan) => return Err(Rejected::NoPath),
                    Err(SippError::NotASegment) => {
                        let end = if u32::from(ask.start) >= self.segments {
                            End::Start
                        } else {
                            End::Goal
                        };
                        return Err(Rejected::Search(SearchError::NotASegment(end)));
                    }
                    Err(e) => return Err(Rejected::Plan(e)),
                };
                // A plan the wire cannot tell (a gap or a window over 65 535 ticks) is no
                // plan.
                let mut prev = ask.now;
                for (_, a, b) in plan.windows(0) {
                    if a.saturating_sub(prev) > u32::from(u16::MAX)
                        || b.saturating_sub(a) > u32::from(u16::MAX)
                    {
                        return Err(Rejected::NoPath);
                    }
                    prev = a;
                }
                // Checked before the windows are held: `room_for` below then finds the room.
                if paths_held(&self.flights, self.restoring) + plan.path.len() > POOL {
                    return Err(Rejected::PathsFull);
                }
                let tag = slot as u8 + 1;
                match t.table.reserve(tag, plan.windows(0)) {
                    Ok(()) => {}
                    Err(crate::reservations::ReserveError::PoolFull { .. }) => {
                        return Err(Rejected::WindowsFull)
                    }
                    // SIPP plans around every held window: a conflict cannot happen.
                    Err(_) => return Err(Rejected::NoPath),
                }
                let arrival = plan.arrive.last().copied().unwrap_or(ask.now);
                planned_ticks = arrival.saturating_add(1).saturating_sub(ask.now);
                path = plan.path;
            }
        }
        let len = path.len() as u16;
        let (speed_cm_s, length_m, t_max) = match self.cfg.motion {
            Motion::Paper => (0, 0.0, libm::ceilf(self.cfg.alpha * f32::from(len)) as Tick),
            Motion::Physical => {
                let v = match req.speed_cm_s {
                    0 => self.cfg.max_speed_cm_s,
                    v => v,
                };
                let length = motion::length_m(g, &path);
                let t = match &self.work {
                    Work::Path(_) => {
                        motion::t_max_steps(length, cm_s(v), self.dt_s(), self.cfg.alpha)
                    }
                    // Rule 1 on the plan: alpha times the steps to the planned arrival,
                    // ground delay and hovering included.
                    Work::Time(_) => libm::ceilf(
                        self.cfg.alpha * planned_ticks as f32 / self.ticks_per_step.max(1) as f32,
                    ) as Tick,
                };
                (v, length, t.max(1))
            }
        };
        let t_check = self.k.saturating_add(t_max);
        // Nothing is held yet under the whole-path lock; reserving in time, the room was
        // checked before the windows were.
        let Some(at) = self.room_for(path.len()) else {
            return Err(Rejected::PathsFull);
        };
        write_run(&mut self.paths, usize::from(at), &path);
        if matches!(self.work, Work::Path(_)) {
            reserve(&mut self.owner, slot, &path);
        }
        if let Some(f) = self.flights.get_mut(slot) {
            *f = Some(Flight {
                request: req,
                at,
                len,
                completed: 0,
                released: 0,
                t_alloc: self.k,
                t_max,
                t_check,
                speed_cm_s,
                length_m,
                reported_m: 0.0,
                flags: 0,
            });
        }
        Ok((t_max, t_check, len))
    }

    /// The windows a flight holds, in path order: `(segment, start, end)` in ticks of
    /// [`Reservation::TimeWindows`]'s `tick_ms` (empty under the whole-path lock, where the
    /// path is held from allocation until its release). A window that has left the pool (its
    /// headway passed) is skipped; [`Supervisor::window_of`] tells them by position.
    pub fn windows_of(&self, uas: UasId) -> impl Iterator<Item = (Seg, Tick, Tick)> + '_ {
        let n = self.flight(uas).map_or(0, |f| usize::from(f.len));
        (0..n).filter_map(move |i| self.window_of(uas, i))
    }

    /// The window a flight holds on path position `i`, `None` once it has left the pool
    /// (or with no such flight or position, or under the whole-path lock).
    pub fn window_of(&self, uas: UasId, i: usize) -> Option<(Seg, Tick, Tick)> {
        let slot = self.slot_of(uas)?;
        let f = self.flights.get(slot)?.as_ref()?;
        self.window_at(slot as u8 + 1, path_in(&self.paths, f), i)
    }

    /// Flight `tag`'s window on `path[i]`: the `n`-th of its windows there for the `n`-th
    /// visit (a plan may pass a segment twice).
    fn window_at(&self, tag: u8, path: &[Seg], i: usize) -> Option<(Seg, Tick, Tick)> {
        let Work::Time(t) = &self.work else {
            return None;
        };
        let s = *path.get(i)?;
        let visit = path.get(..i)?.iter().filter(|&&x| x == s).count();
        // Windows leave the pool in time order (the passed ones first), so the visits
        // whose windows are gone are the first ones.
        let visits = path.iter().filter(|&&x| x == s).count();
        let held = t.table.windows(s).filter(|w| w.owner == tag).count();
        let gone = visits.saturating_sub(held);
        t.table
            .windows(s)
            .filter(|w| w.owner == tag)
            .nth(visit.checked_sub(gone)?)
            .map(|w| (s, w.start, w.end))
    }

    /// Ticks kept between two flights' windows (reservations in time; 0 otherwise).
    fn headway_ticks(&self) -> Tick {
        match self.cfg.reservation {
            Reservation::WholePath => 0,
            Reservation::TimeWindows { headway_ticks, .. } => headway_ticks,
        }
    }

    /// Step `k` in ticks of the windows (reservations in time; 0 under the whole-path
    /// lock).
    pub fn ticks(&self, k: Tick) -> Tick {
        k.saturating_mul(self.ticks_per_step)
    }

    fn closed_end(&self, req: Request) -> bool {
        let closed = |s: u32| u16::try_from(s).is_ok_and(|s| self.is_closed(s));
        closed(req.start) || closed(req.goal)
    }

    /// The flight of `uas`, if it is still flying.
    fn flying_mut(&mut self, uas: UasId) -> Result<&mut Flight, CommandError> {
        flying_mut(&mut self.flights, uas)
    }

    /// A flight reports the number of its path segments completed.
    pub fn progress(&mut self, uas: UasId, completed: u16) -> Result<(), CommandError> {
        let f = self.flying_mut(uas)?;
        let len = f.len;
        if completed < f.completed {
            return Err(CommandError::Backwards {
                completed: f.completed,
            });
        }
        if completed > len {
            return Err(CommandError::BeyondPath { len });
        }
        f.completed = completed;
        Ok(())
    }

    /// A flight reports how far along its path it is, metres (physical motion; in the paper's
    /// it only counts segments): the segments it has left count as completed
    /// ([`motion::completed_at`]). Never backwards.
    pub fn progress_m(
        &mut self,
        g: &GraphView<'_>,
        uas: UasId,
        metres: f32,
    ) -> Result<(), CommandError> {
        self.check_graph(g)?;
        if !(metres.is_finite() && metres >= 0.0) {
            return Err(CommandError::BadDistance);
        }
        let f = flying_mut(&mut self.flights, uas)?;
        let completed = motion::completed_at(g, path_in(&self.paths, f), metres);
        if metres < f.reported_m || completed < f.completed {
            return Err(CommandError::Backwards {
                completed: f.completed,
            });
        }
        f.reported_m = metres;
        f.completed = completed;
        Ok(())
    }

    /// A flight reports the segment it is in: every segment before it on the path counts as
    /// completed. The segment must lie on the path at or after the last reported position.
    pub fn progress_at(&mut self, uas: UasId, segment: u32) -> Result<(), CommandError> {
        let f = self.flight(uas).ok_or(CommandError::UnknownFlight)?;
        if f.done() {
            return Err(CommandError::NotFlying);
        }
        if segment >= self.segments {
            return Err(CommandError::NotASegment(segment));
        }
        let from = usize::from(f.completed);
        let ahead = path_in(&self.paths, f).get(from..).unwrap_or(&[]);
        let Some(i) = ahead.iter().position(|&s| u32::from(s) == segment) else {
            // On the path but behind: backwards; elsewhere: not on the path.
            let behind = path_in(&self.paths, f)
                .iter()
                .take(from)
                .any(|&s| u32::from(s) == segment);
            return Err(if behind {
                CommandError::Backwards {
                    completed: f.completed,
                }
            } else {
                CommandError::NotOnPath(segment)
            });
        };
        self.progress(uas, (from + i) as u16)
    }

    /// A flight reached its goal: every segment counts as completed and leaves W-bar at the
    /// next release.
    pub fn arrived(&mut self, uas: UasId) -> Result<(), CommandError> {
        let f = self.flying_mut(uas)?;
        f.completed = f.len;
        f.flags |= Flight::DONE;
        Ok(())
    }

    /// A flight or a waiting request is withdrawn: its segments return to W at once.
    pub fn cancel(&mut self, uas: UasId) -> Result<(), CommandError> {
        if let Some(i) = self.queue.iter().position(|w| w.request.uas == uas) {
            remove_at(&mut self.queue, i);
            return Ok(());
        }
        let slot = self.slot_of(uas).ok_or(CommandError::UnknownFlight)?;
        let _ = self.free_slot(slot);
        Ok(())
    }

    fn free_slot(&mut self, slot: usize) -> usize {
        let mut freed = 0;
        if let Some(Some(f)) = self.flights.get(slot) {
            freed = match &mut self.work {
                Work::Path(_) => {
                    usize::from(release(&mut self.owner, slot, path_in(&self.paths, f)))
                }
                Work::Time(t) => t.table.release(slot as u8 + 1, path_in(&self.paths, f)),
            };
        }
        if let Some(f) = self.flights.get_mut(slot) {
            *f = None;
        }
        freed
    }

    /// Whether nothing happened since attach: step 0, no flight, no waiting request, no
    /// closure. Only then is a restore started ([`Supervisor::restore_clock`]).
    pub fn is_fresh(&self) -> bool {
        self.k == 0
            && self.flights.iter().all(Option::is_none)
            && self.queue.is_empty()
            && self.closures.iter().all(|&c| c == 0)
    }

    /// Restoring after a restart, first step: the clock back to `k` (its release step, if
    /// it is one, counts as run). Refused unless [`Supervisor::is_fresh`]. Then closures
    /// ([`Supervisor::close`]), flights ([`Supervisor::restore_flight`]) and waiting requests
    /// ([`Supervisor::restore_waiting`]) go back in.
    pub fn restore_clock(&mut self, k: Tick) -> Result<(), RestoreError> {
        if !self.is_fresh() {
            return Err(RestoreError::NotFresh);
        }
        self.k = k;
        Ok(())
    }

    /// Puts a flight back in `slot` as it stood, with the first part of its path of `len`
    /// segments (the rest follows in [`Supervisor::restore_path`] calls, nothing else until
    /// it is whole): the segments it had not released (`path[released..]`) are held again (a
    /// closed one stays closed). Checked first, so a refusal changes nothing: the slot free,
    /// the UAS new, the path a walk along the graph's edges from the request's start (to its
    /// goal, once whole) within the capacity, `released <= completed <= len`, `t_check =
    /// t_alloc + t_max`, allocation and submission not after the clock, the speed within the
    /// maximum, and no segment to hold held by another flight.
    pub fn restore_flight(
        &mut self,
        g: &GraphView<'_>,
        slot: usize,
        req: Request,
        (path, len): (&[Seg], u16),
        st: Standing,
    ) -> Result<(), RestoreError> {
        self.check_graph(g).map_err(|_| RestoreError::BadPath)?;
        if !self.restore_complete() {
            return Err(RestoreError::Incomplete);
        }
        if !matches!(self.flights.get(slot), Some(None)) {
            return Err(RestoreError::SlotTaken(slot));
        }
        if self.slot_of(req.uas).is_some() || self.queue.iter().any(|w| w.request.uas == req.uas) {
            return Err(RestoreError::Duplicate);
        }
        if usize::from(len) > PATH || path.is_empty() || path.len() > usize::from(len) {
            return Err(RestoreError::BadPath);
        }
        let physical = self.cfg.motion == Motion::Physical;
        let fields_ok = st.released <= st.completed
            && st.completed <= len
            && st.t_alloc.checked_add(st.t_max) == Some(st.t_check)
            && st.t_alloc <= self.k
            && req.submitted <= st.t_alloc
            && (!physical || req.speed_cm_s <= self.cfg.max_speed_cm_s)
            && st.reported_m.is_finite()
            && st.reported_m >= 0.0
            && (!st.done || st.completed == len);
        if !fields_ok {
            return Err(RestoreError::BadField);
        }
        if path.first().map(|&s| u32::from(s)) != Some(req.start) {
            return Err(RestoreError::BadPath);
        }
        let mut f = Flight {
            request: req,
            // Placed when its first part is stored (`extend_restored`).
            at: 0,
            len: 0,
            completed: st.completed,
            released: st.released,
            t_alloc: st.t_alloc,
            t_max: st.t_max,
            t_check: st.t_check,
            speed_cm_s: match (self.cfg.motion, req.speed_cm_s) {
                (Motion::Paper, _) => 0,
                (Motion::Physical, 0) => self.cfg.max_speed_cm_s,
                (Motion::Physical, v) => v,
            },
            length_m: 0.0,
            reported_m: st.reported_m,
            flags: 0,
        };
        f.set_conformance(st.conformance);
        if st.done {
            f.flags |= Flight::DONE;
        }
        if st.overdue {
            f.flags |= Flight::OVERDUE;
        }
        if st.conflict {
            f.flags |= Flight::CONFLICT;
        }
        self.extend_restored(g, slot, f, path, len)
    }

    /// More of the path of the flight restored last ([`Supervisor::restore_flight`]), checked
    /// as its first part was.
    pub fn restore_path(
        &mut self,
        g: &GraphView<'_>,
        uas: UasId,
        more: &[Seg],
    ) -> Result<(), RestoreError> {
        self.check_graph(g).map_err(|_| RestoreError::BadPath)?;
        let (tag, len) = self.restoring;
        let slot = usize::from(tag).wrapping_sub(1);
        let Some(Some(f)) = self.flights.get(slot).filter(|_| tag != 0) else {
            return Err(RestoreError::Incomplete);
        };
        if f.request.uas != uas {
            return Err(RestoreError::Incomplete);
        }
        let f = f.clone();
        self.extend_restored(g, slot, f, more, len)
    }

    /// Whether no restored flight waits for the rest of its path or of its windows.
    pub fn restore_complete(&self) -> bool {
        self.restoring.0 == 0 && self.restoring_windows.0 == 0
    }

    /// Reserving in time: the windows of the flight restored last (its path whole) for its
    /// next path positions, from position 0 on, as the wire gives them: `(after, ticks)`,
    /// the start `after` ticks after the previous window's start (the first: after the
    /// allocation step's tick) and `ticks` long, or `(0, 0)` for a window that had left the
    /// pool. Checked first, so a refusal changes nothing: positions within the path, no
    /// window overlapping another flight's ([`RestoreError::Held`]) or one of its own, room
    /// in the pool. Until every position has its window nothing else is restored.
    pub fn restore_windows(
        &mut self,
        uas: UasId,
        windows: impl Iterator<Item = (Tick, Tick)> + Clone,
    ) -> Result<(), RestoreError> {
        let (tag, next, prev) = self.restoring_windows;
        let slot = usize::from(tag).wrapping_sub(1);
        let Some(Some(f)) = self.flights.get(slot).filter(|_| tag != 0) else {
            return Err(RestoreError::Incomplete);
        };
        let n = windows.clone().count();
        let at = usize::from(next);
        if f.request.uas != uas || n == 0 || at + n > usize::from(f.len) {
            return Err(RestoreError::Incomplete);
        }
        // Decoded first: a gap that overflows, or an empty window with a gap, is refused.
        let mut last = prev;
        for (after, ticks) in windows.clone() {
            match (after, ticks) {
                (0, 0) => {}
                (_, 0) => return Err(RestoreError::BadField),
                _ => {
                    last = last.checked_add(after).ok_or(RestoreError::BadField)?;
                    last.checked_add(ticks).ok_or(RestoreError::BadField)?;
                }
            }
        }
        let path = path_in(&self.paths, f).get(at..at + n).unwrap_or(&[]);
        let wanted = path
            .iter()
            .zip(windows)
            .scan(prev, |p, (&s, (after, ticks))| {
                if ticks == 0 {
                    return Some(None);
                }
                *p = p.saturating_add(after);
                Some(Some((s, *p, p.saturating_add(ticks))))
            })
            .flatten();
        let own = tag as u8;
        let Work::Time(t) = &mut self.work else {
            return Err(RestoreError::Incomplete);
        };
        match t.table.reserve(own, wanted) {
            Ok(()) => {}
            Err(ReserveError::Conflict { segment, held }) if held.owner != own => {
                let by = self.uas_of_tag(held.owner).unwrap_or(0);
                return Err(RestoreError::Held { segment, by });
            }
            Err(ReserveError::PoolFull { needed, free }) => {
                return Err(RestoreError::PoolFull { needed, free })
            }
            Err(ReserveError::NotASegment(_)) => return Err(RestoreError::BadPath),
            Err(_) => return Err(RestoreError::BadField),
        }
        let next = at + n;
        self.restoring_windows = if next == usize::from(f.len) {
            (0, 0, 0)
        } else {
            (tag, next as u16, last)
        };
        Ok(())
    }

    /// Flight `f` (in `slot` or about to be) with `more` appended to its path of `len` when
    /// whole: checked, then its new segments held and `f` stored.
    fn extend_restored(
        &mut self,
        g: &GraphView<'_>,
        slot: usize,
        mut f: Flight,
        more: &[Seg],
        len: u16,
    ) -> Result<(), RestoreError> {
        let at = usize::from(f.len);
        if at + more.len() > usize::from(len) || more.is_empty() {
            return Err(RestoreError::Incomplete);
        }
        let edge = |a: Seg, b: Seg| g.successors(u32::from(a)).any(|t| t == u32::from(b));
        let mut prev = path_in(&self.paths, &f).last().copied();
        let follows = more.iter().all(|&b| {
            let ok = prev.is_none_or(|a| edge(a, b));
            prev = Some(b);
            ok
        });
        let whole = at + more.len() == usize::from(len);
        if !follows
            || more.iter().any(|&s| u32::from(s) >= self.segments)
            || (whole && more.last().map(|&s| u32::from(s)) != Some(f.request.goal))
        {
            return Err(RestoreError::BadPath);
        }
        let own = slot as u8 + 1;
        // Reserving in time a flight holds windows, restored next, not segments.
        let in_time = matches!(self.work, Work::Time(_));
        let held = more
            .iter()
            .enumerate()
            .filter(|&(i, _)| !in_time && at + i >= usize::from(f.released))
            .map(|(_, &s)| s);
        for s in held.clone() {
            let tag = self.owner.get(usize::from(s)).copied().unwrap_or(0) & OWNER_MASK;
            if tag != 0 && tag != own {
                let by = self.uas_of_tag(tag).unwrap_or(0);
                return Err(RestoreError::Held { segment: s, by });
            }
        }
        if at == 0 {
            // The flight's first part: its whole run is taken now (the last refusal, so a
            // refused part changes nothing), and later packings keep it whole.
            f.at = self
                .room_for(usize::from(len))
                .ok_or(RestoreError::PathsFull)?;
        }
        write_run(&mut self.paths, usize::from(f.at) + at, more);
        f.len += more.len() as u16;
        for s in held {
            if let Some(o) = self.owner.get_mut(usize::from(s)) {
                *o = (*o & CLOSED_BIT) | own;
            }
        }
        if whole && self.cfg.motion == Motion::Physical {
            f.length_m = motion::length_m(g, path_in(&self.paths, &f));
        }
        self.restoring = if whole { (0, 0) } else { (u16::from(own), len) };
        if whole && in_time {
            self.restoring_windows = (u16::from(own), 0, self.ticks(f.t_alloc));
        }
        if let Some(s) = self.flights.get_mut(slot) {
            *s = Some(f);
        }
        Ok(())
    }

    /// Puts a waiting request back, after those restored before it (restore them in the
    /// order they waited). Refused for a UAS already known, a submission after the clock or
    /// a full queue.
    pub fn restore_waiting(&mut self, req: Request) -> Result<(), RestoreError> {
        if !self.restore_complete() {
            return Err(RestoreError::Incomplete);
        }
        if self.slot_of(req.uas).is_some() || self.queue.iter().any(|w| w.request.uas == req.uas) {
            return Err(RestoreError::Duplicate);
        }
        let physical = self.cfg.motion == Motion::Physical;
        let in_order = self
            .queue
            .last()
            .is_none_or(|w| w.request.submitted <= req.submitted);
        if req.submitted > self.k
            || !in_order
            || (physical && req.speed_cm_s > self.cfg.max_speed_cm_s)
        {
            return Err(RestoreError::BadField);
        }
        let w = Waiting {
            request: req,
            seq: self.arrivals,
        };
        self.queue.push(w).map_err(|_| RestoreError::QueueFull)?;
        self.arrivals = self.arrivals.wrapping_add(1);
        Ok(())
    }

    /// The slot a UAS's flight is in (the order flights are handled in at a step).
    pub fn slot_of_uas(&self, uas: UasId) -> Option<usize> {
        self.slot_of(uas)
    }

    /// Closes segments (an anomaly): they leave V until reopened as often as they were
    /// closed. An id listed twice counts once. Every flight whose remaining path crosses a
    /// newly closed segment gets a [`Event::PathBlocked`] naming the first closed segment
    /// ahead. On any error (an id outside the graph, [`MAX_CLOSURES`]) nothing changed.
    pub fn close(
        &mut self,
        segments: &[u32],
        out: &mut impl Outbox,
    ) -> Result<AreaReport, CommandError> {
        self.set_closed(unique(segments), |s| segments.contains(&s), true, out)
    }

    /// Ends one closure of each segment (an id listed twice counts once); a segment is open
    /// again when no closure covers it. Reopening an open segment does nothing.
    pub fn reopen(
        &mut self,
        segments: &[u32],
        out: &mut impl Outbox,
    ) -> Result<AreaReport, CommandError> {
        self.set_closed(unique(segments), |s| segments.contains(&s), false, out)
    }

    /// `ids` without repeats; `member` tells whether an id is among them.
    fn set_closed(
        &mut self,
        ids: impl Iterator<Item = u32> + Clone,
        member: impl Fn(u32) -> bool,
        close: bool,
        out: &mut impl Outbox,
    ) -> Result<AreaReport, CommandError> {
        // Check every id first so a bad one changes nothing.
        for s in ids.clone() {
            let Some(&count) = self.closures.get(s as usize).filter(|_| s < self.segments) else {
                return Err(CommandError::NotASegment(s));
            };
            if close && count == MAX_CLOSURES {
                return Err(CommandError::ClosureLimit(s));
            }
        }
        let mut changed = 0;
        for s in ids {
            let i = s as usize;
            let (Some(c), Some(o)) = (self.closures.get_mut(i), self.owner.get_mut(i)) else {
                continue;
            };
            let was = *c > 0;
            *c = if close {
                c.saturating_add(1)
            } else {
                c.saturating_sub(1)
            };
            if *c > 0 {
                *o |= CLOSED_BIT;
            } else {
                *o &= OWNER_MASK;
            }
            changed += u32::from(was != (*c > 0));
        }
        let mut lost_events = 0;
        if close && changed > 0 {
            // Newly closed: in this closure and covered by nothing else.
            let newly = |s: Seg| member(u32::from(s)) && self.closures_of(s) == 1;
            for f in self.flights.iter().flatten().filter(|f| !f.done()) {
                let ahead = path_in(&self.paths, f)
                    .get(usize::from(f.completed)..)
                    .unwrap_or(&[]);
                if !ahead.iter().any(|&s| newly(s)) {
                    continue;
                }
                if let Some(&segment) = ahead.iter().find(|&&s| self.is_closed(s)) {
                    let e = Event::PathBlocked {
                        uas: f.request.uas,
                        segment,
                    };
                    lost_events += u32::from(out.push(e).is_err());
                }
            }
        }
        Ok(AreaReport {
            changed,
            lost_events,
        })
    }

    /// Closes every segment whose centre lies in the box `[min, max]` (metres, bounds
    /// inclusive), as [`Supervisor::close`] does. A NaN bound or a minimum above its maximum
    /// is refused ([`CommandError::BadBox`]).
    pub fn close_box(
        &mut self,
        g: &GraphView<'_>,
        min: [f32; 3],
        max: [f32; 3],
        out: &mut impl Outbox,
    ) -> Result<AreaReport, CommandError> {
        self.box_closure(g, min, max, true, out)
    }

    /// Ends one closure of every segment whose centre lies in the box `[min, max]`, as
    /// [`Supervisor::reopen`] does.
    pub fn reopen_box(
        &mut self,
        g: &GraphView<'_>,
        min: [f32; 3],
        max: [f32; 3],
        out: &mut impl Outbox,
    ) -> Result<AreaReport, CommandError> {
        self.box_closure(g, min, max, false, out)
    }

    fn box_closure(
        &mut self,
        g: &GraphView<'_>,
        min: [f32; 3],
        max: [f32; 3],
        close: bool,
        out: &mut impl Outbox,
    ) -> Result<AreaReport, CommandError> {
        self.check_graph(g)?;
        // A NaN bound compares as neither less nor equal.
        let ordered = |(lo, hi): (&f32, &f32)| {
            matches!(
                lo.partial_cmp(hi),
                Some(core::cmp::Ordering::Less | core::cmp::Ordering::Equal)
            )
        };
        if !min.iter().zip(&max).all(ordered) {
            return Err(CommandError::BadBox);
        }
        let inside = in_box(g, min, max);
        let ids = (0..self.segments).filter(inside.clone());
        self.set_closed(ids, |s| inside(&s), close, out)
    }

    /// Segments reserved (W-bar; reserving in time: held at the current step) and closed,
    /// over the attached graph.
    pub fn occupancy(&self) -> (u32, u32) {
        let n = self.segments as usize;
        if let Work::Time(_) = &self.work {
            return (0..self.segments).fold((0, 0), |(r, c), s| {
                let s = s as Seg;
                (
                    r + u32::from(self.owner_of(s).is_some()),
                    c + u32::from(self.is_closed(s)),
                )
            });
        }
        self.owner
            .get(..n)
            .unwrap_or(&[])
            .iter()
            .fold((0, 0), |(r, c), &o| {
                (
                    r + u32::from(o & OWNER_MASK != 0),
                    c + u32::from(o & CLOSED_BIT != 0),
                )
            })
    }

    /// Advances to step `k` and runs Algorithm 1 for it: release (Rule 2) if `k` is a release
    /// step, overdue alerts, then the waiting requests in order.
    ///
    /// The current step has already run (step 0 at [`Supervisor::attach`], which has nothing
    /// to do then): stepping to it again does nothing. A `k` beyond the next release step is
    /// refused with that step ([`CommandError::SkipsReleaseStep`]): releases, overdue alerts
    /// and retries happen at their steps or not at all, never skipped by a jump.
    pub fn step(
        &mut self,
        g: &GraphView<'_>,
        k: Tick,
        out: &mut impl Outbox,
    ) -> Result<StepReport, CommandError> {
        self.check_graph(g)?;
        let mut report = StepReport::default();
        let before = self.k;
        let release = self.advance_to(k)?;
        if matches!(self.work, Work::Time(_)) {
            return Ok(self.step_in_time(g, self.k != before, release, report, out));
        }
        if self.k != before {
            report.lost_events += self.watch_conformance(out);
        }
        if !release {
            return Ok(report);
        }
        // A release step, in phases: per flight, its travelled segments leave W-bar, an
        // overdue flight is told, a finished one frees its slot; then the waiting requests
        // are retried in submission order.
        report.released = true;
        for slot in 0..FLIGHTS {
            report.lost_events += self.release_travelled(slot, &mut report, out);
            report.lost_events += self.flag_overdue(slot, out);
            self.free_if_finished(slot);
        }
        report.lost_events += self.retry_waiting(g, &mut report, out);
        Ok(report)
    }

    /// [`Supervisor::step`] under reservations in time, after the clock moved (`moved`): at
    /// every step, late flights are re-timed or told ([`Supervisor::retime_late`]) and a
    /// finished flight returns what is left of its windows and its slot at once; at a
    /// release step, every flight's windows that have ended leave the pool and overdue
    /// flights are told; waiting requests are retried at a release step and at any step
    /// that freed windows or a slot (nothing else can give them a plan).
    fn step_in_time(
        &mut self,
        g: &GraphView<'_>,
        moved: bool,
        release: bool,
        mut report: StepReport,
        out: &mut impl Outbox,
    ) -> StepReport {
        if !moved {
            return report;
        }
        report.lost_events += self.retime_late(g, out);
        let now = self.ticks(self.k);
        let mut freed_any = false;
        for slot in 0..FLIGHTS {
            let Some(Some(f)) = self.flights.get(slot) else {
                continue;
            };
            let (uas, from, len) = (f.request.uas, f.released, f.len);
            if f.done() {
                // Landed (or at its goal): the windows it will not enter go now; the others
                // stay until their headway has passed, and then the slot is free (its tag
                // must not meet a window of its last flight).
                let ended = now.saturating_sub(self.headway_ticks());
                let tag = slot as u8 + 1;
                let (Work::Time(t), Some(Some(f))) = (&mut self.work, self.flights.get(slot))
                else {
                    continue;
                };
                let mut freed = t.table.release_after(tag, now, path_in(&self.paths, f));
                freed += t.table.expire_of(tag, ended, path_in(&self.paths, f));
                freed_any |= freed > 0;
                report.segments_released += freed as u32;
                if !t.table.holds_any(tag, path_in(&self.paths, f)) {
                    let _ = self.free_slot(slot);
                    freed_any = true;
                    report.lost_events += emit(
                        out,
                        Event::Released {
                            uas,
                            from,
                            segments: len.saturating_sub(from),
                        },
                    );
                }
                continue;
            }
            if release {
                // A window stays until its headway has passed too: a plan made now must keep
                // clear of it. The window of the segment the flight is in stays, ended or
                // not: a flight late there (and not re-timed) is still there.
                let ended = now.saturating_sub(self.headway_ticks());
                if let (Work::Time(t), Some(Some(f))) = (&mut self.work, self.flights.get(slot)) {
                    let here = usize::from(f.completed).min(usize::from(f.len).saturating_sub(1));
                    let current = path_in(&self.paths, f).get(here).copied();
                    for s in path_in(&self.paths, f).get(..here).unwrap_or(&[]) {
                        if Some(*s) != current {
                            let _ =
                                t.table
                                    .expire_of(slot as u8 + 1, ended, core::slice::from_ref(s));
                        }
                    }
                }
                report.lost_events += self.flag_overdue(slot, out);
            }
        }
        if release {
            report.released = true;
        }
        if release || freed_any {
            report.lost_events += self.retry_waiting(g, &mut report, out);
        }
        report
    }

    /// Reservations in time: the latest tick at which flight `slot`'s windows have it where
    /// it last reported (`reported_m` along the centre polyline): on a leg from centre `j`
    /// to `j + 1` the plan leaves `j` at the start of window `j + 1` and reaches `j + 1` at
    /// the end of window `j`, at a steady speed between; at a centre it hovers until it
    /// leaves. With it, the path position of that centre or of the leg's first segment.
    /// `None` without windows.
    fn planned_tick(&self, g: &GraphView<'_>, slot: usize) -> Option<(usize, Tick)> {
        let f = self.flights.get(slot)?.as_ref()?;
        let (tag, path, m) = (slot as u8 + 1, path_in(&self.paths, f), f.reported_m);
        let centre = |s: Seg| g.center(u32::from(s)).unwrap_or([0.0; 3]);
        // A report at a centre, give or take the rounding of the host's sums.
        const AT_CENTRE_M: f32 = 0.05;
        let mut along = 0.0f32;
        // Only the leg it is on is looked up: windows of segments passed may have left the
        // pool already.
        for (j, pair) in path.windows(2).enumerate() {
            let (&a, &b) = (pair.first()?, pair.get(1)?);
            let hop = metric(centre(a), centre(b));
            if m <= along + AT_CENTRE_M {
                return self
                    .window_at(tag, path, j + 1)
                    .map(|(_, leave, _)| (j, leave));
            }
            if m < along + hop {
                let (_, leave, _) = self.window_at(tag, path, j + 1)?;
                // The window it is leaving, gone when the flight is far behind: then the
                // plan had it leave `j` at the latest.
                let Some((_, _, reach)) = self.window_at(tag, path, j) else {
                    return Some((j, leave));
                };
                let part = (m - along) / hop;
                // Rounded up: a report on plan is never taken for one a tick late.
                let t = leave + libm::ceilf(part * reach.saturating_sub(leave) as f32) as Tick;
                return Some((j, t));
            }
            along += hop;
        }
        // At the goal: the plan has it there from the end of the window before it.
        let last = path.len().checked_sub(1)?;
        self.window_at(tag, path, last)
            .map(|(_, _, end)| (last, end.saturating_sub(1)))
    }

    /// Reservations in time, every step: a flight behind its plan (now later than the
    /// latest tick its windows have it where it last reported, [`Supervisor::planned_tick`])
    /// is re-timed: from the path position `j` of the centre it is at or of the leg it is on,
    /// the end of window `j` and of every later window moves as many ticks later, and the
    /// start of every window after `j`, but the start of window `j + 1` when it has begun
    /// (the flight, on the leg, may be in that segment already): the departure from centre
    /// `j` and every time after it, so the plan then has it where it is, when no
    /// other flight holds those segments then (headway included): [`Event::Retimed`]. When
    /// another does, the flight keeps its windows and is told which flight is in the way
    /// ([`Event::Conflict`], once until a re-timing succeeds), and its lateness is judged as
    /// under the whole-path lock (Nonconforming past `nonconforming_after_s`, Contingent past
    /// `contingent_after_s`). Returns the events lost.
    fn retime_late(&mut self, g: &GraphView<'_>, out: &mut impl Outbox) -> u32 {
        let now = self.ticks(self.k);
        let Reservation::TimeWindows {
            tick_ms,
            headway_ticks,
        } = self.cfg.reservation
        else {
            return 0;
        };
        let (tol, cont) = (
            self.cfg.nonconforming_after_s as f32,
            self.cfg.contingent_after_s as f32,
        );
        let mut lost = 0;
        for slot in 0..FLIGHTS {
            let Some(Some(f)) = self.flights.get(slot) else {
                continue;
            };
            if f.done() {
                continue;
            }
            let Some((i, planned)) = self.planned_tick(g, slot) else {
                continue;
            };
            let tag = slot as u8 + 1;
            let (uas, was) = (f.request.uas, f.conformance());
            let mut late = now.saturating_sub(planned);
            // Its window there is gone only for a flight that left the pool's bookkeeping
            // behind (it is past the position); nothing to move then.
            if late > 0 && self.window_at(tag, path_in(&self.paths, f), i).is_some() {
                let mut moves: Vec<(Seg, Tick, Tick, Tick), PATH> = Vec::new();
                for j in i..usize::from(f.len) {
                    if let Some((s, a, b)) = self.window_at(tag, path_in(&self.paths, f), j) {
                        // The flight is in segment `i` or, on the leg from centre `i` past
                        // its middle, in segment `i + 1`, whose window began when the plan
                        // had it leave `i`: those windows keep their start (the next one
                        // only if begun). Moving it later would leave the flight in a
                        // segment before its window, where another flight's may be held.
                        // Later windows it cannot be in yet: they move whole (and stay
                        // apart from its earlier windows of the same segment).
                        let keep = j == i || (j == i + 1 && a <= now);
                        let start = if keep { a } else { a.saturating_add(late) };
                        let _ = moves.push((s, a, start, b.saturating_add(late)));
                    }
                }
                let Work::Time(t) = &mut self.work else {
                    return lost;
                };
                match t.table.retime(tag, &moves, headway_ticks) {
                    Ok(()) => {
                        let (from, ticks) = (i as u16, late);
                        late = 0;
                        lost += emit(out, Event::Retimed { uas, from, ticks });
                        if let Some(Some(f)) = self.flights.get_mut(slot) {
                            f.flags &= !Flight::CONFLICT;
                        }
                    }
                    Err(crate::reservations::ReserveError::Conflict { segment, held }) => {
                        let with = self.uas_of_tag(held.owner).unwrap_or(0);
                        if let Some(Some(f)) = self.flights.get_mut(slot) {
                            if f.flags & Flight::CONFLICT == 0 {
                                f.flags |= Flight::CONFLICT;
                                lost += emit(out, Event::Conflict { uas, segment, with });
                            }
                        }
                    }
                    Err(_) => {}
                }
            }
            let late_s = late as f32 * tick_ms as f32 / 1000.0;
            let standing = motion::judge(was, late_s, tol, cont);
            if standing == was {
                continue;
            }
            if let Some(Some(f)) = self.flights.get_mut(slot) {
                f.set_conformance(standing);
            }
            lost += emit(out, standing_event(uas, standing, late_s));
        }
        lost
    }

    /// Moves the clock to `k`; whether `k` is a release step. `k` equal to the clock is not
    /// one (it ran already); a `k` past the next release step is refused.
    fn advance_to(&mut self, k: Tick) -> Result<bool, CommandError> {
        if k < self.k {
            return Err(CommandError::TimeWentBackwards { now: self.k });
        }
        if k == self.k {
            return Ok(false);
        }
        // No release step lies in (now, next), so `k <= next` is one iff it is `next`.
        let next = self.next_release_step();
        if let Some(next) = next.filter(|&next| next < k) {
            return Err(CommandError::SkipsReleaseStep { next });
        }
        self.k = k;
        Ok(next == Some(k))
    }

    /// Conformance phase (physical motion, every step the clock moves): each flight still
    /// flying is judged by how far behind its plan it is ([`motion::judge`]), and a change of
    /// standing is an event. Returns the events lost.
    fn watch_conformance(&mut self, out: &mut impl Outbox) -> u32 {
        if self.cfg.motion != Motion::Physical {
            return 0;
        }
        let (k, dt) = (self.k, self.dt_s());
        let (tol, cont) = (
            self.cfg.nonconforming_after_s as f32,
            self.cfg.contingent_after_s as f32,
        );
        let mut lost = 0;
        for f in self.flights.iter_mut().flatten() {
            if f.done() || f.speed_cm_s == 0 {
                continue;
            }
            let elapsed = k.saturating_sub(f.t_alloc) as f32 * dt;
            let late_s = motion::late_s(elapsed, f.reported_m, cm_s(f.speed_cm_s));
            let (was, now) = (
                f.conformance(),
                motion::judge(f.conformance(), late_s, tol, cont),
            );
            if now == was {
                continue;
            }
            f.set_conformance(now);
            lost += emit(out, standing_event(f.request.uas, now, late_s));
        }
        lost
    }

    /// A step, seconds.
    fn dt_s(&self) -> f32 {
        self.cfg.dt_ms as f32 / 1000.0
    }

    /// Release phase: the segments flight `slot` travelled since the last release leave
    /// W-bar. Returns the events lost.
    fn release_travelled(
        &mut self,
        slot: usize,
        report: &mut StepReport,
        out: &mut impl Outbox,
    ) -> u32 {
        let Some(Some(f)) = self.flights.get_mut(slot) else {
            return 0;
        };
        let (from, to) = (usize::from(f.released), usize::from(f.completed));
        let uas = f.request.uas;
        f.released = f.completed;
        let freed = release(
            &mut self.owner,
            slot,
            path_in(&self.paths, f).get(from..to).unwrap_or(&[]),
        );
        if freed == 0 {
            return 0;
        }
        report.segments_released += u32::from(freed);
        emit(
            out,
            Event::Released {
                uas,
                from: from as u16,
                segments: freed,
            },
        )
    }

    /// Overdue phase: a flight still flying at or after its T_check is marked and told (at
    /// this release and every later one). Returns the events lost.
    fn flag_overdue(&mut self, slot: usize, out: &mut impl Outbox) -> u32 {
        let k = self.k;
        let Some(Some(f)) = self.flights.get_mut(slot) else {
            return 0;
        };
        if f.done() || k < f.t_check {
            return 0;
        }
        f.flags |= Flight::OVERDUE;
        emit(
            out,
            Event::Overdue {
                uas: f.request.uas,
                t_check: f.t_check,
            },
        )
    }

    /// A finished flight keeps its slot until its T_check, which stays a release step; then
    /// the slot is free.
    fn free_if_finished(&mut self, slot: usize) {
        let k = self.k;
        if let Some(f) = self.flights.get_mut(slot) {
            let finished = f.as_ref().is_some_and(|f| {
                f.done() && usize::from(f.released) == usize::from(f.len) && k >= f.t_check
            });
            if finished {
                *f = None;
            }
        }
    }

    /// Retry phase: each waiting request, in submission order, gets a path, waits on, or
    /// gives up (its wait ran out, or it can never be served). Returns the events lost.
    fn retry_waiting(
        &mut self,
        g: &GraphView<'_>,
        report: &mut StepReport,
        out: &mut impl Outbox,
    ) -> u32 {
        let (k, mut lost, mut i) = (self.k, 0, 0);
        while let Some(w) = self.queue.get(i).copied() {
            match self.try_allocate(g, w.request) {
                Ok((t_max, t_check, _)) => {
                    remove_at(&mut self.queue, i);
                    report.served += 1;
                    lost += emit(
                        out,
                        Event::Allocated {
                            uas: w.request.uas,
                            t_alloc: k,
                            t_max,
                            t_check,
                        },
                    );
                }
                Err(r) => {
                    let expired =
                        k.saturating_sub(w.request.submitted) >= self.cfg.no_path.max_wait();
                    let hopeless = !(waits_for_a_path(r)
                        || matches!(r, Rejected::FlightsFull | Rejected::PathsFull));
                    if expired || hopeless {
                        remove_at(&mut self.queue, i);
                        let reason = if hopeless { r } else { Rejected::NoPath };
                        lost += emit(
                            out,
                            Event::Rejected {
                                uas: w.request.uas,
                                reason,
                            },
                        );
                    } else if self.cfg.queue == QueuePolicy::Strict {
                        // It still waits: so does everything submitted after it.
                        break;
                    } else {
                        i += 1;
                    }
                }
            }
        }
        lost
    }
}

/// The ids of a list without repeats, in order (quadratic: lists are short, 64 on the wire).
fn unique(ids: &[u32]) -> impl Iterator<Item = u32> + Clone + '_ {
    ids.iter()
        .enumerate()
        .filter(|&(i, s)| !ids.get(..i).unwrap_or(&[]).contains(s))
        .map(|(_, &s)| s)
}

/// Whether a segment's centre lies in the box `[min, max]` (bounds inclusive): the test
/// [`Supervisor::close_box`] applies, for hosts that must agree with it.
pub fn in_box<'a>(
    g: &'a GraphView<'_>,
    min: [f32; 3],
    max: [f32; 3],
) -> impl Fn(&u32) -> bool + Clone + 'a {
    move |s: &u32| {
        g.center(*s).is_some_and(|c| {
            (0..3).all(|i| {
                c.get(i)
                    .zip(min.get(i))
                    .zip(max.get(i))
                    .is_some_and(|((c, lo), hi)| lo <= c && c <= hi)
            })
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::astar::tests::random_graph;
    use proptest::prelude::*;
    extern crate std;
    use std::boxed::Box;
    use std::vec::Vec as StdVec;

    type Sup = Supervisor<64, 4, 32, 4>;
    type Events = Vec<Event, 64>;

    /// Two parallel one-way lines 0->1->2->3 and 4->5->6->7 joined at both ends (3->4, 7->0).
    fn ring() -> StdVec<u8> {
        let c: StdVec<[f32; 2]> = (0..8)
            .map(|i| [10.0 * (i % 4) as f32, 10.0 * (i / 4) as f32])
            .collect();
        random_graph(
            8,
            &[
                (0, 1),
                (1, 2),
                (2, 3),
                (3, 4),
                (4, 5),
                (5, 6),
                (6, 7),
                (7, 0),
            ],
            &c,
        )
    }

    fn req(uas: u32, start: u32, goal: u32, submitted: Tick) -> Request {
        Request {
            uas,
            start,
            goal,
            submitted,
            speed_cm_s: 0,
            airframe: Airframe::MULTIROTOR,
        }
    }

    #[test]
    fn the_path_store_packs_finished_paths_away_and_refuses_what_cannot_fit() {
        // A line 0 -> 1 -> ... -> 11, and a store of 10 path segments.
        let bytes = crate::astar::tests::line_graph(12);
        let g = GraphView::from_bytes(&bytes).unwrap();
        let mut s = Box::new(Supervisor::<16, 4, 32, 4, 0, 0, 16, 10>::new(
            Config::DEFAULT,
        ));
        s.attach(&g).unwrap();
        let ok = |len| RequestReply::Allocated {
            t_max: len,
            t_check: len,
            len: len as u16,
        };
        assert_eq!(s.submit(&g, req(1, 0, 3, 0)).unwrap(), ok(4));
        assert_eq!(s.submit(&g, req(2, 4, 7, 0)).unwrap(), ok(4));
        // 8 held and 3 more: refused at once, nothing held, nothing queued.
        assert_eq!(
            s.submit(&g, req(3, 8, 10, 0)).unwrap(),
            RequestReply::Rejected(Rejected::PathsFull)
        );
        assert_eq!(
            (s.owner_of(8), s.waiting().count(), s.paths_held()),
            (None, 0, 8)
        );
        // Once flight 1 is gone its run is a gap at the store's start: flight 3 fits only
        // after the store is packed, and every path reads as it was allocated.
        s.cancel(1).unwrap();
        assert_eq!(s.submit(&g, req(3, 8, 10, 0)).unwrap(), ok(3));
        assert_eq!(s.path(s.flight(2).unwrap()), &[4, 5, 6, 7]);
        assert_eq!(s.path(s.flight(3).unwrap()), &[8, 9, 10]);
        assert_eq!(s.paths_held(), 7);
        assert_eq!(s.submit(&g, req(4, 0, 2, 0)).unwrap(), ok(3));
        assert_eq!(s.path(s.flight(4).unwrap()), &[0, 1, 2]);
        assert_eq!(
            s.submit(&g, req(5, 11, 11, 0)).unwrap(),
            RequestReply::Rejected(Rejected::PathsFull)
        );
        for (uas, path) in [
            (2, [4, 5, 6, 7].as_slice()),
            (3, &[8, 9, 10]),
            (4, &[0, 1, 2]),
        ] {
            let f = s.flight(uas).unwrap();
            assert_eq!(s.path(f), path);
            assert!(path.iter().all(|&x| s.owner_of(x) == Some(uas)));
        }
    }

    #[test]
    fn physical_motion_times_flights_by_length_and_speed_and_watches_conformance() {
        let bytes = ring();
        let g = GraphView::from_bytes(&bytes).unwrap();
        let physical = Config {
            n_t: 1000,
            motion: Motion::Physical,
            ..Config::DEFAULT
        };
        assert_eq!(
            Sup::new(Config {
                dt_ms: 0,
                ..physical
            })
            .attach(&g),
            Err(CapacityError::Config)
        );
        let mut s = Box::new(Sup::new(physical));
        s.attach(&g).unwrap();
        let mut ev = Events::new();
        s.step(&g, 1, &mut ev).unwrap();
        let at = |uas, speed_cm_s| Request {
            speed_cm_s,
            ..req(uas, 0, 3, 1)
        };
        // 0 -> 1 -> 2 -> 3: 30 m of centres. At 10 m/s (the default maximum, speed 0): 3 s,
        // 3 steps of 1 s; faster than the maximum is refused.
        assert_eq!(
            s.submit(&g, at(9, 1001)).unwrap(),
            RequestReply::Rejected(Rejected::SpeedAboveMax)
        );
        assert_eq!(
            s.submit(&g, at(1, 0)).unwrap(),
            RequestReply::Allocated {
                t_max: 3,
                t_check: 4,
                len: 4
            }
        );
        s.cancel(1).unwrap();
        // At 0.1 m/s the same path takes 300 s.
        assert_eq!(
            s.submit(&g, at(2, 10)).unwrap(),
            RequestReply::Allocated {
                t_max: 300,
                t_check: 301,
                len: 4
            }
        );
        // Progress in metres: segment 0 is left at 5 m, 1 at 15 m.
        s.progress_m(&g, 2, 4.0).unwrap();
        assert_eq!(s.flight(2).unwrap().completed, 0);
        s.progress_m(&g, 2, 15.0).unwrap();
        assert_eq!(s.flight(2).unwrap().completed, 2);
        assert_eq!(
            s.progress_m(&g, 2, 14.0),
            Err(CommandError::Backwards { completed: 2 })
        );
        assert_eq!(
            s.progress_m(&g, 2, f32::NAN),
            Err(CommandError::BadDistance)
        );
        // 15 m along at step 1 is where the plan has it at step 151: from then on it is
        // `k - 151` s late. More than 10 s late at step 162: Nonconforming.
        let mut seen = StdVec::new();
        for k in 2..=400 {
            ev.clear();
            s.step(&g, k, &mut ev).unwrap();
            for e in &ev {
                match *e {
                    Event::Nonconforming { .. }
                    | Event::Contingent { .. }
                    | Event::Conforming { .. } => seen.push((k, *e)),
                    _ => {}
                }
            }
            if k == 170 {
                // 26 m is where the plan has it at step 261: ahead again, Conforming at the
                // next step; then late from step 261 on, Nonconforming past 10 s (step 272),
                // Contingent past 60 s (step 322).
                s.progress_m(&g, 2, 26.0).unwrap();
            }
        }
        assert_eq!(
            seen,
            [
                (162, Event::Nonconforming { uas: 2, late_s: 11 }),
                (171, Event::Conforming { uas: 2 }),
                (272, Event::Nonconforming { uas: 2, late_s: 11 }),
                (322, Event::Contingent { uas: 2, late_s: 61 }),
            ]
        );
        assert_eq!(s.flight(2).unwrap().conformance(), Conformance::Contingent);
        // A contingent flight keeps its reservations.
        assert_eq!(s.owner_of(3), Some(2));
    }

    #[test]
    fn strict_order_never_lets_a_later_request_overtake_a_waiting_one() {
        let bytes = ring();
        let g = GraphView::from_bytes(&bytes).unwrap();
        for policy in [QueuePolicy::Overtaking, QueuePolicy::Strict] {
            let mut s = Box::new(Sup::new(Config {
                n_t: 10,
                queue: policy,
                ..Config::DEFAULT
            }));
            s.attach(&g).unwrap();
            let mut ev = Events::new();
            s.step(&g, 1, &mut ev).unwrap();
            assert!(matches!(
                s.submit(&g, req(1, 0, 3, 1)).unwrap(),
                RequestReply::Allocated { .. }
            ));
            // UAS 2 needs segment 2, held by UAS 1: it waits.
            assert_eq!(s.submit(&g, req(2, 2, 4, 1)).unwrap(), RequestReply::Queued);
            // UAS 3's path 5 -> 6 is free: served at once only when it may overtake.
            let third = s.submit(&g, req(3, 5, 6, 1)).unwrap();
            // A hopeless request behind a waiting one is judged in its turn under Strict.
            let fourth = s.submit(&g, req(4, 1, 99, 1)).unwrap();
            match policy {
                QueuePolicy::Overtaking => {
                    assert!(matches!(third, RequestReply::Allocated { .. }));
                    assert!(matches!(fourth, RequestReply::Rejected(_)));
                }
                QueuePolicy::Strict => {
                    assert_eq!(third, RequestReply::Queued);
                    assert_eq!(fourth, RequestReply::Queued);
                }
            }
            // Step 5 (UAS 1's T_check) releases nothing (no progress): UAS 2 still waits,
            // so under Strict nothing behind it is tried.
            ev.clear();
            let served: u32 = (2..=5)
                .map(|k| s.step(&g, k, &mut ev).unwrap().served)
                .sum();
            assert_eq!(served, 0);
            assert_eq!(
                s.waiting().count(),
                if policy == QueuePolicy::Strict { 3 } else { 1 }
            );
            // UAS 1 arrives; at step 10 its path is released and the queue drains in order.
            s.arrived(1).unwrap();
            ev.clear();
            let served: u32 = (6..=10)
                .map(|k| s.step(&g, k, &mut ev).unwrap().served)
                .sum();
            let order: StdVec<u32> = ev
                .iter()
                .filter_map(|e| match *e {
                    Event::Allocated { uas, .. } => Some(uas),
                    Event::Rejected { uas, .. } => Some(uas),
                    _ => None,
                })
                .collect();
            match policy {
                QueuePolicy::Overtaking => assert_eq!((served, order), (1, vec![2])),
                QueuePolicy::Strict => assert_eq!((served, order), (2, vec![2, 3, 4])),
            }
            assert_eq!(s.waiting().count(), 0);
        }
    }

    #[test]
    fn allocate_release_and_retry() {
        let bytes = ring();
        let g = GraphView::from_bytes(&bytes).unwrap();
        let mut s = Box::new(Sup::new(Config {
            n_t: 10,
            ..Config::DEFAULT
        }));
        s.attach(&g).unwrap();
        let mut ev = Events::new();
        s.step(&g, 1, &mut ev).unwrap();
        assert_eq!(
            s.submit(&g, req(1, 0, 3, 1)).unwrap(),
            RequestReply::Allocated {
                t_max: 4,
                t_check: 5,
                len: 4
            }
        );
        for seg in 0..4 {
            assert_eq!(s.owner_of(seg), Some(1));
        }
        // Segment 2 is held: a second flight through it must wait.
        assert_eq!(s.submit(&g, req(2, 2, 4, 1)).unwrap(), RequestReply::Queued);
        s.progress(1, 3).unwrap();
        assert_eq!(
            s.progress(1, 2),
            Err(CommandError::Backwards { completed: 3 })
        );
        s.progress(1, 4).unwrap();
        assert_eq!(s.progress(1, 5), Err(CommandError::BeyondPath { len: 4 }));
        assert_eq!(s.progress(9, 1), Err(CommandError::UnknownFlight));
        // Step 4 is no release step: nothing moves.
        let r = s.step(&g, 4, &mut ev).unwrap();
        assert!(!r.released);
        assert_eq!(s.owner_of(2), Some(1));
        // Step 5 is UAS 1's T_check: its 4 completed segments are released, it has not
        // reported arrival so it is overdue, and the waiting UAS 2 is served.
        let r = s.step(&g, 5, &mut ev).unwrap();
        assert!(r.released);
        assert_eq!(r.segments_released, 4);
        assert_eq!(r.served, 1);
        assert!(ev.contains(&Event::Overdue { uas: 1, t_check: 5 }));
        assert!(ev.contains(&Event::Allocated {
            uas: 2,
            t_alloc: 5,
            t_max: 3,
            t_check: 8
        }));
        assert_eq!(s.path(s.flight(2).unwrap()), &[2, 3, 4]);
        s.progress(2, 1).unwrap();
        s.arrived(1).unwrap();
        assert_eq!(s.arrived(1), Err(CommandError::NotFlying));
        assert_eq!(s.progress(1, 4), Err(CommandError::NotFlying));
        ev.clear();
        s.step(&g, 8, &mut ev).unwrap();
        assert!(s.flight(1).is_none(), "finished and released flights leave");
        assert_eq!(
            s.owner_of(2),
            None,
            "completed segment of UAS 2 released at its T_check"
        );
        assert_eq!(s.owner_of(3), Some(2), "the rest stays reserved");
        assert!(ev.contains(&Event::Overdue { uas: 2, t_check: 8 }));
    }

    #[test]
    fn close_reopen_and_blocked_paths() {
        let bytes = ring();
        let g = GraphView::from_bytes(&bytes).unwrap();
        let mut s = Box::new(Sup::new(Config::DEFAULT));
        s.attach(&g).unwrap();
        let mut ev = Events::new();
        s.submit(&g, req(1, 0, 3, 0)).unwrap();
        let r = s.close(&[2u32, 6], &mut ev).unwrap();
        assert_eq!(r.changed, 2);
        assert_eq!(ev.as_slice(), &[Event::PathBlocked { uas: 1, segment: 2 }]);
        assert!(s.is_closed(2) && s.owner_of(2) == Some(1));
        assert_eq!(
            s.close(&[99u32], &mut ev),
            Err(CommandError::NotASegment(99))
        );
        assert!(!s.is_closed(99 % 8), "a bad id changes nothing");
        // 4 -> 7 needs 6, closed: a closed end is final, a closed middle is no path.
        assert_eq!(
            s.submit(&g, req(2, 6, 7, 0)).unwrap(),
            RequestReply::Rejected(Rejected::Search(SearchError::Inaccessible(End::Start)))
        );
        assert_eq!(s.submit(&g, req(3, 4, 7, 0)).unwrap(), RequestReply::Queued);
        s.reopen(&[6u32], &mut ev).unwrap();
        // Progress by position: in segment 2 means 0 and 1 are done.
        s.progress_at(1, 2).unwrap();
        assert_eq!(s.flight(1).unwrap().completed, 2);
        assert_eq!(
            s.progress_at(1, 1),
            Err(CommandError::Backwards { completed: 2 })
        );
        assert_eq!(s.progress_at(1, 6), Err(CommandError::NotOnPath(6)));
        // A box around segments 5 and 6 (centres (10, 10) and (20, 10), z = 10).
        let r = s
            .close_box(&g, [5.0, 5.0, 0.0], [25.0, 15.0, 20.0], &mut ev)
            .unwrap();
        assert_eq!(r.changed, 2);
        assert!(s.is_closed(5) && s.is_closed(6) && !s.is_closed(4));
        s.reopen(&[5u32, 6], &mut ev).unwrap();
        s.cancel(1).unwrap();
        assert_eq!(s.owner_of(0), None);
        let r = s.step(&g, 50, &mut ev).unwrap();
        assert_eq!(r.served, 1);
        assert_eq!(s.path(s.flight(3).unwrap()), &[4, 5, 6, 7]);
    }

    #[test]
    fn closures_nest_and_only_new_ones_block_paths() {
        let bytes = ring();
        let g = GraphView::from_bytes(&bytes).unwrap();
        let mut s = Box::new(Sup::new(Config {
            no_path: NoPathPolicy::RejectNow,
            ..Config::DEFAULT
        }));
        s.attach(&g).unwrap();
        let mut ev = Events::new();
        // Two overlapping closures of the box around segments 5 and 6.
        let (lo, hi) = ([5.0, 5.0, 0.0], [25.0, 15.0, 20.0]);
        assert_eq!(s.close_box(&g, lo, hi, &mut ev).unwrap().changed, 2);
        assert_eq!(s.close_box(&g, lo, hi, &mut ev).unwrap().changed, 0);
        assert_eq!(s.closures_of(5), 2);
        // The first reopening ends one closure: still closed, no path through it.
        assert_eq!(s.reopen_box(&g, lo, hi, &mut ev).unwrap().changed, 0);
        assert!(s.is_closed(5) && s.is_closed(6));
        assert_eq!(
            s.submit(&g, req(1, 4, 7, 0)).unwrap(),
            RequestReply::Rejected(Rejected::NoPath)
        );
        // The last one reopens; a third reopening changes nothing.
        assert_eq!(s.reopen_box(&g, lo, hi, &mut ev).unwrap().changed, 2);
        assert_eq!(s.reopen_box(&g, lo, hi, &mut ev).unwrap().changed, 0);
        assert!(!s.is_closed(5) && s.closures_of(5) == 0);
        // An id listed twice is one closure; ids and boxes count together.
        assert_eq!(s.close(&[6, 6], &mut ev).unwrap().changed, 1);
        assert_eq!(s.closures_of(6), 1);
        s.close_box(&g, lo, hi, &mut ev).unwrap();
        assert_eq!(s.reopen(&[6, 6], &mut ev).unwrap().changed, 0);
        assert!(s.is_closed(6));
        s.reopen_box(&g, lo, hi, &mut ev).unwrap();
        assert!(!s.is_closed(6));
        // A flight is told once, when airspace ahead of it is newly closed.
        assert!(matches!(
            s.submit(&g, req(2, 4, 7, 0)).unwrap(),
            RequestReply::Allocated { .. }
        ));
        ev.clear();
        s.close(&[6], &mut ev).unwrap();
        assert_eq!(ev.as_slice(), &[Event::PathBlocked { uas: 2, segment: 6 }]);
        ev.clear();
        s.close(&[6], &mut ev).unwrap();
        assert!(ev.is_empty(), "already closed: no news");
        s.close(&[1], &mut ev).unwrap();
        assert!(ev.is_empty(), "not on the path");
        s.close(&[5, 1], &mut ev).unwrap();
        assert_eq!(
            ev.as_slice(),
            &[Event::PathBlocked { uas: 2, segment: 5 }],
            "names the first closed segment ahead"
        );
        // Inverted and NaN boxes are refused.
        for (lo, hi) in [
            ([30.0, 0.0, 0.0], [0.0, 20.0, 20.0]),
            ([f32::NAN, 0.0, 0.0], [30.0, 20.0, 20.0]),
            ([0.0, 0.0, 0.0], [30.0, f32::NAN, 20.0]),
        ] {
            assert_eq!(s.close_box(&g, lo, hi, &mut ev), Err(CommandError::BadBox));
            assert_eq!(s.reopen_box(&g, lo, hi, &mut ev), Err(CommandError::BadBox));
        }
        // At MAX_CLOSURES a further closure is refused and changes nothing.
        for _ in 0..MAX_CLOSURES {
            s.close(&[3], &mut ev).unwrap();
        }
        assert_eq!(s.closures_of(3), MAX_CLOSURES);
        let before = s.closures;
        assert_eq!(
            s.close(&[0, 3], &mut ev),
            Err(CommandError::ClosureLimit(3))
        );
        assert_eq!(s.closures, before);
    }

    #[test]
    fn time_runs_each_release_step_once_and_never_skips_one() {
        let bytes = ring();
        let g = GraphView::from_bytes(&bytes).unwrap();
        let mut s = Box::new(Sup::new(Config {
            n_t: 10,
            ..Config::DEFAULT
        }));
        s.attach(&g).unwrap();
        let mut ev = Events::new();
        // Step 0 ran at attach: again is nothing.
        assert_eq!(s.step(&g, 0, &mut ev).unwrap(), StepReport::default());
        assert_eq!(s.next_release_step(), Some(10));
        // T_check 4.
        s.submit(&g, req(1, 0, 3, 0)).unwrap();
        assert_eq!(s.next_release_step(), Some(4));
        assert_eq!(
            s.step(&g, 5, &mut ev),
            Err(CommandError::SkipsReleaseStep { next: 4 })
        );
        assert_eq!(s.now(), 0, "a refused jump changes nothing");
        s.step(&g, 2, &mut ev).unwrap();
        let r = s.step(&g, 4, &mut ev).unwrap();
        assert!(r.released);
        assert_eq!(ev.as_slice(), &[Event::Overdue { uas: 1, t_check: 4 }]);
        // The same step again: no second release, no repeated alert.
        ev.clear();
        assert_eq!(s.step(&g, 4, &mut ev).unwrap(), StepReport::default());
        assert!(ev.is_empty());
        assert_eq!(
            s.step(&g, 11, &mut ev),
            Err(CommandError::SkipsReleaseStep { next: 10 })
        );
        assert_eq!(s.step(&g, 10, &mut ev).map(|r| r.released), Ok(true));
        assert_eq!(
            s.step(&g, 9, &mut ev),
            Err(CommandError::TimeWentBackwards { now: 10 })
        );
        // Up to the next release step in one jump is fine.
        assert_eq!(s.step(&g, 20, &mut ev).map(|r| r.released), Ok(true));
        // Progress to a segment outside the graph names it.
        assert_eq!(s.progress_at(1, 99), Err(CommandError::NotASegment(99)));
    }

    #[test]
    fn a_wait_of_zero_steps_is_no_wait() {
        let bytes = ring();
        let g = GraphView::from_bytes(&bytes).unwrap();
        let mut s = Box::new(Sup::new(Config {
            no_path: NoPathPolicy::Wait { max_wait: 0 },
            ..Config::DEFAULT
        }));
        s.attach(&g).unwrap();
        s.submit(&g, req(1, 0, 3, 0)).unwrap();
        assert_eq!(
            s.submit(&g, req(2, 2, 4, 0)).unwrap(),
            RequestReply::Rejected(Rejected::NoPath)
        );
        assert_eq!(s.waiting().count(), 0);
    }

    #[test]
    fn capacity_errors_change_nothing() {
        let bytes = ring();
        let g = GraphView::from_bytes(&bytes).unwrap();
        let mut s = Box::new(Supervisor::<64, 3, 32, 1>::new(Config::DEFAULT));
        s.attach(&g).unwrap();
        s.submit(&g, req(1, 0, 1, 0)).unwrap();
        s.submit(&g, req(2, 4, 5, 0)).unwrap();
        // No path (segment 1 is held): queued; then the queue is full.
        assert_eq!(s.submit(&g, req(3, 1, 2, 0)).unwrap(), RequestReply::Queued);
        assert_eq!(
            s.submit(&g, req(4, 5, 6, 0)).unwrap(),
            RequestReply::Rejected(Rejected::QueueFull)
        );
        // The last flight slot, then a full flight table: refused at once, not queued.
        assert!(matches!(
            s.submit(&g, req(6, 2, 3, 0)).unwrap(),
            RequestReply::Allocated { .. }
        ));
        let before = s.clone();
        assert_eq!(
            s.submit(&g, req(4, 6, 7, 0)).unwrap(),
            RequestReply::Rejected(Rejected::FlightsFull)
        );
        assert_eq!(
            s.submit(&g, req(1, 6, 7, 0)).unwrap(),
            RequestReply::Rejected(Rejected::DuplicateUas)
        );
        assert_eq!(
            s.submit(&g, req(5, 6, 7, 3)).unwrap(),
            RequestReply::Rejected(Rejected::SubmittedInFuture)
        );
        assert!(s.owner == before.owner && s.flights == before.flights && s.queue == before.queue);
        // A path longer than PATH is refused with its length.
        let mut small = Box::new(Supervisor::<64, 2, 3, 1>::new(Config::DEFAULT));
        small.attach(&g).unwrap();
        assert_eq!(
            small.submit(&g, req(1, 0, 5, 0)).unwrap(),
            RequestReply::Rejected(Rejected::Search(SearchError::PathTooLong {
                needed: 6,
                capacity: 3
            }))
        );
        assert!((0..8).all(|x| small.is_accessible(x)));
        let mut tiny = Box::new(Supervisor::<4, 2, 3, 1>::new(Config::DEFAULT));
        assert_eq!(
            tiny.attach(&g),
            Err(CapacityError::Segments {
                graph: 8,
                capacity: 4
            })
        );
    }

    #[test]
    fn an_unattached_supervisor_refuses_without_panicking() {
        let bytes = ring();
        let g = GraphView::from_bytes(&bytes).unwrap();
        let mut s = Box::new(Sup::new(Config {
            n_t: 0,
            alpha: f32::NAN,
            ..Config::DEFAULT
        }));
        assert!(!s.is_release_step(7));
        let mut ev = Events::new();
        assert_eq!(s.step(&g, 1, &mut ev), Err(CommandError::WrongGraph));
        assert_eq!(s.submit(&g, req(1, 0, 1, 0)), Err(CommandError::WrongGraph));
        assert_eq!(s.attach(&g), Err(CapacityError::Config));
        assert_eq!(s.close(&[1u32], &mut ev), Err(CommandError::NotASegment(1)));
    }

    #[test]
    fn an_unset_supervisor_is_configured_by_attach_with() {
        let bytes = ring();
        let g = GraphView::from_bytes(&bytes).unwrap();
        let mut s = Box::new(Sup::new(Config::UNSET));
        assert_eq!(s.attach(&g), Err(CapacityError::Config));
        let mut ev = Events::new();
        assert_eq!(s.submit(&g, req(1, 0, 1, 0)), Err(CommandError::WrongGraph));
        // Refused settings leave the old ones.
        let bad = Config {
            alpha: 0.5,
            ..Config::DEFAULT
        };
        assert_eq!(s.attach_with(&g, bad), Err(CapacityError::Config));
        assert_eq!(*s.config(), Config::UNSET);
        assert_eq!(s.attach_with(&g, Config::DEFAULT), Ok(()));
        assert_eq!(*s.config(), Config::DEFAULT);
        assert!(s.submit(&g, req(1, 0, 1, 0)).is_ok());
        assert!(s.step(&g, 1, &mut ev).is_ok());
    }

    /// Landmarks computed centre to centre (graph format 5 or older) are not lower bounds on
    /// routes priced as flown: such a graph is refused, and the same graph without landmarks,
    /// or rebuilt, is taken.
    #[test]
    fn a_graph_whose_landmarks_were_priced_otherwise_is_refused() {
        let centres = [[0.0, 0.0], [50.0, 0.0], [50.0, 50.0], [0.0, 50.0]];
        let edges = [(0, 1), (1, 2), (2, 3), (3, 0)];
        let new = crate::astar::tests::random_floors_with_landmarks(4, &edges, &centres, 2, 2);
        let old = skyroad_shared::graph::encode::as_format(&new, 5);
        let mut s = Box::new(Sup::new(Config::DEFAULT));
        let g = GraphView::from_bytes(&old).unwrap();
        assert_eq!(s.attach(&g), Err(CapacityError::LandmarkMetric));
        let bare = skyroad_shared::graph::encode::as_format(&random_graph(4, &edges, &centres), 5);
        assert_eq!(s.attach(&GraphView::from_bytes(&bare).unwrap()), Ok(()));
        assert_eq!(s.attach(&GraphView::from_bytes(&new).unwrap()), Ok(()));
    }

    #[test]
    fn switching_policies_in_place_leaves_a_fresh_work_area() {
        // The work area's variant is switched by zeroing it in place (`Work::zeroed_as`):
        // after a used A* scratch and a used windows table, each policy decides as on a
        // supervisor that never held the other.
        type Both = Supervisor<64, 4, 32, 4, 64, 128>;
        let bytes = ring();
        let g = GraphView::from_bytes(&bytes).unwrap();
        let in_time = Config {
            motion: Motion::Physical,
            reservation: Reservation::TimeWindows {
                tick_ms: 500,
                headway_ticks: 2,
            },
            ..Config::DEFAULT
        };
        let run = |s: &mut Both, cfg: Config| {
            s.attach_with(&g, cfg).unwrap();
            let mut ev = Events::new();
            for (uas, start, goal) in [(1, 0, 3), (2, 4, 1), (3, 6, 2)] {
                s.submit(&g, req(uas, start, goal, 0)).unwrap();
            }
            s.step(&g, 1, &mut ev).unwrap();
            let paths: StdVec<StdVec<Seg>> = s.flights().map(|f| s.path(f).to_vec()).collect();
            let windows: StdVec<StdVec<(Seg, Tick, Tick)>> =
                (1..=3).map(|u| s.windows_of(u).collect()).collect();
            (paths, windows)
        };
        let fresh = |cfg: Config| run(&mut Box::new(Both::new(Config::UNSET)), cfg);
        let (path_alone, time_alone) = (fresh(Config::DEFAULT), fresh(in_time));
        assert!(!path_alone.0.is_empty() && time_alone.1.iter().all(|w| !w.is_empty()));
        let mut s = Box::new(Both::new(Config::UNSET));
        for _ in 0..2 {
            assert_eq!(run(&mut s, Config::DEFAULT), path_alone);
            assert_eq!(run(&mut s, in_time), time_alone);
        }
    }

    #[test]
    fn sizes_are_pinned() {
        // The configuration the issue asks for: 16 384 segments, 64 flights, paths of 256,
        // with the reference's search slots and path store.
        type Big = Supervisor<16_384, 64, 256, 64, 0, 0, 8_192, 16_384>;
        const { assert!(Big::BYTES <= 320 * 1024) };
        // Pinned (on a 64-bit host) so growth is noticed; update the memory table of docs/firmware.md
        // with them.
        std::println!(
            "Big {} scratch {} flight {}",
            Big::BYTES,
            SearchScratch::<16_384, 8_192>::BYTES,
            core::mem::size_of::<Flight>()
        );
        assert_eq!(Big::BYTES, 235_472);
        // Reserving in time the reference configuration's work area is the window table
        // (4 096 windows) and the planner (2 816 states), with 7 bytes a segment: 90 136
        // bytes more than the A*'s slots it replaces.
        assert_eq!(crate::ReferenceSupervisor::BYTES, 325_608);
        // The formula others size with stays close to the type.
        fn close<const S: usize, const F: usize, const Q: usize, const C: usize, const P: usize>() {
            let real = Supervisor::<S, F, 256, Q, 0, 0, C, P>::BYTES;
            let formula = ram_bytes(S, F, Q, C, P);
            assert!(
                real.abs_diff(formula) <= 512 + 8 * F,
                "{S} {F} {Q} {C} {P}: {real} vs {formula}"
            );
        }
        close::<16_384, 64, 64, 8_192, 16_384>();
        // (Configurations whose A* slots outweigh the time work area's 7 bytes a segment,
        // which the `time-windows` feature adds and `ram_bytes`, for boards without it,
        // leaves out.)
        close::<4096, 32, 32, 2_048, 2_048>();
        close::<1024, 8, 8, 1_024, 512>();
        close::<7_434, 64, 64, 4_096, 4_096>();
        close::<65_535, 127, 128, 32_768, 65_535>();
    }

    #[derive(Clone, Debug)]
    enum Op {
        Submit { uas: u8, start: u8, goal: u8 },
        Progress { uas: u8, by: u8 },
        Arrive { uas: u8 },
        Cancel { uas: u8 },
        Close { seg: u8 },
        Reopen { seg: u8 },
        Advance { steps: u8 },
    }

    fn op() -> impl Strategy<Value = Op> {
        prop_oneof![
            4 => (any::<u8>(), any::<u8>(), any::<u8>()).prop_map(|(uas, start, goal)| Op::Submit { uas: uas % 12, start, goal }),
            4 => (any::<u8>(), 0u8..4).prop_map(|(uas, by)| Op::Progress { uas: uas % 12, by }),
            1 => any::<u8>().prop_map(|uas| Op::Arrive { uas: uas % 12 }),
            1 => any::<u8>().prop_map(|uas| Op::Cancel { uas: uas % 12 }),
            1 => any::<u8>().prop_map(|seg| Op::Close { seg }),
            1 => any::<u8>().prop_map(|seg| Op::Reopen { seg }),
            4 => (1u8..8).prop_map(|steps| Op::Advance { steps }),
        ]
    }

    /// The invariants of the issue, checked after every operation.
    fn check(s: &Supervisor<40, 6, 40, 4>, g: &GraphView<'_>) -> Result<(), TestCaseError> {
        // No segment is owned by two flights; every held segment belongs to a flight's
        // unreleased part of its path, and vice versa.
        let mut held = [None::<u32>; 40];
        for f in s.flights() {
            prop_assert_eq!(f.t_check, f.t_alloc + f.t_max);
            prop_assert!(
                f.released <= f.completed && usize::from(f.completed) <= usize::from(f.len)
            );
            for w in s.path(f).windows(2) {
                prop_assert!(
                    g.successors(u32::from(w[0])).any(|x| x == u32::from(w[1])),
                    "path leaves the edges"
                );
            }
            prop_assert_eq!(u32::from(s.path(f)[0]), f.request.start);
            prop_assert_eq!(u32::from(*s.path(f).last().unwrap()), f.request.goal);
            for &seg in &s.path(f)[usize::from(f.released)..] {
                prop_assert!(
                    held[usize::from(seg)].is_none(),
                    "segment {} held twice",
                    seg
                );
                held[usize::from(seg)] = Some(f.request.uas);
            }
        }
        for seg in 0..g.segment_count() as u16 {
            prop_assert_eq!(s.owner_of(seg), held[usize::from(seg)]);
        }
        // Waiting requests stay in submission order.
        let w: StdVec<_> = s.waiting().map(|r| r.submitted).collect();
        prop_assert!(w.windows(2).all(|p| p[0] <= p[1]));
        Ok(())
    }

    /// Reserving in time, on small random graphs: every allocation arrives as early as a
    /// brute-force time-expanded search over the windows held before it allows (take-off
    /// within the wait, hovering only for a multirotor), a request that waits or is refused
    /// for want of a plan has none, and after every command, late flights re-timed or not,
    /// no two flights' windows of a segment come within the headway of each other.
    #[test]
    fn time_windows_allocate_the_earliest_arrival_and_keep_flights_apart() {
        type Tw = Supervisor<12, 6, 12, 4, 96, 512>;
        let strategy = (
            3usize..8,
            proptest::collection::vec((any::<u16>(), any::<u16>()), 4..30),
            proptest::collection::vec((0f32..40.0, 0f32..40.0), 8),
            proptest::collection::vec((0u8..6, any::<u16>(), any::<u16>(), any::<bool>()), 1..40),
            0u32..3,
        );
        // How often the interesting things happened, over all cases.
        let (checked, retimed) = (core::cell::Cell::new(0), core::cell::Cell::new(0));
        // A fixed seed and a random one, half the cases each (`seeded_proptest!`).
        let config = || ProptestConfig::with_cases(150);
        for config in [
            skyroad_shared::seeded_proptest_config!(fixed, config()),
            skyroad_shared::seeded_proptest_config!(random, config()),
        ] {
            proptest::test_runner::TestRunner::new(config)
                .run(&strategy, |(n, edges, centres, ops, headway)| {
                    let centres: StdVec<[f32; 2]> = centres.iter().map(|&(x, y)| [x, y]).collect();
                    let bytes = random_graph(n, &edges, &centres);
                    let g = GraphView::from_bytes(&bytes).unwrap();
                    let cfg = Config {
                        n_t: 5,
                        motion: Motion::Physical,
                        no_path: NoPathPolicy::Wait { max_wait: 6 },
                        reservation: Reservation::TimeWindows {
                            tick_ms: 500,
                            headway_ticks: headway,
                        },
                        ..Config::DEFAULT
                    };
                    let mut s = Box::new(Tw::new(cfg));
                    s.attach(&g).unwrap();
                    let mut ev = Events::new();
                    let mut next_uas = 1;
                    for (op, a, b, fixed) in ops {
                        ev.clear();
                        let uas: StdVec<UasId> = s.flights().map(|f| f.request.uas).collect();
                        match op {
                            0..=2 => {
                                let req = Request {
                                    uas: next_uas,
                                    start: u32::from(a) % n as u32,
                                    goal: u32::from(b) % n as u32,
                                    submitted: s.now(),
                                    speed_cm_s: 0,
                                    airframe: if fixed {
                                        Airframe::FIXED_WING
                                    } else {
                                        Airframe::MULTIROTOR
                                    },
                                };
                                next_uas += 1;
                                // The windows held before, in a table of their own.
                                let mut t = ReservationTable::<12, 96>::new();
                                for (i, &u) in uas.iter().enumerate() {
                                    for w in s.windows_of(u) {
                                        prop_assert_eq!(
                                            t.reserve(i as u8 + 1, [w].into_iter()),
                                            Ok(())
                                        );
                                    }
                                }
                                let mut ask = time_ask(&cfg, s.now(), 2, req).unwrap();
                                ask.horizon = ask.latest_takeoff + 80;
                                let want = crate::sipp::tests::brute_force(&g, &t, &ask);
                                match s.submit(&g, req).unwrap() {
                                    RequestReply::Allocated { .. } => {
                                        let last = s.windows_of(req.uas).last().unwrap();
                                        let arrival = last.2 - 1;
                                        checked.set(checked.get() + 1);
                                        match want {
                                            Some(w) => prop_assert_eq!(arrival, w),
                                            None => prop_assert!(arrival > ask.horizon),
                                        }
                                        let first = s.windows_of(req.uas).next().unwrap();
                                        prop_assert!(
                                            first.1 >= ask.now && first.1 <= ask.latest_takeoff
                                        );
                                    }
                                    RequestReply::Queued
                                    | RequestReply::Rejected(Rejected::NoPath) => {
                                        prop_assert_eq!(want, None)
                                    }
                                    RequestReply::Rejected(_) => {}
                                }
                            }
                            3 => {
                                let k = s.now() + 1;
                                match s.step(&g, k, &mut ev) {
                                    Ok(_) | Err(CommandError::SkipsReleaseStep { .. }) => {}
                                    Err(e) => prop_assert!(false, "step: {:?}", e),
                                }
                                let n = ev
                                    .iter()
                                    .filter(|e| matches!(e, Event::Retimed { .. }))
                                    .count();
                                retimed.set(retimed.get() + n);
                            }
                            4 => {
                                if let Some(&u) = uas.get(usize::from(a) % uas.len().max(1)) {
                                    let _ = s.arrived(u);
                                }
                            }
                            _ => {
                                // A flight reports a little progress (late, mostly: re-timed).
                                if let Some(&u) = uas.get(usize::from(a) % uas.len().max(1)) {
                                    let m = s.flight(u).map_or(0.0, |f| f.reported_m)
                                        + f32::from(b % 8);
                                    let _ = s.progress_m(&g, u, m);
                                }
                            }
                        }
                        // Exclusive windows, with the headway, across flights.
                        let all: StdVec<(UasId, (Seg, Tick, Tick))> = s
                            .flights()
                            .flat_map(|f| {
                                s.windows_of(f.request.uas).map(move |w| (f.request.uas, w))
                            })
                            .collect();
                        for (i, &(u, (seg, a0, a1))) in all.iter().enumerate() {
                            for &(v, (t, b0, b1)) in &all[i + 1..] {
                                if u != v && seg == t {
                                    prop_assert!(
                                        a1 + headway <= b0 || b1 + headway <= a0,
                                        "segment {}: UAS {} [{}, {}) and UAS {} [{}, {})",
                                        seg,
                                        u,
                                        a0,
                                        a1,
                                        v,
                                        b0,
                                        b1
                                    );
                                }
                            }
                        }
                    }
                    Ok(())
                })
                .unwrap();
        }
        std::println!(
            "allocations checked {}, re-timings {}",
            checked.get(),
            retimed.get()
        );
        assert!(checked.get() > 300 && retimed.get() > 100);
    }

    skyroad_shared::seeded_proptest! {
        #![proptest_config(ProptestConfig::with_cases(200))]
        #[test]
        fn random_traffic_keeps_the_invariants(
            n in 4usize..40,
            edges in proptest::collection::vec((any::<u16>(), any::<u16>()), 10..200),
            ops in proptest::collection::vec(op(), 1..120),
            strict in any::<bool>(),
            physical in any::<bool>(),
        ) {
            let queue = if strict { QueuePolicy::Strict } else { QueuePolicy::Overtaking };
            let motion = if physical { Motion::Physical } else { Motion::Paper };
            let centres: StdVec<[f32; 2]> = (0..n).map(|i| [(i * 37 % 100) as f32, (i * 53 % 100) as f32]).collect();
            let bytes = random_graph(n, &edges, &centres);
            let g = GraphView::from_bytes(&bytes).unwrap();
            let mut s = Box::new(Supervisor::<40, 6, 40, 4>::new(Config { n_t: 5, queue, motion, ..Config::DEFAULT }));
            s.attach(&g).unwrap();
            let mut k = 0;
            // Reference model of the closures: how many cover each segment.
            let mut closures = [0u32; 40];
            for op in ops {
                let mut ev = Vec::<Event, 64>::new();
                let before = s.clone();
                match op {
                    Op::Submit { uas, start, goal } => {
                        let r = req(u32::from(uas), u32::from(start) % n as u32, u32::from(goal) % n as u32, k);
                        let accessible_before: StdVec<bool> = (0..n as u16).map(|x| before.is_accessible(x)).collect();
                        match s.submit(&g, r).unwrap() {
                            RequestReply::Allocated { len, t_max, t_check } => {
                                let f = s.flight(r.uas).unwrap();
                                prop_assert_eq!(usize::from(len), usize::from(f.len));
                                prop_assert_eq!(t_check, k + t_max);
                                // Allocated through segments that were accessible.
                                prop_assert!(s.path(f).iter().all(|&x| accessible_before[usize::from(x)]));
                                // Strict: nobody submitted before it was waiting.
                                if strict {
                                    prop_assert!(before.waiting().all(|w| w.submitted > r.submitted));
                                }
                            }
                            RequestReply::Queued | RequestReply::Rejected(_) => {
                                prop_assert!(s.owner == before.owner && s.flights == before.flights);
                            }
                        }
                    }
                    Op::Progress { uas, by } => {
                        let done = s.flight(u32::from(uas)).map_or(0, |f| f.completed);
                        if s.progress(u32::from(uas), done.saturating_add(u16::from(by))).is_err() {
                            prop_assert!(s.owner == before.owner && s.flights == before.flights);
                        }
                    }
                    Op::Arrive { uas } => { let _ = s.arrived(u32::from(uas)); }
                    Op::Cancel { uas } => { let _ = s.cancel(u32::from(uas)); }
                    Op::Close { seg } => {
                        let seg = usize::from(seg) % n;
                        s.close(&[seg as u32], &mut ev).unwrap();
                        closures[seg] += 1;
                    }
                    Op::Reopen { seg } => {
                        let seg = usize::from(seg) % n;
                        s.reopen(&[seg as u32], &mut ev).unwrap();
                        closures[seg] = closures[seg].saturating_sub(1);
                    }
                    Op::Advance { steps } => {
                        for _ in 0..steps {
                            k += 1;
                            let was_release = before.is_release_step(k) || s.is_release_step(k);
                            let snapshot = s.clone();
                            let r = s.step(&g, k, &mut ev).unwrap();
                            prop_assert_eq!(r.released, was_release);
                            // Strict: whoever was served at this release was submitted no
                            // later than anyone still waiting.
                            if strict {
                                for e in &ev {
                                    if let Event::Allocated { uas, .. } = *e {
                                        let t = s.flight(uas).map_or(0, |f| f.request.submitted);
                                        prop_assert!(s.waiting().all(|w| w.submitted >= t));
                                    }
                                }
                            }
                            if !r.released {
                                prop_assert!(s.owner == snapshot.owner);
                            }
                            // Only completed segments are released.
                            for f in snapshot.flights() {
                                for &seg in &snapshot.path(f)[usize::from(f.completed)..] {
                                    if let Some(now) = s.flight(f.request.uas) {
                                        prop_assert_eq!(s.owner_of(seg), Some(now.request.uas));
                                    }
                                }
                            }
                            ev.clear();
                        }
                    }
                }
                check(&s, &g)?;
                for (seg, &c) in closures.iter().enumerate().take(n) {
                    prop_assert_eq!(s.is_closed(seg as u16), c > 0, "segment {} closures {}", seg, c);
                }
            }
        }
    }
}
