//! The paper's rules, checked on the example city and on generated ones, from the encoded
//! `graph.bin` (through the no_std `GraphView`) with checks written independently of the
//! builder.

use std::collections::{HashSet, VecDeque};
use std::path::Path;

use host_tools::city::synthetic::{generate, GenOptions};
use host_tools::city::City;
use host_tools::generate::laplace::SolveOptions;
use host_tools::generate::{build, Built};
use skyroad_shared::graph::encode::encode;
use skyroad_shared::{GraphView, SegmentId};

fn example() -> City {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/paper-91.json");
    City::load(&path).expect("example city is valid")
}

fn built(city: &City) -> (Built, Vec<u8>) {
    let b = build(city, [0; 32], &SolveOptions::default()).expect("build succeeds");
    let bytes = encode(&b.data).expect("encodes");
    (b, bytes)
}

/// Every check of this file on one city; the build, for more.
fn check_all(city: &City) -> (Built, Vec<u8>) {
    let (b, bytes) = built(city);
    let g = GraphView::from_bytes(&bytes).expect("valid blob");
    check_built(city, &b, &g);
    (b, bytes)
}

/// Every check of this file on a city's build `b` and its graph `g`.
fn check_built(city: &City, b: &Built, g: &GraphView<'_>) {
    check_laplace(city, b);
    check_edges(city, g);
    check_flow(city, b, g);
    check_touching_skyroads_opposite(g);
    check_min_width(city, g);
    check_no_keepout(b, g);
    check_segments_connected(g);
    check_reachability(g);
}

/// psi satisfies the discrete Laplace equation on free cells, Eq. 2 on the outer ring, and
/// Assumption 1 on every keep-out zone.
fn check_laplace(city: &City, b: &Built) {
    let (nx, ny) = (city.grid.nx as usize, city.grid.ny as usize);
    let c = city.grid.cell_m;
    let (pmin, pmax) = (city.skyroads.psi_min, city.skyroads.psi_max);
    for (h, f) in b.floors.iter().enumerate() {
        let psi = &f.field.psi;
        let scale = pmax - pmin;
        let n2 = f.direction.ccw().vector();
        let s = |ix: usize, iy: usize| {
            (ix as f64 + 0.5) * c * f64::from(n2[0]) + (iy as f64 + 0.5) * c * f64::from(n2[1])
        };
        let corners = [s(0, 0), s(nx - 1, 0), s(0, ny - 1), s(nx - 1, ny - 1)];
        let smin = corners.iter().copied().fold(f64::INFINITY, f64::min);
        let smax = corners.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let linear = |ix, iy| pmin + (s(ix, iy) - smin) / (smax - smin) * scale;
        for iy in 0..ny {
            for ix in 0..nx {
                let i = iy * nx + ix;
                let zone = f.keepout.zone[i];
                let ring = ix == 0 || iy == 0 || ix + 1 == nx || iy + 1 == ny;
                if zone != 0 {
                    let z = &f.keepout.zones[zone as usize - 1];
                    // Assumption 1: the straight line along n1 through the centroid.
                    let cx = z.centroid[0] * f64::from(n2[0]) + z.centroid[1] * f64::from(n2[1]);
                    let want = pmin + ((cx - smin) / (smax - smin)).clamp(0.0, 1.0) * scale;
                    // On the zone-value lattice: the nearest row of `m` minimum widths of
                    // undisturbed flow, so never more than m / 2 minimum widths away.
                    let m = city.skyroads.zone_lattice();
                    let step = m * city.skyroads.min_width_m / (smax - smin) * scale;
                    let wall =
                        host_tools::generate::stream::walls_touched(city, f.direction, &f.keepout)
                            [zone as usize - 1];
                    if let host_tools::generate::stream::Wall::Min
                    | host_tools::generate::stream::Wall::Max = wall
                    {
                        // A zone on the psi_min or psi_max side takes that side's value.
                        let v = if wall == host_tools::generate::stream::Wall::Min {
                            pmin
                        } else {
                            pmax
                        };
                        assert!(
                            (psi[i] - v).abs() < 1e-12,
                            "floor {h} zone {zone} on a wall"
                        );
                        continue;
                    }
                    if m == 0.0 {
                        assert!(
                            (psi[i] - want).abs() < 1e-12,
                            "floor {h} zone {zone} cell {i}"
                        );
                    } else {
                        let row = (psi[i] - pmin) / step;
                        assert!(
                            (row - row.round()).abs() < 1e-6 || psi[i] == pmax,
                            "floor {h} zone {zone}: {} is not on the lattice",
                            psi[i]
                        );
                        assert!(
                            (psi[i] - want).abs() <= 0.5 * step * (1.0 + 1e-9),
                            "floor {h} zone {zone}: moved {} for a step of {step}",
                            (psi[i] - want).abs()
                        );
                    }
                    let moved_m = (psi[i] - want).abs() / scale * (smax - smin);
                    assert!(
                        moved_m <= city.skyroads.min_width_m + 1e-9,
                        "floor {h} zone {zone}"
                    );
                } else if ring {
                    assert!(
                        (psi[i] - linear(ix, iy)).abs() < 1e-12,
                        "floor {h} ring cell ({ix}, {iy})"
                    );
                } else {
                    let r = 4.0 * psi[i] - psi[i - 1] - psi[i + 1] - psi[i - nx] - psi[i + nx];
                    assert!(
                        r.abs() < 1e-7 * scale,
                        "floor {h} cell ({ix}, {iy}): residual {r}"
                    );
                }
            }
        }
        assert!(
            f.field.report.rel_residual <= 1e-8,
            "floor {h}: {:?}",
            f.field.report
        );
    }
}

/// Motion along a skyroad follows the flow: across the faces shared by the two ends of an
/// along-skyroad edge, the net flow (from psi: u = dpsi/dy, v = -dpsi/dx, reversed on skyroads
/// running against n1) goes from the first to the second.
fn check_flow(city: &City, b: &Built, g: &GraphView<'_>) {
    let (nx, ny) = (city.grid.nx as i64, city.grid.ny as i64);
    for (h, f) in b.floors.iter().enumerate() {
        let psi =
            |x: i64, y: i64| f.field.psi[(y.clamp(0, ny - 1) * nx + x.clamp(0, nx - 1)) as usize];
        // psi at the corner (x - 1/2, y - 1/2).
        let corner =
            |x: i64, y: i64| 0.25 * (psi(x, y) + psi(x - 1, y) + psi(x, y - 1) + psi(x - 1, y - 1));
        let seg = |x: i64, y: i64| g.cell_segment(h as u16, x as u32, y as u32);
        let mut flux = std::collections::HashMap::<(u32, u32), f64>::new();
        for y in 0..ny {
            for x in 0..nx {
                let Some(a) = seg(x, y) else { continue };
                // East face: flow in +x is psi(top) - psi(bottom); north face: -(right - left).
                for (bx, by, q) in [
                    (x + 1, y, corner(x + 1, y + 1) - corner(x + 1, y)),
                    (x, y + 1, -(corner(x + 1, y + 1) - corner(x, y + 1))),
                ] {
                    if bx >= nx || by >= ny {
                        continue;
                    }
                    let Some(bseg) = seg(bx, by) else { continue };
                    if bseg != a {
                        *flux.entry((a, bseg)).or_default() += q;
                        *flux.entry((bseg, a)).or_default() -= q;
                    }
                }
            }
        }
        let scale = (city.skyroads.psi_max - city.skyroads.psi_min) / (nx.max(ny) as f64);
        for (&(a, bseg), &q) in &flux {
            let sa = g.segment(a).unwrap();
            if sa.skyroad != g.segment(bseg).unwrap().skyroad || !g.successors(a).any(|s| s == bseg)
            {
                continue;
            }
            let forward = if sa.direction == f.direction { q } else { -q };
            assert!(
                forward > -0.05 * scale,
                "floor {} edge {a}->{bseg} runs against the flow ({forward:.3e})",
                h + 1
            );
        }
    }
}

/// The cells of every segment, from one pass over the cell map.
fn cells_by_segment(g: &GraphView<'_>) -> Vec<Vec<(u32, u32)>> {
    let h = g.header();
    let mut out = vec![Vec::new(); g.segment_count() as usize];
    for f in 0..h.floors {
        for iy in 0..h.ny {
            for ix in 0..h.nx {
                if let Some(s) = g.cell_segment(f, ix, iy) {
                    assert_eq!(
                        g.segment(s).unwrap().floor,
                        f,
                        "cell ({ix}, {iy}) of floor {f}"
                    );
                    out[s as usize].push((ix, iy));
                }
            }
        }
    }
    out
}

fn touches(a: &[(u32, u32)], b: &[(u32, u32)]) -> bool {
    let set: HashSet<_> = b.iter().copied().collect();
    a.iter().any(|&(x, y)| {
        [
            (x + 1, y),
            (x.wrapping_sub(1), y),
            (x, y + 1),
            (x, y.wrapping_sub(1)),
        ]
        .iter()
        .any(|c| set.contains(c))
    })
}

/// How far the hop `a -> b` carries a UAS against `a`'s direction, metres (centre to centre).
fn backward(g: &GraphView<'_>, a: u32, b: u32) -> f64 {
    let (p, q) = (g.center(a).unwrap(), g.center(b).unwrap());
    let d = g.segment(a).unwrap().direction.vector();
    -(f64::from(q[0] - p[0]) * f64::from(d[0]) + f64::from(q[1] - p[1]) * f64::from(d[1]))
}

/// Rules 1, 3, 4 and the passing zones.
fn check_edges(city: &City, g: &GraphView<'_>) {
    let n = g.segment_count();
    let mut edge_set = HashSet::new();
    for a in 0..n {
        for b in g.successors(a) {
            edge_set.insert((a, b));
        }
    }
    // Adjacent floors are orthogonal (rule 4).
    for f in 1..g.floor_count() {
        let (lo, hi) = (g.floor(f - 1).unwrap(), g.floor(f).unwrap());
        assert!(
            !lo.direction.is_parallel(hi.direction),
            "floors {f} and {}",
            f + 1
        );
        assert!((hi.altitude_m - lo.altitude_m - city.floors.spacing_m as f32).abs() < 1e-3);
    }
    let cells = cells_by_segment(g);
    let (mut hops, mut backward_hops) = (0usize, 0usize);
    for &(a, b) in &edge_set {
        let (sa, sb) = (g.segment(a).unwrap(), g.segment(b).unwrap());
        assert_ne!(a, b, "self loop at {a}");
        if sa.floor == sb.floor {
            // Rule 3: never between skyroads of one floor; rule 1: one way.
            assert_eq!(sa.skyroad, sb.skyroad, "lateral edge {a}->{b}");
            assert!(
                !edge_set.contains(&(b, a)),
                "two-way edge inside skyroad {a}<->{b}"
            );
            assert!(
                touches(&cells[a as usize], &cells[b as usize]),
                "edge {a}->{b} between segments that do not touch"
            );
        } else {
            assert_eq!(
                sa.floor.abs_diff(sb.floor),
                1,
                "edge {a}->{b} skips a floor"
            );
            // A hop is a climb or a descent: it carries a UAS at most half a segment against
            // the direction of the segment it leaves, except the few the builder keeps as the
            // only way out of (or into) a segment (counted below).
            if backward(g, a, b) > 0.5 * city.skyroads.segment_length_m + 0.01 {
                backward_hops += 1;
            }
            hops += 1;
            let sa_cells: HashSet<_> = cells[a as usize].iter().copied().collect();
            assert!(
                cells[b as usize].iter().any(|c| sa_cells.contains(c)),
                "vertical edge {a}->{b} without overlap"
            );
        }
    }
    assert!(
        backward_hops as f64 <= 0.05 * hops as f64,
        "{backward_hops} of {hops} hops carry a UAS more than half a segment backwards"
    );
    // Every overlap of adjacent floors is a passing zone, each way the rule above allows.
    let h = g.header();
    let half = 0.5 * city.skyroads.segment_length_m;
    for f in 1..h.floors {
        for iy in 0..h.ny {
            for ix in 0..h.nx {
                if let (Some(a), Some(b)) =
                    (g.cell_segment(f - 1, ix, iy), g.cell_segment(f, ix, iy))
                {
                    for (a, b) in [(a, b), (b, a)] {
                        let back = backward(g, a, b);
                        assert!(
                            back > half - 0.01 || edge_set.contains(&(a, b)),
                            "overlap {a}->{b}, {back} m backwards, is no passing zone"
                        );
                    }
                }
            }
        }
    }
    // No cycle inside a skyroad (rule 1): follow same-skyroad edges from each segment.
    for s in 0..n {
        let road = g.segment(s).unwrap().skyroad;
        let mut seen = HashSet::new();
        let mut q = VecDeque::from([s]);
        while let Some(x) = q.pop_front() {
            for y in g.successors(x) {
                if g.segment(y).unwrap().skyroad == road {
                    assert_ne!(y, s, "cycle through segment {s} inside skyroad {road}");
                    if seen.insert(y) {
                        q.push_back(y);
                    }
                }
            }
        }
    }
}

/// Rule 2: skyroads that touch on a floor run opposite ways.
fn check_touching_skyroads_opposite(g: &GraphView<'_>) {
    let h = g.header();
    for f in 0..h.floors {
        let n1 = g.floor(f).unwrap().direction;
        for iy in 0..h.ny {
            for ix in 0..h.nx {
                let Some(a) = g.cell_segment(f, ix, iy) else {
                    continue;
                };
                let sa = g.segment(a).unwrap();
                assert!(
                    sa.direction.is_parallel(n1),
                    "segment {a} is not along its floor"
                );
                for (jx, jy) in [(ix + 1, iy), (ix, iy + 1)] {
                    let Some(b) = g.cell_segment(f, jx, jy) else {
                        continue;
                    };
                    let sb = g.segment(b).unwrap();
                    if sa.skyroad != sb.skyroad {
                        assert_eq!(
                            sa.direction.opposite(),
                            sb.direction,
                            "skyroads {} and {} touch at ({ix}, {iy}) but run the same way",
                            sa.skyroad,
                            sb.skyroad
                        );
                    } else {
                        assert_eq!(sa.direction, sb.direction);
                    }
                }
            }
        }
    }
}

/// Every skyroad cell has a run of its own skyroad of at least min_width along both axes
/// (runs that leave through the floor's open inflow/outflow sides are not bounded).
fn check_min_width(city: &City, g: &GraphView<'_>) {
    let h = g.header();
    let need = city.skyroads.min_width_m;
    assert!(
        f64::from(h.min_width_m) >= need - 1e-6,
        "header min width {}",
        h.min_width_m
    );
    let (nx, ny) = (h.nx as usize, h.ny as usize);
    for f in 0..h.floors {
        let along_x = g
            .floor(f)
            .unwrap()
            .direction
            .is_parallel(skyroad_shared::Direction::PlusX);
        // Each cell's skyroad, from the cell map's rows.
        let mut road = vec![None; nx * ny];
        for iy in 0..ny {
            for (a, b, s) in g.row_runs(f, iy as u32) {
                let r = s.map(|s| g.segment(s).unwrap().skyroad);
                road[iy * nx + a as usize..iy * nx + b as usize].fill(r);
            }
        }
        // A cell's chord along an axis is the run of cells of its skyroad through it: every
        // run of one skyroad along each row and column is at least the minimum width, or
        // leaves the grid through an open side (the flow's inflow and outflow).
        for (lines, len, at, open, what) in [
            (
                ny,
                nx,
                &(|l: usize, k: usize| l * nx + k) as &dyn Fn(usize, usize) -> usize,
                along_x,
                "(1, 0)",
            ),
            (nx, ny, &|l: usize, k: usize| k * nx + l, !along_x, "(0, 1)"),
        ] {
            for l in 0..lines {
                let mut k = 0;
                while k < len {
                    let r = road[at(l, k)];
                    let mut e = k + 1;
                    while e < len && road[at(l, e)] == r {
                        e += 1;
                    }
                    if let Some(r) = r {
                        let escaped = open && (k == 0 || e == len);
                        let width = (e - k) as f64 * city.grid.cell_m;
                        assert!(
                            escaped || width >= need - 1e-9,
                            "floor {} line {l} cells {k}..{e} skyroad {r}: {width} m along {what}",
                            f + 1
                        );
                    }
                    k = e;
                }
            }
        }
    }
}

fn check_no_keepout(b: &Built, g: &GraphView<'_>) {
    let h = g.header();
    let mut covered = 0usize;
    let mut keep_in = 0usize;
    for (f, fl) in b.floors.iter().enumerate() {
        for iy in 0..h.ny {
            for ix in 0..h.nx {
                let i = (iy * h.nx + ix) as usize;
                let seg = g.cell_segment(f as u16, ix, iy);
                if fl.keepout.zone[i] != 0 {
                    assert_eq!(
                        seg,
                        None,
                        "keep-out cell ({ix}, {iy}) of floor {} in a segment",
                        f + 1
                    );
                } else {
                    keep_in += 1;
                    covered += usize::from(seg.is_some());
                }
            }
        }
    }
    // Skyroads cover the keep-in airspace but for gaps narrower than the minimum width.
    assert!(
        covered as f64 >= 0.9 * keep_in as f64,
        "coverage {covered} / {keep_in}"
    );
}

fn check_segments_connected(g: &GraphView<'_>) {
    for (s, cells) in cells_by_segment(g).into_iter().enumerate() {
        let s = s as SegmentId;
        assert!(!cells.is_empty(), "segment {s} has no cells");
        assert_eq!(cells.len() as u32, g.segment(s).unwrap().cells);
        let set: HashSet<_> = cells.iter().copied().collect();
        let mut seen = HashSet::from([cells[0]]);
        let mut q = VecDeque::from([cells[0]]);
        while let Some((x, y)) = q.pop_front() {
            for c in [
                (x + 1, y),
                (x.wrapping_sub(1), y),
                (x, y + 1),
                (x, y.wrapping_sub(1)),
            ] {
                if set.contains(&c) && seen.insert(c) {
                    q.push_back(c);
                }
            }
        }
        assert_eq!(seen.len(), cells.len(), "segment {s} is not connected");
    }
}

/// Components recomputed by forward and backward search, independent of the builder.
fn check_reachability(g: &GraphView<'_>) {
    let n = g.segment_count() as usize;
    let mut rev = vec![Vec::new(); n];
    for a in 0..n as u32 {
        for b in g.successors(a) {
            rev[b as usize].push(a);
        }
    }
    let reach = |start: u32, fwd: bool| {
        let mut seen = vec![false; n];
        seen[start as usize] = true;
        let mut q = VecDeque::from([start]);
        while let Some(x) = q.pop_front() {
            let next: Vec<u32> = if fwd {
                g.successors(x).collect()
            } else {
                rev[x as usize].clone()
            };
            for y in next {
                if !seen[y as usize] {
                    seen[y as usize] = true;
                    q.push_back(y);
                }
            }
        }
        seen
    };
    // Component 0 is the largest; its members are exactly those both reaching and reached
    // from any one member.
    let root = (0..n as u32)
        .find(|&s| g.component(s) == Some(0))
        .expect("a component 0");
    let (f, b) = (reach(root, true), reach(root, false));
    for s in 0..n {
        let in_scc = f[s] && b[s];
        assert_eq!(in_scc, g.component(s as u32) == Some(0), "segment {s}");
    }
    let strongly = g.header().components == 1;
    assert_eq!(strongly, f.iter().all(|&x| x) && b.iter().all(|&x| x));
}

/// Segments are cut along the flow at about `segment_length_m`: the median extent of a
/// segment along its direction of travel is within 40% of it.
fn check_segment_lengths(city: &City, g: &GraphView<'_>) {
    let cells = cells_by_segment(g);
    let mut extents: Vec<f64> = (0..g.segment_count())
        .map(|s| {
            let axis_x = g
                .segment(s)
                .unwrap()
                .direction
                .is_parallel(skyroad_shared::Direction::PlusX);
            let coords: Vec<u32> = cells[s as usize]
                .iter()
                .map(|&(x, y)| if axis_x { x } else { y })
                .collect();
            let (lo, hi) = (coords.iter().min().unwrap(), coords.iter().max().unwrap());
            f64::from(hi - lo + 1) * city.grid.cell_m
        })
        .collect();
    extents.sort_by(f64::total_cmp);
    let median = extents[extents.len() / 2];
    let want = city.skyroads.segment_length_m;
    assert!(
        (0.6 * want..=1.4 * want).contains(&median),
        "median segment extent {median} m for {want} m"
    );
}

#[test]
fn example_city_obeys_every_rule() {
    let city = example();
    check_all(&city);
    let (b, bytes) = built(&city);
    assert!(b.summary.strongly_connected, "{:?}", b.summary);
    assert!(b.summary.skyroads >= 8 * 3, "{:?}", b.summary);
    check_segment_lengths(&city, &GraphView::from_bytes(&bytes).unwrap());
}

/// Short segments leave a few ends of skyroads with no way out (or in) on any floor: a skyroad
/// running into a building whose cells the floors above and below do not cover. They are
/// merged into their neighbours, so the graph is strongly connected at every length, every
/// rule holds and the cells stay covered (the same coverage as unmerged).
#[test]
fn short_segments_keep_the_graph_strongly_connected() {
    let mut merged = 0;
    for length_m in [7.5, 10.0, 12.5] {
        let mut city = example();
        city.skyroads.segment_length_m = length_m;
        city.validate().expect("valid");
        check_all(&city);
        let (b, bytes) = built(&city);
        let s = &b.summary;
        assert!(s.strongly_connected, "{length_m} m: {s:?}");
        assert_eq!(
            GraphView::from_bytes(&bytes).unwrap().header().components,
            1
        );
        check_segment_lengths(&city, &GraphView::from_bytes(&bytes).unwrap());
        merged += s.merged_stranded;
    }
    // The pass did something on this city (each of these lengths strands one to three ends
    // without it), so the assertions above test it.
    assert!(merged > 0);
}

/// Lower Manhattan from GeoJSON (the bundled copy), at 5 m to keep the tests quick.
fn lower_manhattan() -> City {
    let data =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("data/nyc-lower-manhattan/buildings.geojson");
    let text = std::fs::read_to_string(&data).unwrap();
    let opts = host_tools::city::geojson::ImportOptions {
        name: Some("lower-manhattan".into()),
        ..host_tools::city::geojson::ImportOptions::with_cell(5.0)
    };
    host_tools::city::geojson::import(&text, "buildings.geojson", None, &opts)
        .unwrap()
        .0
}

/// The real-data case.
#[test]
fn lower_manhattan_obeys_every_rule() {
    let city = lower_manhattan();
    let (b, bytes) = check_all(&city);
    assert!(b.summary.segments > 2000, "{:?}", b.summary);
    check_segment_lengths(&city, &GraphView::from_bytes(&bytes).unwrap());
}

/// Lanes (`skyroads.lane_width_m`) keep every rule and bound what one UAS reserves: on the
/// example city and on Lower Manhattan, whose upper floors are one wide band each.
#[test]
fn lanes_obey_every_rule_and_bound_the_largest_segment() {
    for (mut city, lane_m) in [(example(), 25.0), (lower_manhattan(), 50.0)] {
        let (plain, _) = built(&city);
        city.skyroads.lane_width_m = Some(lane_m);
        city.validate().expect("valid with lanes");
        check_all(&city);
        let (laned, bytes) = built(&city);
        let (p, l) = (&plain.summary, &laned.summary);
        assert!(l.laned_skyroads > 0 && l.max_lanes >= 2, "{l:?}");
        assert!(l.segments > p.segments, "{} -> {}", p.segments, l.segments);
        // The same skyroads, cut finer.
        assert_eq!(l.skyroads_per_floor, p.skyroads_per_floor);
        // A lane part is under two lane widths wide on average and about a segment long;
        // small parts merged into it add at most half a minimal segment.
        let sk = &city.skyroads;
        let bound =
            2.0 * lane_m * 1.5 * sk.segment_length_m + 0.5 * sk.segment_length_m * sk.min_width_m;
        assert!(
            l.largest_segment_m2 <= bound && l.largest_segment_m2 < p.largest_segment_m2,
            "largest segment {} m2 with lanes (bound {bound}), {} m2 without",
            l.largest_segment_m2,
            p.largest_segment_m2
        );
        check_segment_lengths(&city, &GraphView::from_bytes(&bytes).unwrap());
    }
}

/// A district: the 5 m-cell, 5 x 5 km generated city of the build benchmark
/// (`gen-city --seed 1 --nx 1024 --ny 1024 --buildings 299`, docs/performance.md): 418 516
/// segments, a floor of more than 65 535 (so its graph.bin has wide cell-map runs), no
/// landmarks (more segments than a ground station holds). Every check of this file, on every
/// cell and edge, none sampled: 13 s after the build's 9 s (release), the minimum width
/// measured by runs along each row and column, linear in the cells.
#[test]
fn a_district_obeys_every_rule() {
    let city = generate(&GenOptions {
        seed: 1,
        nx: 1024,
        ny: 1024,
        buildings: 299,
    });
    let (b, bytes) = built(&city);
    let g = GraphView::from_bytes(&bytes).unwrap();
    assert!(g.segment_count() > 400_000, "{}", g.segment_count());
    assert_eq!(g.header().run_width, skyroad_shared::graph::RunWidth::Wide);
    assert!(g.landmarks().is_none());
    check_built(&city, &b, &g);
    check_segment_lengths(&city, &g);
}

#[test]
fn generated_cities_obey_every_rule() {
    for seed in [2, 3, 11] {
        let city = generate(&GenOptions {
            seed,
            nx: 64,
            ny: 80,
            buildings: 18,
        });
        check_all(&city);
    }
}

#[test]
fn zones_touching_the_edge_and_no_fly_volumes() {
    let mut city = generate(&GenOptions {
        seed: 5,
        nx: 60,
        ny: 60,
        buildings: 10,
    });
    // A building across the south-west corner and a no-fly box on floors 2-3 at the east edge.
    city.buildings.push(host_tools::city::Building {
        holes: Vec::new(),
        footprint: vec![[-10.0, -10.0], [40.0, -10.0], [40.0, 30.0], [-10.0, 30.0]],
        height_m: 60.0,
    });
    city.no_fly.push(host_tools::city::NoFly {
        footprint: vec![
            [250.0, 100.0],
            [320.0, 100.0],
            [320.0, 180.0],
            [250.0, 180.0],
        ],
        floor_m: 20.0,
        ceiling_m: 40.0,
    });
    city.validate().unwrap();
    check_all(&city);
    let (b, _) = built(&city);
    // The no-fly box is keep-out on floors 2 and 3 (25 m, 37.5 m) only.
    let cell = |f: usize| b.floors[f].keepout.zone[(140 / 5) * 60 + 285 / 5];
    assert_eq!(cell(0), 0);
    assert_ne!(cell(1), 0);
    assert_ne!(cell(2), 0);
    assert_eq!(cell(3), 0);
}

#[test]
fn an_empty_city_is_uniform_flow_with_equal_bands() {
    let mut city = generate(&GenOptions {
        seed: 1,
        nx: 40,
        ny: 30,
        buildings: 0,
    });
    city.floors.count = 2;
    let (b, bytes) = built(&city);
    for f in &b.floors {
        assert_eq!(
            f.field.report.iterations, 0,
            "uniform flow is the initial guess and exact"
        );
    }
    let g = GraphView::from_bytes(&bytes).unwrap();
    check_edges(&city, &g);
    check_min_width(&city, &g);
    // Floor 1 runs along x over 150 m of y: bands of at least 10 m, many of them.
    assert!(
        b.floors[0].skyroads.pieces.len() >= 10,
        "{}",
        b.floors[0].skyroads.pieces.len()
    );
}

#[test]
fn builds_are_deterministic() {
    let city = generate(&GenOptions {
        seed: 9,
        nx: 50,
        ny: 50,
        buildings: 8,
    });
    let (_, a) = built(&city);
    let (_, b) = built(&city);
    assert_eq!(a, b);
}

#[test]
fn keeping_only_the_graph_changes_no_byte() {
    let city = example();
    let (all, a) = built(&city);
    let lean = host_tools::generate::build_with(
        &city,
        [0; 32],
        &SolveOptions::default(),
        host_tools::generate::Keep::Graph,
    )
    .unwrap();
    assert_eq!(encode(&lean.data).unwrap(), a);
    assert_eq!(lean.summary.segments, all.summary.segments);
    for f in &lean.floors {
        assert!(f.field.psi.is_empty() && f.keepout.zone.is_empty() && f.skyroads.band.is_empty());
        assert!(!f.segments.seg.is_empty() && !f.skyroads.pieces.is_empty());
    }
}
