//! The paper's scenario (the demo's: the example city, 20 UAS, 500 steps, seed 1) run through
//! the simulated link, its whole log pinned as a snapshot: any change to a decision of the
//! supervisor, the search, the graph or the scenario's draw shows up here. After a deliberate
//! change, regenerate it with `UPDATE_SNAPSHOTS=1 cargo test --release --test
//! scenario_snapshot` and say in the commit why the decisions moved.

use std::path::Path;

use host_tools::city::City;
use host_tools::generate::build;
use host_tools::generate::laplace::SolveOptions;
use host_tools::link::{Client, SimLink};
use host_tools::simulate::{random_requests, run, ScenarioConfig};
use skyroad_shared::graph::encode::encode;
use skyroad_shared::GraphView;

#[test]
fn the_paper_scenario_log_matches_its_snapshot() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let city_path = root.join("examples/paper-91.json");
    let text = std::fs::read(&city_path).unwrap();
    let city = City::parse(&text, "paper-91.json").unwrap();
    // The demo hashes the city file; the hash only enters the header, not the decisions,
    // but the log records the graph's CRC, so hash as the demo does.
    use sha2::Digest;
    let hash: [u8; 32] = sha2::Sha256::digest(&text).into();
    let built = build(&city, hash, &SolveOptions::default()).unwrap();
    let bytes = encode(&built.data).unwrap();
    let g = GraphView::from_bytes(&bytes).unwrap();
    let scenario = ScenarioConfig {
        uas: 20,
        steps: 500,
        seed: 1,
        ..Default::default()
    };
    let reqs = random_requests(&g, &scenario).unwrap();
    let link = SimLink::new(g, scenario.ground_station(), None).unwrap();
    let mut client = Client::new(link);
    let log = run(&mut client, &g, &scenario, &reqs).unwrap();
    assert_eq!(log.served(), 20, "the paper's scenario serves every UAS");
    let got = serde_json::to_string_pretty(&log).unwrap() + "\n";
    let snap = root.join("tests/snapshots/paper-scenario-seed-1.log.json");
    if std::env::var_os("UPDATE_SNAPSHOTS").is_some() {
        std::fs::write(&snap, &got).unwrap();
    }
    let want = std::fs::read_to_string(&snap).unwrap_or_default();
    assert!(
        got == want,
        "{} differs from the snapshot (UPDATE_SNAPSHOTS=1 to accept a deliberate change)",
        snap.display()
    );
}
