//! `host-tools simulate GRAPH.bin [...]`: the paper's scenario through a link.
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use skyroad_firmware::supervisor::Config;

use crate::link::{self, Client, Faults};
use crate::simulate::{
    random_requests, read_requests, run as run_scenario, ScenarioConfig, SimLog,
};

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
}

/// What a run produced.
#[derive(Debug)]
pub struct Outcome {
    /// The log.
    pub log: SimLog,
    /// Table 1 and totals.
    pub report: String,
}

/// Runs the scenario.
pub fn run(opts: &Options) -> anyhow::Result<Outcome> {
    if let Some(log) = &opts.log {
        let mut inputs = vec![("the graph file", opts.graph.as_path())];
        inputs.extend(opts.requests.as_deref().map(|p| ("the requests file", p)));
        crate::output::refuse_same(log, &inputs)?;
    }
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
    let sup_cfg = Config {
        n_t: cfg.clear_every,
        ..Config::DEFAULT
    };
    let t = link::open(&opts.link, g, sup_cfg, faults)?;
    let mut client = Client::new(t);
    let start = Instant::now();
    let log = run_scenario(&mut client, &g, cfg, &requests)
        .with_context(|| format!("simulation over --link {}", opts.link))?;
    let secs = start.elapsed().as_secs_f64();
    let st = client.stats();
    let mut report = log.table();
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
