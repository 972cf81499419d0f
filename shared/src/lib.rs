//! Shared by the skyroad C-UTM host tools and firmware: the `graph.bin` segment-graph format
//! and the serial-link protocol.
//!
//! - [`protocol`]: every message on the link, and the capacities both sides are built with.
//! - [`frame`]: postcard payload, version byte and CRC-32 in a COBS frame ended by `0x00`;
//!   a fixed-buffer [`frame::FrameReader`] that resynchronises after garbage.
//! - [`graph`]: the versioned binary layout and [`GraphView`], a zero-copy, allocation-free
//!   reader that validates a blob once (magic, version, length, CRC-32, every index) so that
//!   its accessors cannot fail afterwards.
//! - `graph::encode` (feature `std`): the host-side writer.
//!
//! The crate is `no_std` unless the `std` feature is on, never allocates in the decoder, and
//! has no `unsafe`. Nothing reachable from a byte blob panics.
//!
//! ```
//! use skyroad_shared::graph::{GraphView, GraphError};
//! assert_eq!(GraphView::from_bytes(b"not a graph").err(), Some(GraphError::Truncated { needed: 92, got: 11 }));
//! ```
#![cfg_attr(not(any(test, feature = "std")), no_std)]
#![deny(missing_docs)]
#![forbid(unsafe_code)]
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

/// Protocol version, the first byte of every frame ([`frame`]) and the first field of the
/// hello ([`protocol::HelloInfo`]). Bumped on any change to the encoding of an existing
/// message; appending a variant to a table does not bump it (an older peer answers the new
/// variant with [`protocol::LinkError::BadMessage`], as for any unknown one).
pub const PROTOCOL_VERSION: u8 = 7;

pub mod frame;
pub mod graph;
pub mod protocol;
mod seeded_proptest;
pub mod sign;

pub use graph::{Direction, GraphError, GraphView, Seg, Segment, SegmentId};
