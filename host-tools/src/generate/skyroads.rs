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

/// The directions chords are measured along, `(dx, dy, length of a step in cells)`: the two
/// axes, then the two diagonals.
const CHORD_DIRECTIONS: [(isize, isize, f64); 4] = [
    (1, 0, 1.0),
    (0, 1, 1.0),
    (1, 1, std::f64::consts::SQRT_2),
    (1, -1, std::f64::consts::SQRT_2),
];

/// Per cell, the shortest chord (metres) through it of the run of cells with the same class,
/// over the axes and diagonals. `INFINITY` for cells of class [`NONE`]; a chord that leaves
/// the domain through an open side does not count (the band goes on beyond it).
pub fn chord_widths(
    cls: &[u32],
    nx: usize,
    ny: usize,
    cell_m: f64,
    open: Sides,
    diagonals: bool,
) -> Vec<f64> {
    let mut best = vec![f64::INFINITY; nx * ny];
    let (w, h) = (nx as isize, ny as isize);
    let inside = |x: isize, y: isize| x >= 0 && y >= 0 && x < w && y < h;
    // Leaving the grid from (x, y) by (dx, dy): through an open side?
    let exits_open = |x: isize, y: isize, dx: isize, dy: isize| {
        let (px, py) = (x + dx, y + dy);
        (px < 0 && open.0[0])
            || (px >= w && open.0[1])
            || (py < 0 && open.0[2])
            || (py >= h && open.0[3])
    };
    axis_chords(cls, nx, ny, cell_m, open, &mut best, |c| c != NONE);
    let mut line: Vec<usize> = Vec::with_capacity(nx.max(ny));
    for &(dx, dy, step) in &CHORD_DIRECTIONS[2..if diagonals { 4 } else { 2 }] {
        // Every line of this direction starts at a cell whose predecessor is off the grid:
        // on the column x = 0 (unless dx = 0) and on the row the direction enters from.
        let entry_row = if dy > 0 { 0 } else { h - 1 };
        let column = (0..h).filter(move |_| dx != 0).map(|y| (0, y));
        let row = (0..w)
            .filter(move |&x| dy != 0 && !(dx != 0 && x == 0))
            .map(move |x| (x, entry_row));
        for (x0, y0) in column.chain(row) {
            debug_assert!(!inside(x0 - dx, y0 - dy));
            line.clear();
            let (mut x, mut y) = (x0, y0);
            while inside(x, y) {
                line.push(y as usize * nx + x as usize);
                x += dx;
                y += dy;
            }
            let (xe, ye) = (x - dx, y - dy);
            let open_start = exits_open(x0, y0, -dx, -dy);
            let open_end = exits_open(xe, ye, dx, dy);
            let mut start = 0;
            while start < line.len() {
                let c = cls[line[start]];
                let mut end = start + 1;
                while end < line.len() && cls[line[end]] == c {
                    end += 1;
                }
                let escapes = (start == 0 && open_start) || (end == line.len() && open_end);
                if c != NONE && !escapes {
                    let width = (end - start) as f64 * step * cell_m;
                    for &i in &line[start..end] {
                        best[i] = best[i].min(width);
                    }
                }
                start = end;
            }
        }
    }
    best
}

/// Leaves out every usable cell whose chord (along the axes or the diagonals, measured as in
/// [`chord_widths`]) through the usable cells is shorter than `min_width_m`, until none is
/// left: the result is the largest set of cells that are all wide enough within the set.
///
/// Removing cells only shortens chords, so that set is unique and any order of removal that
/// only removes cells narrow in the current set reaches it. After one full measure, only the
/// runs next to a removed cell (along each direction) can have changed; each is walked only
/// until it is known to be wide enough, so a round costs a few cells per removed cell instead
/// of a pass over the floor.
pub fn peel_narrow(
    usable: &mut [bool],
    nx: usize,
    ny: usize,
    cell_m: f64,
    open: Sides,
    min_width_m: f64,
) {
    let cls: Vec<u32> = usable.iter().map(|&u| if u { 0 } else { NONE }).collect();
    let w = chord_widths(&cls, nx, ny, cell_m, open, true);
    let mut doomed = vec![false; usable.len()];
    let mut narrow: Vec<usize> = (0..usable.len())
        .filter(|&i| usable[i] && w[i] < min_width_m)
        .collect();
    drop((cls, w));
    for &i in &narrow {
        doomed[i] = true;
    }
    let (wi, hi) = (nx as isize, ny as isize);
    // The fewest cells a chord along each direction needs to be wide enough.
    let need = CHORD_DIRECTIONS.map(|(_, _, step)| {
        let mut k = 1usize;
        while (k as f64) * step * cell_m < min_width_m {
            k += 1;
        }
        k
    });
    let exits_open = |x: isize, y: isize| {
        (x < 0 && open.0[0])
            || (x >= wi && open.0[1])
            || (y < 0 && open.0[2])
            || (y >= hi && open.0[3])
    };
    let inside = |x: isize, y: isize| x >= 0 && y >= 0 && x < wi && y < hi;
    let at = |x: isize, y: isize| y as usize * nx + x as usize;
    let mut run: Vec<usize> = Vec::new();
    let mut next = Vec::new();
    while !narrow.is_empty() {
        for &i in &narrow {
            usable[i] = false;
        }
        for &i in &narrow {
            let (x, y) = ((i % nx) as isize, (i / nx) as isize);
            for (d, &(dx, dy, _)) in CHORD_DIRECTIONS.iter().enumerate() {
                for sign in [1isize, -1] {
                    let (sx, sy) = (x + sign * dx, y + sign * dy);
                    if !inside(sx, sy) || !usable[at(sx, sy)] {
                        continue;
                    }
                    // The run through (sx, sy) starts next to the removed cell and goes on
                    // in the `sign` direction: walk it, up to `need` cells.
                    run.clear();
                    let (mut cx, mut cy) = (sx, sy);
                    while inside(cx, cy) && usable[at(cx, cy)] && run.len() < need[d] {
                        run.push(at(cx, cy));
                        cx += sign * dx;
                        cy += sign * dy;
                    }
                    if run.len() >= need[d] || exits_open(cx, cy) {
                        continue;
                    }
                    for &j in &run {
                        if !doomed[j] {
                            doomed[j] = true;
                            next.push(j);
                        }
                    }
                }
            }
        }
        std::mem::swap(&mut narrow, &mut next);
        next.clear();
    }
}

/// Lowers `best` of every cell of a class `pick` selects to its chords along the two axes
/// (rows are contiguous, columns a fixed stride apart), as [`chord_widths`] measures them.
fn axis_chords(
    cls: &[u32],
    nx: usize,
    ny: usize,
    cell_m: f64,
    open: Sides,
    best: &mut [f64],
    pick: impl Fn(u32) -> bool,
) {
    for (count, len, along, across, lo_open, hi_open) in [
        (ny, nx, 1, nx, open.0[0], open.0[1]),
        (nx, ny, nx, 1, open.0[2], open.0[3]),
    ] {
        for line in 0..count {
            let base = line * across;
            let mut start = 0;
            while start < len {
                let c = cls[base + start * along];
                let mut end = start + 1;
                while end < len && cls[base + end * along] == c {
                    end += 1;
                }
                let escapes = (start == 0 && lo_open) || (end == len && hi_open);
                if pick(c) && !escapes {
                    let width = (end - start) as f64 * cell_m;
                    for k in start..end {
                        let b = &mut best[base + k * along];
                        if width < *b {
                            *b = width;
                        }
                    }
                }
                start = end;
            }
        }
    }
}

/// Per cell, the width of its band there: the smaller of the band's chords along the two
/// axes (what the grid holds) and the stream-tube width `(psi_hi - psi_lo) / |grad psi|` of the
/// band's psi range (the true perpendicular width of the tube in the continuum, which the
/// chords overestimate for oblique bands). Diagonal chords are not used for bands: on a
/// 2-cell-wide band every staircase step of the raster would read as one cell.
fn band_widths(inp: &BandInput<'_>, grad: &[f64], band: &[u32], levels: &[Level]) -> Vec<f64> {
    let mut w = vec![f64::INFINITY; inp.nx * inp.ny];
    let open = Sides::of_floor(inp.n1);
    axis_chords(band, inp.nx, inp.ny, inp.cell_m, open, &mut w, |b| {
        b != NONE
    });
    for (i, &b) in band.iter().enumerate() {
        if b != NONE {
            tube_width(inp, grad, levels, b, i, &mut w[i]);
        }
    }
    w
}

/// Lowers `w` (a chord) to the stream-tube width of band `b` at cell `i`.
fn tube_width(inp: &BandInput<'_>, grad: &[f64], levels: &[Level], b: u32, i: usize, w: &mut f64) {
    let k = b as usize;
    let lo = if k == 0 {
        inp.psi_min
    } else {
        levels[k - 1].psi
    };
    let hi = levels.get(k).map_or(inp.psi_max, |l| l.psi);
    let g = grad[i];
    if g > 0.0 {
        *w = w.min((hi - lo) / g);
    }
}

/// [`band_widths`] in place for `cells`, all the cells of one band, which is all that is
/// visited: each run along an axis is walked once, from its first cell. Returns the band's
/// narrowest width.
fn measure_band(
    inp: &BandInput<'_>,
    grad: &[f64],
    band: &[u32],
    levels: &[Level],
    cells: &[u32],
    w: &mut [f64],
) -> f64 {
    let (nx, ny) = (inp.nx, inp.ny);
    let open = Sides::of_floor(inp.n1).0;
    for &i in cells {
        w[i as usize] = f64::INFINITY;
    }
    for &i in cells {
        let i = i as usize;
        let b = band[i];
        let (x, y) = (i % nx, i / nx);
        for (s, stride, len, lo_open, hi_open) in
            [(x, 1, nx, open[0], open[1]), (y, nx, ny, open[2], open[3])]
        {
            if s > 0 && band[i - stride] == b {
                continue;
            }
            let mut k = 1;
            while s + k < len && band[i + k * stride] == b {
                k += 1;
            }
            if (s == 0 && lo_open) || (s + k == len && hi_open) {
                continue;
            }
            let width = k as f64 * inp.cell_m;
            for t in 0..k {
                let c = &mut w[i + t * stride];
                if width < *c {
                    *c = width;
                }
            }
        }
    }
    let mut narrowest = f64::INFINITY;
    for &i in cells {
        let i = i as usize;
        tube_width(inp, grad, levels, band[i], i, &mut w[i]);
        narrowest = narrowest.min(w[i]);
    }
    narrowest
}

/// Per band, its narrowest width.
fn band_minima(band: &[u32], w: &[f64], bands: usize) -> Vec<f64> {
    let mut band_w = vec![f64::INFINITY; bands];
    for (&b, &wi) in band.iter().zip(w) {
        if b != NONE {
            let m = &mut band_w[b as usize];
            *m = m.min(wi);
        }
    }
    band_w
}

/// Touching cells more than one band apart, in grid order (each cell, then its neighbour in
/// +x and in +y). Removing levels only brings labels closer, so no pinch ever appears later.
fn pinch_pairs(band: &[u32], nx: usize, ny: usize) -> Vec<(u32, u32)> {
    let mut out = Vec::new();
    for iy in 0..ny {
        for ix in 0..nx {
            let i = iy * nx + ix;
            if band[i] == NONE {
                continue;
            }
            for j in [(ix + 1 < nx).then(|| i + 1), (iy + 1 < ny).then(|| i + nx)]
                .into_iter()
                .flatten()
            {
                if band[j] != NONE && band[i].abs_diff(band[j]) >= 2 {
                    out.push((i as u32, j as u32));
                }
            }
        }
    }
    out
}

/// `|grad psi|` at cell `i` (per metre), central differences, one-sided at the domain edge.
fn grad_norm(inp: &BandInput<'_>, i: usize) -> f64 {
    let (nx, ny, c, psi) = (inp.nx, inp.ny, inp.cell_m, inp.psi);
    let (ix, iy) = (i % nx, i / nx);
    let (xl, xr) = (ix.saturating_sub(1), (ix + 1).min(nx - 1));
    let (yl, yr) = (iy.saturating_sub(1), (iy + 1).min(ny - 1));
    let gx = (psi[iy * nx + xr] - psi[iy * nx + xl]) / ((xr - xl).max(1) as f64 * c);
    let gy = (psi[yr * nx + ix] - psi[yl * nx + ix]) / ((yr - yl).max(1) as f64 * c);
    (gx * gx + gy * gy).sqrt()
}

/// Usable cells sorted by psi, to measure one candidate band on its own cells only.
struct SortedCells {
    idx: Vec<u32>,
    psi: Vec<f64>,
    grad: Vec<f64>,
    /// psi per cell of the floor, NaN where not usable (so no band contains it).
    masked: Vec<f64>,
    /// The floor's open sides (inflow and outflow).
    open: [bool; 4],
    /// The fewest cells in a row that are at least the minimum width.
    enough: usize,
}

impl SortedCells {
    fn new(inp: &BandInput<'_>, grad: &[f64], usable: &[bool]) -> Self {
        // Sorted by psi's total order (as `total_cmp`), ties by cell: the key's bits.
        let key = |p: f64| {
            let b = p.to_bits();
            b ^ ((((b as i64) >> 63) as u64) | (1 << 63))
        };
        let mut keyed: Vec<(u64, u32)> = (0..usable.len() as u32)
            .filter(|&i| usable[i as usize])
            .map(|i| (key(inp.psi[i as usize]), i))
            .collect();
        keyed.sort_unstable();
        let idx: Vec<u32> = keyed.into_iter().map(|(_, i)| i).collect();
        let psi = idx.iter().map(|&i| inp.psi[i as usize]).collect();
        let grad = idx.iter().map(|&i| grad[i as usize]).collect();
        let masked = usable
            .iter()
            .zip(inp.psi)
            .map(|(&u, &p)| if u { p } else { f64::NAN })
            .collect();
        let mut enough = 1;
        while (enough as f64) * inp.cell_m < inp.min_width_m {
            enough += 1;
        }
        Self {
            idx,
            psi,
            grad,
            masked,
            open: Sides::of_floor(inp.n1).0,
            enough,
        }
    }

    /// Whether the band `lo <= psi < hi` (`psi <= hi` for the top band) has cells and is at
    /// least the minimum width everywhere, measured as in [`band_widths`]. On failure, the
    /// highest psi among the cells that are too narrow (`lo` for an empty band).
    fn band_check(&self, inp: &BandInput<'_>, lo: f64, hi: f64, top: bool) -> Result<(), f64> {
        let (a, b) = self.span(lo, hi, top);
        if a >= b {
            return Err(lo);
        }
        // The stream-tube width first: cheap, and where the flow squeezes it settles most
        // candidates before any chord is measured.
        if let Some(p) = self.steepest(a, b, (hi - lo) / inp.min_width_m) {
            return Err(p);
        }
        // The same measure as `chord_widths` along the two axes, walked run by run from each
        // run's first cell (its predecessor is outside the band), so only the band's own
        // cells are visited: every run shorter than the minimum (and closed at both ends)
        // fails, and with it each of its cells.
        let in_band = self.in_band(lo, hi, top);
        let mut worst_psi: Option<f64> = None;
        for &i in &self.idx[a..b] {
            let i = i as usize;
            let (x, y) = (i % inp.nx, i / inp.nx);
            for (axis, s, stride) in [(Axis::X, x, 1), (Axis::Y, y, inp.nx)] {
                if s > 0 && in_band(i - stride) {
                    continue;
                }
                if let Some(m) = self.short_run(inp, i, (s, stride), axis, &in_band) {
                    worst_psi = Some(worst_psi.map_or(m, |w| w.max(m)));
                }
            }
        }
        match worst_psi {
            Some(p) => Err(p),
            None => Ok(()),
        }
    }

    /// Whether the band `lo <= psi < hi` is wide enough once its thin branches are left out
    /// ([`ThinBranches`]).
    fn thin_ok(
        &self,
        inp: &BandInput<'_>,
        grad: &[f64],
        branches: &mut ThinBranches,
        lo: f64,
        hi: f64,
        top: bool,
    ) -> bool {
        if let Some(k) = branches.known(lo, hi, top) {
            return k;
        }
        let (a, b) = self.span(lo, hi, top);
        // Cells whose stream tube is too thin are left out whatever else happens: when they
        // are most of the band (a candidate level just above `lo`), the answer is no, read
        // off the sorted gradients without walking the grid.
        let floor = (hi - lo) / inp.min_width_m;
        let tube_thin = self.grad[a..b].iter().filter(|&&g| g > floor).count();
        if a >= b || tube_thin as f64 > MAX_THIN_SHARE * (b - a) as f64 {
            return false;
        }
        branches.band_can_leave_out(inp, grad, (lo, hi, top), &self.idx[a..b])
    }

    /// The cells of band `b` between `levels`, as [`label_bands`] labels them.
    fn band_cells(&self, levels: &[Level], b: usize) -> &[u32] {
        let a = match b {
            0 => 0,
            _ => self.psi.partition_point(|&p| p < levels[b - 1].psi),
        };
        let e = levels
            .get(b)
            .map_or(self.psi.len(), |l| self.psi.partition_point(|&p| p < l.psi));
        &self.idx[a..e.max(a)]
    }

    /// The sorted cells `a..b` of the band `lo <= psi < hi` (`psi <= hi` for the top band).
    fn span(&self, lo: f64, hi: f64, top: bool) -> (usize, usize) {
        let a = self.psi.partition_point(|&p| p < lo);
        let b = if top {
            self.psi.len()
        } else {
            self.psi.partition_point(|&p| p < hi)
        };
        (a, b)
    }

    /// Whether grid cell `j` lies in the band `lo <= psi < hi` (`psi <= hi` for the top band).
    fn in_band(&self, lo: f64, hi: f64, top: bool) -> impl Fn(usize) -> bool + '_ {
        move |j| {
            let p = self.masked[j];
            p >= lo && (top || p < hi)
        }
    }

    /// The highest psi among the sorted cells `a..b` whose gradient exceeds `tube_floor`
    /// (their stream tube is too thin), if any.
    fn steepest(&self, a: usize, b: usize, tube_floor: f64) -> Option<f64> {
        self.grad[a..b]
            .iter()
            .zip(&self.psi[a..b])
            .filter(|(&g, _)| g > tube_floor)
            .map(|(_, &p)| p)
            .fold(None, |m: Option<f64>, p| Some(m.map_or(p, |m| m.max(p))))
    }

    /// [`SortedCells::band_check`] of the band `lo <= psi < hi`, given that the band
    /// `from <= psi < hi` (`from <= lo`) passed it: the same answer, measuring only what the
    /// cells `from <= psi < lo` took away. A run of the new band that does not end next to
    /// one of those cells is a whole run of the old band, which passed; so every narrow run
    /// starts or ends next to a removed cell, and is measured from there.
    /// `tube` is [`SortedCells::tube_max`] of the band `from <= psi < hi`.
    fn upper_check(
        &self,
        inp: &BandInput<'_>,
        from: f64,
        lo: f64,
        hi: f64,
        top: bool,
        tube: &TubeMax,
    ) -> Result<(), f64> {
        let (a, b) = self.span(lo, hi, top);
        debug_assert_eq!(b, tube.end);
        if a >= b {
            return Err(lo);
        }
        // The stream-tube width shrinks with the band everywhere: the same test as in
        // band_check, whose answer is the highest psi of a cell with too steep a gradient.
        if let Some(k) = tube.last_above(a, (hi - lo) / inp.min_width_m) {
            return Err(self.psi[k]);
        }
        let in_band = self.in_band(lo, hi, top);
        let mut worst: Option<f64> = None;
        let (r, _) = self.span(from, hi, top);
        for &j in &self.idx[r..a] {
            let j = j as usize;
            let (x, y) = (j % inp.nx, j / inp.nx);
            for (axis, s, stride, len) in [(Axis::X, x, 1, inp.nx), (Axis::Y, y, inp.nx, inp.ny)] {
                let mut note = |m: Option<f64>| {
                    if let Some(m) = m {
                        worst = Some(worst.map_or(m, |w: f64| w.max(m)));
                    }
                };
                // The run that starts after the removed cell.
                if s + 1 < len && in_band(j + stride) {
                    note(self.short_run(inp, j + stride, (s + 1, stride), axis, &in_band));
                }
                // The run that ends before it: back to its start, unless it is long enough.
                if s > 0 && in_band(j - stride) {
                    let (mut k, mut t, mut cells) = (j - stride, s - 1, 1);
                    while t > 0 && cells < self.enough && in_band(k - stride) {
                        k -= stride;
                        t -= 1;
                        cells += 1;
                    }
                    if cells < self.enough {
                        note(self.short_run(inp, k, (t, stride), axis, &in_band));
                    }
                }
            }
        }
        match worst {
            Some(p) => Err(p),
            None => Ok(()),
        }
    }

    /// The gradient's suffix maxima over the sorted cells of the band `lo <= psi < hi`.
    fn tube_max(&self, lo: f64, hi: f64, top: bool) -> TubeMax {
        let (start, end) = self.span(lo, hi, top);
        let mut max = self.grad[start..end.max(start)].to_vec();
        for k in (1..max.len()).rev() {
            max[k - 1] = max[k - 1].max(max[k]);
        }
        TubeMax { start, end, max }
    }

    /// [`SortedCells::band_check`] of the growing band `lo <= psi < hi` in `subdivide`'s
    /// scan, given that `lo <= psi < from` passed: only the cells with `from <= psi < hi` can
    /// fail now. The old cells' tube width only grew with `hi`, and a run of old cells alone
    /// is a run the earlier check passed, so every new failure is a run through a new cell;
    /// each such run is measured once, from its first new cell. The search stops at the first
    /// narrow run (the psi returned is then only a bound); `hint` keeps that run's first cell
    /// between calls and is tried first, since where the band was too narrow it mostly still
    /// is.
    fn lower_check(
        &self,
        inp: &BandInput<'_>,
        lo: f64,
        from: f64,
        hi: f64,
        hint: &mut Option<u32>,
    ) -> Result<(), f64> {
        let (first, b) = self.span(lo, hi, false);
        if first >= b {
            return Err(lo);
        }
        let (a, _) = self.span(from.max(lo), hi, false);
        if let Some(p) = self.steepest(a, b, (hi - lo) / inp.min_width_m) {
            return Err(p);
        }
        let in_band = self.in_band(lo, hi, false);
        let is_new = |j: usize| self.masked[j] >= from;
        if let Some(h) = *hint {
            let h = h as usize;
            if in_band(h) {
                for axis in [Axis::X, Axis::Y] {
                    let first = self.run_start(inp, h, axis, &in_band);
                    let at = axis.coord(inp.nx, first);
                    if let Some(m) = self.short_run(inp, first, at, axis, &in_band) {
                        return Err(m);
                    }
                }
            }
        }
        for &i in &self.idx[a..b] {
            let i = i as usize;
            let (x, y) = (i % inp.nx, i / inp.nx);
            for (axis, s, stride) in [(Axis::X, x, 1), (Axis::Y, y, inp.nx)] {
                // Back to the run's start, unless an earlier new cell of the run owns it or
                // the run is already long enough.
                let (mut j, mut t, mut cells) = (i, s, 1);
                let mut owned = false;
                while t > 0 && cells < self.enough && in_band(j - stride) {
                    j -= stride;
                    t -= 1;
                    cells += 1;
                    if is_new(j) {
                        owned = true;
                        break;
                    }
                }
                if owned || cells >= self.enough {
                    continue;
                }
                if let Some(m) = self.short_run(inp, j, (t, stride), axis, &in_band) {
                    *hint = Some(j as u32);
                    return Err(m);
                }
            }
        }
        Ok(())
    }

    /// The first cell of the run along `axis` through band cell `i`.
    fn run_start(
        &self,
        inp: &BandInput<'_>,
        mut i: usize,
        axis: Axis,
        in_band: &impl Fn(usize) -> bool,
    ) -> usize {
        let (mut s, stride) = axis.coord(inp.nx, i);
        while s > 0 && in_band(i - stride) {
            i -= stride;
            s -= 1;
        }
        i
    }

    /// For the run along `axis` starting at band cell `i`: `Some(highest psi on it)` when it
    /// is shorter than the minimum width and closed at both ends, `None` when it is fine.
    fn short_run(
        &self,
        inp: &BandInput<'_>,
        i: usize,
        (s, stride): (usize, usize),
        axis: Axis,
        in_band: &impl Fn(usize) -> bool,
    ) -> Option<f64> {
        let floor = self.open;
        let (len, lo_open, hi_open) = match axis {
            Axis::X => (inp.nx, floor[0], floor[1]),
            Axis::Y => (inp.ny, floor[2], floor[3]),
        };
        // A run that reaches `enough` cells is wide enough whatever follows: stop there.
        let enough = self.enough;
        let mut k = s + 1;
        let mut m = self.masked[i];
        while k < len && k - s < enough && in_band(i + (k - s) * stride) {
            let v = self.masked[i + (k - s) * stride];
            if v > m {
                m = v;
            }
            k += 1;
        }
        if k - s >= enough {
            return None;
        }
        let escapes = (s == 0 && lo_open) || (k == len && hi_open);
        (!escapes && (k - s) as f64 * inp.cell_m < inp.min_width_m).then_some(m)
    }
}

/// `max[k - start]` is the largest gradient among the sorted cells `k..end`: non-increasing in
/// `k`, so the last cell above a threshold is found by bisection.
struct TubeMax {
    start: usize,
    end: usize,
    max: Vec<f64>,
}

impl TubeMax {
    /// The last sorted cell `k` in `a..end` (`a >= start`) with a gradient above `t`.
    fn last_above(&self, a: usize, t: f64) -> Option<usize> {
        let tail = &self.max[a - self.start..];
        match tail.partition_point(|&g| g > t) {
            0 => None,
            n => Some(a + n - 1),
        }
    }
}

/// A grid axis along which band runs are measured.
#[derive(Clone, Copy)]
enum Axis {
    X,
    Y,
}

impl Axis {
    /// Cell `i`'s coordinate along the axis, and the index stride of one step along it.
    fn coord(self, nx: usize, i: usize) -> (usize, usize) {
        match self {
            Axis::X => (i % nx, 1),
            Axis::Y => (i / nx, nx),
        }
    }
}

/// Adds levels inside the bands between the current levels wherever both parts stay at least
/// the minimum width: scanning up from each band's lower level in steps of a quarter of the
/// minimum width (in undisturbed flow), the first level that leaves a wide enough band below
/// and above is taken.
/// Which levels [`subdivide`] tries.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Candidates {
    /// The zones' own psi_o only.
    Zones,
    /// The zones' and uniform steps.
    All,
}

fn subdivide(
    inp: &BandInput<'_>,
    grad: &[f64],
    sorted: &SortedCells,
    levels: &mut Vec<Level>,
    which: Candidates,
    branches: &mut ThinBranches,
) {
    let span = inp.psi_max - inp.psi_min;
    let extent_n2 = if inp.n1.is_parallel(Direction::PlusX) {
        inp.ny
    } else {
        inp.nx
    } as f64
        * inp.cell_m;
    let step = span * 0.25 * inp.min_width_m / extent_n2;
    let mut bounds: Vec<f64> = vec![inp.psi_min];
    bounds.extend(levels.iter().map(|l| l.psi));
    bounds.push(inp.psi_max);
    let zone_psi: Vec<f64> = inp
        .zone_psi
        .iter()
        .copied()
        .filter(|&z| z > inp.psi_min && z < inp.psi_max)
        .collect();
    let mut out = Vec::with_capacity(levels.len());
    for (k, pair) in bounds.windows(2).enumerate() {
        let (a, b) = (pair[0], pair[1]);
        let top = k + 2 == bounds.len();
        if k > 0 {
            out.push(levels[k - 1]);
        }
        // Candidates: uniform steps, and the merged zones' own levels (a zone wrapped by a
        // level is preferred; its outline is a streamline).
        let mut cands: Vec<f64> = zone_psi
            .iter()
            .copied()
            .filter(|&z| z > a + 2.0 * step && z < b - 2.0 * step)
            .collect();
        let mut c = a + 4.0 * step;
        while which == Candidates::All && c < b - 2.0 * step {
            cands.push(c);
            c += step;
        }
        cands.sort_by(f64::total_cmp);
        cands.dedup();
        let mut lo = a;
        // The lowest level `r` whose band `[r, b)` above is known to pass, so the band above
        // a higher candidate is measured from it by `upper_check`.
        let mut upper_from = sorted.band_check(inp, a, b, top).is_ok().then_some(a);
        let tube = sorted.tube_max(a, b, top);
        // Raising the level only shrinks the band above it, so a cell too narrow there stays
        // too narrow for every level up to its own psi: those candidates are skipped.
        let mut hopeless_below = f64::NEG_INFINITY;
        let mut hint = None;
        // The lower band [lo, passed) is known to be wide enough.
        let mut passed = lo;
        for &c in &cands {
            if c < lo + 2.0 * step || c <= hopeless_below {
                continue;
            }
            if sorted.lower_check(inp, lo, passed, c, &mut hint).is_ok() {
                passed = c;
            } else if !sorted.thin_ok(inp, grad, branches, lo, c, false) {
                continue;
            }
            let upper = match upper_from {
                Some(r) => sorted.upper_check(inp, r, c, b, top, &tube),
                None => sorted.band_check(inp, c, b, top),
            };
            let strict = upper.is_ok();
            if strict || sorted.thin_ok(inp, grad, branches, c, b, top) {
                upper_from = strict.then_some(c);
                out.push(Level {
                    psi: c,
                    zones: zone_psi.iter().filter(|&&z| z == c).count() as u32,
                });
                lo = c;
                passed = c;
                hint = None;
            } else if let Err(p) = upper {
                hopeless_below = p;
            }
        }
    }
    *levels = out;
}

#[derive(Clone, Copy, Debug)]
struct Level {
    psi: f64,
    /// Keep-out zones whose psi_o this level is (0: a level added for width). A zone's level
    /// is its outline's streamline, so the zone is wrapped by the bands on both sides.
    zones: u32,
}

impl Level {
    fn zone(self) -> bool {
        self.zones > 0
    }
}

fn label_bands(inp: &BandInput<'_>, usable: &[bool], levels: &[Level]) -> Vec<u32> {
    inp.psi
        .iter()
        .zip(usable)
        .map(|(&p, &u)| {
            if u {
                levels.partition_point(|l| l.psi <= p) as u32
            } else {
                NONE
            }
        })
        .collect()
}

/// The most of a band's cells that may be left out as thin branches.
pub const MAX_THIN_SHARE: f64 = 0.5;

/// Thin fork branches: a band that forks around a building and is thinner than the minimum on
/// one side only can leave that branch out (its cells stay uncovered) and keep the level, if
/// what is left is still wide enough everywhere, no connected piece of the band is cut in two
/// (a skyroad cut in two would dead-end where its thin cells went; a piece thin all over, a
/// sliver in a pocket, may go whole) and at most [`MAX_THIN_SHARE`] of its cells go. Merging the level instead would fold the band into its
/// neighbour, and the building into one skyroad that forks around it; this keeps the building
/// between two skyroads.
struct ThinBranches {
    /// Per floor cell while a band is checked: [`OUT_OF_BAND`], [`KEPT`], [`DOOMED`] (kept
    /// until its round of the peel) or [`LEFT_OUT`]; all [`OUT_OF_BAND`] between checks.
    state: Vec<u8>,
    /// Per floor cell while a band is checked: the cut check's stamp (which region's edge
    /// cell it is, which search reached it), or [`NONE`].
    stamp: Vec<u32>,
    /// Answers so far, by band `(lo, hi, top)`: a band's cells are fixed by its two levels,
    /// and merge rounds and subdivide ask about the same bands again and again.
    known: std::collections::HashMap<(u64, u64, bool), bool>,
}

const OUT_OF_BAND: u8 = 0;
const KEPT: u8 = 1;
const DOOMED: u8 = 2;
const LEFT_OUT: u8 = 3;
/// A kept cell the search for the pieces after the peel has reached.
const SEEN: u8 = 4;

impl ThinBranches {
    fn new(n: usize) -> Self {
        Self {
            state: vec![OUT_OF_BAND; n],
            stamp: vec![NONE; n],
            known: Default::default(),
        }
    }

    /// The psi range of band `b` and whether it is the top band.
    fn range(inp: &BandInput<'_>, levels: &[Level], b: usize) -> (f64, f64, bool) {
        let lo = if b == 0 {
            inp.psi_min
        } else {
            levels[b - 1].psi
        };
        let hi = levels.get(b).map_or(inp.psi_max, |l| l.psi);
        (lo, hi, b == levels.len())
    }

    /// The answer for the band `lo <= psi < hi` (`<= hi` on top), if known.
    fn known(&self, lo: f64, hi: f64, top: bool) -> Option<bool> {
        self.known.get(&(lo.to_bits(), hi.to_bits(), top)).copied()
    }

    /// Whether the band `lo <= psi < hi` (`<= hi` on top; its `cells`) is wide enough once
    /// its thin branches are left out.
    fn band_can_leave_out(
        &mut self,
        inp: &BandInput<'_>,
        grad: &[f64],
        (lo, hi, top): (f64, f64, bool),
        cells: &[u32],
    ) -> bool {
        if let Some(k) = self.known(lo, hi, top) {
            return k;
        }
        let ok = !cells.is_empty() && self.measure(inp, grad, hi - lo, cells);
        for &i in cells {
            self.state[i as usize] = OUT_OF_BAND;
            self.stamp[i as usize] = NONE;
        }
        self.known.insert((lo.to_bits(), hi.to_bits(), top), ok);
        ok
    }

    /// The check itself, on the floor-sized scratch (left for the caller to clear); `dpsi` is
    /// the band's psi range.
    fn measure(&mut self, inp: &BandInput<'_>, grad: &[f64], dpsi: f64, cells: &[u32]) -> bool {
        let (nx, ny) = (inp.nx, inp.ny);
        let open = Sides::of_floor(inp.n1).0;
        let m = cells.len();
        let state = &mut self.state;
        // Cells whose stream tube is too thin never become wide: out at once.
        let tube_floor = dpsi / inp.min_width_m;
        for &i in cells {
            state[i as usize] = if grad[i as usize] > tube_floor {
                LEFT_OUT
            } else {
                KEPT
            };
        }
        let mut enough = 1usize;
        while (enough as f64) * inp.cell_m < inp.min_width_m {
            enough += 1;
        }
        let n = nx * ny;
        // The step from cell `i` (column `x`) along `axis` forwards or back: the cell, or
        // whether it leaves the grid through an open side (`Err(true)`) or a closed one
        // (`Err(false)`). Callers work out `x` once per cell (a division).
        let step = |i: usize, x: usize, axis: usize, forward: bool| -> Result<usize, bool> {
            match (axis, forward) {
                (0, false) if x > 0 => Ok(i - 1),
                (0, false) => Err(open[0]),
                (0, true) if x + 1 < nx => Ok(i + 1),
                (0, true) => Err(open[1]),
                (1, false) if i >= nx => Ok(i - nx),
                (1, false) => Err(open[2]),
                (1, true) if i + nx < n => Ok(i + nx),
                _ => Err(open[3]),
            }
        };
        let kept = |st: &[u8], i: usize| st[i] == KEPT || st[i] == DOOMED;
        // Peel: the chords along both axes within the kept cells, as `band_widths` measures
        // them, until every kept cell is wide enough. One full measure, then (as in
        // `peel_narrow`) only the runs next to a removed cell are walked again, each only
        // until it is known to be long enough.
        let mut narrow: Vec<usize> = Vec::new();
        let mut run: Vec<usize> = Vec::new();
        for axis in 0..2 {
            for &i in cells {
                let i = i as usize;
                if !kept(state, i) {
                    continue;
                }
                let x = i % nx;
                let before = step(i, x, axis, false);
                if before.is_ok_and(|p| kept(state, p)) {
                    continue;
                }
                let open_start = before == Err(true);
                run.clear();
                let (mut c, mut cx) = (i, x);
                run.push(c);
                let open_end = loop {
                    match step(c, cx, axis, true) {
                        Ok(q) if kept(state, q) => {
                            run.push(q);
                            c = q;
                            cx += usize::from(axis == 0);
                        }
                        Ok(_) => break false,
                        Err(o) => break o,
                    }
                };
                if !(open_start || open_end) && run.len() < enough {
                    for &r in &run {
                        if state[r] == KEPT {
                            state[r] = DOOMED;
                            narrow.push(r);
                        }
                    }
                }
            }
        }
        // Every cell left out, for the cut check below.
        let mut out: Vec<usize> = cells
            .iter()
            .map(|&i| i as usize)
            .filter(|&i| state[i] == LEFT_OUT)
            .collect();
        let mut removed = out.len();
        let mut next = Vec::new();
        while !narrow.is_empty() {
            removed += narrow.len();
            if removed as f64 > MAX_THIN_SHARE * m as f64 {
                return false;
            }
            for &k in &narrow {
                state[k] = LEFT_OUT;
            }
            out.extend_from_slice(&narrow);
            for &k in &narrow {
                let kx = k % nx;
                for axis in 0..2 {
                    for forward in [false, true] {
                        let Some(p) = step(k, kx, axis, forward).ok().filter(|&p| kept(state, p))
                        else {
                            continue;
                        };
                        // Along x the column moves with the walk; along y it stays.
                        let dx = |x: usize| match (axis, forward) {
                            (0, true) => x + 1,
                            (0, false) => x.wrapping_sub(1),
                            _ => x,
                        };
                        run.clear();
                        let (mut c, mut cx) = (p, dx(kx));
                        run.push(c);
                        let mut escapes = false;
                        while run.len() < enough {
                            match step(c, cx, axis, forward) {
                                Ok(q) if kept(state, q) => {
                                    run.push(q);
                                    c = q;
                                    cx = dx(cx);
                                }
                                Ok(_) => break,
                                Err(o) => {
                                    escapes = o;
                                    break;
                                }
                            }
                        }
                        if run.len() >= enough || escapes {
                            continue;
                        }
                        for &r in &run {
                            if state[r] == KEPT {
                                state[r] = DOOMED;
                                next.push(r);
                            }
                        }
                    }
                }
            }
            std::mem::swap(&mut narrow, &mut next);
            next.clear();
        }
        if removed as f64 > MAX_THIN_SHARE * m as f64 || removed == m {
            return false;
        }
        // No piece may be cut in two; a piece that is thin all over may go whole (a sliver of
        // the band in a pocket, whose cells stay uncovered), and something must stay.
        //
        // Checked around the cells left out only: a piece loses its cells in connected
        // regions, and it stays one piece exactly when, for each region, the kept cells
        // touching it are connected among the kept cells (a path through the piece crosses
        // each region from one such cell to another, and every remnant touches a region).
        // So for each region, a search grows from each of its edge cells at once, the
        // searches joining as they meet: it stops when all have joined (the piece holds), or
        // when one group of searches has run out of cells first (a remnant cut off: the
        // smallest one is what gets walked). A fork's thin branch is answered by a walk
        // around its building, not over the band.
        let stamp = &mut self.stamp;
        let mut region: Vec<usize> = Vec::new();
        let mut edge: Vec<usize> = Vec::new();
        let mut queue: std::collections::VecDeque<(usize, u32)> = Default::default();
        let mut parent: Vec<u32> = Vec::new();
        let mut active: Vec<usize> = Vec::new();
        fn find(parent: &mut [u32], mut a: u32) -> u32 {
            while parent[a as usize] != a {
                let up = parent[parent[a as usize] as usize];
                parent[a as usize] = up;
                a = up;
            }
            a
        }
        let neighbours = |c: usize| {
            let cx = c % nx;
            [(0, false), (0, true), (1, false), (1, true)]
                .into_iter()
                .filter_map(move |(axis, fwd)| step(c, cx, axis, fwd).ok())
        };
        // Stamps handed out so far: a region's edge cells get one, its searches one each.
        let mut next = 0u32;
        for &s in &out {
            if state[s] != LEFT_OUT {
                continue;
            }
            let tag = next;
            region.clear();
            edge.clear();
            state[s] = SEEN;
            region.push(s);
            let mut k = 0;
            while k < region.len() {
                let c = region[k];
                k += 1;
                for p in neighbours(c) {
                    match state[p] {
                        LEFT_OUT => {
                            state[p] = SEEN;
                            region.push(p);
                        }
                        KEPT if stamp[p] != tag => {
                            stamp[p] = tag;
                            edge.push(p);
                        }
                        _ => {}
                    }
                }
            }
            let base = tag + 1;
            next = base + edge.len() as u32;
            if edge.len() < 2 {
                continue;
            }
            let mut groups = edge.len();
            parent.clear();
            parent.extend(0..groups as u32);
            active.clear();
            active.resize(groups, 1);
            queue.clear();
            for (j, &e) in edge.iter().enumerate() {
                stamp[e] = base + j as u32;
                queue.push_back((e, j as u32));
            }
            while let Some((c, j)) = queue.pop_front() {
                let mut g = find(&mut parent, j);
                for p in neighbours(c) {
                    if state[p] != KEPT {
                        continue;
                    }
                    let v = stamp[p];
                    if (base..next).contains(&v) {
                        let h = find(&mut parent, v - base);
                        if h != g {
                            parent[h as usize] = g;
                            active[g as usize] += active[h as usize];
                            groups -= 1;
                            if groups == 1 {
                                break;
                            }
                        }
                        g = find(&mut parent, g);
                    } else {
                        stamp[p] = base + j;
                        active[g as usize] += 1;
                        queue.push_back((p, j));
                    }
                }
                if groups == 1 {
                    break;
                }
                active[g as usize] -= 1;
                if active[g as usize] == 0 {
                    return false;
                }
            }
        }
        true
    }
}

const MAX_ROUNDS: usize = 10_000;

/// Removes levels until every band is at least the minimum width and no two touching cells
/// are more than one band apart.
///
/// Bands are labelled and measured once; after each round only the bands that merged are
/// re-measured, on their own cells (a run of a band that did not merge keeps its cells, and
/// its neighbours' new labels still differ from its own), labels are renumbered through a
/// table, and the pinches found at the start are filtered. The widths are the same numbers
/// [`band_widths`] gives.
fn merge(
    inp: &BandInput<'_>,
    grad: &[f64],
    sorted: &SortedCells,
    usable: &[bool],
    levels: &mut Vec<Level>,
    branches: &mut ThinBranches,
) {
    #[cfg(test)]
    if tests::REFERENCE_MERGE.with(std::cell::Cell::get) {
        return tests::merge_by_full_passes(inp, grad, sorted, usable, levels, branches);
    }
    let mut band = label_bands(inp, usable, levels);
    let mut w = band_widths(inp, grad, &band, levels);
    let mut band_w = band_minima(&band, &w, levels.len() + 1);
    let mut pinches = pinch_pairs(&band, inp.nx, inp.ny);
    for _ in 0..MAX_ROUNDS {
        let nb = levels.len() + 1;
        let remove = levels_to_remove(
            inp, grad, branches, sorted, &band_w, &pinches, &band, levels,
        );
        if !remove.iter().any(|&r| r) {
            break;
        }
        // Band k becomes k less the removed levels below it; a band that receives more than
        // one old band has merged.
        let mut renumber = Vec::with_capacity(nb);
        let mut merged = vec![false; nb];
        let mut removed_below = 0;
        for k in 0..nb {
            let new = k - removed_below;
            if k > 0 && renumber.last() == Some(&(new as u32)) {
                merged[new] = true;
            }
            renumber.push(new as u32);
            if remove.get(k) == Some(&true) {
                removed_below += 1;
            }
        }
        let mut k = 0;
        levels.retain(|_| {
            let keep = !remove[k];
            k += 1;
            keep
        });
        for b in band.iter_mut().filter(|b| **b != NONE) {
            *b = renumber[*b as usize];
        }
        pinches.retain(|&(i, j)| band[i as usize].abs_diff(band[j as usize]) >= 2);
        let mut new_w = vec![f64::INFINITY; levels.len() + 1];
        for (k, &m) in band_w.iter().enumerate() {
            let b = renumber[k] as usize;
            new_w[b] = if merged[b] { f64::INFINITY } else { m };
        }
        for (b, m) in new_w.iter_mut().enumerate() {
            if merged[b] {
                *m = measure_band(
                    inp,
                    grad,
                    &band,
                    levels,
                    sorted.band_cells(levels, b),
                    &mut w,
                );
            }
        }
        band_w = new_w;
    }
}

/// One round's decision: the levels to remove, given each cell's band and width. Pinches
/// first (two touching cells more than one band apart: all but one level between them go,
/// a zone's kept), then thin bands, thinnest first (a uniform level before a zone's;
/// otherwise the side whose neighbour is thinner).
#[allow(clippy::too_many_arguments)]
fn levels_to_remove(
    inp: &BandInput<'_>,
    grad: &[f64],
    branches: &mut ThinBranches,
    sorted: &SortedCells,
    band_w: &[f64],
    pinches: &[(u32, u32)],
    band: &[u32],
    levels: &[Level],
) -> Vec<bool> {
    let nb = levels.len() + 1;
    let mut remove = vec![false; levels.len()];
    // Pinches: neighbours more than one band apart.
    for &(i, j) in pinches {
        let (bi, bj) = (band[i as usize], band[j as usize]);
        let (lo, hi) = (bi.min(bj) as usize, bi.max(bj) as usize);
        if hi - lo < 2 || (lo..hi).filter(|&l| !remove[l]).count() < 2 {
            continue;
        }
        // Keep one level between them, a zone's if there is one.
        let keep = (lo..hi).find(|&l| levels[l].zone()).unwrap_or(lo);
        for (l, r) in remove.iter_mut().enumerate().take(hi).skip(lo) {
            if l != keep {
                *r = true;
            }
        }
    }
    // Thin bands, thinnest first; a band that is thin only in a branch it can do without
    // (see [`ThinBranches`]) is kept as it is, and its thin cells are left out at the end.
    let mut thin: Vec<usize> = (0..nb).filter(|&b| band_w[b] < inp.min_width_m).collect();
    thin.retain(|&b| {
        let range = ThinBranches::range(inp, levels, b);
        !branches.band_can_leave_out(inp, grad, range, sorted.band_cells(levels, b))
    });
    thin.sort_by(|&a, &b| band_w[a].total_cmp(&band_w[b]));
    for b in thin {
        // Band b lies between levels b-1 (below) and b (above).
        let below = b.checked_sub(1);
        let above = (b < levels.len()).then_some(b);
        if below.is_some_and(|l| remove[l]) || above.is_some_and(|l| remove[l]) {
            continue;
        }
        let pick = match (below, above) {
            (Some(l), Some(u)) => {
                // The level that wraps fewer zones goes (a width level before a zone's),
                // so that as many buildings as possible stay between two skyroads.
                if levels[l].zones != levels[u].zones {
                    if levels[l].zones > levels[u].zones {
                        u
                    } else {
                        l
                    }
                } else if band_w[b - 1] <= band_w[b + 1] {
                    l
                } else {
                    u
                }
            }
            (Some(l), None) => l,
            (None, Some(u)) => u,
            (None, None) => continue,
        };
        remove[pick] = true;
    }
    remove
}

/// Extracts the skyroads of one floor.
pub fn extract(inp: &BandInput<'_>) -> FloorSkyroads {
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

#[cfg(test)]
mod tests {
    use super::*;

    thread_local! {
        /// Makes `merge` run the reference below (per test thread).
        pub(super) static REFERENCE_MERGE: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
    }

    /// The merge as first written: every round labels and measures the whole floor.
    pub(super) fn merge_by_full_passes(
        inp: &BandInput<'_>,
        grad: &[f64],
        sorted: &SortedCells,
        usable: &[bool],
        levels: &mut Vec<Level>,
        branches: &mut ThinBranches,
    ) {
        for _ in 0..MAX_ROUNDS {
            let band = label_bands(inp, usable, levels);
            let w = band_widths(inp, grad, &band, levels);
            let band_w = band_minima(&band, &w, levels.len() + 1);
            let pinches = pinch_pairs(&band, inp.nx, inp.ny);
            let remove = levels_to_remove(
                inp, grad, branches, sorted, &band_w, &pinches, &band, levels,
            );
            if !remove.iter().any(|&r| r) {
                break;
            }
            let mut k = 0;
            levels.retain(|_| {
                let keep = !remove[k];
                k += 1;
                keep
            });
        }
    }

    #[test]
    fn incremental_merge_equals_full_passes() {
        use crate::city::synthetic::{generate, GenOptions};
        use crate::generate::keepout::KeepOut;
        use crate::generate::stream::{floor_direction, solve_floor};
        // Cities like the paper's (30 buildings on 91 x 91 cells) and denser ones.
        for (seed, buildings) in [(3, 30), (8, 30), (13, 60)] {
            let city = generate(&GenOptions {
                seed,
                nx: 91,
                ny: 91,
                buildings,
            });
            let keepout = KeepOut::new(&city);
            for h in [0, 1, 4] {
                let n1 = floor_direction(&city, h);
                let ko = keepout.floor(&city, city.altitude(h));
                let field = solve_floor(&city, n1, &ko, &Default::default()).unwrap();
                let inp = BandInput {
                    nx: city.grid.nx as usize,
                    ny: city.grid.ny as usize,
                    cell_m: city.grid.cell_m,
                    n1,
                    psi: &field.psi,
                    zone: &ko.zone,
                    zone_psi: &field.zone_psi,
                    psi_min: city.skyroads.psi_min,
                    psi_max: city.skyroads.psi_max,
                    min_width_m: city.skyroads.min_width_m,
                };
                let ours = extract(&inp);
                REFERENCE_MERGE.with(|r| r.set(true));
                let reference = extract(&inp);
                REFERENCE_MERGE.with(|r| r.set(false));
                assert!(
                    reference.merged_levels > 0,
                    "seed {seed} floor {h}: nothing merged"
                );
                assert_eq!(ours.levels, reference.levels, "seed {seed} floor {h}");
                assert_eq!(ours.band, reference.band, "seed {seed} floor {h}");
                assert_eq!(ours.pieces, reference.pieces, "seed {seed} floor {h}");
            }
        }
    }

    #[test]
    fn chords_of_a_horizontal_band() {
        // 6 x 5 grid, rows 1..=2 are class 0, others class 1; x sides open.
        let (nx, ny) = (6, 5);
        let cls: Vec<u32> = (0..nx * ny)
            .map(|i| if (1..=2).contains(&(i / nx)) { 0 } else { 1 })
            .collect();
        let w = chord_widths(&cls, nx, ny, 1.0, Sides([true, true, false, false]), true);
        for ix in 0..nx {
            assert_eq!(w[nx + ix], 2.0, "cell ({ix}, 1)");
        }
        // Class 1 at the bottom row: one cell tall.
        assert_eq!(w[2], 1.0);
    }

    /// The definition: measure every chord, leave out the narrow cells, until none is.
    fn peel_by_full_passes(usable: &mut [bool], nx: usize, ny: usize, open: Sides, min_w: f64) {
        loop {
            let cls: Vec<u32> = usable.iter().map(|&u| if u { 0 } else { NONE }).collect();
            let w = chord_widths(&cls, nx, ny, 1.0, open, true);
            let mut changed = false;
            for (u, w) in usable.iter_mut().zip(&w) {
                if *u && *w < min_w {
                    *u = false;
                    changed = true;
                }
            }
            if !changed {
                break;
            }
        }
    }

    skyroad_shared::seeded_proptest! {
        #[test]
        fn peeling_incrementally_equals_full_passes(
            nx in 1usize..40,
            ny in 1usize..40,
            density in 0.3f64..0.95,
            open in proptest::array::uniform4(proptest::bool::ANY),
            min_w in 1.0f64..6.0,
            seed in proptest::num::u64::ANY,
        ) {
            use rand::{Rng, SeedableRng};
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let start: Vec<bool> = (0..nx * ny).map(|_| rng.random_bool(density)).collect();
            let mut want = start.clone();
            peel_by_full_passes(&mut want, nx, ny, Sides(open), min_w);
            let mut got = start;
            peel_narrow(&mut got, nx, ny, 1.0, Sides(open), min_w);
            proptest::prop_assert_eq!(got, want);
        }
    }

    skyroad_shared::seeded_proptest! {
        #[test]
        fn incremental_checks_equal_band_check(
            nx in 2usize..30,
            ny in 2usize..30,
            x_flow in proptest::bool::ANY,
            shape in 0usize..3,
            noise in 0.0f64..1.5,
            holes in 0.0f64..0.05,
            steep in 0.0f64..4.0,
            cuts in proptest::array::uniform3(0.0f64..1.0),
            seed in proptest::num::u64::ANY,
        ) {
            use rand::{Rng, SeedableRng};
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let n1 = if x_flow { Direction::PlusX } else { Direction::PlusY };
            let span = if x_flow { ny } else { nx } as f64;
            // A flow along n1 with a noisy psi across it (rising, falling or V-shaped, so
            // removed cells lie on either side of what stays), some cells unusable.
            let psi: Vec<f64> = (0..nx * ny)
                .map(|i| {
                    let across = if x_flow { i / nx } else { i % nx } as f64;
                    let across = match shape {
                        0 => across,
                        1 => span - 1.0 - across,
                        _ => 2.0 * (across - span / 2.0).abs(),
                    };
                    across + noise * rng.random::<f64>()
                })
                .collect();
            let usable: Vec<bool> = (0..nx * ny).map(|_| !rng.random_bool(holes)).collect();
            let grad: Vec<f64> = (0..nx * ny).map(|_| 0.02 + steep * rng.random::<f64>()).collect();
            let zone = vec![0u32; nx * ny];
            let inp = drawn(nx, ny, n1, &psi, &zone, span + noise, 2.0);
            let sorted = SortedCells::new(&inp, &grad, &usable);
            let mut c = cuts.map(|u| u * (span + noise));
            c.sort_by(f64::total_cmp);
            let [from, lo, hi] = c;
            // Growing the band below upwards: lower_check stops at the first narrow run, so
            // only the verdict is compared.
            let (low, mid) = (from, lo);
            if sorted.band_check(&inp, low, mid, false).is_ok() {
                proptest::prop_assert_eq!(
                    sorted.lower_check(&inp, low, mid, hi, &mut None).is_ok(),
                    sorted.band_check(&inp, low, hi, false).is_ok()
                );
            }
            // Shrinking the band above from below.
            for top in [false, true] {
                if sorted.band_check(&inp, from, hi, top).is_ok() {
                    proptest::prop_assert_eq!(
                        sorted.upper_check(&inp, from, lo, hi, top, &sorted.tube_max(from, hi, top)),
                        sorted.band_check(&inp, lo, hi, top)
                    );
                }
            }
        }
    }

    /// A band along +x on a 20 x 12 grid (x sides open), every cell in it, a flat psi so the
    /// stream tube is never the limit; `shape(x, y)` says which cells are in the band.
    fn band_case(shape: impl Fn(usize, usize) -> bool) -> bool {
        let (nx, ny) = (20, 12);
        let psi = vec![0.5; nx * ny];
        let zone = vec![0u32; nx * ny];
        let inp = drawn(nx, ny, Direction::PlusX, &psi, &zone, 1.0, 3.0);
        let grad = vec![0.01; nx * ny];
        let cells: Vec<u32> = (0..nx * ny)
            .filter(|&i| shape(i % nx, i / nx))
            .map(|i| i as u32)
            .collect();
        let mut t = ThinBranches::new(nx * ny);
        let ok = t.band_can_leave_out(&inp, &grad, (0.0, 1.0, false), &cells);
        // The scratch is left clean for the next band.
        assert!(t.state.iter().all(|&s| s == OUT_OF_BAND));
        assert!(t.stamp.iter().all(|&p| p == NONE));
        ok
    }

    /// A drawn floor of 1 m cells: psi from 0 to `psi_max`, no zone values.
    fn drawn<'a>(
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

    /// [`ThinBranches`] as its doc states it, by full passes: peel every kept cell whose
    /// run along an axis is shorter than the minimum and closed at both ends (or whose stream
    /// tube is too thin), until none; then at most half may be gone, not all, and no piece of
    /// the band (4-connected) may hold two pieces of what is kept.
    fn thin_branches_by_full_passes(
        nx: usize,
        ny: usize,
        open: [bool; 4],
        min_w: f64,
        tube_thin: &[bool],
        cells: &[bool],
    ) -> bool {
        let m = cells.iter().filter(|&&c| c).count();
        let mut kept: Vec<bool> = (0..nx * ny).map(|i| cells[i] && !tube_thin[i]).collect();
        loop {
            let cls: Vec<u32> = kept.iter().map(|&k| if k { 0 } else { NONE }).collect();
            let w = chord_widths(&cls, nx, ny, 1.0, Sides(open), false);
            let narrow: Vec<usize> = (0..nx * ny).filter(|&i| kept[i] && w[i] < min_w).collect();
            if narrow.is_empty() {
                break;
            }
            for i in narrow {
                kept[i] = false;
            }
        }
        let left = kept.iter().filter(|&&k| k).count();
        if left == 0 || (m - left) as f64 > MAX_THIN_SHARE * m as f64 {
            return false;
        }
        let label = |set: &[bool]| {
            let mut lab = vec![NONE; nx * ny];
            let mut next = 0;
            for s in 0..nx * ny {
                if !set[s] || lab[s] != NONE {
                    continue;
                }
                let mut stack = vec![s];
                lab[s] = next;
                while let Some(c) = stack.pop() {
                    let (x, y) = (c % nx, c / nx);
                    let mut near = vec![];
                    if x > 0 {
                        near.push(c - 1);
                    }
                    if x + 1 < nx {
                        near.push(c + 1);
                    }
                    if y > 0 {
                        near.push(c - nx);
                    }
                    if y + 1 < ny {
                        near.push(c + nx);
                    }
                    for p in near {
                        if set[p] && lab[p] == NONE {
                            lab[p] = next;
                            stack.push(p);
                        }
                    }
                }
                next += 1;
            }
            lab
        };
        let (before, after) = (label(cells), label(&kept));
        let mut after_of = std::collections::HashMap::new();
        (0..nx * ny)
            .filter(|&i| kept[i])
            .all(|i| *after_of.entry(before[i]).or_insert(after[i]) == after[i])
    }

    skyroad_shared::seeded_proptest! {
        #[test]
        fn thin_branches_equal_full_passes(
            nx in 2usize..28,
            ny in 2usize..28,
            x_flow in proptest::bool::ANY,
            rects in proptest::collection::vec((0usize..28, 0usize..28, 1usize..10, 1usize..10), 1..7),
            hole_rects in proptest::collection::vec((0usize..28, 0usize..28, 1usize..6, 1usize..6), 0..4),
            steep in 0.0f64..0.1,
            min_w in 2.0f64..5.0,
            seed in proptest::num::u64::ANY,
        ) {
            use rand::{Rng, SeedableRng};
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let inside = |r: &[(usize, usize, usize, usize)], x: usize, y: usize| {
                r.iter().any(|&(x0, y0, w, h)| x >= x0 && x < x0 + w && y >= y0 && y < y0 + h)
            };
            let cells: Vec<bool> = (0..nx * ny)
                .map(|i| inside(&rects, i % nx, i / nx) && !inside(&hole_rects, i % nx, i / nx))
                .collect();
            let tube_thin: Vec<bool> = (0..nx * ny).map(|_| rng.random_bool(steep)).collect();
            let n1 = if x_flow { Direction::PlusX } else { Direction::PlusY };
            let psi = vec![0.5; nx * ny];
            let zone = vec![0u32; nx * ny];
            let inp = drawn(nx, ny, n1, &psi, &zone, 1.0, min_w);
            // Band psi range 1: a cell's tube is too thin when its gradient exceeds 1 / min_w.
            let grad: Vec<f64> = tube_thin.iter().map(|&t| if t { 1.0 } else { 0.01 }).collect();
            let list: Vec<u32> = (0..nx * ny).filter(|&i| cells[i]).map(|i| i as u32).collect();
            let mut t = ThinBranches::new(nx * ny);
            let got = t.band_can_leave_out(&inp, &grad, (0.0, 1.0, false), &list);
            let want = !list.is_empty()
                && thin_branches_by_full_passes(nx, ny, Sides::of_floor(n1).0, min_w, &tube_thin, &cells);
            proptest::prop_assert_eq!(got, want);
            proptest::prop_assert!(t.state.iter().all(|&s| s == OUT_OF_BAND));
            proptest::prop_assert!(t.stamp.iter().all(|&p| p == NONE));
        }
    }

    #[test]
    fn a_thin_fork_branch_is_left_out_but_a_cut_skyroad_is_refused() {
        // Rows 1..=10 around a building at x 8..12, y 3..=7: the branch below it (rows 1..=2)
        // is 2 cells thin, the one above (rows 8..=10) 3: the band forks, one side thin.
        let fork = |x: usize, y: usize| {
            (1..=10).contains(&y) && !((8..12).contains(&x) && (3..=7).contains(&y))
        };
        assert!(band_case(fork));
        // The same band pinched to 2 cells across its whole width at x 9..11: cutting the thin
        // cells out would cut the skyroad in two.
        let pinched = |x: usize, y: usize| {
            (2..=9).contains(&y) && (!(9..11).contains(&x) || (2..=3).contains(&y))
        };
        assert!(!band_case(pinched));
        // A wide band plus a 1-cell sliver elsewhere (thin all over): the sliver may go whole.
        let sliver = |x: usize, y: usize| (2..=7).contains(&y) || (y == 10 && (3..6).contains(&x));
        assert!(band_case(sliver));
        // A band that is thin everywhere cannot keep anything.
        assert!(!band_case(|_, y| y == 5 || y == 6));
    }

    #[test]
    fn upper_check_finds_a_run_cut_short_at_its_end() {
        // One row across the flow (x sides closed): psi 5 1 5 5 5. The band [0, 10) is one
        // run of 5 cells; taking away psi < 2 leaves cell 0 alone against the closed side.
        let psi = [5.0, 1.0, 5.0, 5.0, 5.0];
        let inp = drawn(5, 1, Direction::PlusY, &psi, &[0; 5], 10.0, 2.0);
        let grad = [0.1; 5];
        let sorted = SortedCells::new(&inp, &grad, &[true; 5]);
        assert_eq!(sorted.band_check(&inp, 0.0, 10.0, false), Ok(()));
        assert_eq!(sorted.band_check(&inp, 2.0, 10.0, false), Err(5.0));
        let tube = sorted.tube_max(0.0, 10.0, false);
        assert_eq!(
            sorted.upper_check(&inp, 0.0, 2.0, 10.0, false, &tube),
            Err(5.0)
        );
    }

    #[test]
    fn closed_sides_bound_the_chord() {
        let cls = vec![0u32; 9];
        let w = chord_widths(&cls, 3, 3, 2.0, Sides([false; 4]), true);
        assert_eq!(w[4], 6.0);
        assert_eq!(w[0], 2.0 * std::f64::consts::SQRT_2);
        let open = chord_widths(&cls, 3, 3, 2.0, Sides([true; 4]), true);
        assert!(open.iter().all(|v| v.is_infinite()));
    }
}
