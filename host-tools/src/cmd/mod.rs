//! One module per CLI command: its arguments (`Args`, clap derive), their checks, the work,
//! and the report it prints (`Args::run` returns a [`Report`]), so a command runs and is
//! tested without a process. `main.rs` is the table of contents.
pub mod bench;
pub mod build_graph;
pub mod demo;
pub mod export;
pub mod gen_city;
pub mod import_geojson;
pub mod inspect;
pub mod intents;
pub mod link;
pub mod mission;
pub mod numbers;
pub mod plan;
pub mod render;
pub mod simulate;

/// What a command prints.
#[derive(Debug, Default)]
pub struct Report {
    /// For stdout, as is.
    pub text: String,
    /// Whether the process's cost line ([`process_cost`]) follows the text.
    pub with_process_cost: bool,
    /// For stderr, one `warning:` line each.
    pub warnings: Vec<String>,
    /// The command failed after printing `text` (a benchmark over its budget): the error.
    pub then_fail: Option<String>,
}

impl Report {
    /// A report of this text only.
    pub fn text(text: impl Into<String>) -> Self {
        Self {
            text: text.into(),
            ..Self::default()
        }
    }
}

/// A `Key:   N kB` line of a `/proc` file, in bytes.
fn proc_kb(file: &str, key: &str) -> Option<u64> {
    let text = std::fs::read_to_string(file).ok()?;
    let line = text.lines().find_map(|l| l.strip_prefix(key))?;
    let kb: u64 = line
        .strip_prefix(':')?
        .trim()
        .strip_suffix("kB")?
        .trim()
        .parse()
        .ok()?;
    Some(kb * 1024)
}

/// A bar for a long command's stages on standard error: drawn when standard error is a
/// terminal, hidden otherwise (a log or a pipe gets the summary lines alone), cleared when
/// dropped, so the summary that follows stands alone.
pub fn stage_bar() -> indicatif::ProgressBar {
    use std::io::IsTerminal;
    if !std::io::stderr().is_terminal() {
        return indicatif::ProgressBar::hidden();
    }
    let style = indicatif::ProgressStyle::with_template("{elapsed:>4} {bar:20} {pos}/{len} {msg}")
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar());
    indicatif::ProgressBar::new(0)
        .with_style(style)
        .with_finish(indicatif::ProgressFinish::AndClear)
}

/// Memory this machine can give the process now (`MemAvailable` of `/proc/meminfo`), where
/// the system reports it.
pub fn available_memory_bytes() -> Option<u64> {
    proc_kb("/proc/meminfo", "MemAvailable")
}

/// Refuses work whose estimated memory exceeds what the machine has available, before any
/// of it is allocated; `what` says what needs it and how to make it smaller.
pub fn check_memory(what: &str, needed: u64) -> anyhow::Result<()> {
    if let Some(avail) = available_memory_bytes() {
        if needed > avail {
            anyhow::bail!(
                "{what} needs about {:.1} GiB of memory, this machine has {:.1} GiB available",
                needed as f64 / 1073741824.0,
                avail as f64 / 1073741824.0
            );
        }
    }
    Ok(())
}

/// Peak bytes per grid cell of one floor being solved and cut into skyroads (measured: an
/// 8192 x 8192 floor peaked at 7.3 GB, 109 B a cell).
pub const BYTES_PER_FLOOR_CELL: u64 = 110;

/// Bytes per grid cell of every floor that a build keeps until the graph is written (the
/// cell map, a `u32` a cell, and its runs). On the 5 x 5 km district (86 M cells over 8
/// floors, 2 floors in flight at 10.8 M cells each) the two give 3.05 GB against 2.84 GB
/// measured.
pub const BYTES_PER_CELL_KEPT: u64 = 8;

/// The process's peak resident memory in bytes (`VmHWM` of `/proc/self/status`), where the
/// system reports it (Linux).
pub fn peak_memory_bytes() -> Option<u64> {
    proc_kb("/proc/self/status", "VmHWM")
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
