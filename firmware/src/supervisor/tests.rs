//! What the supervisor's tests share (a ring graph, requests, an outbox) and its model test of
//! random traffic; each concern's own tests are beside it, in its file.

use super::*;
use proptest::prelude::*;
extern crate std;
// What every concern's tests use, so that `use crate::supervisor::tests::*` brings it.
pub(super) use crate::astar::tests::random_graph;
pub(super) use std::boxed::Box;
pub(super) use std::vec::Vec as StdVec;

pub(super) type Sup = Supervisor<64, 4, 32, 4>;
pub(super) type TestOutbox = Vec<Event, 64>;

/// Two parallel one-way lines 0->1->2->3 and 4->5->6->7 joined at both ends (3->4, 7->0).
pub(super) fn ring() -> StdVec<u8> {
    let c: StdVec<[f32; 2]> = (0..8)
        .map(|i| [10.0 * (i % 4) as f32, 10.0 * (i / 4) as f32])
        .collect();
    random_graph(
        8,
        &[
            (0, 1),
            (1, 2),
            (2, 3),
            (3, 4),
            (4, 5),
            (5, 6),
            (6, 7),
            (7, 0),
        ],
        &c,
    )
}

pub(super) fn req(uas: u32, start: u32, goal: u32, submitted: Step) -> Request {
    Request {
        uas,
        start,
        goal,
        submitted,
        speed_cm_s: 0,
        airframe: Airframe::MULTIROTOR,
    }
}

#[derive(Clone, Debug)]
enum Op {
    Submit { uas: u8, start: u8, goal: u8 },
    Progress { uas: u8, by: u8 },
    Arrive { uas: u8 },
    Cancel { uas: u8 },
    Close { seg: u8 },
    Reopen { seg: u8 },
    Advance { steps: u8 },
}

fn op() -> impl Strategy<Value = Op> {
    prop_oneof![
        4 => (any::<u8>(), any::<u8>(), any::<u8>()).prop_map(|(uas, start, goal)| Op::Submit { uas: uas % 12, start, goal }),
        4 => (any::<u8>(), 0u8..4).prop_map(|(uas, by)| Op::Progress { uas: uas % 12, by }),
        1 => any::<u8>().prop_map(|uas| Op::Arrive { uas: uas % 12 }),
        1 => any::<u8>().prop_map(|uas| Op::Cancel { uas: uas % 12 }),
        1 => any::<u8>().prop_map(|seg| Op::Close { seg }),
        1 => any::<u8>().prop_map(|seg| Op::Reopen { seg }),
        4 => (1u8..8).prop_map(|steps| Op::Advance { steps }),
    ]
}

/// The invariants of the issue, checked after every operation.
fn check(s: &Supervisor<40, 6, 40, 4>, g: &GraphView<'_>) -> Result<(), TestCaseError> {
    // No segment is owned by two flights; every held segment belongs to a flight's
    // unreleased part of its path, and vice versa.
    let mut held = [None::<u32>; 40];
    for f in s.flights() {
        prop_assert_eq!(f.t_check, f.t_alloc.saturating_add(f.t_max));
        prop_assert!(f.released <= f.completed && usize::from(f.completed) <= usize::from(f.len));
        for w in s.path(f).windows(2) {
            prop_assert!(
                g.successors(u32::from(w[0])).any(|x| x == u32::from(w[1])),
                "path leaves the edges"
            );
        }
        prop_assert_eq!(u32::from(s.path(f)[0]), f.request.start);
        prop_assert_eq!(u32::from(*s.path(f).last().unwrap()), f.request.goal);
        for &seg in &s.path(f)[usize::from(f.released)..] {
            prop_assert!(
                held[usize::from(seg)].is_none(),
                "segment {} held twice",
                seg
            );
            held[usize::from(seg)] = Some(f.request.uas);
        }
    }
    for seg in 0..g.segment_count() as u16 {
        prop_assert_eq!(s.owner_of(seg), held[usize::from(seg)]);
    }
    // Waiting requests stay in submission order.
    let w: StdVec<_> = s.waiting().map(|r| r.submitted).collect();
    prop_assert!(w.windows(2).all(|p| p[0] <= p[1]));
    Ok(())
}

skyroad_shared::seeded_proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]
    #[test]
    fn random_traffic_keeps_the_invariants(
        n in 4usize..40,
        edges in proptest::collection::vec((any::<u16>(), any::<u16>()), 10..200),
        ops in proptest::collection::vec(op(), 1..120),
        strict in any::<bool>(),
        physical in any::<bool>(),
    ) {
        let queue = if strict { QueuePolicy::Strict } else { QueuePolicy::Overtaking };
        let motion = if physical { Motion::Physical } else { Motion::Paper };
        let centres: StdVec<[f32; 2]> = (0..n).map(|i| [(i * 37 % 100) as f32, (i * 53 % 100) as f32]).collect();
        let bytes = random_graph(n, &edges, &centres);
        let g = GraphView::from_bytes(&bytes).unwrap();
        let mut s = Box::new(Supervisor::<40, 6, 40, 4>::new(Config { n_t: 5, queue, motion, ..Config::DEFAULT }));
        s.attach(&g).unwrap();
        let mut k = 0;
        // Reference model of the closures: how many cover each segment.
        let mut closures = [0u32; 40];
        for op in ops {
            let mut ev = Vec::<Event, 64>::new();
            let before = s.clone();
            match op {
                Op::Submit { uas, start, goal } => {
                    let r = req(u32::from(uas), u32::from(start) % n as u32, u32::from(goal) % n as u32, Step(k));
                    let accessible_before: StdVec<bool> = (0..n as u16).map(|x| before.is_accessible(x)).collect();
                    match s.submit(&g, r).unwrap() {
                        RequestReply::Allocated { len, t_max, t_check } => {
                            let f = s.flight(r.uas).unwrap();
                            prop_assert_eq!(usize::from(len), usize::from(f.len));
                            prop_assert_eq!(t_check, Step(k).saturating_add(t_max));
                            // Allocated through segments that were accessible.
                            prop_assert!(s.path(f).iter().all(|&x| accessible_before[usize::from(x)]));
                            // Strict: nobody submitted before it was waiting.
                            if strict {
                                prop_assert!(before.waiting().all(|w| w.submitted > r.submitted));
                            }
                        }
                        RequestReply::Queued | RequestReply::Rejected(_) => {
                            prop_assert!(s.owner == before.owner && s.flights == before.flights);
                        }
                    }
                }
                Op::Progress { uas, by } => {
                    let done = s.flight(u32::from(uas)).map_or(0, |f| f.completed);
                    if s.progress(u32::from(uas), done.saturating_add(u16::from(by))).is_err() {
                        prop_assert!(s.owner == before.owner && s.flights == before.flights);
                    }
                }
                Op::Arrive { uas } => { let _ = s.arrived(u32::from(uas)); }
                Op::Cancel { uas } => { let _ = s.cancel(u32::from(uas)); }
                Op::Close { seg } => {
                    let seg = usize::from(seg) % n;
                    s.close(&[seg as u32], &mut ev).unwrap();
                    closures[seg] += 1;
                }
                Op::Reopen { seg } => {
                    let seg = usize::from(seg) % n;
                    s.reopen(&[seg as u32], &mut ev).unwrap();
                    closures[seg] = closures[seg].saturating_sub(1);
                }
                Op::Advance { steps } => {
                    for _ in 0..steps {
                        k += 1;
                        let was_release = before.is_release_step(Step(k)) || s.is_release_step(Step(k));
                        let snapshot = s.clone();
                        let r = s.step(&g, Step(k), &mut ev).unwrap();
                        prop_assert_eq!(r.released, was_release);
                        // Strict: whoever was served at this release was submitted no
                        // later than anyone still waiting.
                        if strict {
                            for e in &ev {
                                if let Event::Allocated { uas, .. } = *e {
                                    let t = s.flight(uas).map_or(Step::ZERO, |f| f.request.submitted);
                                    prop_assert!(s.waiting().all(|w| w.submitted >= t));
                                }
                            }
                        }
                        if !r.released {
                            prop_assert!(s.owner == snapshot.owner);
                        }
                        // Only completed segments are released.
                        for f in snapshot.flights() {
                            for &seg in &snapshot.path(f)[usize::from(f.completed)..] {
                                if let Some(now) = s.flight(f.request.uas) {
                                    prop_assert_eq!(s.owner_of(seg), Some(now.request.uas));
                                }
                            }
                        }
                        ev.clear();
                    }
                }
            }
            check(&s, &g)?;
            for (seg, &c) in closures.iter().enumerate().take(n) {
                prop_assert_eq!(s.is_closed(seg as u16), c > 0, "segment {} closures {}", seg, c);
            }
        }
    }
}
