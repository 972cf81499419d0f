//! A real `graph.bin` (a small generated city) under corruption: every truncation and many
//! single-bit flips are rejected with a typed error, and nothing panics.

use host_tools::city::synthetic::{generate, GenOptions};
use host_tools::generate::build;
use host_tools::generate::laplace::SolveOptions;
use proptest::prelude::*;
use skyroad_shared::graph::encode::encode;
use skyroad_shared::GraphView;

fn small_graph() -> Vec<u8> {
    let mut city = generate(&GenOptions {
        seed: 4,
        nx: 20,
        ny: 16,
        buildings: 2,
    });
    city.floors.count = 2;
    let b = build(&city, [1; 32], &SolveOptions::default()).unwrap();
    encode(&b.data).unwrap()
}

#[test]
fn every_truncation_is_rejected() {
    let bytes = small_graph();
    assert!(GraphView::from_bytes(&bytes).is_ok());
    assert!(bytes.len() > 2000, "{} bytes", bytes.len());
    for n in 0..bytes.len() {
        assert!(
            GraphView::from_bytes(&bytes[..n]).is_err(),
            "prefix of {n} bytes accepted"
        );
    }
}

skyroad_shared::seeded_proptest! {
    // A test's source outside `src/` has no parallel regressions folder: the file is named.
    #![proptest_config(ProptestConfig {
        failure_persistence: Some(Box::new(proptest::test_runner::FileFailurePersistence::Direct(
            concat!(env!("CARGO_MANIFEST_DIR"), "/proptest-regressions/graph_blob.txt"),
        ))),
        ..ProptestConfig::with_cases(2000)
    })]
    #[test]
    fn single_bit_flips_are_rejected(bit in any::<usize>()) {
        let original = small_graph();
        let mut bytes = original.clone();
        let bit = bit % (bytes.len() * 8);
        bytes[bit / 8] ^= 1 << (bit % 8);
        let read = GraphView::from_bytes(&bytes);
        if bit == 64 {
            // Version 7 made 6: the version is outside the CRC, and a format-7 file with
            // narrow runs is a format-6 file, so it reads as the same graph.
            let (flipped, original) = (read.unwrap(), GraphView::from_bytes(&original).unwrap());
            prop_assert_eq!(flipped.header().format_version, 6);
            prop_assert_eq!(
                skyroad_shared::graph::Header { format_version: 7, ..*flipped.header() },
                *original.header()
            );
            prop_assert_eq!(flipped.cell_map_bytes(), original.cell_map_bytes());
        } else {
            prop_assert!(read.is_err(), "flip of bit {} accepted", bit);
        }
    }
}

/// A floor of more segments than a 16-bit local id names (an open floor of 420 x 420 cells,
/// segments one cell long: 70 560) is built, not refused: graph.bin format 7 writes its cell map
/// with wide runs, and every cell reads back as the segment the build put there. The graph
/// holds more segments than a ground station, so the build chose no landmarks for it.
#[test]
fn a_floor_of_more_segments_than_a_u16_names_is_written_wide() {
    use skyroad_shared::graph::{RunWidth, NO_LOCAL, NO_SEGMENT};
    let mut city = generate(&GenOptions {
        seed: 4,
        nx: 420,
        ny: 420,
        buildings: 0,
    });
    city.floors.count = 1;
    city.skyroads.segment_length_m = city.grid.cell_m;
    let b = build(&city, [1; 32], &SolveOptions::default()).unwrap();
    let n = b.data.segments.len();
    assert!(n >= usize::from(NO_LOCAL), "{n} segments");
    assert!(b.data.landmarks.is_none());
    let bytes = encode(&b.data).unwrap();
    let g = GraphView::from_bytes(&bytes).unwrap();
    assert_eq!(g.header().run_width, RunWidth::Wide);
    assert_eq!(g.floor_segments(0), Some(0..n as u32));
    let nx = city.grid.nx;
    for (i, &want) in b.data.cell_map.iter().enumerate() {
        let (ix, iy) = (i as u32 % nx, i as u32 / nx);
        let want = (want != NO_SEGMENT).then_some(want);
        assert_eq!(g.cell_segment(0, ix, iy), want, "cell ({ix}, {iy})");
    }
    // Every segment is named by some cell, the last ones above 65 535 too.
    let mut named = vec![false; n];
    for iy in 0..city.grid.ny {
        for (_, _, s) in g.row_runs(0, iy) {
            if let Some(s) = s {
                named[s as usize] = true;
            }
        }
    }
    assert!(named.iter().all(|&x| x));
}
