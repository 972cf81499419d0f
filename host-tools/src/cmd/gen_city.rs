//! `host-tools gen-city`: a synthetic city like the paper's.
use std::path::Path;

use crate::city::synthetic::{generate, room_for, GenOptions};

/// `gen-city`'s arguments.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// RNG seed.
    #[arg(long)]
    pub seed: u64,
    /// Cells along x.
    #[arg(long, default_value_t = 91)]
    pub nx: u32,
    /// Cells along y.
    #[arg(long, default_value_t = 91)]
    pub ny: u32,
    /// Number of buildings.
    #[arg(long, default_value_t = 30)]
    pub buildings: usize,
    /// Output file [default: print to stdout].
    #[arg(short, long)]
    pub out: Option<std::path::PathBuf>,
}

impl Args {
    /// The city's JSON when there is no `--out`; nothing otherwise.
    pub fn run(self) -> anyhow::Result<super::Report> {
        let opts = GenOptions {
            seed: self.seed,
            nx: self.nx,
            ny: self.ny,
            buildings: self.buildings,
        };
        let text = run(&opts, self.out.as_deref())?;
        Ok(match self.out {
            Some(_) => super::Report::default(),
            None => super::Report::text(text),
        })
    }
}

/// Generates a city and writes it as JSON to `out` (atomically) or returns the JSON text.
pub fn run(opts: &GenOptions, out: Option<&Path>) -> anyhow::Result<String> {
    let room = room_for(opts.nx, opts.ny);
    if opts.buildings > room {
        anyhow::bail!(
            "--buildings {}: at most {room} buildings fit a {} x {} grid (5 m cells) with the generator's 22 m streets; ask for fewer or a larger grid",
            opts.buildings,
            opts.nx,
            opts.ny
        );
    }
    let city = generate(opts);
    if city.buildings.len() < opts.buildings {
        anyhow::bail!(
            "--buildings {}: only {} fit this {} x {} grid with seed {} (the generator keeps 22 m streets): ask for at most {} or use a larger grid",
            opts.buildings,
            city.buildings.len(),
            opts.nx,
            opts.ny,
            opts.seed,
            city.buildings.len()
        );
    }
    let mut text = serde_json::to_string_pretty(&city)?;
    text.push('\n');
    // A generated city must pass the same validation as a hand-written one.
    crate::city::City::parse(text.as_bytes(), "<generated>")?;
    if let Some(path) = out {
        crate::output::write(path, text.as_bytes())?;
    }
    Ok(text)
}
