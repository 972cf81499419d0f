//! The `host-tools` binary as users run it: exit codes, the JSON forms tests and tools rely on.
use std::path::Path;
use std::process::Command;

fn host_tools() -> Command {
    Command::new(env!("CARGO_BIN_EXE_host-tools"))
}

fn example() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/paper-91.json")
}

#[test]
fn build_inspect_export_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let graph = dir.path().join("paper-91.graph.bin");
    let o = host_tools()
        .arg("build-graph")
        .arg(example())
        .arg("-o")
        .arg(&graph)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8(o.stdout).unwrap();
    for word in [
        "floors",
        "skyroads",
        "segments",
        "edges",
        "component",
        "min width",
        "residual",
        "wrote",
    ] {
        assert!(text.contains(word), "summary lacks {word}: {text}");
    }

    let o = host_tools()
        .arg("inspect")
        .arg(&graph)
        .arg("--json")
        .output()
        .unwrap();
    assert!(o.status.success());
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    for key in [
        "format_version",
        "floors",
        "skyroads",
        "segments",
        "edges",
        "components",
        "strongly_connected",
        "min_width_m",
    ] {
        assert!(v.get(key).is_some(), "inspect --json lacks {key}");
    }
    assert_eq!(v["format_version"], skyroad_shared::graph::FORMAT_VERSION);
    assert_eq!(v["floors"], 8);
    assert!(v["min_width_m"].as_f64().unwrap() >= 10.0);

    let json = dir.path().join("graph.json");
    let o = host_tools()
        .arg("export")
        .arg(&graph)
        .arg("--json")
        .arg(&json)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let e: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    assert_eq!(e["grid"]["nx"], 91);
    assert_eq!(e["grid"]["cell_m"], 5.0);
    let floors = e["floors"].as_array().unwrap();
    assert_eq!(floors.len(), 8);
    assert_eq!(floors[0]["index"], 1);
    assert_eq!(floors[0]["direction"], serde_json::json!([1, 0]));
    assert_eq!(floors[1]["direction"], serde_json::json!([0, 1]));
    let segs = e["segments"].as_array().unwrap();
    assert_eq!(segs.len() as u64, v["segments"].as_u64().unwrap());
    for (i, s) in segs.iter().enumerate() {
        assert_eq!(s["id"], i);
        assert_eq!(s["center"].as_array().unwrap().len(), 3);
        assert!(!s["cells"].as_array().unwrap().is_empty());
    }
    assert_eq!(
        e["edges"].as_array().unwrap().len() as u64,
        v["edges"].as_u64().unwrap()
    );
    assert_eq!(e["components"].as_array().unwrap().len(), segs.len());
}

#[test]
fn bad_city_exits_non_zero_with_a_message_and_no_output() {
    let dir = tempfile::tempdir().unwrap();
    let city = dir.path().join("bad.json");
    std::fs::write(&city, r#"{"format": 1}"#).unwrap();
    let graph = dir.path().join("out.bin");
    let o = host_tools()
        .arg("build-graph")
        .arg(&city)
        .arg("-o")
        .arg(&graph)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8(o.stderr).unwrap();
    assert!(
        err.contains("bad.json") && err.contains("missing field `grid`"),
        "{err}"
    );
    assert!(!graph.exists());
}

#[test]
fn gen_city_is_deterministic_and_valid() {
    let run = || {
        host_tools()
            .args(["gen-city", "--seed", "3", "--buildings", "25"])
            .output()
            .unwrap()
    };
    let (a, b) = (run(), run());
    assert!(a.status.success());
    assert_eq!(a.stdout, b.stdout);
    let city = host_tools::city::City::parse(&a.stdout, "gen").unwrap();
    assert_eq!(city.buildings.len(), 25);
    let top = city.altitude(city.floors.count - 1);
    assert!(
        city.buildings.iter().any(|b| b.height_m > top),
        "some building taller than the top floor"
    );
}

/// `host-tools ... | head -1`: the reader closes the pipe; the tool stops quietly (it used to
/// panic in `print!`), and what it wrote to files is complete.
#[test]
fn a_closed_stdout_is_not_a_panic() {
    let dir = tempfile::tempdir().unwrap();
    let graph = dir.path().join("g.bin");
    let mut child = host_tools()
        .arg("build-graph")
        .arg(example())
        .arg("-o")
        .arg(&graph)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Close the read end before the build (tens of milliseconds) gets to print.
    drop(child.stdout.take());
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{:?}: {err}", o.status);
    assert!(!err.contains("panicked"), "{err}");
    let bytes = std::fs::read(&graph).unwrap();
    assert!(skyroad_shared::GraphView::from_bytes(&bytes).is_ok());
}

/// `host-tools man` writes a page for the tool and each command, from the same definitions
/// as `--help` (every long option `build-graph --help` lists is in its page); `completions`
/// gives each shell a script that knows the commands and their options.
#[test]
fn man_pages_and_completions_follow_the_command_definitions() {
    let dir = tempfile::tempdir().unwrap();
    let o = host_tools()
        .args(["man", "--out-dir"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let help = host_tools()
        .args(["build-graph", "--help"])
        .output()
        .unwrap();
    let help = String::from_utf8(help.stdout).unwrap();
    let page = std::fs::read_to_string(dir.path().join("host-tools-build-graph.1")).unwrap();
    assert!(page.starts_with(".ie") || page.contains(".TH"), "{page}");
    let longs: Vec<&str> = help
        .split_whitespace()
        .filter(|w| w.starts_with("--"))
        .map(|w| w.trim_end_matches(|c: char| !c.is_ascii_alphanumeric()))
        .collect();
    assert!(longs.contains(&"--firmware-segments"), "{help}");
    for l in &longs {
        // roff escapes the dashes: `\-\-firmware\-segments`.
        assert!(
            page.contains(&l.replace('-', "\\-")),
            "{l} missing from the page"
        );
    }
    // A page for every command, and for the commands under `link`, `mission` and `bench`.
    for name in [
        "host-tools",
        "host-tools-inspect",
        "host-tools-link-submit",
        "host-tools-mission-upload",
        "host-tools-bench-firmware",
    ] {
        assert!(dir.path().join(format!("{name}.1")).is_file(), "{name}");
    }
    for shell in ["bash", "zsh", "fish", "elvish", "powershell"] {
        let o = host_tools().args(["completions", shell]).output().unwrap();
        assert!(o.status.success(), "{shell}");
        let script = String::from_utf8(o.stdout).unwrap();
        for w in ["build-graph", "firmware-segments", "hop-cost"] {
            assert!(script.contains(w), "{shell}: {w}");
        }
    }
    let o = host_tools().args(["completions", "tcsh"]).output().unwrap();
    assert!(!o.status.success());
}

/// The manual's command reference is the output of `host-tools man --markdown`, so it cannot
/// drift from `--help`: after a change to a command's definition, regenerate it with
/// `UPDATE_SNAPSHOTS=1 cargo test --release -p host-tools --test cli`.
#[test]
fn the_manuals_command_reference_is_generated_from_the_definitions() {
    let o = host_tools().args(["man", "--markdown"]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let got = String::from_utf8(o.stdout).unwrap();
    // Every command and every long option of one of them, as `--help` prints them.
    assert!(got.contains("## `host-tools build-graph`"), "{got}");
    assert!(got.contains("`--firmware-segments"), "{got}");
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/cli-reference.md");
    if std::env::var_os("UPDATE_SNAPSHOTS").is_some() {
        std::fs::write(&path, &got).unwrap();
    }
    let want = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        got == want,
        "{} differs from `host-tools man --markdown` (UPDATE_SNAPSHOTS=1 to regenerate it)",
        path.display()
    );
}
