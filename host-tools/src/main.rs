//! `host-tools`: the command line of the skyroad C-UTM host side. Parsing only; the work is
//! in `host_tools::cmd`.
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context as _;
use clap::{Parser, Subcommand};
use host_tools::cmd;
use host_tools::gen_city::GenOptions;
use host_tools::laplace::SolveOptions;

/// Stdout was closed by its reader (`host-tools ... | head`): stop quietly, as ripgrep does.
#[derive(Debug, thiserror::Error)]
#[error("stdout closed")]
struct StdoutClosed;

/// Writes to stdout; a closed pipe is [`StdoutClosed`], not the panic of `print!`.
fn emit(args: std::fmt::Arguments<'_>) -> anyhow::Result<()> {
    use std::io::Write as _;
    let mut out = std::io::stdout().lock();
    match out.write_fmt(args).and_then(|()| out.flush()) {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Err(StdoutClosed.into()),
        r => r.context("cannot write to stdout"),
    }
}

macro_rules! out {
    ($($t:tt)*) => { emit(format_args!($($t)*))? };
}

macro_rules! outln {
    ($($t:tt)*) => { emit(format_args!("{}\n", format_args!($($t)*)))? };
}

#[derive(Parser)]
#[command(
    name = "host-tools",
    version,
    about = "Skyroad C-UTM host tools: build, inspect and export skyroad segment graphs"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Build the segment graph of a city: Laplace solve per floor, skyroads, segments, edges.
    BuildGraph {
        /// The city file (format: docs/city-format.md).
        city: PathBuf,
        /// Output graph file [default: CITY.graph.bin beside the city].
        #[arg(short, long)]
        out: Option<PathBuf>,
        /// Also write floor-<h>-psi.npy and floor-<h>-keepout.npy into this directory.
        #[arg(long)]
        psi_dir: Option<PathBuf>,
        /// Relative residual the Laplace solve must reach.
        #[arg(long, default_value_t = 1e-8)]
        tol: f64,
        /// Most CG iterations per floor.
        #[arg(long, default_value_t = 200)]
        max_iters: usize,
        /// Segments the firmware's supervisor holds (0: no check).
        #[arg(long, default_value_t = 16_384)]
        firmware_segments: u32,
        /// Flash bytes the firmware has for graph.bin (0: no check).
        #[arg(long, default_value_t = 4_100_000)]
        firmware_flash: u64,
    },
    /// Summarise a graph file (and validate it).
    Inspect {
        /// The graph file.
        graph: PathBuf,
        /// The city it was built from (checked): adds the layout figures per floor.
        #[arg(long)]
        city: Option<PathBuf>,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
        /// How the route figures cost a hop between floors (a what-if; the firmware's A*
        /// costs hops as `centre`, the paper's Eq. 6).
        #[arg(long, value_enum, default_value_t = host_tools::quality::HopCost::Centre)]
        hop_cost: host_tools::quality::HopCost,
    },
    /// Export the whole graph as JSON.
    Export {
        /// The graph file.
        graph: PathBuf,
        /// Output JSON file.
        #[arg(long = "json")]
        out: PathBuf,
    },
    /// Turn building footprints in GeoJSON (EPSG:4326) into a city file.
    ImportGeojson {
        /// Buildings: Polygons or MultiPolygons with a height property.
        buildings: PathBuf,
        /// Output city file.
        #[arg(short, long)]
        out: PathBuf,
        /// Grid resolution, metres.
        #[arg(long, default_value_t = 2.0)]
        cell_m: f64,
        /// Only this area: lon0,lat0,lon1,lat1 (degrees); the grid's origin is its SW corner.
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
        bbox: Option<Vec<f64>>,
        /// Height property [default: the first of height, height_m, render_height_m].
        #[arg(long)]
        height_prop: Option<String>,
        /// Unit of the height property.
        #[arg(long, value_parser = ["m", "ft"], default_value = "m")]
        height_unit: String,
        /// Number-of-storeys property, used when a building has no height.
        #[arg(long)]
        levels_prop: Option<String>,
        /// Storey height, metres.
        #[arg(long, default_value_t = 3.0)]
        level_height_m: f64,
        /// Height for buildings with none [default: skip them, and count them].
        #[arg(long, conflicts_with = "skip_missing")]
        default_height_m: Option<f64>,
        /// Skip buildings with no height (the default; counted in the report).
        #[arg(long)]
        skip_missing: bool,
        /// No-fly volumes: GeoJSON polygons with floor_m and ceiling_m properties.
        #[arg(long)]
        no_fly: Option<PathBuf>,
        /// City name.
        #[arg(long)]
        name: Option<String>,
        /// Floors.
        #[arg(long, default_value_t = 8)]
        floors: u32,
        /// Altitude of floor 1, metres.
        #[arg(long, default_value_t = 12.5)]
        first_altitude_m: f64,
        /// Floor spacing, metres.
        #[arg(long, default_value_t = 12.5)]
        spacing_m: f64,
        /// Minimum skyroad width, metres.
        #[arg(long, default_value_t = 10.0)]
        min_width_m: f64,
        /// Segment length, metres.
        #[arg(long, default_value_t = 25.0)]
        segment_length_m: f64,
        /// Clearance around keep-out, metres.
        #[arg(long, default_value_t = 2.5)]
        clearance_m: f64,
        /// Cut skyroads wider than two lanes across their flow into lanes about this wide,
        /// metres (at least --min-width-m; default: no lanes, as in the paper).
        #[arg(long)]
        lane_width_m: Option<f64>,
        /// Turn the city frame (and so the skyroads) to the streets: `auto` (the buildings'
        /// dominant edge direction) or degrees counter-clockwise from east; default: none.
        #[arg(long, value_parser = parse_rotation)]
        rotate: Option<host_tools::import::Rotation>,
        /// Zone-value lattice in minimum widths (0: the paper's exact values; default 1.5).
        #[arg(long)]
        zone_lattice: Option<f64>,
    },
    /// Generate a synthetic city like the paper's.
    GenCity {
        /// RNG seed.
        #[arg(long)]
        seed: u64,
        /// Cells along x.
        #[arg(long, default_value_t = 91)]
        nx: u32,
        /// Cells along y.
        #[arg(long, default_value_t = 91)]
        ny: u32,
        /// Number of buildings.
        #[arg(long, default_value_t = 30)]
        buildings: usize,
        /// Output file [default: print to stdout].
        #[arg(short, long)]
        out: Option<PathBuf>,
    },
    /// Run the paper's C-UTM scenario against a ground station over a link.
    Simulate {
        /// The graph file (must be the one the ground station runs).
        graph: PathBuf,
        #[command(flatten)]
        scenario: ScenarioArgs,
        /// N_T: release travelled segments every this many steps.
        #[arg(long, default_value_t = 50)]
        clear_every: u32,
        /// Requests from CSV (`uas,t_request,start,goal`) instead of random ones.
        #[arg(long)]
        requests: Option<PathBuf>,
        /// sim, tcp:HOST:PORT, unix:PATH or serial:/dev/ttyX[@BAUD].
        #[arg(long, default_value = "sim")]
        link: String,
        /// Per-byte fault rate of the simulated link (drop, flip, duplicate, delay).
        #[arg(long, default_value_t = 0.0)]
        fault_rate: f64,
        /// Probability per step that a flying UAS is held back (exercises overdue handling).
        #[arg(long, default_value_t = 0.0)]
        late_rate: f64,
        /// Close the segments in a box from step FROM until step UNTIL
        /// (`FROM:UNTIL:x0,y0,z0,x1,y1,z1`, metres; repeatable).
        #[arg(long = "close")]
        closures: Vec<host_tools::simulate::Closure>,
        /// Write the flight log (JSON) here.
        #[arg(long)]
        log: Option<PathBuf>,
    },
    /// Send commands to a ground station by hand; prints each reply as a JSON line.
    Link {
        /// sim, tcp:HOST:PORT, unix:PATH or serial:/dev/ttyX[@BAUD].
        #[arg(long, default_value = "sim")]
        link: String,
        /// The graph (required by --link sim; checked against the device otherwise).
        #[arg(long)]
        graph: Option<PathBuf>,
        /// A JSON-lines file of commands (serde form: "Status", {"Tick":{"k":5}}, ...).
        #[arg(long)]
        file: Option<PathBuf>,
        /// One command.
        #[command(subcommand)]
        command: Option<LinkCommand>,
    },
    /// The main job: build the example city's graph, run the paper scenario, draw it.
    Demo {
        /// Output directory.
        #[arg(long, default_value = "demo-out")]
        out: PathBuf,
        /// The city.
        #[arg(long, default_value = "examples/paper-91.json")]
        city: PathBuf,
        #[command(flatten)]
        scenario: ScenarioArgs,
        /// Picture width, pixels.
        #[arg(long, default_value_t = 2600)]
        width: u32,
        /// Picture height, pixels.
        #[arg(long, default_value_t = 1100)]
        height: u32,
    },
    /// Draw a graph (one floor, all floors) or a run (at a step, or every step).
    Render {
        /// The graph file.
        graph: PathBuf,
        /// One floor (1-based).
        #[arg(long, conflicts_with_all = ["all_floors", "log"])]
        floor: Option<u16>,
        /// All floors in a grid.
        #[arg(long, conflicts_with = "log")]
        all_floors: bool,
        /// A simulate log, with --at K or --frames DIR.
        #[arg(long)]
        log: Option<PathBuf>,
        /// The step to draw.
        #[arg(long, requires = "log")]
        at: Option<u32>,
        /// One picture per step (see --every) into this directory.
        #[arg(long, requires = "log", conflicts_with = "at")]
        frames: Option<PathBuf>,
        /// With --frames: every this many steps.
        #[arg(long, default_value_t = 1)]
        every: u32,
        /// The city the graph was built from: streamlines and buildings (checked by hash).
        #[arg(long)]
        city: Option<PathBuf>,
        /// Output file, .png or .svg.
        #[arg(short, long)]
        out: Option<PathBuf>,
        /// Width, pixels.
        #[arg(long, default_value_t = 1200)]
        width: u32,
        /// Height, pixels.
        #[arg(long, default_value_t = 1000)]
        height: u32,
    },
    /// Benchmarks against named peers.
    Bench {
        #[command(subcommand)]
        what: Bench,
    },
}

/// The paper's scenario: how many UAS, how long, which random draw (defaults: the paper's).
#[derive(clap::Args, Clone, Copy)]
struct ScenarioArgs {
    /// UAS, one random request each (simulate: ignored with --requests).
    #[arg(long, default_value_t = 20)]
    uas: u32,
    /// Steps to simulate.
    #[arg(long, default_value_t = 500)]
    steps: u32,
    /// Seed of the random requests (and, in simulate, of delays and link faults).
    #[arg(long, default_value_t = 1)]
    seed: u64,
}

impl ScenarioArgs {
    fn config(self) -> host_tools::simulate::ScenarioConfig {
        host_tools::simulate::ScenarioConfig {
            uas: self.uas,
            steps: self.steps,
            seed: self.seed,
            ..Default::default()
        }
    }
}

#[derive(Subcommand)]
enum LinkCommand {
    /// Open a session; print the device's identity and capacities.
    Hello,
    /// The firmware's, the protocol's and the graph format's versions.
    Version,
    /// Counters.
    Status,
    /// Ask for a path.
    Submit {
        /// The UAS.
        #[arg(long)]
        uas: u32,
        /// Start segment.
        #[arg(long)]
        start: u32,
        /// Goal segment.
        #[arg(long)]
        goal: u32,
        /// Submission step [default: 0].
        #[arg(long, default_value_t = 0)]
        at: u32,
    },
    /// Report segments completed.
    Progress {
        /// The UAS.
        #[arg(long)]
        uas: u32,
        /// Segments completed.
        #[arg(long)]
        completed: u16,
    },
    /// Report arrival.
    Arrived {
        /// The UAS.
        #[arg(long)]
        uas: u32,
    },
    /// Withdraw a flight or request.
    Cancel {
        /// The UAS.
        #[arg(long)]
        uas: u32,
    },
    /// Close segments (comma-separated ids).
    Close {
        /// Segment ids, e.g. 3,4,5.
        #[arg(value_delimiter = ',')]
        segments: Vec<u32>,
    },
    /// Reopen segments (comma-separated ids).
    Reopen {
        /// Segment ids.
        #[arg(value_delimiter = ',')]
        segments: Vec<u32>,
    },
    /// Advance the clock to step K.
    Tick {
        /// The step.
        k: u32,
    },
    /// One flight with its path.
    Flight {
        /// The UAS.
        #[arg(long)]
        uas: u32,
    },
}

fn link_command(c: LinkCommand) -> anyhow::Result<skyroad_shared::protocol::Command> {
    use skyroad_shared::protocol::{Area, Command as C, Endpoint, MAX_AREA_IDS};
    let ids = |v: Vec<u32>| {
        heapless::Vec::<u32, MAX_AREA_IDS>::from_slice(&v)
            .map_err(|()| anyhow::anyhow!("at most {MAX_AREA_IDS} segment ids per command"))
    };
    Ok(match c {
        LinkCommand::Hello => C::Hello,
        LinkCommand::Version => C::Version,
        LinkCommand::Status => C::Status,
        LinkCommand::Submit {
            uas,
            start,
            goal,
            at,
        } => C::Submit {
            uas,
            start: Endpoint::Segment(start),
            goal: Endpoint::Segment(goal),
            submitted: at,
        },
        LinkCommand::Progress { uas, completed } => C::Progress { uas, completed },
        LinkCommand::Arrived { uas } => C::Arrived { uas },
        LinkCommand::Cancel { uas } => C::Cancel { uas },
        LinkCommand::Close { segments } => C::Close(Area::Segments(ids(segments)?)),
        LinkCommand::Reopen { segments } => C::Reopen(Area::Segments(ids(segments)?)),
        LinkCommand::Tick { k } => C::Tick { k },
        LinkCommand::Flight { uas } => C::GetFlight { uas },
    })
}

#[derive(Subcommand)]
enum Bench {
    /// The firmware's bounded A* against the `pathfinding` crate's astar on one graph.
    Astar {
        /// The graph file.
        graph: PathBuf,
        /// Number of random reachable start/goal pairs.
        #[arg(long, default_value_t = 1000)]
        queries: usize,
        /// RNG seed for the pairs.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// `simulate` through the in-process link: time, cost per command, bytes per allocation.
    Simulate {
        /// The graph file.
        graph: PathBuf,
        /// UAS.
        #[arg(long, default_value_t = 1000)]
        uas: u32,
        /// Steps.
        #[arg(long, default_value_t = 10_000)]
        steps: u32,
        /// Seed.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// The firmware in QEMU under -icount shift=0: Cortex-M4 instructions per allocation,
    /// per release step and per frame over the paper scenario.
    Firmware {
        /// The graph file (the one built into the firmware).
        graph: PathBuf,
        /// The firmware ELF [default: the board's release build].
        #[arg(long)]
        elf: Option<PathBuf>,
        #[command(flatten)]
        scenario: ScenarioArgs,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// The whole build of a city (as build-graph) against a Python peer's Laplace solves of
    /// the same floors alone.
    Build {
        /// The city file.
        city: PathBuf,
        /// Relative residual.
        #[arg(long, default_value_t = 1e-8)]
        tol: f64,
        /// Also solve every floor's Laplace system with a Python peer: pyamg or spsolve.
        #[arg(long)]
        peer: Option<String>,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// The Laplace solver on random floors with 15% keep-out.
    Laplace {
        /// Grid side, cells.
        #[arg(long, default_value_t = 2048)]
        size: usize,
        /// Floors.
        #[arg(long, default_value_t = 8)]
        floors: usize,
        /// Relative residual.
        #[arg(long, default_value_t = 1e-8)]
        tol: f64,
        /// Also solve the first floor with a Python peer: pyamg or spsolve.
        #[arg(long)]
        peer: Option<String>,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
}

/// Runs one command; `started` is when the process began (for the cost lines).
fn run(cli: Cli, started: std::time::Instant) -> anyhow::Result<()> {
    match cli.command {
        Command::BuildGraph {
            city,
            out,
            psi_dir,
            tol,
            max_iters,
            firmware_segments,
            firmware_flash,
        } => {
            if !(tol > 0.0 && tol < 1.0) {
                anyhow::bail!("--tol must be in (0, 1), got {tol}");
            }
            let out = out.unwrap_or_else(|| cmd::build_graph::default_out(&city));
            let o = cmd::build_graph::run(&cmd::build_graph::Options {
                city,
                out,
                psi_dir,
                solve: SolveOptions {
                    rel_tol: tol,
                    max_iters,
                    ..Default::default()
                },
                fit: cmd::build_graph::Fit {
                    segments: firmware_segments,
                    flash_bytes: firmware_flash,
                },
            })?;
            out!("{}", o.report);
            outln!("{}", cmd::process_cost(started));
            for w in &o.warnings {
                eprintln!("warning: {w}");
            }
        }
        Command::Inspect {
            graph,
            city,
            json,
            hop_cost,
        } => {
            out!(
                "{}",
                cmd::inspect::run(&graph, city.as_deref(), json, hop_cost)?
            )
        }
        Command::Export { graph, out } => cmd::export::run(&graph, &out)?,
        Command::ImportGeojson {
            buildings,
            out,
            cell_m,
            bbox,
            height_prop,
            height_unit,
            levels_prop,
            level_height_m,
            default_height_m,
            skip_missing: _,
            no_fly,
            name,
            floors,
            first_altitude_m,
            spacing_m,
            min_width_m,
            segment_length_m,
            clearance_m,
            lane_width_m,
            rotate,
            zone_lattice,
        } => {
            if let Some(b) = &bbox {
                if b.len() != 4 {
                    anyhow::bail!(
                        "--bbox: expected lon0,lat0,lon1,lat1, got {} numbers",
                        b.len()
                    );
                }
            }
            let (mut fl, mut sk) = host_tools::import::default_settings();
            fl.count = floors;
            fl.first_altitude_m = first_altitude_m;
            fl.spacing_m = spacing_m;
            sk.min_width_m = min_width_m;
            sk.segment_length_m = segment_length_m;
            sk.clearance_m = clearance_m;
            sk.lane_width_m = lane_width_m;
            sk.zone_lattice = zone_lattice;
            let report = cmd::import_geojson::run(
                &buildings,
                no_fly.as_deref(),
                &out,
                &host_tools::import::ImportOptions {
                    name,
                    cell_m,
                    bbox: bbox.map(|b| [b[0], b[1], b[2], b[3]]),
                    heights: host_tools::import::HeightRules {
                        prop: height_prop,
                        feet: height_unit == "ft",
                        levels_prop,
                        level_height_m,
                        default_height_m,
                    },
                    floors: fl,
                    skyroads: sk,
                    rotation: rotate.unwrap_or_default(),
                },
            )?;
            outln!("{report}\nwrote {}", out.display());
            outln!("{}", cmd::process_cost(started));
        }
        Command::GenCity {
            seed,
            nx,
            ny,
            buildings,
            out,
        } => {
            let text = cmd::gen_city::run(
                &GenOptions {
                    seed,
                    nx,
                    ny,
                    buildings,
                },
                out.as_deref(),
            )?;
            if out.is_none() {
                out!("{text}");
            }
        }
        Command::Simulate {
            graph,
            scenario,
            clear_every,
            requests,
            link,
            fault_rate,
            late_rate,
            closures,
            log,
        } => {
            let o = cmd::simulate::run(&cmd::simulate::Options {
                graph,
                scenario: host_tools::simulate::ScenarioConfig {
                    clear_every,
                    late_rate,
                    fault_rate,
                    closures,
                    ..scenario.config()
                },
                requests,
                link,
                log,
            })?;
            out!("{}", o.report);
        }
        Command::Demo {
            out,
            city,
            scenario,
            width,
            height,
        } => {
            check_size(width, height)?;
            let o = cmd::demo::run(
                &city,
                &out,
                &scenario.config(),
                host_tools::render::Size { width, height },
            )?;
            out!("{}", o.report);
        }
        Command::Render {
            graph,
            floor,
            all_floors,
            log,
            at,
            frames,
            every,
            city,
            out,
            width,
            height,
        } => {
            use cmd::render::What;
            check_size(width, height)?;
            let what = match (floor, all_floors, log, at, frames) {
                (Some(h), false, None, None, None) => What::Floor(h),
                (None, true, None, None, None) => What::AllFloors,
                (None, false, Some(l), Some(k), None) => What::At(l, k),
                (None, false, Some(l), None, Some(d)) => What::Frames(l, d, every),
                _ => anyhow::bail!(
                    "give one of --floor H, --all-floors, --log LOG --at K, --log LOG --frames DIR"
                ),
            };
            outln!(
                "{}",
                cmd::render::run(
                    &graph,
                    city.as_deref(),
                    &what,
                    out.as_deref(),
                    host_tools::render::Size { width, height }
                )?
            );
        }
        Command::Link {
            link,
            graph,
            file,
            command,
        } => {
            let mut cmds = match &file {
                Some(f) => cmd::link::read_commands(f)?,
                None => Vec::new(),
            };
            if let Some(c) = command {
                cmds.push(link_command(c)?);
            }
            if cmds.is_empty() {
                anyhow::bail!("give a command or --file COMMANDS.jsonl");
            }
            for line in cmd::link::run(&link, graph.as_deref(), &cmds)? {
                outln!("{line}");
            }
        }
        Command::Bench {
            what:
                Bench::Astar {
                    graph,
                    queries,
                    seed,
                    json,
                },
        } => {
            let b = cmd::bench::astar(&graph, queries, seed)?;
            if json {
                outln!("{}", serde_json::to_string(&b)?);
            } else {
                outln!(
                    "astar on {} segments, {} queries: ours {:.1} us median, pathfinding {:.1} us median, ratio {:.2}, costs match: {}",
                    b.segments, b.queries, b.ours_median_us, b.pathfinding_median_us, b.ratio, b.costs_match
                );
            }
        }
        Command::Bench {
            what:
                Bench::Simulate {
                    graph,
                    uas,
                    steps,
                    seed,
                    json,
                },
        } => {
            let b = cmd::bench::simulate(&graph, uas, steps, seed)?;
            if json {
                outln!("{}", serde_json::to_string(&b)?);
            } else {
                outln!(
                    "simulate {} UAS x {} steps over the sim link: {:.3} s ({} commands, {:.2} us each); allocation exchange {:.1} bytes mean, {} max = {:.2} ms at 115200 baud",
                    b.uas, b.steps, b.seconds, b.commands, b.us_per_command, b.bytes_per_allocation, b.max_bytes_per_allocation, b.round_trip_ms_115200
                );
            }
        }
        Command::Bench {
            what:
                Bench::Firmware {
                    graph,
                    elf,
                    scenario: ScenarioArgs { uas, steps, seed },
                    json,
                },
        } => {
            let elf = elf.unwrap_or_else(host_tools::link::qemu::default_elf);
            let b = cmd::bench::firmware(&graph, &elf, uas, steps, seed)?;
            if json {
                outln!("{}", serde_json::to_string(&b)?);
            } else {
                for (name, f) in [
                    ("allocation", &b.allocation),
                    ("release step", &b.release_step),
                    ("frame", &b.frame),
                ] {
                    outln!(
                        "{name:<14} {:>5} samples: median {:>8} instructions ({:>7.1} us at 168 MHz), worst {:>8} ({:>7.1} us)",
                        f.count, f.median, f.median_us_168mhz, f.worst, f.worst_us_168mhz
                    );
                }
                outln!(
                    "budget per allocation {} instructions: {}",
                    b.allocation_budget,
                    if b.within_budget { "met" } else { "EXCEEDED" }
                );
            }
            if !b.within_budget {
                anyhow::bail!("an allocation exceeded the budget");
            }
        }
        Command::Bench {
            what:
                Bench::Build {
                    city,
                    tol,
                    peer,
                    json,
                },
        } => {
            let b = cmd::bench::build(&city, tol, peer.as_deref())?;
            if json {
                outln!("{}", serde_json::to_string(&b)?);
            } else {
                outln!(
                    "build {} x {}, {} floors: {:.3} s whole build ({:.3} s in the floor stages, {:.3} s of Laplace solves summed over floors, {:.3} s of route figures), {} segments",
                    b.grid[0], b.grid[1], b.floors, b.ours_build_s, b.ours_floors_s, b.ours_solve_s, b.ours_routes_s, b.segments
                );
                if let (Some(p), Some(t), Some(r)) = (&b.peer, b.peer_solve_s, b.ratio) {
                    outln!("peer {p}: {t:.3} s for the same floors' Laplace solves alone; the whole build is {r:.1}x faster");
                }
            }
        }
        Command::Bench {
            what:
                Bench::Laplace {
                    size,
                    floors,
                    tol,
                    peer,
                    json,
                },
        } => {
            let b = cmd::bench::laplace(size, floors, tol, peer.as_deref())?;
            if json {
                outln!("{}", serde_json::to_string(&b)?);
            } else {
                outln!(
                    "laplace {n} x {n}, {f} floors, {t} threads: {tot:.3} s total, {pf:.3} s median floor, {it} CG iterations max, residual {r:.2e}",
                    n = b.size, f = b.floors, t = b.threads, tot = b.ours_total_s, pf = b.ours_floor_s, it = b.iterations, r = b.rel_residual
                );
                if let (Some(p), Some(t), Some(rf), Some(rt)) =
                    (&b.peer, b.peer_floor_s, b.ratio_per_floor, b.ratio_total)
                {
                    outln!("peer {p}: {t:.3} s per floor; ours is {rf:.1}x faster per floor, {rt:.1}x on the whole job");
                }
            }
        }
    }
    Ok(())
}

fn check_size(width: u32, height: u32) -> anyhow::Result<()> {
    if !(200..=8000).contains(&width) || !(200..=8000).contains(&height) {
        anyhow::bail!("--width and --height must be 200..=8000 pixels, got {width} x {height}");
    }
    Ok(())
}

fn main() -> ExitCode {
    let started = std::time::Instant::now();
    // Ctrl-C or SIGTERM during a write must not leave a half-written temporary file.
    if let Err(e) = host_tools::output::install_signal_cleanup() {
        eprintln!("warning: {e:#}");
    }
    match run(Cli::parse(), started) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) if e.is::<StdoutClosed>() => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// `--rotate auto` or a number of degrees.
fn parse_rotation(s: &str) -> Result<host_tools::import::Rotation, String> {
    use host_tools::import::Rotation;
    if s.eq_ignore_ascii_case("auto") {
        return Ok(Rotation::Auto);
    }
    match s.parse::<f64>() {
        Ok(d) if d.is_finite() => Ok(Rotation::Degrees(d)),
        _ => Err(format!(
            "expected `auto` or a finite number of degrees, got `{s}`"
        )),
    }
}
