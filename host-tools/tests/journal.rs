//! The host journal as users run it: one process a journal, whatever a shell starts at once.

use std::process::Command;

fn host_tools() -> Command {
    Command::new(env!("CARGO_BIN_EXE_host-tools"))
}

/// The example city's graph, built into `dir`.
fn example_graph(dir: &std::path::Path) -> std::path::PathBuf {
    let g = dir.join("paper-91.graph.bin");
    let city = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/paper-91.json");
    let out = host_tools()
        .arg("build-graph")
        .arg(&city)
        .arg("-o")
        .arg(&g)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    g
}

/// Eight `link --journal J submit` started at once: each is either told its flight is
/// allocated (or queued) and journaled, or refused `journal in use by pid N` before it sends
/// anything; the journal afterwards reads whole and holds exactly the requests of those told
/// yes.
#[test]
fn submits_started_at_once_share_a_journal_one_at_a_time() {
    let dir = tempfile::tempdir().unwrap();
    let g = example_graph(dir.path());
    let bytes = std::fs::read(&g).unwrap();
    let view = skyroad_shared::GraphView::from_bytes(&bytes).unwrap();
    let main: Vec<u32> = (0..view.segment_count())
        .filter(|&i| view.component(i) == Some(0))
        .collect();
    let j = dir.path().join("station.journal");
    let children: Vec<_> = (0..8u32)
        .map(|i| {
            host_tools()
                .args(["link", "--link", "sim", "--graph"])
                .arg(&g)
                .arg("--journal")
                .arg(&j)
                .args(["submit", "--uas"])
                .arg((i + 1).to_string())
                .arg("--start")
                .arg(main[i as usize * 7].to_string())
                .arg("--goal")
                .arg(main[main.len() - 1 - i as usize * 11].to_string())
                .stdout(std::process::Stdio::piped())
                .stderr(std::process::Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    let mut allocated = 0;
    let mut refused = 0;
    for c in children {
        let out = c.wait_with_output().unwrap();
        let (stdout, stderr) = (
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr),
        );
        if out.status.success() {
            // One that waited for the lock runs after the others' flights: its path may be
            // held, and its request waits in the queue (journaled all the same).
            assert!(
                stdout.contains("Allocated") || stdout.contains("Queued"),
                "{stdout}"
            );
            allocated += 1;
        } else {
            // `pid N`, or `another process` when it had not yet written its id.
            assert!(
                stderr.contains("journal in use by "),
                "a failure other than the lock: {stderr}"
            );
            refused += 1;
        }
    }
    assert_eq!(allocated + refused, 8);
    assert!(allocated >= 1);
    let state = host_tools::link::journal::read(&j, &bytes).unwrap();
    assert_eq!(
        state.flights.len() + state.waiting.len(),
        allocated,
        "every request told yes is in the journal"
    );
    // And the journal is whole for the next user.
    let out = host_tools()
        .args(["link", "--link", "sim", "--graph"])
        .arg(&g)
        .arg("--journal")
        .arg(&j)
        .arg("status")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// A journal another process holds is refused naming it, and nothing is sent.
#[test]
fn a_journal_held_by_another_process_is_refused_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let g = example_graph(dir.path());
    let bytes = std::fs::read(&g).unwrap();
    let j = dir.path().join("station.journal");
    let held = host_tools::link::Journal::open(&j, &bytes).unwrap();
    let out = host_tools()
        .args(["link", "--link", "sim", "--graph"])
        .arg(&g)
        .arg("--journal")
        .arg(&j)
        .arg("status")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        stderr.contains(&format!("journal in use by pid {}", std::process::id())),
        "{stderr}"
    );
    assert_eq!(held.records(), 0);
}

/// A journal of a run that ended, given to a new `simulate` run, is refused up front with
/// what it holds (restored, its clock would be ahead of the run's first step), instead of
/// failing in the middle as `time went backwards`; and a journal of a ground station that
/// reserves in time, given to a `link` whose ground station reserves whole paths, is
/// refused naming both policies, before anything is restored.
#[test]
fn a_used_journal_is_refused_by_a_new_run_and_a_policy_mismatch_named() {
    let dir = tempfile::tempdir().unwrap();
    let g = example_graph(dir.path());
    let j = dir.path().join("run.journal");
    let sim = |extra: &[&str]| {
        host_tools()
            .arg("simulate")
            .arg(&g)
            .args(["--uas", "5", "--steps", "60", "--journal"])
            .arg(&j)
            .args(extra)
            .output()
            .unwrap()
    };
    let first = sim(&[]);
    assert!(
        first.status.success(),
        "{}",
        String::from_utf8_lossy(&first.stderr)
    );
    let before = std::fs::read(&j).unwrap();
    let again = sim(&[]);
    let stderr = String::from_utf8_lossy(&again.stderr);
    assert!(!again.status.success());
    assert!(
        stderr.contains("holds a run up to step 59") && stderr.contains("new journal"),
        "{stderr}"
    );
    assert!(!stderr.contains("went backwards"), "{stderr}");
    assert_eq!(
        std::fs::read(&j).unwrap(),
        before,
        "the journal is untouched"
    );

    let tw = dir.path().join("tw.journal");
    let out = host_tools()
        .arg("simulate")
        .arg(&g)
        .args(["--uas", "5", "--steps", "60", "--motion", "physical"])
        .args(["--reservation", "time-windows", "--journal"])
        .arg(&tw)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = host_tools()
        .args(["link", "--link", "sim", "--graph"])
        .arg(&g)
        .arg("--journal")
        .arg(&tw)
        .arg("status")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        stderr.contains("reserves in time (time windows), and this one reserves whole paths"),
        "{stderr}"
    );
}
