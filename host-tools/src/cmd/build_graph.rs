//! `host-tools build-graph CITY.json -o GRAPH.bin [--psi-dir DIR]`.
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::Context;
use sha2::{Digest, Sha256};
use skyroad_shared::graph::encode::encode;

use crate::city::City;
use crate::laplace::SolveOptions;
use crate::segment_graph::{build, Built};

/// Options of `build-graph`.
#[derive(Clone, Debug)]
pub struct Options {
    /// The city file.
    pub city: PathBuf,
    /// Where the graph goes.
    pub out: PathBuf,
    /// Optional directory for `floor-<h>-psi.npy` and `floor-<h>-keepout.npy`.
    pub psi_dir: Option<PathBuf>,
    /// Solver settings.
    pub solve: SolveOptions,
}

/// What a build produced.
pub struct Outcome {
    /// The pipeline's results.
    pub built: Built,
    /// Bytes written to `out`.
    pub bytes: usize,
    /// CRC of the graph (its identity).
    pub crc: u32,
    /// Human-readable summary.
    pub report: String,
    /// Warnings, for stderr.
    pub warnings: Vec<String>,
}

/// Runs the command.
pub fn run(opts: &Options) -> anyhow::Result<Outcome> {
    let text = std::fs::read(&opts.city)
        .with_context(|| format!("{}: cannot read", opts.city.display()))?;
    let city = City::parse(&text, &opts.city.display().to_string())?;
    let hash: [u8; 32] = Sha256::digest(&text).into();
    let built = build(&city, hash, &opts.solve)?;
    let bytes = encode(&built.data).context("encoding graph.bin")?;
    let crc = u32::from_le_bytes([bytes[16], bytes[17], bytes[18], bytes[19]]);

    // Stage every output first; rename them into place only when all are ready.
    let mut staged = Vec::new();
    if let Some(dir) = &opts.psi_dir {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("{}: cannot create", dir.display()))?;
        let shape = [u64::from(city.grid.ny), u64::from(city.grid.nx)];
        for (h, f) in built.floors.iter().enumerate() {
            let psi = dir.join(format!("floor-{}-psi.npy", h + 1));
            let ko = dir.join(format!("floor-{}-keepout.npy", h + 1));
            let zone: Vec<i32> = f.keepout.zone.iter().map(|&z| z as i32).collect();
            staged.push((
                super::staged(&psi, &super::npy_bytes(shape, &f.field.psi)?)?,
                psi,
            ));
            staged.push((super::staged(&ko, &super::npy_bytes(shape, &zone)?)?, ko));
        }
    }
    staged.push((super::staged(&opts.out, &bytes)?, opts.out.clone()));
    for (tmp, path) in staged {
        tmp.persist(&path)
            .with_context(|| format!("{}: cannot rename into place", path.display()))?;
    }

    let s = &built.summary;
    let mut warnings = Vec::new();
    if !s.strongly_connected {
        warnings.push(format!(
            "graph is not strongly connected: {} of {} segments fall outside the largest component ({} components)",
            s.segments - s.largest_component,
            s.segments,
            s.components
        ));
    }
    if s.cul_de_sacs > 0 {
        warnings.push(format!(
            "{} segments are cul-de-sacs (no way on along their floor; left by a passing zone only)",
            s.cul_de_sacs
        ));
    }
    let mut report = String::new();
    let name = city.name.as_deref().unwrap_or("city");
    let _ = writeln!(
        report,
        "{name}: {} floors, {} skyroads, {} segments, {} edges ({} vertical), {} component{}{}",
        s.floors,
        s.skyroads,
        s.segments,
        s.edges,
        s.vertical_edges,
        s.components,
        if s.components == 1 { "" } else { "s" },
        if s.strongly_connected {
            " (strongly connected)"
        } else {
            ""
        }
    );
    let _ = writeln!(
        report,
        "skyroads: min width {:.2} m (required {} m), cover {:.1}% of keep-in cells ({} cells in narrower gaps, {} dead water), {} levels merged",
        s.min_width_m,
        city.skyroads.min_width_m,
        100.0 * s.coverage,
        s.narrow_cells,
        s.dead_cells,
        s.merged_levels
    );
    let _ = writeln!(
        report,
        "laplace: worst relative residual {:.2e}, at most {} CG iterations; floors {:.3} s, total {:.3} s",
        s.worst_residual, s.max_iterations, s.floor_seconds, s.total_seconds
    );
    let _ = writeln!(
        report,
        "wrote {} ({} bytes, crc {crc:#010x})",
        opts.out.display(),
        bytes.len()
    );
    Ok(Outcome {
        built,
        bytes: bytes.len(),
        crc,
        report,
        warnings,
    })
}

/// The graph file for a city when `-o` is not given: `CITY.graph.bin` beside it.
pub fn default_out(city: &Path) -> PathBuf {
    city.with_extension("graph.bin")
}
