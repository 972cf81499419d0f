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
//! The reservation policy is the type parameter `P` ([`Policy`]): [`WholePath`], the paper's
//! lock, or [`TimeWindows`], reserving in time. It is fixed when the supervisor is built,
//! and its scratch is part of its type.
//!
//! Memory: see [`Supervisor::BYTES`]; under the whole-path lock it is `20 * SEARCH` for the
//! A*'s slots, `2 * SEGS` for the owner/closed byte and the closure count per segment,
//! `2 * POOL` for the path store all flights share, and about 60 bytes per flight
//! ([`ram_bytes`], the one place the formula is written, for sizing before the type exists);
//! reserving in time the window table and SIPP's states (7 bytes per segment, 12 per
//! window, 32 per state) take the A* slots' place.
//!
//! The files, one concern each: this one holds the type, attach, the accessors and [`step`]
//! (the list of its phases); `policy` the reservation policy's trait, `whole_path` and
//! `windows` its two implementations; [`config`](Config) the capacities, policies and requests;
//! `error` the refusals; `event` the events, the [`Outbox`] and the replies; `flight` a
//! flight and where it stood; `path_store` the path store all flights share; `queue` the
//! requests and the waiting queue; `clock` the release steps, conformance and overdue flights;
//! `flight_reports` progress, arrival and cancellation; `closures` the anomalies; `windows`
//! reserving in time; `restore` a restarted station; `tests` the tests.
//!
//! [`step`]: Supervisor::step

use heapless::Vec;
use skyroad_shared::graph::RouteMetric;
use skyroad_shared::GraphView;

use crate::astar::{metric, End, SearchError, SearchScratch, Seg};
use crate::motion::{self, Conformance, Motion};
use crate::reservations::{ReservationTable, ReserveError};
use crate::sipp::{Ask, SippError, SippScratch};
use policy::{sealed, Airspace, Plan};

mod clock;
mod closures;
mod config;
mod error;
mod event;
mod flight;
mod flight_reports;
mod path_store;
mod policy;
mod queue;
mod restore;
#[cfg(test)]
mod tests;
mod whole_path;
mod windows;

pub use closures::in_box;
pub use config::*;
pub use error::*;
pub use event::*;
pub use flight::*;
use path_store::{PathStore, Restoring, RestoringWindows, SlotRef};
pub use policy::Policy;
pub use whole_path::WholePath;
pub use windows::TimeWindows;

/// RAM of a supervisor with these capacities, bytes, before the type exists (`build-graph`
/// prints it for a graph): 2 per segment (the owner/closed byte, the closure count), 20 per
/// search slot, 2 per segment of the path store, 64 per
/// flight, 28 per waiting request (the longest path, `PATH`, costs no RAM: paths share the
/// store). Under the whole-path lock (a board's default build). Within 512 bytes and 8 per flight of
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

pub use crate::time::{Step, Tick};
/// Identifier of a UAS (unique among flights in the airspace).
pub type UasId = u32;

/// Default N_T: release every 50 steps, as in the paper's simulation.
pub const DEFAULT_N_T: u32 = 50;
/// Default longest wait of a request that found no path.
pub const DEFAULT_MAX_WAIT: u32 = 50;
/// Owner byte: this bit marks a closed segment; the low 7 bits are the flight slot + 1.
const CLOSED_BIT: u8 = 0x80;
const OWNER_MASK: u8 = 0x7f;

/// Whether segment `s` is in the owner table and closed.
#[inline]
fn closed(owner: &[u8], s: Seg) -> bool {
    owner
        .get(usize::from(s))
        .is_some_and(|o| o & CLOSED_BIT != 0)
}

/// Whether segment `s` is in the owner table and not closed (held or not).
#[inline]
fn open(owner: &[u8], s: Seg) -> bool {
    owner
        .get(usize::from(s))
        .is_some_and(|o| o & CLOSED_BIT == 0)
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

/// Removes element `i` of `v`, keeping the order; nothing when there is none. (heapless's
/// `remove` panics past the end: behind the check the compiler drops that path.)
fn remove_at<T, const N: usize>(v: &mut Vec<T, N>, i: usize) {
    if i < v.len() {
        v.remove(i);
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Waiting {
    request: Request,
    seq: u32,
}

/// The supervisor, with its capacities in the type: `SEGS` segments, `FLIGHTS` flights (at
/// most [`MAX_FLIGHTS`] under the whole-path lock), `PATH` segments per path, `QUEUE`
/// waiting requests, the reservation policy `P` with its own capacities (by default the
/// whole-path lock with an A* slot for every segment; [`TimeWindows`] reserves in time) and
/// `POOL` segments of the path store all flights share.
#[derive(Clone)]
pub struct Supervisor<
    const SEGS: usize,
    const FLIGHTS: usize,
    const PATH: usize,
    const QUEUE: usize,
    P: Policy = WholePath<SEGS>,
    const POOL: usize = { crate::REFERENCE_POOL },
> {
    cfg: Config,
    k: Step,
    graph_crc: Option<u32>,
    /// Segments of the attached graph (`<= SEGS`).
    segments: u32,
    owner: [u8; SEGS],
    /// Closures covering each segment; `owner`'s closed bit is set exactly where this is > 0.
    closures: [u8; SEGS],
    flights: [Option<Flight>; FLIGHTS],
    /// The path store all flights share.
    paths: PathStore<POOL>,
    queue: Vec<Waiting, QUEUE>,
    arrivals: u32,
    /// Ticks of the windows a step (reservations in time; 0 otherwise).
    ticks_per_step: u32,
    /// Restoring: the flight whose path is still arriving.
    restoring: Restoring,
    /// Restoring in time: the flight whose windows are still arriving.
    restoring_windows: RestoringWindows,
    /// The reservation policy and its scratch.
    policy: P,
}

impl<
        const SEGS: usize,
        const FLIGHTS: usize,
        const PATH: usize,
        const QUEUE: usize,
        P: Policy,
        const POOL: usize,
    > Supervisor<SEGS, FLIGHTS, PATH, QUEUE, P, POOL>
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
    /// The policy's scratch is sized for the supervisor's segments.
    const POLICY_FITS: () = assert!(P::SEGMENTS == SEGS, "the policy's SEGS differ");

    /// A supervisor at k = 0 with everything accessible (`const`: it can live in a static).
    /// Call [`Supervisor::attach`] before use.
    pub const fn new(cfg: Config) -> Self {
        #[allow(clippy::let_unit_value)]
        let () = Self::FLIGHTS_FIT;
        #[allow(clippy::let_unit_value)]
        let () = Self::POOL_FITS;
        #[allow(clippy::let_unit_value)]
        let () = Self::POLICY_FITS;
        Self {
            cfg,
            k: Step::ZERO,
            graph_crc: None,
            segments: 0,
            owner: [0; SEGS],
            closures: [0; SEGS],
            flights: [Self::NO_FLIGHT; FLIGHTS],
            paths: PathStore::new(),
            queue: Vec::new(),
            arrivals: 0,
            ticks_per_step: 0,
            restoring: Restoring::NONE,
            restoring_windows: RestoringWindows::NONE,
            policy: P::NEW,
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
        self.ticks_per_step = self.policy.attach(&self.cfg, FLIGHTS)?;
        self.k = Step::ZERO;
        self.owner = [0; SEGS];
        self.closures = [0; SEGS];
        self.flights = [Self::NO_FLIGHT; FLIGHTS];
        self.paths.clear();
        self.queue.clear();
        self.arrivals = 0;
        self.restoring = Restoring::NONE;
        self.restoring_windows = RestoringWindows::NONE;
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
    pub fn now(&self) -> Step {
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

    /// The flight holding a segment, if any (W-bar; reserving in time: the flight whose
    /// window covers the current step's tick).
    pub fn owner_of(&self, s: Seg) -> Option<UasId> {
        self.uas_of_tag(self.policy.holder(&self.owner, s, self.ticks(self.k)))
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
        closed(&self.owner, s)
    }

    /// How many closures cover a segment (0: open).
    pub fn closures_of(&self, s: Seg) -> u8 {
        self.closures.get(usize::from(s)).copied().unwrap_or(0)
    }

    /// Whether a segment is accessible (in W): in the supervisor's table, neither held
    /// (reserving in time: at the current step) nor closed.
    pub fn is_accessible(&self, s: Seg) -> bool {
        open(&self.owner, s) && self.owner_of(s).is_none()
    }

    /// Whether `k` is a release step: `k mod N_T == 0` or `k` in T_check.
    pub fn is_release_step(&self, k: Step) -> bool {
        k.get().checked_rem(self.cfg.n_t) == Some(0) || self.flights().any(|f| f.t_check == k)
    }

    /// The first release step after the current one: the next multiple of N_T or the
    /// nearest later T_check, whichever comes first (`None` past the end of time).
    pub fn next_release_step(&self) -> Option<Step> {
        let n_t = self.cfg.n_t.max(1);
        let periodic = (self.k.get() / n_t)
            .checked_add(1)
            .and_then(|m| m.checked_mul(n_t))
            .map(Step);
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
        k: Step,
        out: &mut impl Outbox,
    ) -> Result<StepReport, CommandError> {
        self.check_graph(g)?;
        let mut report = StepReport::default();
        let before = self.k;
        let release = self.advance_to(k)?;
        let mut ev = Events::new(out);
        // The policy's phases: whole path, conformance and the release step's (`whole_path`);
        // in time, re-timing and the windows' (`windows`).
        P::step(self, g, self.k != before, release, &mut report, &mut ev);
        report.lost_events = ev.lost();
        Ok(report)
    }
}

#[cfg(test)]
mod attach_tests {
    use super::*;
    use crate::supervisor::tests::*;

    #[test]
    fn capacity_errors_change_nothing() {
        let bytes = ring();
        let g = GraphView::from_bytes(&bytes).unwrap();
        let mut s = Box::new(Supervisor::<64, 3, 32, 1>::new(Config::DEFAULT));
        s.attach(&g).unwrap();
        s.submit(&g, req(1, 0, 1, Step(0))).unwrap();
        s.submit(&g, req(2, 4, 5, Step(0))).unwrap();
        // No path (segment 1 is held): queued; then the queue is full.
        assert_eq!(
            s.submit(&g, req(3, 1, 2, Step(0))).unwrap(),
            RequestReply::Queued
        );
        assert_eq!(
            s.submit(&g, req(4, 5, 6, Step(0))).unwrap(),
            RequestReply::Rejected(Rejected::QueueFull)
        );
        // The last flight slot, then a full flight table: refused at once, not queued.
        assert!(matches!(
            s.submit(&g, req(6, 2, 3, Step(0))).unwrap(),
            RequestReply::Allocated { .. }
        ));
        let before = s.clone();
        assert_eq!(
            s.submit(&g, req(4, 6, 7, Step(0))).unwrap(),
            RequestReply::Rejected(Rejected::FlightsFull)
        );
        assert_eq!(
            s.submit(&g, req(1, 6, 7, Step(0))).unwrap(),
            RequestReply::Rejected(Rejected::DuplicateUas)
        );
        assert_eq!(
            s.submit(&g, req(5, 6, 7, Step(3))).unwrap(),
            RequestReply::Rejected(Rejected::SubmittedInFuture)
        );
        assert!(s.owner == before.owner && s.flights == before.flights && s.queue == before.queue);
        // A path longer than PATH is refused with its length.
        let mut small = Box::new(Supervisor::<64, 2, 3, 1>::new(Config::DEFAULT));
        small.attach(&g).unwrap();
        assert_eq!(
            small.submit(&g, req(1, 0, 5, Step(0))).unwrap(),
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
        assert!(!s.is_release_step(Step(7)));
        let mut ev = TestOutbox::new();
        assert_eq!(s.step(&g, Step(1), &mut ev), Err(CommandError::WrongGraph));
        assert_eq!(
            s.submit(&g, req(1, 0, 1, Step(0))),
            Err(CommandError::WrongGraph)
        );
        assert_eq!(s.attach(&g), Err(CapacityError::Config));
        assert_eq!(s.close(&[1u32], &mut ev), Err(CommandError::NotASegment(1)));
    }

    #[test]
    fn an_unset_supervisor_is_configured_by_attach_with() {
        let bytes = ring();
        let g = GraphView::from_bytes(&bytes).unwrap();
        let mut s = Box::new(Sup::new(Config::UNSET));
        assert_eq!(s.attach(&g), Err(CapacityError::Config));
        let mut ev = TestOutbox::new();
        assert_eq!(
            s.submit(&g, req(1, 0, 1, Step(0))),
            Err(CommandError::WrongGraph)
        );
        // Refused settings leave the old ones.
        let bad = Config {
            alpha: 0.5,
            ..Config::DEFAULT
        };
        assert_eq!(s.attach_with(&g, bad), Err(CapacityError::Config));
        assert_eq!(*s.config(), Config::UNSET);
        assert_eq!(s.attach_with(&g, Config::DEFAULT), Ok(()));
        assert_eq!(*s.config(), Config::DEFAULT);
        assert!(s.submit(&g, req(1, 0, 1, Step(0))).is_ok());
        assert!(s.step(&g, Step(1), &mut ev).is_ok());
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
    fn each_policy_refuses_the_other_s_settings_and_ids_outside_its_table() {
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
        type Tw = Supervisor<8, 2, 8, 1, TimeWindows<8, 16, 64>>;
        let mut wp = Box::new(Supervisor::<8, 2, 8, 1>::new(in_time));
        assert_eq!(wp.attach(&g), Err(CapacityError::TimeWindows));
        let mut tw = Box::new(Tw::new(Config::DEFAULT));
        assert_eq!(tw.attach(&g), Err(CapacityError::WholePath));
        // Refused settings leave the old ones; each takes its own.
        assert_eq!(wp.attach_with(&g, Config::DEFAULT), Ok(()));
        assert_eq!(tw.attach_with(&g, in_time), Ok(()));
        assert!((0..8).all(|s| wp.is_accessible(s) && tw.is_accessible(s)));
        assert!(!wp.is_accessible(8) && !tw.is_accessible(8));
        assert_eq!(wp.windows_of(1).count(), 0);
    }

    #[test]
    fn sizes_are_pinned() {
        // The configuration the issue asks for: 16 384 segments, 64 flights, paths of 256,
        // with the reference's search slots and path store.
        type Big = Supervisor<16_384, 64, 256, 64, WholePath<16_384, 8_192>, 16_384>;
        const { assert!(Big::BYTES <= 320 * 1024) };
        // Pinned (on a 64-bit host) so growth is noticed; update the memory table of docs/firmware.md
        // with them.
        std::println!(
            "Big {} scratch {} flight {}",
            Big::BYTES,
            SearchScratch::<16_384, 8_192>::BYTES,
            core::mem::size_of::<Flight>()
        );
        assert_eq!(Big::BYTES, 235_464);
        assert_eq!(crate::ReferenceSupervisor::BYTES, Big::BYTES);
        // Reserving in time the reference configuration holds the window table (4 096
        // windows) and the planner (2 816 states), with 7 bytes a segment, in place of the
        // A*'s slots.
        assert_eq!(crate::ReferenceTimeSupervisor::BYTES, 325_600);
        // The formula others size with stays close to the type.
        fn close<const S: usize, const F: usize, const Q: usize, const C: usize, const P: usize>() {
            let real = Supervisor::<S, F, 256, Q, WholePath<S, C>, P>::BYTES;
            let formula = ram_bytes(S, F, Q, C, P);
            assert!(
                real.abs_diff(formula) <= 512 + 8 * F,
                "{S} {F} {Q} {C} {P}: {real} vs {formula}"
            );
        }
        close::<16_384, 64, 64, 8_192, 16_384>();
        close::<4096, 32, 32, 2_048, 2_048>();
        close::<1024, 8, 8, 1_024, 512>();
        close::<7_434, 64, 64, 4_096, 4_096>();
        close::<65_535, 127, 128, 32_768, 65_535>();
    }
}
