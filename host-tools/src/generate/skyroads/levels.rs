//! Levels: the streamlines chosen as skyroad edges, added where bands stay wide and merged where they are thin or pinched.

use super::*;

/// Adds levels inside the bands between the current levels wherever both parts stay at least
/// the minimum width: scanning up from each band's lower level in steps of a quarter of the
/// minimum width (in undisturbed flow), the first level that leaves a wide enough band below
/// and above is taken.
/// Which levels [`subdivide`] tries.
#[derive(Clone, Copy, PartialEq, Eq)]
pub(super) enum Candidates {
    /// The zones' own psi_o only.
    Zones,
    /// The zones' and uniform steps.
    All,
}

pub(super) fn subdivide(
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
pub(super) struct Level {
    pub(super) psi: f64,
    /// Keep-out zones whose psi_o this level is (0: a level added for width). A zone's level
    /// is its outline's streamline, so the zone is wrapped by the bands on both sides.
    pub(super) zones: u32,
}

impl Level {
    pub(super) fn zone(self) -> bool {
        self.zones > 0
    }
}

pub(super) fn label_bands(inp: &BandInput<'_>, usable: &[bool], levels: &[Level]) -> Vec<u32> {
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

pub(super) const MAX_ROUNDS: usize = 10_000;

/// Removes levels until every band is at least the minimum width and no two touching cells
/// are more than one band apart.
///
/// Bands are labelled and measured once; after each round only the bands that merged are
/// re-measured, on their own cells (a run of a band that did not merge keeps its cells, and
/// its neighbours' new labels still differ from its own), labels are renumbered through a
/// table, and the pinches found at the start are filtered. The widths are the same numbers
/// [`band_widths`] gives.
pub(super) fn merge(
    inp: &BandInput<'_>,
    grad: &[f64],
    sorted: &SortedCells,
    usable: &[bool],
    levels: &mut Vec<Level>,
    branches: &mut ThinBranches,
) {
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
pub(super) fn levels_to_remove(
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The merge as first written: every round labels and measures the whole floor.
    fn merge_by_full_passes(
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
                let reference = extract_with(&inp, merge_by_full_passes);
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
}
