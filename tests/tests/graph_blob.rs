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
        let mut bytes = small_graph();
        let bit = bit % (bytes.len() * 8);
        bytes[bit / 8] ^= 1 << (bit % 8);
        prop_assert!(GraphView::from_bytes(&bytes).is_err(), "flip of bit {} accepted", bit);
    }
}
