//! Pictures: produced, decodable, not blank, different between floors and between steps,
//! identical across runs, and one small SVG pinned as a snapshot (regenerate it with
//! `UPDATE_SNAPSHOTS=1 cargo test --test render` after a deliberate change, and look at it).

use std::path::{Path, PathBuf};

use host_tools::city::City;
use host_tools::cmd::render::{psi_of, run as render, What};
use host_tools::link::{Client, SimLink};
use host_tools::render::Size;
use host_tools::simulate::{random_requests, run, ScenarioConfig};
use skyroad_firmware::Config;
use skyroad_shared::GraphView;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Builds the graph of `city` (relative to the repository) into `dir/name`.
fn graph_of(city: &str, dir: &Path, name: &str) -> (PathBuf, PathBuf) {
    let city = root().join(city);
    let graph = dir.join(name);
    host_tools::cmd::build_graph::run(&host_tools::cmd::build_graph::Options {
        city: city.clone(),
        out: graph.clone(),
        psi_dir: None,
        solve: Default::default(),
        fit: Default::default(),
        landmarks: None,
    })
    .unwrap();
    (city, graph)
}

/// The tiny fuzz-seed city and its graph, written into `dir`.
fn tiny(dir: &Path) -> (PathBuf, PathBuf) {
    graph_of("fuzz/seeds/tiny-city.json", dir, "tiny.graph.bin")
}

fn decode(path: &Path) -> image::RgbImage {
    image::load_from_memory(&std::fs::read(path).unwrap())
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .to_rgb8()
}

fn colours(img: &image::RgbImage) -> usize {
    let mut c: Vec<[u8; 3]> = img.pixels().map(|p| p.0).collect();
    c.sort_unstable();
    c.dedup();
    c.len()
}

const SIZE: Size = Size {
    width: 600,
    height: 500,
};

#[test]
fn floors_are_drawn_distinct_and_deterministic() {
    let dir = tempfile::tempdir().unwrap();
    let (city, graph) = tiny(dir.path());
    let f1 = dir.path().join("f1.png");
    let f2 = dir.path().join("f2.png");
    let again = dir.path().join("f1-again.png");
    for (h, out) in [(1, &f1), (2, &f2), (1, &again)] {
        render(&graph, Some(&city), &What::Floor(h), Some(out), SIZE).unwrap();
    }
    let (a, b) = (decode(&f1), decode(&f2));
    assert_eq!(a.dimensions(), (600, 500));
    assert!(
        colours(&a) > 20,
        "floor 1 looks blank: {} colours",
        colours(&a)
    );
    assert_ne!(a, b, "floors 1 and 2 are drawn the same");
    assert_eq!(std::fs::read(&f1).unwrap(), std::fs::read(&again).unwrap());
    // Bad requests: a floor that does not exist, a city that is not the graph's, a format.
    let e = format!(
        "{:#}",
        render(&graph, None, &What::Floor(3), Some(&f1), SIZE).unwrap_err()
    );
    assert!(e.contains("floors 1..=2"), "{e}");
    let other = root().join("examples/paper-91.json");
    let e = format!(
        "{:#}",
        render(&graph, Some(&other), &What::Floor(1), Some(&f1), SIZE).unwrap_err()
    );
    assert!(e.contains("not the city this graph was built from"), "{e}");
    let e = format!(
        "{:#}",
        render(
            &graph,
            None,
            &What::Floor(1),
            Some(&dir.path().join("x.jpg")),
            SIZE
        )
        .unwrap_err()
    );
    assert!(e.contains("expected a .png or .svg"), "{e}");
    assert!(!dir.path().join("x.jpg").exists());
}

#[test]
fn psi_of_the_city_is_what_the_graph_was_built_from() {
    let dir = tempfile::tempdir().unwrap();
    let (city, graph) = tiny(dir.path());
    let bytes = std::fs::read(&graph).unwrap();
    let g = GraphView::from_bytes(&bytes).unwrap();
    let c = City::load(&city).unwrap();
    let psi = psi_of(&city, &c, g.header().city_hash).unwrap();
    assert_eq!(psi.len(), 2);
    assert_eq!(psi[0].len(), 12 * 10);
}

#[test]
fn a_run_is_drawn_differently_at_different_steps() {
    let dir = tempfile::tempdir().unwrap();
    let (city, graph) = graph_of("examples/paper-91.json", dir.path(), "paper.graph.bin");
    let bytes = std::fs::read(&graph).unwrap();
    let g = GraphView::from_bytes(&bytes).unwrap();
    let cfg = ScenarioConfig {
        uas: 30,
        steps: 120,
        seed: 4,
        ..ScenarioConfig::default()
    };
    let reqs = random_requests(&g, &cfg).unwrap();
    let mut c = Client::new(SimLink::new(g, Config::DEFAULT, None).unwrap());
    let log = run(&mut c, &g, &cfg, &reqs).unwrap();
    let log_path = dir.path().join("log.json");
    host_tools::cmd::simulate::write_log(&log_path, &log).unwrap();
    // Two steps with flights in the air, a few steps apart.
    let busy: Vec<u32> = (0..cfg.steps)
        .filter(|&k| {
            log.flights
                .iter()
                .any(|f| f.t_alloc.is_some_and(|a| a < k) && f.t_arrive.is_some_and(|t| t > k + 3))
        })
        .collect();
    let (k1, k2) = (busy[0], busy[0] + 2);
    let size = Size {
        width: 900,
        height: 500,
    };
    let (p1, p2) = (dir.path().join("k1.png"), dir.path().join("k2.png"));
    render(
        &graph,
        Some(&city),
        &What::At(log_path.clone(), k1),
        Some(&p1),
        size,
    )
    .unwrap();
    render(
        &graph,
        Some(&city),
        &What::At(log_path.clone(), k2),
        Some(&p2),
        size,
    )
    .unwrap();
    let (a, b) = (decode(&p1), decode(&p2));
    assert!(colours(&a) > 20);
    assert_ne!(a, b, "steps {k1} and {k2} look the same");
    // The same run drawn again is the same picture, byte for byte.
    let p1b = dir.path().join("k1-again.png");
    render(
        &graph,
        Some(&city),
        &What::At(log_path.clone(), k1),
        Some(&p1b),
        size,
    )
    .unwrap();
    assert_eq!(std::fs::read(&p1).unwrap(), std::fs::read(&p1b).unwrap());
    // Frames: one per step asked for, each decodable.
    let frames = dir.path().join("frames");
    render(
        &graph,
        None,
        &What::Frames(log_path, frames.clone(), 40),
        None,
        size,
    )
    .unwrap();
    let mut names: Vec<_> = std::fs::read_dir(&frames)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    names.sort();
    assert_eq!(names.len(), 3, "{names:?}");
    for n in &names {
        decode(n);
    }
}

#[test]
fn a_small_svg_matches_its_snapshot() {
    let dir = tempfile::tempdir().unwrap();
    let (city, graph) = tiny(dir.path());
    let out = dir.path().join("tiny-floor-1.svg");
    render(
        &graph,
        Some(&city),
        &What::Floor(1),
        Some(&out),
        Size {
            width: 400,
            height: 320,
        },
    )
    .unwrap();
    let got = std::fs::read_to_string(&out).unwrap();
    assert!(
        got.starts_with("<svg") && got.len() < 400_000,
        "{} bytes",
        got.len()
    );
    let snap = root().join("tests/snapshots/tiny-floor-1.svg");
    if std::env::var_os("UPDATE_SNAPSHOTS").is_some() {
        std::fs::write(&snap, &got).unwrap();
    }
    let want = std::fs::read_to_string(&snap).unwrap();
    assert!(
        got == want,
        "{} differs from the snapshot (UPDATE_SNAPSHOTS=1 to accept)",
        snap.display()
    );
}

#[test]
fn the_demo_writes_everything_it_links() {
    let dir = tempfile::tempdir().unwrap();
    let o = host_tools::cmd::demo::run(
        &root().join("examples/paper-91.json"),
        dir.path(),
        &ScenarioConfig::default(),
        Size {
            width: 1000,
            height: 450,
        },
    )
    .unwrap();
    assert!(o.report.contains("served 20 of 20"), "{}", o.report);
    let md = std::fs::read_to_string(dir.path().join("summary.md")).unwrap();
    for f in &o.files {
        assert!(f.exists(), "{}", f.display());
        let name = f.file_name().unwrap().to_str().unwrap();
        if name != "summary.md" {
            assert!(
                md.contains(&format!("({name})")),
                "summary.md does not link {name}"
            );
        }
    }
    for name in ["all-floors.png", "at-250-clear.png", "all-paths.png"] {
        assert!(colours(&decode(&dir.path().join(name))) > 20);
    }
    // As the paper draws them: by step 250 flights have arrived, and their travelled paths
    // are red; every allocated path is blue in the all-paths picture.
    let has = |name: &str, c: [u8; 3]| {
        decode(&dir.path().join(name))
            .pixels()
            .filter(|p| p.0 == c)
            .count()
    };
    assert!(
        has("at-250-clear.png", [200, 0, 0]) > 50,
        "no travelled (red) path at 250"
    );
    assert!(
        has("all-paths.png", [0, 60, 200]) > 500,
        "no allocated (blue) paths"
    );
    assert_eq!(
        has("all-paths.png", [200, 0, 0]),
        0,
        "all-paths draws nothing travelled"
    );
    assert!(
        o.files
            .iter()
            .filter(|f| f.extension().is_some_and(|e| e == "png"))
            .count()
            >= 3
    );
}
