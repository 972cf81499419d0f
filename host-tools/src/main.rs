//! `host-tools`: the command line of the skyroad C-UTM host side. Parsing only; the work is
//! in `host_tools::cmd`.
use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use host_tools::cmd;
use host_tools::gen_city::GenOptions;
use host_tools::laplace::SolveOptions;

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
    },
    /// Summarise a graph file (and validate it).
    Inspect {
        /// The graph file.
        graph: PathBuf,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// Export the whole graph as JSON.
    Export {
        /// The graph file.
        graph: PathBuf,
        /// Output JSON file.
        #[arg(long = "json")]
        out: PathBuf,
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
    /// Benchmarks against named peers.
    Bench {
        #[command(subcommand)]
        what: Bench,
    },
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

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::BuildGraph {
            city,
            out,
            psi_dir,
            tol,
            max_iters,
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
            })?;
            print!("{}", o.report);
            for w in &o.warnings {
                eprintln!("warning: {w}");
            }
        }
        Command::Inspect { graph, json } => print!("{}", cmd::inspect::run(&graph, json)?),
        Command::Export { graph, out } => cmd::export::run(&graph, &out)?,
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
                print!("{text}");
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
                println!("{}", serde_json::to_string(&b)?);
            } else {
                println!(
                    "astar on {} segments, {} queries: ours {:.1} us median, pathfinding {:.1} us median, ratio {:.2}, costs match: {}",
                    b.segments, b.queries, b.ours_median_us, b.pathfinding_median_us, b.ratio, b.costs_match
                );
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
                println!("{}", serde_json::to_string(&b)?);
            } else {
                println!(
                    "laplace {n} x {n}, {f} floors, {t} threads: {tot:.3} s total, {pf:.3} s median floor, {it} CG iterations max, residual {r:.2e}",
                    n = b.size, f = b.floors, t = b.threads, tot = b.ours_total_s, pf = b.ours_floor_s, it = b.iterations, r = b.rel_residual
                );
                if let (Some(p), Some(t), Some(rf), Some(rt)) =
                    (&b.peer, b.peer_floor_s, b.ratio_per_floor, b.ratio_total)
                {
                    println!("peer {p}: {t:.3} s per floor; ours is {rf:.1}x faster per floor, {rt:.1}x on the whole job");
                }
            }
        }
    }
    Ok(())
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
