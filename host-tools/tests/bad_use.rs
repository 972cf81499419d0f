//! Issue 13's findings on the host tools, one case each, as a new user meets them: every one
//! ends in a clear error (non-zero exit, the field or option named, no output written) or a
//! bounded run, never a panic, an abort or a run without end.
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

use skyroad_shared::graph::{FLOOR_RECORD_LEN, HEADER_LEN, SEGMENT_RECORD_LEN};

fn host_tools() -> Command {
    Command::new(env!("CARGO_BIN_EXE_host-tools"))
}

fn example() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/paper-91.json")
}

/// A small city; `edit` changes its JSON text.
const CITY: &str = r#"{ "format": 1, "name": "t",
  "grid": { "nx": 40, "ny": 36, "cell_m": 5.0 },
  "floors": { "count": 2, "first_altitude_m": 12.5, "spacing_m": 12.5, "first_direction": "x" },
  "skyroads": { "psi_min": 0.0, "psi_max": 1.0, "min_width_m": 10.0, "segment_length_m": 25.0, "clearance_m": 2.5 },
  "buildings": [ { "footprint": [[60, 60], [100, 60], [100, 100], [60, 100]], "height_m": 30.0 } ] }"#;

/// Runs with a deadline: a command that does not end within it fails the test (and is
/// killed) instead of hanging it.
fn run_bounded(args: &[&str], limit: Duration) -> Output {
    let mut child = host_tools()
        .args(args)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    loop {
        if child.try_wait().unwrap().is_some() {
            return child.wait_with_output().unwrap();
        }
        if t0.elapsed() > limit {
            let _ = child.kill();
            panic!("{args:?} still running after {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Expects failure with `want` in the message, no panic or abort, within a minute.
fn fails(args: &[&str], want: &str) {
    let o = run_bounded(args, Duration::from_secs(60));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{args:?} succeeded: {err}");
    // 1: the command's error; 2: clap's usage error.
    assert!(
        matches!(o.status.code(), Some(1 | 2)),
        "{args:?}: not a clean error exit ({:?}): {err}",
        o.status
    );
    assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
    assert!(err.contains(want), "{args:?}: expected {want:?} in: {err}");
}

fn succeeds(args: &[&str]) -> String {
    let o = run_bounded(args, Duration::from_secs(120));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{args:?} failed: {err}");
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn write(dir: &Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p.to_str().unwrap().to_string()
}

fn graph_of(dir: &Path, city_text: &str, name: &str) -> String {
    let city = write(dir, &format!("{name}.json"), city_text);
    let out = dir
        .join(format!("{name}.bin"))
        .to_str()
        .unwrap()
        .to_string();
    succeeds(&["build-graph", &city, "-o", &out, "--firmware-segments", "0"]);
    out
}

#[test]
fn a_city_without_airspace_is_refused_by_build_graph() {
    let dir = tempfile::tempdir().unwrap();
    let covered = CITY.replace(
        "[[60, 60], [100, 60], [100, 100], [60, 100]], \"height_m\": 30.0",
        "[[0, 0], [200, 0], [200, 180], [0, 180]], \"height_m\": 300.0",
    );
    let city = write(dir.path(), "covered.json", &covered);
    let out = dir.path().join("g.bin");
    fails(
        &["build-graph", &city, "-o", out.to_str().unwrap()],
        "no airspace to fly",
    );
    assert!(!out.exists());
}

#[test]
fn a_graph_without_segments_or_reachable_pairs_is_refused_not_panicked_on() {
    let dir = tempfile::tempdir().unwrap();
    // One floor: no vertical edges, so no two segments share a strongly connected component.
    let one = graph_of(
        dir.path(),
        &CITY.replace("\"count\": 2", "\"count\": 1"),
        "one",
    );
    fails(
        &["bench", "astar", &one, "--queries", "10"],
        "no two segments of the graph share",
    );
    fails(
        &["simulate", &one],
        "largest strongly connected component has 1",
    );
    fails(
        &["bench", "simulate", &one],
        "largest strongly connected component has 1",
    );
    // A crafted graph.bin with no segment at all.
    let empty = dir.path().join("empty.bin");
    let data = skyroad_shared::graph::encode::GraphData {
        city_hash: [0; 32],
        nx: 4,
        ny: 4,
        cell_m: 5.0,
        floors: vec![skyroad_shared::graph::Floor {
            altitude_m: 12.5,
            direction: skyroad_shared::graph::Direction::PlusX,
        }],
        skyroads: 0,
        segments: vec![],
        edge_offsets: vec![0],
        edge_targets: vec![],
        components: 0,
        min_width_m: 10.0,
        cell_map: vec![skyroad_shared::graph::NO_SEGMENT; 16],
        landmarks: None,
        georef: None,
    };
    std::fs::write(
        &empty,
        skyroad_shared::graph::encode::encode(&data).unwrap(),
    )
    .unwrap();
    let e = empty.to_str().unwrap();
    fails(&["simulate", e], "has 0 segment(s) of 0");
    fails(&["bench", "astar", e], "needs 2..=65535 segments");
}

#[test]
fn sizes_a_user_types_are_checked_before_anything_is_allocated() {
    let dir = tempfile::tempdir().unwrap();
    let g = graph_of(dir.path(), CITY, "small");
    fails(
        &["simulate", &g, "--uas", "1000000000"],
        "--uas: 1000000000 UAS, at most",
    );
    fails(
        &["simulate", &g, "--steps", "4294967295"],
        "--steps: 4294967295 steps",
    );
    fails(
        &["bench", "astar", &g, "--queries", "18446744073709551615"],
        "--queries must be 1..=",
    );
    fails(
        &["bench", "astar", &g, "--queries", "0"],
        "--queries must be 1..=",
    );
    fails(
        &["gen-city", "--seed", "1", "--buildings", "1000000000"],
        "at most",
    );
    let many = dir.path().join("many.json");
    fails(
        &[
            "gen-city",
            "--seed",
            "3",
            "--buildings",
            "60",
            "-o",
            many.to_str().unwrap(),
        ],
        "only",
    );
    assert!(!many.exists());
    let tiny = write(
        dir.path(),
        "tiny-width.json",
        &CITY.replace("\"min_width_m\": 10.0", "\"min_width_m\": 1e-9"),
    );
    fails(
        &["build-graph", &tiny],
        "skyroads.min_width_m: min_width_m (0.000000001) must be at least one cell (5 m)",
    );
}

#[test]
fn a_crafted_graph_with_an_inflated_cell_count_is_refused_by_every_reader() {
    let dir = tempfile::tempdir().unwrap();
    let g = graph_of(dir.path(), CITY, "small");
    let mut bytes = std::fs::read(&g).unwrap();
    // Segment 0's cell count (u32 at offset 12 of its record), then a valid CRC again.
    let at = HEADER_LEN + 2 * FLOOR_RECORD_LEN + 12;
    const { assert!(SEGMENT_RECORD_LEN > 16) };
    bytes[at..at + 4].copy_from_slice(&0x7fff_ffffu32.to_le_bytes());
    let crc = skyroad_shared::graph::CRC32.checksum(&bytes[20..]);
    bytes[16..20].copy_from_slice(&crc.to_le_bytes());
    let bad = write(dir.path(), "inflated.bin", "");
    std::fs::write(&bad, &bytes).unwrap();
    let json = dir.path().join("out.json");
    let want = "segment 0: its record says 2147483647 cells, the cell map gives it";
    fails(&["export", &bad, "--json", json.to_str().unwrap()], want);
    fails(&["inspect", &bad], want);
    fails(&["simulate", &bad], want);
    assert!(!json.exists());
    // A header-length field that is not the format's: named as such.
    let mut hl = std::fs::read(&g).unwrap();
    hl[10..12].copy_from_slice(&100u16.to_le_bytes());
    let hlp = write(dir.path(), "header.bin", "");
    std::fs::write(&hlp, &hl).unwrap();
    fails(
        &["inspect", &hlp],
        "header-length field (bytes 10..12) says 100 bytes",
    );
}

#[test]
fn psi_range_does_not_change_the_skyroads() {
    let dir = tempfile::tempdir().unwrap();
    let count = |text: &str, name: &str| {
        let city = write(dir.path(), name, text);
        let s = succeeds(&["inspect", "--json", &{
            let out = dir.path().join(format!("{name}.bin"));
            succeeds(&["build-graph", &city, "-o", out.to_str().unwrap()]);
            out.to_str().unwrap().to_string()
        }]);
        let v: serde_json::Value = serde_json::from_str(&s).unwrap();
        (
            v["segments"].clone(),
            v["skyroads"].clone(),
            v["edges"].clone(),
        )
    };
    let base = std::fs::read_to_string(example()).unwrap();
    let unit = count(&base, "unit.json");
    for (lo, hi) in [("1e6", "1000001"), ("0", "1e-20"), ("-3", "5")] {
        let t = base
            .replace("\"psi_min\": 0.0", &format!("\"psi_min\": {lo}"))
            .replace("\"psi_max\": 1.0", &format!("\"psi_max\": {hi}"));
        assert_ne!(t, base, "the example's psi fields moved");
        assert_eq!(count(&t, &format!("psi{lo}.json")), unit, "psi {lo}..{hi}");
    }
}

#[test]
fn city_values_that_cannot_be_represented_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        (
            CITY.replace("\"first_altitude_m\": 12.5", "\"first_altitude_m\": 1e308"),
            "floors.first_altitude_m: the top floor would be at",
        ),
        (
            CITY.replace("\"spacing_m\": 12.5", "\"spacing_m\": 1e308"),
            "floors.spacing_m: the top floor would be at",
        ),
        (
            CITY.replace("\"cell_m\": 5.0", "\"cell_m\": 1e300"),
            "grid.cell_m: the domain would be",
        ),
        (
            CITY.replace(
                "[[60, 60], [100, 60], [100, 100], [60, 100]]",
                "[[60, 60], [80, 60], [100, 60]]",
            ),
            "buildings[0].footprint: polygon has no area (its points are collinear)",
        ),
        (
            CITY.replace("\"name\": \"t\"", "\"name\": \"t\\u001b[2J\""),
            "name: contains the control character",
        ),
    ];
    for (i, (text, want)) in cases.iter().enumerate() {
        let city = write(dir.path(), &format!("c{i}.json"), text);
        let out = dir.path().join(format!("c{i}.bin"));
        fails(&["build-graph", &city, "-o", out.to_str().unwrap()], want);
        assert!(!out.exists());
    }
}

fn feature(lon: f64, lat: f64, props: &str) -> String {
    let d = 0.0004;
    format!(
        r#"{{"type":"Feature","properties":{props},"geometry":{{"type":"Polygon","coordinates":[[[{lon},{lat}],[{},{lat}],[{},{}],[{lon},{}],[{lon},{lat}]]]}}}}"#,
        lon + d,
        lon + d,
        lat + d,
        lat + d
    )
}

#[test]
fn import_geojson_skips_bad_features_with_the_reason_and_names_bad_options() {
    let dir = tempfile::tempdir().unwrap();
    let mut feats = Vec::new();
    for i in 0..4 {
        feats.push(feature(
            -74.0 + 0.001 * f64::from(i),
            40.70,
            r#"{"height":30}"#,
        ));
    }
    // Impossible coordinates, storeys "inf", and an empty hole: each skipped and counted.
    feats.push(feature(400.0, 40.70, r#"{"height":30}"#));
    feats.push(feature(-74.0, 95.0, r#"{"height":30}"#));
    feats.push(feature(-73.995, 40.70, r#"{"levels":"inf"}"#));
    feats.push(
        r#"{"type":"Feature","properties":{"height":20},"geometry":{"type":"Polygon","coordinates":[[[-73.998,40.702],[-73.9975,40.702],[-73.9975,40.7025],[-73.998,40.702]],[]]}}"#
            .to_string(),
    );
    let geo = write(
        dir.path(),
        "b.geojson",
        &format!(
            r#"{{"type":"FeatureCollection","features":[{}]}}"#,
            feats.join(",")
        ),
    );
    let out = dir.path().join("city.json");
    let o = out.to_str().unwrap();
    let report = succeeds(&["import-geojson", &geo, "-o", o, "--levels-prop", "levels"]);
    assert!(
        report.contains("coordinates outside longitude -180..180"),
        "{report}"
    );
    assert!(
        report.contains("unparsable storeys") || report.contains("inf storeys"),
        "{report}"
    );
    assert!(
        report.contains("a hole with fewer than 3 positions"),
        "{report}"
    );
    let city: serde_json::Value = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
    assert_eq!(city["buildings"].as_array().unwrap().len(), 4);
    std::fs::remove_file(&out).unwrap();
    // Options that are not numbers, an area that is not a city, one across the antimeridian.
    fails(
        &["import-geojson", &geo, "-o", o, "--lane-width-m", "nan"],
        "--lane-width-m: expected a finite number of metres, got NaN",
    );
    fails(
        &["import-geojson", &geo, "-o", o, "--lane-width-m", "inf"],
        "--lane-width-m: expected a finite number of metres, got inf",
    );
    fails(
        &["import-geojson", &geo, "-o", o, "--zone-lattice", "nan"],
        "--zone-lattice: expected a finite number of minimum widths, got NaN",
    );
    fails(
        &["import-geojson", &geo, "-o", o, "--zone-lattice", "5"],
        "--zone-lattice: zone_lattice (5) must be at most 2 minimum widths",
    );
    fails(
        &["import-geojson", &geo, "-o", o, "--rotate", "nan"],
        "expected `auto`, `none` or a finite number of degrees, got `nan`",
    );
    fails(
        &["import-geojson", &geo, "-o", o, "--rotate", "streets"],
        "expected `auto`, `none` or a finite number of degrees, got `streets`",
    );
    fails(
        &["import-geojson", &geo, "-o", o, "--bbox=-179,0,179,1"],
        "more than a city",
    );
    fails(
        &["import-geojson", &geo, "-o", o, "--bbox=179,0,-179,1"],
        "across the antimeridian is not supported",
    );
    fails(
        &["import-geojson", &geo, "-o", o, "--bbox=-200,0,-199,1"],
        "expected longitudes in -180..180",
    );
    let across = write(
        dir.path(),
        "across.geojson",
        &format!(
            r#"{{"type":"FeatureCollection","features":[{},{}]}}"#,
            feature(179.999, 10.0, r#"{"height":30}"#),
            feature(-179.9999, 10.0, r#"{"height":30}"#)
        ),
    );
    fails(
        &["import-geojson", &across, "-o", o],
        "crosses the antimeridian",
    );
    // An option the city refuses is named as the option, and data errors do not blame one.
    let e = run_bounded(
        &["import-geojson", &geo, "-o", o, "--min-width-m", "1"],
        Duration::from_secs(60),
    );
    let err = String::from_utf8_lossy(&e.stderr);
    assert!(
        err.contains("--min-width-m: min_width_m (1) must be at least one cell"),
        "{err}"
    );
    assert!(!out.exists());
}

#[test]
fn render_refuses_logs_of_other_graphs_and_endless_or_empty_requests() {
    let dir = tempfile::tempdir().unwrap();
    let g = graph_of(dir.path(), CITY, "small");
    let other = graph_of(
        dir.path(),
        &CITY.replace(
            "[[60, 60], [100, 60], [100, 100], [60, 100]]",
            "[[50, 50], [90, 50], [90, 90], [50, 90]]",
        ),
        "other",
    );
    let log = dir.path().join("log.json");
    let l = log.to_str().unwrap();
    succeeds(&["simulate", &g, "--uas", "5", "--steps", "60", "--log", l]);
    let png = dir.path().join("p.png");
    let p = png.to_str().unwrap();
    fails(
        &["render", &other, "--log", l, "--at", "5", "-o", p],
        "the log is of the graph with CRC",
    );
    fails(
        &["render", &g, "--log", l, "--at", "60", "-o", p],
        "--at 60: the log",
    );
    let frames = dir.path().join("frames");
    let f = frames.to_str().unwrap();
    fails(
        &["render", &g, "--log", l, "--frames", f, "--every", "0"],
        "--every must be at least 1",
    );
    // A log whose steps were edited to the largest u32: refused, not drawn for ever.
    let mut v: serde_json::Value = serde_json::from_slice(&std::fs::read(&log).unwrap()).unwrap();
    v["config"]["steps"] = serde_json::json!(4_294_967_295u32);
    let edited = write(dir.path(), "edited.json", &v.to_string());
    fails(
        &["render", &g, "--log", &edited, "--frames", f],
        "config.steps: the log says 4294967295 steps but records 60",
    );
    // Frames of an earlier run are replaced, other files kept.
    std::fs::create_dir_all(&frames).unwrap();
    std::fs::write(frames.join("step-99999.png"), b"old").unwrap();
    std::fs::write(frames.join("notes.txt"), b"mine").unwrap();
    succeeds(&[
        "render", &g, "--log", l, "--frames", f, "--every", "20", "--width", "200", "--height",
        "200",
    ]);
    let mut names: Vec<String> = std::fs::read_dir(&frames)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(
        names,
        [
            "notes.txt",
            "step-00000.png",
            "step-00020.png",
            "step-00040.png"
        ]
    );
    assert!(!png.exists());
}

#[test]
fn simulate_refuses_an_inverted_closure_box() {
    let dir = tempfile::tempdir().unwrap();
    let g = graph_of(dir.path(), CITY, "small");
    fails(
        &["simulate", &g, "--close", "10:20:100,0,0,0,100,50"],
        "the box is inverted: x0 = 100 is above x1 = 0",
    );
}

#[test]
fn footprints_at_the_vertex_limit_build_in_seconds() {
    // Five footprints of 100 000 points each (the documented limit) on the example city:
    // 39 s for one and over 120 s for five when every edge pair and every vertex at every
    // cell was tested. The deadline is a liveness bound far above the time (about 0.1 s).
    let dir = tempfile::tempdir().unwrap();
    let base: serde_json::Value =
        serde_json::from_slice(&std::fs::read(example()).unwrap()).unwrap();
    let mut city = base.clone();
    let n = 100_000;
    let b: Vec<serde_json::Value> = (0..5)
        .map(|k| {
            let (cx, cy) = (80.0 + 75.0 * f64::from(k), 227.5);
            let pts: Vec<[f64; 2]> = (0..n)
                .map(|i| {
                    let t = std::f64::consts::TAU * f64::from(i) / f64::from(n);
                    let r = 30.0 * (1.0 + 0.1 * (37.0 * t).sin());
                    [cx + r * t.cos(), cy + r * t.sin()]
                })
                .collect();
            serde_json::json!({ "footprint": pts, "height_m": 60.0 })
        })
        .collect();
    city["buildings"] = serde_json::Value::Array(b);
    let path = write(dir.path(), "big.json", &city.to_string());
    let out = dir.path().join("big.bin");
    let o = run_bounded(
        &["build-graph", &path, "-o", out.to_str().unwrap()],
        Duration::from_secs(30),
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn a_clearance_larger_than_the_city_with_many_buildings_builds_in_seconds() {
    // 20 000 buildings with a 5 000 m clearance on a 2 x 2 km grid: every building's reach
    // covers the grid. Over 90 s when each building tested every cell it reaches; the
    // deadline is a liveness bound far above the time (about 2 s).
    let dir = tempfile::tempdir().unwrap();
    let mut city: serde_json::Value =
        serde_json::from_slice(&std::fs::read(example()).unwrap()).unwrap();
    city["grid"] = serde_json::json!({ "nx": 1000, "ny": 1000, "cell_m": 2.0 });
    city["skyroads"]["clearance_m"] = serde_json::json!(5000.0);
    let mut b = Vec::new();
    for i in 0..143 {
        for j in 0..143 {
            if b.len() < 20_000 {
                let (x, y) = (10.0 + 13.9 * f64::from(i), 10.0 + 13.9 * f64::from(j));
                let h = 20.0 + f64::from((i * 7 + j * 13) % 41);
                b.push(serde_json::json!({
                    "footprint": [[x, y], [x + 6.0, y], [x + 6.0, y + 6.0], [x, y + 6.0]],
                    "height_m": h
                }));
            }
        }
    }
    city["buildings"] = serde_json::Value::Array(b);
    let path = write(dir.path(), "clear.json", &city.to_string());
    let out = dir.path().join("clear.bin");
    let o = run_bounded(
        &[
            "build-graph",
            &path,
            "-o",
            out.to_str().unwrap(),
            "--firmware-segments",
            "0",
            "--firmware-flash",
            "0",
        ],
        Duration::from_secs(60),
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // Floors below the tallest building (60 m) are all keep-out, the ones above all free.
    let s = String::from_utf8_lossy(&o.stdout);
    assert!(s.contains("8 floors"), "{s}");
}

/// `export --geojson` of a graph that does not know where it is: refused with a message
/// saying how to give the origin, and no file left behind; with `--origin` it is written, a
/// FeatureCollection of valid-looking polygons; an origin off the Earth is refused by clap;
/// `--origin` on a graph that knows where it is is refused.
#[test]
fn a_geographic_export_needs_a_georeference_or_an_origin() {
    let dir = tempfile::tempdir().unwrap();
    let g = graph_of(dir.path(), CITY, "t");
    let out = dir.path().join("t.geojson");
    let out_s = out.to_str().unwrap();
    fails(&["export", &g, "--geojson", out_s], "give --origin LON,LAT");
    assert!(!out.exists(), "a refused export left {out_s}");
    fails(
        &["export", &g, "--geojson", out_s, "--origin", "-200,40"],
        "longitude within +-180",
    );
    fails(
        &["export", &g, "--geojson", out_s, "--origin", "north"],
        "expected LON,LAT",
    );
    assert!(!out.exists());
    succeeds(&["export", &g, "--geojson", out_s, "--origin", "-74.01,40.70"]);
    let doc: serde_json::Value = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
    assert_eq!(doc["type"], "FeatureCollection");
    let feats = doc["features"].as_array().unwrap();
    assert!(feats.iter().any(|f| f["properties"]["kind"] == "segment"));
    assert!(feats.iter().any(|f| f["properties"]["kind"] == "skyroad"));
    for f in feats {
        let c = &f["geometry"]["coordinates"];
        let ring = if f["geometry"]["type"] == "MultiPolygon" {
            &c[0][0]
        } else {
            &c[0]
        };
        let (lon, lat) = (ring[0][0].as_f64().unwrap(), ring[0][1].as_f64().unwrap());
        assert!(
            (lon + 74.01).abs() < 0.01 && (lat - 40.70).abs() < 0.01,
            "{lon}, {lat}"
        );
        assert_eq!(
            ring[0],
            ring[ring.as_array().unwrap().len() - 1],
            "a closed ring"
        );
    }
    fails(
        &["export", &g],
        "give --json OUT.json, --geojson OUT.geojson",
    );
}

/// A graph of the test city in `dir` and a `simulate --log` of `uas` UAS over `steps`:
/// the graph's path, the log's path and the log.
fn simulated(dir: &Path, uas: u32, steps: u32) -> (String, PathBuf, host_tools::simulate::SimLog) {
    let g = graph_of(dir, CITY, "t");
    let log = dir.join("t.log.json");
    let (uas, steps) = (uas.to_string(), steps.to_string());
    succeeds(&[
        "simulate",
        &g,
        "--uas",
        &uas,
        "--steps",
        &steps,
        "--log",
        log.to_str().unwrap(),
    ]);
    let doc = serde_json::from_slice(&std::fs::read(&log).unwrap()).unwrap();
    (g, log, doc)
}

/// The `--origin` of the plan tests, and its frame.
const ORIGIN: &str = "-74.01,40.70";

/// Asserts that the waypoints of `plan` (after its take-off) lie in the segments of `path`,
/// in order, at their floor's altitude, mapped back through the frame of [`ORIGIN`]; and that
/// each change of floor has its climb: a waypoint at the end of the leg on the old floor,
/// inside the segment left, then one straight above (or below) it inside the segment
/// entered.
fn assert_waypoints_in_path(plan: &serde_json::Value, path: &[u32], graph: &str) {
    let items = plan["mission"]["items"].as_array().unwrap();
    let bytes = std::fs::read(graph).unwrap();
    let view = skyroad_shared::GraphView::from_bytes(&bytes).unwrap();
    let frame = host_tools::city::georef::Geo {
        projection: "tmerc".into(),
        centre_lon: -74.01,
        centre_lat: 40.70,
        origin_lon: -74.01,
        origin_lat: 40.70,
    }
    .frame(0.0)
    .unwrap();
    let cell_m = f64::from(view.header().cell_m);
    let floor = |s: u32| view.segment(s).unwrap().floor;
    // Per waypoint, the segment it must lie in.
    let mut want = Vec::new();
    for (i, &s) in path.iter().enumerate() {
        want.push(s);
        if let Some(&next) = path.get(i + 1) {
            if floor(next) != floor(s) {
                want.extend([s, next]);
            }
        }
    }
    assert_eq!(items.len(), want.len() + 2);
    let mut at = Vec::new();
    for (i, &s) in want.iter().enumerate() {
        let it = &items[i + 1];
        assert_eq!(it["command"], 16);
        let p = it["params"].as_array().unwrap();
        let (lat, lon, alt) = (
            p[4].as_f64().unwrap(),
            p[5].as_f64().unwrap(),
            p[6].as_f64().unwrap(),
        );
        let (x, y) = frame.from_wgs84(lon, lat).unwrap();
        let rec = view.segment(s).unwrap();
        let here = view.cell_segment(rec.floor, (x / cell_m) as u32, (y / cell_m) as u32);
        assert_eq!(here, Some(s), "waypoint {i} ({x:.1}, {y:.1}) m");
        assert_eq!(alt, f64::from(view.floor(rec.floor).unwrap().altitude_m));
        at.push((lat, lon, s));
    }
    // A climb is vertical: its two waypoints share their position.
    let mut climbs = 0;
    for w in at.windows(2) {
        if floor(w[0].2) != floor(w[1].2) {
            assert!((w[0].0 - w[1].0).abs() < 1e-12 && (w[0].1 - w[1].1).abs() < 1e-12);
            climbs += 1;
        }
    }
    assert_eq!(
        climbs,
        path.windows(2)
            .filter(|p| floor(p[0]) != floor(p[1]))
            .count()
    );
}

/// `plan`: a flight of a simulation log as a QGroundControl plan: take-off, one waypoint per
/// path segment lying inside that segment (mapped back through the same frame to a cell of
/// it) at its floor's altitude, land; the corridor as an inclusion fence. An unknown UAS,
/// or a log of another graph, is refused and leaves no file.
#[test]
fn a_flight_becomes_a_qgroundcontrol_plan_whose_waypoints_lie_in_its_segments() {
    let dir = tempfile::tempdir().unwrap();
    let (g, log, log_doc) = simulated(dir.path(), 6, 200);
    let log_s = log.to_str().unwrap();
    let out = dir.path().join("1.plan");
    let out_s = out.to_str().unwrap();
    fails(
        &[
            "plan", log_s, "--graph", &g, "--uas", "77", "-o", out_s, "--origin", ORIGIN,
        ],
        "no UAS 77 in the log",
    );
    fails(
        &["plan", log_s, "--graph", &g, "--uas", "1", "-o", out_s],
        "give --origin LON,LAT",
    );
    assert!(!out.exists());
    let other = graph_of(dir.path(), &CITY.replace("\"nx\": 40", "\"nx\": 44"), "u");
    fails(
        &[
            "plan", log_s, "--graph", &other, "--uas", "1", "-o", out_s, "--origin", ORIGIN,
        ],
        "not of this graph",
    );
    assert!(!out.exists());
    let f = log_doc.flights.iter().find(|f| !f.path.is_empty()).unwrap();
    let uas = f.uas.to_string();
    succeeds(&[
        "plan", log_s, "--graph", &g, "--uas", &uas, "-o", out_s, "--origin", ORIGIN,
    ]);
    let plan: serde_json::Value = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
    assert_eq!(
        (plan["fileType"].as_str(), plan["version"].as_i64()),
        (Some("Plan"), Some(1))
    );
    let items = plan["mission"]["items"].as_array().unwrap();
    let cmd = |i: usize| items[i]["command"].as_i64().unwrap();
    assert_eq!((cmd(0), cmd(items.len() - 1)), (22, 21));
    let path: Vec<u32> = f.path.iter().map(|&s| u32::from(s)).collect();
    assert_waypoints_in_path(&plan, &path, &g);
    let fences = plan["geoFence"]["polygons"].as_array().unwrap();
    assert!(fences.iter().any(|p| p["inclusion"] == true));
}

/// `intents`: every flight of a log as an F3548 operational intent. A graph without a
/// georeference and no `--origin`, a paper-motion log without `--dt-s`, or an epoch that
/// is not RFC 3339 is refused and leaves no file; otherwise one intent per flight served,
/// one volume per path segment (the test city's segments are in one part each), whose times
/// start at the allocation, at the given epoch plus steps times `--dt-s`.
#[test]
fn flights_become_f3548_operational_intents_with_one_volume_per_segment() {
    let dir = tempfile::tempdir().unwrap();
    let (g, log, log_doc) = simulated(dir.path(), 6, 200);
    let log_s = log.to_str().unwrap();
    let out = dir.path().join("intents.json");
    let out_s = out.to_str().unwrap();
    let base = [
        "intents",
        log_s,
        "--graph",
        &g,
        "-o",
        out_s,
        "--ground-w84-m",
        "-28",
    ];
    let with = |extra: &[&'static str]| -> Vec<&str> {
        base.iter().copied().chain(extra.iter().copied()).collect()
    };
    fails(
        &with(&["--epoch", "2026-12-16T12:00:00Z", "--dt-s", "2"]),
        "give --origin LON,LAT",
    );
    fails(
        &with(&[
            "--epoch",
            "2026-12-16T12:00:00Z",
            "--origin",
            "-74.01,40.70",
        ]),
        "give --dt-s",
    );
    fails(
        &with(&[
            "--epoch",
            "yesterday",
            "--dt-s",
            "2",
            "--origin",
            "-74.01,40.70",
        ]),
        "expected RFC 3339",
    );
    assert!(!out.exists());
    succeeds(&with(&[
        "--epoch",
        "2026-12-16T12:00:00Z",
        "--dt-s",
        "2",
        "--origin",
        ORIGIN,
    ]));
    let doc: serde_json::Value = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
    let served: Vec<_> = log_doc
        .flights
        .iter()
        .filter(|f| f.t_alloc.is_some())
        .collect();
    let intents = doc["intents"].as_array().unwrap();
    assert_eq!(intents.len(), served.len());
    let mut climbs = 0;
    for (f, i) in served.iter().zip(intents) {
        assert_eq!(i["uas"], f.uas);
        let oi = &i["operational_intent"];
        let distinct: std::collections::BTreeSet<_> = f.path.iter().collect();
        let vols = oi["details"]["volumes"].as_array().unwrap();
        assert_eq!(vols.len(), distinct.len(), "UAS {}", f.uas);
        let start = 2 * f.t_alloc.unwrap() as u64;
        let want = format!(
            "2026-12-16T12:{:02}:{:02}.000Z",
            start / 60 % 60,
            start % 60
        );
        assert!(start < 3600);
        assert_eq!(vols[0]["time_start"]["value"], want.as_str());
        assert_eq!(oi["reference"]["time_start"]["value"], want.as_str());
        let states: Vec<&str> = i["states"]
            .as_array()
            .unwrap()
            .iter()
            .map(|s| s["state"].as_str().unwrap())
            .collect();
        assert_eq!(states[0], "Accepted");
        assert_eq!(f.t_arrive.is_some(), states.last() == Some(&"Ended"));
        // The track the plan flies lies in the intent's volumes: every waypoint, and every
        // point of each climb between floors.
        let plan_out = dir.path().join(format!("{}.plan", f.uas));
        let uas = f.uas.to_string();
        succeeds(&[
            "plan",
            log_s,
            "--graph",
            &g,
            "--uas",
            &uas,
            "-o",
            plan_out.to_str().unwrap(),
            "--origin",
            ORIGIN,
        ]);
        let plan: serde_json::Value =
            serde_json::from_slice(&std::fs::read(&plan_out).unwrap()).unwrap();
        climbs += assert_track_in_volumes(&plan, vols, -28.0);
    }
    assert!(
        climbs > 0,
        "no flight changed floor: the climbs went unchecked"
    );
}

/// Whether (`lng`, `lat`) is inside the F3548 polygon `vertices` (even-odd rule).
fn in_polygon(vertices: &[serde_json::Value], lng: f64, lat: f64) -> bool {
    let v: Vec<(f64, f64)> = vertices
        .iter()
        .map(|p| (p["lng"].as_f64().unwrap(), p["lat"].as_f64().unwrap()))
        .collect();
    let mut inside = false;
    for i in 0..v.len() {
        let (a, b) = (v[i], v[(i + 1) % v.len()]);
        if (a.1 > lat) != (b.1 > lat) && lng < a.0 + (lat - a.1) / (b.1 - a.1) * (b.0 - a.0) {
            inside = !inside;
        }
    }
    inside
}

/// Asserts that the waypoints of `plan` between its take-off and its landing, and the climbs
/// between them (points a quarter of the way apart), lie in one of `volumes` (altitudes
/// above the ground, `ground_w84_m` below the ellipsoid's zero).
fn assert_track_in_volumes(
    plan: &serde_json::Value,
    volumes: &[serde_json::Value],
    ground: f64,
) -> usize {
    let items = plan["mission"]["items"].as_array().unwrap();
    let at = |it: &serde_json::Value| {
        let p = it["params"].as_array().unwrap();
        (
            p[4].as_f64().unwrap(),
            p[5].as_f64().unwrap(),
            p[6].as_f64().unwrap(),
        )
    };
    let inside = |(lat, lng, alt): (f64, f64, f64)| {
        volumes.iter().any(|v| {
            let vol = &v["volume"];
            let (lo, hi) = (
                vol["altitude_lower"]["value"].as_f64().unwrap() - ground,
                vol["altitude_upper"]["value"].as_f64().unwrap() - ground,
            );
            (lo..=hi).contains(&alt)
                && in_polygon(
                    vol["outline_polygon"]["vertices"].as_array().unwrap(),
                    lng,
                    lat,
                )
        })
    };
    let track: Vec<_> = items[1..items.len() - 1].iter().map(at).collect();
    let mut climbs = 0;
    for (i, &p) in track.iter().enumerate() {
        assert!(inside(p), "waypoint {i} {p:?} lies in no volume");
        if let Some(&q) = track.get(i + 1) {
            if (p.0, p.1) == (q.0, q.1) && p.2 != q.2 {
                climbs += 1;
                for k in 1..4 {
                    let alt = p.2 + (q.2 - p.2) * f64::from(k) / 4.0;
                    assert!(
                        inside((p.0, p.1, alt)),
                        "the climb after waypoint {i} at {alt} m"
                    );
                }
            }
        }
    }
    climbs
}

/// `mission upload`: a plan that is not one, or holds an item it cannot send, is named by
/// its field before anything is opened; nobody at the address is a clear error, not a hang.
#[test]
fn mission_upload_names_bad_plans_and_a_missing_vehicle() {
    let dir = tempfile::tempdir().unwrap();
    let item = r#"{"type": "SimpleItem", "command": 16, "frame": 3, "autoContinue": true,
        "params": [0, 0, 0, null, 40.7, -74.0, 25]}"#;
    let plan = |items: &str| {
        format!(
            r#"{{"fileType": "Plan", "version": 1, "mission": {{"version": 2, "items": [{items}]}}}}"#
        )
    };
    let addr = "udpout:127.0.0.1:9";
    for (text, want) in [
        ("{}".to_string(), "fileType: expected \"Plan\""),
        (
            plan(item).replace("\"version\": 1,", "\"version\": 99,"),
            "x.plan: version: 99: expected 1",
        ),
        (
            plan(item).replace("\"version\": 2,", "\"version\": 1,"),
            "x.plan: mission.version: 1: expected 2",
        ),
        // A MISSION_COUNT of 0 would erase the vehicle's mission, and report success.
        (plan(""), "x.plan: mission.items: no items"),
        (
            plan(&format!("{item}, {}", item.replace(", 25]", ", 1e30]"))),
            "x.plan: mission.items[1].params[6]: 1e+30: altitude outside -500 to 10000 m",
        ),
        (
            plan(&item.replace(", 25]", ", -1e6]")),
            "x.plan: mission.items[0].params[6]: -1000000.0: altitude outside -500 to 10000 m",
        ),
        (
            plan(&format!(r#"{item}, {{"type": "ComplexItem"}}"#)),
            "mission.items[1].type",
        ),
        (
            plan(&item.replace("40.7", "97.0")),
            "mission.items[0].params[4]: 97: outside +-90 degrees",
        ),
        (
            plan(&item.replace("\"command\": 16", "\"command\": 99999")),
            "mission.items[0].command: expected a MAV_CMD number",
        ),
    ] {
        let p = write(dir.path(), "x.plan", &text);
        fails(
            &["mission", "upload", "--mavlink", addr, "--plan", &p],
            want,
        );
    }
    let p = write(dir.path(), "ok.plan", &plan(item));
    fails(
        &[
            "mission",
            "upload",
            "--mavlink",
            "tcp:1.2.3.4",
            "--plan",
            &p,
        ],
        "expected udpout:HOST:PORT",
    );
    // Not a raw `Os { code: 22 ... }` from the socket: the address is checked up front.
    fails(
        &[
            "mission",
            "upload",
            "--mavlink",
            "udpout:127.0.0.1:0",
            "--plan",
            &p,
        ],
        "--mavlink \"udpout:127.0.0.1:0\": port 0: expected 1 to 65535",
    );
    fails(
        &[
            "mission",
            "upload",
            "--mavlink",
            addr,
            "--plan",
            &p,
            "--wait-s",
            "0.5",
        ],
        "no vehicle HEARTBEAT in 0.5 s",
    );
}

/// `plan --link`: from a live ground station, the path of the Allocated reply to a submit
/// (here the simulated one, on the graph): the same path `link submit` is given, one
/// waypoint per segment, each inside its segment. A UAS it holds no flight of is refused.
#[test]
fn a_live_links_allocated_reply_becomes_a_plan() {
    let dir = tempfile::tempdir().unwrap();
    let (g, _, log_doc) = simulated(dir.path(), 3, 50);
    let f = log_doc.flights.iter().find(|f| !f.path.is_empty()).unwrap();
    let (start, goal) = (f.start.to_string(), f.goal.to_string());
    let reply = succeeds(&[
        "link", "--link", "sim", "--graph", &g, "submit", "--uas", "5", "--start", &start,
        "--goal", &goal,
    ]);
    let last: serde_json::Value = serde_json::from_str(reply.lines().last().unwrap()).unwrap();
    let path: Vec<u32> = last["reply"]["Allocated"]["path"]
        .as_array()
        .unwrap_or_else(|| panic!("{reply}"))
        .iter()
        .map(|v| v.as_u64().unwrap() as u32)
        .collect();
    let out = dir.path().join("5.plan");
    let out_s = out.to_str().unwrap();
    fails(
        &[
            "plan", "--link", "sim", "--graph", &g, "--uas", "5", "-o", out_s, "--origin", ORIGIN,
        ],
        "UAS 5",
    );
    assert!(!out.exists());
    let pair = format!("{start},{goal}");
    succeeds(&[
        "plan", "--link", "sim", "--graph", &g, "--submit", &pair, "--uas", "5", "-o", out_s,
        "--origin", ORIGIN,
    ]);
    let plan: serde_json::Value = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
    assert_waypoints_in_path(&plan, &path, &g);
}

/// `--key-file`: a run signed with a key decides as an unsigned one; a file that is not a key
/// is named, with what is wrong, and its text is never printed.
#[test]
fn a_signing_key_file_signs_the_run_and_a_bad_one_is_named_not_printed() {
    let dir = tempfile::tempdir().unwrap();
    let g = graph_of(dir.path(), CITY, "t");
    let key = write(
        dir.path(),
        "k.hex",
        "00112233445566778899aabbccddeeff00112233445566778899aabbccddeeff\n",
    );
    let plain = succeeds(&["simulate", &g, "--uas", "6", "--steps", "100"]);
    let signed = succeeds(&[
        "simulate",
        &g,
        "--uas",
        "6",
        "--steps",
        "100",
        "--key-file",
        &key,
    ]);
    // The tables are the same; the byte counts differ by the signatures.
    fn table(s: &str) -> Vec<&str> {
        s.lines().take_while(|l| !l.starts_with("link ")).collect()
    }
    assert_eq!(table(&signed), table(&plain));
    let secret = "s3cr3t-s3cr3t-not-hex";
    let bad = write(dir.path(), "bad.hex", secret);
    let out = host_tools()
        .args(["simulate", &g, "--key-file", &bad])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("bad.hex: not a signing key: expected 64 hexadecimal digits"),
        "{err}"
    );
    assert!(!err.contains(secret), "{err}");
}

/// Every file a command reads is bounded by what its format allows: a file that never ends
/// (`/dev/zero`) fails at the limit, naming the file, what it should be and the limit,
/// instead of growing until the machine runs out of memory (`plan /dev/zero` reached 11 GB).
#[test]
fn an_endless_input_fails_at_its_formats_limit_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let g = graph_of(dir.path(), CITY, "t");
    let out = dir.path().join("out");
    let o = out.to_str().unwrap();
    let z = "/dev/zero";
    let limit = |what: &str, n: u64| format!("{z}: the {what} is larger than {n} bytes");
    use host_tools::input::limits;
    fails(
        &["plan", z, "--graph", &g, "--uas", "1", "-o", o],
        &limit("log", limits::LOG),
    );
    fails(
        &["build-graph", z, "-o", o],
        &limit("city file", limits::CITY),
    );
    fails(&["inspect", z], &limit("graph", limits::GRAPH));
    fails(
        &["simulate", &g, "--key-file", z],
        &limit("key file", limits::KEY),
    );
    fails(
        &["link", "--graph", &g, "--file", z],
        &limit("command file", limits::COMMANDS),
    );
    fails(
        &["simulate", &g, "--requests", z],
        &limit("requests file", limits::REQUESTS),
    );
    // A regular file's size is known: one over the limit is refused before it is read.
    let big = dir.path().join("big.hex");
    std::fs::File::create(&big)
        .unwrap()
        .set_len(limits::KEY + 1)
        .unwrap();
    fails(
        &["simulate", &g, "--key-file", big.to_str().unwrap()],
        "big.hex: the key file is larger than 4096 bytes",
    );
    assert!(!out.exists());
}

/// Two outputs of one command on one file are refused, whatever path names it, before
/// anything is written: `export --json X --geojson X` wrote the GeoJSON over the JSON and
/// exited 0. So are outputs over inputs the command reads (a journal over the key file).
#[test]
fn two_outputs_of_one_command_on_one_file_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let g = graph_of(dir.path(), CITY, "t");
    let x = dir.path().join("x.json");
    let xs = x.to_str().unwrap();
    let dotted = dir.path().join(".").join("x.json");
    let ds = dotted.to_str().unwrap();
    let want = "--geojson is the same file as --json";
    fails(
        &[
            "export",
            &g,
            "--json",
            xs,
            "--geojson",
            xs,
            "--origin",
            ORIGIN,
        ],
        want,
    );
    fails(
        &[
            "export",
            &g,
            "--json",
            xs,
            "--geojson",
            ds,
            "--origin",
            ORIGIN,
        ],
        want,
    );
    assert!(!x.exists());
    // An existing file, named once through a link.
    std::fs::write(&x, b"mine").unwrap();
    let link = dir.path().join("link.json");
    std::os::unix::fs::symlink(&x, &link).unwrap();
    let ls = link.to_str().unwrap();
    fails(
        &[
            "export",
            &g,
            "--json",
            xs,
            "--geojson",
            ls,
            "--origin",
            ORIGIN,
        ],
        want,
    );
    fails(
        &["simulate", &g, "--log", ls, "--journal", xs],
        "--log is the same file as --journal",
    );
    assert_eq!(std::fs::read(&x).unwrap(), b"mine");
    let key = write(
        dir.path(),
        "k.hex",
        "00112233445566778899aabbccddeeff00112233445566778899aabbccddeeff\n",
    );
    fails(
        &["simulate", &g, "--key-file", &key, "--journal", &key],
        "is the key file",
    );
    fails(
        &["simulate", &g, "--key-file", &key, "--log", &key],
        "is the key file",
    );
}

/// `intents`' times must be writable and every volume last: an epoch so late that the run
/// ends past year 9999 panicked inside the RFC 3339 formatter, and a step of a microsecond
/// gave every volume `time_end == time_start`. Both are refused naming the option.
#[test]
fn intents_refuse_an_epoch_the_run_outlasts_and_a_step_below_the_resolution() {
    let dir = tempfile::tempdir().unwrap();
    let (g, log, _) = simulated(dir.path(), 6, 200);
    let out = dir.path().join("intents.json");
    let run = |epoch: &str, dt: &str| {
        vec![
            "intents".to_string(),
            log.to_str().unwrap().to_string(),
            "--graph".into(),
            g.clone(),
            "-o".into(),
            out.to_str().unwrap().to_string(),
            "--ground-w84-m".into(),
            "-28".into(),
            "--origin".into(),
            ORIGIN.into(),
            "--epoch".into(),
            epoch.into(),
            "--dt-s".into(),
            dt.into(),
        ]
    };
    fn args(v: &[String]) -> Vec<&str> {
        v.iter().map(String::as_str).collect()
    }
    let late = run("9999-12-31T23:59:00Z", "2");
    fails(
        &args(&late),
        "--epoch 9999-12-31T23:59:00Z: the run lasts 400.000 s after it, past 9999-12-31T23:59:59.999Z",
    );
    for dt in ["0.000001", "0.0015", "0", "-2", "nan", "1e9"] {
        fails(
            &args(&run("2026-12-16T12:00:00Z", dt)),
            &format!(
                "'--dt-s <DT_S>': {dt}: expected seconds a step, a whole number of milliseconds"
            ),
        );
    }
    assert!(!out.exists());
    // At the resolution itself every volume still ends after it starts.
    succeeds(&args(&run("2026-12-16T12:00:00Z", "0.001")));
    let doc: serde_json::Value = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
    let mut volumes = 0;
    for i in doc["intents"].as_array().unwrap() {
        for v in i["operational_intent"]["details"]["volumes"]
            .as_array()
            .unwrap()
        {
            volumes += 1;
            assert!(
                v["time_start"]["value"].as_str() < v["time_end"]["value"].as_str(),
                "{v}"
            );
        }
    }
    assert!(volumes > 0);
}

/// A number a user types is checked by its option, whatever else the command does: `bench
/// policy --headway 429496730` wrapped to 4 ticks and still reported no flights closer than
/// the headway; `simulate --reservation time-windows` took a NaN or negative
/// `--speed-jitter` and a NaN `--fault-rate` that whole-path runs refuse.
#[test]
fn numbers_are_checked_by_their_options_not_by_one_policy() {
    let dir = tempfile::tempdir().unwrap();
    let g = graph_of(dir.path(), CITY, "t");
    for h in ["429496730", "0", "601"] {
        fails(
            &["bench", "policy", &g, "--headway", h, "--hours", "0.01"],
            &format!("invalid value '{h}' for '--headway <HEADWAY>': {h} is not in 1..=600"),
        );
    }
    fails(
        &["bench", "policy", &g, "--hours", "1e9", "--demand", "1e-6"],
        "--hours 1000000000: 3600000000000 steps of a second, more than the 10000000",
    );
    for (opt, v) in [
        ("--hours", "nan"),
        ("--demand", "600,-1"),
        ("--demand", "inf"),
    ] {
        fails(
            &["bench", "policy", &g, opt, v],
            "expected a finite number above 0",
        );
    }
    let tw = ["--reservation", "time-windows", "--motion", "physical"];
    for (opt, v) in [
        ("--speed-jitter", "nan"),
        ("--speed-jitter", "-1"),
        ("--fault-rate", "nan"),
        ("--late-rate", "nan"),
        ("--late-rate", "1"),
    ] {
        let mut args = vec!["simulate", &g, opt, v];
        fails(&args, "expected a number p with 0 <= p < 1");
        args.extend(tw);
        fails(&args, "expected a number p with 0 <= p < 1");
    }
    fails(
        &["simulate", &g, "--headway-steps", "601"],
        "601 is not in 1..=600",
    );
    // Heights of a storey or of a building without one: positive.
    let geo = write(
        dir.path(),
        "b.geojson",
        &format!(
            r#"{{"type":"FeatureCollection","features":[{}]}}"#,
            feature(-74.0, 40.70, r#"{"levels":3}"#)
        ),
    );
    let out = dir.path().join("c.json");
    let o = out.to_str().unwrap();
    fails(
        &["import-geojson", &geo, "-o", o, "--level-height-m=-1"],
        "--level-height-m: expected a positive number of metres, got -1",
    );
    fails(
        &["import-geojson", &geo, "-o", o, "--default-height-m=0"],
        "--default-height-m: expected a positive number of metres, got 0",
    );
    assert!(!out.exists());
}

/// A grid placed across the antimeridian is refused naming the option: `export
/// --origin=179.999,0` wrote rings from +179.99 to -179.99, drawn round the globe. `plan`
/// and `intents` place the grid the same way.
#[test]
fn a_grid_across_the_antimeridian_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let (g, log, log_doc) = simulated(dir.path(), 6, 200);
    let out = dir.path().join("t.geojson");
    let o = out.to_str().unwrap();
    let want = "--origin 179.999,0: the grid (200 x 180 m) reaches across the antimeridian";
    fails(&["export", &g, "--geojson", o, "--origin=179.999,0"], want);
    let f = log_doc.flights.iter().find(|f| !f.path.is_empty()).unwrap();
    let uas = f.uas.to_string();
    let l = log.to_str().unwrap();
    fails(
        &[
            "plan",
            l,
            "--graph",
            &g,
            "--uas",
            &uas,
            "-o",
            o,
            "--origin=179.999,0",
        ],
        want,
    );
    assert!(!out.exists());
    // West of it, all in the western hemisphere, is fine.
    succeeds(&["export", &g, "--geojson", o, "--origin=-179.999,0"]);
}

/// The city's georeference and rotation are checked when it is read, naming the field: a
/// `grid.rotation_deg` of 1e300 failed only after the whole build, and a projection centre
/// 60 degrees from the grid origin was accepted (the projection is a local one).
#[test]
fn a_citys_georeference_and_rotation_are_checked_up_front() {
    let dir = tempfile::tempdir().unwrap();
    let geo = |clon: f64, clat: f64| {
        CITY.replace(
            "\"name\": \"t\",",
            &format!(
                r#""name": "t", "geo": {{"projection": "tmerc", "centre_lon": {clon}, "centre_lat": {clat}, "origin_lon": -74.01, "origin_lat": 40.70}},"#
            ),
        )
    };
    let cases = [
        (
            CITY.replace("\"cell_m\": 5.0 }", "\"cell_m\": 5.0, \"rotation_deg\": 1e300 }"),
            "grid.rotation_deg: expected degrees within +-360, got 1000000000000000000",
        ),
        (
            geo(-14.01, 40.70),
            "geo.centre_lon: the projection's centre (-14.01, 40.7) is 44.6 degrees from the grid origin",
        ),
        (
            geo(-74.01, -19.3),
            "geo.centre_lat: the projection's centre (-74.01, -19.3) is 60.0 degrees from the grid origin (-74.01, 40.7): expected at most 10 degrees",
        ),
    ];
    for (i, (text, want)) in cases.iter().enumerate() {
        assert_ne!(text, CITY);
        let city = write(dir.path(), &format!("g{i}.json"), text);
        let out = dir.path().join(format!("g{i}.bin"));
        let o = run_bounded(
            &["build-graph", &city, "-o", out.to_str().unwrap()],
            Duration::from_secs(60),
        );
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains(want), "{want}: {err}");
        assert!(!out.exists());
    }
    // A centre beside the origin, as import-geojson writes it, builds.
    let city = write(dir.path(), "near.json", &geo(-74.009, 40.701));
    let out = dir.path().join("near.bin");
    succeeds(&["build-graph", &city, "-o", out.to_str().unwrap()]);
}

/// A time-windows log given to `plan` said ``missing field `start` at ... column 971``: the
/// plan of a flight reserving in time is its path as well, so `plan` reads it; `render`,
/// which draws whole-path runs, says what the file is.
#[test]
fn a_time_windows_log_is_planned_or_named_as_what_it_is() {
    let dir = tempfile::tempdir().unwrap();
    let g = graph_of(dir.path(), CITY, "t");
    let log = dir.path().join("tw.json");
    let l = log.to_str().unwrap();
    succeeds(&[
        "simulate",
        &g,
        "--uas",
        "6",
        "--steps",
        "200",
        "--reservation",
        "time-windows",
        "--motion",
        "physical",
        "--log",
        l,
    ]);
    let doc: host_tools::policy_comparison::TimedLog =
        serde_json::from_slice(&std::fs::read(&log).unwrap()).unwrap();
    let f = doc.flights.first().expect("a flight allocated");
    let out = dir.path().join("tw.plan");
    let o = out.to_str().unwrap();
    fails(
        &[
            "plan", l, "--graph", &g, "--uas", "77", "-o", o, "--origin", ORIGIN,
        ],
        "no UAS 77 among the log's",
    );
    let uas = f.uas.to_string();
    succeeds(&[
        "plan", l, "--graph", &g, "--uas", &uas, "-o", o, "--origin", ORIGIN,
    ]);
    let plan: serde_json::Value = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
    let path: Vec<u32> = f.path.iter().map(|&s| u32::from(s)).collect();
    assert_waypoints_in_path(&plan, &path, &g);
    assert_eq!(plan["mission"]["cruiseSpeed"], 10.0);
    let png = dir.path().join("p.png");
    fails(
        &["render", &g, "--log", l, "--at", "5", "-o", png.to_str().unwrap()],
        "tw.json: a time-windows log (simulate --reservation time-windows): this reads the logs of whole-path runs",
    );
}

/// `plan LOG --submit A,B` ignored `--submit` (it needs `--link`): refused by clap.
#[test]
fn plan_refuses_submit_without_a_link() {
    let dir = tempfile::tempdir().unwrap();
    let (g, log, _) = simulated(dir.path(), 3, 50);
    let out = dir.path().join("x.plan");
    fails(
        &[
            "plan",
            log.to_str().unwrap(),
            "--submit",
            "1,2",
            "--graph",
            &g,
            "--uas",
            "1",
            "-o",
            out.to_str().unwrap(),
            "--origin",
            ORIGIN,
        ],
        "the argument '[LOG]' cannot be used with '--submit <SUBMIT>'",
    );
    assert!(!out.exists());
}

/// With no route pairs to measure, `inspect` printed "detour median 0.00": it says there
/// were none.
#[test]
fn inspect_says_when_there_are_no_route_pairs() {
    let dir = tempfile::tempdir().unwrap();
    let one = graph_of(
        dir.path(),
        &CITY.replace("\"count\": 2", "\"count\": 1"),
        "one",
    );
    let s = succeeds(&["inspect", &one]);
    assert!(s.contains("routes: no pairs at least 100 m apart"), "{s}");
    assert!(!s.contains("median 0.00"), "{s}");
}

/// A solver tolerance of NaN ran `bench laplace` to its iteration cap and failed `bench
/// build` after the solve: refused by the option, like build-graph's.
#[test]
fn a_tolerance_is_checked_by_its_option() {
    for words in [
        &["bench", "laplace", "--size", "64", "--tol", "nan"][..],
        &["bench", "build", "city.json", "--tol", "nan"],
        &["build-graph", "city.json", "--tol", "nan"],
        &["build-graph", "city.json", "--tol", "-1"],
    ] {
        fails(words, "expected a relative residual r with 0 < r < 1");
    }
}

/// build-graph's graph and its `--psi-dir` fields must not land on one file, checked before
/// the build; `bench policy --plot` must not overwrite the graph it reads.
#[test]
fn build_graph_and_bench_outputs_do_not_overwrite_each_other_or_inputs() {
    let dir = tempfile::tempdir().unwrap();
    let city = write(dir.path(), "c.json", CITY);
    let psi = dir.path().join("psi");
    let out = psi.join("floor-1-psi.npy");
    fails(
        &[
            "build-graph",
            &city,
            "-o",
            out.to_str().unwrap(),
            "--psi-dir",
            psi.to_str().unwrap(),
        ],
        "floor-1-psi.npy: --psi-dir is the same file as -o",
    );
    assert!(!out.exists());
    let g = graph_of(dir.path(), CITY, "t");
    let before = std::fs::read(&g).unwrap();
    fails(
        &["bench", "policy", &g, "--hours", "0.01", "--plot", &g],
        "is the graph file",
    );
    assert_eq!(std::fs::read(&g).unwrap(), before);
}
