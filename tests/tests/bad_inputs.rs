//! Malformed cities and corrupted graphs: each gets a clear error naming the file, the field
//! and what was expected; no command panics or leaves an output file behind.

use std::path::{Path, PathBuf};

use host_tools::cmd::build_graph::{run, Options};
use host_tools::generate::laplace::SolveOptions;
use host_tools::quality::HopCost;

const VALID: &str = r#"{ "format": 1, "name": "t",
  "grid": { "nx": 24, "ny": 20, "cell_m": 5.0 },
  "floors": { "count": 2, "first_altitude_m": 12.5, "spacing_m": 12.5, "first_direction": "x" },
  "skyroads": { "psi_min": 0.0, "psi_max": 1.0, "min_width_m": 10.0, "segment_length_m": 25.0, "clearance_m": 2.5 },
  "buildings": [ { "footprint": [[40, 40], [60, 40], [60, 60], [40, 60]], "height_m": 30.0 } ] }"#;

fn try_build(dir: &Path, text: &str) -> (Result<(), String>, PathBuf) {
    let city = dir.join("city.json");
    std::fs::write(&city, text).unwrap();
    let out = dir.join("graph.bin");
    let psi = dir.join("psi");
    let r = run(&Options {
        city,
        out: out.clone(),
        psi_dir: Some(psi),
        solve: SolveOptions::default(),
        fit: Default::default(),
        landmarks: None,
    })
    .map(|_| ())
    .map_err(|e| format!("{e:#}"));
    (r, out)
}

/// `(what is wrong, edit of the valid city, text the error must contain)`.
fn cases() -> Vec<(&'static str, String, &'static str)> {
    let v = VALID.to_string();
    vec![
        ("empty file", String::new(), "file is empty, expected a JSON object"),
        ("not JSON", "buildings: none".into(), "city.json:1:1: expected value"),
        ("truncated", v[..v.len() / 2].into(), "EOF while parsing"),
        ("wrong type", v.replace("\"nx\": 24", "\"nx\": \"24\""), "city.json:2:22: grid.nx: invalid type: string \"24\", expected u32"),
        ("missing field", v.replace(", \"cell_m\": 5.0", ""), "grid: missing field `cell_m`"),
        ("unknown field (typo)", v.replace("\"height_m\"", "\"hieght_m\""), "buildings[0].hieght_m: unknown field `hieght_m`"),
        ("negative size", v.replace("\"cell_m\": 5.0", "\"cell_m\": -5.0"), "grid.cell_m: expected a positive number, got -5"),
        ("zero height", v.replace("\"height_m\": 30.0", "\"height_m\": 0"), "buildings[0].height_m: expected a positive number, got 0"),
        ("infinite number", v.replace("\"spacing_m\": 12.5", "\"spacing_m\": 1e999"), "floors.spacing_m: number out of range"),
        ("NaN literal", v.replace("\"psi_min\": 0.0", "\"psi_min\": NaN"), "skyroads.psi_min: expected value"),
        ("two-point polygon", v.replace("[[40, 40], [60, 40], [60, 60], [40, 60]]", "[[40, 40], [60, 40]]"), "buildings[0].footprint: polygon needs at least 3 points, got 2"),
        ("self-intersecting polygon", v.replace("[[40, 40], [60, 40], [60, 60], [40, 60]]", "[[40, 40], [60, 60], [60, 40], [40, 60]]"), "buildings[0].footprint: invalid polygon"),
        ("footprint outside the grid", v.replace("[[40, 40], [60, 40], [60, 60], [40, 60]]", "[[400, 40], [460, 40], [460, 60], [400, 60]]"), "buildings[0].footprint: footprint [400, 460] x [40, 60] m lies outside the grid [0, 120] x [0, 100] m"),
        ("absurdly large grid", v.replace("\"nx\": 24, \"ny\": 20", "\"nx\": 16000, \"ny\": 16000"), "grid: 16000 x 16000 cells x 2 floors = 512000000 cells exceeds the limit"),
        ("side too large", v.replace("\"nx\": 24", "\"nx\": 100000"), "grid.nx: expected 3..=16384 cells, got 100000"),
        ("zero floors", v.replace("\"count\": 2", "\"count\": 0"), "floors.count: expected 1..=64 floors, got 0"),
        ("inverted psi", v.replace("\"psi_max\": 1.0", "\"psi_max\": -1.0"), "skyroads.psi_max: psi_max (-1) must be greater than psi_min (0)"),
        ("unknown format version", v.replace("\"format\": 1", "\"format\": 2"), "format: unsupported city format 2 (this build reads format 1)"),
        ("min width larger than the domain", v.replace("\"min_width_m\": 10.0", "\"min_width_m\": 80.0"), "skyroads.min_width_m: min_width_m (80) leaves no room for two skyroads"),
        ("unknown direction", v.replace("\"first_direction\": \"x\"", "\"first_direction\": \"z\""), "floors.first_direction: unknown variant `z`, expected `x` or `y`"),
        ("trailing garbage", format!("{v} {{}}"), "trailing characters after the city object"),
        ("lanes narrower than a skyroad", v.replace("\"clearance_m\": 2.5", "\"clearance_m\": 2.5, \"lane_width_m\": 8.0"), "skyroads.lane_width_m: lane_width_m (8) must be at least min_width_m (10)"),
        ("zone lattice beyond a minimum width's move", v.replace("\"clearance_m\": 2.5", "\"clearance_m\": 2.5, \"zone_lattice\": 3"), "skyroads.zone_lattice: zone_lattice (3) must be at most 2 minimum widths"),
        ("negative zone lattice", v.replace("\"clearance_m\": 2.5", "\"clearance_m\": 2.5, \"zone_lattice\": -1"), "skyroads.zone_lattice: expected"),
        ("lane width not a number", v.replace("\"clearance_m\": 2.5", "\"clearance_m\": 2.5, \"lane_width_m\": \"wide\""), "skyroads.lane_width_m"),
        ("segment shorter than a cell", v.replace("\"segment_length_m\": 25.0", "\"segment_length_m\": 1.0"), "skyroads.segment_length_m: segment_length_m (1) must be at least one cell (5 m)"),
        ("no-fly ceiling below floor", v.replace("\"buildings\": [", "\"no_fly\": [ { \"footprint\": [[5, 5], [20, 5], [20, 20]], \"floor_m\": 30, \"ceiling_m\": 10 } ], \"buildings\": ["), "no_fly[0].ceiling_m: ceiling_m (10) is below floor_m (30)"),
    ]
}

#[test]
fn malformed_cities_get_named_errors_and_no_output() {
    let cases = cases();
    assert!(cases.len() >= 15);
    for (what, text, want) in cases {
        let dir = tempfile::tempdir().unwrap();
        let (r, out) = try_build(dir.path(), &text);
        let err = r.expect_err(what);
        assert!(
            err.contains(want),
            "{what}: error {err:?} does not contain {want:?}"
        );
        assert!(
            err.contains("city.json"),
            "{what}: error {err:?} does not name the file"
        );
        assert!(!out.exists(), "{what}: output left behind");
        // Nothing else either: no temporary files, no psi directory content.
        let left: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .filter(|n| n != "city.json")
            .collect();
        assert!(left.is_empty(), "{what}: left {left:?}");
    }
}

#[test]
fn the_valid_city_builds_and_writes_every_output() {
    let dir = tempfile::tempdir().unwrap();
    let (r, out) = try_build(dir.path(), VALID);
    r.unwrap();
    assert!(out.exists());
    for h in 1..=2 {
        let psi = std::fs::read(dir.path().join(format!("psi/floor-{h}-psi.npy"))).unwrap();
        let npy = npyz::NpyFile::new(&psi[..]).unwrap();
        assert_eq!(npy.shape(), &[20, 24]);
        assert_eq!(npy.dtype(), npyz::DType::Plain("<f8".parse().unwrap()));
        let values: Vec<f64> = npy.into_vec().unwrap();
        // [iy, ix] order: row 0 is the psi_min side of floor 1 (along x), so 0 there.
        assert!(h != 1 || values[..24].iter().all(|&v| v.abs() < 1e-12));
        let ko = std::fs::read(dir.path().join(format!("psi/floor-{h}-keepout.npy"))).unwrap();
        let npy = npyz::NpyFile::new(&ko[..]).unwrap();
        assert_eq!(npy.dtype(), npyz::DType::Plain("<i4".parse().unwrap()));
        let zones: Vec<i32> = npy.into_vec().unwrap();
        // The building (40-60 m, grown by 2.5 m + half a cell diagonal) covers cell (10, 10).
        assert_eq!(zones[10 * 24 + 10], 1, "floor {h}");
        assert_eq!(zones[0], 0);
    }
}

#[test]
fn a_failing_build_keeps_an_existing_output_intact() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("graph.bin");
    std::fs::write(&out, b"previous graph").unwrap();
    let (r, _) = try_build(dir.path(), "{");
    assert!(r.is_err());
    assert_eq!(std::fs::read(&out).unwrap(), b"previous graph");
}

#[test]
fn inspect_rejects_bad_blobs_with_named_errors() {
    let dir = tempfile::tempdir().unwrap();
    let (r, out) = try_build(dir.path(), VALID);
    r.unwrap();
    let good = std::fs::read(&out).unwrap();
    let bad = dir.path().join("bad.bin");
    let cases: Vec<(Vec<u8>, &str)> = vec![
        (good[..good.len() - 1].to_vec(), "truncated graph"),
        (
            [
                b"NOTAGRAPH and more bytes to pass the header length check".as_slice(),
                &[b'.'; 64],
            ]
            .concat(),
            "not a skyroad graph",
        ),
        (
            {
                let mut b = good.clone();
                b[8] = 8;
                b
            },
            "graph format version 8 is not supported",
        ),
        (
            {
                let mut b = good.clone();
                let last = b.len() - 1;
                b[last] ^= 0x40;
                b
            },
            "graph CRC mismatch",
        ),
    ];
    for (bytes, want) in cases {
        std::fs::write(&bad, &bytes).unwrap();
        let e = host_tools::cmd::inspect::run(&bad, None, true, HopCost::Centre)
            .unwrap_err()
            .to_string();
        assert!(e.contains("bad.bin") && e.contains(want), "{e}");
    }
    let missing =
        host_tools::cmd::inspect::run(&dir.path().join("none.bin"), None, false, HopCost::Centre)
            .unwrap_err();
    assert!(missing.to_string().contains("none.bin: cannot read"));
}
