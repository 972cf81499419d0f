//! What a flight reports: progress, arrival, cancellation.

use super::*;

impl<
        const SEGS: usize,
        const FLIGHTS: usize,
        const PATH: usize,
        const QUEUE: usize,
        P: Policy,
        const POOL: usize,
    > Supervisor<SEGS, FLIGHTS, PATH, QUEUE, P, POOL>
{
    /// The flight of `uas`, if it is still flying.
    pub(super) fn flying_mut(&mut self, uas: UasId) -> Result<&mut Flight, CommandError> {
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
        let completed = motion::completed_at(g, self.paths.run(f), metres);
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
        let ahead = self.paths.run(f).get(from..).unwrap_or(&[]);
        let Some(i) = ahead.iter().position(|&s| u32::from(s) == segment) else {
            // On the path but behind: backwards; elsewhere: not on the path.
            let behind = self
                .paths
                .run(f)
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

    pub(super) fn free_slot(&mut self, slot: usize) -> usize {
        let mut freed = 0;
        if let Some(Some(f)) = self.flights.get(slot) {
            freed = self
                .policy
                .release(&mut self.owner, slot, self.paths.run(f));
        }
        if let Some(f) = self.flights.get_mut(slot) {
            *f = None;
        }
        freed
    }
}
