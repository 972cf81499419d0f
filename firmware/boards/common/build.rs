//! Embeds the graph: `SKYROAD_GRAPH=path/to/graph.bin` at build time, or by default the
//! example city's graph at `target/graphs/paper-91.graph.bin` of the repository, which
//! `scripts/build-firmware` builds with host-tools first. `SKYROAD_KEY_FILE=path/to/key`
//! (64 hexadecimal digits) provisions the signing key: the firmware then obeys only frames
//! signed with it (docs/protocol.md, "Signing"). The key is never printed, and a bad file
//! fails the build naming the file, not its text.
//!
//! The supervisor's capacities come from the graph too (`capacity.rs` in `OUT_DIR`): as many
//! segments as the graph has, and flights, path length and waiting requests from
//! `SKYROAD_FLIGHTS`, `SKYROAD_PATH` and `SKYROAD_QUEUE` (64, 256, 64 by default), the A*'s
//! slots (the most segments one search may reach) from `SKYROAD_SEARCH` (2 304, or the
//! graph's segments if fewer), the path store all flights share from `SKYROAD_POOL` (4 096
//! segments, at least `SKYROAD_PATH`); with the feature `time-windows` the supervisor
//! reserves in time (`capacity::BoardPolicy`), its window table and planner sized by
//! `SKYROAD_WINDOWS` and `SKYROAD_STATES` (4 096 and 2 816) in place of the A*'s slots.
//! `SKYROAD_SEGMENTS` sets more segments than the graph's (room for a larger graph later),
//! and `SKYROAD_CAPACITY=reference` builds the reference configuration
//! (`skyroad_firmware::ReferenceSupervisor`, 16 384 segments) instead. A graph that does not
//! fit the capacities chosen fails the build with the figures, and so does a file that is not
//! a valid graph (`SKYROAD_GRAPH_UNCHECKED=1` embeds it anyway, sized as the reference: only
//! for testing the firmware's own check of its flash).
use std::path::PathBuf;

fn main() {
    // A build script runs on the build host and fails the build by panicking with a message;
    // nothing here reaches the ground station.
    let manifest = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").expect("cargo sets it")); // allow-panic: build host, cargo always sets it
    let out = PathBuf::from(std::env::var("OUT_DIR").expect("cargo sets it")); // allow-panic: build host, cargo always sets it
    println!("cargo:rerun-if-env-changed=SKYROAD_GRAPH");
    let graph = match std::env::var_os("SKYROAD_GRAPH") {
        Some(p) => PathBuf::from(p),
        None => manifest.join("../../../target/graphs/paper-91.graph.bin"),
    };
    println!("cargo:rerun-if-changed={}", graph.display());
    let bytes = std::fs::read(&graph).unwrap_or_else(|e| {
        panic!( // allow-panic: build host; the message says how to provide the graph
            "{}: {e}\n  build the example graph first (scripts/build-firmware does), or point SKYROAD_GRAPH at a graph.bin",
            graph.display()
        )
    });
    std::fs::write(out.join("graph.bin"), &bytes).expect("OUT_DIR is writable"); // allow-panic: build host
    println!("cargo:rerun-if-env-changed=SKYROAD_GRAPH_UNCHECKED");
    let segments = match skyroad_shared::GraphView::from_bytes(&bytes) {
        Ok(g) => g.segment_count() as usize,
        // Only for the test of the firmware's own check at start-up (scripts/test-all embeds
        // a corrupted graph and expects the firmware to refuse it): sized as the reference.
        Err(e) if std::env::var_os("SKYROAD_GRAPH_UNCHECKED").is_some() => {
            println!(
                "cargo:warning={}: {e}; embedded anyway (SKYROAD_GRAPH_UNCHECKED)",
                graph.display()
            );
            skyroad_firmware::REFERENCE_SEGMENTS
        }
        Err(e) => fail(format!(
            "{}: not a graph this firmware reads: {e}",
            graph.display()
        )),
    };
    std::fs::write(out.join("capacity.rs"), capacity(&graph, segments))
        .expect("OUT_DIR is writable"); // allow-panic: build host
    println!("cargo:rerun-if-env-changed=SKYROAD_KEY_FILE");
    let key = match std::env::var_os("SKYROAD_KEY_FILE") {
        None => "None".to_string(),
        Some(p) => {
            let path = PathBuf::from(p);
            println!("cargo:rerun-if-changed={}", path.display());
            let text = std::fs::read(&path)
                .unwrap_or_else(|e| fail(format!("SKYROAD_KEY_FILE {}: {e}", path.display())));
            if let Err(e) = skyroad_shared::sign::Key::from_hex(&text) {
                fail(format!(
                    "SKYROAD_KEY_FILE {}: not a signing key: {e}",
                    path.display()
                ));
            }
            // The bytes again, for the source: Key hides them from Debug on purpose.
            let hex: Vec<u8> = text.iter().copied().filter(u8::is_ascii_hexdigit).collect();
            let bytes: Vec<String> = hex
                .chunks(2)
                .map(|c| format!("0x{}", String::from_utf8_lossy(c)))
                .collect();
            format!("Some([{}])", bytes.join(", "))
        }
    };
    std::fs::write(
        out.join("key.rs"),
        format!("/// The signing key provisioned at build time.\npub const KEY: Option<[u8; 32]> = {key};\n"),
    )
    .expect("OUT_DIR is writable"); // allow-panic: build host
    std::fs::copy(manifest.join("memory.x"), out.join("memory.x")).expect("memory.x"); // allow-panic: build host, the file is in the package
    println!("cargo:rustc-link-search={}", out.display());
    println!("cargo:rerun-if-changed=memory.x");
}

/// A build setting: the environment variable `name`, a whole number in `range`, or `default`.
fn setting(name: &str, default: usize, range: std::ops::RangeInclusive<usize>) -> usize {
    println!("cargo:rerun-if-env-changed={name}");
    let Some(v) = std::env::var_os(name) else {
        return default;
    };
    let text = v.to_string_lossy();
    match text.trim().parse::<usize>() {
        Ok(n) if range.contains(&n) => n,
        _ => fail(format!(
            "{name}={text}: expected a whole number from {} to {}",
            range.start(),
            range.end()
        )),
    }
}

/// The source of `capacity.rs`: this build's supervisor type and its capacities, for a graph
/// of `segments` segments read from `graph`.
fn capacity(graph: &std::path::Path, segments: usize) -> String {
    println!("cargo:rerun-if-env-changed=SKYROAD_CAPACITY");
    let in_time = std::env::var_os("CARGO_FEATURE_TIME_WINDOWS").is_some();
    let reference = match std::env::var("SKYROAD_CAPACITY").as_deref() {
        Err(_) | Ok("graph") => false,
        Ok("reference") => true,
        Ok(other) => fail(format!(
            "SKYROAD_CAPACITY={other}: expected graph (the default: sized to the graph) or reference"
        )),
    };
    use skyroad_firmware as fw;
    // The firmware's limits: segment ids are `Seg` (u16), flight tags a byte (`MAX_FLIGHTS`
    // whole-path, `MAX_FLIGHTS_IN_TIME` reserving in time). The defaults are the reference
    // configuration's.
    let (segs, flights, path, queue, windows, states, search, pool, what) = if reference {
        (
            fw::REFERENCE_SEGMENTS,
            fw::REFERENCE_FLIGHTS,
            fw::REFERENCE_PATH,
            fw::REFERENCE_QUEUE,
            fw::REFERENCE_WINDOWS,
            fw::REFERENCE_STATES,
            fw::REFERENCE_SEARCH,
            fw::REFERENCE_POOL,
            "the reference configuration",
        )
    } else {
        let most = usize::from(fw::Seg::MAX);
        let max_flights = if in_time {
            fw::supervisor::MAX_FLIGHTS_IN_TIME
        } else {
            fw::supervisor::MAX_FLIGHTS
        };
        let (windows, states) = if in_time {
            (
                setting("SKYROAD_WINDOWS", fw::REFERENCE_WINDOWS, 1..=1 << 20),
                setting("SKYROAD_STATES", fw::REFERENCE_STATES, 1..=1 << 20),
            )
        } else {
            (0, 0)
        };
        let segs = setting("SKYROAD_SEGMENTS", segments, 1..=most);
        let path = setting("SKYROAD_PATH", fw::REFERENCE_PATH, 2..=most);
        (
            segs,
            setting("SKYROAD_FLIGHTS", fw::REFERENCE_FLIGHTS, 1..=max_flights),
            path,
            setting("SKYROAD_QUEUE", fw::REFERENCE_QUEUE, 0..=most),
            windows,
            states,
            setting("SKYROAD_SEARCH", fw::BOARD_SEARCH.min(segs), 1..=most),
            // The store holds at least one longest path.
            setting("SKYROAD_POOL", fw::BOARD_POOL.max(path), path..=most),
            "sized to the graph",
        )
    };
    if segments > segs {
        fail(format!(
            "{}: {segments} segments, more than this build's {segs} ({what}); raise SKYROAD_SEGMENTS or leave it unset to size the build to the graph",
            graph.display()
        ));
    }
    // The policy is the supervisor's type: a whole-path build carries the A*'s slots and no
    // window table, one reserving in time the table and SIPP's states and no A* slots.
    let (policy, policy_what, policy_capacities) = if in_time {
        (
            "skyroad_firmware::TimeWindows<SEGMENTS, WINDOWS, STATES>",
            "reserving in time",
            format!(
                "/// Time windows held at once.
pub const WINDOWS: usize = {windows};
/// Planner states per search.
pub const STATES: usize = {states};
"
            ),
        )
    } else {
        (
            "skyroad_firmware::WholePath<SEGMENTS, SEARCH>",
            "the whole-path lock",
            format!(
                "/// A* slots: the most segments one search may reach.
pub const SEARCH: usize = {search};
"
            ),
        )
    };
    format!(
        "/// Capacities of this build ({what}; `build.rs`).
pub const SEGMENTS: usize = {segs};
/// Flights at once.
pub const FLIGHTS: usize = {flights};
/// Segments per path.
pub const PATH: usize = {path};
/// Waiting requests.
pub const QUEUE: usize = {queue};
{policy_capacities}/// Path store: the segments all flights' paths hold at once.
pub const POOL: usize = {pool};
/// This build's reservation policy ({policy_what}).
pub type BoardPolicy = {policy};
/// This build's supervisor.
pub type BoardSupervisor = skyroad_firmware::Supervisor<SEGMENTS, FLIGHTS, PATH, QUEUE, BoardPolicy, POOL>;
"
    )
}

/// Fails the build with `msg` (a build script reports by panicking; it runs on the build host).
fn fail(msg: String) -> ! {
    panic!("{msg}") // allow-panic: build host
}
