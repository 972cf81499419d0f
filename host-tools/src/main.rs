//! `host-tools`: the command line of the skyroad C-UTM host side. A table of contents: each
//! command's arguments, checks, work and report live in its module of `host_tools::cmd`
//! (`Args::run` returns the [`Report`] printed here).
use std::process::ExitCode;

use anyhow::Context as _;
use clap::{CommandFactory as _, Parser, Subcommand};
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
    /// Shell completions for host-tools, on stdout: `host-tools completions bash >
    /// ~/.local/share/bash-completion/completions/host-tools` (zsh: a `_host-tools` file on
    /// `$fpath`; fish: `~/.config/fish/completions/host-tools.fish`).
    Completions {
        /// The shell.
        #[arg(value_enum)]
        shell: clap_complete::Shell,
    },
    /// Man pages of host-tools and of each of its commands, from the same definitions as
    /// `--help`: `host-tools man --out-dir ~/.local/share/man/man1`, then `man host-tools-build-graph`.
    Man {
        /// The directory the pages go in (created if missing).
        #[arg(long, default_value = ".")]
        out_dir: std::path::PathBuf,
        /// Instead, the whole command reference as one Markdown page on stdout (the
        /// manual's `docs/cli-reference.md`).
        #[arg(long, conflicts_with = "out_dir")]
        markdown: bool,
    },
}

/// Writes the man page of `cmd` (a built command: its subcommands have their display names,
/// `host-tools-mission-upload`) and of each of its subcommands, recursively, into `dir`;
/// returns the files written.
fn man_pages(
    cmd: &clap::Command,
    dir: &std::path::Path,
) -> anyhow::Result<Vec<std::path::PathBuf>> {
    let name = cmd.get_display_name().unwrap_or(cmd.get_name()).to_string();
    let mut buf = Vec::new();
    clap_mangen::Man::new(cmd.clone())
        .render(&mut buf)
        .with_context(|| format!("rendering the man page of {name}"))?;
    let path = dir.join(format!("{name}.1"));
    host_tools::output::write(&path, &buf)?;
    let mut written = vec![path];
    for sub in cmd.get_subcommands().filter(|s| s.get_name() != "help") {
        written.extend(man_pages(sub, dir)?);
    }
    Ok(written)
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
            Self::Completions { shell } => {
                let mut buf = Vec::new();
                clap_complete::generate(shell, &mut Cli::command(), "host-tools", &mut buf);
                Ok(Report::text(
                    String::from_utf8(buf).context("the completion script is not UTF-8")?,
                ))
            }
            Self::Man { markdown: true, .. } => {
                let options = clap_markdown::MarkdownOptions::new()
                    .title("Command reference".to_string())
                    .show_footer(false);
                Ok(Report::text(clap_markdown::help_markdown_command_custom(
                    &Cli::command(),
                    &options,
                )))
            }
            Self::Man { out_dir, .. } => {
                std::fs::create_dir_all(&out_dir)
                    .with_context(|| format!("cannot create {}", out_dir.display()))?;
                let mut cli = Cli::command();
                cli.build();
                let pages = man_pages(&cli, &out_dir)?;
                Ok(Report::text(format!(
                    "wrote {} man pages into {}\n",
                    pages.len(),
                    out_dir.display()
                )))
            }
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
