//! Every path the supervisor allocates is shortest under the route metric as flown among the
//! segments accessible at that moment: Algorithm 1 replayed on the example city with many
//! flights at once (so that reservations and closures bind), each allocation checked against a
//! plain Dijkstra, written here, over the same accessible set and the same metric.

mod common;

use std::cmp::Reverse;
use std::collections::{BinaryHeap, HashSet};

use skyroad_firmware::astar::{metric, straight, Seg};
use skyroad_firmware::supervisor::{Config, Event, Request, RequestReply, Step, Supervisor, UasId};
use skyroad_shared::GraphView;

/// Shortest cost from `s` to `t` through the segments `ok` admits (f64 sums of the f32 edge
/// costs), or `None`.
fn dijkstra(g: &GraphView<'_>, s: u32, t: u32, ok: &dyn Fn(u32) -> bool) -> Option<f64> {
    let n = g.segment_count() as usize;
    let mut dist = vec![f64::INFINITY; n];
    let mut heap = BinaryHeap::new();
    dist[s as usize] = 0.0;
    heap.push(Reverse((0u64, s)));
    while let Some(Reverse((d, u))) = heap.pop() {
        let d = f64::from_bits(d);
        if u == t {
            return Some(d);
        }
        if d > dist[u as usize] {
            continue;
        }
        for v in g.successors(u) {
            if !ok(v) {
                continue;
            }
            let nd = d + f64::from(metric(g.center(u).unwrap(), g.center(v).unwrap()));
            if nd < dist[v as usize] {
                dist[v as usize] = nd;
                heap.push(Reverse((nd.to_bits(), v)));
            }
        }
    }
    None
}

fn cost(g: &GraphView<'_>, path: &[Seg]) -> f64 {
    path.windows(2)
        .map(|w| {
            f64::from(metric(
                g.center(u32::from(w[0])).unwrap(),
                g.center(u32::from(w[1])).unwrap(),
            ))
        })
        .sum()
}

type Sup = Supervisor<8192, 64, 4096, 64>;

/// Checks `uas`'s path against the optimum over `accessible` (its own segments were part of
/// it at the moment it was allocated); returns whether it has a hop.
fn check(g: &GraphView<'_>, sup: &Sup, uas: UasId, accessible: &HashSet<u32>) -> bool {
    let f = sup.flight(uas).unwrap();
    let path = sup.path(f);
    let (s, t) = (u32::from(path[0]), u32::from(*path.last().unwrap()));
    let best = dijkstra(g, s, t, &|v| accessible.contains(&v)).expect("the path itself is one");
    let got = cost(g, path);
    assert!(
        (got - best).abs() <= 1e-3 * (1.0 + best),
        "flight {uas} from {s} to {t}: path costs {got} m as flown, the shortest through the accessible segments {best} m"
    );
    // Every move of the path is an edge through accessible segments.
    for w in path.windows(2) {
        assert!(g.successors(u32::from(w[0])).any(|v| v == u32::from(w[1])));
        assert!(accessible.contains(&u32::from(w[1])));
    }
    path.windows(2)
        .any(|w| g.center(u32::from(w[0])).unwrap()[2] != g.center(u32::from(w[1])).unwrap()[2])
}

#[test]
fn every_allocation_is_shortest_as_flown_among_the_accessible_segments() {
    let bytes = common::paper_graph();
    let g = GraphView::from_bytes(bytes).unwrap();
    let n = g.segment_count();
    let mut sup = Box::new(Sup::new(Config::DEFAULT));
    sup.attach(&g).unwrap();
    let accessible_now =
        |sup: &Sup| -> HashSet<u32> { (0..n).filter(|&s| sup.is_accessible(s as Seg)).collect() };
    let mut seed = 0x9e37_79b9u32;
    let mut next = || {
        seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
        (seed >> 8) % n
    };
    let (mut checked, mut with_hops, mut queued_then_served) = (0, 0, 0);
    let mut uas: UasId = 0;
    let mut flying: Vec<(UasId, Step)> = Vec::new();
    let mut closed: Vec<u32> = Vec::new();
    for k in (0..400).map(Step) {
        // Progress one segment a step since allocation (the paper's motion).
        flying.retain(|&(u, t_alloc)| {
            let Some(f) = sup.flight(u) else { return false };
            let len = f.path_len();
            let done = (k.since(t_alloc) as u16).min(len);
            if done == len {
                sup.arrived(u).unwrap();
                false
            } else {
                sup.progress(u, done).unwrap();
                true
            }
        });
        let mut events = heapless::Vec::<Event, 64>::new();
        // A few segments close for a while now and then.
        if k.get() % 97 == 40 {
            closed = (0..8).map(|_| next()).collect();
            sup.close(&closed, &mut events).unwrap();
        }
        if k.get() % 97 == 90 {
            sup.reopen(&closed, &mut events).unwrap();
        }
        events.clear();
        sup.step(&g, k, &mut events).unwrap();
        // Allocations of waiting requests in this step, in order: each saw what is
        // accessible now plus its own path and the paths of those served after it.
        let served: Vec<UasId> = events
            .iter()
            .filter_map(|e| match e {
                Event::Allocated { uas, .. } => Some(*uas),
                _ => None,
            })
            .collect();
        let mut accessible = accessible_now(&sup);
        for &u in served.iter().rev() {
            let f = sup.flight(u).unwrap();
            accessible.extend(sup.path(f).iter().map(|&s| u32::from(s)));
            with_hops += usize::from(check(&g, &sup, u, &accessible));
            checked += 1;
            queued_then_served += 1;
            flying.push((u, k));
        }
        // Three new requests a step while there is room.
        for _ in 0..3 {
            if sup.flights().count() >= 60 {
                break;
            }
            let (start, goal) = (next(), next());
            if start == goal || straight(g.center(start).unwrap(), g.center(goal).unwrap()) < 100.0
            {
                continue;
            }
            uas += 1;
            let before = accessible_now(&sup);
            let req = Request {
                uas,
                start,
                goal,
                submitted: k,
                speed_cm_s: 0,
                airframe: skyroad_firmware::Airframe::MULTIROTOR,
            };
            match sup.submit(&g, req) {
                Ok(RequestReply::Allocated { .. }) => {
                    with_hops += usize::from(check(&g, &sup, uas, &before));
                    checked += 1;
                    flying.push((uas, k));
                }
                Ok(RequestReply::Queued | RequestReply::Rejected(_)) | Err(_) => {}
            }
        }
    }
    assert!(checked >= 200, "only {checked} allocations checked");
    assert!(queued_then_served > 0, "no waiting request was served");
    assert!(
        with_hops > checked / 4,
        "{with_hops} of {checked} paths change floor"
    );
}
