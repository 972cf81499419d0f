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
//!
//! With [`Lanes`], a slab part that is several lanes wide is also cut across the flow into
//! stream tubes, and lanes of one slab part are never joined to each other.

use std::collections::HashMap;

use skyroad_shared::Direction;

use super::grid::Geometry;
use super::skyroads::{components, FloorSkyroads, NONE};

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
    /// Skyroads with at least one slab cut into lanes.
    pub laned_skyroads: usize,
    /// The most lanes side by side in one slab (1 without lanes).
    pub max_lanes: u32,
}

/// Lanes: skyroads cut across their flow as well as along it (city `skyroads.lane_width_m`).
///
/// Each slab part (a connected piece of one skyroad between two cuts along the flow) whose
/// mean width (area over length along the flow) is at least two lane widths is cut into `k`
/// lanes, `k` that width over `width_m` rounded down: stream tubes of equal area, the part's
/// cells in psi order cut into `k` equal runs. Lane boundaries are streamlines, so a UAS in a
/// lane follows the flow, and each lane is on average between one and two lane widths wide
/// (the skyroad itself is at least the minimum width everywhere). Lanes of one slab part lie
/// side by side: no edge joins them (no lateral move on a floor); a lane leads to the
/// segments of the next slab it touches, and several lanes can lead into one where the
/// skyroad narrows.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lanes {
    /// Target lane width, metres (at least the minimum width).
    pub width_m: f64,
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
    slab_part: Option<&[u32]>,
) -> HashMap<(u32, u32), f64> {
    // Segments of one slab part (side by side lanes) are never joined.
    let lateral = |a: u32, b: u32| slab_part.is_some_and(|p| p[a as usize] == p[b as usize]);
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
                if b == NONE || b == a || sky.piece[j] != sky.piece[i] || lateral(a, b) {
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
    (nx, ny): (usize, usize),
    slab_part: Option<&[u32]>,
) -> Vec<(u32, u32)> {
    let flux = face_fluxes(sky, seg, psi, n1, nx, ny, slab_part);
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

/// How skyroads are cut (the city's `skyroads` settings).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cutting {
    /// Target segment length along the flow, metres.
    pub segment_length_m: f64,
    /// Minimum skyroad width, metres.
    pub min_width_m: f64,
    /// Lanes across wide skyroads, if any.
    pub lanes: Option<Lanes>,
}

impl SegmentInfo {
    /// The start of a segment's sums ([`SegmentInfo::add`], [`numbered`]).
    fn sums(piece: u32) -> Self {
        Self {
            piece,
            cells: 0,
            center: [0.0; 2],
            order: 0.0,
            at_outflow: false,
        }
    }

    /// Adds `cells` cells with this mean centre and order to the sums.
    fn add(&mut self, cells: u32, center: [f64; 2], order: f64, at_outflow: bool) {
        let c = f64::from(cells);
        self.cells += cells;
        self.center[0] += center[0] * c;
        self.center[1] += center[1] * c;
        self.order += order * c;
        self.at_outflow |= at_outflow;
    }
}

/// Segments from per-root sums ([`SegmentInfo::add`]): the means, listed by (skyroad, order,
/// root), each with its root; and per root its new id ([`NONE`] for roots without cells).
fn numbered(sums: Vec<Option<SegmentInfo>>) -> (Vec<(u32, SegmentInfo)>, Vec<u32>) {
    let mut id_of = vec![NONE; sums.len()];
    let mut list: Vec<(u32, SegmentInfo)> = sums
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
    for (k, (r, _)) in list.iter().enumerate() {
        id_of[*r as usize] = k as u32;
    }
    (list, id_of)
}

impl FloorSegments {
    /// Merges segments: `into[s]` is the segment `s` joins (`s` itself to stay). Each target
    /// must stay (`into[into[s]] == into[s]`), be of the same skyroad and touch `s` (an edge
    /// joins them), so a merged segment is connected and the cells stay covered. Centres and
    /// orders become the cell-weighted means, ids are renumbered in (skyroad, order) order,
    /// and the edges follow (an edge inside a merged segment disappears).
    pub fn merge(&mut self, into: &[u32]) {
        debug_assert_eq!(into.len(), self.segments.len());
        let mut merged: Vec<Option<SegmentInfo>> = vec![None; self.segments.len()];
        for (s, info) in self.segments.iter().enumerate() {
            merged[into[s] as usize]
                .get_or_insert(SegmentInfo::sums(info.piece))
                .add(info.cells, info.center, info.order, info.at_outflow);
        }
        let (list, id_of) = numbered(merged);
        let new = |s: u32| id_of[into[s as usize] as usize];
        for c in &mut self.seg {
            if *c != NONE {
                *c = new(*c);
            }
        }
        let mut edges: Vec<(u32, u32)> = self
            .edges
            .iter()
            .map(|&(a, b)| (new(a), new(b)))
            .filter(|(a, b)| a != b)
            .collect();
        edges.sort_unstable();
        edges.dedup();
        self.edges = edges;
        self.segments = list.into_iter().map(|(_, m)| m).collect();
    }
}

/// Cuts the skyroads of one floor into segments.
pub fn cut(
    sky: &FloorSkyroads,
    psi: &[f64],
    n1: Direction,
    grid: Geometry,
    cutting: &Cutting,
) -> FloorSegments {
    let Geometry { nx, ny, cell_m } = grid;
    let Cutting {
        segment_length_m,
        min_width_m,
        lanes,
    } = *cutting;
    let n = grid.cells();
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
    let (mut raw, mut raw_keys) = components(&key, nx, ny);
    // With lanes, each slab part is cut again by lane; `slab_part_of_raw` keeps, per new
    // part, the slab part it came from.
    let mut slab_part_of_raw: Option<Vec<u32>> = None;
    let (mut laned_skyroads, mut max_lanes) = (0, 1);
    if let Some(l) = lanes {
        let split = split_lanes(sky, &raw, raw_keys.len(), &dist, psi, cell_m, l);
        laned_skyroads = split.laned_skyroads;
        max_lanes = split.max_lanes;
        if split.laned_skyroads > 0 {
            // Lane `g` of slab part `r` is key `first[r] + g`; `part_of[key]` is `r`. At most
            // one key a cell, so no overflow.
            let mut first = Vec::with_capacity(split.lanes.len());
            let mut part_of = Vec::new();
            for (r, &k) in split.lanes.iter().enumerate() {
                first.push(part_of.len() as u32);
                part_of.extend(std::iter::repeat_n(r as u32, k as usize));
            }
            let key: Vec<u32> = (0..n)
                .map(|i| match raw[i] {
                    NONE => NONE,
                    r => first[r as usize] + split.group[i],
                })
                .collect();
            let (lane_raw, lane_keys) = components(&key, nx, ny);
            slab_part_of_raw = Some(lane_keys.iter().map(|&k| part_of[k as usize]).collect());
            raw = lane_raw;
            raw_keys = lane_keys;
        }
    }
    let raw_count = raw_keys.len();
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
    // Sums first (centre and order), divided by the cell count in `numbered`.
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
        stats[r as usize].get_or_insert(SegmentInfo::sums(p)).add(
            1,
            [
                ((i % nx) as f64 + 0.5) * cell_m,
                ((i / nx) as f64 + 0.5) * cell_m,
            ],
            to_m(dist[i]),
            outflow(i, sky.pieces[p as usize].direction),
        );
    }
    let (list, id_of) = numbered(stats);
    let seg: Vec<u32> = root
        .iter()
        .map(|&r| if r == NONE { NONE } else { id_of[r as usize] })
        .collect();
    // A segment's slab part is its root part's (the largest it absorbed).
    let slab_part: Option<Vec<u32>> =
        slab_part_of_raw.map(|of| list.iter().map(|(r, _)| of[*r as usize]).collect());
    let segments: Vec<SegmentInfo> = list.into_iter().map(|(_, s)| s).collect();
    let edges = orient_edges(
        sky,
        &seg,
        &segments,
        psi,
        n1,
        (nx, ny),
        slab_part.as_deref(),
    );
    FloorSegments {
        seg,
        segments,
        edges,
        laned_skyroads,
        max_lanes,
    }
}

/// What [`split_lanes`] decided.
struct LaneSplit {
    /// Per cell, its lane in its slab part.
    group: Vec<u32>,
    /// Per slab part, its lanes (1 if it is not cut).
    lanes: Vec<u32>,
    /// Skyroads with a slab of more than one lane.
    laned_skyroads: usize,
    /// The most lanes of one slab.
    max_lanes: u32,
}

/// The lanes of every slab part (see [`Lanes`]).
fn split_lanes(
    sky: &FloorSkyroads,
    part: &[u32],
    parts: usize,
    dist: &[u32],
    psi: &[f64],
    cell_m: f64,
    l: Lanes,
) -> LaneSplit {
    let n = part.len();
    // The cells of each part, by counting sort.
    let mut start = vec![0u32; parts + 1];
    for &r in part.iter().filter(|&&r| r != NONE) {
        start[r as usize + 1] += 1;
    }
    for r in 0..parts {
        start[r + 1] += start[r];
    }
    let mut fill = start.clone();
    let mut cells = vec![0u32; start[parts] as usize];
    for (i, &r) in part.iter().enumerate() {
        if r != NONE {
            let f = &mut fill[r as usize];
            cells[*f as usize] = i as u32;
            *f += 1;
        }
    }
    let mut group = vec![0u32; n];
    let mut lanes = vec![1u32; parts];
    let mut laned = vec![false; sky.pieces.len()];
    let mut max_lanes = 1;
    for r in 0..parts {
        let mine = &mut cells[start[r] as usize..start[r + 1] as usize];
        let Some(&first) = mine.first() else {
            continue;
        };
        // Mean width: area over length along the flow (the spread of the distance from the
        // skyroad's upstream end, plus one cell).
        let (lo, hi) = mine.iter().fold((u32::MAX, 0), |(lo, hi), &i| {
            (lo.min(dist[i as usize]), hi.max(dist[i as usize]))
        });
        let length_m = f64::from(hi - lo) / 10.0 * cell_m + cell_m;
        let width_m = mine.len() as f64 * cell_m * cell_m / length_m;
        let k = (width_m / l.width_m).floor().min(mine.len() as f64);
        if k < 2.0 {
            continue;
        }
        let k = k as u32;
        lanes[r] = k;
        laned[sky.piece[first as usize] as usize] = true;
        max_lanes = max_lanes.max(k);
        // k stream tubes of equal area: the cells in psi order, cut into k equal runs.
        mine.sort_unstable_by(|&a, &b| psi[a as usize].total_cmp(&psi[b as usize]).then(a.cmp(&b)));
        let m = mine.len() as u64;
        for (rank, &i) in mine.iter().enumerate() {
            group[i as usize] = (rank as u64 * u64::from(k) / m) as u32;
        }
    }
    LaneSplit {
        group,
        lanes,
        laned_skyroads: laned.iter().filter(|&&x| x).count(),
        max_lanes,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::generate::skyroads::Piece;

    /// One straight skyroad along +x filling an `nx` x `ny` floor, psi rising with y.
    fn straight(nx: usize, ny: usize) -> (FloorSkyroads, Vec<f64>) {
        let n = nx * ny;
        let sky = FloorSkyroads {
            band: vec![0; n],
            piece: vec![0; n],
            pieces: vec![Piece {
                band: 0,
                direction: Direction::PlusX,
                cells: n,
                min_width_m: ny as f64,
            }],
            levels: Vec::new(),
            merged_levels: 0,
            keep_in: n,
            narrow_cells: 0,
            dead_cells: 0,
            min_width_m: ny as f64,
        };
        let psi = (0..n)
            .map(|i| ((i / nx) as f64 + 0.5) / ny as f64)
            .collect();
        (sky, psi)
    }

    /// 60 x 20 cells of 1 m.
    const GRID: Geometry = Geometry {
        nx: 60,
        ny: 20,
        cell_m: 1.0,
    };

    /// Segments of 10 m, skyroads at least 2 m wide.
    fn cutting(lanes: Option<Lanes>) -> Cutting {
        Cutting {
            segment_length_m: 10.0,
            min_width_m: 2.0,
            lanes,
        }
    }

    #[test]
    fn lanes_cut_a_wide_skyroad_into_a_grid_with_edges_only_downstream() {
        // 60 x 20 cells of 1 m, segments of 10 m, lanes of 4 m: 6 slabs of 5 lanes.
        let (sky, psi) = straight(60, 20);
        let cut_with = |lanes| cut(&sky, &psi, Direction::PlusX, GRID, &cutting(lanes));
        let plain = cut_with(None);
        assert_eq!(plain.segments.len(), 6);
        assert_eq!(plain.edges, (0..5).map(|s| (s, s + 1)).collect::<Vec<_>>());
        assert_eq!((plain.laned_skyroads, plain.max_lanes), (0, 1));

        let laned = cut_with(Some(Lanes { width_m: 4.0 }));
        assert_eq!((laned.laned_skyroads, laned.max_lanes), (1, 5));
        assert_eq!(laned.segments.len(), 30);
        // Every segment is one lane of one slab: 10 x 4 cells, a rectangle.
        let at = |x: usize, y: usize| laned.seg[y * 60 + x];
        for s in &laned.segments {
            assert_eq!(s.cells, 40);
        }
        for y in 0..20 {
            for x in 0..60 {
                assert_eq!(at(x, y), at(x / 10 * 10, y / 4 * 4), "cell ({x}, {y})");
            }
        }
        // Each lane leads to the same lane of the next slab, and nowhere else: no edge joins
        // lanes side by side.
        let mut expected: Vec<(u32, u32)> = Vec::new();
        for slab in 0..5 {
            for lane in 0..5 {
                let (x, y) = (slab * 10, lane * 4);
                expected.push((at(x, y), at(x + 10, y)));
            }
        }
        expected.sort_unstable();
        assert_eq!(laned.edges, expected);
    }

    #[test]
    fn a_skyroad_narrower_than_two_lanes_is_not_cut_across() {
        let (sky, psi) = straight(60, 20);
        // 20 m of skyroad holds one 12 m lane, not two.
        let f = cut(
            &sky,
            &psi,
            Direction::PlusX,
            GRID,
            &cutting(Some(Lanes { width_m: 12.0 })),
        );
        let plain = cut(&sky, &psi, Direction::PlusX, GRID, &cutting(None));
        assert_eq!(f.seg, plain.seg);
        assert_eq!(f.edges, plain.edges);
        assert_eq!((f.laned_skyroads, f.max_lanes), (0, 1));
    }
}
