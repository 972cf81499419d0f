//! `bench policy` on the example city: both policies on the same Poisson demand; reservations
//! in time keep every two flights of a segment the headway apart (the run replays its
//! windows and fails otherwise), serve at least as many, and hold far fewer segment-seconds.

use std::path::Path;

use host_tools::city::City;
use host_tools::generate::build;
use host_tools::generate::laplace::SolveOptions;
use host_tools::policy_comparison::{poisson_requests, time_windows, whole_path, Slots};
use skyroad_shared::graph::encode::encode;
use skyroad_shared::GraphView;

/// The example city's graph, built as build-graph does.
fn example_graph() -> Vec<u8> {
    let city = City::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/paper-91.json"))
        .unwrap();
    let built = build(&city, [0; 32], &SolveOptions::default()).unwrap();
    encode(&built.data).unwrap()
}

#[test]
fn time_windows_serve_as_many_holding_a_fraction_of_the_airspace() {
    let bytes = example_graph();
    let g = GraphView::from_bytes(&bytes).unwrap();
    let reqs = poisson_requests(&g, 4000.0, 0.2, 5).unwrap();
    assert!(reqs.windows(2).all(|w| w[0].t_request <= w[1].t_request));
    let steps = 720;
    let whole = whole_path(g, &reqs, steps, Slots::Reference).unwrap();
    for headway in [0, 1, 3] {
        let timed = time_windows(&g, &reqs, steps, headway, Slots::Reference).unwrap();
        assert_eq!(timed.requests, reqs.len());
        assert_eq!(timed.served + timed.rejected, reqs.len(), "{timed:?}");
        assert!(timed.served >= whole.served, "{timed:?} vs {whole:?}");
        assert!(
            timed.segment_seconds_per_flight * 3.0 < whole.segment_seconds_per_flight,
            "{timed:?} vs {whole:?}"
        );
    }
}

/// Late flights through the in-process link: UAS held back a step now and then are re-timed
/// by the ground station (their window lengthened and the later ones shifted) or reported in
/// conflict, and the replay from the wire finds every two flights of a segment the headway
/// apart and every UAS not in conflict inside its window at every step.
#[test]
fn late_flights_are_re_timed_and_never_share_a_segment() {
    use host_tools::link::{Client, SimLink};
    use host_tools::policy_comparison::{fly_in_time, time_windows_config};
    let bytes = example_graph();
    let g = GraphView::from_bytes(&bytes).unwrap();
    let reqs = poisson_requests(&g, 4000.0, 0.15, 11).unwrap();
    for (headway, late_rate) in [(1, 0.0), (1, 0.05), (3, 0.2)] {
        let link = SimLink::new(g, time_windows_config(headway), None).unwrap();
        let mut client = Client::new(link);
        let run = fly_in_time(&mut client, &g, &reqs, 700, late_rate, 3, true).unwrap();
        run.replay().unwrap();
        println!(
            "headway {headway} s, late {late_rate}: {} served, {} re-timings, {} in conflict",
            run.flights.len(),
            run.retimed,
            run.conflicted.len()
        );
        assert!(
            run.flights.len() > reqs.len() * 9 / 10,
            "{} served",
            run.flights.len()
        );
        if late_rate == 0.0 {
            // On time, nothing to re-time.
            assert_eq!((run.retimed, run.conflicted.len()), (0, 0));
        } else {
            assert!(run.retimed > 50, "{} re-timings", run.retimed);
        }
        let landed = run.flights.iter().filter(|f| f.arrived.is_some()).count();
        assert!(landed * 10 > run.flights.len() * 8, "{landed} landed");
    }
}
