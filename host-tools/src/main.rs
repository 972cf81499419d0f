//! `host-tools`: the command line of the skyroad C-UTM host side. A table of contents: each
//! command's arguments, checks, work and report live in its module of `host_tools::cmd`
//! (`Args::run` returns the [`Report`] printed here).
use std::process::ExitCode;

use anyhow::Context as _;
use clap::{Parser, Subcommand};
use host_tools::cmd::{self, Report};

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
    BuildGraph(cmd::build_graph::Args),
    /// Summarise a graph file (and validate it).
    Inspect(cmd::inspect::Args),
    /// Export the whole graph as JSON, or its segments and skyroads as GeoJSON.
    Export(cmd::export::Args),
    /// One flight of a simulation log as a QGroundControl plan.
    Plan(cmd::plan::Args),
    /// Every flight of a simulation log as an ASTM F3548-21 operational intent.
    Intents(cmd::intents::Args),
    /// A flight's mission to a vehicle over MAVLink.
    Mission(cmd::mission::Args),
    /// Turn building footprints in GeoJSON (EPSG:4326) into a city file.
    ImportGeojson(cmd::import_geojson::Args),
    /// Generate a synthetic city like the paper's.
    GenCity(cmd::gen_city::Args),
    /// Run the paper's C-UTM scenario against a ground station over a link.
    Simulate(cmd::simulate::Args),
    /// Send commands to a ground station by hand; prints each reply as a JSON line.
    Link(cmd::link::Args),
    /// The main job: build the example city's graph, run the paper scenario, draw it.
    Demo(cmd::demo::Args),
    /// Draw a graph (one floor, all floors) or a run (at a step, or every step).
    Render(cmd::render::Args),
    /// Benchmarks against named peers.
    Bench(cmd::bench::Args),
}

impl Command {
    fn run(self) -> anyhow::Result<Report> {
        match self {
            Self::BuildGraph(a) => a.run(),
            Self::Inspect(a) => a.run(),
            Self::Export(a) => a.run(),
            Self::Plan(a) => a.run(),
            Self::Intents(a) => a.run(),
            Self::Mission(a) => a.run(),
            Self::ImportGeojson(a) => a.run(),
            Self::GenCity(a) => a.run(),
            Self::Simulate(a) => a.run(),
            Self::Link(a) => a.run(),
            Self::Demo(a) => a.run(),
            Self::Render(a) => a.run(),
            Self::Bench(a) => a.run(),
        }
    }
}

/// Stdout was closed by its reader (`host-tools ... | head`): stop quietly, as ripgrep does.
#[derive(Debug, thiserror::Error)]
#[error("stdout closed")]
struct StdoutClosed;

/// Writes to stdout; a closed pipe is [`StdoutClosed`], not the panic of `print!`.
fn emit(text: &str) -> anyhow::Result<()> {
    use std::io::Write as _;
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Err(StdoutClosed.into()),
        r => r.context("cannot write to stdout"),
    }
}

fn run(cli: Cli, started: std::time::Instant) -> anyhow::Result<()> {
    let report = cli.command.run()?;
    emit(&report.text)?;
    if report.with_process_cost {
        emit(&format!("{}\n", cmd::process_cost(started)))?;
    }
    for w in &report.warnings {
        eprintln!("warning: {w}");
    }
    match report.then_fail {
        Some(e) => Err(anyhow::anyhow!(e)),
        None => Ok(()),
    }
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
