//! build-graph refuses a graph the firmware cannot hold, naming the limit, and writes nothing.

use std::path::Path;

use host_tools::cmd::build_graph::{run, Fit, Options};

fn build(fit: Fit, out: &Path) -> Result<host_tools::cmd::build_graph::Outcome, String> {
    build_with(
        fit,
        out,
        Some(host_tools::generate::landmarks::DEFAULT_LANDMARKS),
    )
}

/// `landmarks: None` lets the build choose as many as fit the flash.
fn build_with(
    fit: Fit,
    out: &Path,
    landmarks: Option<usize>,
) -> Result<host_tools::cmd::build_graph::Outcome, String> {
    run(&Options {
        city: Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/paper-91.json"),
        out: out.to_path_buf(),
        psi_dir: None,
        solve: Default::default(),
        fit,
        landmarks,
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
    let holds = e
        .find(" segments, the firmware's supervisor holds 1000 (SEGS)")
        .unwrap_or_else(|| panic!("{e}"));
    let count: usize = e[..holds]
        .rsplit(' ')
        .next()
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("{e}"));
    assert!(count > 1000, "{e}");
    assert!(e.contains("raise SEGS"), "{e}");
    // The suggested length does fit.
    let at = e.find("about ").unwrap() + 6;
    let suggest: f64 = e[at..].split(' ').next().unwrap().parse().unwrap();
    let mut city: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/paper-91.json"),
        )
        .unwrap(),
    )
    .unwrap();
    city["skyroads"]["segment_length_m"] = suggest.into();
    let longer = dir.path().join("longer.json");
    std::fs::write(&longer, city.to_string()).unwrap();
    let o = run(&Options {
        city: longer,
        out: dir.path().join("longer.bin"),
        psi_dir: None,
        solve: Default::default(),
        fit: Fit {
            segments: 1000,
            flash_bytes: 0,
        },
        landmarks: None,
    })
    .unwrap();
    assert!(
        o.built.summary.segments <= 1000,
        "{suggest} m: {}",
        o.built.summary.segments
    );
    assert!(!out.exists());
    // The flash check at its boundary: the graph's own size fits, one byte less does not.
    let fits = dir.path().join("fits.bin");
    let size = build(
        Fit {
            segments: 0,
            flash_bytes: 0,
        },
        &fits,
    )
    .unwrap()
    .bytes as u64;
    let e = format!(
        "{:#}",
        build(
            Fit {
                segments: 0,
                flash_bytes: size - 1
            },
            &out
        )
        .err()
        .unwrap()
    );
    assert!(
        e.contains(&format!("graph.bin is {size} bytes")) && e.contains("--firmware-flash"),
        "{e}"
    );
    assert!(!out.exists());
    build(
        Fit {
            segments: 0,
            flash_bytes: size,
        },
        &out,
    )
    .unwrap();
    std::fs::remove_file(&out).unwrap();
    // Left to the build, the landmarks give way to the flash: one byte short costs one
    // landmark (4 bytes a segment), with a warning; short of the graph without any, it fails.
    let flash = |flash_bytes| Fit {
        segments: 0,
        flash_bytes,
    };
    let o = build_with(flash(size - 1), &out, None).unwrap();
    assert_eq!(
        o.bytes as u64,
        size - 4 - 4 * o.built.summary.segments as u64
    );
    assert!(
        o.warnings
            .iter()
            .any(|w| w.contains("15 landmarks instead of 16")),
        "{:?}",
        o.warnings
    );
    std::fs::remove_file(&out).unwrap();
    let bare = size - 4 - 16 * (4 + 4 * o.built.summary.segments as u64);
    let o = build_with(
        flash(bare + 4 + 4 + 4 * o.built.summary.segments as u64),
        &out,
        None,
    );
    assert_eq!(o.unwrap().built.data.landmarks.unwrap().segments.len(), 1);
    std::fs::remove_file(&out).unwrap();
    let e = build_with(flash(bare - 1), &out, None).err().unwrap();
    assert!(
        e.contains("graph.bin is") && e.contains("--firmware-flash"),
        "{e}"
    );
    assert!(!out.exists());
    let o = build(Fit::default(), &out).unwrap();
    let want = format!(
        "firmware: {} segments of 16384 (SEGS)",
        o.built.summary.segments
    );
    assert!(o.report.contains(&want), "{}", o.report);
    assert!(out.exists());
}

/// The example city's graph.bin is the graph format 6 wrote, byte for byte but for the version
/// (not under the CRC): format 7 keeps narrow cell-map runs wherever they hold the graph, so
/// its identity, the CRC every log, board and hello carries, is what it was.
#[test]
fn the_example_graph_keeps_its_identity_in_format_7() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("g.bin");
    let o = build_with(Fit::default(), &out, None).unwrap();
    assert_eq!(o.crc, 0x4b56_8fc8);
    let bytes = std::fs::read(&out).unwrap();
    assert_eq!(bytes[8..10], 7u16.to_le_bytes());
    assert_eq!(bytes[93], 0, "narrow runs");
}
