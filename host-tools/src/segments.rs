//! Cutting skyroads into segments along their flow (the nodes of the graph, the paper's V).
//!
//! Slicing along n1 would leave slivers where a skyroad bends around a building, so each
//! skyroad is cut by arc length along itself instead: the geodesic distance inside the
//! skyroad (8-connected, chamfer weights 10/14, no corner cutting) from its upstream end. The
//! cells with `floor(distance / segment_length_m)` equal form a slab; each connected part of a
//! slab is a segment. Parts smaller than half a minimal segment (half `segment_length_m` by
//! `min_width_m`) are merged into the neighbour of the same skyroad they share most boundary
//! with, so segments are connected, do not overlap, and have even lengths.
//!
//! Edges join touching segments of the same skyroad in the direction the skyroad's flow
//! crosses their shared boundary (rule 1), which can give two successors at a fork; they are
//! kept acyclic, so motion along a skyroad is one-way even where the flow recirculates.

use std::collections::HashMap;

use skyroad_shared::Direction;

use crate::skyroads::{components, FloorSkyroads, NONE};

/// One segment of a floor.
#[derive(Clone, Debug, PartialEq)]
pub struct SegmentInfo {
    /// Skyroad (floor-local piece index).
    pub piece: u32,
    /// Number of cells.
    pub cells: u32,
    /// Mean cell centre, metres.
    pub center: [f64; 2],
    /// Mean distance from the skyroad's upstream end, metres: the order along the skyroad.
    pub order: f64,
    /// Some cell lies on the domain side the skyroad flows out through.
    pub at_outflow: bool,
}

/// The segments of one floor.
#[derive(Clone, Debug)]
pub struct FloorSegments {
    /// Per cell, the floor-local segment id or [`NONE`].
    pub seg: Vec<u32>,
    /// Segments, sorted by (skyroad, order).
    pub segments: Vec<SegmentInfo>,
    /// Directed edges along skyroads, floor-local ids, sorted and unique.
    pub edges: Vec<(u32, u32)>,
}

struct UnionFind {
    parent: Vec<u32>,
    size: Vec<u32>,
}

impl UnionFind {
    fn new(n: usize, sizes: Vec<u32>) -> Self {
        Self {
            parent: (0..n as u32).collect(),
            size: sizes,
        }
    }
    fn find(&mut self, mut a: u32) -> u32 {
        while self.parent[a as usize] != a {
            let p = self.parent[a as usize];
            self.parent[a as usize] = self.parent[p as usize];
            a = p;
        }
        a
    }
    fn union_into(&mut self, small: u32, big: u32) {
        let (s, b) = (self.find(small), self.find(big));
        if s != b {
            self.parent[s as usize] = b;
            self.size[b as usize] += self.size[s as usize];
        }
    }
}

/// Net flow between touching segments of one skyroad, in its direction of travel, summed
/// over their shared cell faces. From psi (u = dpsi/dy, v = -dpsi/dx, which is +n1 in
/// undisturbed flow): the flow through a face is the difference of psi at its two corners.
fn face_fluxes(
    sky: &FloorSkyroads,
    seg: &[u32],
    psi: &[f64],
    n1: Direction,
    nx: usize,
    ny: usize,
) -> HashMap<(u32, u32), f64> {
    let p = |x: usize, y: usize| psi[y.min(ny - 1) * nx + x.min(nx - 1)];
    // psi at the corner (x - 1/2, y - 1/2), cells clamped to the grid.
    let corner = |x: usize, y: usize| {
        let (xl, yl) = (x.saturating_sub(1), y.saturating_sub(1));
        0.25 * (p(x, y) + p(xl, y) + p(x, yl) + p(xl, yl))
    };
    let mut flux: HashMap<(u32, u32), f64> = HashMap::new();
    for iy in 0..ny {
        for ix in 0..nx {
            let i = iy * nx + ix;
            let a = seg[i];
            if a == NONE {
                continue;
            }
            let faces = [
                (ix + 1 < nx).then(|| (i + 1, corner(ix + 1, iy + 1) - corner(ix + 1, iy))),
                (iy + 1 < ny).then(|| (i + nx, corner(ix, iy + 1) - corner(ix + 1, iy + 1))),
            ];
            for (j, q) in faces.into_iter().flatten() {
                let b = seg[j];
                if b == NONE || b == a || sky.piece[j] != sky.piece[i] {
                    continue;
                }
                let q = if sky.pieces[sky.piece[i] as usize].direction == n1 {
                    q
                } else {
                    -q
                };
                let (lo, hi, q) = if a < b { (a, b, q) } else { (b, a, -q) };
                *flux.entry((lo, hi)).or_default() += q;
            }
        }
    }
    flux
}

/// Along-skyroad edges oriented by the flow between the two segments (rule 1: motion goes
/// where the skyroad's flow goes). Kept acyclic: edges are added strongest flow first and one
/// that would close a cycle (a recirculating pocket) is left out.
fn orient_edges(
    sky: &FloorSkyroads,
    seg: &[u32],
    segments: &[SegmentInfo],
    psi: &[f64],
    n1: Direction,
    nx: usize,
    ny: usize,
) -> Vec<(u32, u32)> {
    let flux = face_fluxes(sky, seg, psi, n1, nx, ny);
    let mut cand: Vec<(u32, u32, f64)> = flux
        .into_iter()
        .map(|((a, b), q)| {
            // No net flow (a face along a streamline): fall back on the order along the skyroad.
            let forward =
                q > 0.0 || (q == 0.0 && segments[a as usize].order <= segments[b as usize].order);
            if forward {
                (a, b, q.abs())
            } else {
                (b, a, q.abs())
            }
        })
        .collect();
    cand.sort_by(|x, y| y.2.total_cmp(&x.2).then((x.0, x.1).cmp(&(y.0, y.1))));
    let mut out: Vec<Vec<u32>> = vec![Vec::new(); segments.len()];
    let mut edges = Vec::with_capacity(cand.len());
    let mut stack = Vec::new();
    let mut mark = vec![u32::MAX; segments.len()];
    for (k, &(a, b, _)) in cand.iter().enumerate() {
        // Would a -> b close a cycle, i.e. does b already reach a?
        stack.clear();
        stack.push(b);
        mark[b as usize] = k as u32;
        let mut cycle = false;
        while let Some(x) = stack.pop() {
            if x == a {
                cycle = true;
                break;
            }
            for &y in &out[x as usize] {
                if mark[y as usize] != k as u32 {
                    mark[y as usize] = k as u32;
                    stack.push(y);
                }
            }
        }
        if !cycle {
            out[a as usize].push(b);
            edges.push((a, b));
        }
    }
    edges.sort_unstable();
    edges
}

/// Geodesic distance (chamfer units: 10 per cell step) from each piece's upstream end.
fn upstream_distance(sky: &FloorSkyroads, nx: usize, ny: usize) -> Vec<u32> {
    let n = nx * ny;
    let proj = |i: usize, d: Direction| {
        let v = d.vector();
        (i % nx) as i64 * i64::from(v[0]) + (i / nx) as i64 * i64::from(v[1])
    };
    let mut min_proj = vec![i64::MAX; sky.pieces.len()];
    for i in 0..n {
        let p = sky.piece[i];
        if p != NONE {
            let m = &mut min_proj[p as usize];
            *m = (*m).min(proj(i, sky.pieces[p as usize].direction));
        }
    }
    // Dijkstra with a bucket queue (Dial): edge weights are 10 and 14, so a ring of 15
    // buckets indexed by distance modulo 15 holds every tentative distance in flight.
    const RING: usize = 15;
    let mut dist = vec![u32::MAX; n];
    let mut buckets: [Vec<u32>; RING] = Default::default();
    let mut pending = 0usize;
    for (i, d) in dist.iter_mut().enumerate() {
        let p = sky.piece[i];
        if p != NONE && proj(i, sky.pieces[p as usize].direction) == min_proj[p as usize] {
            *d = 0;
            buckets[0].push(i as u32);
            pending += 1;
        }
    }
    let same = |i: usize, j: usize| sky.piece[j] == sky.piece[i];
    let mut d = 0u32;
    while pending > 0 {
        let slot = d as usize % RING;
        while let Some(i) = buckets[slot].pop() {
            pending -= 1;
            let i = i as usize;
            if dist[i] != d {
                continue;
            }
            let (ix, iy) = ((i % nx) as isize, (i / nx) as isize);
            for (dx, dy) in [
                (1, 0),
                (-1, 0),
                (0, 1),
                (0, -1),
                (1, 1),
                (1, -1),
                (-1, 1),
                (-1, -1),
            ] {
                let (jx, jy) = (ix + dx, iy + dy);
                if jx < 0 || jy < 0 || jx >= nx as isize || jy >= ny as isize {
                    continue;
                }
                let j = jy as usize * nx + jx as usize;
                if !same(i, j) {
                    continue;
                }
                let diagonal = dx != 0 && dy != 0;
                if diagonal {
                    let a = iy as usize * nx + jx as usize;
                    let b = jy as usize * nx + ix as usize;
                    if !same(i, a) || !same(i, b) {
                        continue;
                    }
                }
                let nd = d + if diagonal { 14 } else { 10 };
                if nd < dist[j] {
                    dist[j] = nd;
                    buckets[nd as usize % RING].push(j as u32);
                    pending += 1;
                }
            }
        }
        d += 1;
    }
    dist
}

/// Cuts the skyroads of one floor into segments.
#[allow(clippy::too_many_arguments)]
pub fn cut(
    sky: &FloorSkyroads,
    psi: &[f64],
    n1: Direction,
    nx: usize,
    ny: usize,
    cell_m: f64,
    segment_length_m: f64,
    min_width_m: f64,
) -> FloorSegments {
    let n = nx * ny;
    let dist = upstream_distance(sky, nx, ny);
    let to_m = |d: u32| f64::from(d) / 10.0 * cell_m;
    let slab = |d: u32| (to_m(d) / segment_length_m).floor() as u32;
    // Label cells by (piece, slab).
    let mut max_slab = vec![0u32; sky.pieces.len()];
    for i in 0..n {
        if sky.piece[i] != NONE {
            let m = &mut max_slab[sky.piece[i] as usize];
            *m = (*m).max(slab(dist[i]));
        }
    }
    let mut offset = Vec::with_capacity(max_slab.len());
    let mut acc = 0u32;
    for m in &max_slab {
        offset.push(acc);
        acc += m + 1;
    }
    let key: Vec<u32> = (0..n)
        .map(|i| match sky.piece[i] {
            NONE => NONE,
            p => offset[p as usize] + slab(dist[i]),
        })
        .collect();
    let (raw, _) = components(&key, nx, ny);
    let raw_count = raw
        .iter()
        .filter(|&&r| r != NONE)
        .max()
        .map_or(0, |&m| m + 1) as usize;
    let mut sizes = vec![0u32; raw_count];
    for &r in &raw {
        if r != NONE {
            sizes[r as usize] += 1;
        }
    }
    // Shared boundary between raw parts of the same piece.
    let mut shared: HashMap<(u32, u32), u32> = HashMap::new();
    for iy in 0..ny {
        for ix in 0..nx {
            let i = iy * nx + ix;
            if raw[i] == NONE {
                continue;
            }
            for j in [(ix + 1 < nx).then(|| i + 1), (iy + 1 < ny).then(|| i + nx)]
                .into_iter()
                .flatten()
            {
                if raw[j] != NONE && raw[j] != raw[i] && sky.piece[j] == sky.piece[i] {
                    let k = (raw[i].min(raw[j]), raw[i].max(raw[j]));
                    *shared.entry(k).or_default() += 1;
                }
            }
        }
    }
    let cells_per_len = segment_length_m / cell_m;
    let cells_per_width = (min_width_m / cell_m).max(1.0);
    let small = (0.5 * cells_per_len * cells_per_width).round().max(2.0) as u32;
    let mut uf = UnionFind::new(raw_count, sizes);
    let mut pairs: Vec<((u32, u32), u32)> = shared.into_iter().collect();
    pairs.sort_unstable();
    for _ in 0..16 {
        let mut best: HashMap<u32, (u32, u32)> = HashMap::new();
        for &((a, b), c) in &pairs {
            let (ra, rb) = (uf.find(a), uf.find(b));
            if ra == rb {
                continue;
            }
            for (s, t) in [(ra, rb), (rb, ra)] {
                if uf.size[s as usize] < small {
                    let e = best.entry(s).or_insert((t, 0));
                    if c > e.1 || (c == e.1 && t < e.0) {
                        *e = (t, c);
                    }
                }
            }
        }
        if best.is_empty() {
            break;
        }
        let mut order: Vec<(u32, u32)> = best.into_iter().map(|(s, (t, _))| (s, t)).collect();
        order.sort_unstable_by_key(|&(s, _)| (uf.size[s as usize], s));
        for (s, t) in order {
            if uf.find(s) == s && uf.size[s as usize] < small {
                uf.union_into(s, t);
            }
        }
    }
    // Final segments: per root, stats; ids sorted by (piece, order).
    // Sums first (centre and order), divided by the cell count below.
    let mut stats: Vec<Option<SegmentInfo>> = vec![None; raw_count];
    let outflow = |i: usize, d: Direction| match d {
        Direction::PlusX => i % nx == nx - 1,
        Direction::MinusX => i % nx == 0,
        Direction::PlusY => i / nx == ny - 1,
        Direction::MinusY => i / nx == 0,
    };
    let mut root = vec![NONE; n];
    for i in 0..n {
        if raw[i] == NONE {
            continue;
        }
        let r = uf.find(raw[i]);
        root[i] = r;
        let p = sky.piece[i];
        let e = stats[r as usize].get_or_insert(SegmentInfo {
            piece: p,
            cells: 0,
            center: [0.0; 2],
            order: 0.0,
            at_outflow: false,
        });
        e.cells += 1;
        e.center[0] += ((i % nx) as f64 + 0.5) * cell_m;
        e.center[1] += ((i / nx) as f64 + 0.5) * cell_m;
        e.order += to_m(dist[i]);
        e.at_outflow |= outflow(i, sky.pieces[p as usize].direction);
    }
    let mut list: Vec<(u32, SegmentInfo)> = stats
        .into_iter()
        .enumerate()
        .filter_map(|(r, st)| st.map(|st| (r as u32, st)))
        .map(|(r, mut st)| {
            let c = f64::from(st.cells);
            st.center = [st.center[0] / c, st.center[1] / c];
            st.order /= c;
            (r, st)
        })
        .collect();
    list.sort_by(|a, b| {
        (a.1.piece, a.1.order, a.0)
            .partial_cmp(&(b.1.piece, b.1.order, b.0))
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    let mut id_of = vec![NONE; raw_count];
    for (k, (r, _)) in list.iter().enumerate() {
        id_of[*r as usize] = k as u32;
    }
    let seg: Vec<u32> = root
        .iter()
        .map(|&r| if r == NONE { NONE } else { id_of[r as usize] })
        .collect();
    let segments: Vec<SegmentInfo> = list.into_iter().map(|(_, s)| s).collect();
    let edges = orient_edges(sky, &seg, &segments, psi, n1, nx, ny);
    FloorSegments {
        seg,
        segments,
        edges,
    }
}
