//! `host-tools demo [--out DIR] [--city CITY.json]`: the main job. Builds the graph of a city,
//! runs the paper's scenario through the `sim` link, prints Table 1, and writes the graph,
//! the log, pictures at the paper's moments and a `summary.md` that links them.
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};
use sha2::{Digest, Sha256};
use skyroad_shared::graph::encode::encode;
use skyroad_shared::GraphView;

use crate::city::City;
use crate::generate::laplace::SolveOptions;
use crate::link::{Client, SimLink};
use crate::render::{self, Scene, Size};
use crate::simulate::{random_requests, run as run_scenario, ScenarioConfig};

/// `demo`'s arguments.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Output directory.
    #[arg(long, default_value = "demo-out")]
    pub out: PathBuf,
    /// The city.
    #[arg(long, default_value = "examples/paper-91.json")]
    pub city: PathBuf,
    #[command(flatten)]
    pub scenario: super::simulate::ScenarioArgs,
    /// Picture width, pixels.
    #[arg(long, default_value_t = 2600)]
    pub width: u32,
    /// Picture height, pixels.
    #[arg(long, default_value_t = 1100)]
    pub height: u32,
    /// The order waiting requests are served in.
    #[arg(long, value_enum, default_value_t = crate::simulate::QueueOrder::Overtaking)]
    pub queue: crate::simulate::QueueOrder,
}

impl Args {
    /// Runs the demo; what it printed.
    pub fn run(self) -> anyhow::Result<super::Report> {
        let size = super::render::size(self.width, self.height)?;
        let scenario = ScenarioConfig {
            queue: self.queue,
            ..self.scenario.config()
        };
        let o = run(&self.city, &self.out, &scenario, size)?;
        Ok(super::Report::text(o.report))
    }
}

/// A picture the demo draws.
enum Picture {
    /// Every floor's skyroads.
    Floors,
    /// The run at a step.
    At(u32),
    /// Every path allocated over the run.
    AllPaths,
}

/// What the demo produced.
#[derive(Debug)]
pub struct Outcome {
    /// Everything printed: build summary, Table 1, the files written.
    pub report: String,
    /// Files written, in `out`.
    pub files: Vec<PathBuf>,
}

/// Runs the demo.
pub fn run(
    city_path: &Path,
    out: &Path,
    scenario: &ScenarioConfig,
    size: Size,
) -> anyhow::Result<Outcome> {
    let bar = ProgressBar::new(7);
    bar.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    std::fs::create_dir_all(out).with_context(|| format!("{}: cannot create", out.display()))?;
    for name in ["graph.bin", "log.json", "summary.md"] {
        crate::output::refuse_same(&out.join(name), &[("the city file", city_path)])?;
    }
    bar.set_message("building the skyroad graph");
    let text = crate::input::read(city_path, crate::input::limits::CITY, "city file")
        .map_err(|e| anyhow::anyhow!("{e:#} (give another with --city)"))?;
    let city = City::parse(&text, &city_path.display().to_string())?;
    let hash: [u8; 32] = Sha256::digest(&text).into();
    let built = crate::generate::build(&city, hash, &SolveOptions::default())?;
    let bytes = encode(&built.data).context("encoding graph.bin")?;
    let graph_path = out.join("graph.bin");
    crate::output::write(&graph_path, &bytes)?;
    let g = GraphView::from_bytes(&bytes).context("the graph just built")?;
    bar.inc(1);

    bar.set_message("running the scenario");
    let reqs = random_requests(&g, scenario)?;
    let link = SimLink::new(g, scenario.ground_station(), None)?;
    let mut client = Client::new(link);
    let log = run_scenario(&mut client, &g, scenario, &reqs)?;
    let log_path = out.join("log.json");
    super::simulate::write_log(&log_path, &log)?;
    bar.inc(1);

    let scene = Scene {
        graph: g,
        psi: Some(built.floors.iter().map(|f| f.field.psi.clone()).collect()),
        city: Some(&city),
    };
    // The paper's moments: the first request after 200, the release at 250, the next T_check.
    let t_request = log
        .flights
        .iter()
        .map(|f| f.t_request)
        .filter(|&t| t > 200)
        .min();
    let t_clear = 250.min(scenario.steps.saturating_sub(1));
    let t_check = log
        .flights
        .iter()
        .filter_map(|f| f.t_check)
        .filter(|&t| t > t_clear)
        .min();
    let mut pictures = vec![(
        "all-floors.png".to_string(),
        "Fixed skyroads across all levels".to_string(),
        Picture::Floors,
    )];
    if let Some(k) = t_request {
        pictures.push((
            format!("at-{k}-request.png"),
            format!("k = {k}: the first T_request after 200"),
            Picture::At(k),
        ));
    }
    pictures.push((
        format!("at-{t_clear}-clear.png"),
        format!("k = {t_clear}: T_clear (N_T = {})", scenario.clear_every),
        Picture::At(t_clear),
    ));
    if let Some(k) = t_check {
        pictures.push((
            format!("at-{k}-check.png"),
            format!("k = {k}: the next T_check"),
            Picture::At(k),
        ));
    }
    pictures.push((
        "all-paths.png".to_string(),
        "All paths allocated over the run".to_string(),
        Picture::AllPaths,
    ));
    // Pictures of an earlier demo in this folder at other moments would sit beside these
    // and read as this run's: remove the ones this command names (`at-K-<moment>.png`).
    let removed = crate::output::remove_own(out, |name| {
        is_moment_picture(name) && !pictures.iter().any(|(n, _, _)| n == name)
    })?;
    let mut files = vec![graph_path.clone(), log_path.clone()];
    for (name, _, k) in &pictures {
        bar.set_message(format!("drawing {name}"));
        let path = out.join(name);
        match k {
            Picture::Floors => render::all_floors(&scene, &path, size)?,
            Picture::At(k) => render::at_step(&scene, &log, *k, &path, size)?,
            Picture::AllPaths => render::all_paths(&scene, &log, &path, size)?,
        }
        files.push(path);
        bar.inc(1);
    }
    bar.finish_and_clear();

    let s = &built.summary;
    let mut report = String::new();
    let _ = writeln!(
        report,
        "{}: {} floors, {} skyroads, {} segments, {} edges, {} component{}",
        city.name.as_deref().unwrap_or("city"),
        s.floors,
        s.skyroads,
        s.segments,
        s.edges,
        s.components,
        if s.components == 1 {
            " (strongly connected)"
        } else {
            "s"
        }
    );
    let table = log.table();
    report.push_str(&table);
    let mut md = String::new();
    let _ = writeln!(
        md,
        "# skyroad C-UTM demo: {}\n",
        city.name.as_deref().unwrap_or("city")
    );
    let _ = writeln!(md, "City `{}`; graph [`graph.bin`](graph.bin): {} floors, {} skyroads, {} segments, {} edges, {} component(s).\n", city_path.display(), s.floors, s.skyroads, s.segments, s.edges, s.components);
    let _ = writeln!(
        md,
        "Scenario: {} UAS, {} steps, N_T = {}, seed {}; log [`log.json`](log.json).\n",
        scenario.uas, scenario.steps, scenario.clear_every, scenario.seed
    );
    let _ = writeln!(md, "```text\n{table}```\n");
    for (name, what, _) in &pictures {
        let _ = writeln!(md, "## {what}\n\n![{what}]({name})\n");
    }
    let summary = out.join("summary.md");
    crate::output::write(&summary, md.as_bytes())?;
    files.push(summary);
    for f in &files {
        let _ = writeln!(report, "wrote {}", f.display());
    }
    if removed > 0 {
        let _ = writeln!(
            report,
            "removed {removed} pictures of an earlier demo in {}",
            out.display()
        );
    }
    Ok(Outcome { report, files })
}

/// Whether a file name is one of the demo's pictures of a moment: `at-<step>-<moment>.png`.
fn is_moment_picture(name: &str) -> bool {
    let Some(rest) = name
        .strip_prefix("at-")
        .and_then(|r| r.strip_suffix(".png"))
    else {
        return false;
    };
    let Some((k, moment)) = rest.split_once('-') else {
        return false;
    };
    !k.is_empty()
        && k.bytes().all(|b| b.is_ascii_digit())
        && matches!(moment, "request" | "clear" | "check")
}
