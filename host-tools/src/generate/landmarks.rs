//! Landmarks for the firmware's A* (ALT: A*, landmarks and the triangle inequality; Goldberg
//! and Harrelson, "Computing the shortest path: A* search meets graph theory", 2005).
//!
//! The Euclidean heuristic of the paper (Eq. 4) knows nothing of the skyroads: a UAS crosses a
//! floor's flow only by changing floors, so a diagonal trip costs about the sum of its sides,
//! 1.3 times the straight line at the median, and the A* expands everything inside that
//! ellipsoid. Exact distances to and from a few landmarks at the edge of the city bound every
//! trip from below much more tightly (see [`skyroad_shared::graph::Landmarks`]); the search
//! takes the larger of the two bounds, so its paths stay optimal.
//!
//! Choice: the planar rule of the paper above. The landmarks lie on the middle floor, one per
//! sector of `360 / K` degrees around the centre of the city's segments, each the segment of
//! its sector farthest from the centre: the corners and the middles of the sides of a square
//! city. Distances are Dijkstra's over the whole graph, forward and backward from each
//! landmark, with the A*'s own cost (the `f32` metric between centres) rounded down to the
//! unit, 1/16 m unless the city is wider than about 4 km.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use skyroad_firmware::astar::metric;
use skyroad_shared::graph::encode::{GraphData, LandmarkData};
use skyroad_shared::graph::{Landmarks, MAX_LANDMARKS, NO_DISTANCE};
use skyroad_shared::GraphView;

/// Landmarks a build computes unless told otherwise (`build-graph --landmarks K`). Measured
/// with `host-tools bench firmware` on the example city: see the README's figures.
pub const DEFAULT_LANDMARKS: usize = 16;

/// The landmark section for `data` with `k` landmarks (at most [`MAX_LANDMARKS`]); `None` for
/// `k == 0` or an empty graph.
pub fn compute(data: &GraphData, k: usize) -> Option<LandmarkData> {
    let n = data.segments.len();
    let k = k.min(MAX_LANDMARKS);
    if k == 0 || n == 0 {
        return None;
    }
    let chosen = choose(data, k);
    let (succ, pred) = adjacency(data.segments.len(), |a| {
        let (lo, hi) = (
            data.edge_offsets[a] as usize,
            data.edge_offsets[a + 1] as usize,
        );
        data.edge_targets[lo..hi].to_vec()
    });
    let centers: Vec<[f32; 3]> = data.segments.iter().map(|s| s.center).collect();
    // The smallest power-of-two unit whose distances all fit below NO_DISTANCE: usually the
    // first; a city wider than about 4 km doubles it.
    let mut unit = f64::from(Landmarks::MIN_UNIT);
    loop {
        let tables: Vec<(Vec<u64>, Vec<u64>)> = chosen
            .iter()
            .map(|&l| both_ways(&succ, &pred, &centers, l, unit))
            .collect();
        let fits = tables
            .iter()
            .flat_map(|(f, t)| f.iter().chain(t))
            .all(|&d| d == UNREACHED || d < u64::from(NO_DISTANCE));
        if !fits {
            unit *= 2.0;
            continue;
        }
        let mut distances = Vec::with_capacity(n * chosen.len());
        for v in 0..n {
            for (from, to) in &tables {
                distances.push((quantize(from[v]), quantize(to[v])));
            }
        }
        return Some(LandmarkData {
            unit: unit as f32,
            segments: chosen,
            distances,
        });
    }
}

/// The planar choice (module documentation); fewer than `k` where sectors are empty.
fn choose(data: &GraphData, k: usize) -> Vec<u32> {
    let floor = (data.floors.len() / 2) as u16;
    let on_floor: Vec<u32> = (0..data.segments.len() as u32)
        .filter(|&s| data.segments[s as usize].floor == floor)
        .collect();
    let pool: Vec<u32> = if on_floor.is_empty() {
        (0..data.segments.len() as u32).collect()
    } else {
        on_floor
    };
    let c = |s: u32| data.segments[s as usize].center;
    let m = pool.len() as f64;
    let (cx, cy) = pool.iter().fold((0.0, 0.0), |(x, y), &s| {
        (x + f64::from(c(s)[0]) / m, y + f64::from(c(s)[1]) / m)
    });
    let mut best: Vec<Option<(f64, u32)>> = vec![None; k];
    for &s in &pool {
        let (dx, dy) = (f64::from(c(s)[0]) - cx, f64::from(c(s)[1]) - cy);
        // Sectors start at the south-west diagonal, so a square city's corners and side
        // middles fall inside sectors rather than on their borders.
        let a = (dy.atan2(dx) + std::f64::consts::PI * (1.0 + 1.0 / k as f64))
            .rem_euclid(std::f64::consts::TAU);
        let sector = ((a / std::f64::consts::TAU * k as f64) as usize).min(k - 1);
        let r = dx * dx + dy * dy;
        if best[sector].is_none_or(|(br, bs)| r > br || (r == br && s < bs)) {
            best[sector] = Some((r, s));
        }
    }
    let mut chosen: Vec<u32> = best.into_iter().flatten().map(|(_, s)| s).collect();
    chosen.dedup();
    chosen
}

/// Checks a graph's landmark section against distances recomputed from its own edges and
/// centres: `Ok(None)` without landmarks, `Ok(Some(k))` when all `k` landmarks' distances are
/// exactly what a build writes, else the first difference.
pub fn verify(g: &GraphView<'_>) -> Result<Option<usize>, String> {
    let Some(lm) = g.landmarks() else {
        return Ok(None);
    };
    let n = g.segment_count() as usize;
    let (succ, pred) = adjacency(n, |a| g.successors(a as u32).collect());
    let centers: Vec<[f32; 3]> = (0..n as u32)
        .map(|s| g.center(s).unwrap_or([0.0; 3]))
        .collect();
    for k in 0..lm.count() {
        let l = lm.segment(k).unwrap_or(0);
        let (from, to) = both_ways(&succ, &pred, &centers, l, f64::from(lm.unit()));
        for v in 0..n {
            let want = (quantize(from[v]), quantize(to[v]));
            let got = lm
                .distances(k, v as u32)
                .unwrap_or((NO_DISTANCE, NO_DISTANCE));
            if got != want {
                return Err(format!(
                    "landmark {k} (segment {l}): segment {v} stores (from, to) = {got:?} units, the graph's edges give {want:?}"
                ));
            }
        }
    }
    Ok(Some(lm.count()))
}

/// A stored distance: [`NO_DISTANCE`] for none (the unit is chosen so that the rest fit).
fn quantize(d: u64) -> u16 {
    match d {
        UNREACHED => NO_DISTANCE,
        d => u16::try_from(d).unwrap_or(NO_DISTANCE),
    }
}

/// `D(L, v)` and `D(v, L)` for every `v`, in whole units of `unit` metres.
fn both_ways(
    succ: &[Vec<u32>],
    pred: &[Vec<u32>],
    centers: &[[f32; 3]],
    l: u32,
    unit: f64,
) -> (Vec<u64>, Vec<u64>) {
    let cost = |a: u32, b: u32| {
        let c = |s: u32| centers[s as usize];
        // Rounded down: D is then a shortest-path distance for costs no higher than the
        // search's own, hence a consistent lower bound (see `Landmarks`).
        (f64::from(metric(c(a), c(b))) / unit).floor() as u64
    };
    (dijkstra(succ, l, cost), dijkstra(pred, l, cost))
}

/// Successor and predecessor lists of `0..n` from each segment's successors.
fn adjacency(n: usize, successors: impl Fn(usize) -> Vec<u32>) -> (Vec<Vec<u32>>, Vec<Vec<u32>>) {
    let (mut succ, mut pred) = (vec![Vec::new(); n], vec![Vec::new(); n]);
    for (a, list) in succ.iter_mut().enumerate() {
        *list = successors(a);
        for &b in list.iter() {
            pred[b as usize].push(a as u32);
        }
    }
    (succ, pred)
}

/// Distance of a segment no path reaches.
const UNREACHED: u64 = u64::MAX;

/// Shortest path costs from `source` over `adj` (`cost(a, b)` for the edge from `a` to `b`,
/// whichever way `adj` runs; the metric is symmetric); [`UNREACHED`] where there is none.
fn dijkstra(adj: &[Vec<u32>], source: u32, cost: impl Fn(u32, u32) -> u64) -> Vec<u64> {
    let mut dist = vec![UNREACHED; adj.len()];
    let mut heap = BinaryHeap::new();
    dist[source as usize] = 0;
    heap.push(Reverse((0u64, source)));
    while let Some(Reverse((d, v))) = heap.pop() {
        if d > dist[v as usize] {
            continue;
        }
        for &w in &adj[v as usize] {
            let nd = d + cost(v, w);
            if nd < dist[w as usize] {
                dist[w as usize] = nd;
                heap.push(Reverse((nd, w)));
            }
        }
    }
    dist
}
