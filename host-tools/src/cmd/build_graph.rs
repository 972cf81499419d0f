//! `host-tools build-graph CITY.json -o GRAPH.bin [--psi-dir DIR]`.
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::Context;
use sha2::{Digest, Sha256};
use skyroad_shared::graph::encode::encode;
use skyroad_shared::graph::{GraphView, Layout, MAX_LANDMARKS};

use crate::city::City;
use crate::generate::landmarks;
use crate::generate::laplace::SolveOptions;
use crate::generate::{build_showing, Built, Keep};

/// `build-graph`'s arguments.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The city file (format: docs/city-format.md).
    pub city: PathBuf,
    /// Output graph file [default: CITY.graph.bin beside the city].
    #[arg(short, long)]
    pub out: Option<PathBuf>,
    /// Also write `floor-<h>-psi.npy` and `floor-<h>-keepout.npy` into this directory.
    #[arg(
        long,
        help = "Also write floor-<h>-psi.npy and floor-<h>-keepout.npy into this directory"
    )]
    pub psi_dir: Option<PathBuf>,
    /// Relative residual the Laplace solve must reach.
    #[arg(long, default_value_t = 1e-8, value_parser = super::numbers::tolerance, allow_hyphen_values = true)]
    pub tol: f64,
    /// Most CG iterations per floor.
    #[arg(long, default_value_t = 200)]
    pub max_iters: usize,
    /// Segments the firmware's supervisor holds (0: no check).
    #[arg(long, default_value_t = Fit::REFERENCE.segments)]
    pub firmware_segments: u32,
    /// Flash bytes the firmware has for graph.bin (0: no check).
    #[arg(long, default_value_t = Fit::REFERENCE.flash_bytes)]
    pub firmware_flash: u64,
    /// Landmarks for the A* heuristic, 0 to 16 (each costs 4 bytes per segment of flash and
    /// makes a long search cheaper; 0 leaves the geometric heuristic alone: the horizontal
    /// distance plus the climb)
    /// [default: 16, fewer if the graph would not fit --firmware-flash, none for a graph of more than 65535 segments, which no ground station holds].
    #[arg(long,
          value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(0..=MAX_LANDMARKS as u64))]
    pub landmarks: Option<usize>,
}

impl Args {
    /// Checks the arguments, builds and writes the graph; the summary.
    pub fn run(self) -> anyhow::Result<super::Report> {
        let tol = self.tol;
        // The option's parser checks it too; this is for Args built without clap.
        if !(tol > 0.0 && tol < 1.0) {
            anyhow::bail!("--tol must be in (0, 1), got {tol}");
        }
        let out = self.out.unwrap_or_else(|| default_out(&self.city));
        let o = run(&Options {
            city: self.city,
            out,
            psi_dir: self.psi_dir,
            solve: SolveOptions {
                rel_tol: tol,
                max_iters: self.max_iters,
                ..Default::default()
            },
            fit: Fit {
                segments: self.firmware_segments,
                flash_bytes: self.firmware_flash,
            },
            landmarks: self.landmarks,
        })?;
        Ok(super::Report {
            text: o.report,
            with_process_cost: true,
            warnings: o.warnings,
            then_fail: None,
        })
    }
}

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
    /// The firmware the graph must fit.
    pub fit: Fit,
    /// Landmarks for the A* ([`crate::generate::landmarks`]); `None`: as many as fit the
    /// firmware's flash, at most [`landmarks::default_count`] (none for a graph no ground
    /// station holds).
    pub landmarks: Option<usize>,
}

/// What the firmware can hold; a graph beyond it fails the build, naming the limit.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Fit {
    /// Segments the supervisor holds (`SEGS`); 0: no check.
    pub segments: u32,
    /// Bytes of flash for `graph.bin`; 0: no check.
    pub flash_bytes: u64,
}

impl Fit {
    /// The reference firmware on the QEMU board: `ReferenceSupervisor`
    /// ([`skyroad_firmware::REFERENCE_SEGMENTS`] segments) and 4 MiB of flash (QEMU's
    /// mps2-an386) less about 92 KiB for the firmware's code (48 KB today; its RAM state
    /// starts in `.bss` and costs no flash).
    pub const REFERENCE: Fit = Fit {
        segments: skyroad_firmware::REFERENCE_SEGMENTS as u32,
        flash_bytes: 4_100_000,
    };
}

impl Default for Fit {
    /// [`Fit::REFERENCE`].
    fn default() -> Self {
        Self::REFERENCE
    }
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

/// The `--psi-dir` files of floor index `h`: its psi field and its keep-out zones.
fn psi_file_pair(dir: &Path, h: usize) -> (PathBuf, PathBuf) {
    (
        dir.join(format!("floor-{}-psi.npy", h + 1)),
        dir.join(format!("floor-{}-keepout.npy", h + 1)),
    )
}

/// Every `--psi-dir` file of `floors` floors.
fn psi_files(dir: &Path, floors: u32) -> impl Iterator<Item = PathBuf> + '_ {
    (0..floors as usize).flat_map(move |h| {
        let (a, b) = psi_file_pair(dir, h);
        [a, b]
    })
}

/// Runs the command.
pub fn run(opts: &Options) -> anyhow::Result<Outcome> {
    crate::output::refuse_same(&opts.out, &[("the city file", &opts.city)])?;
    let text = crate::input::read(&opts.city, crate::input::limits::CITY, "city file")?;
    let city = City::parse(&text, &opts.city.display().to_string())?;
    let hash: [u8; 32] = Sha256::digest(&text).into();
    if let Some(dir) = &opts.psi_dir {
        // Before the build: the graph and the fields must not land on one file, nor on the city.
        let fields: Vec<PathBuf> = psi_files(dir, city.floors.count).collect();
        let mut outputs = vec![("-o", opts.out.as_path())];
        outputs.extend(fields.iter().map(|p| ("--psi-dir", p.as_path())));
        crate::output::refuse_shared(&outputs)?;
        for f in &fields {
            crate::output::refuse_same(f, &[("the city file", &opts.city)])?;
        }
    }
    // Floors are solved in parallel, one per thread: that many floors' fields at once.
    let cells = u64::from(city.grid.nx) * u64::from(city.grid.ny);
    let at_once = (rayon::current_num_threads() as u64).min(u64::from(city.floors.count));
    // The per-cell fields are only needed to write them out.
    let keep = if opts.psi_dir.is_some() {
        Keep::All
    } else {
        Keep::Graph
    };
    let keep_all = if keep == Keep::All {
        cells * u64::from(city.floors.count) * 12
    } else {
        0
    };
    super::check_memory(
        &format!(
            "{}: grid {} x {} ({at_once} floors solved at once)",
            opts.city.display(),
            city.grid.nx,
            city.grid.ny
        ),
        cells * at_once * super::BYTES_PER_FLOOR_CELL
            + cells * u64::from(city.floors.count) * super::BYTES_PER_CELL_KEPT
            + keep_all,
    )?;
    // The stages on a terminal (cleared when the command ends, before its summary).
    let bar = super::stage_bar();
    let mut built = build_showing(&city, hash, &opts.solve, keep, &bar)?;
    // What the build computed unasked (an explicit --landmarks of the same count keeps it).
    let by_default = landmarks::default_count(built.data.segments.len());
    if let Some(k) = opts.landmarks.filter(|&k| k != by_default) {
        bar.set_message(format!("choosing {k} landmarks (--landmarks)"));
        built.data.landmarks = landmarks::compute(&built.data, k);
    }
    if built.summary.segments == 0 {
        anyhow::bail!(
            "{}: no airspace to fly: keep-out (buildings, no-fly volumes and their {} m clearance) covers every cell of every floor, so the graph would have no segment",
            opts.city.display(),
            city.skyroads.clearance_m
        );
    }
    let encoded =
        |data: &_| encode(data).map_err(|e| anyhow::Error::new(e).context("encoding graph.bin"));
    let mut bytes = encoded(&built.data)?;
    // Landmarks left to the build give way to the flash: as many as fit (4 bytes per segment
    // each, plus 4 for its id and 4 for the unit).
    let mut reduced = None;
    let flash = opts.fit.flash_bytes;
    if opts.landmarks.is_none() && flash > 0 && bytes.len() as u64 > flash {
        let with = built
            .data
            .landmarks
            .as_ref()
            .map_or(0, |l| l.segments.len());
        let len =
            |k| Layout::landmarks_len(built.data.segments.len(), k).map_or(u64::MAX, |l| l as u64);
        let bare = bytes.len() as u64 - len(with);
        let k = (0..=with)
            .rev()
            .find(|&k| bare.saturating_add(len(k)) <= flash)
            .unwrap_or(0);
        bar.set_message(format!(
            "choosing {k} landmarks, as many as the flash holds"
        ));
        built.data.landmarks = landmarks::compute(&built.data, k);
        bytes = encoded(&built.data)?;
        reduced = Some((with, k));
    }
    let crc = u32::from_le_bytes([bytes[16], bytes[17], bytes[18], bytes[19]]);
    let view = GraphView::from_bytes(&bytes).context("re-reading the encoded graph.bin")?;
    let (cell_map_bytes, landmark_bytes) = (view.cell_map_bytes(), view.landmark_bytes());
    let landmark_count = view.landmarks().map_or(0, |l| l.count());
    let n = built.summary.segments;
    if opts.fit.segments > 0 && n > opts.fit.segments as usize {
        // Segments are cut along the flow, so their number goes about as 1 / length.
        let suggest =
            (city.skyroads.segment_length_m * n as f64 / opts.fit.segments as f64 * 1.1).ceil();
        anyhow::bail!(
            "{}: the graph has {n} segments, the firmware's supervisor holds {} (SEGS): raise SEGS in the firmware's Supervisor type and pass --firmware-segments, or use longer segments (skyroads.segment_length_m, now {} m; about {suggest} m should fit; import-geojson --segment-length-m); for the host alone (simulate, demo and the benches hold up to {host} segments) pass --firmware-segments {host}",
            opts.city.display(),
            opts.fit.segments,
            city.skyroads.segment_length_m,
            host = crate::link::sim::HOST_SEGMENTS,
        );
    }
    if opts.fit.flash_bytes > 0 && bytes.len() as u64 > opts.fit.flash_bytes {
        anyhow::bail!(
            "{}: graph.bin is {} bytes ({} of them the cell map), the firmware's flash holds {}: use larger cells (grid.cell_m) or a smaller area, or pass --firmware-flash BYTES for a board with more flash (0: no check)",
            opts.city.display(),
            bytes.len(),
            cell_map_bytes,
            opts.fit.flash_bytes
        );
    }

    // Stage every output first; rename them into place only when all are ready.
    let mut staged = Vec::new();
    if let Some(dir) = &opts.psi_dir {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("{}: cannot create", dir.display()))?;
        let shape = [u64::from(city.grid.ny), u64::from(city.grid.nx)];
        for (h, f) in built.floors.iter().enumerate() {
            let (psi, ko) = psi_file_pair(dir, h);
            let zone: Vec<i32> = f.keepout.zone.iter().map(|&z| z as i32).collect();
            staged.push((
                crate::output::stage(&psi, &super::npy_bytes(shape, &f.field.psi)?)?,
                psi,
            ));
            staged.push((
                crate::output::stage(&ko, &super::npy_bytes(shape, &zone)?)?,
                ko,
            ));
        }
    }
    staged.push((crate::output::stage(&opts.out, &bytes)?, opts.out.clone()));
    for (tmp, _) in staged {
        tmp.commit()?;
    }

    let s = &built.summary;
    let mut warnings = Vec::new();
    if let Some((from, to)) = reduced {
        warnings.push(format!(
            "{to} landmarks instead of {from}, so that graph.bin fits the firmware's {flash} bytes of flash (--firmware-flash): the A* expands more segments on long trips (--landmarks K to choose)"
        ));
    }
    if opts.landmarks.is_none() && by_default == 0 {
        warnings.push(format!(
            "no landmarks: {n} segments are more than a ground station holds ({}, a segment id's range), so no device's search would use them (--landmarks K computes them anyway)",
            landmarks::STATION_SEGMENTS
        ));
    }
    if !s.strongly_connected {
        warnings.push(format!(
            "graph is not strongly connected: {} of {} segments fall outside the largest component ({} components)",
            s.segments - s.largest_component,
            s.segments,
            s.components
        ));
    }
    if let Some(n) = s.routes.backward_hops.filter(|&n| n > 0) {
        warnings.push(format!(
            "{n} passing zones carry a UAS more than half a segment backwards: the only ways out of (or into) segments that would otherwise be unreachable"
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
    if s.merged_stranded > 0 {
        let _ = writeln!(
            report,
            "reachability: {} stranded ends of skyroads (no way out, or no way in, on any floor) merged into their neighbours",
            s.merged_stranded
        );
    }
    report += &crate::quality::report(
        &s.layout,
        Some(&s.routes),
        Some(0.5 * city.skyroads.segment_length_m),
    );
    let lanes = match city.skyroads.lane_width_m {
        Some(w) => format!(
            "{} skyroads cut into lanes of about {w} m, up to {} side by side",
            s.laned_skyroads, s.max_lanes
        ),
        None => "off (skyroads.lane_width_m cuts wide skyroads across their flow too)".into(),
    };
    let _ = writeln!(
        report,
        "segments: the largest {:.0} m2 (one UAS reserves all of it); lanes: {lanes}",
        s.largest_segment_m2
    );
    let _ = writeln!(
        report,
        "laplace: worst relative residual {:.2e}, at most {} CG iterations; stages: floors {:.3} s, reachability {:.3} s, graph {:.3} s, landmarks {:.3} s, route figures {:.3} s, total {:.3} s",
        s.worst_residual,
        s.max_iterations,
        s.floor_seconds,
        s.reach_seconds,
        s.graph_seconds,
        s.landmark_seconds,
        s.route_seconds,
        s.total_seconds
    );
    // What it costs the firmware: flash for the blob; RAM for a supervisor sized to it, with
    // a board build's defaults (the reference configuration's flights and queue, the
    // boards' search slots and path store).
    let _ = writeln!(
        report,
        "firmware: {n} segments of {} (SEGS), {} edges; flash {} bytes of {} ({} B of segment and edge records, {} B of cell map, {} B for {} landmarks); supervisor RAM for exactly this graph about {} KiB",
        opts.fit.segments,
        s.edges,
        bytes.len(),
        opts.fit.flash_bytes,
        bytes.len() - cell_map_bytes - landmark_bytes,
        cell_map_bytes,
        landmark_bytes,
        landmark_count,
        skyroad_firmware::supervisor::ram_bytes(
            n,
            skyroad_firmware::REFERENCE_FLIGHTS,
            skyroad_firmware::REFERENCE_QUEUE,
            skyroad_firmware::BOARD_SEARCH.min(n),
            skyroad_firmware::BOARD_POOL,
        ) / 1024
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
