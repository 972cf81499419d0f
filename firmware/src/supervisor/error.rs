//! What the supervisor refuses, and why.

use super::*;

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
        now: Step,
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
        next: Step,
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
    /// Reservations in time asked of a supervisor built with the whole-path lock, or of one
    /// reserving in time without a window pool or planner states (`WINDOWS` or `STATES` 0),
    /// without physical motion, or with a tick that does not divide the step.
    TimeWindows,
    /// The graph's landmarks were computed under another route metric than the one the
    /// supervisor prices routes with (a format-5 or older file: centre to centre). Their bound
    /// still holds (a centre-to-centre distance is never more than the flown one) but is
    /// looser, and the graph's figures and the search budgets were measured on flown ones: a
    /// stale graph is refused where it would be silently slower. Rebuild it.
    LandmarkMetric,
    /// The whole-path lock asked of a supervisor built to reserve in time
    /// ([`super::TimeWindows`]).
    WholePath,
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
            Self::WholePath => write!(
                f,
                "the whole-path lock asked of a supervisor built to reserve in time"
            ),
        }
    }
}

impl core::error::Error for CapacityError {}
