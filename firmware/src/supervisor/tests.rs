//! The supervisor's tests.

use super::*;
use crate::astar::tests::random_graph;
use proptest::prelude::*;
extern crate std;
use std::boxed::Box;
use std::vec::Vec as StdVec;

type Sup = Supervisor<64, 4, 32, 4>;
type Events = Vec<Event, 64>;

/// Two parallel one-way lines 0->1->2->3 and 4->5->6->7 joined at both ends (3->4, 7->0).
fn ring() -> StdVec<u8> {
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

fn req(uas: u32, start: u32, goal: u32, submitted: Tick) -> Request {
    Request {
        uas,
        start,
        goal,
        submitted,
        speed_cm_s: 0,
        airframe: Airframe::MULTIROTOR,
    }
}

#[test]
fn the_path_store_packs_finished_paths_away_and_refuses_what_cannot_fit() {
    // A line 0 -> 1 -> ... -> 11, and a store of 10 path segments.
    let bytes = crate::astar::tests::line_graph(12);
    let g = GraphView::from_bytes(&bytes).unwrap();
    let mut s = Box::new(Supervisor::<16, 4, 32, 4, 0, 0, 16, 10>::new(
        Config::DEFAULT,
    ));
    s.attach(&g).unwrap();
    let ok = |len| RequestReply::Allocated {
        t_max: len,
        t_check: len,
        len: len as u16,
    };
    assert_eq!(s.submit(&g, req(1, 0, 3, 0)).unwrap(), ok(4));
    assert_eq!(s.submit(&g, req(2, 4, 7, 0)).unwrap(), ok(4));
    // 8 held and 3 more: refused at once, nothing held, nothing queued.
    assert_eq!(
        s.submit(&g, req(3, 8, 10, 0)).unwrap(),
        RequestReply::Rejected(Rejected::PathsFull)
    );
    assert_eq!(
        (s.owner_of(8), s.waiting().count(), s.paths_held()),
        (None, 0, 8)
    );
    // Once flight 1 is gone its run is a gap at the store's start: flight 3 fits only
    // after the store is packed, and every path reads as it was allocated.
    s.cancel(1).unwrap();
    assert_eq!(s.submit(&g, req(3, 8, 10, 0)).unwrap(), ok(3));
    assert_eq!(s.path(s.flight(2).unwrap()), &[4, 5, 6, 7]);
    assert_eq!(s.path(s.flight(3).unwrap()), &[8, 9, 10]);
    assert_eq!(s.paths_held(), 7);
    assert_eq!(s.submit(&g, req(4, 0, 2, 0)).unwrap(), ok(3));
    assert_eq!(s.path(s.flight(4).unwrap()), &[0, 1, 2]);
    assert_eq!(
        s.submit(&g, req(5, 11, 11, 0)).unwrap(),
        RequestReply::Rejected(Rejected::PathsFull)
    );
    for (uas, path) in [
        (2, [4, 5, 6, 7].as_slice()),
        (3, &[8, 9, 10]),
        (4, &[0, 1, 2]),
    ] {
        let f = s.flight(uas).unwrap();
        assert_eq!(s.path(f), path);
        assert!(path.iter().all(|&x| s.owner_of(x) == Some(uas)));
    }
}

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
    let mut ev = Events::new();
    s.step(&g, 1, &mut ev).unwrap();
    let at = |uas, speed_cm_s| Request {
        speed_cm_s,
        ..req(uas, 0, 3, 1)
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
            t_check: 4,
            len: 4
        }
    );
    s.cancel(1).unwrap();
    // At 0.1 m/s the same path takes 300 s.
    assert_eq!(
        s.submit(&g, at(2, 10)).unwrap(),
        RequestReply::Allocated {
            t_max: 300,
            t_check: 301,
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
        s.step(&g, k, &mut ev).unwrap();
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
        let mut ev = Events::new();
        s.step(&g, 1, &mut ev).unwrap();
        assert!(matches!(
            s.submit(&g, req(1, 0, 3, 1)).unwrap(),
            RequestReply::Allocated { .. }
        ));
        // UAS 2 needs segment 2, held by UAS 1: it waits.
        assert_eq!(s.submit(&g, req(2, 2, 4, 1)).unwrap(), RequestReply::Queued);
        // UAS 3's path 5 -> 6 is free: served at once only when it may overtake.
        let third = s.submit(&g, req(3, 5, 6, 1)).unwrap();
        // A hopeless request behind a waiting one is judged in its turn under Strict.
        let fourth = s.submit(&g, req(4, 1, 99, 1)).unwrap();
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
            .map(|k| s.step(&g, k, &mut ev).unwrap().served)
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
            .map(|k| s.step(&g, k, &mut ev).unwrap().served)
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
    let mut ev = Events::new();
    s.step(&g, 1, &mut ev).unwrap();
    assert_eq!(
        s.submit(&g, req(1, 0, 3, 1)).unwrap(),
        RequestReply::Allocated {
            t_max: 4,
            t_check: 5,
            len: 4
        }
    );
    for seg in 0..4 {
        assert_eq!(s.owner_of(seg), Some(1));
    }
    // Segment 2 is held: a second flight through it must wait.
    assert_eq!(s.submit(&g, req(2, 2, 4, 1)).unwrap(), RequestReply::Queued);
    s.progress(1, 3).unwrap();
    assert_eq!(
        s.progress(1, 2),
        Err(CommandError::Backwards { completed: 3 })
    );
    s.progress(1, 4).unwrap();
    assert_eq!(s.progress(1, 5), Err(CommandError::BeyondPath { len: 4 }));
    assert_eq!(s.progress(9, 1), Err(CommandError::UnknownFlight));
    // Step 4 is no release step: nothing moves.
    let r = s.step(&g, 4, &mut ev).unwrap();
    assert!(!r.released);
    assert_eq!(s.owner_of(2), Some(1));
    // Step 5 is UAS 1's T_check: its 4 completed segments are released, it has not
    // reported arrival so it is overdue, and the waiting UAS 2 is served.
    let r = s.step(&g, 5, &mut ev).unwrap();
    assert!(r.released);
    assert_eq!(r.segments_released, 4);
    assert_eq!(r.served, 1);
    assert!(ev.contains(&Event::Overdue { uas: 1, t_check: 5 }));
    assert!(ev.contains(&Event::Allocated {
        uas: 2,
        t_alloc: 5,
        t_max: 3,
        t_check: 8
    }));
    assert_eq!(s.path(s.flight(2).unwrap()), &[2, 3, 4]);
    s.progress(2, 1).unwrap();
    s.arrived(1).unwrap();
    assert_eq!(s.arrived(1), Err(CommandError::NotFlying));
    assert_eq!(s.progress(1, 4), Err(CommandError::NotFlying));
    ev.clear();
    s.step(&g, 8, &mut ev).unwrap();
    assert!(s.flight(1).is_none(), "finished and released flights leave");
    assert_eq!(
        s.owner_of(2),
        None,
        "completed segment of UAS 2 released at its T_check"
    );
    assert_eq!(s.owner_of(3), Some(2), "the rest stays reserved");
    assert!(ev.contains(&Event::Overdue { uas: 2, t_check: 8 }));
}

#[test]
fn close_reopen_and_blocked_paths() {
    let bytes = ring();
    let g = GraphView::from_bytes(&bytes).unwrap();
    let mut s = Box::new(Sup::new(Config::DEFAULT));
    s.attach(&g).unwrap();
    let mut ev = Events::new();
    s.submit(&g, req(1, 0, 3, 0)).unwrap();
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
        s.submit(&g, req(2, 6, 7, 0)).unwrap(),
        RequestReply::Rejected(Rejected::Search(SearchError::Inaccessible(End::Start)))
    );
    assert_eq!(s.submit(&g, req(3, 4, 7, 0)).unwrap(), RequestReply::Queued);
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
    let r = s.step(&g, 50, &mut ev).unwrap();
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
    let mut ev = Events::new();
    // Two overlapping closures of the box around segments 5 and 6.
    let (lo, hi) = ([5.0, 5.0, 0.0], [25.0, 15.0, 20.0]);
    assert_eq!(s.close_box(&g, lo, hi, &mut ev).unwrap().changed, 2);
    assert_eq!(s.close_box(&g, lo, hi, &mut ev).unwrap().changed, 0);
    assert_eq!(s.closures_of(5), 2);
    // The first reopening ends one closure: still closed, no path through it.
    assert_eq!(s.reopen_box(&g, lo, hi, &mut ev).unwrap().changed, 0);
    assert!(s.is_closed(5) && s.is_closed(6));
    assert_eq!(
        s.submit(&g, req(1, 4, 7, 0)).unwrap(),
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
        s.submit(&g, req(2, 4, 7, 0)).unwrap(),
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

#[test]
fn time_runs_each_release_step_once_and_never_skips_one() {
    let bytes = ring();
    let g = GraphView::from_bytes(&bytes).unwrap();
    let mut s = Box::new(Sup::new(Config {
        n_t: 10,
        ..Config::DEFAULT
    }));
    s.attach(&g).unwrap();
    let mut ev = Events::new();
    // Step 0 ran at attach: again is nothing.
    assert_eq!(s.step(&g, 0, &mut ev).unwrap(), StepReport::default());
    assert_eq!(s.next_release_step(), Some(10));
    // T_check 4.
    s.submit(&g, req(1, 0, 3, 0)).unwrap();
    assert_eq!(s.next_release_step(), Some(4));
    assert_eq!(
        s.step(&g, 5, &mut ev),
        Err(CommandError::SkipsReleaseStep { next: 4 })
    );
    assert_eq!(s.now(), 0, "a refused jump changes nothing");
    s.step(&g, 2, &mut ev).unwrap();
    let r = s.step(&g, 4, &mut ev).unwrap();
    assert!(r.released);
    assert_eq!(ev.as_slice(), &[Event::Overdue { uas: 1, t_check: 4 }]);
    // The same step again: no second release, no repeated alert.
    ev.clear();
    assert_eq!(s.step(&g, 4, &mut ev).unwrap(), StepReport::default());
    assert!(ev.is_empty());
    assert_eq!(
        s.step(&g, 11, &mut ev),
        Err(CommandError::SkipsReleaseStep { next: 10 })
    );
    assert_eq!(s.step(&g, 10, &mut ev).map(|r| r.released), Ok(true));
    assert_eq!(
        s.step(&g, 9, &mut ev),
        Err(CommandError::TimeWentBackwards { now: 10 })
    );
    // Up to the next release step in one jump is fine.
    assert_eq!(s.step(&g, 20, &mut ev).map(|r| r.released), Ok(true));
    // Progress to a segment outside the graph names it.
    assert_eq!(s.progress_at(1, 99), Err(CommandError::NotASegment(99)));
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
    s.submit(&g, req(1, 0, 3, 0)).unwrap();
    assert_eq!(
        s.submit(&g, req(2, 2, 4, 0)).unwrap(),
        RequestReply::Rejected(Rejected::NoPath)
    );
    assert_eq!(s.waiting().count(), 0);
}

#[test]
fn capacity_errors_change_nothing() {
    let bytes = ring();
    let g = GraphView::from_bytes(&bytes).unwrap();
    let mut s = Box::new(Supervisor::<64, 3, 32, 1>::new(Config::DEFAULT));
    s.attach(&g).unwrap();
    s.submit(&g, req(1, 0, 1, 0)).unwrap();
    s.submit(&g, req(2, 4, 5, 0)).unwrap();
    // No path (segment 1 is held): queued; then the queue is full.
    assert_eq!(s.submit(&g, req(3, 1, 2, 0)).unwrap(), RequestReply::Queued);
    assert_eq!(
        s.submit(&g, req(4, 5, 6, 0)).unwrap(),
        RequestReply::Rejected(Rejected::QueueFull)
    );
    // The last flight slot, then a full flight table: refused at once, not queued.
    assert!(matches!(
        s.submit(&g, req(6, 2, 3, 0)).unwrap(),
        RequestReply::Allocated { .. }
    ));
    let before = s.clone();
    assert_eq!(
        s.submit(&g, req(4, 6, 7, 0)).unwrap(),
        RequestReply::Rejected(Rejected::FlightsFull)
    );
    assert_eq!(
        s.submit(&g, req(1, 6, 7, 0)).unwrap(),
        RequestReply::Rejected(Rejected::DuplicateUas)
    );
    assert_eq!(
        s.submit(&g, req(5, 6, 7, 3)).unwrap(),
        RequestReply::Rejected(Rejected::SubmittedInFuture)
    );
    assert!(s.owner == before.owner && s.flights == before.flights && s.queue == before.queue);
    // A path longer than PATH is refused with its length.
    let mut small = Box::new(Supervisor::<64, 2, 3, 1>::new(Config::DEFAULT));
    small.attach(&g).unwrap();
    assert_eq!(
        small.submit(&g, req(1, 0, 5, 0)).unwrap(),
        RequestReply::Rejected(Rejected::Search(SearchError::PathTooLong {
            needed: 6,
            capacity: 3
        }))
    );
    assert!((0..8).all(|x| small.is_accessible(x)));
    let mut tiny = Box::new(Supervisor::<4, 2, 3, 1>::new(Config::DEFAULT));
    assert_eq!(
        tiny.attach(&g),
        Err(CapacityError::Segments {
            graph: 8,
            capacity: 4
        })
    );
}

#[test]
fn an_unattached_supervisor_refuses_without_panicking() {
    let bytes = ring();
    let g = GraphView::from_bytes(&bytes).unwrap();
    let mut s = Box::new(Sup::new(Config {
        n_t: 0,
        alpha: f32::NAN,
        ..Config::DEFAULT
    }));
    assert!(!s.is_release_step(7));
    let mut ev = Events::new();
    assert_eq!(s.step(&g, 1, &mut ev), Err(CommandError::WrongGraph));
    assert_eq!(s.submit(&g, req(1, 0, 1, 0)), Err(CommandError::WrongGraph));
    assert_eq!(s.attach(&g), Err(CapacityError::Config));
    assert_eq!(s.close(&[1u32], &mut ev), Err(CommandError::NotASegment(1)));
}

#[test]
fn an_unset_supervisor_is_configured_by_attach_with() {
    let bytes = ring();
    let g = GraphView::from_bytes(&bytes).unwrap();
    let mut s = Box::new(Sup::new(Config::UNSET));
    assert_eq!(s.attach(&g), Err(CapacityError::Config));
    let mut ev = Events::new();
    assert_eq!(s.submit(&g, req(1, 0, 1, 0)), Err(CommandError::WrongGraph));
    // Refused settings leave the old ones.
    let bad = Config {
        alpha: 0.5,
        ..Config::DEFAULT
    };
    assert_eq!(s.attach_with(&g, bad), Err(CapacityError::Config));
    assert_eq!(*s.config(), Config::UNSET);
    assert_eq!(s.attach_with(&g, Config::DEFAULT), Ok(()));
    assert_eq!(*s.config(), Config::DEFAULT);
    assert!(s.submit(&g, req(1, 0, 1, 0)).is_ok());
    assert!(s.step(&g, 1, &mut ev).is_ok());
}

/// Landmarks computed centre to centre (graph format 5 or older) are not lower bounds on
/// routes priced as flown: such a graph is refused, and the same graph without landmarks,
/// or rebuilt, is taken.
#[test]
fn a_graph_whose_landmarks_were_priced_otherwise_is_refused() {
    let centres = [[0.0, 0.0], [50.0, 0.0], [50.0, 50.0], [0.0, 50.0]];
    let edges = [(0, 1), (1, 2), (2, 3), (3, 0)];
    let new = crate::astar::tests::random_floors_with_landmarks(4, &edges, &centres, 2, 2);
    let old = skyroad_shared::graph::encode::as_format(&new, 5);
    let mut s = Box::new(Sup::new(Config::DEFAULT));
    let g = GraphView::from_bytes(&old).unwrap();
    assert_eq!(s.attach(&g), Err(CapacityError::LandmarkMetric));
    let bare = skyroad_shared::graph::encode::as_format(&random_graph(4, &edges, &centres), 5);
    assert_eq!(s.attach(&GraphView::from_bytes(&bare).unwrap()), Ok(()));
    assert_eq!(s.attach(&GraphView::from_bytes(&new).unwrap()), Ok(()));
}

#[test]
fn switching_policies_in_place_leaves_a_fresh_work_area() {
    // The work area's variant is switched by zeroing it in place (`Work::zeroed_as`):
    // after a used A* scratch and a used windows table, each policy decides as on a
    // supervisor that never held the other.
    type Both = Supervisor<64, 4, 32, 4, 64, 128>;
    let bytes = ring();
    let g = GraphView::from_bytes(&bytes).unwrap();
    let in_time = Config {
        motion: Motion::Physical,
        reservation: Reservation::TimeWindows {
            tick_ms: 500,
            headway_ticks: 2,
        },
        ..Config::DEFAULT
    };
    let run = |s: &mut Both, cfg: Config| {
        s.attach_with(&g, cfg).unwrap();
        let mut ev = Events::new();
        for (uas, start, goal) in [(1, 0, 3), (2, 4, 1), (3, 6, 2)] {
            s.submit(&g, req(uas, start, goal, 0)).unwrap();
        }
        s.step(&g, 1, &mut ev).unwrap();
        let paths: StdVec<StdVec<Seg>> = s.flights().map(|f| s.path(f).to_vec()).collect();
        let windows: StdVec<StdVec<(Seg, Tick, Tick)>> =
            (1..=3).map(|u| s.windows_of(u).collect()).collect();
        (paths, windows)
    };
    let fresh = |cfg: Config| run(&mut Box::new(Both::new(Config::UNSET)), cfg);
    let (path_alone, time_alone) = (fresh(Config::DEFAULT), fresh(in_time));
    assert!(!path_alone.0.is_empty() && time_alone.1.iter().all(|w| !w.is_empty()));
    let mut s = Box::new(Both::new(Config::UNSET));
    for _ in 0..2 {
        assert_eq!(run(&mut s, Config::DEFAULT), path_alone);
        assert_eq!(run(&mut s, in_time), time_alone);
    }
}

#[test]
fn sizes_are_pinned() {
    // The configuration the issue asks for: 16 384 segments, 64 flights, paths of 256,
    // with the reference's search slots and path store.
    type Big = Supervisor<16_384, 64, 256, 64, 0, 0, 8_192, 16_384>;
    const { assert!(Big::BYTES <= 320 * 1024) };
    // Pinned (on a 64-bit host) so growth is noticed; update the memory table of docs/firmware.md
    // with them.
    std::println!(
        "Big {} scratch {} flight {}",
        Big::BYTES,
        SearchScratch::<16_384, 8_192>::BYTES,
        core::mem::size_of::<Flight>()
    );
    assert_eq!(Big::BYTES, 235_472);
    // Reserving in time the reference configuration's work area is the window table
    // (4 096 windows) and the planner (2 816 states), with 7 bytes a segment: 90 136
    // bytes more than the A*'s slots it replaces.
    assert_eq!(crate::ReferenceSupervisor::BYTES, 325_608);
    // The formula others size with stays close to the type.
    fn close<const S: usize, const F: usize, const Q: usize, const C: usize, const P: usize>() {
        let real = Supervisor::<S, F, 256, Q, 0, 0, C, P>::BYTES;
        let formula = ram_bytes(S, F, Q, C, P);
        assert!(
            real.abs_diff(formula) <= 512 + 8 * F,
            "{S} {F} {Q} {C} {P}: {real} vs {formula}"
        );
    }
    close::<16_384, 64, 64, 8_192, 16_384>();
    // (Configurations whose A* slots outweigh the time work area's 7 bytes a segment,
    // which the `time-windows` feature adds and `ram_bytes`, for boards without it,
    // leaves out.)
    close::<4096, 32, 32, 2_048, 2_048>();
    close::<1024, 8, 8, 1_024, 512>();
    close::<7_434, 64, 64, 4_096, 4_096>();
    close::<65_535, 127, 128, 32_768, 65_535>();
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
        prop_assert_eq!(f.t_check, f.t_alloc + f.t_max);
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

/// Reserving in time, on small random graphs: every allocation arrives as early as a
/// brute-force time-expanded search over the windows held before it allows (take-off
/// within the wait, hovering only for a multirotor), a request that waits or is refused
/// for want of a plan has none, and after every command, late flights re-timed or not,
/// no two flights' windows of a segment come within the headway of each other.
#[test]
fn time_windows_allocate_the_earliest_arrival_and_keep_flights_apart() {
    type Tw = Supervisor<12, 6, 12, 4, 96, 512>;
    let strategy = (
        3usize..8,
        proptest::collection::vec((any::<u16>(), any::<u16>()), 4..30),
        proptest::collection::vec((0f32..40.0, 0f32..40.0), 8),
        proptest::collection::vec((0u8..6, any::<u16>(), any::<u16>(), any::<bool>()), 1..40),
        0u32..3,
    );
    // How often the interesting things happened, over all cases.
    let (checked, retimed) = (core::cell::Cell::new(0), core::cell::Cell::new(0));
    // A fixed seed and a random one, half the cases each (`seeded_proptest!`).
    let config = || ProptestConfig::with_cases(150);
    for config in [
        skyroad_shared::seeded_proptest_config!(fixed, config()),
        skyroad_shared::seeded_proptest_config!(random, config()),
    ] {
        proptest::test_runner::TestRunner::new(config)
            .run(&strategy, |(n, edges, centres, ops, headway)| {
                let centres: StdVec<[f32; 2]> = centres.iter().map(|&(x, y)| [x, y]).collect();
                let bytes = random_graph(n, &edges, &centres);
                let g = GraphView::from_bytes(&bytes).unwrap();
                let cfg = Config {
                    n_t: 5,
                    motion: Motion::Physical,
                    no_path: NoPathPolicy::Wait { max_wait: 6 },
                    reservation: Reservation::TimeWindows {
                        tick_ms: 500,
                        headway_ticks: headway,
                    },
                    ..Config::DEFAULT
                };
                let mut s = Box::new(Tw::new(cfg));
                s.attach(&g).unwrap();
                let mut ev = Events::new();
                let mut next_uas = 1;
                for (op, a, b, fixed) in ops {
                    ev.clear();
                    let uas: StdVec<UasId> = s.flights().map(|f| f.request.uas).collect();
                    match op {
                        0..=2 => {
                            let req = Request {
                                uas: next_uas,
                                start: u32::from(a) % n as u32,
                                goal: u32::from(b) % n as u32,
                                submitted: s.now(),
                                speed_cm_s: 0,
                                airframe: if fixed {
                                    Airframe::FIXED_WING
                                } else {
                                    Airframe::MULTIROTOR
                                },
                            };
                            next_uas += 1;
                            // The windows held before, in a table of their own.
                            let mut t = ReservationTable::<12, 96>::new();
                            for (i, &u) in uas.iter().enumerate() {
                                for w in s.windows_of(u) {
                                    prop_assert_eq!(
                                        t.reserve(i as u8 + 1, [w].into_iter()),
                                        Ok(())
                                    );
                                }
                            }
                            let mut ask = time_ask(&cfg, s.now(), 2, req).unwrap();
                            ask.horizon = ask.latest_takeoff + 80;
                            let want = crate::sipp::tests::brute_force(&g, &t, &ask);
                            match s.submit(&g, req).unwrap() {
                                RequestReply::Allocated { .. } => {
                                    let last = s.windows_of(req.uas).last().unwrap();
                                    let arrival = last.2 - 1;
                                    checked.set(checked.get() + 1);
                                    match want {
                                        Some(w) => prop_assert_eq!(arrival, w),
                                        None => prop_assert!(arrival > ask.horizon),
                                    }
                                    let first = s.windows_of(req.uas).next().unwrap();
                                    prop_assert!(
                                        first.1 >= ask.now && first.1 <= ask.latest_takeoff
                                    );
                                }
                                RequestReply::Queued | RequestReply::Rejected(Rejected::NoPath) => {
                                    prop_assert_eq!(want, None)
                                }
                                RequestReply::Rejected(_) => {}
                            }
                        }
                        3 => {
                            let k = s.now() + 1;
                            match s.step(&g, k, &mut ev) {
                                Ok(_) | Err(CommandError::SkipsReleaseStep { .. }) => {}
                                Err(e) => prop_assert!(false, "step: {:?}", e),
                            }
                            let n = ev
                                .iter()
                                .filter(|e| matches!(e, Event::Retimed { .. }))
                                .count();
                            retimed.set(retimed.get() + n);
                        }
                        4 => {
                            if let Some(&u) = uas.get(usize::from(a) % uas.len().max(1)) {
                                let _ = s.arrived(u);
                            }
                        }
                        _ => {
                            // A flight reports a little progress (late, mostly: re-timed).
                            if let Some(&u) = uas.get(usize::from(a) % uas.len().max(1)) {
                                let m =
                                    s.flight(u).map_or(0.0, |f| f.reported_m) + f32::from(b % 8);
                                let _ = s.progress_m(&g, u, m);
                            }
                        }
                    }
                    // Exclusive windows, with the headway, across flights.
                    let all: StdVec<(UasId, (Seg, Tick, Tick))> = s
                        .flights()
                        .flat_map(|f| s.windows_of(f.request.uas).map(move |w| (f.request.uas, w)))
                        .collect();
                    for (i, &(u, (seg, a0, a1))) in all.iter().enumerate() {
                        for &(v, (t, b0, b1)) in &all[i + 1..] {
                            if u != v && seg == t {
                                prop_assert!(
                                    a1 + headway <= b0 || b1 + headway <= a0,
                                    "segment {}: UAS {} [{}, {}) and UAS {} [{}, {})",
                                    seg,
                                    u,
                                    a0,
                                    a1,
                                    v,
                                    b0,
                                    b1
                                );
                            }
                        }
                    }
                }
                Ok(())
            })
            .unwrap();
    }
    std::println!(
        "allocations checked {}, re-timings {}",
        checked.get(),
        retimed.get()
    );
    assert!(checked.get() > 300 && retimed.get() > 100);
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
                    let r = req(u32::from(uas), u32::from(start) % n as u32, u32::from(goal) % n as u32, k);
                    let accessible_before: StdVec<bool> = (0..n as u16).map(|x| before.is_accessible(x)).collect();
                    match s.submit(&g, r).unwrap() {
                        RequestReply::Allocated { len, t_max, t_check } => {
                            let f = s.flight(r.uas).unwrap();
                            prop_assert_eq!(usize::from(len), usize::from(f.len));
                            prop_assert_eq!(t_check, k + t_max);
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
                        let was_release = before.is_release_step(k) || s.is_release_step(k);
                        let snapshot = s.clone();
                        let r = s.step(&g, k, &mut ev).unwrap();
                        prop_assert_eq!(r.released, was_release);
                        // Strict: whoever was served at this release was submitted no
                        // later than anyone still waiting.
                        if strict {
                            for e in &ev {
                                if let Event::Allocated { uas, .. } = *e {
                                    let t = s.flight(uas).map_or(0, |f| f.request.submitted);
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
            s.submit(&g, req(1, 0, 3, 0)).unwrap(),
            RequestReply::Allocated { .. }
        ));
        assert_eq!(s.submit(&g, req(2, 1, 2, 0)).unwrap(), RequestReply::Queued);
        assert!(matches!(
            s.submit(&g, req(3, 5, 6, 0)).unwrap(),
            RequestReply::Allocated { .. }
        ));
    }
    for k in 1..=12 {
        if k == 2 {
            for s in [&mut a, &mut b] {
                s.progress(1, 4).unwrap();
            }
        }
        let mut all = Events::new();
        let ra = a.step(&g, k, &mut all).unwrap();
        let rb = b.step(&g, k, &mut none).unwrap();
        assert_eq!(ra.lost_events, 0);
        assert_eq!(rb.lost_events as usize, all.len(), "step {k}: {all:?}");
        assert_eq!((ra.released, ra.served), (rb.released, rb.served));
        seen += all.len();
    }
    // Flight 3's path is ahead of it: closing its segment blocks it.
    let mut all = Events::new();
    let ra = a.close(&[6], &mut all).unwrap();
    let rb = b.close(&[6], &mut none).unwrap();
    assert_eq!((ra.lost_events, rb.lost_events as usize), (0, all.len()));
    assert!(all
        .iter()
        .any(|e| matches!(e, Event::PathBlocked { uas: 3, .. })));
    // The steps told of a release, an overdue flight and the queued request served.
    assert!(seen >= 3, "{seen}");
}
