//! A restarted station restored from the host's journal.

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
    /// Whether nothing happened since attach: step 0, no flight, no waiting request, no
    /// closure. Only then is a restore started ([`Supervisor::restore_clock`]).
    pub fn is_fresh(&self) -> bool {
        self.k == Step::ZERO
            && self.flights.iter().all(Option::is_none)
            && self.queue.is_empty()
            && self.closures.iter().all(|&c| c == 0)
    }

    /// Restoring after a restart, first step: the clock back to `k` (its release step, if
    /// it is one, counts as run). Refused unless [`Supervisor::is_fresh`]. Then closures
    /// ([`Supervisor::close`]), flights ([`Supervisor::restore_flight`]) and waiting requests
    /// ([`Supervisor::restore_waiting`]) go back in.
    pub fn restore_clock(&mut self, k: Step) -> Result<(), RestoreError> {
        if !self.is_fresh() {
            return Err(RestoreError::NotFresh);
        }
        self.k = k;
        Ok(())
    }

    /// Puts a flight back in `slot` as it stood, with the first part of its path of `len`
    /// segments (the rest follows in [`Supervisor::restore_path`] calls, nothing else until
    /// it is whole): the segments it had not released (`path[released..]`) are held again (a
    /// closed one stays closed). Checked first, so a refusal changes nothing: the slot free,
    /// the UAS new, the path a walk along the graph's edges from the request's start (to its
    /// goal, once whole) within the capacity, `released <= completed <= len`, `t_check =
    /// t_alloc + t_max`, allocation and submission not after the clock, the speed within the
    /// maximum, and no segment to hold held by another flight.
    pub fn restore_flight(
        &mut self,
        g: &GraphView<'_>,
        slot: usize,
        req: Request,
        (path, len): (&[Seg], u16),
        st: Standing,
    ) -> Result<(), RestoreError> {
        self.check_graph(g).map_err(|_| RestoreError::BadPath)?;
        if !self.restore_complete() {
            return Err(RestoreError::Incomplete);
        }
        if !matches!(self.flights.get(slot), Some(None)) {
            return Err(RestoreError::SlotTaken(slot));
        }
        if self.slot_of(req.uas).is_some() || self.queue.iter().any(|w| w.request.uas == req.uas) {
            return Err(RestoreError::Duplicate);
        }
        if usize::from(len) > PATH || path.is_empty() || path.len() > usize::from(len) {
            return Err(RestoreError::BadPath);
        }
        let physical = self.cfg.motion == Motion::Physical;
        let fields_ok = st.released <= st.completed
            && st.completed <= len
            && st.t_alloc.checked_add(st.t_max) == Some(st.t_check)
            && st.t_alloc <= self.k
            && req.submitted <= st.t_alloc
            && (!physical || req.speed_cm_s <= self.cfg.max_speed_cm_s)
            && st.reported_m.is_finite()
            && st.reported_m >= 0.0
            && (!st.done || st.completed == len);
        if !fields_ok {
            return Err(RestoreError::BadField);
        }
        if path.first().map(|&s| u32::from(s)) != Some(req.start) {
            return Err(RestoreError::BadPath);
        }
        let mut f = Flight {
            request: req,
            // Placed when its first part is stored (`extend_restored`).
            at: 0,
            len: 0,
            completed: st.completed,
            released: st.released,
            t_alloc: st.t_alloc,
            t_max: st.t_max,
            t_check: st.t_check,
            speed_cm_s: match (self.cfg.motion, req.speed_cm_s) {
                (Motion::Paper, _) => 0,
                (Motion::Physical, 0) => self.cfg.max_speed_cm_s,
                (Motion::Physical, v) => v,
            },
            length_m: 0.0,
            reported_m: st.reported_m,
            flags: 0,
        };
        f.set_conformance(st.conformance);
        if st.done {
            f.flags |= Flight::DONE;
        }
        if st.overdue {
            f.flags |= Flight::OVERDUE;
        }
        if st.conflict {
            f.flags |= Flight::CONFLICT;
        }
        self.extend_restored(g, slot, f, path, len)
    }

    /// More of the path of the flight restored last ([`Supervisor::restore_flight`]), checked
    /// as its first part was.
    pub fn restore_path(
        &mut self,
        g: &GraphView<'_>,
        uas: UasId,
        more: &[Seg],
    ) -> Result<(), RestoreError> {
        self.check_graph(g).map_err(|_| RestoreError::BadPath)?;
        let Restoring { slot, len } = self.restoring;
        let Some(slot) = slot.get() else {
            return Err(RestoreError::Incomplete);
        };
        let Some(Some(f)) = self.flights.get(slot) else {
            return Err(RestoreError::Incomplete);
        };
        if f.request.uas != uas {
            return Err(RestoreError::Incomplete);
        }
        let f = f.clone();
        self.extend_restored(g, slot, f, more, len)
    }

    /// Whether no restored flight waits for the rest of its path or of its windows.
    pub fn restore_complete(&self) -> bool {
        self.restoring.slot == SlotRef::NONE && self.restoring_windows.slot == SlotRef::NONE
    }

    /// Reserving in time: the windows of the flight restored last (its path whole) for its
    /// next path positions, from position 0 on, as the wire gives them: `(after, ticks)`,
    /// the start `after` ticks after the previous window's start (the first: after the
    /// allocation step's tick) and `ticks` long, or `(0, 0)` for a window that had left the
    /// pool. Checked first, so a refusal changes nothing: positions within the path, no
    /// window overlapping another flight's ([`RestoreError::Held`]) or one of its own, room
    /// in the pool. Until every position has its window nothing else is restored.
    pub fn restore_windows(
        &mut self,
        uas: UasId,
        windows: impl Iterator<Item = (u32, u32)> + Clone,
    ) -> Result<(), RestoreError> {
        let RestoringWindows {
            slot: which,
            next,
            last: prev,
        } = self.restoring_windows;
        let Some(Some(f)) = which.get().and_then(|slot| self.flights.get(slot)) else {
            return Err(RestoreError::Incomplete);
        };
        let n = windows.clone().count();
        let at = usize::from(next);
        if f.request.uas != uas || n == 0 || at + n > usize::from(f.len) {
            return Err(RestoreError::Incomplete);
        }
        // Decoded first: a gap that overflows, or an empty window with a gap, is refused.
        let mut last = prev;
        for (after, ticks) in windows.clone() {
            match (after, ticks) {
                (0, 0) => {}
                (_, 0) => return Err(RestoreError::BadField),
                _ => {
                    last = last.checked_add(after).ok_or(RestoreError::BadField)?;
                    last.checked_add(ticks).ok_or(RestoreError::BadField)?;
                }
            }
        }
        let path = self.paths.run(f).get(at..at + n).unwrap_or(&[]);
        let wanted = path
            .iter()
            .zip(windows)
            .scan(prev, |p, (&s, (after, ticks))| {
                if ticks == 0 {
                    return Some(None);
                }
                *p = p.saturating_add(after);
                Some(Some((s, *p, p.saturating_add(ticks))))
            })
            .flatten();
        let own = which.tag();
        let Some(held) = self.policy.restore_windows(own, wanted) else {
            return Err(RestoreError::Incomplete);
        };
        match held {
            Ok(()) => {}
            Err(ReserveError::Conflict { segment, held }) if held.owner != own => {
                let by = self.uas_of_tag(held.owner).unwrap_or(0);
                return Err(RestoreError::Held { segment, by });
            }
            Err(ReserveError::PoolFull { needed, free }) => {
                return Err(RestoreError::PoolFull { needed, free })
            }
            Err(ReserveError::NotASegment(_)) => return Err(RestoreError::BadPath),
            Err(_) => return Err(RestoreError::BadField),
        }
        let next = at + n;
        self.restoring_windows = if next == usize::from(f.len) {
            RestoringWindows::NONE
        } else {
            RestoringWindows {
                slot: which,
                next: next as u16,
                last,
            }
        };
        Ok(())
    }

    /// Flight `f` (in `slot` or about to be) with `more` appended to its path of `len` when
    /// whole: checked, then its new segments held and `f` stored.
    pub(super) fn extend_restored(
        &mut self,
        g: &GraphView<'_>,
        slot: usize,
        mut f: Flight,
        more: &[Seg],
        len: u16,
    ) -> Result<(), RestoreError> {
        let at = usize::from(f.len);
        if at + more.len() > usize::from(len) || more.is_empty() {
            return Err(RestoreError::Incomplete);
        }
        let edge = |a: Seg, b: Seg| g.successors(u32::from(a)).any(|t| t == u32::from(b));
        let mut prev = self.paths.run(&f).last().copied();
        let follows = more.iter().all(|&b| {
            let ok = prev.is_none_or(|a| edge(a, b));
            prev = Some(b);
            ok
        });
        let whole = at + more.len() == usize::from(len);
        if !follows
            || more.iter().any(|&s| u32::from(s) >= self.segments)
            || (whole && more.last().map(|&s| u32::from(s)) != Some(f.request.goal))
        {
            return Err(RestoreError::BadPath);
        }
        let own = SlotRef::of(slot).tag();
        // Reserving in time a flight holds windows, restored next, not segments.
        let in_time = P::IN_TIME;
        let held = more
            .iter()
            .enumerate()
            .filter(|&(i, _)| !in_time && at + i >= usize::from(f.released))
            .map(|(_, &s)| s);
        for s in held.clone() {
            let tag = self.owner.get(usize::from(s)).copied().unwrap_or(0) & OWNER_MASK;
            if tag != 0 && tag != own {
                let by = self.uas_of_tag(tag).unwrap_or(0);
                return Err(RestoreError::Held { segment: s, by });
            }
        }
        if at == 0 {
            // The flight's first part: its whole run is taken now (the last refusal, so a
            // refused part changes nothing), and later packings keep it whole.
            f.at = self
                .paths
                .room_for(usize::from(len), &mut self.flights, self.restoring)
                .ok_or(RestoreError::PathsFull)?;
        }
        self.paths.write(usize::from(f.at) + at, more);
        f.len += more.len() as u16;
        for s in held {
            if let Some(o) = self.owner.get_mut(usize::from(s)) {
                *o = (*o & CLOSED_BIT) | own;
            }
        }
        if whole && self.cfg.motion == Motion::Physical {
            f.length_m = motion::length_m(g, self.paths.run(&f));
        }
        self.restoring = if whole {
            Restoring::NONE
        } else {
            Restoring {
                slot: SlotRef::of(slot),
                len,
            }
        };
        if whole && in_time {
            self.restoring_windows = RestoringWindows {
                slot: SlotRef::of(slot),
                next: 0,
                last: self.ticks(f.t_alloc),
            };
        }
        if let Some(s) = self.flights.get_mut(slot) {
            *s = Some(f);
        }
        Ok(())
    }

    /// Puts a waiting request back, after those restored before it (restore them in the
    /// order they waited). Refused for a UAS already known, a submission after the clock or
    /// a full queue.
    pub fn restore_waiting(&mut self, req: Request) -> Result<(), RestoreError> {
        if !self.restore_complete() {
            return Err(RestoreError::Incomplete);
        }
        if self.slot_of(req.uas).is_some() || self.queue.iter().any(|w| w.request.uas == req.uas) {
            return Err(RestoreError::Duplicate);
        }
        let physical = self.cfg.motion == Motion::Physical;
        let in_order = self
            .queue
            .last()
            .is_none_or(|w| w.request.submitted <= req.submitted);
        if req.submitted > self.k
            || !in_order
            || (physical && req.speed_cm_s > self.cfg.max_speed_cm_s)
        {
            return Err(RestoreError::BadField);
        }
        let w = Waiting {
            request: req,
            seq: self.arrivals,
        };
        self.queue.push(w).map_err(|_| RestoreError::QueueFull)?;
        self.arrivals = self.arrivals.wrapping_add(1);
        Ok(())
    }

    /// The slot a UAS's flight is in (the order flights are handled in at a step).
    pub fn slot_of_uas(&self, uas: UasId) -> Option<usize> {
        self.slot_of(uas)
    }
}
