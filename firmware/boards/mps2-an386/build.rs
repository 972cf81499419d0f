//! Embeds the graph: `SKYROAD_GRAPH=path/to/graph.bin` at build time, or by default the
//! example city's graph at `target/graphs/paper-91.graph.bin` of the repository, which
//! `scripts/build-firmware` builds with host-tools first. `SKYROAD_KEY_FILE=path/to/key`
//! (64 hexadecimal digits) provisions the signing key: the firmware then obeys only frames
//! signed with it (docs/protocol.md, "Signing"). The key is never printed, and a bad file
//! fails the build naming the file, not its text.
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

/// Fails the build with `msg` (a build script reports by panicking; it runs on the build host).
fn fail(msg: String) -> ! {
    panic!("{msg}") // allow-panic: build host
}
