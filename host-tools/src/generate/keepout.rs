//! Keep-out cells per floor and their zones (paper: keep-out subspace R_h).
//!
//! A building is keep-out on floor h when `height_m >= z_h`; a no-fly volume when
//! `floor_m <= z_h <= ceiling_m`. Both are grown by `clearance_m`. A cell is keep-out when any
//! point of it could lie within the clearance of the footprint: its centre lies inside the
//! footprint, or within `clearance_m + cell_m * sqrt(2) / 2` of its outline. This errs on the
//! safe side by at most half a cell diagonal.
//!
//! Keep-out cells split into 4-connected zones, numbered 1.. per floor.

use geo::{Distance, Euclidean, Point};

use crate::city::City;
use crate::generate::grid::{components, NONE};

/// The smallest cell index `>= i` not yet set (a disjoint-set forest over the cells with path
/// halving; index `n` is a sentinel that is never set).
struct Unset {
    next: Vec<u32>,
}

impl Unset {
    fn new(n: usize) -> Self {
        Self {
            next: (0..=n as u32).collect(),
        }
    }

    fn find(&mut self, mut i: u32) -> u32 {
        while self.next[i as usize] != i {
            let up = self.next[self.next[i as usize] as usize];
            self.next[i as usize] = up;
            i = up;
        }
        i
    }

    /// Marks cell `i` set: later searches skip it.
    fn set(&mut self, i: u32) {
        self.next[i as usize] = i + 1;
    }
}

/// Heights of the buildings over the grid: per cell, the tallest building whose footprint
/// (grown by the clearance) covers it. Buildings are drawn tallest first and a cell is final
/// once set, so each cell is written once and later, lower buildings skip it without a
/// test: with a clearance larger than the city, every building's reach covers the grid, and
/// testing every cell for each of them was 90 s for 20 000 buildings.
fn heights(city: &City) -> Vec<f64> {
    let g = &city.grid;
    let n = g.nx as usize * g.ny as usize;
    let mut height = vec![0.0f64; n];
    let mut unset = Unset::new(n);
    let mut order: Vec<&crate::city::Building> = city.buildings.iter().collect();
    order.sort_by(|a, b| b.height_m.total_cmp(&a.height_m));
    let win = Window {
        x0: 0,
        y0: 0,
        w: g.nx,
        h: g.ny,
    };
    for b in order {
        cover(city, &b.footprint, &b.holes, win, &mut unset, &mut |i| {
            height[i as usize] = b.height_m;
        });
    }
    height
}

/// How far from its outline a footprint covers cells (the clearance plus half a cell's
/// diagonal), and its bounding box `[x0, y0, x1, y1]`, metres.
fn reach_and_box(city: &City, footprint: &[[f64; 2]]) -> (f64, [f64; 4]) {
    let reach = city.skyroads.clearance_m + city.grid.cell_m * std::f64::consts::FRAC_1_SQRT_2;
    let b = footprint
        .iter()
        .fold([f64::MAX, f64::MAX, f64::MIN, f64::MIN], |b, p| {
            [
                b[0].min(p[0]),
                b[1].min(p[1]),
                b[2].max(p[0]),
                b[3].max(p[1]),
            ]
        });
    (reach, b)
}

/// A rectangle of cells, `w` x `h` from `(x0, y0)`, and its cells' local indices.
#[derive(Clone, Copy)]
struct Window {
    x0: u32,
    y0: u32,
    w: u32,
    h: u32,
}

impl Window {
    fn local(&self, ix: u32, iy: u32) -> u32 {
        (iy - self.y0) * self.w + (ix - self.x0)
    }
}

/// Visits, once each, the cells of `win` not yet set in `unset` that one footprint (less its
/// holes) covers: the centre inside it, or within `clearance_m + cell_m * sqrt(2) / 2` of a
/// ring. Each is set in `unset` and handed to `mark` by its local index.
///
/// Linear in the outline, not in cells times vertices: the inside test is a scanline over the
/// rings' edges (even-odd, which for a valid polygon with holes is "in the outline and not in
/// a hole"), and the clearance test visits, for each edge, only the cells of each row that
/// its capsule of radius `reach` can touch, measuring the exact distance to that edge (the
/// same distance the outline's nearest edge gives). A 100 000-point footprint took 39 s on
/// the example grid with a test of every vertex at every cell of its box.
fn cover(
    city: &City,
    footprint: &[[f64; 2]],
    holes: &[Vec<[f64; 2]>],
    win: Window,
    unset: &mut Unset,
    mark: &mut dyn FnMut(u32),
) {
    let c = city.grid.cell_m;
    let (reach, [x0, y0, x1, y1]) = reach_and_box(city, footprint);
    let clamp = |v: f64, lo: u32, n: u32| {
        (v / c)
            .floor()
            .clamp(f64::from(lo), f64::from(lo + n) - 1.0) as u32
    };
    let cx = |v: f64| clamp(v, win.x0, win.w);
    let cy = |v: f64| clamp(v, win.y0, win.h);
    let (ix0, ix1) = (cx(x0 - reach), cx(x1 + reach));
    let (iy0, iy1) = (cy(y0 - reach), cy(y1 + reach));
    if x1 + reach < f64::from(win.x0) * c
        || y1 + reach < f64::from(win.y0) * c
        || x0 - reach > f64::from(win.x0 + win.w) * c
        || y0 - reach > f64::from(win.y0 + win.h) * c
    {
        return;
    }
    let centre = |i: u32| (f64::from(i) + 0.5) * c;
    // Every unset cell of row `iy` from `from` to `to` (inclusive), in order.
    let each_unset = |iy: u32,
                      from: u32,
                      to: u32,
                      unset: &mut Unset,
                      f: &mut dyn FnMut(u32, u32) -> bool,
                      mark: &mut dyn FnMut(u32)| {
        if from > to {
            return;
        }
        let (lo, hi) = (win.local(from, iy), win.local(to, iy));
        let mut j = unset.find(lo);
        while j <= hi {
            let ix = from + (j - lo);
            if f(ix, iy) {
                unset.set(j);
                mark(j);
            }
            j = unset.find(j + 1);
        }
    };
    let rings = std::iter::once(footprint).chain(holes.iter().map(Vec::as_slice));
    let edges: Vec<([f64; 2], [f64; 2])> = rings
        .flat_map(|r| (0..r.len()).map(move |i| (r[i], r[(i + 1) % r.len()])))
        .filter(|(a, b)| a != b)
        .collect();
    // Inside: crossings of each row's centre line, half-open in y so a vertex counts once.
    let mut crossings: Vec<Vec<f64>> = vec![Vec::new(); (iy1 - iy0 + 1) as usize];
    for &(a, b) in &edges {
        let (lo, hi) = if a[1] <= b[1] { (a, b) } else { (b, a) };
        if lo[1] == hi[1] {
            continue;
        }
        let mut iy = (lo[1] / c - 0.5).ceil().max(f64::from(iy0)) as u32;
        while iy <= iy1 && centre(iy) < hi[1] {
            let y = centre(iy);
            if y >= lo[1] {
                let x = lo[0] + (y - lo[1]) * (hi[0] - lo[0]) / (hi[1] - lo[1]);
                crossings[(iy - iy0) as usize].push(x);
            }
            iy += 1;
        }
    }
    for (row, xs) in crossings.iter_mut().enumerate() {
        let iy = iy0 + row as u32;
        xs.sort_by(f64::total_cmp);
        for pair in xs.chunks_exact(2) {
            // Centres strictly between the two crossings.
            let first = (pair[0] / c - 0.5).floor() + 1.0;
            let last = (pair[1] / c - 0.5).ceil() - 1.0;
            if last < f64::from(ix0) || first > f64::from(ix1) || first > last {
                continue;
            }
            let (from, to) = (
                first.max(f64::from(ix0)) as u32,
                last.min(f64::from(ix1)) as u32,
            );
            each_unset(iy, from, to, unset, &mut |_, _| true, mark);
        }
    }
    // Near an edge: per row, the part of the edge within `reach` of the row's centre line
    // bounds the cells to measure.
    for &(a, b) in &edges {
        let line = geo::Line::new((a[0], a[1]), (b[0], b[1]));
        let (ylo, yhi) = (a[1].min(b[1]) - reach, a[1].max(b[1]) + reach);
        for iy in cy(ylo).max(iy0)..=cy(yhi).min(iy1) {
            let y = centre(iy);
            let (t0, t1) = if a[1] == b[1] {
                if (a[1] - y).abs() > reach {
                    continue;
                }
                (0.0, 1.0)
            } else {
                let ta = (y - reach - a[1]) / (b[1] - a[1]);
                let tb = (y + reach - a[1]) / (b[1] - a[1]);
                (ta.min(tb).max(0.0), ta.max(tb).min(1.0))
            };
            if t0 > t1 {
                continue;
            }
            let (xa, xb) = (a[0] + t0 * (b[0] - a[0]), a[0] + t1 * (b[0] - a[0]));
            let (xlo, xhi) = (xa.min(xb) - reach, xa.max(xb) + reach);
            let near = &mut |ix: u32, iy: u32| {
                Euclidean.distance(&Point::new(centre(ix), centre(iy)), &line) <= reach
            };
            each_unset(iy, cx(xlo).max(ix0), cx(xhi).min(ix1), unset, near, mark);
        }
    }
}

/// Cells covered by one footprint (less its holes), row-major indices, ascending. Works in
/// the footprint's own box (grown by the reach), so a small zone costs its box, not the grid.
fn rasterize(city: &City, footprint: &[[f64; 2]], holes: &[Vec<[f64; 2]>]) -> Vec<u32> {
    let g = &city.grid;
    let c = g.cell_m;
    let (reach, [x0, y0, x1, y1]) = reach_and_box(city, footprint);
    let clamp = |v: f64, n: u32| (v / c).floor().clamp(0.0, f64::from(n) - 1.0) as u32;
    let (ix0, ix1) = (clamp(x0 - reach, g.nx), clamp(x1 + reach, g.nx));
    let (iy0, iy1) = (clamp(y0 - reach, g.ny), clamp(y1 + reach, g.ny));
    let win = Window {
        x0: ix0,
        y0: iy0,
        w: ix1 - ix0 + 1,
        h: iy1 - iy0 + 1,
    };
    let mut unset = Unset::new(win.w as usize * win.h as usize);
    let mut out = Vec::new();
    cover(city, footprint, holes, win, &mut unset, &mut |j| {
        out.push((win.y0 + j / win.w) * g.nx + win.x0 + j % win.w);
    });
    out.sort_unstable();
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
        let height = heights(city);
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::city::{polygon_with_holes, Building};
    use geo::Contains;

    /// The definition, cell by cell: centre inside the footprint (not in a hole), or within
    /// `reach` of any ring.
    fn brute(city: &City, footprint: &[[f64; 2]], holes: &[Vec<[f64; 2]>]) -> Vec<u32> {
        let g = &city.grid;
        let c = g.cell_m;
        let reach = city.skyroads.clearance_m + c * std::f64::consts::FRAC_1_SQRT_2;
        let poly = polygon_with_holes(footprint, holes);
        let mut out = Vec::new();
        for iy in 0..g.ny {
            for ix in 0..g.nx {
                let p = Point::new((f64::from(ix) + 0.5) * c, (f64::from(iy) + 0.5) * c);
                let near = |r: &geo::LineString<f64>| Euclidean.distance(&p, r) <= reach;
                if poly.contains(&p) || near(poly.exterior()) || poly.interiors().iter().any(near) {
                    out.push(iy * g.nx + ix);
                }
            }
        }
        out
    }

    skyroad_shared::seeded_proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(100))]
        /// Tallest first, each cell set once: the same heights as the max over every
        /// building's own raster.
        #[test]
        fn heights_are_the_tallest_covering_building(
            boxes in proptest::collection::vec((5.0f64..90.0, 5.0f64..90.0, 2.0f64..15.0, 1u8..6), 1..25),
            clearance in 0.0f64..60.0,
        ) {
            let mut city = City::parse(crate::city::tests::VALID.as_bytes(), "t").unwrap();
            city.grid.nx = 50;
            city.grid.ny = 50;
            city.grid.cell_m = 2.0;
            city.skyroads.clearance_m = clearance;
            city.buildings = boxes
                .iter()
                .map(|&(x, y, s, h)| Building {
                    footprint: vec![[x, y], [x + s, y], [x + s, y + s * 0.7], [x, y + s]],
                    holes: vec![],
                    height_m: f64::from(h) * 10.0,
                })
                .collect();
            let mut want = vec![0.0f64; 2500];
            for b in &city.buildings {
                for i in brute(&city, &b.footprint, &b.holes) {
                    want[i as usize] = want[i as usize].max(b.height_m);
                }
            }
            proptest::prop_assert_eq!(heights(&city), want);
        }
    }

    skyroad_shared::seeded_proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(300))]
        #[test]
        fn the_scanline_raster_is_the_definition(
            radii in proptest::collection::vec(3.0f64..40.0, 3..24),
            centre in (10.0f64..90.0, 10.0f64..90.0),
            clearance in 0.0f64..12.0,
            cell in proptest::sample::select(vec![1.0, 2.5, 5.0]),
            hole in proptest::bool::ANY,
        ) {
            // A star-shaped footprint (simple by construction), maybe with a square hole.
            let n = radii.len();
            let fp: Vec<[f64; 2]> = radii
                .iter()
                .enumerate()
                .map(|(i, r)| {
                    let t = std::f64::consts::TAU * i as f64 / n as f64;
                    [centre.0 + r * t.cos(), centre.1 + r * t.sin()]
                })
                .collect();
            let rmin = radii.iter().copied().fold(f64::MAX, f64::min) * (std::f64::consts::PI / n as f64).cos();
            let holes = if hole && rmin > 2.0 {
                let h = rmin * 0.5;
                vec![vec![
                    [centre.0 - h, centre.1 - h],
                    [centre.0 + h, centre.1 - h],
                    [centre.0 + h, centre.1 + h],
                    [centre.0 - h, centre.1 + h],
                ]]
            } else {
                vec![]
            };
            let side = (100.0 / cell) as u32;
            let mut city = City::parse(crate::city::tests::VALID.as_bytes(), "t").unwrap();
            city.grid.nx = side;
            city.grid.ny = side;
            city.grid.cell_m = cell;
            city.skyroads.clearance_m = clearance;
            city.buildings = vec![Building { footprint: fp.clone(), holes: holes.clone(), height_m: 30.0 }];
            proptest::prop_assert_eq!(rasterize(&city, &fp, &holes), brute(&city, &fp, &holes));
        }
    }
}
