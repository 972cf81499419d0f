//! Thin branches: the narrow parts of a band that may be left out without cutting a skyroad.

use super::*;

/// The most of a band's cells that may be left out as thin branches.
pub const MAX_THIN_SHARE: f64 = 0.5;

/// Thin fork branches: a band that forks around a building and is thinner than the minimum on
/// one side only can leave that branch out (its cells stay uncovered) and keep the level, if
/// what is left is still wide enough everywhere, no connected piece of the band is cut in two
/// (a skyroad cut in two would dead-end where its thin cells went; a piece thin all over, a
/// sliver in a pocket, may go whole) and at most [`MAX_THIN_SHARE`] of its cells go. Merging the level instead would fold the band into its
/// neighbour, and the building into one skyroad that forks around it; this keeps the building
/// between two skyroads.
pub(super) struct ThinBranches {
    /// Per floor cell while a band is checked: [`OUT_OF_BAND`], [`KEPT`], [`DOOMED`] (kept
    /// until its round of the peel) or [`LEFT_OUT`]; all [`OUT_OF_BAND`] between checks.
    pub(super) state: Vec<u8>,
    /// Per floor cell while a band is checked: the cut check's stamp (which region's edge
    /// cell it is, which search reached it), or [`NONE`].
    pub(super) stamp: Vec<u32>,
    /// Answers so far, by band `(lo, hi, top)`: a band's cells are fixed by its two levels,
    /// and merge rounds and subdivide ask about the same bands again and again.
    pub(super) known: std::collections::HashMap<(u64, u64, bool), bool>,
}

pub(super) const OUT_OF_BAND: u8 = 0;
pub(super) const KEPT: u8 = 1;
pub(super) const DOOMED: u8 = 2;
pub(super) const LEFT_OUT: u8 = 3;
/// A kept cell the search for the pieces after the peel has reached.
pub(super) const SEEN: u8 = 4;

impl ThinBranches {
    pub(super) fn new(n: usize) -> Self {
        Self {
            state: vec![OUT_OF_BAND; n],
            stamp: vec![NONE; n],
            known: Default::default(),
        }
    }

    /// The psi range of band `b` and whether it is the top band.
    pub(super) fn range(inp: &BandInput<'_>, levels: &[Level], b: usize) -> (f64, f64, bool) {
        let lo = if b == 0 {
            inp.psi_min
        } else {
            levels[b - 1].psi
        };
        let hi = levels.get(b).map_or(inp.psi_max, |l| l.psi);
        (lo, hi, b == levels.len())
    }

    /// The answer for the band `lo <= psi < hi` (`<= hi` on top), if known.
    pub(super) fn known(&self, lo: f64, hi: f64, top: bool) -> Option<bool> {
        self.known.get(&(lo.to_bits(), hi.to_bits(), top)).copied()
    }

    /// Whether the band `lo <= psi < hi` (`<= hi` on top; its `cells`) is wide enough once
    /// its thin branches are left out.
    pub(super) fn band_can_leave_out(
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
    pub(super) fn measure(
        &mut self,
        inp: &BandInput<'_>,
        grad: &[f64],
        dpsi: f64,
        cells: &[u32],
    ) -> bool {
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

#[cfg(test)]
mod tests {
    use super::*;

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
}
