//! Skyroads of one floor: bands between chosen streamline levels of psi, each at least
//! `min_width_m` wide everywhere (paper: "Safety", Delta_min).
//!
//! 1. Keep-in cells in gaps narrower than `min_width_m` are left out (no band could be wide
//!    enough there), repeated until stable.
//! 2. Levels: every keep-out zone's psi_o (so each zone is wrapped by skyroads on both sides),
//!    plus uniform levels spaced for bands of 1.25 x `min_width_m` in undisturbed flow.
//! 3. Band `k` holds the cells with `levels[k-1] <= psi < levels[k]`. Each round measures every
//!    band's width on the grid and removes levels: for a band thinner than `min_width_m`, one of
//!    its two bounding levels (a uniform one before a zone one; otherwise the side whose
//!    neighbour is thinner), and where two cells touch across more than one level (a band
//!    pinched to nothing), all but one of the levels between them. Merging a zone's level is
//!    safe: the zone's outline is itself a streamline, so the band forks around it.
//! 4. Any cell still narrower than the minimum is left out, and skyroads are the 4-connected
//!    pieces of the bands. Band `k` flows along +n1 when `k` is even and -n1 when odd, so
//!    touching skyroads always run opposite ways (rule 2): decided by band order, never by the
//!    order pieces are found.
//!
//! Width is measured as the chord of the band through each cell along 4 grid directions (the
//! two axes and the two diagonals) and the minimum taken; for a straight band at any angle
//! this is within 8% above its true width (worst at 22.5 degrees). Chords that leave the
//! domain through the inflow or outflow side are open (the band continues beyond).

use skyroad_shared::Direction;

pub use crate::generate::grid::{components, NONE};

/// Cells whose `|grad psi|` is below this fraction of the undisturbed flow's are dead water.
pub const DEAD_WATER: f64 = 0.1;

/// One skyroad: a connected piece of one band.
#[derive(Clone, Debug, PartialEq)]
pub struct Piece {
    /// Band index, counted from the psi_min side.
    pub band: u32,
    /// Direction of travel.
    pub direction: Direction,
    /// Number of cells.
    pub cells: usize,
    /// Narrowest chord, metres.
    pub min_width_m: f64,
}

/// The skyroads of one floor.
#[derive(Clone, Debug)]
pub struct FloorSkyroads {
    /// Per cell, the band index or [`NONE`].
    pub band: Vec<u32>,
    /// Per cell, the piece (skyroad, floor-local index) or [`NONE`].
    pub piece: Vec<u32>,
    /// The pieces.
    pub pieces: Vec<Piece>,
    /// Interior streamline levels kept, ascending.
    pub levels: Vec<f64>,
    /// Levels removed to meet the minimum width.
    pub merged_levels: usize,
    /// Keep-in cells on the floor.
    pub keep_in: usize,
    /// Keep-in cells left out because the gap is narrower than the minimum width.
    pub narrow_cells: usize,
    /// Keep-in cells left out as dead water (`|grad psi|` below [`DEAD_WATER`] of the
    /// undisturbed flow's).
    pub dead_cells: usize,
    /// Narrowest skyroad on the floor, metres (infinite if the floor has none).
    pub min_width_m: f64,
}

/// Inputs of the extraction for one floor.
pub struct BandInput<'a> {
    /// Cells along x.
    pub nx: usize,
    /// Cells along y.
    pub ny: usize,
    /// Cell side, metres.
    pub cell_m: f64,
    /// Nominal direction n1.
    pub n1: Direction,
    /// psi per cell.
    pub psi: &'a [f64],
    /// Per cell, keep-out zone (0 keep-in).
    pub zone: &'a [u32],
    /// psi_o per zone.
    pub zone_psi: &'a [f64],
    /// Boundary stream values.
    pub psi_min: f64,
    /// Boundary stream values.
    pub psi_max: f64,
    /// Minimum width, metres.
    pub min_width_m: f64,
}

/// Which sides of a window are open: `[x low, x high, y low, y high]`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Sides(pub [bool; 4]);

impl Sides {
    /// The inflow and outflow sides of a floor with nominal direction `n1` are open.
    pub fn of_floor(n1: Direction) -> Self {
        let x = n1.is_parallel(Direction::PlusX);
        Self([x, x, !x, !x])
    }
}

mod band_check;
mod levels;
mod thin;
mod widths;

use band_check::SortedCells;
use levels::{label_bands, merge, subdivide, Candidates, Level};
use thin::ThinBranches;
pub use thin::MAX_THIN_SHARE;
use widths::*;

/// How levels are merged ([`levels::merge`]; the tests compare it with a reference).
type Merge = fn(&BandInput<'_>, &[f64], &SortedCells, &[bool], &mut Vec<Level>, &mut ThinBranches);

/// Extracts the skyroads of one floor.
pub fn extract(inp: &BandInput<'_>) -> FloorSkyroads {
    extract_with(inp, merge)
}

/// [`extract`] with `merge` as the levels' merge.
fn extract_with(inp: &BandInput<'_>, merge: Merge) -> FloorSkyroads {
    let (nx, ny) = (inp.nx, inp.ny);
    let n = nx * ny;
    let keep_in = inp.zone.iter().filter(|&&z| z == 0).count();

    // 1. Dead water (a pocket where the flow nearly stops: no channel, a skyroad there would
    //    dead-end at a wall), then gaps too narrow for any skyroad.
    let extent_n2 = if inp.n1.is_parallel(Direction::PlusX) {
        ny
    } else {
        nx
    } as f64
        * inp.cell_m;
    let still = DEAD_WATER * (inp.psi_max - inp.psi_min) / extent_n2;
    let grad: Vec<f64> = (0..n).map(|i| grad_norm(inp, i)).collect();
    let mut usable: Vec<bool> = (0..n)
        .map(|i| inp.zone[i] == 0 && grad[i] >= still)
        .collect();
    let dead_cells = keep_in - usable.iter().filter(|&&u| u).count();
    peel_narrow(
        &mut usable,
        nx,
        ny,
        inp.cell_m,
        Sides::of_floor(inp.n1),
        inp.min_width_m,
    );

    // 2. Candidate levels.
    let span = inp.psi_max - inp.psi_min;
    let eps = 1e-9 * span;
    let mut levels: Vec<Level> = Vec::new();
    let mut seen_zone = vec![false; inp.zone_psi.len()];
    for &z in inp.zone {
        if z != 0 {
            seen_zone[z as usize - 1] = true;
        }
    }
    for (k, &p) in inp.zone_psi.iter().enumerate() {
        if seen_zone[k] && p > inp.psi_min + eps && p < inp.psi_max - eps {
            levels.push(Level { psi: p, zones: 1 });
        }
    }
    levels.sort_by(|a, b| a.psi.total_cmp(&b.psi));
    // Zones on one level (equal values, as on a lattice) count together.
    levels.dedup_by(|b, a| {
        let same = (b.psi - a.psi).abs() <= eps;
        if same {
            a.zones += b.zones;
        }
        same
    });
    let candidates = levels.len();

    // 3. Merge zone levels until every band is wide enough and none is pinched out; then
    //    add levels inside each band where the width allows; then check once more.
    //    The zones' own levels are tried first, so a zone merged away for a thin band in one
    //    place gets its level back where the band it was merged into is wide enough.
    let mut branches = ThinBranches::new(n);
    let sorted = SortedCells::new(inp, &grad, &usable);
    merge(inp, &grad, &sorted, &usable, &mut levels, &mut branches);
    let zone_levels_kept = levels.len();
    for which in [Candidates::Zones, Candidates::All] {
        subdivide(inp, &grad, &sorted, &mut levels, which, &mut branches);
    }
    let added = levels.len() - zone_levels_kept;
    merge(inp, &grad, &sorted, &usable, &mut levels, &mut branches);

    // 4. Whatever is still too narrow stays out; then the pieces.
    let mut band = label_bands(inp, &usable, &levels);
    loop {
        let w = band_widths(inp, &grad, &band, &levels);
        let mut changed = false;
        for i in 0..n {
            if band[i] != NONE && w[i] < inp.min_width_m {
                band[i] = NONE;
                changed = true;
            }
        }
        if !changed {
            break;
        }
    }
    let w = band_widths(inp, &grad, &band, &levels);
    let (piece, piece_band) = components(&band, nx, ny);
    let mut pieces: Vec<Piece> = piece_band
        .iter()
        .map(|&b| Piece {
            band: b,
            direction: if b % 2 == 0 {
                inp.n1
            } else {
                inp.n1.opposite()
            },
            cells: 0,
            min_width_m: f64::INFINITY,
        })
        .collect();
    for i in 0..n {
        if piece[i] != NONE {
            let p = &mut pieces[piece[i] as usize];
            p.cells += 1;
            p.min_width_m = p.min_width_m.min(w[i]);
        }
    }
    let covered = band.iter().filter(|&&b| b != NONE).count();
    let min_width_m = pieces
        .iter()
        .map(|p| p.min_width_m)
        .fold(f64::INFINITY, f64::min);
    FloorSkyroads {
        band,
        piece,
        pieces,
        levels: levels.iter().map(|l| l.psi).collect(),
        merged_levels: candidates + added - levels.len(),
        keep_in,
        narrow_cells: keep_in - dead_cells - covered,
        dead_cells,
        min_width_m,
    }
}

/// A drawn floor of 1 m cells: psi from 0 to `psi_max`, no zone values (for the tests).
#[cfg(test)]
pub(super) fn drawn<'a>(
    nx: usize,
    ny: usize,
    n1: Direction,
    psi: &'a [f64],
    zone: &'a [u32],
    psi_max: f64,
    min_width_m: f64,
) -> BandInput<'a> {
    BandInput {
        nx,
        ny,
        cell_m: 1.0,
        n1,
        psi,
        zone,
        zone_psi: &[],
        psi_min: 0.0,
        psi_max,
        min_width_m,
    }
}
