//! The A*'s landmarks (graph format 3, section 7), checked from their definition: on the
//! example city every bound is at most the true remaining cost (Dijkstra here, in f64) and
//! drops by at most an edge's cost along every edge (consistent), the stored distances are
//! the build's (`verify`), a tampered one is caught by `inspect`, a format-2 file still reads,
//! and a bad landmark section is a typed error.

use std::path::Path;

use host_tools::city::City;
use host_tools::generate::build;
use host_tools::generate::landmarks::{self, DEFAULT_LANDMARKS};
use host_tools::generate::laplace::SolveOptions;
use skyroad_firmware::astar::metric;
use skyroad_shared::graph::encode::{encode, GraphData};
use skyroad_shared::graph::{GraphError, CRC32};
use skyroad_shared::GraphView;

fn example_data() -> GraphData {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/paper-91.json");
    let city = City::load(&path).unwrap();
    build(&city, [0; 32], &SolveOptions::default())
        .unwrap()
        .data
}

/// Re-seals a blob after an edit: the CRC over bytes 20.. .
fn reseal(bytes: &mut [u8]) {
    let crc = CRC32.checksum(&bytes[20..]);
    bytes[16..20].copy_from_slice(&crc.to_le_bytes());
}

/// Costs from every segment to `t` (backward Dijkstra with the A*'s metric, f64 sums).
fn costs_to(g: &GraphView<'_>, t: u32) -> Vec<f64> {
    let n = g.segment_count() as usize;
    let mut pred = vec![Vec::new(); n];
    for a in 0..n as u32 {
        for b in g.successors(a) {
            pred[b as usize].push(a);
        }
    }
    let mut d = vec![f64::INFINITY; n];
    let mut done = vec![false; n];
    let mut heap = std::collections::BinaryHeap::new();
    d[t as usize] = 0.0;
    heap.push((std::cmp::Reverse(0u64), t));
    while let Some((_, v)) = heap.pop() {
        if std::mem::replace(&mut done[v as usize], true) {
            continue;
        }
        for &u in &pred[v as usize] {
            let c = f64::from(metric(g.center(u).unwrap(), g.center(v).unwrap()));
            if d[v as usize] + c < d[u as usize] {
                d[u as usize] = d[v as usize] + c;
                heap.push((std::cmp::Reverse(d[u as usize].to_bits()), u));
            }
        }
    }
    d
}

#[test]
fn bounds_are_admissible_and_consistent_on_the_example_city() {
    let bytes = encode(&example_data()).unwrap();
    let g = GraphView::from_bytes(&bytes).unwrap();
    let lm = g.landmarks().expect("built with landmarks");
    assert_eq!(lm.count(), DEFAULT_LANDMARKS);
    assert_eq!(landmarks::verify(&g), Ok(Some(DEFAULT_LANDMARKS)));
    let n = g.segment_count();
    let mut tight = 0.0;
    let goals: Vec<u32> = (0..12).map(|i| (i * 7919 + 13) % n).collect();
    for &t in &goals {
        let goal = lm.goal(t);
        let d = costs_to(&g, t);
        for v in 0..n {
            let h = f64::from(lm.bound(v, &goal));
            assert!(
                h <= d[v as usize] + 1e-3,
                "bound {h} from {v} to {t} exceeds the cost {}",
                d[v as usize]
            );
            tight += h / d[v as usize].max(1.0);
            for w in g.successors(v) {
                let c = f64::from(metric(g.center(v).unwrap(), g.center(w).unwrap()));
                let hw = f64::from(lm.bound(w, &goal));
                assert!(
                    h <= c + hw + 1e-3,
                    "not consistent on {v} -> {w}: {h} > {c} + {hw}"
                );
            }
        }
    }
    // And they are worth having: on average most of the remaining cost.
    let mean = tight / (goals.len() as f64 * f64::from(n));
    assert!(mean > 0.7, "mean bound over cost {mean}");
}

#[test]
fn a_tampered_distance_is_caught_and_a_format_2_file_still_reads() {
    let data = example_data();
    let mut bytes = encode(&data).unwrap();
    let g = GraphView::from_bytes(&bytes).unwrap();
    let lm_bytes = g.landmark_bytes();
    // The last row's last distance, one unit more: a valid file (CRC resealed) whose
    // landmarks no longer match its edges.
    let at = bytes.len() - 2;
    bytes[at] = bytes[at].wrapping_add(1);
    reseal(&mut bytes);
    let g = GraphView::from_bytes(&bytes).expect("structurally valid");
    let e = landmarks::verify(&g).unwrap_err();
    assert!(e.contains("landmark"), "{e}");
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("tampered.bin");
    std::fs::write(&path, &bytes).unwrap();
    let err =
        host_tools::cmd::inspect::run(&path, None, false, host_tools::quality::HopCost::Centre)
            .unwrap_err();
    assert!(
        format!("{err:#}").contains("landmark section does not hold the graph's distances"),
        "{err:#}"
    );

    // Without landmarks, format 3 is format 2 byte for byte but the version.
    let bare = GraphData {
        landmarks: None,
        ..data
    };
    let v2 = encode(&bare).unwrap();
    assert_eq!(v2.len() + lm_bytes, encode(&example_data()).unwrap().len());
    let mut v2 = skyroad_shared::graph::encode::as_format(&v2, 2);
    let g = GraphView::from_bytes(&v2).expect("format 2 reads");
    assert_eq!(g.header().format_version, 2);
    assert!(g.landmarks().is_none());
    assert_eq!(landmarks::verify(&g), Ok(None));
    // Format 2's reserved field is not a landmark count there.
    v2[66] = 5;
    reseal(&mut v2);
    assert!(GraphView::from_bytes(&v2).unwrap().landmarks().is_none());
    v2[8..10].copy_from_slice(&1u16.to_le_bytes());
    assert!(matches!(
        GraphView::from_bytes(&v2),
        Err(GraphError::UnsupportedVersion { found: 1, .. })
    ));
}

#[test]
fn a_bad_landmark_section_is_a_typed_error() {
    let data = example_data();
    let bytes = encode(&data).unwrap();
    let k = data.landmarks.as_ref().unwrap().segments.len();
    let s = data.segments.len();
    let section = bytes.len() - (4 + 4 * k + 4 * k * s);
    // `bytes` with `new` written at `at`, resealed, as the reader takes it.
    let read = |at: usize, new: &[u8]| {
        let mut b = bytes.clone();
        b[at..at + new.len()].copy_from_slice(new);
        reseal(&mut b);
        GraphView::from_bytes(&b).err()
    };
    let bad = |landmark, field| Some(GraphError::BadLandmark { landmark, field });
    // A landmark id past the segments.
    assert_eq!(
        read(section + 4, &(s as u32).to_le_bytes()),
        bad(0, "segment")
    );
    // A unit that is not a positive number.
    assert_eq!(read(section, &(-1.0f32).to_le_bytes()), bad(0, "unit"));
    // More landmarks than the format allows.
    assert_eq!(
        read(66, &17u16.to_le_bytes()),
        Some(GraphError::BadHeader { field: "landmarks" })
    );
    // The writer refuses distances that do not match the segments.
    let mut bad = data.clone();
    bad.landmarks.as_mut().unwrap().distances.pop();
    assert_eq!(
        encode(&bad).err(),
        Some(GraphError::BadHeader { field: "landmarks" })
    );
}

/// Expansions of the firmware's A* over `pairs` on the graph `data` with `lm`'s landmarks:
/// the total, the most in one search, and every search's cost.
fn expansions(
    data: &GraphData,
    lm: skyroad_shared::graph::encode::LandmarkData,
    pairs: &[(u32, u32)],
) -> (u64, u32, Vec<f32>) {
    use skyroad_firmware::astar::{SearchScratch, Seg};
    let bytes = encode(&GraphData {
        landmarks: Some(lm),
        ..data.clone()
    })
    .unwrap();
    let g = GraphView::from_bytes(&bytes).unwrap();
    let mut scratch: Box<SearchScratch<16_384>> = Box::new(SearchScratch::new());
    let mut path: heapless::Vec<Seg, 4096> = heapless::Vec::new();
    let (mut total, mut worst, mut costs) = (0u64, 0u32, Vec::new());
    for &(s, t) in pairs {
        let found = scratch
            .search(&g, s, t, |_| true, u32::MAX, &mut path)
            .unwrap();
        total += u64::from(found.expansions);
        worst = worst.max(found.expansions);
        costs.push(found.cost);
    }
    (total, worst, costs)
}

/// The build's greedy choice of landmarks is there to make searches cheaper than the
/// planar rule's landmarks do: on the example city, over queries drawn apart from the
/// pairs the choice scores (another generator), it expands fewer segments in all, and
/// every path costs the same (both are exact).
#[test]
fn the_chosen_landmarks_expand_fewer_segments_than_the_planar_ones() {
    let data = example_data();
    let n = data.segments.len() as u64;
    // A plain LCG (Knuth's MMIX constants), not the build's ChaCha stream.
    let mut x = 0x2545_f491_4f6c_dd1du64;
    let mut next = || {
        x = x
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        ((x >> 33) % n) as u32
    };
    let pairs: Vec<(u32, u32)> = (0..300)
        .map(|_| (next(), next()))
        .filter(|&(s, t)| s != t)
        .collect();
    let greedy = landmarks::compute(&data, DEFAULT_LANDMARKS).unwrap();
    let planar = landmarks::compute_planar(&data, DEFAULT_LANDMARKS).unwrap();
    assert_eq!(greedy.segments.len(), DEFAULT_LANDMARKS);
    let (ours, ours_worst, ours_costs) = expansions(&data, greedy, &pairs);
    let (theirs, theirs_worst, theirs_costs) = expansions(&data, planar, &pairs);
    for (i, (a, b)) in ours_costs.iter().zip(&theirs_costs).enumerate() {
        assert!(
            (a - b).abs() <= 1e-3 * (1.0 + b),
            "query {i} {:?}: {a} against {b}",
            pairs[i]
        );
    }
    println!(
        "expansions over {} queries: greedy {ours} (worst {ours_worst}), planar {theirs} (worst {theirs_worst})",
        pairs.len()
    );
    assert!(
        ours < theirs,
        "greedy landmarks expand {ours}, planar {theirs}"
    );
}
