//! The stream function psi of one floor: boundary conditions (paper Eq. 2a-2b), keep-out zone
//! constants (Assumption 1), and the Laplace solve.
//!
//! With n1 the floor's nominal direction and n2 = n1 turned 90 degrees counter-clockwise, let
//! `s(r) = r . n2`. The sides where `s` is smallest and largest hold `psi_min` and `psi_max`;
//! the inflow and outflow sides are linear in `s` (Eq. 2a, 2b; `r_A`, `r_B` are the cell
//! centres at the ends of the inflow side). A keep-out zone holds the value of that same
//! linear function at its centroid (Assumption 1: the line through the centroid parallel to
//! n1 meets both ends at one stream value).
//!
//! Where a keep-out zone reaches the outer ring of the grid, the keep-out value wins: the cell
//! cannot be flown, so it must not carry a boundary streamline. The resulting jump on the
//! boundary is a fan of streamlines from one point, which the skyroad width check then merges.

use skyroad_shared::Direction;

use crate::city::{Axis, City};
use crate::generate::keepout::FloorKeepOut;
use crate::generate::laplace::{LaplaceError, Problem, SolveOptions, SolveReport};

/// Nominal direction of floor index `h` (0-based): floors alternate between +x and +y,
/// starting from `first_direction` (always the positive axis: with `"y"` first, floor 2 runs
/// along +x, not -x). psi grows along n1 turned a quarter counter-clockwise: northwards (+y)
/// on a +x floor, westwards (-x) on a +y floor (docs/city-format.md).
pub fn floor_direction(city: &City, h: u32) -> Direction {
    let x_first = city.floors.first_direction == Axis::X;
    if (h % 2 == 0) == x_first {
        Direction::PlusX
    } else {
        Direction::PlusY
    }
}

/// The linear stream value of Eq. 2 / Assumption 1 at a point.
#[derive(Clone, Copy, Debug)]
pub struct LinearPsi {
    n2: [f64; 2],
    s_min: f64,
    s_max: f64,
    psi_min: f64,
    psi_max: f64,
}

impl LinearPsi {
    /// For a floor with nominal direction `n1`.
    pub fn new(city: &City, n1: Direction) -> Self {
        let v = n1.ccw().vector();
        let n2 = [f64::from(v[0]), f64::from(v[1])];
        let c = city.grid.cell_m;
        let (w, h) = (f64::from(city.grid.nx) * c, f64::from(city.grid.ny) * c);
        // Extremes of r . n2 over the cell centres of the grid.
        let corners = [
            [0.5 * c, 0.5 * c],
            [w - 0.5 * c, 0.5 * c],
            [0.5 * c, h - 0.5 * c],
            [w - 0.5 * c, h - 0.5 * c],
        ];
        let s = corners.map(|p| p[0] * n2[0] + p[1] * n2[1]);
        Self {
            n2,
            s_min: s.iter().copied().fold(f64::INFINITY, f64::min),
            s_max: s.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            psi_min: city.skyroads.psi_min,
            psi_max: city.skyroads.psi_max,
        }
    }

    /// Metres across the undisturbed flow per unit of psi.
    pub fn metres_per_psi(&self) -> f64 {
        (self.s_max - self.s_min) / (self.psi_max - self.psi_min)
    }

    /// The city's zone-value lattice on this floor (`skyroads.zone_lattice`).
    pub fn lattice(&self, city: &City) -> Lattice {
        let m = city.skyroads.zone_lattice();
        Lattice {
            origin: self.psi_min,
            top: self.psi_max,
            step: m * city.skyroads.min_width_m / self.metres_per_psi(),
        }
    }

    /// psi at point `r` (metres), clamped to `[psi_min, psi_max]`.
    pub fn at(&self, r: [f64; 2]) -> f64 {
        let s = r[0] * self.n2[0] + r[1] * self.n2[1];
        let t = ((s - self.s_min) / (self.s_max - self.s_min)).clamp(0.0, 1.0);
        self.psi_min + t * (self.psi_max - self.psi_min)
    }
}

/// Which of the floor's two walls (the psi_min and psi_max sides) a keep-out zone touches.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Wall {
    /// Neither.
    None,
    /// The psi_min side.
    Min,
    /// The psi_max side.
    Max,
    /// Both (the zone spans the floor across the flow).
    Both,
}

/// Per zone (`zone k` at `k - 1`), the wall it touches. A zone on a wall takes the wall's value
/// when the lattice is on: with the centroid's value, every streamline between the wall's
/// value and the zone's would leave the boundary at the point where they meet (a fan), and the
/// pinch there merges every band between them; the wall's line crosses the zone, so the value
/// stays on a line through it (Assumption 1's rule, with the wall's line for the centroid's).
pub fn walls_touched(city: &City, n1: Direction, keepout: &FloorKeepOut) -> Vec<Wall> {
    let mut out = vec![Wall::None; keepout.zones.len()];
    if city.skyroads.zone_lattice() == 0.0 {
        return out;
    }
    let (nx, ny) = (city.grid.nx as usize, city.grid.ny as usize);
    // n2 = n1 turned counter-clockwise; psi_min lies where r . n2 is smallest.
    let v = n1.ccw().vector();
    let (min_cells, max_cells): (Vec<usize>, Vec<usize>) = if v[0] != 0 {
        let (lo, hi) = if v[0] > 0 { (0, nx - 1) } else { (nx - 1, 0) };
        (
            (0..ny).map(|iy| iy * nx + lo).collect(),
            (0..ny).map(|iy| iy * nx + hi).collect(),
        )
    } else {
        let (lo, hi) = if v[1] > 0 { (0, ny - 1) } else { (ny - 1, 0) };
        (
            (0..nx).map(|ix| lo * nx + ix).collect(),
            (0..nx).map(|ix| hi * nx + ix).collect(),
        )
    };
    for (cells, wall) in [(min_cells, Wall::Min), (max_cells, Wall::Max)] {
        for i in cells {
            let z = keepout.zone[i];
            if z != 0 {
                let w = &mut out[z as usize - 1];
                *w = match (*w, wall) {
                    (Wall::None, x) => x,
                    (x, y) if x == y => x,
                    _ => Wall::Both,
                };
            }
        }
    }
    out
}

/// Rows of stream values a zone's psi_o is rounded to (`skyroads.zone_lattice`).
#[derive(Clone, Copy, Debug)]
pub struct Lattice {
    origin: f64,
    top: f64,
    /// Step in psi; 0: off.
    step: f64,
}

impl Lattice {
    /// The nearest row to `psi` (`psi` itself when the lattice is off), within the range.
    pub fn snap(&self, psi: f64) -> f64 {
        if self.step <= 0.0 {
            return psi;
        }
        let row = ((psi - self.origin) / self.step).round();
        (self.origin + row * self.step).clamp(self.origin, self.top)
    }
}

/// psi on one floor.
#[derive(Clone, Debug)]
pub struct StreamField {
    /// psi per cell, row-major `[iy * nx + ix]`.
    pub psi: Vec<f64>,
    /// psi_o of zone `k` is `zone_psi[k - 1]`.
    pub zone_psi: Vec<f64>,
    /// The farthest the zone-value lattice moved a zone's value, metres of undisturbed flow
    /// across it (0 without the lattice).
    pub zone_moved_m: f64,
    /// The solver's report.
    pub report: SolveReport,
    /// The Dirichlet problem that was solved (for checks and `--psi-dir`).
    pub fixed: Vec<bool>,
}

/// The floor's Dirichlet problem (free cells start from uniform flow), its zone values and
/// the largest move of a zone value by the lattice, metres.
pub fn floor_problem(
    city: &City,
    n1: Direction,
    keepout: &FloorKeepOut,
) -> (Problem, Vec<f64>, f64) {
    let (nx, ny) = (city.grid.nx as usize, city.grid.ny as usize);
    let c = city.grid.cell_m;
    let lin = LinearPsi::new(city, n1);
    let lattice = lin.lattice(city);
    let mut zone_psi: Vec<f64> = keepout
        .zones
        .iter()
        .map(|z| lattice.snap(lin.at(z.centroid)))
        .collect();
    // The lattice's largest move (walls below are not moves off the line: the wall's line
    // crosses the zone).
    let zone_moved_m = keepout
        .zones
        .iter()
        .zip(&zone_psi)
        .map(|(z, &p)| (p - lin.at(z.centroid)).abs() * lin.metres_per_psi())
        .fold(0.0, f64::max);
    for (k, wall) in walls_touched(city, n1, keepout).into_iter().enumerate() {
        match wall {
            Wall::Min => zone_psi[k] = city.skyroads.psi_min,
            Wall::Max => zone_psi[k] = city.skyroads.psi_max,
            Wall::None | Wall::Both => {}
        }
    }
    let mut fixed = vec![false; nx * ny];
    let mut values = vec![0.0; nx * ny];
    for iy in 0..ny {
        for ix in 0..nx {
            let i = iy * nx + ix;
            let ring = ix == 0 || iy == 0 || ix + 1 == nx || iy + 1 == ny;
            let z = keepout.zone[i];
            fixed[i] = ring || z != 0;
            // Free cells start from uniform flow, a good first guess.
            values[i] = if z != 0 {
                zone_psi[z as usize - 1]
            } else {
                lin.at([(ix as f64 + 0.5) * c, (iy as f64 + 0.5) * c])
            };
        }
    }
    let problem = Problem {
        nx,
        ny,
        fixed,
        values,
    };
    (problem, zone_psi, zone_moved_m)
}

/// Builds the floor's Dirichlet problem and solves it.
pub fn solve_floor(
    city: &City,
    n1: Direction,
    keepout: &FloorKeepOut,
    opts: &SolveOptions,
) -> Result<StreamField, LaplaceError> {
    let (mut problem, zone_psi, zone_moved_m) = floor_problem(city, n1, keepout);
    let report = problem.solve(opts)?;
    Ok(StreamField {
        psi: problem.values,
        zone_psi,
        zone_moved_m,
        report,
        fixed: problem.fixed,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::generate::keepout::KeepOut;

    #[test]
    fn floors_alternate_between_the_positive_axes_and_psi_grows_to_the_left() {
        let mut city = crate::city::City::parse(crate::city::tests::VALID.as_bytes(), "t").unwrap();
        city.floors.count = 4;
        let dirs = |c: &City| (0..4).map(|h| floor_direction(c, h)).collect::<Vec<_>>();
        use Direction::{PlusX as X, PlusY as Y};
        assert_eq!(dirs(&city), [X, Y, X, Y]);
        city.floors.first_direction = Axis::Y;
        assert_eq!(dirs(&city), [Y, X, Y, X]);
        // psi grows along n2 = n1 turned counter-clockwise: north on +x, west on +y.
        for (n1, low, high) in [
            (X, [50.0, 0.0], [50.0, 100.0]),
            (Y, [100.0, 50.0], [0.0, 50.0]),
        ] {
            let l = LinearPsi::new(&city, n1);
            assert!(l.at(low) < l.at(high), "{n1:?}");
        }
    }

    #[test]
    fn the_lattice_rounds_to_the_nearest_row_within_range() {
        let l = Lattice {
            origin: 0.0,
            top: 1.0,
            step: 0.3,
        };
        assert_eq!(l.snap(0.14), 0.0);
        assert!((l.snap(0.16) - 0.3).abs() < 1e-12);
        assert!((l.snap(0.97) - 0.9).abs() < 1e-12);
        // Rows 0, 0.4, 0.8, 1.2: the nearest row to 1.0 is 1.2, clamped to the range.
        let coarse = Lattice { step: 0.4, ..l };
        assert_eq!(coarse.snap(1.0), 1.0);
        assert!((coarse.snap(0.99) - 0.8).abs() < 1e-12);
        let off = Lattice { step: 0.0, ..l };
        assert_eq!(off.snap(0.1234), 0.1234);
    }

    #[test]
    fn zones_on_the_walls_take_the_walls_values() {
        // A floor flowing along +x: n2 = +y, psi_min along y = 0, psi_max along the top row.
        let mut city = crate::city::synthetic::generate(&crate::city::synthetic::GenOptions {
            seed: 1,
            nx: 40,
            ny: 30,
            buildings: 0,
        });
        let c = city.grid.cell_m;
        let b = |x0: f64, y0: f64, x1: f64, y1: f64| crate::city::Building {
            footprint: vec![[x0, y0], [x1, y0], [x1, y1], [x0, y1]],
            holes: vec![],
            height_m: 100.0,
        };
        city.skyroads.clearance_m = 0.0;
        city.buildings = vec![
            b(10.0 * c, 0.0, 14.0 * c, 5.0 * c),       // on the psi_min wall
            b(20.0 * c, 25.0 * c, 24.0 * c, 30.0 * c), // on the psi_max wall
            b(30.0 * c, 10.0 * c, 34.0 * c, 15.0 * c), // inside
        ];
        let ko = KeepOut::new(&city).floor(&city, city.altitude(0));
        let n1 = Direction::PlusX;
        let walls = walls_touched(&city, n1, &ko);
        let (_, zone_psi, moved) = floor_problem(&city, n1, &ko);
        let mut seen = [false; 3];
        for (k, z) in ko.zones.iter().enumerate() {
            match walls[k] {
                Wall::Min => {
                    assert_eq!(zone_psi[k], city.skyroads.psi_min);
                    seen[0] = true;
                }
                Wall::Max => {
                    assert_eq!(zone_psi[k], city.skyroads.psi_max);
                    seen[1] = true;
                }
                _ => {
                    // On the lattice, within half a step of the centroid's value.
                    let lin = LinearPsi::new(&city, n1);
                    let step = city.skyroads.zone_lattice() * city.skyroads.min_width_m
                        / lin.metres_per_psi();
                    assert!((zone_psi[k] - lin.at(z.centroid)).abs() <= 0.5 * step + 1e-12);
                    seen[2] = true;
                }
            }
        }
        assert_eq!(seen, [true; 3]);
        assert!(moved <= 0.5 * city.skyroads.zone_lattice() * city.skyroads.min_width_m + 1e-9);
        // With the lattice off, Assumption 1 exactly, walls included.
        city.skyroads.zone_lattice = Some(0.0);
        let (_, exact, moved) = floor_problem(&city, n1, &ko);
        let lin = LinearPsi::new(&city, n1);
        for (k, z) in ko.zones.iter().enumerate() {
            assert_eq!(exact[k], lin.at(z.centroid));
        }
        assert_eq!(moved, 0.0);
    }
}
