//! The firmware side of skyroad C-UTM: the supervisor of the paper's Algorithm 1 and the
//! bounded A* it allocates paths with, over a precomputed segment graph read in place
//! through [`skyroad_shared::GraphView`].
//!
//! `no_std`, no `alloc`, no panic reachable from input, and no `unsafe` but one instruction:
//! the FPU square root of the A* on hard-float ARM targets (`astar::sqrt`). Every capacity is a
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

pub use astar::{SearchError, SearchScratch, Seg};
pub mod link;
pub mod supervisor;

pub use link::Link;
pub use supervisor::{Config, Event, Outbox, Request, RequestReply, Supervisor};

/// The reference configuration of the issue: 16 384 segments, 64 flights, paths of up to 256
/// segments, 64 waiting requests. Checked at compile time, on every target, to fit 256 KiB
/// with the A* scratch included.
pub type ReferenceSupervisor = Supervisor<16_384, 64, 256, 64>;
const _: () = assert!(ReferenceSupervisor::BYTES <= 256 * 1024);
