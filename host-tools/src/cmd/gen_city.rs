//! `host-tools gen-city`: a synthetic city like the paper's.
use std::path::Path;

use crate::gen_city::{generate, GenOptions};

/// Generates a city and writes it as JSON to `out` (atomically) or returns the JSON text.
pub fn run(opts: &GenOptions, out: Option<&Path>) -> anyhow::Result<String> {
    let city = generate(opts);
    let mut text = serde_json::to_string_pretty(&city)?;
    text.push('\n');
    // A generated city must pass the same validation as a hand-written one.
    crate::city::City::parse(text.as_bytes(), "<generated>")?;
    if let Some(path) = out {
        super::write_atomic(path, text.as_bytes())?;
    }
    Ok(text)
}
