//! What the supervisor tells: events, the outbox they go into, and its replies.

use super::*;

/// What the supervisor tells the world outside replies.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Event {
    /// A waiting request got its path.
    Allocated {
        /// The UAS.
        uas: UasId,
        /// Step of allocation.
        t_alloc: Step,
        /// Rule 1: steps allowed for the path.
        t_max: u32,
        /// Eq. 3.
        t_check: Step,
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
        t_check: Step,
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

/// The outbox as the supervisor's phases see it: it counts the events the outbox could not
/// take, so that no phase returns a count of its own; a command's report reads it once.
pub(super) struct Events<'a> {
    out: &'a mut dyn Outbox,
    lost: u32,
}

impl<'a> Events<'a> {
    pub(super) fn new(out: &'a mut dyn Outbox) -> Self {
        Self { out, lost: 0 }
    }

    /// Queues an event, or counts it lost when the outbox is full.
    pub(super) fn emit(&mut self, e: Event) {
        if self.out.push(e).is_err() {
            self.lost += 1;
        }
    }

    /// Events the outbox could not take so far.
    pub(super) fn lost(&self) -> u32 {
        self.lost
    }
}

/// The reply to a request.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum RequestReply {
    /// A path was reserved.
    Allocated {
        /// Rule 1: steps allowed for the path.
        t_max: u32,
        /// Eq. 3.
        t_check: Step,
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::supervisor::tests::*;

    /// Every event a phase could not hand over is counted in the report, once: two supervisors
    /// run the same commands, one into an outbox that takes everything and one into an outbox
    /// that takes nothing, and at every step (release, overdue, a queued request served) and
    /// every closure the second's count is what the first received.
    #[test]
    fn a_full_outbox_counts_every_event_it_could_not_take() {
        let bytes = ring();
        let g = GraphView::from_bytes(&bytes).unwrap();
        let cfg = Config {
            n_t: 4,
            ..Config::DEFAULT
        };
        let (mut a, mut b) = (Box::new(Sup::new(cfg)), Box::new(Sup::new(cfg)));
        a.attach(&g).unwrap();
        b.attach(&g).unwrap();
        let mut none: Vec<Event, 0> = Vec::new();
        let mut seen = 0;
        for s in [&mut a, &mut b] {
            // Flight 1 holds 0..3, so flight 2's request for 1..2 waits; flight 3 never reports
            // and goes overdue.
            assert!(matches!(
                s.submit(&g, req(1, 0, 3, Step(0))).unwrap(),
                RequestReply::Allocated { .. }
            ));
            assert_eq!(
                s.submit(&g, req(2, 1, 2, Step(0))).unwrap(),
                RequestReply::Queued
            );
            assert!(matches!(
                s.submit(&g, req(3, 5, 6, Step(0))).unwrap(),
                RequestReply::Allocated { .. }
            ));
        }
        for k in 1..=12 {
            if k == 2 {
                for s in [&mut a, &mut b] {
                    s.progress(1, 4).unwrap();
                }
            }
            let mut all = TestOutbox::new();
            let ra = a.step(&g, Step(k), &mut all).unwrap();
            let rb = b.step(&g, Step(k), &mut none).unwrap();
            assert_eq!(ra.lost_events, 0);
            assert_eq!(rb.lost_events as usize, all.len(), "step {k}: {all:?}");
            assert_eq!((ra.released, ra.served), (rb.released, rb.served));
            seen += all.len();
        }
        // Flight 3's path is ahead of it: closing its segment blocks it.
        let mut all = TestOutbox::new();
        let ra = a.close(&[6], &mut all).unwrap();
        let rb = b.close(&[6], &mut none).unwrap();
        assert_eq!((ra.lost_events, rb.lost_events as usize), (0, all.len()));
        assert!(all
            .iter()
            .any(|e| matches!(e, Event::PathBlocked { uas: 3, .. })));
        // The steps told of a release, an overdue flight and the queued request served.
        assert!(seen >= 3, "{seen}");
    }
}
