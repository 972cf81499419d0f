//! The reservation policy: how the supervisor holds airspace for a flight, fixed when the
//! supervisor is built (its type parameter `P`). Two implement it, each in its own file:
//! [`WholePath`] (`whole_path.rs`, the paper's lock: a flight holds every segment of its path
//! from allocation until the release step after it passed) and [`TimeWindows`]
//! (`windows.rs`: a flight holds each segment for a window of ticks planned by SIPP).
//!
//! A policy's scratch is part of its own type: a whole-path supervisor carries the A*'s
//! slots and no window table, one reserving in time the window table and SIPP's states and
//! no A* slots. The supervisor keeps what both share (the flights, the path store, the
//! queue, the closures, the clock) and calls the policy where they differ: at attach, to
//! plan and hold a path, to give one back, to tell who holds a segment, in each step's
//! work, and to restore windows.

use super::*;

/// What a policy found for a request: the path and, reserving in time, the ticks from now
/// to the planned arrival (ground delay and hovering included).
pub(super) struct Plan<const PATH: usize> {
    pub path: Vec<Seg, PATH>,
    pub planned_ticks: Option<u32>,
}

/// What a policy may read of the supervisor while it plans.
pub(super) struct Airspace<'a> {
    pub cfg: &'a Config,
    /// The current step.
    pub k: Step,
    /// Ticks of the windows a step ([`Policy::attach`]'s answer).
    pub ticks_per_step: u32,
    /// Per segment the owner/closed byte (see `CLOSED_BIT`).
    pub owner: &'a [u8],
    /// Segments of the attached graph.
    pub segments: u32,
}

impl Airspace<'_> {
    /// Whether segment `s` is closed.
    pub fn closed(&self, s: Seg) -> bool {
        closed(self.owner, s)
    }
}

/// A reservation policy (see the module docs). Implemented by [`WholePath`] and
/// [`TimeWindows`] only (its work is the crate's own supertrait, `sealed::Reserve`): the
/// supervisor's invariants are written for these two.
pub trait Policy: Clone + sealed::Reserve {
    /// Segments the policy's scratch is sized for: the supervisor's `SEGS` (checked when the
    /// supervisor type is built).
    const SEGMENTS: usize;
    /// Whether flights hold windows in time rather than whole paths.
    const IN_TIME: bool;
    /// A fresh policy. All zero bytes, so that a supervisor in a static is in `.bss`.
    const NEW: Self;
}

pub(super) mod sealed {
    use super::*;

    /// The policy's work, as the supervisor calls it: a supertrait of [`Policy`] that only
    /// this crate can name or implement (its calls reach into the supervisor's state, whose
    /// types are the crate's: hence `private_interfaces`, as no one outside can call them).
    #[allow(private_interfaces)]
    pub trait Reserve: Sized {
        /// Checks the settings `cfg` for a supervisor of `flights` flight slots against this
        /// policy and, if they are accepted, forgets every reservation. The ticks of the windows
        /// a step (0 for a policy without windows).
        fn attach(&mut self, cfg: &Config, flights: usize) -> Result<u32, CapacityError>;

        /// A path for `req`, to be flight `tag`'s (slot + 1), over what `air` leaves open. Reserving
        /// in time its windows are held here, and only if `room(n)` says the path store has room
        /// for its `n` segments; the whole-path lock holds the path at [`Policy::hold`]. On any
        /// error nothing is held.
        fn plan<const PATH: usize>(
            &mut self,
            g: &GraphView<'_>,
            air: &Airspace<'_>,
            req: Request,
            tag: u8,
            room: impl FnOnce(usize) -> bool,
        ) -> Result<Plan<PATH>, Rejected>;

        /// Flight `slot`'s planned `path` is stored: the whole-path lock holds it (W-bar gains
        /// it); reserving in time its windows are held already.
        fn hold(&mut self, owner: &mut [u8], slot: usize, path: &[Seg]);

        /// Flight `slot` gives back everything it holds on `path` (a cancel, or its slot freed);
        /// how many segments or windows.
        fn release(&mut self, owner: &mut [u8], slot: usize, path: &[Seg]) -> usize;

        /// The owner tag (slot + 1; 0: none) of the flight holding segment `s` at tick `now`.
        fn holder(&self, owner: &[u8], s: Seg, now: Tick) -> u8;

        /// Flight `tag`'s window on `path[i]` (`None` without windows, or once it has left the
        /// pool).
        fn window(&self, tag: u8, path: &[Seg], i: usize) -> Option<(Seg, Tick, Tick)>;

        /// Restoring a rebooted station: flight `tag` holds the windows `wanted` again (`None`:
        /// this policy holds no windows).
        fn restore_windows(
            &mut self,
            tag: u8,
            wanted: impl Iterator<Item = (Seg, Tick, Tick)> + Clone,
        ) -> Option<Result<(), ReserveError>>;

        /// The policy's part of [`Supervisor::step`] to `sup`'s current step, after its clock
        /// moved (`moved`) and, when `release`, at a release step.
        fn step<
            const SEGS: usize,
            const FLIGHTS: usize,
            const PATH: usize,
            const QUEUE: usize,
            const POOL: usize,
        >(
            sup: &mut Supervisor<SEGS, FLIGHTS, PATH, QUEUE, Self, POOL>,
            g: &GraphView<'_>,
            moved: bool,
            release: bool,
            report: &mut StepReport,
            ev: &mut Events<'_>,
        ) where
            Self: Policy;
    }
}
