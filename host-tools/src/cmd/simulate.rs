//! `host-tools simulate GRAPH.bin [...]`: the paper's scenario through a link.
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;

use crate::link::{self, Faults};
use crate::simulate::{
    random_requests, read_requests, run as run_scenario, ScenarioConfig, SimLog,
};

/// The paper's scenario: how many UAS, how long, which random draw (defaults: the paper's).
/// Shared by `simulate`, `demo` and `bench firmware`.
#[derive(clap::Args, Clone, Copy, Debug)]
pub struct ScenarioArgs {
    /// UAS, one random request each (simulate: ignored with --requests).
    #[arg(long, default_value_t = 20)]
    pub uas: u32,
    /// Steps to simulate.
    #[arg(long, default_value_t = 500)]
    pub steps: u32,
    /// Seed of the random requests (and, in simulate, of delays and link faults).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

impl ScenarioArgs {
    /// The scenario with the other settings at their defaults.
    pub fn config(self) -> ScenarioConfig {
        ScenarioConfig {
            uas: self.uas,
            steps: self.steps,
            seed: self.seed,
            ..Default::default()
        }
    }
}

/// `simulate`'s arguments.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The graph file (must be the one the ground station runs).
    pub graph: PathBuf,
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// N_T: release travelled segments every this many steps.
    #[arg(long, default_value_t = skyroad_firmware::supervisor::DEFAULT_N_T)]
    pub clear_every: u32,
    /// Requests from CSV (`uas,t_request,start,goal`) instead of random ones.
    #[arg(long)]
    pub requests: Option<PathBuf>,
    /// `sim`, `tcp:HOST:PORT`, `unix:PATH` or `serial:/dev/ttyX[@BAUD]`.
    #[arg(
        long,
        default_value = "sim",
        help = "sim, tcp:HOST:PORT, unix:PATH, serial:/dev/ttyX[@BAUD] or qemu[:ELF] (the firmware in QEMU)"
    )]
    pub link: String,
    /// Per-byte fault rate of the simulated link (drop, flip, duplicate, delay), 0 <= p < 1.
    #[arg(long, default_value_t = 0.0, value_parser = super::numbers::fraction, allow_hyphen_values = true)]
    pub fault_rate: f64,
    /// Probability per step that a flying UAS is held back (exercises overdue handling),
    /// 0 <= p < 1.
    #[arg(long, default_value_t = 0.0, value_parser = super::numbers::fraction, allow_hyphen_values = true)]
    pub late_rate: f64,
    /// Close the segments in a box from step FROM until step UNTIL
    /// (`FROM:UNTIL:x0,y0,z0,x1,y1,z1`, metres; repeatable).
    #[arg(long = "close")]
    pub closures: Vec<crate::simulate::Closure>,
    /// Write the flight log (JSON) here.
    #[arg(long)]
    pub log: Option<PathBuf>,
    /// The order the simulated ground station serves waiting requests in (--link sim only:
    /// a real device's is built in).
    #[arg(long, value_enum, default_value_t = crate::simulate::QueueOrder::Overtaking)]
    pub queue: crate::simulate::QueueOrder,
    /// How the UAS fly: the paper's one segment a step, or at a speed in seconds (the ground
    /// station must run the same: --link sim is set up so).
    #[arg(long, value_enum, default_value_t = crate::simulate::MotionMode::Paper)]
    pub motion: crate::simulate::MotionMode,
    /// Physical motion: speeds spread below the maximum, each UAS at max * (1 - J * u),
    /// 0 <= J < 1.
    #[arg(long, default_value_t = 0.0, value_parser = super::numbers::fraction, allow_hyphen_values = true)]
    pub speed_jitter: f64,
    /// What a flight holds: the paper's whole path until released, or a window in time on
    /// each segment (physical motion; --link sim is set up so, a device must run it).
    #[arg(long, value_enum, default_value_t = ReservationArg::WholePath)]
    pub reservation: ReservationArg,
    /// With --reservation time-windows: the headway between two flights on a segment, steps
    /// (1 to 600).
    #[arg(long, default_value_t = 1, value_parser = crate::policy_comparison::headway_steps_parser())]
    pub headway_steps: u32,
    /// Sign every frame with the key in this file (64 hex digits) and accept only replies
    /// signed with it; `--link sim` runs a ground station provisioned with the same key.
    #[arg(long)]
    pub key_file: Option<PathBuf>,
    /// Journal what the ground station accepts to this file (created if absent; the same
    /// file for every run against one ground station), and restore the device from it when
    /// it restarts (docs/protocol.md, "Boots and restoring").
    #[arg(long)]
    pub journal: Option<PathBuf>,
}

/// `--reservation`.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum ReservationArg {
    /// The paper's lock: the whole path from allocation to release.
    WholePath,
    /// A window in time on each segment (SIPP), late flights re-timed.
    TimeWindows,
}

impl Args {
    /// Runs the scenario; Table 1 and totals.
    pub fn run(self) -> anyhow::Result<super::Report> {
        if self.reservation == ReservationArg::TimeWindows {
            return self.run_in_time();
        }
        let o = run(&Options {
            graph: self.graph,
            scenario: ScenarioConfig {
                clear_every: self.clear_every,
                late_rate: self.late_rate,
                fault_rate: self.fault_rate,
                closures: self.closures,
                queue: self.queue,
                motion: self.motion,
                speed_jitter: self.speed_jitter,
                ..self.scenario.config()
            },
            requests: self.requests,
            link: self.link,
            log: self.log,
            key_file: self.key_file,
            journal: self.journal,
        })?;
        Ok(super::Report::text(o.report))
    }
}

impl Args {
    /// `--reservation time-windows`: the requests flown in their windows
    /// ([`crate::policy_comparison::fly_in_time`], late flights held back with --late-rate and
    /// re-timed), every step's windows checked against the device's, and the run replayed
    /// (no two flights within the headway on a segment, every flight inside its windows
    /// unless reported in conflict).
    fn run_in_time(self) -> anyhow::Result<super::Report> {
        use crate::simulate::MotionMode;
        if self.motion != MotionMode::Physical {
            anyhow::bail!("--reservation time-windows plans in seconds: give --motion physical");
        }
        if self.fault_rate > 0.0 || !self.closures.is_empty() || self.speed_jitter > 0.0 {
            anyhow::bail!(
                "--reservation time-windows: --fault-rate, --close and --speed-jitter are not modelled yet"
            );
        }
        if !(0.0..1.0).contains(&self.late_rate) {
            anyhow::bail!("--late-rate must be in [0, 1)");
        }
        refuse_outputs_over_inputs(
            self.log.as_deref(),
            self.journal.as_deref(),
            &self.graph,
            self.requests.as_deref(),
            self.key_file.as_deref(),
        )?;
        let bytes = super::inspect::load(&self.graph)?;
        let g = super::inspect::view(&self.graph, &bytes)?;
        let cfg = ScenarioConfig {
            motion: self.motion,
            ..self.scenario.config()
        };
        let requests = match &self.requests {
            Some(p) => read_requests(p)?,
            None => random_requests(&g, &cfg)?,
        };
        let gs = skyroad_firmware::Config {
            n_t: self.clear_every,
            ..crate::policy_comparison::time_windows_config(self.headway_steps)
        };
        let mut client = link::client_for(&self.link, g, gs, None, self.key_file.as_deref())?;
        if let Some(path) = &self.journal {
            client = client.with_journal(link::Journal::open_for_new_run(path, &bytes)?);
        }
        let run = crate::policy_comparison::fly_in_time(
            &mut client,
            &g,
            &requests,
            cfg.steps,
            self.late_rate,
            cfg.seed,
            true,
        )
        .with_context(|| format!("simulation over --link {}", self.link))?;
        run.replay()
            .context("the replay of the run found flights too close")?;
        let arrived = run.flights.iter().filter(|f| f.arrived.is_some()).count();
        let mut report = format!(
            "reserving in time: served {} of {} requests, refused {} ({:?}); arrived {arrived}; {} re-timings, {} flights in conflict; replayed: no two flights within the headway on a segment, every flight inside its windows (but those in conflict)\n",
            run.flights.len(),
            requests.len(),
            run.rejected(),
            run.reasons,
            run.retimed,
            run.conflicted.len(),
        );
        if let Some(path) = &self.log {
            let log = run.log(g.header().crc, cfg.steps);
            let text = serde_json::to_vec(&log).context("encoding the log")?;
            crate::output::write(path, &text)?;
            report.push_str(&format!("log -> {}\n", path.display()));
        }
        Ok(super::Report::text(report))
    }
}

/// Options of `simulate`.
#[derive(Clone, Debug)]
pub struct Options {
    /// The graph file.
    pub graph: PathBuf,
    /// Scenario settings.
    pub scenario: ScenarioConfig,
    /// Requests from a CSV file instead of random ones.
    pub requests: Option<PathBuf>,
    /// `--link` spec.
    pub link: String,
    /// Write the log here.
    pub log: Option<PathBuf>,
    /// Sign frames with this key file's key.
    pub key_file: Option<PathBuf>,
    /// Journal to this file and restore the device from it after a restart.
    pub journal: Option<PathBuf>,
}

/// What a run produced.
#[derive(Debug)]
pub struct Outcome {
    /// The log.
    pub log: SimLog,
    /// Table 1 and totals.
    pub report: String,
}

/// Refuses a `--log` or `--journal` that names an input (the graph, the requests or the
/// key file: it would overwrite it), and the two on one file.
fn refuse_outputs_over_inputs(
    log: Option<&Path>,
    journal: Option<&Path>,
    graph: &Path,
    requests: Option<&Path>,
    key_file: Option<&Path>,
) -> anyhow::Result<()> {
    let mut inputs = vec![("the graph file", graph)];
    inputs.extend(requests.map(|p| ("the requests file", p)));
    inputs.extend(key_file.map(|p| ("the key file", p)));
    for out in log.iter().chain(journal.iter()) {
        crate::output::refuse_same(out, &inputs)?;
    }
    if let (Some(log), Some(journal)) = (log, journal) {
        crate::output::refuse_shared(&[("--journal", journal), ("--log", log)])?;
    }
    Ok(())
}

/// Runs the scenario.
pub fn run(opts: &Options) -> anyhow::Result<Outcome> {
    refuse_outputs_over_inputs(
        opts.log.as_deref(),
        opts.journal.as_deref(),
        &opts.graph,
        opts.requests.as_deref(),
        opts.key_file.as_deref(),
    )?;
    let bytes = super::inspect::load(&opts.graph)?;
    let g = super::inspect::view(&opts.graph, &bytes)?;
    let cfg = &opts.scenario;
    cfg.check()?;
    if !(0.0..1.0).contains(&cfg.fault_rate) || !(0.0..1.0).contains(&cfg.late_rate) {
        anyhow::bail!("--fault-rate and --late-rate must be in [0, 1)");
    }
    let requests = match &opts.requests {
        Some(p) => read_requests(p)?,
        None => random_requests(&g, cfg)?,
    };
    let faults = (cfg.fault_rate > 0.0).then(|| Faults::new(cfg.fault_rate, cfg.seed));
    if cfg.queue != crate::simulate::QueueOrder::Overtaking && opts.link != "sim" {
        anyhow::bail!(
            "--queue strict: the order of a real ground station's queue is built into its firmware; --queue applies to --link sim"
        );
    }
    let mut client = link::client_for(
        &opts.link,
        g,
        cfg.ground_station(),
        faults,
        opts.key_file.as_deref(),
    )?;
    if let Some(path) = &opts.journal {
        client = client.with_journal(link::Journal::open_for_new_run(path, &bytes)?);
    }
    let start = Instant::now();
    let log = run_scenario(&mut client, &g, cfg, &requests)
        .with_context(|| format!("simulation over --link {}", opts.link))?;
    let secs = start.elapsed().as_secs_f64();
    let st = client.stats();
    let mut report = log.table();
    if let Some((mean, p95)) = log.air_over_straight(&g) {
        report.push_str(&format!(
            "time in the air over the straight-line time (start to goal at the flight's speed): mean {mean:.2}, p95 {p95:.2}\n"
        ));
    }
    report.push_str(&format!(
        "link {}: {} commands, {} frames sent ({} retransmissions), {} bytes out, {} bytes in, {:.3} s\n",
        opts.link, st.commands, st.frames_sent, st.retransmissions, st.bytes_sent, st.bytes_received, secs
    ));
    if let Some(path) = &opts.log {
        write_log(path, &log)?;
    }
    Ok(Outcome { log, report })
}

/// Writes the log as JSON, atomically.
pub fn write_log(path: &Path, log: &SimLog) -> anyhow::Result<()> {
    let text = serde_json::to_string(log).context("encoding the log")?;
    crate::output::write(path, text.as_bytes())
}
