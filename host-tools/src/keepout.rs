//! Keep-out cells per floor and their zones (paper: keep-out subspace R_h).
//!
//! A building is keep-out on floor h when `height_m >= z_h`; a no-fly volume when
//! `floor_m <= z_h <= ceiling_m`. Both are grown by `clearance_m`. A cell is keep-out when any
//! point of it could lie within the clearance of the footprint: its centre lies inside the
//! footprint, or within `clearance_m + cell_m * sqrt(2) / 2` of its outline. This errs on the
//! safe side by at most half a cell diagonal.
//!
//! Keep-out cells split into 4-connected zones, numbered 1.. per floor.

use geo::{Contains, Distance, Euclidean, Point, Polygon};

use crate::city::{polygon_with_holes, City};
use crate::grid::{components, NONE};

/// Cells covered by one footprint (less its holes), row-major indices.
fn rasterize(city: &City, footprint: &[[f64; 2]], holes: &[Vec<[f64; 2]>]) -> Vec<u32> {
    let g = &city.grid;
    let c = g.cell_m;
    let reach = city.skyroads.clearance_m + c * std::f64::consts::FRAC_1_SQRT_2;
    let poly: Polygon<f64> = polygon_with_holes(footprint, holes);
    let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    for p in footprint {
        x0 = x0.min(p[0]);
        y0 = y0.min(p[1]);
        x1 = x1.max(p[0]);
        y1 = y1.max(p[1]);
    }
    let clamp = |v: f64, n: u32| (v / c).floor().clamp(0.0, f64::from(n) - 1.0) as u32;
    let (ix0, ix1) = (clamp(x0 - reach, g.nx), clamp(x1 + reach, g.nx));
    let (iy0, iy1) = (clamp(y0 - reach, g.ny), clamp(y1 + reach, g.ny));
    let mut out = Vec::new();
    for iy in iy0..=iy1 {
        for ix in ix0..=ix1 {
            let p = Point::new((f64::from(ix) + 0.5) * c, (f64::from(iy) + 0.5) * c);
            // Inside the outline and not in a hole, or near any ring (a courtyard's edge too).
            let near = |ring: &geo::LineString<f64>| Euclidean.distance(&p, ring) <= reach;
            if poly.contains(&p) || near(poly.exterior()) || poly.interiors().iter().any(near) {
                out.push(iy * g.nx + ix);
            }
        }
    }
    out
}

/// The keep-out geometry of a city, rasterised once for all floors.
pub struct KeepOut {
    /// Per cell, the tallest building covering it (0 for none).
    height: Vec<f64>,
    /// Per no-fly volume, its cells and `[floor_m, ceiling_m]`.
    no_fly: Vec<(Vec<u32>, f64, f64)>,
}

/// One floor's keep-out cells.
#[derive(Clone, Debug)]
pub struct FloorKeepOut {
    /// Per cell: 0 keep-in, `k > 0` keep-out zone `k`.
    pub zone: Vec<u32>,
    /// Zone `k` is `zones[k - 1]`.
    pub zones: Vec<Zone>,
}

/// A 4-connected keep-out zone.
#[derive(Clone, Debug, PartialEq)]
pub struct Zone {
    /// Number of cells.
    pub cells: usize,
    /// Centroid of the cell centres, metres.
    pub centroid: [f64; 2],
}

impl KeepOut {
    /// Rasterises every footprint of the city.
    pub fn new(city: &City) -> Self {
        let n = city.grid.nx as usize * city.grid.ny as usize;
        let mut height = vec![0.0f64; n];
        for b in &city.buildings {
            for i in rasterize(city, &b.footprint, &b.holes) {
                let h = &mut height[i as usize];
                *h = h.max(b.height_m);
            }
        }
        let no_fly = city
            .no_fly
            .iter()
            .map(|z| (rasterize(city, &z.footprint, &[]), z.floor_m, z.ceiling_m))
            .collect();
        Self { height, no_fly }
    }

    /// Keep-out cells and zones at altitude `z`.
    pub fn floor(&self, city: &City, z: f64) -> FloorKeepOut {
        let (nx, ny) = (city.grid.nx as usize, city.grid.ny as usize);
        let mut blocked: Vec<bool> = self.height.iter().map(|&h| h >= z).collect();
        for (cells, lo, hi) in &self.no_fly {
            if *lo <= z && z <= *hi {
                for &i in cells {
                    blocked[i as usize] = true;
                }
            }
        }
        let cls: Vec<u32> = blocked.iter().map(|&b| if b { 0 } else { NONE }).collect();
        let (comp, labels) = components(&cls, nx, ny);
        let c = city.grid.cell_m;
        let mut acc = vec![(0usize, 0.0f64, 0.0f64); labels.len()];
        let mut zone = vec![0u32; nx * ny];
        for (i, &k) in comp.iter().enumerate() {
            if k != NONE {
                zone[i] = k + 1;
                let a = &mut acc[k as usize];
                a.0 += 1;
                a.1 += ((i % nx) as f64 + 0.5) * c;
                a.2 += ((i / nx) as f64 + 0.5) * c;
            }
        }
        let zones = acc
            .iter()
            .map(|&(cells, sx, sy)| Zone {
                cells,
                centroid: [sx / cells as f64, sy / cells as f64],
            })
            .collect();
        FloorKeepOut { zone, zones }
    }
}
