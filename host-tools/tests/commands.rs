//! Commands run without a process: each command's `Args` parsed by clap as the binary does,
//! run, and its report checked (the process-level tests are in `cli.rs` and `bad_use.rs`).
use std::path::Path;

use clap::Parser;
use host_tools::cmd;

/// One command's arguments, parsed as a top-level command line would be.
#[derive(Parser)]
struct One<A: clap::Args> {
    #[command(flatten)]
    args: A,
}

fn parse<A: clap::Args>(words: &[&str]) -> A {
    One::<A>::try_parse_from(std::iter::once("host-tools").chain(words.iter().copied()))
        .unwrap()
        .args
}

fn example() -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../examples/paper-91.json")
        .display()
        .to_string()
}

#[test]
fn build_graph_inspect_and_link_run_in_process() {
    let dir = tempfile::tempdir().unwrap();
    let graph = dir.path().join("g.bin");
    let g = graph.display().to_string();
    let r = parse::<cmd::build_graph::Args>(&[&example(), "-o", &g])
        .run()
        .unwrap();
    assert!(r.with_process_cost && r.then_fail.is_none());
    assert!(r.text.contains("wrote "), "{}", r.text);
    let r = parse::<cmd::inspect::Args>(&[&g, "--json"]).run().unwrap();
    let v: serde_json::Value = serde_json::from_str(&r.text).unwrap();
    assert_eq!(
        v["segments"],
        v["segments_per_floor"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_u64().unwrap())
            .sum::<u64>()
    );
    // The CLI arm of the Version command: one JSON line per reply, hello first.
    let r = parse::<cmd::link::Args>(&["--graph", &g, "version"])
        .run()
        .unwrap();
    let lines: Vec<serde_json::Value> = r
        .text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 2);
    assert_eq!(lines[1]["command"], "Version");
    assert_eq!(
        lines[1]["reply"]["Version"]["protocol"],
        skyroad_shared::protocol::PROTOCOL_VERSION
    );
}

#[test]
fn argument_checks_live_with_their_command() {
    // A number's range is its option's: clap refuses it, and run() again for Args built
    // without clap.
    let words = ["host-tools", &example(), "--tol", "2"];
    let e = One::<cmd::build_graph::Args>::try_parse_from(words)
        .err()
        .expect("--tol 2 refused");
    assert!(
        e.to_string()
            .contains("2: expected a relative residual r with 0 < r < 1"),
        "{e}"
    );
    let mut a = parse::<cmd::build_graph::Args>(&[&example()]);
    a.tol = 2.0;
    let e = a.run().unwrap_err();
    assert_eq!(e.to_string(), "--tol must be in (0, 1), got 2");
    let e = parse::<cmd::render::Args>(&["g.bin", "--floor", "1", "--width", "10"])
        .run()
        .unwrap_err();
    assert!(
        e.to_string().starts_with("--width and --height must be"),
        "{e}"
    );
    let e = parse::<cmd::import_geojson::Args>(&["b.geojson", "-o", "c.json", "--bbox", "1,2,3"])
        .run()
        .unwrap_err();
    assert_eq!(
        e.to_string(),
        "--bbox: expected lon0,lat0,lon1,lat1, got 3 numbers"
    );
    // `--skip-missing` says what the importer does without --default-height-m, and the two
    // cannot be given together.
    let words = ["host-tools", "b.geojson", "-o", "c.json", "--skip-missing"];
    assert!(
        One::<cmd::import_geojson::Args>::try_parse_from(words)
            .unwrap()
            .args
            .skip_missing
    );
    let both = [&words[..], &["--default-height-m", "10"]].concat();
    assert!(One::<cmd::import_geojson::Args>::try_parse_from(both).is_err());
    // The frame turns to a street grid unless told not to.
    use host_tools::city::geojson::Rotation;
    let rotate = |extra: &[&str]| {
        let words = [&["host-tools", "b.geojson", "-o", "c.json"][..], extra].concat();
        One::<cmd::import_geojson::Args>::try_parse_from(words)
            .unwrap()
            .args
            .rotation()
    };
    assert_eq!(rotate(&[]), Rotation::Auto);
    assert_eq!(
        rotate(&["--bbox=-74.02,40.70,-73.99,40.72"]),
        Rotation::None
    );
    assert_eq!(
        rotate(&["--bbox=-74.02,40.70,-73.99,40.72", "--rotate", "auto"]),
        Rotation::Auto
    );
    assert_eq!(rotate(&["--rotate", "none"]), Rotation::None);
    assert_eq!(rotate(&["--rotate", "0"]), Rotation::Degrees(0.0));
    let r = parse::<cmd::gen_city::Args>(&["--seed", "3", "--buildings", "5"])
        .run()
        .unwrap();
    let city = host_tools::city::City::parse(r.text.as_bytes(), "generated").unwrap();
    assert_eq!(city.buildings.len(), 5);
}

/// `bench policy` over a sweep: one JSON object per demand, both policies, and the plot.
#[test]
fn bench_policy_sweeps_and_plots() {
    let dir = tempfile::tempdir().unwrap();
    let graph = dir.path().join("g.bin");
    let g = graph.display().to_string();
    parse::<cmd::build_graph::Args>(&[&example(), "-o", &g])
        .run()
        .unwrap();
    let plot = dir.path().join("policy.png");
    let p = plot.display().to_string();
    let r = parse::<cmd::bench::Args>(&[
        "policy",
        &g,
        "--demand",
        "1000,4000",
        "--hours",
        "0.1",
        "--plot",
        &p,
        "--json",
    ])
    .run()
    .unwrap();
    let lines: Vec<serde_json::Value> = r
        .text
        .lines()
        .filter(|l| l.starts_with('{'))
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 2, "{}", r.text);
    for (v, d) in lines.iter().zip([1000.0, 4000.0]) {
        assert_eq!(v["demand_per_hour"], d);
        let p = v["policies"].as_array().unwrap();
        assert_eq!(p[0]["policy"], "WholePath");
        assert_eq!(p[1]["policy"], "TimeWindows");
        assert_eq!(p[0]["requests"], p[1]["requests"]);
    }
    assert!(std::fs::read(&plot).unwrap().starts_with(b"\x89PNG"));
}
