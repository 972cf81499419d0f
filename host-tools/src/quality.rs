//! How good a floor's airspace is, in the figures a user compares two settings of a city by
//! (issue "Skyroad layout"): per floor, how much of it one skyroad holds, how much flows against
//! the floor's nominal direction, how many buildings lie *between* skyroads rather than inside
//! one that forks around them, and the coverage; over the graph, how direct shortest paths are
//! and how often they change floor, and whether any passing zone carries a UAS backwards.
//!
//! The layout figures need only per-cell arrays (a keep-out zone map and a skyroad map), so the
//! build computes them on its own fields and `inspect --city` on a `graph.bin` and the city's
//! keep-out, and both give the same numbers.

use std::cmp::Reverse;
use std::collections::{BinaryHeap, HashMap};

use rand::{Rng, SeedableRng};
use serde::Serialize;
use skyroad_shared::Direction;

use crate::generate::grid::NONE;

/// Keep-in cells within this many cells (centre to centre) of a zone are its rim.
pub const RIM_CELLS: f64 = 4.0;
/// A zone lies between two skyroads when a second skyroad holds at least this share of its rim.
pub const SECOND_SHARE: f64 = 0.2;
/// Pairs for the route figures are at least this far apart (centre to centre), metres.
pub const MIN_PAIR_M: f64 = 100.0;

/// One floor's layout figures.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct FloorLayout {
    /// Skyroads on the floor.
    pub skyroads: usize,
    /// Share of the floor's skyroad cells in its largest skyroad (1: one band, one way).
    pub largest_share: f64,
    /// Share of the floor's skyroad cells flowing against its nominal direction.
    pub against_share: f64,
    /// Keep-out zones that do not touch the outer boundary.
    pub interior_zones: usize,
    /// Of those, zones a second skyroad holds at least [`SECOND_SHARE`] of the rim of.
    pub zones_between: usize,
    /// Keep-in cells.
    pub keep_in: usize,
    /// Keep-in cells in a skyroad.
    pub covered: usize,
}

impl FloorLayout {
    /// Share of the keep-in cells in a skyroad.
    pub fn coverage(&self) -> f64 {
        ratio(self.covered, self.keep_in)
    }

    /// Share of the interior zones that lie between two skyroads (1 when there are none).
    pub fn between_share(&self) -> f64 {
        if self.interior_zones == 0 {
            1.0
        } else {
            ratio(self.zones_between, self.interior_zones)
        }
    }
}

fn ratio(a: usize, b: usize) -> f64 {
    if b == 0 {
        0.0
    } else {
        a as f64 / b as f64
    }
}

/// The layout figures of one floor of `nx * ny` cells. `zone`: 0 keep-in, `k > 0` keep-out zone
/// `k` (4-connected). `road`: per cell its skyroad or [`NONE`]; `against(road)` whether that
/// skyroad flows against the floor's nominal direction.
pub fn floor_layout(
    nx: usize,
    ny: usize,
    zone: &[u32],
    road: &[u32],
    against: impl Fn(u32) -> bool,
) -> FloorLayout {
    let mut size: HashMap<u32, usize> = HashMap::new();
    let mut keep_in = 0;
    for (&z, &r) in zone.iter().zip(road) {
        keep_in += usize::from(z == 0);
        if r != NONE {
            *size.entry(r).or_default() += 1;
        }
    }
    let covered: usize = size.values().sum();
    let largest = size.values().copied().max().unwrap_or(0);
    let against_cells: usize = size
        .iter()
        .filter(|(&r, _)| against(r))
        .map(|(_, &n)| n)
        .sum();
    let zones = zone.iter().copied().max().unwrap_or(0) as usize;
    let mut touches_edge = vec![false; zones + 1];
    for ix in 0..nx {
        touches_edge[zone[ix] as usize] = true;
        touches_edge[zone[(ny - 1) * nx + ix] as usize] = true;
    }
    for iy in 0..ny {
        touches_edge[zone[iy * nx] as usize] = true;
        touches_edge[zone[iy * nx + nx - 1] as usize] = true;
    }
    // Each keep-in cell counts once in the rim of every zone within RIM_CELLS of it, with its
    // skyroad (or none).
    let r = RIM_CELLS.floor() as isize;
    let offsets: Vec<(isize, isize)> = (-r..=r)
        .flat_map(|dy| (-r..=r).map(move |dx| (dx, dy)))
        .filter(|&(dx, dy)| ((dx * dx + dy * dy) as f64) <= RIM_CELLS * RIM_CELLS)
        .collect();
    let mut rim = vec![0usize; zones + 1];
    let mut rim_roads: HashMap<(u32, u32), usize> = HashMap::new();
    let mut near: Vec<u32> = Vec::new();
    for iy in 0..ny as isize {
        for ix in 0..nx as isize {
            let i = iy as usize * nx + ix as usize;
            if zone[i] != 0 {
                continue;
            }
            near.clear();
            for &(dx, dy) in &offsets {
                let (x, y) = (ix + dx, iy + dy);
                if x < 0 || y < 0 || x >= nx as isize || y >= ny as isize {
                    continue;
                }
                let z = zone[y as usize * nx + x as usize];
                if z != 0 && !touches_edge[z as usize] && !near.contains(&z) {
                    near.push(z);
                }
            }
            for &z in &near {
                rim[z as usize] += 1;
                if road[i] != NONE {
                    *rim_roads.entry((z, road[i])).or_default() += 1;
                }
            }
        }
    }
    let mut first_two = vec![(0usize, 0usize); zones + 1];
    for (&(z, _), &n) in &rim_roads {
        let t = &mut first_two[z as usize];
        if n > t.0 {
            *t = (n, t.0);
        } else if n > t.1 {
            t.1 = n;
        }
    }
    let present: Vec<bool> = {
        let mut p = vec![false; zones + 1];
        for &z in zone {
            p[z as usize] = true;
        }
        p
    };
    let interior: Vec<usize> = (1..=zones)
        .filter(|&z| present[z] && !touches_edge[z])
        .collect();
    let zones_between = interior
        .iter()
        .filter(|&&z| rim[z] > 0 && first_two[z].1 as f64 >= SECOND_SHARE * rim[z] as f64)
        .count();
    FloorLayout {
        skyroads: size.len(),
        largest_share: ratio(largest, covered),
        against_share: ratio(against_cells, covered),
        interior_zones: interior.len(),
        zones_between,
        keep_in,
        covered,
    }
}

/// The graph as the route figures need it.
#[derive(Clone)]
pub struct RouteGraph {
    /// Per segment, its centre (metres; z the floor's altitude).
    pub center: Vec<[f64; 3]>,
    /// Per segment, its floor.
    pub floor: Vec<u16>,
    /// Per segment, its direction.
    pub direction: Vec<Direction>,
    /// Per segment, its strongly connected component.
    pub component: Vec<u32>,
    /// CSR row starts.
    pub offsets: Vec<u32>,
    /// CSR targets.
    pub targets: Vec<u32>,
    /// How a hop between floors is costed.
    pub hop_cost: HopCost,
}

/// How the route figures cost a hop (an edge between floors). Along a floor every model costs
/// an edge as the distance between the two centres.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum HopCost {
    /// The distance between the two centres: the paper's Eq. 6 taken literally, what graph
    /// formats up to 5 priced routes with. A what-if: a hop between overlapping segments then
    /// carries the UAS sideways for free, the climb hidden inside the hypotenuse.
    Centre,
    /// The horizontal distance between the centres plus the climb: sideways motion as in
    /// `centre`, the climb paid in full.
    Climb,
    /// As flown, the firmware's route metric (`skyroad_firmware::astar::metric`): along the
    /// segment left (the floor's x or y), the climb, along the segment entered; a hop is a
    /// climb or a descent where the two segments overlap, the motion inside each segment
    /// along its direction (the floors' axes). Never less than `centre`, so A* with the
    /// paper's heuristic stays optimal under it.
    #[default]
    Axes,
}

impl RouteGraph {
    /// The graph of these segment records and CSR edges.
    pub fn new(segments: &[skyroad_shared::Segment], offsets: Vec<u32>, targets: Vec<u32>) -> Self {
        RouteGraph {
            center: segments.iter().map(|s| s.center.map(f64::from)).collect(),
            floor: segments.iter().map(|s| s.floor).collect(),
            direction: segments.iter().map(|s| s.direction).collect(),
            component: segments.iter().map(|s| s.component).collect(),
            offsets,
            targets,
            hop_cost: HopCost::Axes,
        }
    }

    /// The graph of a validated `graph.bin`.
    pub fn of_view(g: &skyroad_shared::GraphView<'_>) -> Self {
        let n = g.segment_count();
        let segs: Vec<_> = (0..n).filter_map(|s| g.segment(s)).collect();
        let mut offsets = vec![0u32];
        let mut targets = Vec::new();
        for s in 0..n {
            targets.extend(g.successors(s));
            offsets.push(targets.len() as u32);
        }
        Self::new(&segs, offsets, targets)
    }
}

/// The graph renumbered for the route searches: segments sorted by where they are (a Morton
/// order of their centres on a grid of [`SEARCH_TILE_M`], then by floor), so that a search's
/// neighbours, on the floors above and below too, lie close in memory. On a 1024 x 1024-cell
/// city the segment numbering (floor by floor) put every hop a floor's worth of segments
/// away, and the searches waited on memory. The searches pop in the order the segments'
/// own numbers give (ties broken by them), so the paths are those of the graph as numbered.
struct Search {
    /// Old number to new.
    rank: Vec<u32>,
    /// New number to old.
    order: Vec<u32>,
    offsets: Vec<u32>,
    targets: Vec<u32>,
    /// Per edge, its cost ([`RouteGraph::cost`]).
    cost: Vec<f64>,
    /// Per segment (new numbers), its floor.
    floor: Vec<u16>,
}

/// The tile of the route searches' memory order, metres.
const SEARCH_TILE_M: f64 = 16.0;

impl Search {
    fn new(g: &RouteGraph) -> Self {
        let n = g.len();
        let (x0, y0) = g
            .center
            .iter()
            .fold((f64::INFINITY, f64::INFINITY), |(x, y), c| {
                (x.min(c[0]), y.min(c[1]))
            });
        // Bits of x and y interleaved (x in the even bits).
        let spread = |v: u32| {
            let mut v = u64::from(v);
            v = (v | (v << 16)) & 0x0000_FFFF_0000_FFFF;
            v = (v | (v << 8)) & 0x00FF_00FF_00FF_00FF;
            v = (v | (v << 4)) & 0x0F0F_0F0F_0F0F_0F0F;
            v = (v | (v << 2)) & 0x3333_3333_3333_3333;
            (v | (v << 1)) & 0x5555_5555_5555_5555
        };
        // `as` saturates: a city wider than 2^32 tiles only loses locality.
        let tile = |v: f64| (v / SEARCH_TILE_M) as u32;
        let mut order: Vec<u32> = (0..n as u32).collect();
        order.sort_by_key(|&s| {
            let c = g.center[s as usize];
            let code = spread(tile(c[0] - x0)) | (spread(tile(c[1] - y0)) << 1);
            (code, g.floor[s as usize], s)
        });
        let mut rank = vec![0u32; n];
        for (new, &old) in order.iter().enumerate() {
            rank[old as usize] = new as u32;
        }
        let mut offsets = Vec::with_capacity(n + 1);
        let mut targets = Vec::with_capacity(g.targets.len());
        let mut cost = Vec::with_capacity(g.targets.len());
        offsets.push(0);
        for &old in &order {
            let a = old as usize;
            for &b in g.successors(a) {
                targets.push(rank[b as usize]);
                cost.push(g.cost(a, b as usize));
            }
            offsets.push(targets.len() as u32);
        }
        let floor = order.iter().map(|&s| g.floor[s as usize]).collect();
        Search {
            rank,
            order,
            offsets,
            targets,
            cost,
            floor,
        }
    }

    /// Shortest distances (as [`RouteGraph::cost`] costs the edges) from `s`, and
    /// each segment's predecessor on a shortest path, until every one of `goals` is settled
    /// (`s` and `goals` in the graph's numbers; what comes back in the new ones).
    fn dijkstra(&self, s: usize, goals: &[usize]) -> (Vec<f64>, Vec<u32>) {
        let n = self.rank.len();
        let mut dist = vec![f64::INFINITY; n];
        let mut pred = vec![NONE; n];
        let mut wanted = vec![false; n];
        let mut left = 0;
        for &g in goals {
            let g = self.rank[g] as usize;
            if !wanted[g] {
                wanted[g] = true;
                left += 1;
            }
        }
        // Distances are finite and not negative, so their bits order as they do; ties go
        // to the lower old number, as in a search of the graph as numbered.
        let mut heap = BinaryHeap::new();
        let s = self.rank[s] as usize;
        dist[s] = 0.0;
        heap.push(Reverse((0.0f64.to_bits(), self.order[s], s as u32)));
        while let Some(Reverse((d, _, a))) = heap.pop() {
            let (d, a) = (f64::from_bits(d), a as usize);
            if d > dist[a] {
                continue;
            }
            if wanted[a] {
                wanted[a] = false;
                left -= 1;
                if left == 0 {
                    break;
                }
            }
            let edges = self.offsets[a] as usize..self.offsets[a + 1] as usize;
            for (&b, &c) in self.targets[edges.clone()].iter().zip(&self.cost[edges]) {
                let nd = d + c;
                if nd < dist[b as usize] {
                    dist[b as usize] = nd;
                    pred[b as usize] = a as u32;
                    heap.push(Reverse((nd.to_bits(), self.order[b as usize], b)));
                }
            }
        }
        (dist, pred)
    }
}

/// Route figures over a fixed-seed sample of pairs.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Routes {
    /// Pairs measured (start and goal in one component, at least [`MIN_PAIR_M`] apart).
    pub pairs: usize,
    /// How the hops were costed.
    pub hop_cost: HopCost,
    /// Median over the pairs of the shortest path's length over the straight line between
    /// the two centres.
    pub median_detour: f64,
    /// 90th percentile of the same.
    pub p90_detour: f64,
    /// Median over the pairs of the shortest path's length over the L1 bound, `|dx| + |dy| +
    /// |dz|` between the two centres (what a route along the grid's axes cannot beat).
    pub median_over_l1: f64,
    /// 90th percentile of the same.
    pub p90_over_l1: f64,
    /// Share of the moves on those paths that change floor.
    pub floor_change_share: f64,
    /// Vertical edges (passing zones).
    pub hops: usize,
    /// The most a hop carries a UAS against the direction of the segment it leaves, metres
    /// (horizontal, centre to centre).
    pub max_backward_hop_m: f64,
    /// Hops that carry a UAS backwards by more than half a segment (`None` when the segment
    /// length is not known: `inspect` without `--city`).
    pub backward_hops: Option<usize>,
}

/// Sources drawn for the route figures; each is searched once (Dijkstra to every segment).
pub const ROUTE_SOURCES: usize = 64;
/// Goals drawn per source.
pub const GOALS_PER_SOURCE: usize = 8;

impl RouteGraph {
    fn len(&self) -> usize {
        self.center.len()
    }

    /// The straight line between the two centres.
    fn dist(&self, a: usize, b: usize) -> f64 {
        let (p, q) = (self.center[a], self.center[b]);
        ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt()
    }

    /// The L1 bound between the two centres, `|dx| + |dy| + |dz|`.
    fn l1(&self, a: usize, b: usize) -> f64 {
        let (p, q) = (self.center[a], self.center[b]);
        (p[0] - q[0]).abs() + (p[1] - q[1]).abs() + (p[2] - q[2]).abs()
    }

    /// The cost of the edge `a -> b` under [`RouteGraph::hop_cost`].
    fn cost(&self, a: usize, b: usize) -> f64 {
        let (p, q) = (self.center[a], self.center[b]);
        let (dx, dy, dz) = (
            (p[0] - q[0]).abs(),
            (p[1] - q[1]).abs(),
            (p[2] - q[2]).abs(),
        );
        match self.hop_cost {
            _ if self.floor[a] == self.floor[b] => self.dist(a, b),
            HopCost::Centre => self.dist(a, b),
            HopCost::Climb => dx.hypot(dy) + dz,
            HopCost::Axes => dx + dy + dz,
        }
    }

    fn successors(&self, a: usize) -> &[u32] {
        &self.targets[self.offsets[a] as usize..self.offsets[a + 1] as usize]
    }

    /// How far the hop `a -> b` carries a UAS against `a`'s direction, metres.
    pub fn backward(&self, a: usize, b: usize) -> f64 {
        let d = self.direction[a].vector();
        let (p, q) = (self.center[a], self.center[b]);
        -((q[0] - p[0]) * f64::from(d[0]) + (q[1] - p[1]) * f64::from(d[1]))
    }

    /// The same graph, its hops costed by `hop_cost`.
    pub fn with_hop_cost(mut self, hop_cost: HopCost) -> Self {
        self.hop_cost = hop_cost;
        self
    }

    /// The route figures: [`ROUTE_SOURCES`] x [`GOALS_PER_SOURCE`] pairs drawn with `seed`.
    pub fn routes(&self, seed: u64, half_segment_m: Option<f64>) -> Routes {
        let n = self.len();
        let mut hops = 0;
        let mut max_back = 0.0f64;
        let mut backward_hops = 0;
        for a in 0..n {
            for &b in self.successors(a) {
                if self.floor[b as usize] != self.floor[a] {
                    hops += 1;
                    let back = self.backward(a, b as usize);
                    max_back = max_back.max(back);
                    backward_hops += usize::from(half_segment_m.is_some_and(|h| back > h + 1e-6));
                }
            }
        }
        // The pairs are drawn first (so the figures do not depend on thread timing), then
        // each source is searched once, until its goals are settled, in parallel.
        let mut draws: Vec<(usize, Vec<usize>)> = Vec::new();
        if n >= 2 {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let mut by_component: HashMap<u32, Vec<u32>> = HashMap::new();
            for (s, &c) in self.component.iter().enumerate() {
                by_component.entry(c).or_default().push(s as u32);
            }
            for _ in 0..ROUTE_SOURCES {
                let s = rng.random_range(0..n);
                let members = &by_component[&self.component[s]];
                let mut goals = Vec::new();
                for _ in 0..GOALS_PER_SOURCE * 8 {
                    if goals.len() == GOALS_PER_SOURCE {
                        break;
                    }
                    let g = members[rng.random_range(0..members.len())] as usize;
                    if self.dist(s, g) >= MIN_PAIR_M {
                        goals.push(g);
                    }
                }
                draws.push((s, goals));
            }
        }
        use rayon::prelude::*;
        let search = Search::new(self);
        // Per source: (length over the straight line, over the L1 bound) per goal, moves and
        // floor changes.
        type PerSource = (Vec<(f64, f64)>, usize, usize);
        let per_source: Vec<PerSource> = draws
            .par_iter()
            .map(|(s, goals)| {
                let s = *s;
                let (dist, pred) = search.dijkstra(s, goals);
                let s_at = search.rank[s] as usize;
                let (mut detours, mut moves, mut changes) = (Vec::new(), 0, 0);
                for &g in goals {
                    let at = search.rank[g] as usize;
                    if !dist[at].is_finite() {
                        continue;
                    }
                    detours.push((dist[at] / self.dist(s, g), dist[at] / self.l1(s, g)));
                    let mut v = at;
                    while v != s_at {
                        let u = pred[v] as usize;
                        moves += 1;
                        changes += usize::from(search.floor[u] != search.floor[v]);
                        v = u;
                    }
                }
                (detours, moves, changes)
            })
            .collect();
        let both: Vec<(f64, f64)> = per_source.iter().flat_map(|p| p.0.clone()).collect();
        let moves: usize = per_source.iter().map(|p| p.1).sum();
        let changes: usize = per_source.iter().map(|p| p.2).sum();
        let sorted = |f: fn(&(f64, f64)) -> f64| {
            let mut v: Vec<f64> = both.iter().map(f).collect();
            v.sort_by(f64::total_cmp);
            v
        };
        let (detours, over_l1) = (sorted(|p| p.0), sorted(|p| p.1));
        let pick = |v: &[f64], q: f64| {
            if v.is_empty() {
                0.0
            } else {
                v[((v.len() - 1) as f64 * q).round() as usize]
            }
        };
        Routes {
            pairs: detours.len(),
            hop_cost: self.hop_cost,
            median_detour: pick(&detours, 0.5),
            p90_detour: pick(&detours, 0.9),
            median_over_l1: pick(&over_l1, 0.5),
            p90_over_l1: pick(&over_l1, 0.9),
            floor_change_share: ratio(changes, moves),
            hops,
            max_backward_hop_m: max_back,
            backward_hops: half_segment_m.map(|_| backward_hops),
        }
    }
}

/// The seed of the route sample (fixed, so that two builds compare).
pub const ROUTE_SEED: u64 = 14;

/// Totals over floors: `(zones between two skyroads, interior zones, covered, keep-in)`.
pub fn totals(layout: &[FloorLayout]) -> (usize, usize, usize, usize) {
    layout.iter().fold((0, 0, 0, 0), |t, l| {
        (
            t.0 + l.zones_between,
            t.1 + l.interior_zones,
            t.2 + l.covered,
            t.3 + l.keep_in,
        )
    })
}

/// The report lines of the layout and route figures (build-graph's summary, `inspect`).
pub fn report(
    layout: &[FloorLayout],
    routes: Option<&Routes>,
    half_segment_m: Option<f64>,
) -> String {
    let per =
        |f: &dyn Fn(&FloorLayout) -> String| layout.iter().map(f).collect::<Vec<_>>().join(" ");
    let pc = |x: f64| format!("{:.0}%", 100.0 * x);
    let (between, interior, covered, keep_in) = totals(layout);
    let mut out = format!(
        "layout per floor: skyroads {}; largest skyroad's share {}; against the nominal direction {}; zones between two skyroads {} ({between} of {interior}, {}); coverage {} ({:.1}%)\n",
        per(&|l| l.skyroads.to_string()),
        per(&|l| pc(l.largest_share)),
        per(&|l| pc(l.against_share)),
        per(&|l| format!("{}/{}", l.zones_between, l.interior_zones)),
        pc(if interior == 0 { 1.0 } else { ratio(between, interior) }),
        per(&|l| pc(l.coverage())),
        100.0 * ratio(covered, keep_in),
    );
    if let Some(r) = routes {
        let back = match (half_segment_m, r.backward_hops) {
            (Some(h), Some(n)) => format!(", {n} more than half a segment ({h} m)"),
            _ => String::new(),
        };
        let model = match r.hop_cost {
            HopCost::Axes => ", as flown",
            HopCost::Climb => ", what-if: hops costed as the horizontal offset plus the climb",
            HopCost::Centre => ", what-if: hops costed centre to centre",
        };
        // With no pair there is no detour to give: a median of 0 would read as a figure.
        let paths = if r.pairs == 0 {
            format!("no pairs at least {MIN_PAIR_M} m apart with a path between them (seed {ROUTE_SEED}): no detour to measure")
        } else {
            format!(
                "{} pairs at least {MIN_PAIR_M} m apart, seed {ROUTE_SEED}{model}): length over the straight line median {:.2}, p90 {:.2}; over the L1 bound median {:.2}, p90 {:.2}; {} of the moves change floor",
                r.pairs,
                r.median_detour,
                r.p90_detour,
                r.median_over_l1,
                r.p90_over_l1,
                pc(r.floor_change_share),
            )
        };
        let open = if r.pairs == 0 { "routes: " } else { "routes (" };
        out += &format!(
            "{open}{paths}; {} hops, the most backwards {:.1} m{back}\n",
            r.hops, r.max_backward_hop_m,
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 7 x 5 floor, a 3 x 1 zone in the middle: rows 0-1 skyroad 0, rows 3-4 skyroad 1
    /// (against), row 2 around the zone skyroad `mid`.
    fn floor(mid: u32) -> (Vec<u32>, Vec<u32>) {
        let (nx, ny) = (7, 5);
        let mut zone = vec![0; nx * ny];
        let mut road = vec![0; nx * ny];
        for iy in 0..ny {
            for ix in 0..nx {
                let i = iy * nx + ix;
                road[i] = match iy {
                    0 | 1 => 0,
                    2 => mid,
                    _ => 1,
                };
                if iy == 2 && (2..5).contains(&ix) {
                    zone[i] = 1;
                    road[i] = NONE;
                }
            }
        }
        (zone, road)
    }

    #[test]
    fn a_zone_with_two_skyroads_on_its_rim_is_between_them() {
        let (zone, road) = floor(0);
        let l = floor_layout(7, 5, &zone, &road, |r| r == 1);
        assert_eq!(l.interior_zones, 1);
        assert_eq!(l.zones_between, 1);
        assert_eq!(l.skyroads, 2);
        assert_eq!(l.covered, 32);
        assert_eq!(l.keep_in, 32);
        assert!((l.against_share - 14.0 / 32.0).abs() < 1e-12);
        assert!((l.largest_share - 18.0 / 32.0).abs() < 1e-12);
    }

    #[test]
    fn a_zone_inside_one_skyroad_is_not_between_two() {
        let (zone, mut road) = floor(0);
        for r in road.iter_mut().filter(|r| **r == 1) {
            *r = 0;
        }
        let l = floor_layout(7, 5, &zone, &road, |r| r == 1);
        assert_eq!((l.interior_zones, l.zones_between), (1, 0));
        assert_eq!(l.largest_share, 1.0);
        assert_eq!(l.against_share, 0.0);
    }

    #[test]
    fn a_zone_on_the_boundary_is_not_counted() {
        let (mut zone, road) = floor(0);
        // The zone grows west along row 2 to the boundary x = 0.
        zone[2 * 7] = 1;
        zone[2 * 7 + 1] = 1;
        let l = floor_layout(7, 5, &zone, &road, |_| false);
        assert_eq!(l.interior_zones, 0);
        assert_eq!(l.between_share(), 1.0);
    }

    #[test]
    fn routes_on_a_ring_measure_detour_and_backward_hops() {
        // Four segments on a square of side 200 m, one way round: 0 -> 1 -> 2 -> 3 -> 0, all on
        // floor 0 except 2 (floor 1, 10 m up).
        let center = vec![
            [0.0, 0.0, 0.0],
            [200.0, 0.0, 0.0],
            [200.0, 200.0, 10.0],
            [0.0, 200.0, 0.0],
        ];
        let offsets = [0u32, 1, 2, 3, 4];
        let targets = [1u32, 2, 3, 0];
        let g = RouteGraph {
            center,
            floor: vec![0, 0, 1, 0],
            direction: vec![
                Direction::PlusX,
                Direction::MinusY, // the hop 1 -> 2 goes +y: 200 m backwards
                Direction::MinusX,
                Direction::MinusY,
            ],
            component: vec![0; 4],
            offsets: offsets.to_vec(),
            targets: targets.to_vec(),
            hop_cost: HopCost::Centre,
        };
        let r = g.routes(1, Some(25.0));
        assert_eq!(r.hops, 2);
        assert!((r.max_backward_hop_m - 200.0).abs() < 1e-9);
        assert_eq!(r.backward_hops, Some(1));
        assert_eq!(g.routes(1, None).backward_hops, None);
        assert!(r.pairs > 0);
        // The longest detour: 0 -> 3 the long way round, about 600 m over 200 m.
        assert!(r.p90_detour > 2.9 && r.p90_detour < 3.1, "{r:?}");
        assert!(r.floor_change_share > 0.0 && r.floor_change_share < 1.0);
    }

    #[test]
    fn hop_cost_models_price_a_staircase() {
        // From 0 to 3, 100 m east and 100 m north on floor 0: along the floor by 1 (200 m), or
        // up to 2 on floor 1 halfway and back down (two hops that each carry 50 m east and
        // 50 m north and climb 12.5 m).
        let center = vec![
            [0.0, 0.0, 0.0],
            [100.0, 0.0, 0.0],
            [50.0, 50.0, 12.5],
            [100.0, 100.0, 0.0],
        ];
        let g = RouteGraph {
            center,
            floor: vec![0, 0, 1, 0],
            direction: vec![
                Direction::PlusX,
                Direction::PlusY,
                Direction::PlusY,
                Direction::PlusX,
            ],
            component: vec![0; 4],
            offsets: vec![0, 2, 3, 4, 4],
            targets: vec![1, 2, 3, 3],
            hop_cost: HopCost::Centre,
        };
        let shortest = |h: HopCost| {
            let g = RouteGraph {
                hop_cost: h,
                ..g.clone()
            };
            let search = Search::new(&g);
            let (dist, pred) = search.dijkstra(0, &[3]);
            let via = search.order[pred[search.rank[3] as usize] as usize];
            (dist[search.rank[3] as usize], via)
        };
        let stair = 2.0 * (50.0f64 * 50.0 * 2.0 + 12.5 * 12.5).sqrt();
        let (d, via) = shortest(HopCost::Centre);
        assert!((d - stair).abs() < 1e-9 && via == 2, "{d} via {via}");
        let (d, via) = shortest(HopCost::Climb);
        let stair = 2.0 * (50.0f64.hypot(50.0) + 12.5);
        assert!((d - stair).abs() < 1e-9 && via == 2, "{d} via {via}");
        // Along the axes the staircase costs 225 m: the floor's 200 m wins.
        let (d, via) = shortest(HopCost::Axes);
        assert!((d - 200.0).abs() < 1e-9 && via == 1, "{d} via {via}");
        // No model prices an edge below the straight line (A*'s heuristic stays admissible).
        for h in [HopCost::Centre, HopCost::Climb, HopCost::Axes] {
            let g = RouteGraph {
                hop_cost: h,
                ..g.clone()
            };
            for (a, b) in [(0, 1), (0, 2), (1, 3), (2, 3)] {
                assert!(g.cost(a, b) >= g.dist(a, b) - 1e-12);
            }
        }
    }
}
