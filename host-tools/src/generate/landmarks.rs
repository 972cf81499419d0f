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
//! Choice: a greedy cover of sampled bounds. The candidates are the planar rule of the paper
//! above (on the middle floor, one per sector of `360 / K` degrees around the centre of the
//! city's segments, each the segment of its sector farthest from the centre: the corners and
//! the middles of the sides of a square city) and [`POOL`] segments drawn at random. Over
//! [`SAMPLES`] random pairs `(v, t)` of one component, the choice takes, `K` times, the
//! candidate that raises the sum of the bounds `max(heuristic, ALT so far)` (the horizontal distance plus the climb) the most (the
//! search's heuristic, so a landmark counts for what it adds to what the search has). On
//! Lower Manhattan the worst allocation of six scenarios goes from 2 212 040 to 1 870 400
//! Cortex-M4 instructions against the planar landmarks alone (docs/firmware.md, "A* on a city"): the
//! planar ones bound trips across the city well and trips along the one-way skyroads
//! between them badly. Everything is drawn from a fixed seed, so
//! a build is reproducible. Distances are Dijkstra's over the whole graph, forward and
//! backward from each landmark, with the A*'s own cost (the `f32` route metric as flown,
//! `skyroad_firmware::astar::metric`) rounded down to the unit, 1/16 m unless the city is wider
//! than about 4 km. The file says so (header byte 92, `RouteMetric::Flown`).

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use skyroad_firmware::astar::{heuristic, metric, straight};
use skyroad_shared::graph::encode::{GraphData, LandmarkData};
use skyroad_shared::graph::{Landmarks, RouteMetric, MAX_LANDMARKS, NO_DISTANCE};
use skyroad_shared::GraphView;

/// Landmarks a build computes unless told otherwise (`build-graph --landmarks K`). Measured
/// with `host-tools bench firmware` on the example city: see docs/firmware.md's figures.
pub const DEFAULT_LANDMARKS: usize = 16;

/// The most segments a graph a ground station can hold has: a device names a segment by a
/// [`Seg`](skyroad_shared::Seg), and so does the wire.
pub const STATION_SEGMENTS: usize = skyroad_shared::Seg::MAX as usize;

/// The landmarks a build computes unless told otherwise: [`DEFAULT_LANDMARKS`], or none for a
/// graph of more than [`STATION_SEGMENTS`] segments. No ground station can hold such a graph,
/// so no device's search would use its landmarks (a sector cut from it, small enough for one,
/// gets its own); on a district they are most of the build (418 516 segments: 12.2 s of
/// 21.2 s, `build-graph`'s stage times), and a quarter of its graph.bin.
pub fn default_count(segments: usize) -> usize {
    if segments > STATION_SEGMENTS {
        0
    } else {
        DEFAULT_LANDMARKS
    }
}

/// Random candidates besides the planar ones. Measured on Lower Manhattan: 64 and 640 choose
/// landmarks within a few per cent of each other in expansions (a candidate costs two
/// Dijkstra searches of the graph).
pub const POOL: usize = 64;

/// Pairs `(v, t)` the choice sums the bounds of.
pub const SAMPLES: usize = 20_000;

/// The seed of the candidates and the pairs.
const SEED: u64 = 0x51a4_d0ad_2026_0020;

/// The landmark section for `data` with `k` landmarks (at most [`MAX_LANDMARKS`]); `None` for
/// `k == 0` or an empty graph.
pub fn compute(data: &GraphData, k: usize) -> Option<LandmarkData> {
    with_choice(data, k, false)
}

/// The landmark section with the planar rule's landmarks alone (module documentation): the
/// peer the greedy choice is measured against (`tests/landmarks.rs`).
pub fn compute_planar(data: &GraphData, k: usize) -> Option<LandmarkData> {
    with_choice(data, k, true)
}

fn with_choice(data: &GraphData, k: usize, planar_only: bool) -> Option<LandmarkData> {
    let n = data.segments.len();
    let k = k.min(MAX_LANDMARKS);
    if k == 0 || n == 0 {
        return None;
    }
    let (succ, pred) = adjacency(data.segments.len(), |a| {
        let (lo, hi) = (
            data.edge_offsets[a] as usize,
            data.edge_offsets[a + 1] as usize,
        );
        data.edge_targets[lo..hi].to_vec()
    });
    let centers: Vec<[f32; 3]> = data.segments.iter().map(|s| s.center).collect();
    let mut unit = f64::from(Landmarks::MIN_UNIT);
    let w = weigh(&succ, &pred, &centers, unit, metric);
    let (chosen, mut tables) = if planar_only {
        let chosen = planar(data, k);
        let tables = tables_of(&w, &chosen);
        (chosen, tables)
    } else {
        choose(data, k, &w, &centers)
    };
    // The smallest power-of-two unit whose distances all fit below NO_DISTANCE: usually the
    // first; a city wider than about 4 km doubles it.
    loop {
        let fits = tables
            .iter()
            .flat_map(|(f, t)| f.iter().chain(t))
            .all(|&d| d == UNREACHED || d < u64::from(NO_DISTANCE));
        if !fits {
            unit *= 2.0;
            tables = tables_of(&weigh(&succ, &pred, &centers, unit, metric), &chosen);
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
            metric: RouteMetric::Flown,
        });
    }
}

/// The greedy choice of `k` landmarks (module documentation): fewer only when the graph has
/// fewer segments.
/// Returns them with their distance tables in `w`'s unit.
fn choose(
    data: &GraphData,
    k: usize,
    w: &Weighted,
    centers: &[[f32; 3]],
) -> (Vec<u32>, Vec<Tables>) {
    let n = data.segments.len();
    let mut rng = ChaCha8Rng::seed_from_u64(SEED);
    let mut pool = planar(data, k);
    let mut rest: Vec<u32> = (0..n as u32).filter(|s| !pool.contains(s)).collect();
    rest.shuffle(&mut rng);
    pool.extend(rest.into_iter().take(POOL));
    let unit = w.unit;
    // Pairs of one component (a bound between components is never asked for), each with
    // the geometric bound in units: what a landmark must beat to count.
    let component = |s: usize| data.segments[s].component;
    let mut pairs = Vec::with_capacity(SAMPLES);
    for _ in 0..4 * SAMPLES {
        if pairs.len() == SAMPLES {
            break;
        }
        let (v, t) = (rng.random_range(0..n), rng.random_range(0..n));
        if v != t && component(v) == component(t) {
            pairs.push((v, t));
        }
    }
    let term = |(from, to): &Tables, v: usize, t: usize| {
        let gap = |a: u64, b: u64| {
            if a == UNREACHED || b == UNREACHED {
                0.0
            } else {
                a.saturating_sub(b) as f64
            }
        };
        // D(L, t) - D(L, v) and D(v, L) - D(t, L).
        gap(from[t], from[v]).max(gap(to[v], to[t]))
    };
    // Per candidate its tables and its bound on every pair, computed once.
    let mut candidates: Vec<Option<(Tables, Vec<f64>)>> = pool
        .par_iter()
        .map(|&l| {
            let tables = both_ways(w, l);
            let terms = pairs.iter().map(|&(v, t)| term(&tables, v, t)).collect();
            Some((tables, terms))
        })
        .collect();
    let mut best: Vec<f64> = pairs
        .iter()
        .map(|&(v, t)| f64::from(heuristic(centers[v], centers[t])) / unit)
        .collect();
    let mut chosen: Vec<(u32, Tables)> = Vec::with_capacity(k);
    while chosen.len() < k.min(pool.len()) {
        let gain = |terms: &[f64]| -> f64 {
            terms
                .iter()
                .zip(&best)
                .map(|(&x, &b)| (x - b).max(0.0))
                .sum()
        };
        // The largest gain, the first candidate among equals (planar ones come first).
        let Some((_, pick)) = candidates
            .par_iter()
            .enumerate()
            .filter_map(|(i, c)| c.as_ref().map(|(_, terms)| (gain(terms), i)))
            .reduce_with(|a, b| {
                if b.0 > a.0 || (b.0 == a.0 && b.1 < a.1) {
                    b
                } else {
                    a
                }
            })
        else {
            break;
        };
        let Some((tables, terms)) = candidates[pick].take() else {
            break;
        };
        for (b, x) in best.iter_mut().zip(terms) {
            *b = b.max(x);
        }
        chosen.push((pool[pick], tables));
    }
    chosen.into_iter().unzip()
}

/// The planar rule (module documentation): the first candidates; fewer than `k` where
/// sectors are empty.
fn planar(data: &GraphData, k: usize) -> Vec<u32> {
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
    // Under the metric the file says its distances were computed with (centre to centre in
    // formats up to 5).
    let price = match lm.metric() {
        RouteMetric::Flown => metric,
        RouteMetric::Centres => straight,
    };
    let w = weigh(&succ, &pred, &centers, f64::from(lm.unit()), price);
    for k in 0..lm.count() {
        let l = lm.segment(k).unwrap_or(0);
        let (from, to) = both_ways(&w, l);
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

/// A landmark's `D(L, v)` and `D(v, L)` for every `v`, in whole units.
type Tables = (Vec<u64>, Vec<u64>);

/// Successor and predecessor lists with each edge's cost in whole units of `unit` metres.
struct Weighted {
    succ: Vec<Vec<(u32, u64)>>,
    pred: Vec<Vec<(u32, u64)>>,
    unit: f64,
}

/// The edges of `succ` and `pred` costed once by `price` (the route metric), rounded down to
/// the unit (D is then a shortest-path distance for costs no higher than the search's own,
/// hence a consistent lower bound: see `Landmarks`).
fn weigh(
    succ: &[Vec<u32>],
    pred: &[Vec<u32>],
    centers: &[[f32; 3]],
    unit: f64,
    price: fn([f32; 3], [f32; 3]) -> f32,
) -> Weighted {
    let cost = |a: usize, b: u32| {
        (f64::from(price(centers[a], centers[b as usize])) / unit).floor() as u64
    };
    let costed = |adj: &[Vec<u32>]| {
        adj.iter()
            .enumerate()
            .map(|(a, list)| list.iter().map(|&b| (b, cost(a, b))).collect())
            .collect()
    };
    Weighted {
        succ: costed(succ),
        pred: costed(pred),
        unit,
    }
}

/// `D(L, v)` and `D(v, L)` for every `v`, in whole units of `w`'s unit.
fn both_ways(w: &Weighted, l: u32) -> Tables {
    (dijkstra(&w.succ, l), dijkstra(&w.pred, l))
}

/// [`both_ways`] for each of `landmarks`, on every core.
fn tables_of(w: &Weighted, landmarks: &[u32]) -> Vec<Tables> {
    landmarks.par_iter().map(|&l| both_ways(w, l)).collect()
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

/// Shortest path costs from `source` over `adj` (each edge with its cost, whichever way
/// `adj` runs; the metric is symmetric); [`UNREACHED`] where there is none.
fn dijkstra(adj: &[Vec<(u32, u64)>], source: u32) -> Vec<u64> {
    let mut dist = vec![UNREACHED; adj.len()];
    let mut heap = BinaryHeap::new();
    dist[source as usize] = 0;
    heap.push(Reverse((0u64, source)));
    while let Some(Reverse((d, v))) = heap.pop() {
        if d > dist[v as usize] {
            continue;
        }
        for &(w, c) in &adj[v as usize] {
            let nd = d + c;
            if nd < dist[w as usize] {
                dist[w as usize] = nd;
                heap.push(Reverse((nd, w)));
            }
        }
    }
    dist
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Landmarks by default up to the most segments a ground station holds, none beyond.
    #[test]
    fn a_graph_no_station_holds_gets_no_landmarks_by_default() {
        assert_eq!(default_count(0), DEFAULT_LANDMARKS);
        assert_eq!(default_count(STATION_SEGMENTS), DEFAULT_LANDMARKS);
        assert_eq!(default_count(STATION_SEGMENTS + 1), 0);
        assert_eq!(STATION_SEGMENTS, 65_535);
    }
}
