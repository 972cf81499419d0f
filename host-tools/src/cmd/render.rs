//! `host-tools render GRAPH.bin ...`: pictures of a graph and of a run.
use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use sha2::{Digest, Sha256};

use crate::city::City;
use crate::generate::laplace::SolveOptions;
use crate::render::{self, Scene, Size};
use crate::simulate::SimLog;

/// `render`'s arguments.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The graph file.
    pub graph: PathBuf,
    /// One floor (1-based).
    #[arg(long, conflicts_with_all = ["all_floors", "log"])]
    pub floor: Option<u16>,
    /// All floors in a grid.
    #[arg(long, conflicts_with = "log")]
    pub all_floors: bool,
    /// A simulate log, with --at K or --frames DIR.
    #[arg(long)]
    pub log: Option<PathBuf>,
    /// The step to draw.
    #[arg(long, requires = "log")]
    pub at: Option<u32>,
    /// One picture per step (see --every) into this directory.
    #[arg(long, requires = "log", conflicts_with = "at")]
    pub frames: Option<PathBuf>,
    /// Every path allocated over the run, per floor and in 3D.
    #[arg(long, requires = "log", conflicts_with_all = ["at", "frames"])]
    pub all_paths: bool,
    /// With --frames: every this many steps.
    #[arg(long, default_value_t = 1)]
    pub every: u32,
    /// The city the graph was built from: streamlines and buildings (checked by hash).
    #[arg(long)]
    pub city: Option<PathBuf>,
    /// Output file, .png or .svg.
    #[arg(short, long)]
    pub out: Option<PathBuf>,
    /// Width, pixels.
    #[arg(long, default_value_t = 1200)]
    pub width: u32,
    /// Height, pixels.
    #[arg(long, default_value_t = 1000)]
    pub height: u32,
}

impl Args {
    /// Draws; what was written.
    pub fn run(self) -> anyhow::Result<super::Report> {
        let size = size(self.width, self.height)?;
        let what = match (self.floor, self.all_floors, self.log, self.at, self.frames) {
            (Some(h), false, None, None, None) => What::Floor(h),
            (None, true, None, None, None) => What::AllFloors,
            (None, false, Some(l), None, None) if self.all_paths => What::AllPaths(l),
            (None, false, Some(l), Some(k), None) => What::At(l, k),
            (None, false, Some(l), None, Some(d)) => What::Frames(l, d, self.every),
            _ => bail!(
                "give one of --floor H, --all-floors, --log LOG --at K, --log LOG --frames DIR, --log LOG --all-paths"
            ),
        };
        let text = run(
            &self.graph,
            self.city.as_deref(),
            &what,
            self.out.as_deref(),
            size,
        )?;
        Ok(super::Report::text(text + "\n"))
    }
}

/// A picture size from `--width` and `--height`, checked.
pub fn size(width: u32, height: u32) -> anyhow::Result<Size> {
    if !(200..=8000).contains(&width) || !(200..=8000).contains(&height) {
        bail!("--width and --height must be 200..=8000 pixels, got {width} x {height}");
    }
    Ok(Size { width, height })
}

/// What to draw.
#[derive(Clone, Debug)]
pub enum What {
    /// One floor, 1-based.
    Floor(u16),
    /// Every floor.
    AllFloors,
    /// A run at step K.
    At(PathBuf, u32),
    /// A run, one picture per `every` steps into a directory.
    Frames(PathBuf, PathBuf, u32),
    /// Every path allocated over a run.
    AllPaths(PathBuf),
}

/// psi per floor of `city`, after checking it is the city `graph` was built from.
pub fn psi_of(
    city_path: &Path,
    city: &City,
    graph_hash: [u8; 32],
) -> anyhow::Result<Vec<Vec<f64>>> {
    let text = crate::input::read(city_path, crate::input::limits::CITY, "city file")?;
    let hash: [u8; 32] = Sha256::digest(&text).into();
    if hash != graph_hash {
        bail!(
            "{}: not the city this graph was built from (its SHA-256 differs from the graph's)",
            city_path.display()
        );
    }
    let built = crate::generate::build(city, hash, &SolveOptions::default())?;
    Ok(built.floors.into_iter().map(|f| f.field.psi).collect())
}

/// A `simulate --log` file of either policy: they are told apart by the time-windows log's
/// `reservation` key (a whole-path log has none).
#[derive(Debug)]
pub enum AnyLog {
    /// The paper's whole-path lock (`simulate --log`).
    WholePath(Box<SimLog>),
    /// Reserving in time (`simulate --reservation time-windows --log`).
    TimeWindows(Box<crate::policy_comparison::TimedLog>),
}

/// Reads a `simulate --log` file of either policy.
pub fn read_any_log(path: &Path) -> anyhow::Result<AnyLog> {
    let text = crate::input::read(path, crate::input::limits::LOG, "log")?;
    let timed = serde_json::from_slice::<serde_json::Value>(&text)
        .ok()
        .is_some_and(|v| v["reservation"] == crate::policy_comparison::TIME_WINDOWS_LOG);
    Ok(if timed {
        AnyLog::TimeWindows(
            serde_json::from_slice(&text)
                .with_context(|| format!("{}: not a time-windows log", path.display()))?,
        )
    } else {
        AnyLog::WholePath(
            serde_json::from_slice(&text)
                .with_context(|| format!("{}: not a simulate log", path.display()))?,
        )
    })
}

/// Reads a whole-path `simulate --log` file; a time-windows log is refused as such.
pub fn read_log(path: &Path) -> anyhow::Result<SimLog> {
    match read_any_log(path)? {
        AnyLog::WholePath(log) => Ok(*log),
        AnyLog::TimeWindows(_) => anyhow::bail!(
            "{}: a time-windows log (simulate --reservation time-windows): this reads the logs of whole-path runs",
            path.display()
        ),
    }
}

/// Reads a whole-path log and checks it with [`check_log_for`].
pub fn read_log_for(path: &Path, g: &skyroad_shared::GraphView<'_>) -> anyhow::Result<SimLog> {
    let log = read_log(path)?;
    check_log_for(path, &log, g)?;
    Ok(log)
}

/// Checks that the whole-path log read from `path` belongs to `g` and is whole: its graph
/// CRC is the graph's, and it records as many steps as its settings say.
pub fn check_log_for(
    path: &Path,
    log: &SimLog,
    g: &skyroad_shared::GraphView<'_>,
) -> anyhow::Result<()> {
    let crc = g.header().crc;
    match log.graph_crc {
        Some(c) if c == crc => {}
        Some(c) => anyhow::bail!(
            "{}: the log is of the graph with CRC {c:#010x}, not of this graph ({crc:#010x}): give the graph the simulation ran on",
            path.display()
        ),
        None => anyhow::bail!(
            "{}: graph_crc: the log does not say which graph it is of (written by an older host-tools): run simulate again",
            path.display()
        ),
    }
    if log.reserved.len() as u64 != u64::from(log.config.steps) {
        anyhow::bail!(
            "{}: config.steps: the log says {} steps but records {}",
            path.display(),
            log.config.steps,
            log.reserved.len()
        );
    }
    Ok(())
}

/// Checks that the time-windows log read from `path` is of `g`.
pub fn check_timed_log_for(
    path: &Path,
    log: &crate::policy_comparison::TimedLog,
    g: &skyroad_shared::GraphView<'_>,
) -> anyhow::Result<()> {
    let crc = g.header().crc;
    if log.graph_crc != crc {
        anyhow::bail!(
            "{}: the log is of the graph with CRC {:#010x}, not of this graph ({crc:#010x}): give the graph the simulation ran on",
            path.display(),
            log.graph_crc
        );
    }
    Ok(())
}

/// Runs `render`; returns what was written.
pub fn run(
    graph: &Path,
    city: Option<&Path>,
    what: &What,
    out: Option<&Path>,
    size: Size,
) -> anyhow::Result<String> {
    if let Some(out) = out {
        let mut inputs = vec![("the graph file", graph)];
        inputs.extend(city.map(|p| ("the city file", p)));
        if let What::At(log, _) | What::AllPaths(log) = what {
            inputs.push(("the log", log.as_path()));
        }
        crate::output::refuse_same(out, &inputs)?;
    }
    let bytes = super::inspect::load(graph)?;
    let g = super::inspect::view(graph, &bytes)?;
    let loaded = match city {
        Some(p) => Some(City::load(p)?),
        None => None,
    };
    let psi = match (city, &loaded) {
        (Some(p), Some(c)) => Some(psi_of(p, c, g.header().city_hash)?),
        _ => None,
    };
    let scene = Scene {
        graph: g,
        psi,
        city: loaded.as_ref(),
    };
    let need_out = || out.context("give the output file with -o OUT.png or OUT.svg");
    Ok(match what {
        What::Floor(h) => {
            let h = h.checked_sub(1).context("--floor counts from 1")?;
            render::floor(&scene, h, need_out()?, size)?;
            format!("wrote {}", need_out()?.display())
        }
        What::AllFloors => {
            render::all_floors(&scene, need_out()?, size)?;
            format!("wrote {}", need_out()?.display())
        }
        What::At(path, k) => {
            let log = read_log_for(path, &g)?;
            if *k >= log.config.steps {
                anyhow::bail!(
                    "--at {k}: the log {} covers steps 0..{}",
                    path.display(),
                    log.config.steps
                );
            }
            render::at_step(&scene, &log, *k, need_out()?, size)?;
            format!("wrote {}", need_out()?.display())
        }
        What::AllPaths(path) => {
            let log = read_log_for(path, &g)?;
            render::all_paths(&scene, &log, need_out()?, size)?;
            format!("wrote {}", need_out()?.display())
        }
        What::Frames(path, dir, every) => {
            if *every == 0 {
                anyhow::bail!("--every must be at least 1");
            }
            let log = read_log_for(path, &g)?;
            let frames = log.config.steps.div_ceil(*every);
            if frames > render::MAX_FRAMES {
                anyhow::bail!(
                    "{}: {} steps every {every} make {frames} pictures, more than {}: raise --every",
                    path.display(),
                    log.config.steps,
                    render::MAX_FRAMES
                );
            }
            let n = render::frames(&scene, &log, dir, *every, size)?;
            format!("wrote {n} pictures into {}", dir.display())
        }
    })
}
