//! The band check: usable cells sorted by psi, so a candidate band is measured on its own cells.

use super::*;

/// Usable cells sorted by psi, to measure one candidate band on its own cells only.
pub(super) struct SortedCells {
    pub(super) idx: Vec<u32>,
    pub(super) psi: Vec<f64>,
    pub(super) grad: Vec<f64>,
    /// psi per cell of the floor, NaN where not usable (so no band contains it).
    pub(super) masked: Vec<f64>,
    /// The floor's open sides (inflow and outflow).
    pub(super) open: [bool; 4],
    /// The fewest cells in a row that are at least the minimum width.
    pub(super) enough: usize,
}

impl SortedCells {
    pub(super) fn new(inp: &BandInput<'_>, grad: &[f64], usable: &[bool]) -> Self {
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
    pub(super) fn band_check(
        &self,
        inp: &BandInput<'_>,
        lo: f64,
        hi: f64,
        top: bool,
    ) -> Result<(), f64> {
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
    pub(super) fn thin_ok(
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
    pub(super) fn band_cells(&self, levels: &[Level], b: usize) -> &[u32] {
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
    pub(super) fn span(&self, lo: f64, hi: f64, top: bool) -> (usize, usize) {
        let a = self.psi.partition_point(|&p| p < lo);
        let b = if top {
            self.psi.len()
        } else {
            self.psi.partition_point(|&p| p < hi)
        };
        (a, b)
    }

    /// Whether grid cell `j` lies in the band `lo <= psi < hi` (`psi <= hi` for the top band).
    pub(super) fn in_band(&self, lo: f64, hi: f64, top: bool) -> impl Fn(usize) -> bool + '_ {
        move |j| {
            let p = self.masked[j];
            p >= lo && (top || p < hi)
        }
    }

    /// The highest psi among the sorted cells `a..b` whose gradient exceeds `tube_floor`
    /// (their stream tube is too thin), if any.
    pub(super) fn steepest(&self, a: usize, b: usize, tube_floor: f64) -> Option<f64> {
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
    pub(super) fn upper_check(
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
    pub(super) fn tube_max(&self, lo: f64, hi: f64, top: bool) -> TubeMax {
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
    pub(super) fn lower_check(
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
    pub(super) fn run_start(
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
    pub(super) fn short_run(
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
pub(super) struct TubeMax {
    pub(super) start: usize,
    pub(super) end: usize,
    pub(super) max: Vec<f64>,
}

impl TubeMax {
    /// The last sorted cell `k` in `a..end` (`a >= start`) with a gradient above `t`.
    pub(super) fn last_above(&self, a: usize, t: f64) -> Option<usize> {
        let tail = &self.max[a - self.start..];
        match tail.partition_point(|&g| g > t) {
            0 => None,
            n => Some(a + n - 1),
        }
    }
}

/// A grid axis along which band runs are measured.
#[derive(Clone, Copy)]
pub(super) enum Axis {
    X,
    Y,
}

impl Axis {
    /// Cell `i`'s coordinate along the axis, and the index stride of one step along it.
    pub(super) fn coord(self, nx: usize, i: usize) -> (usize, usize) {
        match self {
            Axis::X => (i % nx, 1),
            Axis::Y => (i / nx, nx),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
}
