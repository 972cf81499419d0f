//! `host-tools import-geojson BUILDINGS.geojson -o CITY.json [...]`.
use std::path::Path;

use anyhow::Context;

use crate::city::geojson::{import, HeightRules, ImportOptions, ImportReport, Rotation};

/// `import-geojson`'s arguments.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Buildings: Polygons or MultiPolygons with a height property.
    pub buildings: std::path::PathBuf,
    /// Output city file.
    #[arg(short, long)]
    pub out: std::path::PathBuf,
    /// Grid resolution, metres.
    #[arg(long, default_value_t = 2.0)]
    pub cell_m: f64,
    /// Only this area: lon0,lat0,lon1,lat1 (degrees); the grid's origin is its SW corner.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub bbox: Option<Vec<f64>>,
    /// Height property [default: the first of height, height_m, render_height_m].
    #[arg(long)]
    pub height_prop: Option<String>,
    /// Unit of the height property.
    #[arg(long, value_parser = ["m", "ft"], default_value = "m")]
    pub height_unit: String,
    /// Number-of-storeys property, used when a building has no height.
    #[arg(long)]
    pub levels_prop: Option<String>,
    /// Storey height, metres.
    #[arg(long, default_value_t = 3.0)]
    pub level_height_m: f64,
    /// Height for buildings with none [default: skip them, and count them].
    #[arg(long, conflicts_with = "skip_missing")]
    pub default_height_m: Option<f64>,
    /// Skip buildings with no height (the default without --default-height-m; counted in the
    /// report).
    #[arg(long)]
    pub skip_missing: bool,
    /// No-fly volumes: GeoJSON polygons with floor_m and ceiling_m properties.
    #[arg(long)]
    pub no_fly: Option<std::path::PathBuf>,
    /// City name.
    #[arg(long)]
    pub name: Option<String>,
    /// Floors.
    #[arg(long, default_value_t = crate::city::Floors::PAPER.count)]
    pub floors: u32,
    /// Altitude of floor 1, metres.
    #[arg(long, default_value_t = crate::city::Floors::PAPER.first_altitude_m)]
    pub first_altitude_m: f64,
    /// Floor spacing, metres.
    #[arg(long, default_value_t = crate::city::Floors::PAPER.spacing_m)]
    pub spacing_m: f64,
    /// Minimum skyroad width, metres.
    #[arg(long, default_value_t = crate::city::SkyroadParams::PAPER.min_width_m)]
    pub min_width_m: f64,
    /// Segment length, metres.
    #[arg(long, default_value_t = crate::city::SkyroadParams::PAPER.segment_length_m)]
    pub segment_length_m: f64,
    /// Clearance around keep-out, metres.
    #[arg(long, default_value_t = crate::city::SkyroadParams::PAPER.clearance_m)]
    pub clearance_m: f64,
    /// Cut skyroads wider than two lanes across their flow into lanes about this wide,
    /// metres (at least --min-width-m; default: no lanes, as in the paper).
    #[arg(long)]
    pub lane_width_m: Option<f64>,
    /// Turn the city frame (and so the skyroads) to the streets: `auto` (the buildings'
    /// dominant edge direction, when at least 30% of their edge length is within 5 degrees
    /// of it: a street grid; else east), `none` (east and north, as `0`) or degrees
    /// counter-clockwise from east. Skyroads along the streets are straighter and their
    /// routes shorter. Default: `auto`, or `none` with --bbox (a turned grid covering a
    /// longitude and latitude box is larger than it).
    #[arg(long, value_parser = parse_rotation)]
    pub rotate: Option<Rotation>,
    /// Zone-value lattice in minimum widths (0: the paper's exact values; default 1.5).
    #[arg(long)]
    pub zone_lattice: Option<f64>,
}

impl Args {
    /// Checks the arguments, imports and writes the city; the import report.
    pub fn run(self) -> anyhow::Result<super::Report> {
        if let Some(b) = &self.bbox {
            if b.len() != 4 {
                anyhow::bail!(
                    "--bbox: expected lon0,lat0,lon1,lat1, got {} numbers",
                    b.len()
                );
            }
        }
        let rotation = self.rotation();
        let mut floors = crate::city::Floors::PAPER;
        floors.count = self.floors;
        floors.first_altitude_m = self.first_altitude_m;
        floors.spacing_m = self.spacing_m;
        let mut skyroads = crate::city::SkyroadParams::PAPER;
        skyroads.min_width_m = self.min_width_m;
        skyroads.segment_length_m = self.segment_length_m;
        skyroads.clearance_m = self.clearance_m;
        skyroads.lane_width_m = self.lane_width_m;
        skyroads.zone_lattice = self.zone_lattice;
        let report = run(
            &self.buildings,
            self.no_fly.as_deref(),
            &self.out,
            &ImportOptions {
                name: self.name,
                cell_m: self.cell_m,
                bbox: self.bbox.map(|b| [b[0], b[1], b[2], b[3]]),
                heights: HeightRules {
                    prop: self.height_prop,
                    feet: self.height_unit == "ft",
                    levels_prop: self.levels_prop,
                    level_height_m: self.level_height_m,
                    // Skipping is the rule without a default height: --skip-missing says so.
                    default_height_m: self.default_height_m.filter(|_| !self.skip_missing),
                },
                floors,
                skyroads,
                rotation,
            },
        )?;
        Ok(super::Report {
            text: format!("{report}\nwrote {}\n", self.out.display()),
            with_process_cost: true,
            ..Default::default()
        })
    }

    /// The frame's turn: `--rotate`, else `auto` without --bbox and none with it.
    pub fn rotation(&self) -> Rotation {
        match (self.rotate, &self.bbox) {
            (Some(r), _) => r,
            (None, None) => Rotation::Auto,
            (None, Some(_)) => Rotation::None,
        }
    }
}

/// `--rotate auto` or a number of degrees.
fn parse_rotation(s: &str) -> Result<Rotation, String> {
    if s.eq_ignore_ascii_case("auto") {
        return Ok(Rotation::Auto);
    }
    if s.eq_ignore_ascii_case("none") {
        return Ok(Rotation::None);
    }
    match s.parse::<f64>() {
        Ok(d) if d.is_finite() => Ok(Rotation::Degrees(d)),
        _ => Err(format!(
            "expected `auto`, `none` or a finite number of degrees, got `{s}`"
        )),
    }
}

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
    // The stages on a terminal (cleared at the end): reading, importing, writing.
    let bar = super::stage_bar();
    bar.set_length(3);
    bar.set_message(format!("reading {}", buildings.display()));
    let text = crate::input::read_to_string(buildings, crate::input::limits::GEOJSON, "GeoJSON")?;
    let nf = match no_fly {
        Some(p) => Some((
            crate::input::read_to_string(p, crate::input::limits::GEOJSON, "GeoJSON")?,
            p.display().to_string(),
        )),
        None => None,
    };
    bar.inc(1);
    bar.set_message(format!(
        "importing {:.0} MB of features (projected, checked, made a city)",
        size as f64 / 1e6
    ));
    let (city, report) = import(
        &text,
        &buildings.display().to_string(),
        nf.as_ref().map(|(t, f)| (t.as_str(), f.as_str())),
        opts,
    )?;
    bar.inc(1);
    bar.set_message(format!("writing {}", out.display()));
    let json = serde_json::to_string_pretty(&city).context("encoding the city")?;
    crate::output::write(out, json.as_bytes())?;
    bar.inc(1);
    Ok(report)
}
