//! The clock and release steps (Rule 2), conformance and overdue flights.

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
    /// Moves the clock to `k`; whether `k` is a release step. `k` equal to the clock is not
    /// one (it ran already); a `k` past the next release step is refused.
    pub(super) fn advance_to(&mut self, k: Step) -> Result<bool, CommandError> {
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
            let elapsed = k.since(f.t_alloc) as f32 * dt;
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
        let freed = whole_path::release(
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::supervisor::tests::*;

    #[test]
    fn physical_motion_times_flights_by_length_and_speed_and_watches_conformance() {
        let bytes = ring();
        let g = GraphView::from_bytes(&bytes).unwrap();
        let physical = Config {
            n_t: 1000,
            motion: Motion::Physical,
            ..Config::DEFAULT
        };
        assert_eq!(
            Sup::new(Config {
                dt_ms: 0,
                ..physical
            })
            .attach(&g),
            Err(CapacityError::Config)
        );
        let mut s = Box::new(Sup::new(physical));
        s.attach(&g).unwrap();
        let mut ev = TestOutbox::new();
        s.step(&g, Step(1), &mut ev).unwrap();
        let at = |uas, speed_cm_s| Request {
            speed_cm_s,
            ..req(uas, 0, 3, Step(1))
        };
        // 0 -> 1 -> 2 -> 3: 30 m of centres. At 10 m/s (the default maximum, speed 0): 3 s,
        // 3 steps of 1 s; faster than the maximum is refused.
        assert_eq!(
            s.submit(&g, at(9, 1001)).unwrap(),
            RequestReply::Rejected(Rejected::SpeedAboveMax)
        );
        assert_eq!(
            s.submit(&g, at(1, 0)).unwrap(),
            RequestReply::Allocated {
                t_max: 3,
                t_check: Step(4),
                len: 4
            }
        );
        s.cancel(1).unwrap();
        // At 0.1 m/s the same path takes 300 s.
        assert_eq!(
            s.submit(&g, at(2, 10)).unwrap(),
            RequestReply::Allocated {
                t_max: 300,
                t_check: Step(301),
                len: 4
            }
        );
        // Progress in metres: segment 0 is left at 5 m, 1 at 15 m.
        s.progress_m(&g, 2, 4.0).unwrap();
        assert_eq!(s.flight(2).unwrap().completed, 0);
        s.progress_m(&g, 2, 15.0).unwrap();
        assert_eq!(s.flight(2).unwrap().completed, 2);
        assert_eq!(
            s.progress_m(&g, 2, 14.0),
            Err(CommandError::Backwards { completed: 2 })
        );
        assert_eq!(
            s.progress_m(&g, 2, f32::NAN),
            Err(CommandError::BadDistance)
        );
        // 15 m along at step 1 is where the plan has it at step 151: from then on it is
        // `k - 151` s late. More than 10 s late at step 162: Nonconforming.
        let mut seen = StdVec::new();
        for k in 2..=400 {
            ev.clear();
            s.step(&g, Step(k), &mut ev).unwrap();
            for e in &ev {
                match *e {
                    Event::Nonconforming { .. }
                    | Event::Contingent { .. }
                    | Event::Conforming { .. } => seen.push((k, *e)),
                    _ => {}
                }
            }
            if k == 170 {
                // 26 m is where the plan has it at step 261: ahead again, Conforming at the
                // next step; then late from step 261 on, Nonconforming past 10 s (step 272),
                // Contingent past 60 s (step 322).
                s.progress_m(&g, 2, 26.0).unwrap();
            }
        }
        assert_eq!(
            seen,
            [
                (162, Event::Nonconforming { uas: 2, late_s: 11 }),
                (171, Event::Conforming { uas: 2 }),
                (272, Event::Nonconforming { uas: 2, late_s: 11 }),
                (322, Event::Contingent { uas: 2, late_s: 61 }),
            ]
        );
        assert_eq!(s.flight(2).unwrap().conformance(), Conformance::Contingent);
        // A contingent flight keeps its reservations.
        assert_eq!(s.owner_of(3), Some(2));
    }

    #[test]
    fn time_runs_each_release_step_once_and_never_skips_one() {
        let bytes = ring();
        let g = GraphView::from_bytes(&bytes).unwrap();
        let mut s = Box::new(Sup::new(Config {
            n_t: 10,
            ..Config::DEFAULT
        }));
        s.attach(&g).unwrap();
        let mut ev = TestOutbox::new();
        // Step 0 ran at attach: again is nothing.
        assert_eq!(s.step(&g, Step(0), &mut ev).unwrap(), StepReport::default());
        assert_eq!(s.next_release_step(), Some(Step(10)));
        // T_check 4.
        s.submit(&g, req(1, 0, 3, Step(0))).unwrap();
        assert_eq!(s.next_release_step(), Some(Step(4)));
        assert_eq!(
            s.step(&g, Step(5), &mut ev),
            Err(CommandError::SkipsReleaseStep { next: Step(4) })
        );
        assert_eq!(s.now(), Step(0), "a refused jump changes nothing");
        s.step(&g, Step(2), &mut ev).unwrap();
        let r = s.step(&g, Step(4), &mut ev).unwrap();
        assert!(r.released);
        assert_eq!(
            ev.as_slice(),
            &[Event::Overdue {
                uas: 1,
                t_check: Step(4)
            }]
        );
        // The same step again: no second release, no repeated alert.
        ev.clear();
        assert_eq!(s.step(&g, Step(4), &mut ev).unwrap(), StepReport::default());
        assert!(ev.is_empty());
        assert_eq!(
            s.step(&g, Step(11), &mut ev),
            Err(CommandError::SkipsReleaseStep { next: Step(10) })
        );
        assert_eq!(s.step(&g, Step(10), &mut ev).map(|r| r.released), Ok(true));
        assert_eq!(
            s.step(&g, Step(9), &mut ev),
            Err(CommandError::TimeWentBackwards { now: Step(10) })
        );
        // Up to the next release step in one jump is fine.
        assert_eq!(s.step(&g, Step(20), &mut ev).map(|r| r.released), Ok(true));
        // Progress to a segment outside the graph names it.
        assert_eq!(s.progress_at(1, 99), Err(CommandError::NotASegment(99)));
    }
}
