//! `host-tools gen-city`: a synthetic city like the paper's.
use std::path::Path;

use crate::gen_city::{generate, room_for, GenOptions};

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
