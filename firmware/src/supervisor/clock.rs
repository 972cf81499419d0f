//! The clock and release steps (Rule 2), conformance and overdue flights.

use super::*;

impl<
        const SEGS: usize,
        const FLIGHTS: usize,
        const PATH: usize,
        const QUEUE: usize,
        const WINDOWS: usize,
        const STATES: usize,
        const SEARCH: usize,
        const POOL: usize,
    > Supervisor<SEGS, FLIGHTS, PATH, QUEUE, WINDOWS, STATES, SEARCH, POOL>
{
    /// Moves the clock to `k`; whether `k` is a release step. `k` equal to the clock is not
    /// one (it ran already); a `k` past the next release step is refused.
    pub(super) fn advance_to(&mut self, k: Tick) -> Result<bool, CommandError> {
        if k < self.k {
            return Err(CommandError::TimeWentBackwards { now: self.k });
        }
        if k == self.k {
            return Ok(false);
        }
        // No release step lies in (now, next), so `k <= next` is one iff it is `next`.
        let next = self.next_release_step();
        if let Some(next) = next.filter(|&next| next < k) {
            return Err(CommandError::SkipsReleaseStep { next });
        }
        self.k = k;
        Ok(next == Some(k))
    }

    /// Conformance phase (physical motion, every step the clock moves): each flight still
    /// flying is judged by how far behind its plan it is ([`motion::judge`]), and a change of
    /// standing is an event.
    pub(super) fn watch_conformance(&mut self, ev: &mut Events<'_>) {
        if self.cfg.motion != Motion::Physical {
            return;
        }
        let (k, dt) = (self.k, self.dt_s());
        let (tol, cont) = (
            self.cfg.nonconforming_after_s as f32,
            self.cfg.contingent_after_s as f32,
        );
        for f in self.flights.iter_mut().flatten() {
            if f.done() || f.speed_cm_s == 0 {
                continue;
            }
            let elapsed = k.saturating_sub(f.t_alloc) as f32 * dt;
            let late_s = motion::late_s(elapsed, f.reported_m, cm_s(f.speed_cm_s));
            let (was, now) = (
                f.conformance(),
                motion::judge(f.conformance(), late_s, tol, cont),
            );
            if now == was {
                continue;
            }
            f.set_conformance(now);
            ev.emit(standing_event(f.request.uas, now, late_s));
        }
    }

    /// A step, seconds.
    pub(super) fn dt_s(&self) -> f32 {
        self.cfg.dt_ms as f32 / 1000.0
    }

    /// Release phase: the segments flight `slot` travelled since the last release leave
    /// W-bar.
    pub(super) fn release_travelled(
        &mut self,
        slot: usize,
        report: &mut StepReport,
        ev: &mut Events<'_>,
    ) {
        let Some(Some(f)) = self.flights.get_mut(slot) else {
            return;
        };
        let (from, to) = (usize::from(f.released), usize::from(f.completed));
        let uas = f.request.uas;
        f.released = f.completed;
        let freed = release(
            &mut self.owner,
            slot,
            self.paths.run(f).get(from..to).unwrap_or(&[]),
        );
        if freed == 0 {
            return;
        }
        report.segments_released += u32::from(freed);
        ev.emit(Event::Released {
            uas,
            from: from as u16,
            segments: freed,
        });
    }

    /// Overdue phase: a flight still flying at or after its T_check is marked and told (at
    /// this release and every later one).
    pub(super) fn flag_overdue(&mut self, slot: usize, ev: &mut Events<'_>) {
        let k = self.k;
        let Some(Some(f)) = self.flights.get_mut(slot) else {
            return;
        };
        if f.done() || k < f.t_check {
            return;
        }
        f.flags |= Flight::OVERDUE;
        ev.emit(Event::Overdue {
            uas: f.request.uas,
            t_check: f.t_check,
        });
    }

    /// A finished flight keeps its slot until its T_check, which stays a release step; then
    /// the slot is free.
    pub(super) fn free_if_finished(&mut self, slot: usize) {
        let k = self.k;
        if let Some(f) = self.flights.get_mut(slot) {
            let finished = f.as_ref().is_some_and(|f| {
                f.done() && usize::from(f.released) == usize::from(f.len) && k >= f.t_check
            });
            if finished {
                *f = None;
            }
        }
    }
}
