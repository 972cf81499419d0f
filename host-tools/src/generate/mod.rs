//! The generation pipeline for a city, one stage per file, in the order [`build_with`] runs
//! them:
//!
//! 1. per floor, in parallel ([`floor`]): [`keepout`] (footprints and no-fly volumes at the
//!    floor's altitude) -> [`stream`] (the paper's boundary conditions; [`laplace`] solves
//!    them) -> [`skyroads`] (levels, bands, skyroads of at least the minimum width; touching
//!    skyroads opposite) -> [`segments`] (segments and the edges along skyroads);
//! 2. the floors numbered, then [`edges`]: the passing zones between adjacent floors and
//!    reachability (strongly connected components), computed, never assumed;
//! 3. [`graph`]: the records, CSR edges and cell map of `graph.bin` ([`GraphData`]), and
//!    [`landmarks`]: the distances to and from a few segments that the A* bounds paths with;
//! 4. the route figures ([`crate::quality`]) and the [`summary`].
//!
//! [`grid`] holds the cell-grid helpers the stages share.

pub mod edges;
pub mod floor;
pub mod graph;
pub mod grid;
pub mod keepout;
pub mod landmarks;
pub mod laplace;
pub mod segments;
pub mod skyroads;
pub mod stream;
pub mod summary;

use std::time::Instant;

use indicatif::ProgressBar;
use rayon::prelude::*;
use skyroad_shared::graph::encode::GraphData;

pub use edges::{strong_components, MAX_EXEMPT_ROUNDS};
pub use floor::FloorResult;
pub use summary::Summary;

use crate::city::City;
use crate::quality::{RouteGraph, ROUTE_SEED};
use keepout::KeepOut;
use laplace::{LaplaceError, SolveOptions};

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
    build_showing(city, city_hash, opts, keep, &ProgressBar::hidden())
}

/// [`build_with`], showing on `bar` the stage it is in (its message) and, while the floors
/// are built, how many are done (its position, of as many as the city has floors). The
/// summary's timings name each stage's seconds.
pub fn build_showing(
    city: &City,
    city_hash: [u8; 32],
    opts: &SolveOptions,
    keep: Keep,
    bar: &ProgressBar,
) -> Result<Built, BuildError> {
    let start = Instant::now();
    bar.set_length(u64::from(city.floors.count));
    bar.set_position(0);
    bar.set_message("floors: Laplace, skyroads, segments");
    let keepout = KeepOut::new(city);
    // psi is solved on [0, 1] whatever psi_min and psi_max are: the skyroads depend only on
    // the field's shape, and a range like 1e6..1e6+1 or 0..1e-20 would otherwise lose the
    // digits the level choice needs (or overflow the residual to NaN). Kept fields are
    // scaled back to the city's range.
    let mut normal = city.clone();
    normal.skyroads.psi_min = 0.0;
    normal.skyroads.psi_max = 1.0;
    let per_floor: Vec<Result<FloorResult, BuildError>> = (0..city.floors.count)
        .into_par_iter()
        .map(|h| {
            let done = floor::run(city, &normal, &keepout, h, opts, keep);
            bar.inc(1);
            done
        })
        .collect();
    let mut floors = per_floor.into_iter().collect::<Result<Vec<_>, _>>()?;
    let floor_seconds = start.elapsed().as_secs_f64();
    let stage = Instant::now();
    bar.set_message("reachability");

    let grid = grid::Geometry::of(city);
    // Reachability, then the stranded ends of skyroads merged into their neighbours until
    // the graph is strongly connected or nothing more can be merged (each round merges one
    // segment of a chain; a chain of stranded segments is a few segments long).
    let mut merged_for_reachability = 0;
    let (n_seg, next_road, mut connected) = loop {
        let (n_seg, next_road) = edges::number(&mut floors)?;
        let connected = edges::connect(&floors, n_seg, grid, city.skyroads.segment_length_m);
        let merged = match connected.sccs.len() {
            1 => 0,
            _ => edges::merge_stranded(&mut floors, &connected, grid),
        };
        if merged == 0 {
            break (n_seg, next_road, connected);
        }
        merged_for_reachability += merged;
    };
    connected.merged_stranded = merged_for_reachability;
    let reach_seconds = stage.elapsed().as_secs_f64();
    let stage = Instant::now();
    bar.set_message("the graph");
    let mut assembled = graph::assemble(city, city_hash, &floors, n_seg, next_road, &connected)?;
    let graph_seconds = stage.elapsed().as_secs_f64();
    let stage = Instant::now();
    let k = landmarks::default_count(assembled.data.segments.len());
    bar.set_message(match k {
        0 => "no landmarks (more segments than a ground station holds)".to_string(),
        k => format!("choosing {k} landmarks"),
    });
    assembled.data.landmarks = landmarks::compute(&assembled.data, k);
    let landmark_seconds = stage.elapsed().as_secs_f64();

    let stage = Instant::now();
    bar.set_message("route figures");
    let d = &assembled.data;
    let routes = RouteGraph::new(&d.segments, d.edge_offsets.clone(), d.edge_targets.clone())
        .routes(ROUTE_SEED, Some(0.5 * city.skyroads.segment_length_m));
    let route_seconds = stage.elapsed().as_secs_f64();

    let summary = Summary::new(
        city,
        &floors,
        &connected,
        &assembled,
        next_road,
        routes,
        summary::Timings {
            floor_seconds,
            reach_seconds,
            graph_seconds,
            landmark_seconds,
            route_seconds,
            total_seconds: start.elapsed().as_secs_f64(),
        },
    );
    Ok(Built {
        data: assembled.data,
        floors,
        summary,
    })
}
