//! `bench policy` on the example city: both policies on the same Poisson demand; reservations
//! in time keep every two flights of a segment the headway apart (the run replays its
//! windows and fails otherwise), serve at least as many, and hold far fewer segment-seconds.

use std::path::Path;

use host_tools::city::City;
use host_tools::generate::build;
use host_tools::generate::laplace::SolveOptions;
use host_tools::policy::{poisson_requests, time_windows, whole_path};
use skyroad_shared::graph::encode::encode;
use skyroad_shared::GraphView;

#[test]
fn time_windows_serve_as_many_holding_a_fraction_of_the_airspace() {
    let city = City::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/paper-91.json"))
        .unwrap();
    let bytes = encode(
        &build(&city, [0; 32], &SolveOptions::default())
            .unwrap()
            .data,
    )
    .unwrap();
    let g = GraphView::from_bytes(&bytes).unwrap();
    let reqs = poisson_requests(&g, 4000.0, 0.2, 5).unwrap();
    assert!(reqs.windows(2).all(|w| w[0].t_request <= w[1].t_request));
    let steps = 720;
    let whole = whole_path(g, &reqs, steps).unwrap();
    for headway in [0, 1, 3] {
        let timed = time_windows(&g, &reqs, steps, headway).unwrap();
        assert_eq!(timed.requests, reqs.len());
        assert_eq!(timed.served + timed.rejected, reqs.len(), "{timed:?}");
        assert!(timed.served >= whole.served, "{timed:?} vs {whole:?}");
        assert!(
            timed.segment_seconds_per_flight * 3.0 < whole.segment_seconds_per_flight,
            "{timed:?} vs {whole:?}"
        );
    }
}
