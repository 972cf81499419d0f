//! build-graph refuses a graph the firmware cannot hold, naming the limit, and writes nothing.

use std::path::Path;

use host_tools::cmd::build_graph::{run, Fit, Options};

fn build(fit: Fit, out: &Path) -> Result<host_tools::cmd::build_graph::Outcome, String> {
    run(&Options {
        city: Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/paper-91.json"),
        out: out.to_path_buf(),
        psi_dir: None,
        solve: Default::default(),
        fit,
    })
    .map_err(|e| format!("{e:#}"))
}

#[test]
fn a_graph_beyond_the_firmware_fails_naming_the_capacity() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("g.bin");
    let e = format!(
        "{:#}",
        build(
            Fit {
                segments: 1000,
                flash_bytes: 0
            },
            &out
        )
        .err()
        .unwrap()
    );
    assert!(
        e.contains("2529 segments, the firmware's supervisor holds 1000 (SEGS)"),
        "{e}"
    );
    assert!(e.contains("raise SEGS"), "{e}");
    assert!(!out.exists());
    let e = format!(
        "{:#}",
        build(
            Fit {
                segments: 0,
                flash_bytes: 100_000
            },
            &out
        )
        .err()
        .unwrap()
    );
    assert!(
        e.contains("graph.bin is 413916 bytes") && e.contains("--firmware-flash"),
        "{e}"
    );
    assert!(!out.exists());
    let o = build(Fit::default(), &out).unwrap();
    assert!(
        o.report.contains("firmware: 2529 segments of 16384 (SEGS)"),
        "{}",
        o.report
    );
    assert!(out.exists());
}
