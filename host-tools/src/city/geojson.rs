//! Building footprints from GeoJSON (EPSG:4326 lon/lat) to a city file.
//!
//! Coordinates are projected with a transverse Mercator on WGS84 centred on the area
//! (`proj4rs`): within a few kilometres its scale error is far below a millimetre per metre.
//! The grid's origin is the south-west corner of the area: the data's bounding box, or
//! `bbox`. Polygons and MultiPolygons are imported with their holes; everything else, and
//! every feature that cannot be used, is counted in the report with the reason.

use std::collections::BTreeMap;

use anyhow::{bail, Context};
use geojson::{GeoJson, Geometry, Value};
use serde_json::{Map, Value as Json};

use crate::city::{
    polygon_with_holes, Building, City, Floors, Grid, NoFly, SkyroadParams as Skyroads,
    CITY_FORMAT, MAX_TOTAL_CELLS,
};

/// Where heights come from.
#[derive(Clone, Debug)]
pub struct HeightRules {
    /// Property holding the height; `None`: the first of `height`, `height_m`,
    /// `render_height_m` present.
    pub prop: Option<String>,
    /// Its unit: metres (`false`) or feet (`true`).
    pub feet: bool,
    /// Property holding the number of storeys, used when there is no height.
    pub levels_prop: Option<String>,
    /// Storey height, metres.
    pub level_height_m: f64,
    /// Height for buildings with none; `None`: such buildings are skipped.
    pub default_height_m: Option<f64>,
}

impl Default for HeightRules {
    fn default() -> Self {
        Self {
            prop: None,
            feet: false,
            levels_prop: None,
            level_height_m: 3.0,
            default_height_m: None,
        }
    }
}

/// Import settings.
#[derive(Clone, Debug)]
pub struct ImportOptions {
    /// City name.
    pub name: Option<String>,
    /// Grid resolution, metres.
    pub cell_m: f64,
    /// `[lon0, lat0, lon1, lat1]`: only this area (features outside are skipped).
    pub bbox: Option<[f64; 4]>,
    /// Heights.
    pub heights: HeightRules,
    /// Floors.
    pub floors: Floors,
    /// Skyroad settings.
    pub skyroads: Skyroads,
    /// The city frame's orientation.
    pub rotation: Rotation,
}

/// A share of edge length within 5 degrees of the dominant direction above which the footprints
/// are called a street grid (uniformly random edges give about a ninth).
pub const STREET_GRID_SHARE: f64 = 0.3;

impl ImportOptions {
    /// `import-geojson`'s defaults at `cell_m` metres a cell: no name, the data's own area,
    /// the default height rules, floors and skyroad settings; the frame not turned (the
    /// command's own default is [`Rotation::Auto`]; a library caller says which it wants).
    pub fn with_cell(cell_m: f64) -> Self {
        Self {
            name: None,
            cell_m,
            bbox: None,
            heights: HeightRules::default(),
            floors: Floors::PAPER,
            skyroads: Skyroads::PAPER,
            rotation: Rotation::None,
        }
    }
}

/// How the city frame is turned (`import-geojson --rotate`).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum Rotation {
    /// x east, y north (the projection's axes).
    #[default]
    None,
    /// x this many degrees counter-clockwise from east.
    Degrees(f64),
    /// x along the dominant direction of the buildings' edges ([`dominant_edge_angle`]) when
    /// they form a street grid (at least [`STREET_GRID_SHARE`] of their length within 5
    /// degrees of it); east when they do not. `import-geojson`'s default.
    Auto,
}

/// The dominant direction of the footprints' edges, degrees in `[0, 90)` counter-clockwise
/// from east, with each edge weighted by its length: the peak of a histogram of edge angles
/// modulo 90 (half-degree bins, smoothed over 2.5 degrees), refined to the length-weighted
/// mean angle within that window. Street grids put most edge length on two perpendicular
/// directions, and modulo 90 they are one. Also the share of the edge length within 5 degrees
/// of it (a street grid: most; scattered or round buildings: about a ninth). `None` without
/// edges.
pub fn dominant_edge_angle(rings: &[Vec<[f64; 2]>]) -> Option<(f64, f64)> {
    const BINS: usize = 180;
    let mut hist = [0.0f64; BINS];
    let mut edges = Vec::new();
    for ring in rings {
        for (k, p) in ring.iter().enumerate() {
            let q = ring[(k + 1) % ring.len()];
            let (dx, dy) = (q[0] - p[0], q[1] - p[1]);
            let len = dx.hypot(dy);
            if len > 0.0 && len.is_finite() {
                let a = dy.atan2(dx).to_degrees().rem_euclid(90.0);
                hist[((a * 2.0) as usize).min(BINS - 1)] += len;
                edges.push((a, len));
            }
        }
    }
    if edges.is_empty() {
        return None;
    }
    let window = 5isize;
    let smooth = |b: usize| -> f64 {
        (-window..=window)
            .map(|d| hist[(b as isize + d).rem_euclid(BINS as isize) as usize])
            .sum()
    };
    let peak = (0..BINS).max_by(|&a, &b| smooth(a).total_cmp(&smooth(b)))?;
    let centre = (peak as f64 + 0.5) / 2.0;
    // Mean of the angles within the window, each taken on the side of `centre` it is near
    // (an angle of 89.8 is -0.2 next to a peak at 0.1).
    let (mut sum, mut weight) = (0.0, 0.0);
    for &(a, len) in &edges {
        let d = (a - centre + 45.0).rem_euclid(90.0) - 45.0;
        if d.abs() <= window as f64 / 2.0 + 0.25 {
            sum += d * len;
            weight += len;
        }
    }
    let angle = (centre + sum / weight).rem_euclid(90.0);
    let total: f64 = edges.iter().map(|e| e.1).sum();
    let near: f64 = edges
        .iter()
        .filter(|&&(a, _)| ((a - angle + 45.0).rem_euclid(90.0) - 45.0).abs() <= 5.0)
        .map(|e| e.1)
        .sum();
    Some((angle, near / total))
}

/// What the import did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ImportReport {
    /// Features read.
    pub features: usize,
    /// Buildings imported (one per polygon of a MultiPolygon).
    pub imported: usize,
    /// Of those, with the default height.
    pub defaulted: usize,
    /// Of those, with a height from storeys.
    pub from_levels: usize,
    /// Skipped, by reason.
    pub skipped: BTreeMap<String, usize>,
    /// No-fly volumes imported.
    pub no_fly: usize,
    /// The footprints' dominant edge direction (degrees from east, modulo 90) and the share
    /// of edge length within 5 degrees of it ([`dominant_edge_angle`]).
    pub dominant_edge: Option<(f64, f64)>,
    /// The city frame's turn, degrees counter-clockwise from east (0: not turned).
    pub rotation_deg: f64,
}

impl std::fmt::Display for ImportReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} features: {} buildings imported ({} with the default height, {} from storeys), {} no-fly volumes",
            self.features, self.imported, self.defaulted, self.from_levels, self.no_fly
        )?;
        for (why, n) in &self.skipped {
            write!(f, "\n  skipped {n}: {why}")?;
        }
        if let Some((angle, share)) = self.dominant_edge {
            write!(
                f,
                "\nbuildings' edges: dominant direction {angle:.1} degrees from east (modulo 90), {:.0}% of their length within 5 degrees of it; ",
                100.0 * share
            )?;
            if self.rotation_deg != 0.0 {
                write!(
                    f,
                    "the city frame is turned {:.1} degrees",
                    self.rotation_deg
                )?;
            } else if share >= STREET_GRID_SHARE && angle.min(90.0 - angle) > 5.0 {
                write!(f, "a street grid off the axes: --rotate auto turns the city frame (and the skyroads) to it")?;
            } else if share < STREET_GRID_SHARE {
                write!(
                    f,
                    "no street grid (under {:.0}%), so the city frame is not turned",
                    100.0 * STREET_GRID_SHARE
                )?;
            } else {
                write!(f, "the city frame is not turned")?;
            }
        }
        Ok(())
    }
}

use crate::city::georef::{Geo, Projection};

/// Projects `(lon, lat)` points to metres in a local transverse Mercator centred at
/// `(lon0, lat0)` (for tests and tools).
pub fn project(lon0: f64, lat0: f64, pts: &[(f64, f64)]) -> anyhow::Result<Vec<(f64, f64)>> {
    let p = Projection::new(lon0, lat0)?;
    pts.iter().map(|&(lon, lat)| p.forward(lon, lat)).collect()
}

/// A number from a property: a JSON number or a plain numeric string.
fn number(v: Option<&Json>) -> Result<Option<f64>, String> {
    match v {
        None | Some(Json::Null) => Ok(None),
        Some(Json::Number(n)) => n
            .as_f64()
            .map(Some)
            .ok_or_else(|| format!("{n} is not a number")),
        Some(Json::String(s)) if s.trim().is_empty() => Ok(None),
        Some(Json::String(s)) => s
            .trim()
            .parse::<f64>()
            .map(Some)
            .map_err(|_| format!("{s:?} is not a number")),
        Some(other) => Err(format!("{other} is not a number")),
    }
}

/// The height of a feature, metres, and how it was found.
enum Height {
    Given(f64),
    Levels(f64),
    Default(f64),
}

fn height(props: &Map<String, Json>, rules: &HeightRules) -> Result<Height, String> {
    let keys: Vec<&str> = match &rules.prop {
        Some(p) => vec![p.as_str()],
        None => vec!["height", "height_m", "render_height_m"],
    };
    for k in &keys {
        match number(props.get(*k)) {
            Ok(Some(h)) => {
                let m = if rules.feet { h * 0.3048 } else { h };
                return if m.is_finite() && m > 0.0 {
                    Ok(Height::Given(m))
                } else {
                    Err(format!("height {h} is not positive"))
                };
            }
            Ok(None) => {}
            Err(e) => return Err(format!("unparsable height ({k}: {e})")),
        }
    }
    if let Some(lp) = &rules.levels_prop {
        match number(props.get(lp.as_str())) {
            Ok(Some(n)) if n.is_finite() && n > 0.0 => {
                return Ok(Height::Levels(n * rules.level_height_m))
            }
            Ok(Some(n)) => return Err(format!("{n} storeys")),
            Ok(None) => {}
            Err(e) => return Err(format!("unparsable storeys ({lp}: {e})")),
        }
    }
    match rules.default_height_m {
        Some(h) => Ok(Height::Default(h)),
        None => Err("no height (give --default-height-m to keep such buildings)".into()),
    }
}

/// The polygons of a geometry as lon/lat rings (outer first); `Err` names the type.
fn polygons(g: &Geometry) -> Result<Vec<Vec<Vec<Vec<f64>>>>, String> {
    match &g.value {
        Value::Polygon(p) => Ok(vec![p.clone()]),
        Value::MultiPolygon(m) => Ok(m.clone()),
        Value::Point(_) => Err("geometry Point".into()),
        Value::MultiPoint(_) => Err("geometry MultiPoint".into()),
        Value::LineString(_) => Err("geometry LineString".into()),
        Value::MultiLineString(_) => Err("geometry MultiLineString".into()),
        Value::GeometryCollection(_) => Err("geometry GeometryCollection".into()),
    }
}

/// Whether every ring of a polygon can be projected: at least 3 positions, each a finite
/// longitude in -180..180 and latitude in -90..90 degrees.
fn rings_usable(rings: &[Vec<Vec<f64>>]) -> Result<(), String> {
    for (k, ring) in rings.iter().enumerate() {
        let what = if k == 0 { "outer ring" } else { "hole" };
        if ring.len() < 3 {
            return Err(format!("a {what} with fewer than 3 positions"));
        }
        for p in ring {
            match p.as_slice() {
                [lon, lat, ..]
                    if (-180.0..=180.0).contains(lon) && (-90.0..=90.0).contains(lat) => {}
                _ => {
                    return Err(
                        "coordinates outside longitude -180..180 or latitude -90..90 degrees"
                            .into(),
                    )
                }
            }
        }
    }
    Ok(())
}

/// One feature's polygons, projected; each ring `[[x, y], ...]`.
type Rings = Vec<Vec<[f64; 2]>>;

/// A FeatureCollection read feature by feature: each feature goes through `geojson`'s JSON
/// object form alone and is converted before the next is read, instead of the whole file
/// becoming one tree of JSON values first (about 10 times the file: 319 MB for 33 MB).
struct Collection(Option<Vec<geojson::Feature>>);

impl<'de> serde::Deserialize<'de> for Collection {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> serde::de::Visitor<'de> for V {
            type Value = Collection;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str("a GeoJSON object")
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(
                self,
                mut m: A,
            ) -> Result<Collection, A::Error> {
                let (mut kind, mut feats) = (None::<String>, None);
                while let Some(k) = m.next_key::<String>()? {
                    match k.as_str() {
                        "type" => kind = Some(m.next_value()?),
                        "features" => feats = Some(m.next_value::<Vec<geojson::Feature>>()?),
                        _ => {
                            m.next_value::<serde::de::IgnoredAny>()?;
                        }
                    }
                }
                // Anything but a FeatureCollection is read the ordinary way (it is one feature
                // or geometry, small).
                Ok(Collection(
                    feats.filter(|_| kind.as_deref() == Some("FeatureCollection")),
                ))
            }
        }
        d.deserialize_map(V)
    }
}

fn features(text: &str, file: &str) -> anyhow::Result<Vec<geojson::Feature>> {
    if let Ok(Collection(Some(f))) = serde_json::from_str::<Collection>(text) {
        return Ok(f);
    }
    let gj: GeoJson = text
        .parse()
        .with_context(|| format!("{file}: not GeoJSON"))?;
    Ok(match gj {
        GeoJson::FeatureCollection(fc) => fc.features,
        GeoJson::Feature(f) => vec![f],
        GeoJson::Geometry(_) => {
            bail!("{file}: a bare geometry; expected a Feature or FeatureCollection")
        }
    })
}

/// Imports buildings (and optional no-fly volumes with `floor_m`/`ceiling_m` properties).
pub fn import(
    buildings: &str,
    buildings_file: &str,
    no_fly: Option<(&str, &str)>,
    opts: &ImportOptions,
) -> anyhow::Result<(City, ImportReport)> {
    if !(opts.cell_m.is_finite() && opts.cell_m > 0.0) {
        bail!(
            "--cell-m must be a positive number of metres, got {}",
            opts.cell_m
        );
    }
    // A NaN or infinite option would be written as JSON null (a lane width of NaN silently
    // meant no lanes): every number must be one.
    let (fl, sk, hr) = (&opts.floors, &opts.skyroads, &opts.heights);
    for (name, v) in [
        ("--first-altitude-m", Some(fl.first_altitude_m)),
        ("--spacing-m", Some(fl.spacing_m)),
        ("--min-width-m", Some(sk.min_width_m)),
        ("--segment-length-m", Some(sk.segment_length_m)),
        ("--clearance-m", Some(sk.clearance_m)),
        ("--lane-width-m", sk.lane_width_m),
        ("--level-height-m", Some(hr.level_height_m)),
        ("--default-height-m", hr.default_height_m),
    ] {
        if let Some(v) = v.filter(|v| !v.is_finite()) {
            bail!("{name}: expected a finite number of metres, got {v}");
        }
    }
    // A storey or a building of no height (or below ground) is no building.
    for (name, v) in [
        ("--level-height-m", Some(hr.level_height_m)),
        ("--default-height-m", hr.default_height_m),
    ] {
        if let Some(v) = v.filter(|&v| v <= 0.0) {
            bail!("{name}: expected a positive number of metres, got {v}");
        }
    }
    if let Some(v) = sk.zone_lattice.filter(|v| !v.is_finite()) {
        bail!("--zone-lattice: expected a finite number of minimum widths, got {v}");
    }
    if let Some(b) = opts.bbox {
        let (lon, lat) = ([b[0], b[2]], [b[1], b[3]]);
        if !lon.iter().all(|v| (-180.0..=180.0).contains(v))
            || !lat.iter().all(|v| (-85.0..=85.0).contains(v))
        {
            bail!("--bbox {b:?}: expected longitudes in -180..180 and latitudes in -85..85 degrees (EPSG:4326)");
        }
        if b[0] > b[2] {
            bail!("--bbox {b:?}: lon0 is east of lon1: an area across the antimeridian is not supported (import each side separately)");
        }
    }
    let feats = features(buildings, buildings_file)?;
    let mut report = ImportReport {
        features: feats.len(),
        ..Default::default()
    };
    let skip = |r: &mut ImportReport, why: String| *r.skipped.entry(why).or_default() += 1;
    // The area: --bbox, or the data's lon/lat bounds.
    let area = match opts.bbox {
        Some(b) => {
            if !(b[0] < b[2] && b[1] < b[3] && b.iter().all(|v| v.is_finite())) {
                bail!("--bbox {b:?}: expected lon0,lat0,lon1,lat1 with lon0 < lon1, lat0 < lat1");
            }
            b
        }
        None => {
            let mut b = [f64::MAX, f64::MAX, f64::MIN, f64::MIN];
            for f in &feats {
                if let Some(Ok(ps)) = f.geometry.as_ref().map(polygons) {
                    // Features with impossible coordinates are skipped below, with the
                    // reason; they must not stretch the area.
                    for ring in ps
                        .iter()
                        .filter(|rings| rings_usable(rings).is_ok())
                        .flatten()
                    {
                        for p in ring {
                            b = [
                                b[0].min(p[0]),
                                b[1].min(p[1]),
                                b[2].max(p[0]),
                                b[3].max(p[1]),
                            ];
                        }
                    }
                }
            }
            if b[0] > b[2] {
                bail!("{buildings_file}: no polygon with valid coordinates to import");
            }
            if b[2] - b[0] > 180.0 {
                bail!(
                    "{buildings_file}: the data spans longitudes {} to {}: it crosses the antimeridian (not supported: import each side separately) or covers more than a city (give --bbox)",
                    b[0],
                    b[2]
                );
            }
            b
        }
    };
    if area.iter().any(|v| !v.is_finite()) || area[1] < -85.0 || area[3] > 85.0 {
        bail!("area {area:?}: expected lon/lat degrees (EPSG:4326) within +-85 degrees latitude");
    }
    // The size on the ground, before projecting: a transverse Mercator far from its central
    // meridian shrinks a continent to a few hundred km (-179..179 became 240 km).
    let (w_m, h_m) = {
        let r = 6_371_008.8_f64;
        let lat = area[1].abs().min(area[3].abs()).to_radians();
        (
            (area[2] - area[0]).to_radians() * r * lat.cos(),
            (area[3] - area[1]).to_radians() * r,
        )
    };
    if w_m.max(h_m) > crate::city::MAX_EXTENT_M {
        bail!(
            "the area {area:?} is about {:.0} x {:.0} km on the ground: more than a city ({} km a side at most); give a smaller --bbox",
            w_m / 1000.0,
            h_m / 1000.0,
            crate::city::MAX_EXTENT_M / 1000.0
        );
    }
    let proj_centre = (0.5 * (area[0] + area[2]), 0.5 * (area[1] + area[3]));
    let proj = Projection::new(proj_centre.0, proj_centre.1)?;
    // The city frame: the projection's axes turned by `theta` counter-clockwise.
    // The buildings' outlines, projected once: their dominant edge direction is reported
    // whatever the frame (so a user sees whether turning it to the streets would help), and a
    // turned frame covers them.
    let usable_rings = feats
        .iter()
        .filter_map(|f| f.geometry.as_ref().map(polygons))
        .filter_map(Result::ok)
        .flatten()
        .filter(|rings| !rings.is_empty() && rings_usable(rings).is_ok());
    let mut outlines = Vec::new();
    for rings in usable_rings {
        let ring: Vec<[f64; 2]> = rings[0]
            .iter()
            .map(|p| proj.forward(p[0], p[1]).map(|(x, y)| [x, y]))
            .collect::<anyhow::Result<_>>()?;
        outlines.push(ring);
    }
    report.dominant_edge = dominant_edge_angle(&outlines);
    let theta_deg = match opts.rotation {
        Rotation::None => 0.0,
        Rotation::Degrees(d) if d.is_finite() => d.rem_euclid(360.0),
        Rotation::Degrees(d) => bail!("--rotate: expected a finite number of degrees, got {d}"),
        Rotation::Auto => report
            .dominant_edge
            .filter(|&(_, share)| share >= STREET_GRID_SHARE)
            .map_or(0.0, |(a, _)| a),
    };
    report.rotation_deg = theta_deg;
    let (sin, cos) = theta_deg.to_radians().sin_cos();
    let turn = |(x, y): (f64, f64)| (x * cos + y * sin, -x * sin + y * cos);
    // The grid covers the area's corners in the city frame; a turned frame given no --bbox
    // covers the data itself (the turned box of the lon/lat box would be mostly empty).
    let corners: Vec<(f64, f64)> = if theta_deg != 0.0 && opts.bbox.is_none() {
        outlines
            .iter()
            .flatten()
            .map(|p| turn((p[0], p[1])))
            .collect()
    } else {
        [
            (area[0], area[1]),
            (area[2], area[1]),
            (area[0], area[3]),
            (area[2], area[3]),
        ]
        .iter()
        .map(|&(lon, lat)| proj.forward(lon, lat).map(turn))
        .collect::<anyhow::Result<_>>()?
    };
    drop(outlines);
    let x0 = corners.iter().map(|c| c.0).fold(f64::MAX, f64::min);
    let y0 = corners.iter().map(|c| c.1).fold(f64::MAX, f64::min);
    let x1 = corners.iter().map(|c| c.0).fold(f64::MIN, f64::max);
    let y1 = corners.iter().map(|c| c.1).fold(f64::MIN, f64::max);
    let nx = ((x1 - x0) / opts.cell_m).ceil().max(1.0);
    let ny = ((y1 - y0) / opts.cell_m).ceil().max(1.0);
    if nx * ny > MAX_TOTAL_CELLS as f64 {
        bail!(
            "the area is {:.0} x {:.0} m: {nx} x {ny} cells of {} m is more than the {} cells a city may have; use a larger --cell-m or a smaller --bbox",
            x1 - x0,
            y1 - y0,
            opts.cell_m,
            MAX_TOTAL_CELLS
        );
    }
    let to_local = |ring: &[Vec<f64>]| -> anyhow::Result<Vec<[f64; 2]>> {
        ring.iter()
            .map(|p| {
                let (x, y) = turn(proj.forward(p[0], p[1])?);
                Ok([x - x0, y - y0])
            })
            .collect()
    };
    // A turned grid covering a --bbox reaches past it at the corners, so there a building
    // belongs to the grid if it reaches into the grid: dropping those outside the lon/lat
    // box would leave airspace over buildings the data has but the city lacked.
    let turned_box = theta_deg != 0.0 && opts.bbox.is_some();
    let inside_area = |ring: &[Vec<f64>]| {
        if turned_box {
            return ring.iter().any(|p| {
                proj.forward(p[0], p[1])
                    .map(turn)
                    .is_ok_and(|(x, y)| (x0..=x1).contains(&x) && (y0..=y1).contains(&y))
            });
        }
        ring.iter()
            .any(|p| p[0] >= area[0] && p[0] <= area[2] && p[1] >= area[1] && p[1] <= area[3])
    };
    let project_polys =
        |polys: &[Vec<Vec<Vec<f64>>>]| -> anyhow::Result<Vec<Result<Rings, String>>> {
            let mut out = Vec::new();
            for rings in polys {
                let Some(outer) = rings.first() else {
                    out.push(Err("empty polygon".into()));
                    continue;
                };
                if let Err(why) = rings_usable(rings) {
                    out.push(Err(why));
                    continue;
                }
                if !inside_area(outer) {
                    out.push(Err("outside the area (--bbox)".into()));
                    continue;
                }
                let mut local = Vec::with_capacity(rings.len());
                for r in rings {
                    local.push(to_local(r)?);
                }
                let distinct = {
                    let mut v: Vec<(i64, i64)> = local[0]
                        .iter()
                        .map(|p| ((p[0] * 100.0) as i64, (p[1] * 100.0) as i64))
                        .collect();
                    v.sort_unstable();
                    v.dedup();
                    v.len()
                };
                if distinct < 3 {
                    out.push(Err(
                        "degenerate polygon (fewer than 3 distinct points)".into()
                    ));
                    continue;
                }
                let poly = polygon_with_holes(&local[0], &local[1..]);
                if crate::city::polygon_problem(&local[0], &local[1..]).is_some() {
                    out.push(Err(
                        "invalid polygon (self-intersecting, or a hole outside it)".into(),
                    ));
                    continue;
                }
                if geo::Area::unsigned_area(&poly) < 1e-6 {
                    out.push(Err("degenerate polygon (zero area)".into()));
                    continue;
                }
                // What the city format will require of it (point count, the grid): a
                // feature that would fail it is skipped here with the reason, not allowed to
                // abort the import.
                let b = Building {
                    footprint: local[0].clone(),
                    holes: local[1..].to_vec(),
                    height_m: 1.0,
                };
                if let Err((_, why)) =
                    crate::city::check_building("", &b, nx * opts.cell_m, ny * opts.cell_m)
                {
                    out.push(Err(why));
                    continue;
                }
                out.push(Ok(local));
            }
            Ok(out)
        };

    let mut city_buildings = Vec::new();
    for f in &feats {
        let Some(g) = &f.geometry else {
            skip(&mut report, "no geometry".into());
            continue;
        };
        let polys = match polygons(g) {
            Ok(p) => p,
            Err(t) => {
                skip(&mut report, t);
                continue;
            }
        };
        let empty = Map::new();
        let props = f.properties.as_ref().unwrap_or(&empty);
        let ht = match height(props, &opts.heights) {
            Ok(h) => h,
            Err(why) => {
                skip(&mut report, why);
                continue;
            }
        };
        for p in project_polys(&polys)? {
            match p {
                Ok(mut rings) => {
                    let outer = rings.remove(0);
                    let height_m = match ht {
                        Height::Given(h) => h,
                        Height::Levels(h) => {
                            report.from_levels += 1;
                            h
                        }
                        Height::Default(h) => {
                            report.defaulted += 1;
                            h
                        }
                    };
                    report.imported += 1;
                    city_buildings.push(Building {
                        footprint: outer,
                        holes: rings,
                        height_m,
                    });
                }
                Err(why) => skip(&mut report, why),
            }
        }
    }
    let mut zones = Vec::new();
    if let Some((text, file)) = no_fly {
        for (i, f) in features(text, file)?.iter().enumerate() {
            let empty = Map::new();
            let props = f.properties.as_ref().unwrap_or(&empty);
            let (floor_m, ceiling_m) = match (number(props.get("floor_m")), number(props.get("ceiling_m"))) {
                (Ok(Some(a)), Ok(Some(b))) if a >= 0.0 && b >= a => (a, b),
                _ => bail!("{file}: features[{i}]: expected numeric properties floor_m >= 0 and ceiling_m >= floor_m"),
            };
            let polys = f
                .geometry
                .as_ref()
                .map(polygons)
                .transpose()
                .map_err(|t| {
                    anyhow::anyhow!(
                        "{file}: features[{i}]: {t}: expected a Polygon or MultiPolygon"
                    )
                })?
                .with_context(|| format!("{file}: features[{i}]: no geometry"))?;
            for p in project_polys(&polys)? {
                let rings = p.map_err(|why| anyhow::anyhow!("{file}: features[{i}]: {why}"))?;
                report.no_fly += 1;
                zones.push(NoFly {
                    footprint: rings[0].clone(),
                    floor_m,
                    ceiling_m,
                });
            }
        }
    }
    let city = City {
        format: CITY_FORMAT,
        name: opts.name.clone(),
        grid: Grid {
            nx: nx as u32,
            ny: ny as u32,
            cell_m: opts.cell_m,
            rotation_deg: (theta_deg != 0.0).then_some(theta_deg),
        },
        floors: opts.floors.clone(),
        skyroads: opts.skyroads.clone(),
        buildings: city_buildings,
        no_fly: zones,
        geo: Some(Geo::from_frame(
            proj_centre.0,
            proj_centre.1,
            theta_deg,
            (x0, y0),
        )?),
    };
    // The floor and skyroad settings come from the caller (import-geojson's options, each
    // named like its city field): name the option when one of them is what fails.
    if let Err((path, msg)) = city.validate() {
        let option = path
            .strip_prefix("floors.")
            .or_else(|| path.strip_prefix("skyroads."))
            .map(|field| match field {
                "count" => "--floors".to_string(),
                f => format!("--{}", f.replace('_', "-")),
            });
        match option {
            Some(o) => bail!("{o}: {msg} (the city's {path})"),
            None if path.starts_with("grid") => {
                bail!("{path}: {msg} (set by --cell-m and the area)")
            }
            None => bail!("{buildings_file}: the imported city's {path}: {msg}"),
        }
    }
    let text = serde_json::to_vec(&city)?;
    let city = City::parse(&text, "the imported city")?;
    Ok((city, report))
}
