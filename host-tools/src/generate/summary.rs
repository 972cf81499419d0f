//! The figures of a build: what `build-graph` prints and `inspect` reads back.
use super::edges::Connected;
use super::floor::FloorResult;
use super::graph::Assembled;
use crate::city::City;
use crate::quality::{FloorLayout, Routes};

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
    /// Stranded ends of skyroads merged into their neighbours for reachability.
    pub merged_stranded: usize,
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
    /// Seconds for reachability (passing zones, stranded ends merged).
    pub reach_seconds: f64,
    /// Seconds assembling the graph (segments, edges, cell map).
    pub graph_seconds: f64,
    /// Seconds choosing the landmarks and computing their distances.
    pub landmark_seconds: f64,
    /// Seconds for the route figures (part of the whole build).
    pub route_seconds: f64,
    /// Seconds for the whole build.
    pub total_seconds: f64,
}

/// Seconds the build's parts took.
#[derive(Clone, Copy, Debug)]
pub struct Timings {
    /// The floor pipelines.
    pub floor_seconds: f64,
    /// Reachability.
    pub reach_seconds: f64,
    /// Assembling the graph.
    pub graph_seconds: f64,
    /// The landmarks.
    pub landmark_seconds: f64,
    /// The route figures.
    pub route_seconds: f64,
    /// The whole build.
    pub total_seconds: f64,
}

impl Summary {
    /// The figures of a build of `city`.
    pub fn new(
        city: &City,
        floors: &[FloorResult],
        c: &Connected,
        a: &Assembled,
        next_road: usize,
        routes: Routes,
        t: Timings,
    ) -> Self {
        let (n_seg, edges, vertical_edges, sccs) =
            (a.data.segments.len(), &c.edges, c.vertical_edges, &c.sccs);
        let (min_width_m, keep_in, covered, cul_de_sacs) =
            (a.min_width_m, a.keep_in, a.covered, a.cul_de_sacs);
        let Timings {
            floor_seconds,
            reach_seconds,
            graph_seconds,
            landmark_seconds,
            route_seconds,
            total_seconds,
        } = t;
        Summary {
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
            merged_stranded: c.merged_stranded,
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
            reach_seconds,
            graph_seconds,
            landmark_seconds,
            route_seconds,
            total_seconds,
        }
    }
}
