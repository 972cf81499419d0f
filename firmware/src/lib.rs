//! The firmware side of skyroad C-UTM: the supervisor of the paper's Algorithm 1 and the
//! bounded A* it allocates paths with, over a precomputed segment graph read in place
//! through [`skyroad_shared::GraphView`].
//!
//! `no_std`, no `alloc`, no panic reachable from input, and no `unsafe` but in two places:
//! the FPU square root of the A* on hard-float ARM targets (`astar::sqrt`) and the
//! Cortex-M4's SIMD instructions of its landmark bound there (`astar::pair_max`, both
//! register-only inline assembly). The reservation policy is a type parameter of the
//! supervisor ([`Policy`]: [`WholePath`] or [`TimeWindows`]), so a build carries only its
//! own policy's scratch. Every capacity is a
//! const generic or a named constant, and exceeding one is a typed error. The same code runs
//! on the ground-station MCU, in `host-tools`, and in the tests.
#![cfg_attr(not(test), no_std)]
#![deny(missing_docs)]
#![deny(unsafe_code)]
#![deny(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]
// Tests may panic: that is how they fail.
#![cfg_attr(
    test,
    allow(
        clippy::unwrap_used,
        clippy::expect_used,
        clippy::panic,
        clippy::indexing_slicing
    )
)]

pub mod astar;
pub mod boot;

pub use astar::{SearchError, SearchScratch, Seg};
pub mod link;
pub mod metric;
pub mod motion;
pub mod radix;
pub mod reservations;
pub mod sipp;
pub mod supervisor;
pub mod time;

pub use link::Link;
pub use supervisor::{
    Airframe, Config, Event, Outbox, Policy, Request, RequestReply, Reservation, Supervisor,
    TimeWindows, WholePath,
};
pub use time::{Step, Tick};

/// Segments of the reference configuration (the host's `build-graph --firmware-segments`
/// default checks a graph against it).
pub const REFERENCE_SEGMENTS: usize = 16_384;
/// Flights at once in the reference configuration.
pub const REFERENCE_FLIGHTS: usize = 64;
/// Segments per path in the reference configuration.
pub const REFERENCE_PATH: usize = 256;
/// Waiting requests in the reference configuration.
pub const REFERENCE_QUEUE: usize = 64;

/// Segments one search may reach in the reference configuration (its A* slots): half the
/// segments. A search that would reach more is refused ([`astar::SearchError::ScratchFull`]).
pub const REFERENCE_SEARCH: usize = 8_192;
/// Path segments held by all flights at once in the reference configuration: every flight's
/// longest path, so its path store is never full.
pub const REFERENCE_POOL: usize = REFERENCE_FLIGHTS * REFERENCE_PATH;

/// Search slots of a graph-sized board build by default (`SKYROAD_SEARCH`; fewer for a graph
/// with fewer segments): the most segments one A* search may reach, 20 bytes each. On the
/// example city 100 UAS over 1 000 steps fare as with unbounded memory (`bench firmware`
/// compares); with 1 792, 3 of them did not.
pub const BOARD_SEARCH: usize = 2_304;
/// Path store of a graph-sized board build by default (`SKYROAD_POOL`): the segments all
/// flights' paths hold at once, 2 bytes each. 64 segments a flight at the reference
/// configuration's 64 flights.
pub const BOARD_POOL: usize = 4_096;

/// Time windows held at once in the reference configuration (reservations in time).
pub const REFERENCE_WINDOWS: usize = 4_096;
/// Planner states per search in the reference configuration (reservations in time).
pub const REFERENCE_STATES: usize = 2_816;

/// The reference configuration: [`REFERENCE_SEGMENTS`] segments, [`REFERENCE_FLIGHTS`]
/// flights, paths of up to [`REFERENCE_PATH`] segments, [`REFERENCE_QUEUE`] waiting
/// requests, the whole-path lock with [`REFERENCE_SEARCH`] A* slots and a path store of
/// [`REFERENCE_POOL`]. Checked at compile time, on every target, to fit 320 KiB with the
/// search's memory included.
pub type ReferenceSupervisor = Supervisor<
    REFERENCE_SEGMENTS,
    REFERENCE_FLIGHTS,
    REFERENCE_PATH,
    REFERENCE_QUEUE,
    WholePath<REFERENCE_SEGMENTS, REFERENCE_SEARCH>,
    REFERENCE_POOL,
>;
const _: () = assert!(ReferenceSupervisor::BYTES <= 320 * 1024);

/// The reference configuration reserving in time: [`REFERENCE_WINDOWS`] windows and
/// [`REFERENCE_STATES`] planner states in place of the A* slots. Also checked to fit 320 KiB.
pub type ReferenceTimeSupervisor = Supervisor<
    REFERENCE_SEGMENTS,
    REFERENCE_FLIGHTS,
    REFERENCE_PATH,
    REFERENCE_QUEUE,
    TimeWindows<REFERENCE_SEGMENTS, REFERENCE_WINDOWS, REFERENCE_STATES>,
    REFERENCE_POOL,
>;
const _: () = assert!(ReferenceTimeSupervisor::BYTES <= 320 * 1024);
