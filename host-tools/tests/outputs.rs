//! Where outputs go (issue 13): devices and FIFOs are written through, symlinks followed, an
//! output that is an input refused, and an interrupted command leaves no temporary file.
use std::os::unix::fs::FileTypeExt;
use std::path::Path;
use std::process::Command;

fn host_tools() -> Command {
    Command::new(env!("CARGO_BIN_EXE_host-tools"))
}

fn example() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/paper-91.json")
}

fn run(args: &[&std::ffi::OsStr]) -> (bool, String) {
    let o = host_tools().args(args).output().unwrap();
    (
        o.status.success(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

/// Sends SIGTERM, as `kill` does.
fn term(pid: u32) {
    let pid = rustix::process::Pid::from_raw(pid as i32).unwrap();
    let _ = rustix::process::kill_process(pid, rustix::process::Signal::TERM);
}

/// A child of `parent` whose command is `name`, from /proc (as `pgrep -P` finds it).
fn child_named(parent: u32, name: &str) -> Option<String> {
    std::fs::read_dir("/proc").ok()?.flatten().find_map(|e| {
        let pid = e.file_name().to_string_lossy().into_owned();
        let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
        // pid (comm) state ppid ...
        let (comm, rest) = stat.split_once(" (")?.1.rsplit_once(") ")?;
        let ppid = rest.split_whitespace().nth(1)?;
        (comm == name && ppid == parent.to_string()).then_some(pid)
    })
}

fn leftovers(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(".host-tools-"))
        .collect()
}

#[test]
fn a_device_output_is_written_through_not_replaced() {
    let (ok, err) = run(&[
        "build-graph".as_ref(),
        example().as_os_str(),
        "-o".as_ref(),
        "/dev/null".as_ref(),
    ]);
    assert!(ok, "{err}");
    let t = std::fs::metadata("/dev/null").unwrap().file_type();
    assert!(t.is_char_device(), "/dev/null is still a device");
}

#[test]
fn a_fifo_output_is_written_through() {
    let dir = tempfile::tempdir().unwrap();
    let fifo = dir.path().join("graph.fifo");
    let made = Command::new("mkfifo").arg(&fifo).status().unwrap();
    assert!(made.success());
    let reader = {
        let fifo = fifo.clone();
        std::thread::spawn(move || std::fs::read(fifo).unwrap())
    };
    let (ok, err) = run(&[
        "build-graph".as_ref(),
        example().as_os_str(),
        "-o".as_ref(),
        fifo.as_os_str(),
    ]);
    assert!(ok, "{err}");
    let bytes = reader.join().unwrap();
    assert_eq!(&bytes[..8], b"SKYGRAPH", "the graph came through the FIFO");
    assert!(std::fs::metadata(&fifo).unwrap().file_type().is_fifo());
    assert!(leftovers(dir.path()).is_empty());
}

#[test]
fn a_symlink_is_followed_and_stays_a_link_a_dangling_one_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let real_dir = dir.path().join("real");
    std::fs::create_dir(&real_dir).unwrap();
    let target = real_dir.join("graph.bin");
    std::fs::write(&target, b"old").unwrap();
    let link = dir.path().join("link.bin");
    std::os::unix::fs::symlink(&target, &link).unwrap();
    let (ok, err) = run(&[
        "build-graph".as_ref(),
        example().as_os_str(),
        "-o".as_ref(),
        link.as_os_str(),
    ]);
    assert!(ok, "{err}");
    assert!(std::fs::symlink_metadata(&link)
        .unwrap()
        .file_type()
        .is_symlink());
    assert_eq!(&std::fs::read(&target).unwrap()[..8], b"SKYGRAPH");
    assert!(leftovers(dir.path()).is_empty() && leftovers(&real_dir).is_empty());

    let dangling = dir.path().join("dangling.bin");
    std::os::unix::fs::symlink(dir.path().join("nowhere/graph.bin"), &dangling).unwrap();
    let (ok, err) = run(&[
        "build-graph".as_ref(),
        example().as_os_str(),
        "-o".as_ref(),
        dangling.as_os_str(),
    ]);
    assert!(!ok);
    assert!(
        err.contains("symbolic link to a file that does not exist"),
        "{err}"
    );
    // A directory is refused by name.
    let (ok, err) = run(&[
        "build-graph".as_ref(),
        example().as_os_str(),
        "-o".as_ref(),
        dir.path().as_os_str(),
    ]);
    assert!(!ok && err.contains("is a directory"), "{err}");
}

#[test]
fn an_output_that_is_an_input_is_refused_and_the_input_kept() {
    let dir = tempfile::tempdir().unwrap();
    let city = dir.path().join("city.json");
    std::fs::copy(example(), &city).unwrap();
    let graph = dir.path().join("g.bin");
    let (ok, err) = run(&[
        "build-graph".as_ref(),
        city.as_os_str(),
        "-o".as_ref(),
        graph.as_os_str(),
    ]);
    assert!(ok, "{err}");
    let city_before = std::fs::read(&city).unwrap();
    let graph_before = std::fs::read(&graph).unwrap();
    // The same file under another name too.
    let alias = dir.path().join("alias.json");
    std::os::unix::fs::symlink(&city, &alias).unwrap();
    let dotted = dir.path().join(".").join("city.json");
    let geo = dir.path().join("b.geojson");
    std::fs::write(
        &geo,
        r#"{"type":"FeatureCollection","features":[{"type":"Feature","properties":{"height":20},"geometry":{"type":"Polygon","coordinates":[[[-74.0,40.7],[-73.999,40.7],[-73.999,40.701],[-74.0,40.7]]]}}]}"#,
    )
    .unwrap();
    let geo_before = std::fs::read(&geo).unwrap();
    let s = |p: &Path| p.as_os_str().to_owned();
    let cases: Vec<Vec<std::ffi::OsString>> = vec![
        vec!["build-graph".into(), s(&city), "-o".into(), s(&city)],
        vec!["build-graph".into(), s(&city), "-o".into(), s(&alias)],
        vec!["build-graph".into(), s(&city), "-o".into(), s(&dotted)],
        vec!["import-geojson".into(), s(&geo), "-o".into(), s(&geo)],
        vec!["simulate".into(), s(&graph), "--log".into(), s(&graph)],
        vec!["export".into(), s(&graph), "--json".into(), s(&graph)],
    ];
    for args in cases {
        let refs: Vec<&std::ffi::OsStr> = args.iter().map(|a| a.as_os_str()).collect();
        let (ok, err) = run(&refs);
        assert!(!ok, "{args:?} succeeded");
        assert!(
            err.contains("refusing to overwrite an input"),
            "{args:?}: {err}"
        );
    }
    assert_eq!(std::fs::read(&city).unwrap(), city_before);
    assert_eq!(std::fs::read(&graph).unwrap(), graph_before);
    assert_eq!(std::fs::read(&geo).unwrap(), geo_before);
    assert!(leftovers(dir.path()).is_empty());
}

#[test]
fn temporaries_are_registered_until_committed_and_removed_on_a_signal() {
    let dir = tempfile::tempdir().unwrap();
    let a = host_tools::output::stage(&dir.path().join("a.bin"), b"a").unwrap();
    let b = host_tools::output::stage(&dir.path().join("b.bin"), b"b").unwrap();
    assert_eq!(leftovers(dir.path()).len(), 2);
    a.commit().unwrap();
    assert_eq!(leftovers(dir.path()).len(), 1);
    // What Ctrl-C or SIGTERM runs: the uncommitted temporary file goes.
    host_tools::output::remove_temporaries();
    assert!(leftovers(dir.path()).is_empty());
    assert_eq!(std::fs::read(dir.path().join("a.bin")).unwrap(), b"a");
    drop(b);
    assert!(!dir.path().join("b.bin").exists());
}

#[test]
fn sigterm_during_a_long_command_leaves_no_temporary_file() {
    // Interrupt builds at several moments; whenever the signal lands, the directory holds
    // either nothing or the complete graph, never a temporary file.
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("g.bin");
    for delay_ms in [5u64, 15, 30, 60] {
        let mut child = host_tools()
            .arg("build-graph")
            .arg(example())
            .arg("-o")
            .arg(&out)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        std::thread::sleep(std::time::Duration::from_millis(delay_ms));
        term(child.id());
        let _ = child.wait();
        assert!(leftovers(dir.path()).is_empty(), "after {delay_ms} ms");
        if out.exists() {
            assert_eq!(&std::fs::read(&out).unwrap()[..8], b"SKYGRAPH");
        }
    }
}

#[test]
#[ignore = "needs qemu-system-arm and the firmware ELF (scripts/test-all runs it)"]
fn sigterm_to_host_tools_stops_its_qemu_and_removes_the_socket_directory() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let elf = std::env::var_os("SKYROAD_FIRMWARE_ELF").map_or_else(
        || root.join("target/board/thumbv7em-none-eabihf/release/skyroad-mps2-an386"),
        std::path::PathBuf::from,
    );
    let graph = root.join("target/graphs/paper-91.graph.bin");
    let mut child = host_tools()
        .arg("simulate")
        .arg(&graph)
        .args(["--uas", "20", "--steps", "5000000"])
        .arg(format!("--link=qemu:{}", elf.display()))
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Wait for QEMU, a child of host-tools.
    let mut qemu = None;
    for _ in 0..200 {
        if let Some(pid) = child_named(child.id(), "qemu-system-arm") {
            qemu = Some(pid);
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    let qemu = qemu.expect("QEMU started");
    let cmdline = std::fs::read(format!("/proc/{qemu}/cmdline")).unwrap();
    let cmdline = String::from_utf8_lossy(&cmdline).replace('\0', " ");
    let socket = cmdline
        .split([' ', ','])
        .find_map(|w| w.strip_prefix("path="))
        .expect("QEMU's socket path")
        .to_string();
    let dir = Path::new(&socket).parent().unwrap().to_path_buf();
    assert!(dir.exists());
    std::thread::sleep(std::time::Duration::from_millis(300));
    term(child.id());
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(130), "{status:?}");
    // QEMU is gone (a zombie at most, reaped by init) and so is the socket directory.
    std::thread::sleep(std::time::Duration::from_millis(300));
    let state = std::fs::read_to_string(format!("/proc/{qemu}/stat")).unwrap_or_default();
    assert!(
        state.is_empty() || state.split_whitespace().nth(2) == Some("Z"),
        "QEMU still running: {state}"
    );
    assert!(!dir.exists(), "{} left behind", dir.display());
}
