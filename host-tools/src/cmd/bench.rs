//! `host-tools bench laplace --size N --floors F [--peer pyamg|spsolve] [--json]`.
//!
//! Solves F floors of N x N cells with 15% random rectangular keep-out (the floors in
//! parallel, as `build-graph` does), and, with `--peer`, the first floor with the named Python
//! peer on the same machine in the same run, so the ratio is fair on a noisy machine.
use std::path::Path;
use std::process::Command;
use std::time::Instant;

use anyhow::{bail, Context};
use rayon::prelude::*;
use serde::Serialize;

use crate::generate::laplace::{bench_problem, SolveOptions};

/// `bench`'s arguments: which benchmark.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The benchmark.
    #[command(subcommand)]
    pub what: Bench,
}

/// The benchmarks, each against a named peer measured in the same run.
#[derive(clap::Subcommand, Debug)]
pub enum Bench {
    /// The firmware's bounded A* against the `pathfinding` crate's astar on one graph.
    Astar {
        /// The graph file.
        graph: std::path::PathBuf,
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
        graph: std::path::PathBuf,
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
        graph: std::path::PathBuf,
        /// The firmware ELF [default: the board's release build].
        #[arg(long)]
        elf: Option<std::path::PathBuf>,
        /// UAS, one random request each.
        #[arg(long, default_value_t = 20)]
        uas: u32,
        /// Steps to simulate.
        #[arg(long, default_value_t = 500)]
        steps: u32,
        /// Seeds of the random requests, comma-separated: the scenario is run once a seed
        /// (each on a fresh device), each reported, and the budget holds for the worst.
        #[arg(long, value_delimiter = ',', num_args = 1.., default_value = "1")]
        seed: Vec<u64>,
        /// The reservation policy the firmware was built with (`time-windows`: the board's
        /// `--features time-windows`; the hello must agree). Budgets per allocation: 1 000 000
        /// instructions whole-path, 2 000 000 time-windows.
        #[arg(long, value_enum, default_value_t = FirmwarePolicy::WholePath)]
        policy: FirmwarePolicy,
        /// For a firmware provisioned with a signing key (`SKYROAD_KEY_FILE`): the key, so
        /// every frame is signed and every reply checked; with `--unsigned-elf`, the same
        /// scenario on that firmware without a key too, and the difference per frame.
        #[arg(long)]
        key_file: Option<std::path::PathBuf>,
        /// With --key-file: the same firmware built without a key (the peer of the run).
        #[arg(long, requires = "key_file")]
        unsigned_elf: Option<std::path::PathBuf>,
        /// The most instructions the worst allocation may cost [default: the policy's
        /// budget for the paper's city, above].
        #[arg(long)]
        budget_worst: Option<u32>,
        /// The most instructions the median allocation may cost [default: none].
        #[arg(long)]
        budget_median: Option<u32>,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// The whole build of a city (as build-graph) against a Python peer's Laplace solves of
    /// the same floors alone.
    Build {
        /// The city file.
        city: std::path::PathBuf,
        /// Relative residual.
        #[arg(long, default_value_t = 1e-8, value_parser = super::numbers::tolerance)]
        tol: f64,
        /// Also solve every floor's Laplace system with a Python peer: pyamg or spsolve.
        #[arg(long)]
        peer: Option<String>,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// The paper's whole-path lock against reservations in time (SIPP) on the same Poisson
    /// demand: served, rejected, delays, flights per hour, reserved segment-seconds.
    Policy {
        /// The graph file.
        graph: std::path::PathBuf,
        /// Requests an hour; several (comma-separated) sweep the demand.
        #[arg(long, value_delimiter = ',', default_value = "600", value_parser = super::numbers::positive)]
        demand: Vec<f64>,
        /// Hours simulated (1 s steps).
        #[arg(long, default_value_t = 1.0, value_parser = super::numbers::positive)]
        hours: f64,
        /// Seed of the arrivals.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Steps kept clear between two flights of one segment (time windows), 1 to 600.
        #[arg(long, default_value_t = 1, value_parser = crate::policy_comparison::headway_steps_parser())]
        headway: u32,
        /// Flights at once: the reference firmware's 64 under both policies, or each
        /// policy's most (127 whole path, 254 in time), so that the airspace binds.
        #[arg(long, value_enum, default_value_t = crate::policy_comparison::Slots::Reference)]
        slots: crate::policy_comparison::Slots,
        /// Also draw flights served and completed an hour against demand, a line per
        /// policy (PNG or SVG).
        #[arg(long)]
        plot: Option<std::path::PathBuf>,
        /// Print one JSON object per demand.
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
        #[arg(long, default_value_t = 1e-8, value_parser = super::numbers::tolerance)]
        tol: f64,
        /// Also solve the first floor with a Python peer: pyamg or spsolve.
        #[arg(long)]
        peer: Option<String>,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
}

impl Args {
    /// Runs the benchmark; its figures, as text or one JSON line.
    pub fn run(self) -> anyhow::Result<Report> {
        use std::fmt::Write as _;
        let mut out = String::new();
        let mut then_fail = None;
        match self.what {
            Bench::Policy {
                graph,
                demand,
                hours,
                seed,
                headway,
                slots,
                plot,
                json,
            } => {
                if let Some(p) = &plot {
                    crate::output::refuse_same(p, &[("the graph file", &graph)])?;
                }
                let bytes = crate::cmd::inspect::load(&graph)?;
                let g = crate::cmd::inspect::view(&graph, &bytes)?;
                let steps = (hours * 3600.0).ceil();
                if steps > f64::from(crate::simulate::MAX_STEPS) {
                    anyhow::bail!(
                        "--hours {hours}: {steps} steps of a second, more than the {} one run holds",
                        crate::simulate::MAX_STEPS
                    );
                }
                let steps = steps as u32;
                let mut runs = Vec::new();
                // Two runs a demand (whole path, then in time), on a terminal.
                let bar = super::stage_bar();
                bar.set_length(2 * demand.len() as u64);
                for &d in &demand {
                    let reqs = crate::policy_comparison::poisson_requests(&g, d, hours, seed)?;
                    bar.set_message(format!("{d} flights an hour: the whole-path lock"));
                    let whole = crate::policy_comparison::whole_path(g, &reqs, steps, slots)?;
                    bar.inc(1);
                    bar.set_message(format!("{d} flights an hour: reserving in time"));
                    let timed =
                        crate::policy_comparison::time_windows(&g, &reqs, steps, headway, slots)?;
                    bar.inc(1);
                    if json {
                        let v = serde_json::json!({
                            "demand_per_hour": d, "hours": hours, "seed": seed,
                            "headway_steps": headway, "slots": slots.flights(),
                            "policies": [&whole, &timed],
                        });
                        writeln!(out, "{v}")?;
                    } else {
                        policy_text(
                            &mut out,
                            d,
                            hours,
                            seed,
                            headway,
                            reqs.len(),
                            slots,
                            &whole,
                            &timed,
                        )?;
                    }
                    runs.push((d, whole, timed));
                }
                if let Some(path) = plot {
                    let per_hour = |n: usize| n as f64 / hours;
                    let line = |name,
                                f: &dyn Fn(&crate::policy_comparison::PolicyFigures) -> f64,
                                timed: bool| {
                        crate::render::PolicyLine {
                            name,
                            points: runs
                                .iter()
                                .map(|(d, w, t)| (*d, f(if timed { t } else { w })))
                                .collect(),
                        }
                    };
                    let lines = [
                        line("WholePath, served", &|p| per_hour(p.served), false),
                        line("TimeWindows, served", &|p| per_hour(p.served), true),
                    ];
                    let name = graph
                        .file_name()
                        .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
                    crate::render::policy_plot(
                        &lines,
                        &format!("{name}: flights served an hour against demand ({hours} h, seed {seed})"),
                        &path,
                        crate::render::Size { width: 1200, height: 800 },
                    )?;
                    writeln!(out, "wrote {}", path.display())?;
                }
            }
            Bench::Astar {
                graph,
                queries,
                seed,
                json,
            } => {
                let b = astar(&graph, queries, seed)?;
                if json {
                    writeln!(out, "{}", serde_json::to_string(&b)?)?;
                } else {
                    writeln!(
                        out,
                        "astar on {} segments, {} queries: ours {:.1} us median, pathfinding {:.1} us median, ratio {:.2}, costs match: {}",
                        b.segments, b.queries, b.ours_median_us, b.pathfinding_median_us, b.ratio, b.costs_match
                    )?;
                }
            }
            Bench::Simulate {
                graph,
                uas,
                steps,
                seed,
                json,
            } => {
                let b = simulate(&graph, uas, steps, seed)?;
                if json {
                    writeln!(out, "{}", serde_json::to_string(&b)?)?;
                } else {
                    writeln!(
                        out,
                        "simulate {} UAS x {} steps over the sim link: {:.3} s ({} commands, {:.2} us each); allocation exchange {:.1} bytes mean, {} max = {:.2} ms at 115200 baud",
                        b.uas, b.steps, b.seconds, b.commands, b.us_per_command, b.bytes_per_allocation, b.max_bytes_per_allocation, b.round_trip_ms_115200
                    )?;
                }
            }
            Bench::Firmware {
                graph,
                elf,
                uas,
                steps,
                seed,
                policy,
                key_file,
                unsigned_elf,
                budget_worst,
                budget_median,
                json,
            } => {
                let elf = elf.unwrap_or_else(crate::link::qemu::default_elf);
                let seed_count = seed.len();
                let key = key_file.as_deref().map(crate::link::read_key).transpose()?;
                let budget = Budget {
                    worst: budget_worst.unwrap_or(match policy {
                        FirmwarePolicy::WholePath => ALLOCATION_BUDGET,
                        FirmwarePolicy::TimeWindows => TIME_WINDOWS_BUDGET,
                    }),
                    median: budget_median,
                };
                let mut per_seed = Vec::new();
                // One QEMU run a seed (two with --unsigned-elf), on a terminal.
                let bar = super::stage_bar();
                let runs_per_seed = 1 + u64::from(unsigned_elf.is_some());
                bar.set_length(seed_count as u64 * runs_per_seed);
                for &seed in &seed {
                    let scenario = super::simulate::ScenarioArgs { uas, steps, seed };
                    bar.set_message(format!("seed {seed}: {uas} UAS x {steps} steps in QEMU"));
                    let b = firmware(&graph, &elf, scenario, policy, key.clone(), budget)?;
                    bar.inc(1);
                    if seed_count > 1 && !json {
                        writeln!(out, "seed {seed}:")?;
                    }
                    let plain = match &unsigned_elf {
                        Some(e) => {
                            bar.set_message(format!("seed {seed}: the unsigned build in QEMU"));
                            let p = firmware(&graph, e, scenario, policy, None, budget)?;
                            bar.inc(1);
                            Some(p)
                        }
                        None => None,
                    };
                    firmware_report(&mut out, seed, &b, plain.as_ref(), key.is_some(), json)?;
                    per_seed.push((seed, b));
                }
                let worst = per_seed.iter().max_by_key(|(_, b)| b.allocation.worst);
                let broken: Vec<u64> = per_seed
                    .iter()
                    .filter(|(_, b)| !b.within_budget)
                    .map(|&(s, _)| s)
                    .collect();
                if let (Some((at, w)), true) = (worst, seed_count > 1) {
                    let medians: Vec<String> = per_seed
                        .iter()
                        .map(|(s, b)| format!("{s}: {}", b.allocation.median))
                        .collect();
                    let line = format!(
                        "over seeds {:?}: worst allocation {} instructions (seed {at}), medians {}; budget worst {}{}: {}",
                        seed,
                        w.allocation.worst,
                        medians.join(", "),
                        budget.worst,
                        budget.median.map(|m| format!(", median {m}")).unwrap_or_default(),
                        if broken.is_empty() { "met on every seed".to_string() } else { format!("EXCEEDED on seeds {broken:?}") }
                    );
                    if json {
                        let v = serde_json::json!({
                            "seeds": seed, "worst": w.allocation.worst, "worst_seed": at,
                            "within_budget": broken.is_empty(),
                        });
                        writeln!(out, "{v}")?;
                    } else {
                        writeln!(out, "{line}")?;
                    }
                }
                if !broken.is_empty() {
                    then_fail = Some(format!(
                        "an allocation exceeded the budget (seeds {broken:?})"
                    ));
                }
            }
            Bench::Build {
                city,
                tol,
                peer,
                json,
            } => {
                let b = build(&city, tol, peer.as_deref())?;
                if json {
                    writeln!(out, "{}", serde_json::to_string(&b)?)?;
                } else {
                    writeln!(
                        out,
                        "build {} x {}, {} floors: {:.3} s whole build ({:.3} s in the floor stages, {:.3} s of Laplace solves summed over floors, {:.3} s of route figures), {} segments",
                        b.grid[0], b.grid[1], b.floors, b.ours_build_s, b.ours_floors_s, b.ours_solve_s, b.ours_routes_s, b.segments
                    )?;
                    if let (Some(p), Some(t), Some(r)) = (&b.peer, b.peer_solve_s, b.ratio) {
                        writeln!(out, "peer {p}: {t:.3} s for the same floors' Laplace solves alone; the whole build is {r:.1}x faster")?;
                    }
                }
            }
            Bench::Laplace {
                size,
                floors,
                tol,
                peer,
                json,
            } => {
                let b = laplace(size, floors, tol, peer.as_deref())?;
                if json {
                    writeln!(out, "{}", serde_json::to_string(&b)?)?;
                } else {
                    writeln!(
                        out,
                        "laplace {n} x {n}, {f} floors, {t} threads: {tot:.3} s total, {pf:.3} s median floor, {it} CG iterations max, residual {r:.2e}",
                        n = b.size, f = b.floors, t = b.threads, tot = b.ours_total_s, pf = b.ours_floor_s, it = b.iterations, r = b.rel_residual
                    )?;
                    if let (Some(p), Some(t), Some(rf), Some(rt)) =
                        (&b.peer, b.peer_floor_s, b.ratio_per_floor, b.ratio_total)
                    {
                        writeln!(out, "peer {p}: {t:.3} s per floor; ours is {rf:.1}x faster per floor, {rt:.1}x on the whole job")?;
                    }
                }
            }
        }
        Ok(Report {
            text: out,
            then_fail,
            ..Report::default()
        })
    }
}

use super::Report;

/// Figures of one run.
#[derive(Debug, Serialize)]
pub struct LaplaceBench {
    /// Grid side.
    pub size: usize,
    /// Floors.
    pub floors: usize,
    /// Threads used for the floors.
    pub threads: usize,
    /// Wall time for all floors, seconds.
    pub ours_total_s: f64,
    /// Median single-floor solve time inside the parallel run, seconds.
    pub ours_floor_s: f64,
    /// Most CG iterations.
    pub iterations: usize,
    /// Worst relative residual.
    pub rel_residual: f64,
    /// Peer name.
    pub peer: Option<String>,
    /// Peer's time for one floor, seconds.
    pub peer_floor_s: Option<f64>,
    /// Peer's residual.
    pub peer_rel_residual: Option<f64>,
    /// `peer_floor_s / ours_floor_s`: single floor against single floor, one core each.
    pub ratio_per_floor: Option<f64>,
    /// `peer_floor_s * floors / ours_total_s`: the whole job, the peer being single-threaded.
    pub ratio_total: Option<f64>,
}

/// Runs the Laplace benchmark.
pub fn laplace(
    size: usize,
    floors: usize,
    tol: f64,
    peer: Option<&str>,
) -> anyhow::Result<LaplaceBench> {
    if !(16..=8192).contains(&size) {
        bail!("--size must be 16..=8192, got {size}");
    }
    if !(1..=64).contains(&floors) {
        bail!("--floors must be 1..=64, got {floors}");
    }
    // Every floor's problem is built first, then they are solved in parallel.
    let cells = (size * size) as u64;
    let at_once = (rayon::current_num_threads()).min(floors) as u64;
    super::check_memory(
        &format!("bench laplace --size {size} --floors {floors}"),
        cells * (floors as u64 * 9 + at_once * super::BYTES_PER_FLOOR_CELL),
    )?;
    let opts = SolveOptions {
        rel_tol: tol,
        ..Default::default()
    };
    let problems: Vec<_> = (0..floors)
        .map(|f| bench_problem(size, 0.15, f as u64))
        .collect();
    let first = problems[0].clone();
    let start = Instant::now();
    let reports: Vec<_> = problems
        .into_par_iter()
        .map(|mut p| p.solve(&opts))
        .collect::<Result<_, _>>()?;
    let ours_total_s = start.elapsed().as_secs_f64();
    let mut per: Vec<f64> = reports.iter().map(|r| r.seconds).collect();
    per.sort_by(f64::total_cmp);
    let ours_floor_s = per[per.len() / 2];
    let mut out = LaplaceBench {
        size,
        floors,
        threads: rayon::current_num_threads(),
        ours_total_s,
        ours_floor_s,
        iterations: reports.iter().map(|r| r.iterations).max().unwrap_or(0),
        rel_residual: reports.iter().map(|r| r.rel_residual).fold(0.0, f64::max),
        peer: None,
        peer_floor_s: None,
        peer_rel_residual: None,
        ratio_per_floor: None,
        ratio_total: None,
    };
    if let Some(peer) = peer {
        let (t, residual) = run_peer(peer, tol, &first)?;
        out.peer = Some(peer.to_string());
        out.peer_floor_s = Some(t);
        out.peer_rel_residual = residual;
        out.ratio_per_floor = Some(t / ours_floor_s);
        out.ratio_total = Some(t * floors as f64 / ours_total_s);
    }
    Ok(out)
}

/// Solves `problem` with the Python peer (`scripts/peer_laplace.py`): its seconds (setup and
/// solve) and relative residual.
fn run_peer(
    peer: &str,
    tol: f64,
    problem: &crate::generate::laplace::Problem,
) -> anyhow::Result<(f64, Option<f64>)> {
    let dir = tempfile::tempdir()?;
    let shape = [problem.ny as u64, problem.nx as u64];
    let fixed: Vec<u8> = problem.fixed.iter().map(|&f| u8::from(f)).collect();
    std::fs::write(
        dir.path().join("fixed.npy"),
        super::npy_bytes(shape, &fixed)?,
    )?;
    std::fs::write(
        dir.path().join("values.npy"),
        super::npy_bytes(shape, &problem.values)?,
    )?;
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scripts/peer_laplace.py");
    let o = Command::new("python3")
        .arg(&script)
        .arg(dir.path())
        .arg(peer)
        .arg(tol.to_string())
        .output()
        .context("running python3 for the peer (install: pip install numpy scipy pyamg)")?;
    if !o.status.success() {
        bail!(
            "peer {peer} failed (install: pip install numpy scipy pyamg): {}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
    let v: serde_json::Value = serde_json::from_slice(&o.stdout)?;
    let t = v["seconds"].as_f64().context("peer printed no seconds")?;
    Ok((t, v["rel_residual"].as_f64()))
}

/// Figures of `bench build`: the whole pipeline against a peer's Laplace solves alone.
#[derive(Debug, Serialize)]
pub struct BuildBench {
    /// Grid `[nx, ny]`.
    pub grid: [u32; 2],
    /// Floors.
    pub floors: u32,
    /// Segments built.
    pub segments: usize,
    /// Wall time of the whole build (keep-out, Laplace, skyroads, segments, edges, SCC,
    /// figures), seconds: what `build-graph` spends before writing.
    pub ours_build_s: f64,
    /// Of it, the per-floor stages (floors in parallel), seconds.
    pub ours_floors_s: f64,
    /// Of it, the route figures (64 shortest-path trees), seconds.
    pub ours_routes_s: f64,
    /// Sum over floors of our Laplace solves' time, seconds (inside the parallel run).
    pub ours_solve_s: f64,
    /// Peer name.
    pub peer: Option<String>,
    /// The peer's time for the same floors' Laplace systems, one after another (setup and
    /// solve; Python start-up and the system's assembly not counted), seconds.
    pub peer_solve_s: Option<f64>,
    /// `peer_solve_s / ours_build_s`.
    pub ratio: Option<f64>,
}

/// Builds `city` as `build-graph` does and, with `peer`, solves the same floors' Laplace
/// systems with the Python peer in the same run.
pub fn build(city_path: &Path, tol: f64, peer: Option<&str>) -> anyhow::Result<BuildBench> {
    use crate::city::City;
    use crate::generate::{build_showing, Keep};
    let text = crate::input::read(city_path, crate::input::limits::CITY, "city file")?;
    let city = City::parse(&text, &city_path.display().to_string())?;
    let cells = u64::from(city.grid.nx) * u64::from(city.grid.ny);
    let at_once = (rayon::current_num_threads() as u64).min(u64::from(city.floors.count));
    super::check_memory(
        &format!("bench build {}", city_path.display()),
        cells * at_once * super::BYTES_PER_FLOOR_CELL
            + cells * u64::from(city.floors.count) * super::BYTES_PER_CELL_KEPT,
    )?;
    let opts = SolveOptions {
        rel_tol: tol,
        ..Default::default()
    };
    // The build's stages on a terminal, then the peer's floors (cleared at the end).
    let bar = super::stage_bar();
    let start = Instant::now();
    let built = build_showing(&city, [0; 32], &opts, Keep::Graph, &bar)?;
    let ours_build_s = start.elapsed().as_secs_f64();
    let mut out = BuildBench {
        grid: [city.grid.nx, city.grid.ny],
        floors: city.floors.count,
        segments: built.summary.segments,
        ours_build_s,
        ours_floors_s: built.summary.floor_seconds,
        ours_routes_s: built.summary.route_seconds,
        ours_solve_s: built.floors.iter().map(|f| f.field.report.seconds).sum(),
        peer: None,
        peer_solve_s: None,
        ratio: None,
    };
    drop(built);
    let Some(peer) = peer else {
        return Ok(out);
    };
    // The same problems build_with solves: psi on [0, 1], the city's keep-out per floor.
    let mut normal = city.clone();
    normal.skyroads.psi_min = 0.0;
    normal.skyroads.psi_max = 1.0;
    let keepout = crate::generate::keepout::KeepOut::new(&city);
    let mut total = 0.0;
    bar.set_length(u64::from(city.floors.count));
    bar.set_position(0);
    bar.set_message(format!("{peer}: the same floors' Laplace solves"));
    for h in 0..city.floors.count {
        let n1 = crate::generate::stream::floor_direction(&city, h);
        let ko = keepout.floor(&city, city.altitude(h));
        let (problem, _, _) = crate::generate::stream::floor_problem(&normal, n1, &ko);
        total += run_peer(peer, tol, &problem)
            .with_context(|| format!("floor {}", h + 1))?
            .0;
        bar.inc(1);
    }
    out.peer = Some(peer.to_string());
    out.peer_solve_s = Some(total);
    out.ratio = Some(total / ours_build_s);
    Ok(out)
}

/// Most queries of one `bench astar`.
pub const MAX_QUERIES: usize = 1_000_000;

/// Figures of `bench astar`.
#[derive(Debug, Serialize)]
pub struct AstarBench {
    /// Queries run.
    pub queries: usize,
    /// Segments in the graph.
    pub segments: u32,
    /// Median time of the firmware's A*, microseconds.
    pub ours_median_us: f64,
    /// Median time of `pathfinding::directed::astar::astar`, microseconds.
    pub pathfinding_median_us: f64,
    /// `pathfinding_median_us / ours_median_us`.
    pub ratio: f64,
    /// Every query found the same cost (within 1e-4 relative) with both.
    pub costs_match: bool,
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(0.0)
}

/// The lines of one seed's `bench firmware` run `b` (and, with `--unsigned-elf`, of the same
/// scenario on the unsigned firmware, `plain`): as text, or one JSON object with its seed.
fn firmware_report(
    out: &mut String,
    seed: u64,
    b: &FirmwareBench,
    plain: Option<&FirmwareBench>,
    signed: bool,
    json: bool,
) -> anyhow::Result<()> {
    use std::fmt::Write as _;
    if let Some(p) = plain {
        writeln!(
            out,
            "signing: frame median {} instructions signed, {} unsigned ({} more: checking the request's signature and signing the reply, about {} each); worst {} and {}",
            b.frame.median,
            p.frame.median,
            b.frame.median.saturating_sub(p.frame.median),
            b.frame.median.saturating_sub(p.frame.median) / 2,
            b.frame.worst,
            p.frame.worst
        )?;
        // A small exchange signs two small frames; a large one checks a large
        // frame and signs a small reply.
        let small = b.small_frame.median.saturating_sub(p.small_frame.median);
        let large = b.large_frame.median.saturating_sub(p.large_frame.median);
        let per_large = large.saturating_sub(small / 2);
        writeln!(
            out,
            "signing a {LARGE_FRAME}-byte frame, against the unsigned firmware: exchange median {} signed, {} unsigned ({large} more), a small exchange {small} more; less a small signature: about {per_large} instructions (this differs by the reply's 13 more bytes on the wire and by the two builds' code layout)",
            b.large_frame.median,
            p.large_frame.median,
        )?;
    }
    if signed {
        let check = b.large_check.median;
        writeln!(
            out,
            "signing, as the device measures it: checking a {LARGE_FRAME}-byte frame's signature median {check} (worst {}), a progress report's {}, signing a reply {}; the {LARGE_FRAME}-byte frame's: {} (budget {SIGNATURE_BUDGET})",
            b.large_check.worst,
            b.small_check.median,
            b.reply_sign.median,
            if check <= SIGNATURE_BUDGET { "within budget" } else { "OVER BUDGET" },
        )?;
    }
    if json {
        let mut v = serde_json::to_value(b)?;
        v["seed"] = seed.into();
        writeln!(out, "{v}")?;
    } else {
        for (name, f) in [
            ("allocation", &b.allocation),
            ("release step", &b.release_step),
            ("frame", &b.frame),
        ] {
            writeln!(
                out,
                "{name:<14} {:>5} samples: median {:>8} instructions ({:>7.1} us at 168 MHz), worst {:>8} ({:>7.1} us)",
                f.count, f.median, f.median_us_168mhz, f.worst, f.worst_us_168mhz
            )?;
        }
        if let Some(o) = b.outcomes {
            writeln!(
                out,
                "requests {}: served {} (the host's reference supervisor, whose searches never run out of memory: {}); flights whose outcome differs: {}{}",
                o.requests,
                o.served,
                o.reference_served,
                o.differing,
                if o.differing > 0 { " (the device's search slots or path store cut searches short: the figures do not count)" } else { "" }
            )?;
        }
        let median = b
            .median_budget
            .map(|m| format!(", median {m}"))
            .unwrap_or_default();
        writeln!(
            out,
            "budget per allocation: worst {}{median} instructions: {}",
            b.allocation_budget,
            if b.within_budget { "met" } else { "EXCEEDED" }
        )?;
    }
    Ok(())
}

/// Random reachable start/goal pairs (seeded), each solved by the firmware's bounded A* and by
/// the `pathfinding` crate's `astar` on the same graph with the same costs and heuristic.
pub fn astar(graph: &Path, queries: usize, seed: u64) -> anyhow::Result<AstarBench> {
    use ordered_float::OrderedFloat;
    use rand::{Rng, SeedableRng};
    use skyroad_firmware::astar::{SearchScratch, Seg};

    let bytes = super::inspect::load(graph)?;
    let g = super::inspect::view(graph, &bytes)?;
    let n = g.segment_count();
    if n < 2 || n > u32::from(u16::MAX) {
        bail!(
            "{}: bench astar needs 2..=65535 segments, the graph has {n}",
            graph.display()
        );
    }
    if !(1..=MAX_QUERIES).contains(&queries) {
        bail!("--queries must be 1..={MAX_QUERIES}, got {queries}");
    }
    // Pairs are drawn within a component (a start, then a goal among the other segments of
    // its component), so a graph of many small components never makes the draw spin.
    let mut members: std::collections::BTreeMap<u32, Vec<u32>> = Default::default();
    // Each segment's place in its component's list.
    let mut place = vec![0usize; n as usize];
    for s in 0..n {
        let m = members
            .entry(g.component(s).unwrap_or(u32::MAX))
            .or_default();
        place[s as usize] = m.len();
        m.push(s);
    }
    let starts: Vec<u32> = (0..n)
        .filter(|&s| {
            members
                .get(&g.component(s).unwrap_or(u32::MAX))
                .map_or(0, Vec::len)
                >= 2
        })
        .collect();
    if starts.is_empty() {
        bail!(
            "{}: no two segments of the graph share a strongly connected component ({} components of one segment): no reachable pair to search",
            graph.display(),
            members.len()
        );
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let pairs: Vec<(u32, u32)> = (0..queries)
        .map(|_| {
            let s = starts[rng.random_range(0..starts.len())];
            let same = &members[&g.component(s).unwrap_or(u32::MAX)];
            // A goal among the other members: skip the start's own place.
            let i = place[s as usize];
            let j = rng.random_range(0..same.len() - 1);
            (s, same[if j >= i { j + 1 } else { j }])
        })
        .collect();
    let centre = |s: u32| g.center(s).unwrap_or([0.0; 3]);
    let d = skyroad_firmware::astar::metric;
    let mut scratch: Box<SearchScratch<65_535>> = Box::new(SearchScratch::new());
    let mut path: heapless::Vec<Seg, 4096> = heapless::Vec::new();
    let (mut ours, mut theirs) = (Vec::new(), Vec::new());
    let mut costs_match = true;
    for &(s, t) in &pairs {
        let t0 = Instant::now();
        let a = scratch.search(&g, s, t, |_| true, u32::MAX, &mut path);
        ours.push(t0.elapsed().as_secs_f64() * 1e6);
        let goal = centre(t);
        let t0 = Instant::now();
        let b = pathfinding::directed::astar::astar(
            &s,
            |&x| {
                let cx = centre(x);
                g.successors(x)
                    .map(move |y| (y, OrderedFloat(d(cx, centre(y)))))
            },
            |&x| OrderedFloat(skyroad_firmware::astar::heuristic(centre(x), goal)),
            |&x| x == t,
        );
        theirs.push(t0.elapsed().as_secs_f64() * 1e6);
        match (a, b) {
            (Ok(f), Some((_, c))) => costs_match &= (f.cost - c.0).abs() <= 1e-4 * (1.0 + c.0),
            _ => costs_match = false,
        }
    }
    let (o, p) = (median(&mut ours), median(&mut theirs));
    Ok(AstarBench {
        queries: pairs.len(),
        segments: n,
        ours_median_us: o,
        pathfinding_median_us: p,
        ratio: p / o,
        costs_match,
    })
}

/// Figures of `bench simulate`.
#[derive(Debug, Serialize)]
pub struct SimulateBench {
    /// UAS.
    pub uas: u32,
    /// Steps.
    pub steps: u32,
    /// Wall time of the whole scenario through the `sim` link (one thread), seconds.
    pub seconds: f64,
    /// Commands sent.
    pub commands: u64,
    /// Microseconds per command (encode, frame, the firmware's handling, decode).
    pub us_per_command: f64,
    /// Flights allocated on submission (reply carries the path).
    pub allocations: usize,
    /// Mean bytes on the wire per allocation: the submit frame and its reply.
    pub bytes_per_allocation: f64,
    /// Largest allocation exchange, bytes.
    pub max_bytes_per_allocation: usize,
    /// Mean wire time of an allocation round trip at 115200 baud 8N1 (10 bits per byte),
    /// milliseconds; the firmware's compute time comes on top.
    pub round_trip_ms_115200: f64,
    /// Bytes sent and received in the whole run.
    pub bytes_total: u64,
}

/// Runs `simulate` with `uas` random requests over `steps` steps on `graph` and measures it.
pub fn simulate(graph: &Path, uas: u32, steps: u32, seed: u64) -> anyhow::Result<SimulateBench> {
    use skyroad_shared::frame::{encode, MAX_FRAME};
    use skyroad_shared::protocol::{
        Command as C, DeviceFrame, DeviceMsg, Endpoint, HostFrame, Reply,
    };

    let bytes = super::inspect::load(graph)?;
    let g = super::inspect::view(graph, &bytes)?;
    let (cfg, reqs) = scenario(&g, uas, steps, seed)?;
    let link = crate::link::SimLink::new(g, skyroad_firmware::Config::DEFAULT, None)?;
    let mut client = crate::link::Client::new(link);
    let t = Instant::now();
    let log = crate::simulate::run(&mut client, &g, &cfg, &reqs)?;
    let seconds = t.elapsed().as_secs_f64();
    let st = client.stats();
    // The exchange of each allocation made on submission, re-encoded with sequence numbers
    // and ids of a long run (5-byte varints: the worst case).
    let mut sizes = Vec::new();
    let mut buf = [0u8; MAX_FRAME];
    for f in log
        .flights
        .iter()
        .filter(|f| f.t_alloc == Some(f.t_request))
    {
        let cmd = HostFrame {
            seq: u32::MAX,
            req_id: u32::MAX,
            cmd: C::Submit {
                uas: f.uas,
                start: Endpoint::Segment(f.start),
                goal: Endpoint::Segment(f.goal),
                submitted: f.t_request,
                speed_cm_s: 0,
                fixed_wing: false,
            },
        };
        let reply = DeviceFrame {
            seq: u32::MAX,
            msg: DeviceMsg::Reply {
                req_id: u32::MAX,
                reply: Reply::Allocated {
                    path: f.path.iter().copied().collect(),
                    t_max: f.t_max.unwrap_or(0),
                    t_check: f.t_check.unwrap_or(0),
                    windows: heapless::Vec::new(),
                },
                events: heapless::Vec::new(),
                pending: 0,
                boot: u32::MAX,
            },
        };
        let a = encode(&cmd, &mut buf)?;
        let b = encode(&reply, &mut buf)?;
        sizes.push(a + b);
    }
    let mean = sizes.iter().sum::<usize>() as f64 / sizes.len().max(1) as f64;
    Ok(SimulateBench {
        uas,
        steps,
        seconds,
        commands: st.commands,
        us_per_command: seconds * 1e6 / st.commands.max(1) as f64,
        allocations: sizes.len(),
        bytes_per_allocation: mean,
        max_bytes_per_allocation: sizes.iter().copied().max().unwrap_or(0),
        round_trip_ms_115200: mean * 10.0 / 115_200.0 * 1e3,
        bytes_total: st.bytes_sent + st.bytes_received,
    })
}

/// One cost distribution, Cortex-M4 instructions.
#[derive(Debug, Serialize)]
pub struct CostFigures {
    /// Samples.
    pub count: usize,
    /// Median.
    pub median: u32,
    /// Worst.
    pub worst: u32,
    /// Median at 168 MHz, one instruction per cycle, microseconds.
    pub median_us_168mhz: f64,
    /// Worst at 168 MHz, microseconds.
    pub worst_us_168mhz: f64,
}

impl CostFigures {
    fn of(mut v: Vec<u32>) -> Self {
        v.sort_unstable();
        let median = v.get(v.len() / 2).copied().unwrap_or(0);
        let worst = v.last().copied().unwrap_or(0);
        Self {
            count: v.len(),
            median,
            worst,
            median_us_168mhz: f64::from(median) / 168.0,
            worst_us_168mhz: f64::from(worst) / 168.0,
        }
    }
}

/// Figures of `bench firmware`.
#[derive(Debug, Serialize)]
pub struct FirmwareBench {
    /// The ELF run.
    pub elf: String,
    /// Executing a submit that allocated a path (A* and reservation).
    pub allocation: CostFigures,
    /// Executing a tick that was a release step (Rule 2, overdue checks, waiting requests).
    pub release_step: CostFigures,
    /// Handling one received frame end to end (decode, execute, encode, queue), any command.
    pub frame: CostFigures,
    /// Handling a frame of [`LARGE_FRAME`] bytes (a close or reopen of many segments, whose
    /// reply is small), end to end: what a signature of a frame that size adds is this,
    /// signed minus unsigned, less the small reply's signing.
    pub large_frame: CostFigures,
    /// Handling a progress report (a small frame with a small reply), end to end.
    pub small_frame: CostFigures,
    /// Signed: checking the signature of a frame of [`LARGE_FRAME`] bytes, as the device
    /// measures it (its `Cost` reply's `check`).
    pub large_check: CostFigures,
    /// Signed: checking the signature of a progress report, and signing any reply (the
    /// device's `check` and `sign`).
    pub small_check: CostFigures,
    /// Signed: signing a reply.
    pub reply_sign: CostFigures,
    /// The budget per allocation (the worst), instructions.
    pub allocation_budget: u32,
    /// The budget of the median allocation, instructions, when one is set.
    pub median_budget: Option<u32>,
    /// Whether the worst allocation, and the median, are within them.
    pub within_budget: bool,
    /// The reservation policy run.
    pub policy: FirmwarePolicy,
    /// Whole-path runs: what became of the requests, on the device and on the host's
    /// reference supervisor (no search of which runs out of memory). A search the device's
    /// capacities (its A* slots, its path store) cut short is not measured, so the figures
    /// count only where the two agree on every flight.
    pub outcomes: Option<Outcomes>,
}

/// What became of a whole-path run's requests.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct Outcomes {
    /// Requests made.
    pub requests: usize,
    /// Allocated a path on the device.
    pub served: usize,
    /// Allocated a path by the host's reference supervisor.
    pub reference_served: usize,
    /// Flights whose outcome (allocation step, path, status) differs between the two.
    pub differing: usize,
}

/// Bytes of the large frames `bench firmware` sends (version byte and payload: what a
/// signature covers), the size the signing budget is set for.
pub const LARGE_FRAME: usize = 100;
/// Instructions a signature may add to a frame of up to [`LARGE_FRAME`] bytes.
pub const SIGNATURE_BUDGET: u32 = 5_000;

/// Instructions an allocation may cost on the example city (about 6 ms at 168 MHz).
pub const ALLOCATION_BUDGET: u32 = 1_000_000;
/// Instructions an allocation may cost reserving in time (SIPP; about 12 ms at 168 MHz).
pub const TIME_WINDOWS_BUDGET: u32 = 2_000_000;

/// What `bench firmware` holds the allocations to, instructions.
#[derive(Clone, Copy, Debug)]
pub struct Budget {
    /// The worst allocation's.
    pub worst: u32,
    /// The median allocation's, when set.
    pub median: Option<u32>,
}

/// The reservation policy of the firmware `bench firmware` runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum FirmwarePolicy {
    /// The paper's whole-path lock: the paper scenario (`simulate`).
    WholePath,
    /// Reservations in time: the same requests, the UAS flying their windows
    /// ([`crate::policy_comparison::fly_in_time`]).
    TimeWindows,
}

/// Runs the paper scenario against the firmware in QEMU under `-icount shift=0` and collects
/// what every command cost in Cortex-M4 instructions.
pub fn firmware(
    graph: &Path,
    elf: &Path,
    scenario_args: super::simulate::ScenarioArgs,
    policy: FirmwarePolicy,
    key: Option<skyroad_shared::sign::Key>,
    budget: Budget,
) -> anyhow::Result<FirmwareBench> {
    let bytes = super::inspect::load(graph)?;
    let g = super::inspect::view(graph, &bytes)?;
    let super::simulate::ScenarioArgs { uas, steps, seed } = scenario_args;
    let (cfg, reqs) = scenario(&g, uas, steps, seed)?;
    let q = crate::link::Qemu::start(elf, true)?;
    let mut client = crate::link::Client::new(q);
    if let Some(k) = key {
        client = client.with_key(k, 1);
    }
    client.profile = true;
    if std::env::var_os("SKYROAD_QEMU_ARGS").is_some() {
        // Profiling (qemu.rs): QEMU logging every instruction runs a search in seconds.
        client.timeout = std::time::Duration::from_secs(60);
    }
    large_frames(&mut client, &g)?;
    let outcomes = match policy {
        FirmwarePolicy::WholePath => {
            let log = crate::simulate::run(&mut client, &g, &cfg, &reqs)?;
            let sim = crate::link::SimLink::new(g, cfg.ground_station(), None)?;
            let reference =
                crate::simulate::run(&mut crate::link::Client::new(sim), &g, &cfg, &reqs)?;
            let outcome = |f: &crate::simulate::FlightLog| (f.uas, f.status, f.t_alloc);
            let same = |a: &crate::simulate::FlightLog, b: &crate::simulate::FlightLog| {
                outcome(a) == outcome(b) && a.path == b.path
            };
            let differing = log
                .flights
                .iter()
                .zip(&reference.flights)
                .filter(|(a, b)| !same(a, b))
                .count()
                + log.flights.len().abs_diff(reference.flights.len());
            Some(Outcomes {
                requests: log.flights.len(),
                served: log.served(),
                reference_served: reference.served(),
                differing,
            })
        }
        FirmwarePolicy::TimeWindows => {
            let run = crate::policy_comparison::fly_in_time(
                &mut client,
                &g,
                &reqs,
                steps,
                0.0,
                seed,
                false,
            )?;
            run.replay()?;
            None
        }
    };
    let costs = client.costs();
    let pick = |f: &dyn Fn(&crate::link::CostSample) -> bool| {
        CostFigures::of(costs.iter().filter(|c| f(c)).map(|c| c.execute).collect())
    };
    let allocation = pick(&|c| c.allocated);
    let release_step = pick(&|c| c.released);
    // The scenario's frames: not the large ones sent before it.
    let frame = CostFigures::of(
        costs
            .iter()
            .filter(|c| !matches!(c.command, "close" | "reopen"))
            .map(|c| c.frame)
            .collect(),
    );
    let by_name = |names: &[&str]| {
        CostFigures::of(
            costs
                .iter()
                .filter(|c| names.contains(&c.command))
                .map(|c| c.frame)
                .collect(),
        )
    };
    let large_frame = by_name(&["close", "reopen"]);
    let small_frame = by_name(&["progress", "progress_m"]);
    let signing = |names: &[&str], f: &dyn Fn(&crate::link::CostSample) -> u32| {
        CostFigures::of(
            costs
                .iter()
                .filter(|c| names.is_empty() || names.contains(&c.command))
                .map(f)
                .collect(),
        )
    };
    let large_check = signing(&["close", "reopen"], &|c| c.check);
    let small_check = signing(&["progress", "progress_m"], &|c| c.check);
    let reply_sign = signing(&[], &|c| c.sign);
    if allocation.count == 0 || allocation.median == 0 {
        bail!("no allocation was measured: is this firmware built with a clock?");
    }
    Ok(FirmwareBench {
        elf: elf.display().to_string(),
        within_budget: allocation.worst <= budget.worst
            && budget.median.is_none_or(|m| allocation.median <= m)
            && outcomes.is_none_or(|o| o.differing == 0),
        outcomes,
        allocation,
        release_step,
        frame,
        large_frame,
        small_frame,
        large_check,
        small_check,
        reply_sign,
        allocation_budget: budget.worst,
        median_budget: budget.median,
        policy,
    })
}

/// Before the scenario, on the fresh device: 32 closes and reopens of segments chosen so that
/// each frame's version byte and payload are [`LARGE_FRAME`] bytes. Every close is undone by
/// its reopen, so the device is fresh again for the scenario.
fn large_frames<T: crate::link::Transport>(
    client: &mut crate::link::Client<T>,
    g: &skyroad_shared::GraphView<'_>,
) -> anyhow::Result<()> {
    use skyroad_shared::protocol::{Area, Command, HostFrame, Reply};
    client.hello()?;
    // Ids of two varint bytes; enough of them to reach the size.
    let ids: Vec<u32> = (128..g.segment_count().min(16_384)).step_by(7).collect();
    let size = |n: usize| {
        let cmd = Command::Close(Area::Segments(ids.iter().copied().take(n).collect()));
        let mut buf = [0u8; skyroad_shared::frame::MAX_PAYLOAD];
        skyroad_shared::frame::to_payload(
            &HostFrame {
                seq: 300,
                req_id: 300,
                cmd,
            },
            &mut buf,
        )
        .map_or(0, |b| b + 1)
    };
    let n = (1..=ids.len().min(skyroad_shared::protocol::MAX_AREA_IDS))
        .take_while(|&n| size(n) <= LARGE_FRAME)
        .last()
        .context("the graph has too few segments for a large frame")?;
    let area = Area::Segments(ids.iter().copied().take(n).collect());
    for _ in 0..32 {
        for cmd in [Command::Close(area.clone()), Command::Reopen(area.clone())] {
            if let Reply::Refused(r) = client.call(cmd)?.reply {
                bail!("large frames: refused: {r}");
            }
        }
    }
    Ok(())
}

/// The default scenario with `uas` random requests over `steps` steps.
fn scenario(
    g: &skyroad_shared::GraphView<'_>,
    uas: u32,
    steps: u32,
    seed: u64,
) -> anyhow::Result<(
    crate::simulate::ScenarioConfig,
    Vec<crate::simulate::RequestSpec>,
)> {
    let cfg = crate::simulate::ScenarioConfig {
        uas,
        steps,
        seed,
        ..Default::default()
    };
    let reqs = crate::simulate::random_requests(g, &cfg)?;
    Ok((cfg, reqs))
}

/// `bench policy`'s lines for one demand.
#[allow(clippy::too_many_arguments)]
fn policy_text(
    out: &mut String,
    demand: f64,
    hours: f64,
    seed: u64,
    headway: u32,
    requests: usize,
    slots: crate::policy_comparison::Slots,
    whole: &crate::policy_comparison::PolicyFigures,
    timed: &crate::policy_comparison::PolicyFigures,
) -> anyhow::Result<()> {
    use std::fmt::Write as _;
    let (a, b) = slots.flights();
    let at_once = if a == b {
        format!("{a} flights at once")
    } else {
        format!("{a} (WholePath) and {b} (TimeWindows) flights at once")
    };
    writeln!(
        out,
        "{requests} requests ({demand} an hour for {hours} h, seed {seed}), {at_once}, waits up to {} s, headway {headway} s",
        crate::policy_comparison::MAX_WAIT
    )?;
    for p in [whole, timed] {
        writeln!(
            out,
            "{:<11}: served {} ({:.1}%), rejected {}{}, delay to take-off mean {:.1} s, p95 {} s; {:.1} flights completed an hour; {:.0} segment-seconds reserved a flight; {:.1} us an allocation (p95 {:.1}){}",
            p.policy,
            p.served,
            100.0 * p.served as f64 / p.requests.max(1) as f64,
            p.rejected,
            if p.rejected_by.is_empty() {
                String::new()
            } else {
                let why: Vec<String> = p.rejected_by.iter().map(|(r, n)| format!("{n} {r}")).collect();
                format!(" ({})", why.join(", "))
            },
            p.mean_delay_s,
            p.p95_delay_s,
            p.completed_per_hour,
            p.segment_seconds_per_flight,
            p.alloc_us_median,
            p.alloc_us_p95,
            if p.policy == "WholePath" { " (every command)" } else { "" }
        )?;
    }
    writeln!(
        out,
        "TimeWindows / WholePath: {:.2}x the flights completed an hour; every TimeWindows window replayed: none closer than the headway",
        timed.completed_per_hour / whole.completed_per_hour.max(1e-9)
    )?;
    Ok(())
}
