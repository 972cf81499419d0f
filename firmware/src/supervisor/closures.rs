//! Anomalies: segments closed and reopened, by id or by box.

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
    /// Closes segments (an anomaly): they leave V until reopened as often as they were
    /// closed. An id listed twice counts once. Every flight whose remaining path crosses a
    /// newly closed segment gets a [`Event::PathBlocked`] naming the first closed segment
    /// ahead. On any error (an id outside the graph, [`MAX_CLOSURES`]) nothing changed.
    pub fn close(
        &mut self,
        segments: &[u32],
        out: &mut impl Outbox,
    ) -> Result<AreaReport, CommandError> {
        self.set_closed(unique(segments), |s| segments.contains(&s), true, out)
    }

    /// Ends one closure of each segment (an id listed twice counts once); a segment is open
    /// again when no closure covers it. Reopening an open segment does nothing.
    pub fn reopen(
        &mut self,
        segments: &[u32],
        out: &mut impl Outbox,
    ) -> Result<AreaReport, CommandError> {
        self.set_closed(unique(segments), |s| segments.contains(&s), false, out)
    }

    /// `ids` without repeats; `member` tells whether an id is among them.
    pub(super) fn set_closed(
        &mut self,
        ids: impl Iterator<Item = u32> + Clone,
        member: impl Fn(u32) -> bool,
        close: bool,
        out: &mut impl Outbox,
    ) -> Result<AreaReport, CommandError> {
        // Check every id first so a bad one changes nothing.
        for s in ids.clone() {
            let Some(&count) = self.closures.get(s as usize).filter(|_| s < self.segments) else {
                return Err(CommandError::NotASegment(s));
            };
            if close && count == MAX_CLOSURES {
                return Err(CommandError::ClosureLimit(s));
            }
        }
        let mut changed = 0;
        for s in ids {
            let i = s as usize;
            let (Some(c), Some(o)) = (self.closures.get_mut(i), self.owner.get_mut(i)) else {
                continue;
            };
            let was = *c > 0;
            *c = if close {
                c.saturating_add(1)
            } else {
                c.saturating_sub(1)
            };
            if *c > 0 {
                *o |= CLOSED_BIT;
            } else {
                *o &= OWNER_MASK;
            }
            changed += u32::from(was != (*c > 0));
        }
        let mut ev = Events::new(out);
        if close && changed > 0 {
            // Newly closed: in this closure and covered by nothing else.
            let newly = |s: Seg| member(u32::from(s)) && self.closures_of(s) == 1;
            for f in self.flights.iter().flatten().filter(|f| !f.done()) {
                let ahead = self
                    .paths
                    .run(f)
                    .get(usize::from(f.completed)..)
                    .unwrap_or(&[]);
                if !ahead.iter().any(|&s| newly(s)) {
                    continue;
                }
                if let Some(&segment) = ahead.iter().find(|&&s| self.is_closed(s)) {
                    let e = Event::PathBlocked {
                        uas: f.request.uas,
                        segment,
                    };
                    ev.emit(e);
                }
            }
        }
        Ok(AreaReport {
            changed,
            lost_events: ev.lost(),
        })
    }

    /// Closes every segment whose centre lies in the box `[min, max]` (metres, bounds
    /// inclusive), as [`Supervisor::close`] does. A NaN bound or a minimum above its maximum
    /// is refused ([`CommandError::BadBox`]).
    pub fn close_box(
        &mut self,
        g: &GraphView<'_>,
        min: [f32; 3],
        max: [f32; 3],
        out: &mut impl Outbox,
    ) -> Result<AreaReport, CommandError> {
        self.box_closure(g, min, max, true, out)
    }

    /// Ends one closure of every segment whose centre lies in the box `[min, max]`, as
    /// [`Supervisor::reopen`] does.
    pub fn reopen_box(
        &mut self,
        g: &GraphView<'_>,
        min: [f32; 3],
        max: [f32; 3],
        out: &mut impl Outbox,
    ) -> Result<AreaReport, CommandError> {
        self.box_closure(g, min, max, false, out)
    }

    pub(super) fn box_closure(
        &mut self,
        g: &GraphView<'_>,
        min: [f32; 3],
        max: [f32; 3],
        close: bool,
        out: &mut impl Outbox,
    ) -> Result<AreaReport, CommandError> {
        self.check_graph(g)?;
        // A NaN bound compares as neither less nor equal.
        let ordered = |(lo, hi): (&f32, &f32)| {
            matches!(
                lo.partial_cmp(hi),
                Some(core::cmp::Ordering::Less | core::cmp::Ordering::Equal)
            )
        };
        if !min.iter().zip(&max).all(ordered) {
            return Err(CommandError::BadBox);
        }
        let inside = in_box(g, min, max);
        let ids = (0..self.segments).filter(inside.clone());
        self.set_closed(ids, |s| inside(&s), close, out)
    }

    /// Segments reserved (W-bar; reserving in time: held at the current step) and closed,
    /// over the attached graph.
    pub fn occupancy(&self) -> (u32, u32) {
        let n = self.segments as usize;
        if P::IN_TIME {
            return (0..self.segments).fold((0, 0), |(r, c), s| {
                let s = s as Seg;
                (
                    r + u32::from(self.owner_of(s).is_some()),
                    c + u32::from(self.is_closed(s)),
                )
            });
        }
        self.owner
            .get(..n)
            .unwrap_or(&[])
            .iter()
            .fold((0, 0), |(r, c), &o| {
                (
                    r + u32::from(o & OWNER_MASK != 0),
                    c + u32::from(o & CLOSED_BIT != 0),
                )
            })
    }
}

/// The ids of a list without repeats, in order (quadratic: lists are short, 64 on the wire).
fn unique(ids: &[u32]) -> impl Iterator<Item = u32> + Clone + '_ {
    ids.iter()
        .enumerate()
        .filter(|&(i, s)| !ids.get(..i).unwrap_or(&[]).contains(s))
        .map(|(_, &s)| s)
}

/// Whether a segment's centre lies in the box `[min, max]` (bounds inclusive): the test
/// [`Supervisor::close_box`] applies, for hosts that must agree with it.
pub fn in_box<'a>(
    g: &'a GraphView<'_>,
    min: [f32; 3],
    max: [f32; 3],
) -> impl Fn(&u32) -> bool + Clone + 'a {
    move |s: &u32| {
        g.center(*s).is_some_and(|c| {
            (0..3).all(|i| {
                c.get(i)
                    .zip(min.get(i))
                    .zip(max.get(i))
                    .is_some_and(|((c, lo), hi)| lo <= c && c <= hi)
            })
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::supervisor::tests::*;

    #[test]
    fn close_reopen_and_blocked_paths() {
        let bytes = ring();
        let g = GraphView::from_bytes(&bytes).unwrap();
        let mut s = Box::new(Sup::new(Config::DEFAULT));
        s.attach(&g).unwrap();
        let mut ev = TestOutbox::new();
        s.submit(&g, req(1, 0, 3, Step(0))).unwrap();
        let r = s.close(&[2u32, 6], &mut ev).unwrap();
        assert_eq!(r.changed, 2);
        assert_eq!(ev.as_slice(), &[Event::PathBlocked { uas: 1, segment: 2 }]);
        assert!(s.is_closed(2) && s.owner_of(2) == Some(1));
        assert_eq!(
            s.close(&[99u32], &mut ev),
            Err(CommandError::NotASegment(99))
        );
        assert!(!s.is_closed(99 % 8), "a bad id changes nothing");
        // 4 -> 7 needs 6, closed: a closed end is final, a closed middle is no path.
        assert_eq!(
            s.submit(&g, req(2, 6, 7, Step(0))).unwrap(),
            RequestReply::Rejected(Rejected::Search(SearchError::Inaccessible(End::Start)))
        );
        assert_eq!(
            s.submit(&g, req(3, 4, 7, Step(0))).unwrap(),
            RequestReply::Queued
        );
        s.reopen(&[6u32], &mut ev).unwrap();
        // Progress by position: in segment 2 means 0 and 1 are done.
        s.progress_at(1, 2).unwrap();
        assert_eq!(s.flight(1).unwrap().completed, 2);
        assert_eq!(
            s.progress_at(1, 1),
            Err(CommandError::Backwards { completed: 2 })
        );
        assert_eq!(s.progress_at(1, 6), Err(CommandError::NotOnPath(6)));
        // A box around segments 5 and 6 (centres (10, 10) and (20, 10), z = 10).
        let r = s
            .close_box(&g, [5.0, 5.0, 0.0], [25.0, 15.0, 20.0], &mut ev)
            .unwrap();
        assert_eq!(r.changed, 2);
        assert!(s.is_closed(5) && s.is_closed(6) && !s.is_closed(4));
        s.reopen(&[5u32, 6], &mut ev).unwrap();
        s.cancel(1).unwrap();
        assert_eq!(s.owner_of(0), None);
        let r = s.step(&g, Step(50), &mut ev).unwrap();
        assert_eq!(r.served, 1);
        assert_eq!(s.path(s.flight(3).unwrap()), &[4, 5, 6, 7]);
    }

    #[test]
    fn closures_nest_and_only_new_ones_block_paths() {
        let bytes = ring();
        let g = GraphView::from_bytes(&bytes).unwrap();
        let mut s = Box::new(Sup::new(Config {
            no_path: NoPathPolicy::RejectNow,
            ..Config::DEFAULT
        }));
        s.attach(&g).unwrap();
        let mut ev = TestOutbox::new();
        // Two overlapping closures of the box around segments 5 and 6.
        let (lo, hi) = ([5.0, 5.0, 0.0], [25.0, 15.0, 20.0]);
        assert_eq!(s.close_box(&g, lo, hi, &mut ev).unwrap().changed, 2);
        assert_eq!(s.close_box(&g, lo, hi, &mut ev).unwrap().changed, 0);
        assert_eq!(s.closures_of(5), 2);
        // The first reopening ends one closure: still closed, no path through it.
        assert_eq!(s.reopen_box(&g, lo, hi, &mut ev).unwrap().changed, 0);
        assert!(s.is_closed(5) && s.is_closed(6));
        assert_eq!(
            s.submit(&g, req(1, 4, 7, Step(0))).unwrap(),
            RequestReply::Rejected(Rejected::NoPath)
        );
        // The last one reopens; a third reopening changes nothing.
        assert_eq!(s.reopen_box(&g, lo, hi, &mut ev).unwrap().changed, 2);
        assert_eq!(s.reopen_box(&g, lo, hi, &mut ev).unwrap().changed, 0);
        assert!(!s.is_closed(5) && s.closures_of(5) == 0);
        // An id listed twice is one closure; ids and boxes count together.
        assert_eq!(s.close(&[6, 6], &mut ev).unwrap().changed, 1);
        assert_eq!(s.closures_of(6), 1);
        s.close_box(&g, lo, hi, &mut ev).unwrap();
        assert_eq!(s.reopen(&[6, 6], &mut ev).unwrap().changed, 0);
        assert!(s.is_closed(6));
        s.reopen_box(&g, lo, hi, &mut ev).unwrap();
        assert!(!s.is_closed(6));
        // A flight is told once, when airspace ahead of it is newly closed.
        assert!(matches!(
            s.submit(&g, req(2, 4, 7, Step(0))).unwrap(),
            RequestReply::Allocated { .. }
        ));
        ev.clear();
        s.close(&[6], &mut ev).unwrap();
        assert_eq!(ev.as_slice(), &[Event::PathBlocked { uas: 2, segment: 6 }]);
        ev.clear();
        s.close(&[6], &mut ev).unwrap();
        assert!(ev.is_empty(), "already closed: no news");
        s.close(&[1], &mut ev).unwrap();
        assert!(ev.is_empty(), "not on the path");
        s.close(&[5, 1], &mut ev).unwrap();
        assert_eq!(
            ev.as_slice(),
            &[Event::PathBlocked { uas: 2, segment: 5 }],
            "names the first closed segment ahead"
        );
        // Inverted and NaN boxes are refused.
        for (lo, hi) in [
            ([30.0, 0.0, 0.0], [0.0, 20.0, 20.0]),
            ([f32::NAN, 0.0, 0.0], [30.0, 20.0, 20.0]),
            ([0.0, 0.0, 0.0], [30.0, f32::NAN, 20.0]),
        ] {
            assert_eq!(s.close_box(&g, lo, hi, &mut ev), Err(CommandError::BadBox));
            assert_eq!(s.reopen_box(&g, lo, hi, &mut ev), Err(CommandError::BadBox));
        }
        // At MAX_CLOSURES a further closure is refused and changes nothing.
        for _ in 0..MAX_CLOSURES {
            s.close(&[3], &mut ev).unwrap();
        }
        assert_eq!(s.closures_of(3), MAX_CLOSURES);
        let before = s.closures;
        assert_eq!(
            s.close(&[0, 3], &mut ev),
            Err(CommandError::ClosureLimit(3))
        );
        assert_eq!(s.closures, before);
    }
}
