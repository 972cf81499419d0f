//! The whole pipeline for a city: per floor keep-out -> psi -> skyroads -> segments (floors in
//! parallel), then the directed graph G_glob(V, E) of the paper and its strongly connected
//! components, as a [`GraphData`] ready for `graph.bin`.
//!
//! Edges (paper, "Structuring the Transportation Network"):
//! - rule 1: along a skyroad, from a segment to the touching segments downstream only;
//! - rule 2: touching skyroads of one floor run opposite ways (by band order, see
//!   [`crate::skyroads`]);
//! - rule 3: no edge between two skyroads of one floor;
//! - rule 4 and passing zones: adjacent floors are orthogonal, and segments of adjacent floors
//!   whose cells overlap are joined both ways.
//!
//! Reachability is computed (strongly connected components by Kosaraju's algorithm, via
//! petgraph), never assumed: components are numbered by decreasing size and stored per
//! segment.

use std::time::Instant;

use petgraph::graph::DiGraph;
use rayon::prelude::*;
use skyroad_shared::graph::encode::GraphData;
use skyroad_shared::graph::{Floor, NO_SEGMENT};
use skyroad_shared::{Direction, Segment};

use crate::city::City;
use crate::keepout::{FloorKeepOut, KeepOut};
use crate::laplace::{LaplaceError, SolveOptions};
use crate::quality::{floor_layout, FloorLayout, RouteGraph, Routes, ROUTE_SEED};
use crate::segments::{cut, FloorSegments, Lanes};
use crate::skyroads::{extract, BandInput, FloorSkyroads};
use crate::stream::{floor_direction, solve_floor, StreamField};

/// Everything computed for one floor.
#[derive(Clone, Debug)]
pub struct FloorResult {
    /// Altitude, metres.
    pub altitude_m: f64,
    /// Nominal direction n1.
    pub direction: Direction,
    /// Keep-out cells and zones.
    pub keepout: FloorKeepOut,
    /// psi and the solver report.
    pub field: StreamField,
    /// Bands and skyroads.
    pub skyroads: FloorSkyroads,
    /// Segments and along-skyroad edges (floor-local ids).
    pub segments: FloorSegments,
    /// Global id of the floor's first segment.
    pub first_segment: u32,
    /// Global id of the floor's first skyroad.
    pub first_skyroad: u32,
    /// The floor's layout figures.
    pub layout: FloorLayout,
}

/// Figures about a build, for the summary line and `inspect`.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Summary {
    /// Floors.
    pub floors: usize,
    /// Skyroads.
    pub skyroads: usize,
    /// Segments.
    pub segments: usize,
    /// Directed edges.
    pub edges: usize,
    /// Of which vertical (passing zones).
    pub vertical_edges: usize,
    /// Strongly connected components.
    pub components: usize,
    /// Segments in the largest component.
    pub largest_component: usize,
    /// Whether every segment reaches every other.
    pub strongly_connected: bool,
    /// Narrowest skyroad, metres.
    pub min_width_m: f64,
    /// Worst relative residual of the Laplace solves.
    pub worst_residual: f64,
    /// Most CG iterations on one floor.
    pub max_iterations: usize,
    /// Fraction of keep-in cells covered by segments.
    pub coverage: f64,
    /// Keep-in cells left out in gaps narrower than the minimum width.
    pub narrow_cells: usize,
    /// Keep-in cells left out as dead water (near-stagnant pockets).
    pub dead_cells: usize,
    /// Segments with no way on along their floor (cul-de-sacs).
    pub cul_de_sacs: usize,
    /// Streamline levels merged away to meet the minimum width.
    pub merged_levels: usize,
    /// Per floor, its skyroads.
    pub skyroads_per_floor: Vec<usize>,
    /// Per floor, the fraction of its skyroad cells in its largest skyroad (near 1: the
    /// floor is one band, one way, across its built-up area).
    pub largest_skyroad_share: Vec<f64>,
    /// The largest segment's area, square metres (one UAS reserves all of it).
    pub largest_segment_m2: f64,
    /// Skyroads cut into lanes across their flow (city `skyroads.lane_width_m`).
    pub laned_skyroads: usize,
    /// The most lanes side by side in one slab of a skyroad (1 without lanes).
    pub max_lanes: u32,
    /// Per floor, its layout figures.
    pub layout: Vec<FloorLayout>,
    /// Route figures over a fixed-seed sample of pairs, and the passing zones' backward motion.
    pub routes: Routes,
    /// Seconds in the floor pipelines (solve, skyroads, segments).
    pub floor_seconds: f64,
    /// Seconds for the route figures (part of the whole build).
    pub route_seconds: f64,
    /// Seconds for the whole build.
    pub total_seconds: f64,
}

/// A built graph.
pub struct Built {
    /// The graph, ready to encode.
    pub data: GraphData,
    /// Per-floor intermediate results.
    pub floors: Vec<FloorResult>,
    /// Figures.
    pub summary: Summary,
}

/// Why a build failed.
#[derive(Debug, thiserror::Error)]
pub enum BuildError {
    /// The Laplace solve was given a malformed problem (a bug, reported not hidden).
    #[error("floor {floor}: {source}")]
    Laplace {
        /// Floor, 1-based.
        floor: u32,
        /// Cause.
        source: LaplaceError,
    },
    /// The Laplace solve did not reach the tolerance.
    #[error("floor {floor}: Laplace solve stopped at relative residual {residual:.3e} after {iterations} iterations (tolerance {tol:.1e})")]
    NotConverged {
        /// Floor, 1-based.
        floor: u32,
        /// Residual reached.
        residual: f64,
        /// Iterations used.
        iterations: usize,
        /// Tolerance asked.
        tol: f64,
    },
    /// More segments or edges than the format holds.
    #[error("the graph has {0} segments or edges, more than graph.bin can index (u32)")]
    TooLarge(usize),
}

/// Strongly connected components of the graph on `0..n` with these edges: per node its
/// component, numbered by decreasing size (ties: by smallest member), and the component
/// sizes. Kosaraju's algorithm, whose searches keep their own stacks: petgraph's `tarjan_scc`
/// recurses once per node of a path, and a city of a few hundred thousand segments overflowed
/// the main thread's 8 MiB stack with it.
pub fn strong_components(n: usize, edges: &[(u32, u32)]) -> (Vec<u32>, Vec<usize>) {
    let mut g = DiGraph::<(), ()>::with_capacity(n, edges.len());
    for _ in 0..n {
        g.add_node(());
    }
    g.extend_with_edges(edges.iter().copied());
    let mut sccs = petgraph::algo::kosaraju_scc(&g);
    for c in &mut sccs {
        c.sort_unstable();
    }
    sccs.sort_by(|a, b| b.len().cmp(&a.len()).then(a[0].cmp(&b[0])));
    let mut component = vec![0u32; n];
    for (k, c) in sccs.iter().enumerate() {
        for v in c {
            component[v.index()] = k as u32;
        }
    }
    (component, sccs.iter().map(Vec::len).collect())
}

/// What [`build_with`] keeps of each floor's intermediate results.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Keep {
    /// Everything (psi, keep-out zones, bands and pieces per cell): for pictures, checks and
    /// `--psi-dir`.
    All,
    /// Only what the graph needs: in [`Built::floors`], `field.psi`, `field.fixed`,
    /// `keepout.zone`, `skyroads.band` and `skyroads.piece` are empty. Each is dropped as soon
    /// as its floor is done, which halves the peak memory of a city-scale build.
    Graph,
}

/// Runs the whole pipeline, keeping everything.
pub fn build(city: &City, city_hash: [u8; 32], opts: &SolveOptions) -> Result<Built, BuildError> {
    build_with(city, city_hash, opts, Keep::All)
}

/// Runs the whole pipeline, keeping what `keep` says of each floor.
pub fn build_with(
    city: &City,
    city_hash: [u8; 32],
    opts: &SolveOptions,
    keep: Keep,
) -> Result<Built, BuildError> {
    let start = Instant::now();
    let (nx, ny) = (city.grid.nx as usize, city.grid.ny as usize);
    let keepout = KeepOut::new(city);
    let sk = &city.skyroads;
    // psi is solved on [0, 1] whatever psi_min and psi_max are: the skyroads depend only on
    // the field's shape, and a range like 1e6..1e6+1 or 0..1e-20 would otherwise lose the
    // digits the level choice needs (or overflow the residual to NaN). Kept fields are
    // scaled back to the city's range.
    let (psi_lo, psi_span) = (sk.psi_min, sk.psi_max - sk.psi_min);
    let mut normal = city.clone();
    normal.skyroads.psi_min = 0.0;
    normal.skyroads.psi_max = 1.0;
    let per_floor: Vec<Result<FloorResult, BuildError>> = (0..city.floors.count)
        .into_par_iter()
        .map(|h| {
            let z = city.altitude(h);
            let n1 = floor_direction(city, h);
            let ko = keepout.floor(city, z);
            let mut field =
                solve_floor(&normal, n1, &ko, opts).map_err(|source| BuildError::Laplace {
                    floor: h + 1,
                    source,
                })?;
            if !field.report.converged {
                return Err(BuildError::NotConverged {
                    floor: h + 1,
                    residual: field.report.rel_residual,
                    iterations: field.report.iterations,
                    tol: opts.rel_tol,
                });
            }
            let skyroads = extract(&BandInput {
                nx,
                ny,
                cell_m: city.grid.cell_m,
                n1,
                psi: &field.psi,
                zone: &ko.zone,
                zone_psi: &field.zone_psi,
                psi_min: 0.0,
                psi_max: 1.0,
                min_width_m: sk.min_width_m,
            });
            let segments = cut(
                &skyroads,
                &field.psi,
                n1,
                nx,
                ny,
                city.grid.cell_m,
                sk.segment_length_m,
                sk.min_width_m,
                sk.lane_width_m.map(|width_m| Lanes { width_m }),
            );
            let layout = floor_layout(nx, ny, &ko.zone, &skyroads.piece, |r| {
                skyroads.pieces[r as usize].direction != n1
            });
            if keep == Keep::All {
                for p in field.psi.iter_mut().chain(field.zone_psi.iter_mut()) {
                    *p = psi_lo + *p * psi_span;
                }
            }
            let mut r = FloorResult {
                altitude_m: z,
                direction: n1,
                keepout: ko,
                field,
                skyroads,
                segments,
                first_segment: 0,
                first_skyroad: 0,
                layout,
            };
            if keep == Keep::Graph {
                r.field.psi = Vec::new();
                r.field.fixed = Vec::new();
                r.keepout.zone = Vec::new();
                r.skyroads.band = Vec::new();
                r.skyroads.piece = Vec::new();
            }
            Ok(r)
        })
        .collect();
    let mut floors = per_floor.into_iter().collect::<Result<Vec<_>, _>>()?;
    let floor_seconds = start.elapsed().as_secs_f64();

    let (n_seg, next_road) = number(&mut floors)?;
    let net = Network::new(&floors, n_seg, nx, ny, sk.segment_length_m);
    // Reachability is verified, and the passing-zone rule must not cost it: where leaving
    // out the hops that would carry a UAS backwards strands a segment (a cul-de-sac whose
    // only ways out are backwards), that segment keeps its hops; they are counted in the
    // route figures (`backward_hops`). A few rounds, each freeing what the last stranded.
    let mut exempt = vec![false; n_seg];
    let (mut edges, mut vertical_edges) = net.edges(&exempt);
    let (mut component, mut sccs) = strong_components(n_seg, &edges);
    for _ in 0..MAX_EXEMPT_ROUNDS {
        let mut freed = false;
        for (e, &c) in exempt.iter_mut().zip(&component) {
            freed |= c != 0 && !*e;
            *e |= c != 0;
        }
        if !freed {
            break;
        }
        (edges, vertical_edges) = net.edges(&exempt);
        (component, sccs) = strong_components(n_seg, &edges);
    }
    let has_floor_successor = net.has_floor_successor;
    let n_edges = u32::try_from(edges.len()).map_err(|_| BuildError::TooLarge(edges.len()))?;
    let global = |f: &FloorResult, i: usize| match f.segments.seg[i] {
        NO_SEGMENT => NO_SEGMENT,
        s => f.first_segment + s,
    };

    let mut segments = Vec::with_capacity(n_seg);
    let mut cul_de_sacs = 0;
    for (h, f) in floors.iter().enumerate() {
        for (k, s) in f.segments.segments.iter().enumerate() {
            let id = f.first_segment as usize + k;
            let piece = &f.skyroads.pieces[s.piece as usize];
            let dead = !has_floor_successor[id] && !s.at_outflow;
            cul_de_sacs += usize::from(dead);
            segments.push(Segment {
                floor: h as u16,
                direction: piece.direction,
                flags: if dead { Segment::FLAG_CUL_DE_SAC } else { 0 },
                skyroad: f.first_skyroad + s.piece,
                component: component[id],
                cells: s.cells,
                center: [s.center[0] as f32, s.center[1] as f32, f.altitude_m as f32],
            });
        }
    }
    let mut edge_offsets = Vec::with_capacity(n_seg + 1);
    let mut e = 0usize;
    for s in 0..n_seg as u32 {
        edge_offsets.push(e as u32);
        while e < edges.len() && edges[e].0 == s {
            e += 1;
        }
    }
    edge_offsets.push(n_edges);
    let edge_targets: Vec<u32> = edges.iter().map(|&(_, b)| b).collect();
    let mut cell_map = Vec::with_capacity(nx * ny * floors.len());
    for f in &floors {
        cell_map.extend((0..nx * ny).map(|i| global(f, i)));
    }
    let min_width_m = floors
        .iter()
        .map(|f| f.skyroads.min_width_m)
        .fold(f64::INFINITY, f64::min);
    let min_width_m = if min_width_m.is_finite() {
        min_width_m
    } else {
        0.0
    };
    let keep_in: usize = floors.iter().map(|f| f.skyroads.keep_in).sum();
    let covered = cell_map.iter().filter(|&&c| c != NO_SEGMENT).count();
    let data = GraphData {
        city_hash,
        nx: city.grid.nx,
        ny: city.grid.ny,
        cell_m: city.grid.cell_m as f32,
        floors: floors
            .iter()
            .map(|f| Floor {
                altitude_m: f.altitude_m as f32,
                direction: f.direction,
            })
            .collect(),
        skyroads: next_road as u32,
        segments,
        edge_offsets,
        edge_targets,
        components: sccs.len() as u32,
        min_width_m: min_width_m as f32,
        cell_map,
    };
    let route_start = Instant::now();
    let routes = RouteGraph::new(
        &data.segments,
        data.edge_offsets.clone(),
        data.edge_targets.clone(),
    )
    .routes(ROUTE_SEED, Some(0.5 * sk.segment_length_m));
    let route_seconds = route_start.elapsed().as_secs_f64();

    let summary = Summary {
        floors: floors.len(),
        skyroads: next_road,
        segments: n_seg,
        edges: edges.len(),
        vertical_edges,
        components: sccs.len(),
        largest_component: sccs.first().copied().unwrap_or(0),
        strongly_connected: sccs.len() == 1,
        min_width_m,
        worst_residual: floors
            .iter()
            .map(|f| f.field.report.rel_residual)
            .fold(0.0, f64::max),
        max_iterations: floors
            .iter()
            .map(|f| f.field.report.iterations)
            .max()
            .unwrap_or(0),
        coverage: if keep_in == 0 {
            0.0
        } else {
            covered as f64 / keep_in as f64
        },
        narrow_cells: floors.iter().map(|f| f.skyroads.narrow_cells).sum(),
        dead_cells: floors.iter().map(|f| f.skyroads.dead_cells).sum(),
        cul_de_sacs,
        merged_levels: floors.iter().map(|f| f.skyroads.merged_levels).sum(),
        skyroads_per_floor: floors.iter().map(|f| f.skyroads.pieces.len()).collect(),
        largest_skyroad_share: floors
            .iter()
            .map(|f| {
                let p = &f.skyroads.pieces;
                let total: usize = p.iter().map(|p| p.cells).sum();
                let largest = p.iter().map(|p| p.cells).max().unwrap_or(0);
                if total == 0 {
                    0.0
                } else {
                    largest as f64 / total as f64
                }
            })
            .collect(),
        largest_segment_m2: floors
            .iter()
            .flat_map(|f| &f.segments.segments)
            .map(|s| s.cells)
            .max()
            .map_or(0.0, |c| f64::from(c) * city.grid.cell_m * city.grid.cell_m),
        laned_skyroads: floors.iter().map(|f| f.segments.laned_skyroads).sum(),
        max_lanes: floors
            .iter()
            .map(|f| f.segments.max_lanes)
            .max()
            .unwrap_or(1),
        layout: floors.iter().map(|f| f.layout.clone()).collect(),
        routes,
        floor_seconds,
        route_seconds,
        total_seconds: start.elapsed().as_secs_f64(),
    };
    Ok(Built {
        data,
        floors,
        summary,
    })
}

/// Gives each floor the global ids of its first segment and skyroad; the totals.
fn number(floors: &mut [FloorResult]) -> Result<(usize, usize), BuildError> {
    let (mut next_seg, mut next_road) = (0usize, 0usize);
    for f in floors.iter_mut() {
        f.first_segment = u32::try_from(next_seg).map_err(|_| BuildError::TooLarge(next_seg))?;
        f.first_skyroad = u32::try_from(next_road).map_err(|_| BuildError::TooLarge(next_road))?;
        next_seg += f.segments.segments.len();
        next_road += f.skyroads.pieces.len();
    }
    if next_seg >= NO_SEGMENT as usize {
        return Err(BuildError::TooLarge(next_seg));
    }
    Ok((next_seg, next_road))
}

/// The candidate edges of the graph, global ids: along skyroads, and the passing zones between
/// overlapping segments of adjacent floors, split by the passing-zone rule.
struct Network {
    /// Along skyroads.
    along: Vec<(u32, u32)>,
    /// Per segment, whether it has a successor on its floor.
    has_floor_successor: Vec<bool>,
    /// Hops that are climbs or descents: they carry a UAS at most half a segment against the
    /// direction of the segment it leaves (centre to centre, as the A* costs it).
    hops: Vec<(u32, u32)>,
    /// The other hops: in the graph only where one end is exempt.
    backward: Vec<(u32, u32)>,
}

impl Network {
    fn new(
        floors: &[FloorResult],
        n_seg: usize,
        nx: usize,
        ny: usize,
        segment_length_m: f64,
    ) -> Self {
        let mut along = Vec::new();
        let mut has_floor_successor = vec![false; n_seg];
        for f in floors {
            for &(a, b) in &f.segments.edges {
                let a = f.first_segment + a;
                along.push((a, f.first_segment + b));
                has_floor_successor[a as usize] = true;
            }
        }
        let global = |f: &FloorResult, i: usize| match f.segments.seg[i] {
            NO_SEGMENT => NO_SEGMENT,
            s => f.first_segment + s,
        };
        let mut vertical = Vec::new();
        for pair in floors.windows(2) {
            let (lo, hi) = (&pair[0], &pair[1]);
            let pair = |i: usize| (global(lo, i), global(hi, i));
            for i in 0..nx * ny {
                let (a, b) = pair(i);
                // Segments are connected sets of cells, so most pairs repeat the pair of the
                // cell to the west or to the south: those are skipped here, the rest
                // deduplicated below.
                let seen =
                    (i % nx > 0 && pair(i - 1) == (a, b)) || (i >= nx && pair(i - nx) == (a, b));
                if a != NO_SEGMENT && b != NO_SEGMENT && !seen {
                    vertical.push((a, b));
                    vertical.push((b, a));
                }
            }
        }
        vertical.sort_unstable();
        vertical.dedup();
        let mut center = Vec::with_capacity(n_seg);
        let mut direction = Vec::with_capacity(n_seg);
        for f in floors {
            for s in &f.segments.segments {
                center.push(s.center);
                direction.push(f.skyroads.pieces[s.piece as usize].direction);
            }
        }
        let half = 0.5 * segment_length_m + 1e-6;
        let (hops, backward) = vertical.into_iter().partition(|&(a, b)| {
            let (p, q) = (center[a as usize], center[b as usize]);
            let v = direction[a as usize].vector();
            (q[0] - p[0]) * f64::from(v[0]) + (q[1] - p[1]) * f64::from(v[1]) >= -half
        });
        Self {
            along,
            has_floor_successor,
            hops,
            backward,
        }
    }

    /// The graph's edges, sorted and unique, with the hops that carry a UAS backwards only
    /// where one end is `exempt`; and how many of them are vertical.
    fn edges(&self, exempt: &[bool]) -> (Vec<(u32, u32)>, usize) {
        let free = |&&(a, b): &&(u32, u32)| exempt[a as usize] || exempt[b as usize];
        let mut edges = self.along.clone();
        edges.extend(&self.hops);
        edges.extend(self.backward.iter().filter(free));
        let vertical = edges.len() - self.along.len();
        edges.sort_unstable();
        edges.dedup();
        (edges, vertical)
    }
}

/// Rounds of [`build_with`]'s exemption of stranded segments from the passing-zone rule.
pub const MAX_EXEMPT_ROUNDS: usize = 4;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn components_of_a_million_node_cycle_on_a_small_stack() {
        // A recursive search would need a frame per node; run it on a 256 KiB stack.
        let n = 1_000_000u32;
        let handle = std::thread::Builder::new()
            .stack_size(256 * 1024)
            .spawn(move || {
                // One big cycle 0 -> 1 -> ... -> n-3 -> 0, and a 2-cycle of the last two.
                let mut edges: Vec<(u32, u32)> = (0..n - 3).map(|i| (i, i + 1)).collect();
                edges.push((n - 3, 0));
                edges.push((n - 2, n - 1));
                edges.push((n - 1, n - 2));
                edges.push((n - 1, 5)); // into the big cycle, not back
                strong_components(n as usize, &edges)
            })
            .unwrap();
        let (component, sizes) = handle.join().unwrap();
        assert_eq!(sizes, vec![n as usize - 2, 2]);
        assert!(component[..n as usize - 2].iter().all(|&c| c == 0));
        assert_eq!(&component[n as usize - 2..], &[1, 1]);
    }

    #[test]
    fn components_are_numbered_by_size_then_smallest_member() {
        // {0}, {1, 2}, {3}, {4, 5, 6}: edges 1<->2, 4->5->6->4, 0->1, 2->3.
        let edges = [(0, 1), (1, 2), (2, 1), (2, 3), (4, 5), (5, 6), (6, 4)];
        let (component, sizes) = strong_components(7, &edges);
        assert_eq!(sizes, vec![3, 2, 1, 1]);
        assert_eq!(component, vec![2, 1, 1, 3, 0, 0, 0]);
    }
}
