//! One function per CLI command. `main.rs` only parses arguments; tests call these directly.
pub mod bench;
pub mod build_graph;
pub mod demo;
pub mod export;
pub mod gen_city;
pub mod import_geojson;
pub mod inspect;
pub mod link;
pub mod render;
pub mod simulate;

use std::io::Write;
use std::path::Path;

use anyhow::Context;

/// Writes `bytes` to `path` atomically: a temporary file in the same directory, renamed over
/// the target only once everything is written and synced. On any failure nothing is left.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    let tmp = staged(path, bytes)?;
    tmp.persist(path)
        .with_context(|| format!("{}: cannot rename into place", path.display()))?;
    Ok(())
}

/// The process's peak resident memory in bytes (`VmHWM` of `/proc/self/status`), where the
/// system reports it (Linux).
pub fn peak_memory_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line
        .trim_start_matches("VmHWM:")
        .trim()
        .strip_suffix("kB")?
        .trim()
        .parse()
        .ok()?;
    Some(kb * 1024)
}

/// One line on what the whole process cost: wall time since `start` and peak memory.
pub fn process_cost(start: std::time::Instant) -> String {
    let wall = start.elapsed().as_secs_f64();
    match peak_memory_bytes() {
        Some(b) => format!(
            "process: {wall:.2} s wall, peak memory {:.0} MiB",
            b as f64 / 1048576.0
        ),
        None => format!("process: {wall:.2} s wall"),
    }
}

/// A synced temporary file beside `path` holding `bytes`, to be persisted later; dropped
/// (and deleted) if the caller fails before that.
pub fn staged(path: &Path, bytes: &[u8]) -> anyhow::Result<tempfile::NamedTempFile> {
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    // Like any new file (0666 less the umask), not tempfile's private 0600: the outputs are
    // meant to be read by other tools and users.
    let mut tmp = tempfile::Builder::new()
        .prefix(".host-tools-")
        .permissions(std::os::unix::fs::PermissionsExt::from_mode(0o666))
        .tempfile_in(dir)
        .with_context(|| format!("{}: cannot create a temporary file", dir.display()))?;
    tmp.write_all(bytes)
        .and_then(|()| tmp.as_file().sync_all())
        .with_context(|| format!("{}: cannot write", path.display()))?;
    Ok(tmp)
}

/// A `.npy` file (C order) holding `data` with the given shape.
pub fn npy_bytes<T: npyz::AutoSerialize + Clone>(
    shape: [u64; 2],
    data: &[T],
) -> anyhow::Result<Vec<u8>> {
    use npyz::WriterBuilder;
    let mut out = Vec::new();
    let mut w = npyz::WriteOptions::new()
        .default_dtype()
        .shape(&shape)
        .writer(&mut out)
        .begin_nd()?;
    w.extend(data.iter().cloned())?;
    w.finish()?;
    Ok(out)
}
