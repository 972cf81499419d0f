//! Requests: submitted, tried, queued and retried (Algorithm 1's first come, first served).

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
    /// Requests waiting for a path, in the order they will be retried.
    pub fn waiting(&self) -> impl Iterator<Item = &Request> {
        self.queue.iter().map(|w| &w.request)
    }

    /// A request arrives (at the current step). Tried at once; see the module docs.
    pub fn submit(
        &mut self,
        g: &GraphView<'_>,
        req: Request,
    ) -> Result<RequestReply, CommandError> {
        self.check_graph(g)?;
        if req.submitted > self.k {
            return Ok(RequestReply::Rejected(Rejected::SubmittedInFuture));
        }
        if self.slot_of(req.uas).is_some() || self.queue.iter().any(|w| w.request.uas == req.uas) {
            return Ok(RequestReply::Rejected(Rejected::DuplicateUas));
        }
        if self.cfg.motion == Motion::Physical && req.speed_cm_s > self.cfg.max_speed_cm_s {
            return Ok(RequestReply::Rejected(Rejected::SpeedAboveMax));
        }
        let w = Waiting {
            request: req,
            seq: self.arrivals,
        };
        // Waiting requests are sorted by (submission step, arrival): the first is the earliest.
        let key = |w: &Waiting| (w.request.submitted, w.seq);
        if self.cfg.queue == QueuePolicy::Strict
            && self.queue.first().is_some_and(|q| key(q) < key(&w))
        {
            // An earlier request still waits: this one waits behind it.
            return Ok(self.enqueue(w));
        }
        match self.try_allocate(g, req) {
            Ok((t_max, t_check, len)) => Ok(RequestReply::Allocated {
                t_max,
                t_check,
                len,
            }),
            // A full flight table is refused at once (FlightsFull: retry later); only a
            // request that lacks a path waits for one.
            // A wait of 0 steps is no wait: refused at once, as the hello's `max_wait: 0`
            // tells the host.
            Err(r) if waits_for_a_path(r) && self.cfg.no_path.max_wait() == 0 => {
                Ok(RequestReply::Rejected(r))
            }
            Err(r) if waits_for_a_path(r) => Ok(self.enqueue(w)),
            Err(r) => Ok(RequestReply::Rejected(r)),
        }
    }

    /// Queues `w` after every earlier request; refused when the queue is full.
    pub(super) fn enqueue(&mut self, w: Waiting) -> RequestReply {
        let key = |w: &Waiting| (w.request.submitted, w.seq);
        let at = self
            .queue
            .iter()
            .position(|q| key(q) > key(&w))
            .unwrap_or(self.queue.len());
        if self.queue.insert(at, w).is_err() {
            return RequestReply::Rejected(Rejected::QueueFull);
        }
        self.arrivals = self.arrivals.wrapping_add(1);
        RequestReply::Queued
    }

    /// A* and reservation; on any error nothing changed.
    pub(super) fn try_allocate(
        &mut self,
        g: &GraphView<'_>,
        req: Request,
    ) -> Result<(u32, Step, u16), Rejected> {
        let slot = self
            .flights
            .iter()
            .position(Option::is_none)
            .ok_or(Rejected::FlightsFull)?;
        let air = Airspace {
            cfg: &self.cfg,
            k: self.k,
            ticks_per_step: self.ticks_per_step,
            owner: &self.owner,
            segments: self.segments,
        };
        let (paths, flights, restoring) = (&self.paths, &self.flights, self.restoring);
        let Plan {
            path,
            planned_ticks,
        } = self
            .policy
            .plan::<PATH>(g, &air, req, slot as u8 + 1, |n| {
                paths.held(flights, restoring) + n <= POOL
            })?;
        let len = path.len() as u16;
        let (speed_cm_s, length_m, t_max) = match self.cfg.motion {
            Motion::Paper => (0, 0.0, libm::ceilf(self.cfg.alpha * f32::from(len)) as u32),
            Motion::Physical => {
                let v = match req.speed_cm_s {
                    0 => self.cfg.max_speed_cm_s,
                    v => v,
                };
                let length = motion::length_m(g, &path);
                let t = match planned_ticks {
                    None => motion::t_max_steps(length, cm_s(v), self.dt_s(), self.cfg.alpha),
                    // Rule 1 on the plan: alpha times the steps to the planned arrival,
                    // ground delay and hovering included.
                    Some(planned) => libm::ceilf(
                        self.cfg.alpha * planned as f32 / self.ticks_per_step.max(1) as f32,
                    ) as u32,
                };
                (v, length, t.max(1))
            }
        };
        let t_check = self.k.saturating_add(t_max);
        // Nothing is held yet under the whole-path lock; reserving in time, the room was
        // checked before the windows were.
        let Some(at) = self
            .paths
            .room_for(path.len(), &mut self.flights, self.restoring)
        else {
            return Err(Rejected::PathsFull);
        };
        self.paths.write(usize::from(at), &path);
        self.policy.hold(&mut self.owner, slot, &path);
        if let Some(f) = self.flights.get_mut(slot) {
            *f = Some(Flight {
                request: req,
                at,
                len,
                completed: 0,
                released: 0,
                t_alloc: self.k,
                t_max,
                t_check,
                speed_cm_s,
                length_m,
                reported_m: 0.0,
                flags: 0,
            });
        }
        Ok((t_max, t_check, len))
    }

    /// Retry phase: each waiting request, in submission order, gets a path, waits on, or
    /// gives up (its wait ran out, or it can never be served).
    pub(super) fn retry_waiting(
        &mut self,
        g: &GraphView<'_>,
        report: &mut StepReport,
        ev: &mut Events<'_>,
    ) {
        let (k, mut i) = (self.k, 0);
        while let Some(w) = self.queue.get(i).copied() {
            match self.try_allocate(g, w.request) {
                Ok((t_max, t_check, _)) => {
                    remove_at(&mut self.queue, i);
                    report.served += 1;
                    ev.emit(Event::Allocated {
                        uas: w.request.uas,
                        t_alloc: k,
                        t_max,
                        t_check,
                    });
                }
                Err(r) => {
                    let expired = k.since(w.request.submitted) >= self.cfg.no_path.max_wait();
                    let hopeless = !(waits_for_a_path(r)
                        || matches!(r, Rejected::FlightsFull | Rejected::PathsFull));
                    if expired || hopeless {
                        remove_at(&mut self.queue, i);
                        let reason = if hopeless { r } else { Rejected::NoPath };
                        ev.emit(Event::Rejected {
                            uas: w.request.uas,
                            reason,
                        });
                    } else if self.cfg.queue == QueuePolicy::Strict {
                        // It still waits: so does everything submitted after it.
                        break;
                    } else {
                        i += 1;
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::supervisor::tests::*;

    #[test]
    fn strict_order_never_lets_a_later_request_overtake_a_waiting_one() {
        let bytes = ring();
        let g = GraphView::from_bytes(&bytes).unwrap();
        for policy in [QueuePolicy::Overtaking, QueuePolicy::Strict] {
            let mut s = Box::new(Sup::new(Config {
                n_t: 10,
                queue: policy,
                ..Config::DEFAULT
            }));
            s.attach(&g).unwrap();
            let mut ev = TestOutbox::new();
            s.step(&g, Step(1), &mut ev).unwrap();
            assert!(matches!(
                s.submit(&g, req(1, 0, 3, Step(1))).unwrap(),
                RequestReply::Allocated { .. }
            ));
            // UAS 2 needs segment 2, held by UAS 1: it waits.
            assert_eq!(
                s.submit(&g, req(2, 2, 4, Step(1))).unwrap(),
                RequestReply::Queued
            );
            // UAS 3's path 5 -> 6 is free: served at once only when it may overtake.
            let third = s.submit(&g, req(3, 5, 6, Step(1))).unwrap();
            // A hopeless request behind a waiting one is judged in its turn under Strict.
            let fourth = s.submit(&g, req(4, 1, 99, Step(1))).unwrap();
            match policy {
                QueuePolicy::Overtaking => {
                    assert!(matches!(third, RequestReply::Allocated { .. }));
                    assert!(matches!(fourth, RequestReply::Rejected(_)));
                }
                QueuePolicy::Strict => {
                    assert_eq!(third, RequestReply::Queued);
                    assert_eq!(fourth, RequestReply::Queued);
                }
            }
            // Step 5 (UAS 1's T_check) releases nothing (no progress): UAS 2 still waits,
            // so under Strict nothing behind it is tried.
            ev.clear();
            let served: u32 = (2..=5)
                .map(|k| s.step(&g, Step(k), &mut ev).unwrap().served)
                .sum();
            assert_eq!(served, 0);
            assert_eq!(
                s.waiting().count(),
                if policy == QueuePolicy::Strict { 3 } else { 1 }
            );
            // UAS 1 arrives; at step 10 its path is released and the queue drains in order.
            s.arrived(1).unwrap();
            ev.clear();
            let served: u32 = (6..=10)
                .map(|k| s.step(&g, Step(k), &mut ev).unwrap().served)
                .sum();
            let order: StdVec<u32> = ev
                .iter()
                .filter_map(|e| match *e {
                    Event::Allocated { uas, .. } => Some(uas),
                    Event::Rejected { uas, .. } => Some(uas),
                    _ => None,
                })
                .collect();
            match policy {
                QueuePolicy::Overtaking => assert_eq!((served, order), (1, vec![2])),
                QueuePolicy::Strict => assert_eq!((served, order), (2, vec![2, 3, 4])),
            }
            assert_eq!(s.waiting().count(), 0);
        }
    }

    #[test]
    fn allocate_release_and_retry() {
        let bytes = ring();
        let g = GraphView::from_bytes(&bytes).unwrap();
        let mut s = Box::new(Sup::new(Config {
            n_t: 10,
            ..Config::DEFAULT
        }));
        s.attach(&g).unwrap();
        let mut ev = TestOutbox::new();
        s.step(&g, Step(1), &mut ev).unwrap();
        assert_eq!(
            s.submit(&g, req(1, 0, 3, Step(1))).unwrap(),
            RequestReply::Allocated {
                t_max: 4,
                t_check: Step(5),
                len: 4
            }
        );
        for seg in 0..4 {
            assert_eq!(s.owner_of(seg), Some(1));
        }
        // Segment 2 is held: a second flight through it must wait.
        assert_eq!(
            s.submit(&g, req(2, 2, 4, Step(1))).unwrap(),
            RequestReply::Queued
        );
        s.progress(1, 3).unwrap();
        assert_eq!(
            s.progress(1, 2),
            Err(CommandError::Backwards { completed: 3 })
        );
        s.progress(1, 4).unwrap();
        assert_eq!(s.progress(1, 5), Err(CommandError::BeyondPath { len: 4 }));
        assert_eq!(s.progress(9, 1), Err(CommandError::UnknownFlight));
        // Step 4 is no release step: nothing moves.
        let r = s.step(&g, Step(4), &mut ev).unwrap();
        assert!(!r.released);
        assert_eq!(s.owner_of(2), Some(1));
        // Step 5 is UAS 1's T_check: its 4 completed segments are released, it has not
        // reported arrival so it is overdue, and the waiting UAS 2 is served.
        let r = s.step(&g, Step(5), &mut ev).unwrap();
        assert!(r.released);
        assert_eq!(r.segments_released, 4);
        assert_eq!(r.served, 1);
        assert!(ev.contains(&Event::Overdue {
            uas: 1,
            t_check: Step(5)
        }));
        assert!(ev.contains(&Event::Allocated {
            uas: 2,
            t_alloc: Step(5),
            t_max: 3,
            t_check: Step(8)
        }));
        assert_eq!(s.path(s.flight(2).unwrap()), &[2, 3, 4]);
        s.progress(2, 1).unwrap();
        s.arrived(1).unwrap();
        assert_eq!(s.arrived(1), Err(CommandError::NotFlying));
        assert_eq!(s.progress(1, 4), Err(CommandError::NotFlying));
        ev.clear();
        s.step(&g, Step(8), &mut ev).unwrap();
        assert!(s.flight(1).is_none(), "finished and released flights leave");
        assert_eq!(
            s.owner_of(2),
            None,
            "completed segment of UAS 2 released at its T_check"
        );
        assert_eq!(s.owner_of(3), Some(2), "the rest stays reserved");
        assert!(ev.contains(&Event::Overdue {
            uas: 2,
            t_check: Step(8)
        }));
    }

    #[test]
    fn a_wait_of_zero_steps_is_no_wait() {
        let bytes = ring();
        let g = GraphView::from_bytes(&bytes).unwrap();
        let mut s = Box::new(Sup::new(Config {
            no_path: NoPathPolicy::Wait { max_wait: 0 },
            ..Config::DEFAULT
        }));
        s.attach(&g).unwrap();
        s.submit(&g, req(1, 0, 3, Step(0))).unwrap();
        assert_eq!(
            s.submit(&g, req(2, 2, 4, Step(0))).unwrap(),
            RequestReply::Rejected(Rejected::NoPath)
        );
        assert_eq!(s.waiting().count(), 0);
    }
}
