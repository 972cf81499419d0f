//! The supervisor's configuration: capacities, policies and requests.

use super::*;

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
        max_wait: u32,
    },
}

impl NoPathPolicy {
    /// Steps a request without a path may wait after its submission (0: none, refused at
    /// once).
    pub const fn max_wait(self) -> u32 {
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
    /// N_T, the release period (>= 1), steps.
    pub n_t: u32,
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
    pub submitted: Step,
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
