//! Embeds the graph: `SKYROAD_GRAPH=path/to/graph.bin` at build time, or by default the
//! example city's graph at `target/graphs/paper-91.graph.bin` of the repository, which
//! `scripts/build-firmware` builds with host-tools first.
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
    std::fs::copy(manifest.join("memory.x"), out.join("memory.x")).expect("memory.x"); // allow-panic: build host, the file is in the package
    println!("cargo:rustc-link-search={}", out.display());
    println!("cargo:rerun-if-changed=memory.x");
}
