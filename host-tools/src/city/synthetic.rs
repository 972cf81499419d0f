//! Synthetic cities like the paper's: a grid of 5 m cells, 8 floors 12.5 m apart, and
//! buildings of varied footprints (rectangles, rotated blocks, L shapes, hexagons, triangles)
//! and heights, some taller than the top floor. Deterministic for a seed.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::city::{polygon, Building, City, Floors, Grid, SkyroadParams, CITY_FORMAT};
use geo::Validation;

/// Parameters of a generated city.
#[derive(Clone, Debug)]
pub struct GenOptions {
    /// RNG seed.
    pub seed: u64,
    /// Cells along x.
    pub nx: u32,
    /// Cells along y.
    pub ny: u32,
    /// Number of buildings.
    pub buildings: usize,
}

impl Default for GenOptions {
    fn default() -> Self {
        Self {
            seed: 1,
            nx: 91,
            ny: 91,
            buildings: 30,
        }
    }
}

fn shape(rng: &mut ChaCha8Rng, cx: f64, cy: f64, size: f64) -> Vec<[f64; 2]> {
    let (a, b) = (
        size * rng.random_range(0.5..1.0),
        size * rng.random_range(0.5..1.0),
    );
    match rng.random_range(0..5) {
        0 => vec![
            [cx - a / 2.0, cy - b / 2.0],
            [cx + a / 2.0, cy - b / 2.0],
            [cx + a / 2.0, cy + b / 2.0],
            [cx - a / 2.0, cy + b / 2.0],
        ],
        1 => {
            // Rotated block.
            let t: f64 = rng.random_range(0.0..std::f64::consts::FRAC_PI_2);
            let (s, c) = t.sin_cos();
            [[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]]
                .iter()
                .map(|p| {
                    let (x, y) = (p[0] * a / 2.0, p[1] * b / 2.0);
                    [cx + c * x - s * y, cy + s * x + c * y]
                })
                .collect()
        }
        2 => {
            // L shape.
            let (x0, y0) = (cx - a / 2.0, cy - b / 2.0);
            let (t1, t2) = (a * 0.45, b * 0.45);
            vec![
                [x0, y0],
                [x0 + a, y0],
                [x0 + a, y0 + t2],
                [x0 + t1, y0 + t2],
                [x0 + t1, y0 + b],
                [x0, y0 + b],
            ]
        }
        3 => (0..6)
            .map(|k| {
                let t = std::f64::consts::PI / 3.0 * f64::from(k);
                [cx + a / 2.0 * t.cos(), cy + a / 2.0 * t.sin()]
            })
            .collect(),
        _ => vec![
            [cx - a / 2.0, cy - b / 2.0],
            [cx + a / 2.0, cy - b / 2.0],
            [cx, cy + b / 2.0],
        ],
    }
}

/// An upper bound on the buildings the generator can place on the grid: every footprint
/// keeps a disc of radius at least 10 m + 11 m (half the 22 m street) to itself, so no more
/// such discs fit than the domain's area (grown by their radius) allows at the densest
/// packing of discs in the plane (pi / sqrt(12)).
pub fn room_for(nx: u32, ny: u32) -> usize {
    let cell_m = 5.0;
    let r = 21.0;
    let (w, h) = (f64::from(nx) * cell_m, f64::from(ny) * cell_m);
    let density = std::f64::consts::PI / 12f64.sqrt();
    ((w + 2.0 * r) * (h + 2.0 * r) * density / (std::f64::consts::PI * r * r)).floor() as usize
}

/// Placement attempts in a row that may fail before the generator stops looking for room.
const MAX_FAILURES_IN_A_ROW: usize = 20_000;

/// A city with the paper's floors and skyroad settings.
pub fn generate(opts: &GenOptions) -> City {
    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);
    let cell_m = 5.0;
    let (w, h) = (f64::from(opts.nx) * cell_m, f64::from(opts.ny) * cell_m);
    let floors = Floors::PAPER;
    let top = floors.first_altitude_m + 7.0 * floors.spacing_m;
    // Footprints 20-45 m across, at least 22 m apart (circumscribed circles) and 15 m from
    // the domain edge, so streets stay open as in the paper's city.
    let mut placed: Vec<([f64; 2], f64)> = Vec::new();
    let mut buildings = Vec::new();
    let mut attempts = 0usize;
    let mut failures = 0;
    while buildings.len() < opts.buildings
        && attempts < opts.buildings.saturating_mul(200)
        && failures < MAX_FAILURES_IN_A_ROW
    {
        attempts += 1;
        failures += 1;
        let size = rng.random_range(20.0..45.0);
        let margin = 15.0 + size * 0.75;
        if w <= 2.0 * margin || h <= 2.0 * margin {
            break;
        }
        let (cx, cy) = (
            rng.random_range(margin..w - margin),
            rng.random_range(margin..h - margin),
        );
        let fp = shape(&mut rng, cx, cy, size);
        if !polygon(&fp).is_valid() {
            continue;
        }
        let radius = fp
            .iter()
            .map(|p| ((p[0] - cx).powi(2) + (p[1] - cy).powi(2)).sqrt())
            .fold(0.0, f64::max);
        let crowded = placed
            .iter()
            .any(|&(c, r)| ((c[0] - cx).powi(2) + (c[1] - cy).powi(2)).sqrt() < r + radius + 22.0);
        if crowded {
            continue;
        }
        placed.push(([cx, cy], radius));
        failures = 0;
        // Heights: mostly 15-90 m, one in five above the top floor.
        let height_m = if rng.random_bool(0.2) {
            rng.random_range(top + 5.0..top + 80.0)
        } else {
            rng.random_range(15.0..90.0)
        };
        let height_m = (height_m * 2.0_f64).round() / 2.0;
        let fp: Vec<[f64; 2]> = fp
            .iter()
            .map(|p| [(p[0] * 10.0).round() / 10.0, (p[1] * 10.0).round() / 10.0])
            .collect();
        buildings.push(Building {
            holes: Vec::new(),
            footprint: fp,
            height_m,
        });
    }
    City {
        format: CITY_FORMAT,
        name: Some(format!("generated-{}", opts.seed)),
        grid: Grid {
            nx: opts.nx,
            ny: opts.ny,
            cell_m,
            rotation_deg: None,
        },
        floors,
        skyroads: SkyroadParams::PAPER,
        buildings,
        no_fly: Vec::new(),
        geo: None,
    }
}
