//! Widths: chords across the flow, narrow cells peeled, a band's width cell by cell.

use super::*;

/// The directions chords are measured along, `(dx, dy, length of a step in cells)`: the two
/// axes, then the two diagonals.
pub(super) const CHORD_DIRECTIONS: [(isize, isize, f64); 4] = [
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
pub(super) fn axis_chords(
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
pub(super) fn band_widths(
    inp: &BandInput<'_>,
    grad: &[f64],
    band: &[u32],
    levels: &[Level],
) -> Vec<f64> {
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
pub(super) fn tube_width(
    inp: &BandInput<'_>,
    grad: &[f64],
    levels: &[Level],
    b: u32,
    i: usize,
    w: &mut f64,
) {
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
pub(super) fn measure_band(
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
pub(super) fn band_minima(band: &[u32], w: &[f64], bands: usize) -> Vec<f64> {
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
pub(super) fn pinch_pairs(band: &[u32], nx: usize, ny: usize) -> Vec<(u32, u32)> {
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
pub(super) fn grad_norm(inp: &BandInput<'_>, i: usize) -> f64 {
    let (nx, ny, c, psi) = (inp.nx, inp.ny, inp.cell_m, inp.psi);
    let (ix, iy) = (i % nx, i / nx);
    let (xl, xr) = (ix.saturating_sub(1), (ix + 1).min(nx - 1));
    let (yl, yr) = (iy.saturating_sub(1), (iy + 1).min(ny - 1));
    let gx = (psi[iy * nx + xr] - psi[iy * nx + xl]) / ((xr - xl).max(1) as f64 * c);
    let gy = (psi[yr * nx + ix] - psi[yl * nx + ix]) / ((yr - yl).max(1) as f64 * c);
    (gx * gx + gy * gy).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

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
