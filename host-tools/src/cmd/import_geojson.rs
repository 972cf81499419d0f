//! `host-tools import-geojson BUILDINGS.geojson -o CITY.json [...]`.
use std::path::Path;

use anyhow::Context;

use crate::import::{import, ImportOptions, ImportReport};

/// Imports, writes the city atomically, and returns the report.
pub fn run(
    buildings: &Path,
    no_fly: Option<&Path>,
    out: &Path,
    opts: &ImportOptions,
) -> anyhow::Result<ImportReport> {
    let mut inputs = vec![("the buildings file", buildings)];
    inputs.extend(no_fly.map(|p| ("the no-fly file", p)));
    crate::output::refuse_same(out, &inputs)?;
    // The features are held in memory while the city is made: measured 6.5 times the file
    // (212 MB peak for 33 MB of Lower Manhattan repeated; a whole-file JSON tree made it 10
    // to 16 times). Refuse up front rather than abort half way.
    let size = std::fs::metadata(buildings).map_or(0, |m| m.len())
        + no_fly
            .and_then(|p| std::fs::metadata(p).ok())
            .map_or(0, |m| m.len());
    super::check_memory(
        &format!(
            "{}: importing {:.0} MB of GeoJSON",
            buildings.display(),
            size as f64 / 1e6
        ),
        size.saturating_mul(8),
    )?;
    let text = std::fs::read_to_string(buildings)
        .with_context(|| format!("{}: cannot read", buildings.display()))?;
    let nf = match no_fly {
        Some(p) => Some((
            std::fs::read_to_string(p).with_context(|| format!("{}: cannot read", p.display()))?,
            p.display().to_string(),
        )),
        None => None,
    };
    let (city, report) = import(
        &text,
        &buildings.display().to_string(),
        nf.as_ref().map(|(t, f)| (t.as_str(), f.as_str())),
        opts,
    )?;
    let json = serde_json::to_string_pretty(&city).context("encoding the city")?;
    crate::output::write(out, json.as_bytes())?;
    Ok(report)
}
