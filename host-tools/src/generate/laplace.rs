//! The per-floor stream function: the 5-point finite-difference Laplace equation (paper
//! Eq. 1b) with Dirichlet cells, solved by conjugate gradients preconditioned with a
//! matrix-free geometric multigrid V-cycle.
//!
//! Unknowns live at cell centres. A cell is either *fixed* (Dirichlet: the outer ring of the
//! grid, Eq. 2a-2b, and every keep-out cell, Assumption 1) or *free*. Every free cell is
//! interior, so its equation is
//! `4 psi_i - sum(free neighbours psi_j) = sum(fixed neighbours psi_j)`, an SPD system.
//!
//! Solver: flexible preconditioned CG in `f64` (Polak-Ribiere beta, so the `f32` V-cycle's
//! rounding cannot stall it). The V-cycle is cell-centred: bilinear prolongation, its
//! transpose as restriction, the 5-point operator rediscretised on each coarse grid with a
//! coarse cell free only when all of its children are free, symmetric red-black Gauss-Seidel
//! smoothing (red-black before, black-red after), so the preconditioner is symmetric.

use std::time::Instant;

use multiversion::multiversion;

/// Solver settings.
#[derive(Clone, Copy, Debug)]
pub struct SolveOptions {
    /// Stop when `||b - A x|| / ||b|| <= rel_tol`.
    pub rel_tol: f64,
    /// Give up after this many CG iterations.
    pub max_iters: usize,
    /// Red-black sweeps before and after the coarse-grid correction.
    pub smooth_sweeps: usize,
}

impl Default for SolveOptions {
    fn default() -> Self {
        Self {
            rel_tol: 1e-8,
            max_iters: 200,
            smooth_sweeps: 2,
        }
    }
}

/// What a solve achieved.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SolveReport {
    /// CG iterations used.
    pub iterations: usize,
    /// Final `||b - A x|| / ||b||` (0 when `b` is zero).
    pub rel_residual: f64,
    /// Whether `rel_tol` was reached.
    pub converged: bool,
    /// Multigrid levels.
    pub levels: usize,
    /// Wall time in seconds.
    pub seconds: f64,
}

/// The Dirichlet problem on one floor, row-major `[iy * nx + ix]`.
#[derive(Clone, Debug)]
pub struct Problem {
    /// Cells along x.
    pub nx: usize,
    /// Cells along y.
    pub ny: usize,
    /// True for Dirichlet cells. Cells on the outer ring must be fixed.
    pub fixed: Vec<bool>,
    /// Values at fixed cells; at free cells, the initial guess.
    pub values: Vec<f64>,
}

/// Errors from a malformed [`Problem`].
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum LaplaceError {
    /// Array lengths disagree with `nx * ny`.
    #[error("laplace problem arrays have {got} cells, expected {expected}")]
    Shape {
        /// `nx * ny`.
        expected: usize,
        /// Length found.
        got: usize,
    },
    /// The grid is smaller than 3 x 3.
    #[error("laplace grid must be at least 3 x 3, got {nx} x {ny}")]
    TooSmall {
        /// Cells along x.
        nx: usize,
        /// Cells along y.
        ny: usize,
    },
    /// A cell on the outer ring is not fixed.
    #[error("cell ({ix}, {iy}) on the domain boundary is not a Dirichlet cell")]
    OpenBoundary {
        /// Column.
        ix: usize,
        /// Row.
        iy: usize,
    },
}

/// One multigrid level on a zero-padded grid: one ghost cell before each axis and enough after
/// it that the padded extent is even (`2 * ceil(n / 2) + 2`), so the transfer loops can read
/// whole 2 x 2 blocks without bounds cases.
struct Level {
    nx: usize,
    ny: usize,
    /// 1 for free cells, 0 for fixed and padding (u8: the smoother is bandwidth-bound).
    mask: Vec<u8>,
    /// Right-hand side.
    b: Vec<f32>,
    /// Solution / correction.
    x: Vec<f32>,
    /// Residual scratch.
    r: Vec<f32>,
    /// One row of relaxed values.
    row_tmp: Vec<f32>,
    /// 1.0 on the cells of each colour of a row (index `a - 1` for colour start `a`).
    pattern: [Vec<f32>; 2],
}

impl Level {
    fn stride(&self) -> usize {
        padded(self.nx)
    }
    fn new(nx: usize, ny: usize, mask: Vec<u8>) -> Self {
        let n = padded(nx) * padded(ny);
        Self {
            nx,
            ny,
            mask,
            b: vec![0.0; n],
            x: vec![0.0; n],
            r: vec![0.0; n],
            row_tmp: vec![0.0; padded(nx)],
            pattern: [
                (0..padded(nx)).map(|i| (i % 2 == 1) as u8 as f32).collect(),
                (0..padded(nx)).map(|i| (i % 2 == 0) as u8 as f32).collect(),
            ],
        }
    }
}

/// Padded extent of an axis of `n` cells.
const fn padded(n: usize) -> usize {
    2 * n.div_ceil(2) + 2
}

/// Multigrid hierarchy for one mask.
struct Hierarchy {
    levels: Vec<Level>,
    sweeps: usize,
}

const COARSEST: usize = 6;
/// Residual reduction asked of each f32 inner solve.
const INNER_REDUCTION: f64 = 1e-4;
/// Most refinement steps.
const MAX_REFINEMENTS: usize = 12;
const COARSE_SWEEPS: usize = 40;

impl Hierarchy {
    /// Builds the levels for `free`, reusing the buffers of `spare` levels of the same shape
    /// (the floors of a city share a grid; fresh pages cost more than the solve's arithmetic).
    fn new(nx: usize, ny: usize, free: &[bool], sweeps: usize, spare: Vec<Level>) -> Self {
        let mut spare = spare.into_iter();
        let mut level = |nx: usize, ny: usize| {
            match spare.next() {
                Some(mut l) if l.nx == nx && l.ny == ny => {
                    // Only the mask carries over from one problem to the next: x is ignored by
                    // the zero-guess first sweep, b and r are written before they are read,
                    // and the ghost cells of every buffer are never written.
                    l.mask.fill(0);
                    l
                }
                _ => Level::new(nx, ny, vec![0u8; padded(nx) * padded(ny)]),
            }
        };
        let s = padded(nx);
        let mut l0 = level(nx, ny);
        for iy in 0..ny {
            for ix in 0..nx {
                l0.mask[(iy + 1) * s + ix + 1] = u8::from(free[iy * nx + ix]);
            }
        }
        let mut levels = vec![l0];
        while let Some(fine) = levels.last().filter(|f| f.nx.min(f.ny) > COARSEST) {
            let (cnx, cny) = (fine.nx.div_ceil(2), fine.ny.div_ceil(2));
            let (fs, cs) = (fine.stride(), padded(cnx));
            let mut coarse = level(cnx, cny);
            for cy in 0..cny {
                for cx in 0..cnx {
                    let mut all = 1u8;
                    for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                        let (fx, fy) = (2 * cx + dx, 2 * cy + dy);
                        if fx < fine.nx && fy < fine.ny {
                            all = all.min(fine.mask[(fy + 1) * fs + fx + 1]);
                        }
                    }
                    coarse.mask[(cy + 1) * cs + cx + 1] = all;
                }
            }
            levels.push(coarse);
        }
        Self { levels, sweeps }
    }

    /// `z = M^-1 r` for the padded fine-level residual `r` (z's old contents are discarded;
    /// `r` is lent to the fine level as its right-hand side and handed back unchanged).
    fn apply(&mut self, r: &mut Vec<f32>, z: &mut Vec<f32>) {
        let Some(l0) = self.levels.first_mut() else {
            return;
        };
        std::mem::swap(&mut l0.b, r);
        self.vcycle(0);
        let l0 = &mut self.levels[0];
        std::mem::swap(&mut l0.b, r);
        std::mem::swap(&mut l0.x, z);
    }

    /// One V-cycle on level `k` from a zero initial guess (whatever `x` holds is ignored).
    fn vcycle(&mut self, k: usize) {
        if k + 1 == self.levels.len() {
            let l = &mut self.levels[k];
            for i in 0..COARSE_SWEEPS {
                smooth(l, 0, 1, i == 0, false);
                smooth(l, 1, 1, false, false);
            }
            return;
        }
        {
            smooth(&mut self.levels[k], 0, self.sweeps.max(1), true, true);
        }
        let (fine, coarse) = self.levels.split_at_mut(k + 1);
        restrict(&fine[k], &mut coarse[0]);
        self.vcycle(k + 1);
        let (fine, coarse) = self.levels.split_at_mut(k + 1);
        prolong_add(&coarse[0], &mut fine[k]);
        smooth(&mut self.levels[k], 1, self.sweeps.max(1), false, false);
    }
}

/// Relaxes the cells of padded row `iy` with `(ix + iy) % 2 == color`; with `zero`, as if
/// every other cell were 0 (the first half sweep from a zero guess, whatever `x` holds).
#[multiversion(targets("x86_64+avx2"))]
fn relax_row(l: &mut Level, iy: usize, color: usize, zero: bool) {
    let s = l.stride();
    let (before, rest) = l.x.split_at_mut(iy * s);
    let (cur, after) = rest.split_at_mut(s);
    let up = &before[(iy - 1) * s..iy * s];
    let down = &after[..s];
    let b = &l.b[iy * s..(iy + 1) * s];
    let m = &l.mask[iy * s..(iy + 1) * s];
    // Cells of this colour are the padded indices with the parity of `a`. Every cell of the
    // row is relaxed into a row buffer, and blended with its old value by a 0/1 colour
    // pattern: contiguous, branch-free, so it vectorises (twice the arithmetic of touching
    // one colour, for a quarter of the instructions).
    let a = 1 + ((color + iy + 1) % 2);
    let nx = l.nx;
    let pat = &l.pattern[a - 1][1..=nx];
    let tmp = &mut l.row_tmp[1..=nx];
    let m = &m[1..=nx];
    let b = &b[1..=nx];
    if zero {
        for ((t, (&bb, &mm)), &p) in tmp.iter_mut().zip(b.iter().zip(m)).zip(pat) {
            *t = p * 0.25 * bb * f32::from(mm);
        }
        // Cells of the other colour become 0, as the zero guess says.
    } else {
        let (c, u, d) = (&cur[..=nx + 1], &up[1..=nx], &down[1..=nx]);
        for (((t, w), (&uu, &dd)), ((&bb, &mm), &p)) in tmp
            .iter_mut()
            .zip(c.windows(3))
            .zip(u.iter().zip(d))
            .zip(b.iter().zip(m).zip(pat))
        {
            let relaxed = 0.25 * (bb + w[0] + w[2] + uu + dd) * f32::from(mm);
            *t = w[1] + p * (relaxed - w[1]);
        }
    }
    cur[1..=nx].copy_from_slice(tmp);
}

/// `sweeps` red-black Gauss-Seidel sweeps (each `first` colour, then the other) in one pass
/// over memory. Within a sweep, row `iy` gets its first-colour update, then row `iy - 1`
/// (whose neighbours are now up to date) its second-colour one; sweep `k + 1` trails sweep
/// `k` by two rows, and with `with_residual`, `r = b - A x` trails the last sweep by one
/// more. The result is exactly that of separate half sweeps, for a fraction of the memory
/// traffic. `zero` starts from a zero guess (whatever `x` holds is ignored).
fn smooth(l: &mut Level, first: usize, sweeps: usize, zero: bool, with_residual: bool) {
    let second = 1 - first;
    let ny = l.ny as isize;
    let lag = 2 * sweeps as isize;
    let in_rows = |r: isize| (1..=ny).contains(&r);
    for t in 1..=ny + lag {
        for k in 0..sweeps as isize {
            let r = t - 2 * k;
            if in_rows(r) {
                relax_row(l, r as usize, first, zero && k == 0);
            }
            if in_rows(r - 1) {
                relax_row(l, (r - 1) as usize, second, false);
            }
        }
        if with_residual && in_rows(t - lag) {
            residual_row(l, (t - lag) as usize);
        }
    }
}

/// `(A x)_i` for padded row cells `i = 1..=nx`, given the rows above, at and below.
#[inline(always)]
fn stencil<'a, T>(
    up: &'a [T],
    cur: &'a [T],
    down: &'a [T],
    nx: usize,
) -> impl Iterator<Item = T> + 'a
where
    T: Copy + std::ops::Mul<Output = T> + std::ops::Sub<Output = T> + From<f32> + 'a,
{
    let four = T::from(4.0);
    cur.windows(3)
        .zip(&up[1..])
        .zip(&down[1..])
        .take(nx)
        .map(move |((w, &u), &d)| four * w[1] - w[0] - w[2] - u - d)
}

/// `r = b - A x` on the free cells of padded row `iy`, 0 elsewhere.
#[multiversion(targets("x86_64+avx2"))]
fn residual_row(l: &mut Level, iy: usize) {
    let s = l.stride();
    let row = iy * s;
    let x = &l.x[row - s..row + 2 * s];
    let (up, cur, down) = (&x[..s], &x[s..2 * s], &x[2 * s..]);
    let b = &l.b[row..row + s];
    let m = &l.mask[row..row + s];
    let r = &mut l.r[row..row + s];
    for (((ri, ax), bi), mi) in r[1..]
        .iter_mut()
        .zip(stencil(up, cur, down, l.nx))
        .zip(&b[1..])
        .zip(&m[1..])
    {
        *ri = (bi - ax) * f32::from(*mi);
    }
}

/// Coarse right-hand side: transpose of bilinear prolongation applied to the fine residual.
/// Coarse padded cell `C` gathers fine padded cells `2C - 2 ..= 2C + 1` in each axis with
/// weights `1/4, 3/4, 3/4, 1/4`.
#[multiversion(targets("x86_64+avx2"))]
fn restrict(f: &Level, c: &mut Level) {
    const W: [f32; 4] = [0.25, 0.75, 0.75, 0.25];
    let (fs, cs) = (f.stride(), c.stride());
    for cy in 1..=c.ny {
        let out = &mut c.b[cy * cs..(cy + 1) * cs];
        out.fill(0.0);
        for (dy, wy) in W.iter().enumerate() {
            let fy = 2 * cy + dy - 2;
            let row = &f.r[fy * fs..(fy + 1) * fs];
            for (o, quad) in out[1..=c.nx].iter_mut().zip(row.windows(4).step_by(2)) {
                *o += wy * (0.25 * (quad[0] + quad[3]) + 0.75 * (quad[1] + quad[2]));
            }
        }
        for (o, m) in out.iter_mut().zip(&c.mask[cy * cs..(cy + 1) * cs]) {
            *o *= f32::from(*m);
        }
    }
}

/// `x_fine += P x_coarse` (bilinear), masked to free fine cells. Fine padded cell `2C - 1`
/// leans on coarse cell `C - 1`, fine `2C` on `C + 1` (weights 9/16, 3/16, 3/16, 1/16).
#[multiversion(targets("x86_64+avx2"))]
fn prolong_add(c: &Level, f: &mut Level) {
    let (fs, cs) = (f.stride(), c.stride());
    for cy in 1..=c.ny {
        let mid = &c.x[cy * cs..(cy + 1) * cs];
        for (fy, ny2) in [(2 * cy - 1, cy - 1), (2 * cy, cy + 1)] {
            let side = &c.x[ny2 * cs..(ny2 + 1) * cs];
            let m = &f.mask[fy * fs..(fy + 1) * fs];
            let x = &mut f.x[fy * fs..(fy + 1) * fs];
            for cx in 1..=c.nx {
                let (c0, s0) = (mid[cx], side[cx]);
                let lo = 0.5625 * c0 + 0.1875 * (mid[cx - 1] + s0) + 0.0625 * side[cx - 1];
                let hi = 0.5625 * c0 + 0.1875 * (mid[cx + 1] + s0) + 0.0625 * side[cx + 1];
                x[2 * cx - 1] += lo * f32::from(m[2 * cx - 1]);
                x[2 * cx] += hi * f32::from(m[2 * cx]);
            }
        }
    }
}

/// The two precisions the solver works in: f64 for the outer residual, f32 inside.
trait Real:
    Copy + std::ops::Mul<Output = Self> + std::ops::Sub<Output = Self> + From<f32> + From<u8>
{
    /// Dot product accumulated in f64.
    fn dot(a: &[Self], b: &[Self]) -> f64;
}

impl Real for f64 {
    fn dot(a: &[f64], b: &[f64]) -> f64 {
        dot64(a, b)
    }
}

impl Real for f32 {
    fn dot(a: &[f32], b: &[f32]) -> f64 {
        dot32(a, b)
    }
}

/// `y = A x` on the padded fine grid (fixed cells give 0); returns `x . y`.
#[multiversion(targets("x86_64+avx2"))]
fn apply_a<T: Real>(nx: usize, ny: usize, mask: &[u8], x: &[T], y: &mut [T]) -> f64 {
    let s = padded(nx);
    let mut dot = 0.0;
    for iy in 1..=ny {
        let row = iy * s;
        let xs = &x[row - s..row + 2 * s];
        let (up, cur, down) = (&xs[..s], &xs[s..2 * s], &xs[2 * s..]);
        let m = &mask[row..row + s];
        let ys = &mut y[row..row + s];
        for ((yi, ax), &mi) in ys[1..]
            .iter_mut()
            .zip(stencil(up, cur, down, nx))
            .zip(&m[1..])
        {
            *yi = ax * T::from(mi);
        }
        dot += T::dot(&ys[1..=nx], &cur[1..=nx]);
    }
    dot
}

/// Dot product in 8 independent lanes, so it vectorises (a single accumulator cannot be
/// reordered under strict floating point).
#[multiversion(targets("x86_64+avx2"))]
fn dot64(a: &[f64], b: &[f64]) -> f64 {
    let mut lanes = [0.0f64; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let tail: f64 = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .map(|(x, y)| x * y)
        .sum();
    for (x, y) in ca.zip(cb) {
        for k in 0..8 {
            lanes[k] += x[k] * y[k];
        }
    }
    lanes.iter().sum::<f64>() + tail
}

/// f32 dot product, 8 lanes per block of 1024, blocks summed in f64.
#[multiversion(targets("x86_64+avx2"))]
fn dot32(a: &[f32], b: &[f32]) -> f64 {
    a.chunks(1024)
        .zip(b.chunks(1024))
        .map(|(x, y)| {
            let mut lanes = [0.0f32; 8];
            let (cx, cy) = (x.chunks_exact(8), y.chunks_exact(8));
            let tail: f32 = cx
                .remainder()
                .iter()
                .zip(cy.remainder())
                .map(|(p, q)| p * q)
                .sum();
            for (p, q) in cx.zip(cy) {
                for k in 0..8 {
                    lanes[k] += p[k] * q[k];
                }
            }
            f64::from(lanes.iter().sum::<f32>() + tail)
        })
        .sum()
}

/// Inner solve of refinement: `A e ~= r` by f32 PCG (standard Fletcher-Reeves beta) from
/// `e = 0`, until the residual drops by `reduction` or `max_iters` pass. Returns iterations.
#[allow(clippy::too_many_arguments)]
fn inner_pcg(
    mg: &mut Hierarchy,
    mask: &[u8],
    nx: usize,
    ny: usize,
    r: &mut Vec<f32>,
    e: &mut [f32],
    work: &mut InnerWork,
    reduction: f64,
    max_iters: usize,
) -> usize {
    let InnerWork { z, p, q } = work;
    e.fill(0.0);
    let r0 = dot32(r, r).sqrt();
    let stop = reduction * r0;
    mg.apply(r, z);
    p.copy_from_slice(z);
    let mut rz = dot32(r, z);
    let mut it = 0;
    while it < max_iters {
        it += 1;
        let pq = apply_a(nx, ny, mask, p, q);
        if pq <= 0.0 || !pq.is_finite() {
            break;
        }
        let alpha = (rz / pq) as f32;
        let rr = axpy_pair_norm(alpha, p, q, e, r);
        if rr.sqrt() <= stop {
            break;
        }
        mg.apply(r, z);
        let rz_new = dot32(r, z);
        let beta = (rz_new / rz) as f32;
        rz = rz_new;
        xpby(z, beta, p);
    }
    it
}

/// `e += alpha p; r -= alpha q`, returning `r . r` (f64 over blocks, 8 f32 lanes within), in
/// one pass.
#[multiversion(targets("x86_64+avx2"))]
fn axpy_pair_norm(alpha: f32, p: &[f32], q: &[f32], e: &mut [f32], r: &mut [f32]) -> f64 {
    let mut total = 0.0f64;
    for (((eb, rb), pb), qb) in e
        .chunks_mut(1024)
        .zip(r.chunks_mut(1024))
        .zip(p.chunks(1024))
        .zip(q.chunks(1024))
    {
        let mut lanes = [0.0f32; 8];
        for (((ec, rc), pc), qc) in eb
            .chunks_mut(8)
            .zip(rb.chunks_mut(8))
            .zip(pb.chunks(8))
            .zip(qb.chunks(8))
        {
            for k in 0..ec.len() {
                ec[k] += alpha * pc[k];
                rc[k] -= alpha * qc[k];
                lanes[k] += rc[k] * rc[k];
            }
        }
        total += f64::from(lanes.iter().sum::<f32>());
    }
    total
}

/// `p = z + beta p`.
#[multiversion(targets("x86_64+avx2"))]
fn xpby(z: &[f32], beta: f32, p: &mut [f32]) {
    for (pi, zi) in p.iter_mut().zip(z) {
        *pi = zi + beta * *pi;
    }
}

/// Buffers kept by each thread between solves, so the next floor of the same grid reuses
/// them instead of faulting in fresh zeroed pages.
#[derive(Default)]
struct Spare {
    levels: Vec<Level>,
    f64s: Vec<Vec<f64>>,
    f32s: Vec<Vec<f32>>,
}

thread_local! {
    static SPARE: std::cell::RefCell<Spare> = std::cell::RefCell::new(Spare::default());
}

/// A zeroed vector of `n` elements, reusing `v` when it has that length.
fn zeroed<T: Copy + Default>(v: Option<Vec<T>>, n: usize) -> Vec<T> {
    match v {
        Some(mut v) if v.len() == n => {
            v.fill(T::default());
            v
        }
        _ => vec![T::default(); n],
    }
}

/// A vector of `n` elements whose contents the caller overwrites before reading, reusing `v`.
fn scratch<T: Copy + Default>(v: Option<Vec<T>>, n: usize) -> Vec<T> {
    match v {
        Some(v) if v.len() == n => v,
        _ => vec![T::default(); n],
    }
}

/// Scratch vectors of the inner solve.
struct InnerWork {
    z: Vec<f32>,
    p: Vec<f32>,
    q: Vec<f32>,
}

impl Problem {
    fn check(&self) -> Result<(), LaplaceError> {
        let n = self.nx * self.ny;
        for len in [self.fixed.len(), self.values.len()] {
            if len != n {
                return Err(LaplaceError::Shape {
                    expected: n,
                    got: len,
                });
            }
        }
        if self.nx < 3 || self.ny < 3 {
            return Err(LaplaceError::TooSmall {
                nx: self.nx,
                ny: self.ny,
            });
        }
        for iy in 0..self.ny {
            for ix in 0..self.nx {
                let ring = ix == 0 || iy == 0 || ix + 1 == self.nx || iy + 1 == self.ny;
                if ring && !self.fixed[iy * self.nx + ix] {
                    return Err(LaplaceError::OpenBoundary { ix, iy });
                }
            }
        }
        Ok(())
    }

    /// The discrete residual `max |4 psi_i - sum psi_j|` over free cells of `psi`.
    pub fn max_abs_residual(&self, psi: &[f64]) -> f64 {
        let nx = self.nx;
        let mut worst = 0.0f64;
        for iy in 1..self.ny.saturating_sub(1) {
            for ix in 1..nx.saturating_sub(1) {
                let i = iy * nx + ix;
                if self.fixed[i] {
                    continue;
                }
                let r = 4.0 * psi[i] - psi[i - 1] - psi[i + 1] - psi[i - nx] - psi[i + nx];
                worst = worst.max(r.abs());
            }
        }
        worst
    }

    /// Solves in place: on return `values` holds psi everywhere.
    pub fn solve(&mut self, opts: &SolveOptions) -> Result<SolveReport, LaplaceError> {
        self.check()?;
        let start = Instant::now();
        let (nx, ny) = (self.nx, self.ny);
        let s = padded(nx);
        let n = s * padded(ny);
        let pad = |ix: usize, iy: usize| (iy + 1) * s + ix + 1;
        let free: Vec<bool> = self.fixed.iter().map(|f| !f).collect();
        let mut spare = SPARE.with(|c| std::mem::take(&mut *c.borrow_mut()));
        let mut mg = Hierarchy::new(
            nx,
            ny,
            &free,
            opts.smooth_sweeps,
            std::mem::take(&mut spare.levels),
        );
        let (mut f64s, mut f32s) = (spare.f64s.into_iter(), spare.f32s.into_iter());
        let mask = mg.levels[0].mask.clone();

        // b_i = sum of fixed neighbours' values; x = initial guess on free cells. Row-wise on
        // slices; the outer ring is fixed, so every free cell has all four neighbours.
        let mut b = zeroed(f64s.next(), n);
        let mut x = zeroed(f64s.next(), n);
        let (fixed, values) = (&self.fixed, &self.values);
        for iy in 1..ny - 1 {
            let row = iy * nx;
            let (f_up, f_cur, f_down) = (
                &fixed[row - nx..row],
                &fixed[row..row + nx],
                &fixed[row + nx..row + 2 * nx],
            );
            let (v_up, v_cur, v_down) = (
                &values[row - nx..row],
                &values[row..row + nx],
                &values[row + nx..row + 2 * nx],
            );
            let prow = (iy + 1) * s + 1;
            let (b_row, x_row) = (&mut b[prow..prow + nx], &mut x[prow..prow + nx]);
            let pick = |f: bool, v: f64| if f { v } else { 0.0 };
            for ix in 1..nx - 1 {
                if f_cur[ix] {
                    continue;
                }
                b_row[ix] = pick(f_cur[ix - 1], v_cur[ix - 1])
                    + pick(f_cur[ix + 1], v_cur[ix + 1])
                    + pick(f_up[ix], v_up[ix])
                    + pick(f_down[ix], v_down[ix]);
                x_row[ix] = v_cur[ix];
            }
        }
        let bnorm = dot64(&b, &b).sqrt();
        let target = opts.rel_tol * bnorm;
        // Iterative refinement: the residual and the solution in f64, the correction from an
        // f32 MG-PCG solve, which moves half the bytes of an f64 one. Each inner solve cuts
        // the residual by INNER_REDUCTION; a few outer steps reach any tolerance f64 allows.
        // Ghost cells of these are never written, so reused ones still hold 0 there.
        let mut q = scratch(f64s.next(), n);
        let mut r32 = scratch(f32s.next(), n);
        let mut e32 = scratch(f32s.next(), n);
        let mut work = InnerWork {
            z: scratch(f32s.next(), n),
            p: scratch(f32s.next(), n),
            q: scratch(f32s.next(), n),
        };
        let mut iterations = 0;
        // The true residual `||b - A x||` of the current x, once measured (never the CG
        // recurrence's estimate).
        let mut measured: Option<f64> = None;
        for _ in 0..=MAX_REFINEMENTS {
            apply_a(nx, ny, &mask, &x, &mut q);
            let mut rr = 0.0;
            for ((r, bi), qi) in r32.iter_mut().zip(&b).zip(&q) {
                let v = bi - qi;
                rr += v * v;
                *r = v as f32;
            }
            let rnorm = rr.sqrt();
            measured = Some(rnorm);
            if rnorm <= target || iterations >= opts.max_iters {
                break;
            }
            // Never ask the inner solve for more than f32 can give, nor for less than needed.
            let reduction = (target / rnorm).clamp(INNER_REDUCTION, 0.5);
            iterations += inner_pcg(
                &mut mg,
                &mask,
                nx,
                ny,
                &mut r32,
                &mut e32,
                &mut work,
                reduction,
                opts.max_iters - iterations,
            );
            for (xi, ei) in x.iter_mut().zip(&e32) {
                *xi += f64::from(*ei);
            }
            measured = None;
        }
        for iy in 1..ny - 1 {
            for ix in 1..nx - 1 {
                let i = iy * nx + ix;
                if !self.fixed[i] {
                    self.values[i] = x[pad(ix, iy)];
                }
            }
        }
        // Measured after the last correction unless the refinement ran out of steps.
        let true_r = measured.unwrap_or_else(|| {
            apply_a(nx, ny, &mask, &x, &mut q);
            b.iter()
                .zip(&q)
                .map(|(bi, qi)| (bi - qi) * (bi - qi))
                .sum::<f64>()
                .sqrt()
        });
        let rel = if bnorm > 0.0 { true_r / bnorm } else { 0.0 };
        let levels = mg.levels.len();
        SPARE.with(|c| {
            *c.borrow_mut() = Spare {
                levels: mg.levels,
                f64s: vec![b, x, q],
                f32s: vec![r32, e32, work.z, work.p, work.q],
            }
        });
        Ok(SolveReport {
            iterations,
            rel_residual: rel,
            converged: rel <= opts.rel_tol * 1.01 || true_r == 0.0,
            levels,
            seconds: start.elapsed().as_secs_f64(),
        })
    }
}

/// A benchmark floor: `n x n` cells, linear boundary values, and random rectangular keep-out
/// zones (4-60 cells a side, each at its centroid's psi, Assumption 1) until `fraction` of the
/// cells are keep-out. Deterministic for a seed.
pub fn bench_problem(n: usize, fraction: f64, seed: u64) -> Problem {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut fixed = vec![false; n * n];
    let mut values = vec![0.0; n * n];
    for iy in 0..n {
        for ix in 0..n {
            let i = iy * n + ix;
            values[i] = iy as f64 / (n - 1) as f64;
            fixed[i] = ix == 0 || iy == 0 || ix + 1 == n || iy + 1 == n;
        }
    }
    let target = (n * n) as f64 * fraction.clamp(0.0, 0.9);
    let side = (n / 4).clamp(5, 60);
    let mut count = 0usize;
    while (count as f64) < target {
        let (w, h) = (rng.random_range(4..side), rng.random_range(4..side));
        let (x0, y0) = (rng.random_range(1..n - w), rng.random_range(1..n - h));
        let v = (y0 as f64 + h as f64 / 2.0) / (n - 1) as f64;
        for iy in y0..y0 + h {
            for ix in x0..x0 + w {
                let i = iy * n + ix;
                count += usize::from(!fixed[i]);
                fixed[i] = true;
                values[i] = v;
            }
        }
    }
    Problem {
        nx: n,
        ny: n,
        fixed,
        values,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A random-obstacle problem with linear boundary values.
    fn problem(nx: usize, ny: usize, seed: u64, obstacles: usize) -> Problem {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut fixed = vec![false; nx * ny];
        let mut values = vec![0.0; nx * ny];
        for iy in 0..ny {
            for ix in 0..nx {
                let i = iy * nx + ix;
                values[i] = iy as f64 / (ny - 1) as f64;
                fixed[i] = ix == 0 || iy == 0 || ix + 1 == nx || iy + 1 == ny;
            }
        }
        for k in 0..obstacles {
            let (w, h) = (rng.random_range(1..nx / 4), rng.random_range(1..ny / 4));
            let (x0, y0) = (rng.random_range(1..nx - w), rng.random_range(1..ny - h));
            let v = (k as f64 * 0.37) % 1.0;
            for iy in y0..y0 + h {
                for ix in x0..x0 + w {
                    fixed[iy * nx + ix] = true;
                    values[iy * nx + ix] = v;
                }
            }
        }
        Problem {
            nx,
            ny,
            fixed,
            values,
        }
    }

    #[test]
    fn uniform_flow_is_exact() {
        let mut p = problem(37, 23, 0, 0);
        let expected = p.values.clone();
        let rep = p.solve(&SolveOptions::default()).unwrap();
        assert!(rep.converged);
        for (a, e) in p.values.iter().zip(&expected) {
            assert!((a - e).abs() < 1e-12, "{a} vs {e}");
        }
    }

    #[test]
    fn matches_a_direct_solve() {
        use nalgebra::{DMatrix, DVector};
        for seed in 0..4 {
            let (nx, ny) = (17 + seed as usize, 13);
            let mut p = problem(nx, ny, seed, 3);
            let free: Vec<usize> = (0..nx * ny).filter(|&i| !p.fixed[i]).collect();
            let index = |i: usize| free.iter().position(|&f| f == i);
            let mut a = DMatrix::<f64>::zeros(free.len(), free.len());
            let mut b = DVector::<f64>::zeros(free.len());
            for (row, &i) in free.iter().enumerate() {
                a[(row, row)] = 4.0;
                for j in [i - 1, i + 1, i - nx, i + nx] {
                    match index(j) {
                        Some(col) => a[(row, col)] = -1.0,
                        None => b[row] += p.values[j],
                    }
                }
            }
            let exact = a.lu().solve(&b).unwrap();
            p.solve(&SolveOptions {
                rel_tol: 1e-12,
                ..Default::default()
            })
            .unwrap();
            for (row, &i) in free.iter().enumerate() {
                assert!(
                    (p.values[i] - exact[row]).abs() < 1e-9,
                    "seed {seed} cell {i}"
                );
            }
        }
    }

    #[test]
    fn reaches_tolerance_with_few_iterations_on_obstacles() {
        let mut p = problem(257, 201, 5, 40);
        let rep = p.solve(&SolveOptions::default()).unwrap();
        assert!(rep.converged, "{rep:?}");
        assert!(rep.rel_residual <= 1e-8);
        assert!(rep.iterations < 40, "{rep:?}");
        // Residual is small in the discrete-equation sense too.
        assert!(p.max_abs_residual(&p.values) < 1e-6);
    }

    #[test]
    fn reused_buffers_give_the_same_answer() {
        // Solve A then B on this thread (B reuses A's buffers), and B alone on a fresh thread.
        let mut a = problem(65, 48, 1, 12);
        let b = problem(65, 48, 2, 12);
        a.solve(&SolveOptions::default()).unwrap();
        let mut reused = b.clone();
        reused.solve(&SolveOptions::default()).unwrap();
        let fresh = std::thread::spawn(move || {
            let mut b = b;
            b.solve(&SolveOptions::default()).unwrap();
            b
        })
        .join()
        .unwrap();
        assert_eq!(reused.values, fresh.values);
    }

    #[test]
    fn rejects_open_boundary() {
        let mut p = problem(5, 5, 0, 0);
        p.fixed[1] = false;
        assert_eq!(
            p.solve(&SolveOptions::default()),
            Err(LaplaceError::OpenBoundary { ix: 1, iy: 0 })
        );
    }
}
