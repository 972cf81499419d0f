//! A flight: its request, its place in the path store, its clocks.

use super::*;

/// A flight.
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Flight {
    /// The request it serves.
    pub request: Request,
    /// Where its path (start and goal included) lies in the supervisor's path store:
    /// [`Supervisor::path`].
    pub(super) at: u16,
    /// Segments on its path.
    pub(super) len: u16,
    /// Segments completed (reported progress).
    pub completed: u16,
    /// Segments already released (`<= completed`).
    pub released: u16,
    /// Step of allocation.
    pub t_alloc: Step,
    /// Rule 1: steps allowed for the path.
    pub t_max: u32,
    /// `t_alloc + t_max` (Eq. 3).
    pub t_check: Step,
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
    pub(super) flags: u8,
}

impl Flight {
    /// Segments on its path, start and goal included ([`Supervisor::path`] has them).
    pub fn path_len(&self) -> u16 {
        self.len
    }

    pub(super) const DONE: u8 = 1;
    pub(super) const OVERDUE: u8 = 2;
    pub(super) const NONCONFORMING: u8 = 4;
    pub(super) const CONTINGENT: u8 = 8;
    /// A [`Event::Conflict`] was sent since the last successful re-timing.
    pub(super) const CONFLICT: u8 = 16;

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

    pub(super) fn set_conformance(&mut self, c: Conformance) {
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

/// Where a restored flight stood ([`Supervisor::restore_flight`]).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Standing {
    /// Step of allocation.
    pub t_alloc: Step,
    /// Rule 1: steps allowed for the path.
    pub t_max: u32,
    /// Eq. 3.
    pub t_check: Step,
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
