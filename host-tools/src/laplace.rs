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
            smooth_sweeps: 1,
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
    /// 1 for free cells, 0 for fixed and padding.
    mask: Vec<f32>,
    /// Right-hand side.
    b: Vec<f32>,
    /// Solution / correction.
    x: Vec<f32>,
    /// Residual scratch.
    r: Vec<f32>,
}

impl Level {
    fn stride(&self) -> usize {
        padded(self.nx)
    }
    fn new(nx: usize, ny: usize, mask: Vec<f32>) -> Self {
        let n = padded(nx) * padded(ny);
        Self {
            nx,
            ny,
            mask,
            b: vec![0.0; n],
            x: vec![0.0; n],
            r: vec![0.0; n],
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
const COARSE_SWEEPS: usize = 40;

impl Hierarchy {
    fn new(nx: usize, ny: usize, free: &[bool], sweeps: usize) -> Self {
        let s = padded(nx);
        let mut mask = vec![0.0f32; s * padded(ny)];
        for iy in 0..ny {
            for ix in 0..nx {
                if free[iy * nx + ix] {
                    mask[(iy + 1) * s + ix + 1] = 1.0;
                }
            }
        }
        let mut levels = vec![Level::new(nx, ny, mask)];
        loop {
            let Some(fine) = levels.last() else { break };
            if fine.nx.min(fine.ny) <= COARSEST {
                break;
            }
            let (cnx, cny) = (fine.nx.div_ceil(2), fine.ny.div_ceil(2));
            let (fs, cs) = (fine.stride(), padded(cnx));
            let mut cmask = vec![0.0f32; cs * padded(cny)];
            for cy in 0..cny {
                for cx in 0..cnx {
                    let mut all = 1.0f32;
                    for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                        let (fx, fy) = (2 * cx + dx, 2 * cy + dy);
                        if fx < fine.nx && fy < fine.ny {
                            all = all.min(fine.mask[(fy + 1) * fs + fx + 1]);
                        }
                    }
                    cmask[(cy + 1) * cs + cx + 1] = all;
                }
            }
            levels.push(Level::new(cnx, cny, cmask));
        }
        Self { levels, sweeps }
    }

    /// `z = M^-1 r` for the padded fine-level residual `r`.
    fn apply(&mut self, r: &[f64], z: &mut [f64]) {
        let Some(l0) = self.levels.first_mut() else {
            return;
        };
        for (b, &v) in l0.b.iter_mut().zip(r) {
            *b = v as f32;
        }
        l0.x.fill(0.0);
        self.vcycle(0);
        let l0 = &self.levels[0];
        for (zi, &v) in z.iter_mut().zip(&l0.x) {
            *zi = f64::from(v);
        }
    }

    fn vcycle(&mut self, k: usize) {
        if k + 1 == self.levels.len() {
            let l = &mut self.levels[k];
            for _ in 0..COARSE_SWEEPS {
                rb_sweep(l, 0);
                rb_sweep(l, 1);
            }
            return;
        }
        {
            let l = &mut self.levels[k];
            for _ in 0..self.sweeps {
                rb_sweep(l, 0);
            }
            residual(l);
        }
        let (fine, coarse) = self.levels.split_at_mut(k + 1);
        let (f, c) = (&fine[k], &mut coarse[0]);
        restrict(f, c);
        c.x.fill(0.0);
        self.vcycle(k + 1);
        let (fine, coarse) = self.levels.split_at_mut(k + 1);
        prolong_add(&coarse[0], &mut fine[k]);
        let l = &mut self.levels[k];
        for _ in 0..self.sweeps {
            rb_sweep(l, 1);
        }
    }
}

/// Relaxes the cells of padded row `iy` with `(ix + iy) % 2 == color`.
fn relax_row(l: &mut Level, iy: usize, color: usize) {
    let s = l.stride();
    let (before, rest) = l.x.split_at_mut(iy * s);
    let (cur, after) = rest.split_at_mut(s);
    let up = &before[(iy - 1) * s..iy * s];
    let down = &after[..s];
    let b = &l.b[iy * s..(iy + 1) * s];
    let m = &l.mask[iy * s..(iy + 1) * s];
    let mut i = 1 + ((color + iy + 1) % 2);
    while i <= l.nx {
        let v = 0.25 * (b[i] + cur[i - 1] + cur[i + 1] + up[i] + down[i]);
        cur[i] = v * m[i];
        i += 2;
    }
}

/// One red-black Gauss-Seidel sweep, `first` colour then the other, in a single pass over
/// memory: row `iy` gets its first-colour update, then row `iy - 1` (whose neighbours are now
/// all up to date) its second-colour one. Same result as two separate half sweeps.
fn rb_sweep(l: &mut Level, first: usize) {
    let second = 1 - first;
    for iy in 1..=l.ny + 1 {
        if iy <= l.ny {
            relax_row(l, iy, first);
        }
        if iy >= 2 {
            relax_row(l, iy - 1, second);
        }
    }
}

/// `r = b - A x` on free cells, 0 elsewhere.
fn residual(l: &mut Level) {
    let s = l.stride();
    for iy in 1..=l.ny {
        let row = iy * s;
        let x = &l.x[row - s..row + 2 * s];
        let (up, cur, down) = (&x[..s], &x[s..2 * s], &x[2 * s..]);
        let b = &l.b[row..row + s];
        let m = &l.mask[row..row + s];
        let r = &mut l.r[row..row + s];
        for i in 1..=l.nx {
            let ax = 4.0 * cur[i] - cur[i - 1] - cur[i + 1] - up[i] - down[i];
            r[i] = (b[i] - ax) * m[i];
        }
    }
}

/// Coarse right-hand side: transpose of bilinear prolongation applied to the fine residual.
/// Coarse padded cell `C` gathers fine padded cells `2C - 2 ..= 2C + 1` in each axis with
/// weights `1/4, 3/4, 3/4, 1/4`.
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
            *o *= m;
        }
    }
}

/// `x_fine += P x_coarse` (bilinear), masked to free fine cells. Fine padded cell `2C - 1`
/// leans on coarse cell `C - 1`, fine `2C` on `C + 1` (weights 9/16, 3/16, 3/16, 1/16).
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
                x[2 * cx - 1] += lo * m[2 * cx - 1];
                x[2 * cx] += hi * m[2 * cx];
            }
        }
    }
}

/// `y = A x` on the padded fine grid (f64); returns `x . y`.
fn apply_a(nx: usize, ny: usize, mask: &[f32], x: &[f64], y: &mut [f64]) -> f64 {
    let s = padded(nx);
    let mut dot = 0.0;
    for iy in 1..=ny {
        let row = iy * s;
        let xs = &x[row - s..row + 2 * s];
        let (up, cur, down) = (&xs[..s], &xs[s..2 * s], &xs[2 * s..]);
        let m = &mask[row..row + s];
        let ys = &mut y[row..row + s];
        for i in 1..=nx {
            let v = (4.0 * cur[i] - cur[i - 1] - cur[i + 1] - up[i] - down[i]) * f64::from(m[i]);
            ys[i] = v;
            dot += v * cur[i];
        }
    }
    dot
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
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
        let mut mg = Hierarchy::new(nx, ny, &free, opts.smooth_sweeps);
        let mask = mg.levels[0].mask.clone();

        // b_i = sum of fixed neighbours' values; x = initial guess on free cells.
        let mut b = vec![0.0f64; n];
        let mut x = vec![0.0f64; n];
        for iy in 1..ny - 1 {
            for ix in 1..nx - 1 {
                let i = iy * nx + ix;
                if self.fixed[i] {
                    continue;
                }
                let mut acc = 0.0;
                for j in [i - 1, i + 1, i - nx, i + nx] {
                    if self.fixed[j] {
                        acc += self.values[j];
                    }
                }
                b[pad(ix, iy)] = acc;
                x[pad(ix, iy)] = self.values[i];
            }
        }
        let bnorm = dot(&b, &b).sqrt();
        let mut r = vec![0.0f64; n];
        let mut q = vec![0.0f64; n];
        apply_a(nx, ny, &mask, &x, &mut q);
        for ((ri, bi), qi) in r.iter_mut().zip(&b).zip(&q) {
            *ri = bi - qi;
        }
        let mut rnorm = dot(&r, &r).sqrt();
        let target = opts.rel_tol * bnorm;
        let mut iterations = 0;
        if rnorm > target {
            let mut z = vec![0.0f64; n];
            let mut z_old = vec![0.0f64; n];
            mg.apply(&r, &mut z);
            let mut p = z.clone();
            let mut rz = dot(&r, &z);
            while iterations < opts.max_iters && rnorm > target {
                iterations += 1;
                let pq = apply_a(nx, ny, &mask, &p, &mut q);
                if pq <= 0.0 || !pq.is_finite() {
                    break;
                }
                let alpha = rz / pq;
                let mut rr = 0.0;
                for (((xi, ri), pi), qi) in x.iter_mut().zip(r.iter_mut()).zip(&p).zip(&q) {
                    *xi += alpha * pi;
                    *ri -= alpha * qi;
                    rr += *ri * *ri;
                }
                rnorm = rr.sqrt();
                if rnorm <= target {
                    break;
                }
                std::mem::swap(&mut z, &mut z_old);
                mg.apply(&r, &mut z);
                let (mut rz_new, mut rz_old) = (0.0, 0.0);
                for ((ri, zi), zo) in r.iter().zip(&z).zip(&z_old) {
                    rz_new += ri * zi;
                    rz_old += ri * zo;
                }
                // Flexible (Polak-Ribiere) beta: robust to the f32 preconditioner.
                let beta = (rz_new - rz_old) / rz;
                rz = rz_new;
                for (pi, zi) in p.iter_mut().zip(&z) {
                    *pi = zi + beta * *pi;
                }
            }
        }
        for iy in 1..ny - 1 {
            for ix in 1..nx - 1 {
                let i = iy * nx + ix;
                if !self.fixed[i] {
                    self.values[i] = x[pad(ix, iy)];
                }
            }
        }
        // The true residual, recomputed rather than trusted from the recurrence.
        apply_a(nx, ny, &mask, &x, &mut q);
        let true_r: f64 = b
            .iter()
            .zip(&q)
            .map(|(bi, qi)| (bi - qi) * (bi - qi))
            .sum::<f64>()
            .sqrt();
        let rel = if bnorm > 0.0 { true_r / bnorm } else { 0.0 };
        Ok(SolveReport {
            iterations,
            rel_residual: rel,
            converged: rel <= opts.rel_tol * 1.01 || true_r == 0.0,
            levels: mg.levels.len(),
            seconds: start.elapsed().as_secs_f64(),
        })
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
    fn rejects_open_boundary() {
        let mut p = problem(5, 5, 0, 0);
        p.fixed[1] = false;
        assert_eq!(
            p.solve(&SolveOptions::default()),
            Err(LaplaceError::OpenBoundary { ix: 1, iy: 0 })
        );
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
