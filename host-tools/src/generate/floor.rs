//! One floor's stages, in order: keep-out cells and zones at its altitude -> psi (the
//! paper's boundary conditions, solved) -> skyroads (levels, bands, minimum width) ->
//! segments and the edges along them; and the floor's layout figures.
use skyroad_shared::Direction;

use super::grid::Geometry;
use super::keepout::{FloorKeepOut, KeepOut};
use super::laplace::SolveOptions;
use super::segments::{cut, Cutting, FloorSegments, Lanes};
use super::skyroads::{extract, BandInput, FloorSkyroads};
use super::stream::{floor_direction, solve_floor, StreamField};
use super::{BuildError, Keep};
use crate::city::City;
use crate::quality::{floor_layout, FloorLayout};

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

/// Floor `h` (0-based) of `city`. `normal` is the city with psi on [0, 1], which is what is
/// solved (see [`super::build_with`]); a kept psi is scaled back to the city's range.
pub fn run(
    city: &City,
    normal: &City,
    keepout: &KeepOut,
    h: u32,
    opts: &SolveOptions,
    keep: Keep,
) -> Result<FloorResult, BuildError> {
    let (nx, ny) = (city.grid.nx as usize, city.grid.ny as usize);
    let sk = &city.skyroads;
    let (psi_lo, psi_span) = (sk.psi_min, sk.psi_max - sk.psi_min);
    let z = city.altitude(h);
    let n1 = floor_direction(city, h);
    let ko = keepout.floor(city, z);
    let mut field = solve_floor(normal, n1, &ko, opts).map_err(|source| BuildError::Laplace {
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
        Geometry::of(city),
        &Cutting {
            segment_length_m: sk.segment_length_m,
            min_width_m: sk.min_width_m,
            lanes: sk.lane_width_m.map(|width_m| Lanes { width_m }),
        },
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
}
