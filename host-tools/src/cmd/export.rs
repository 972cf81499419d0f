//! `host-tools export GRAPH.bin --json OUT.json`: the whole graph for other tools;
//! `--geojson OUT.geojson`: the segments and skyroads as WGS84 polygons (RFC 7946).
use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{bail, Context};

use serde::Serialize;
use skyroad_shared::GraphView;

/// `grid` of the export.
#[derive(Serialize)]
pub struct GridOut {
    /// Cells along x.
    pub nx: u32,
    /// Cells along y.
    pub ny: u32,
    /// Cell side, metres.
    pub cell_m: f32,
}

/// One floor of the export.
#[derive(Serialize)]
pub struct FloorOut {
    /// 1-based floor index.
    pub index: u16,
    /// Altitude, metres.
    pub altitude_m: f32,
    /// Nominal direction `[dx, dy]`.
    pub direction: [i8; 2],
}

/// One segment of the export.
#[derive(Serialize)]
pub struct SegmentOut {
    /// Id, `0..n`.
    pub id: u32,
    /// 1-based floor.
    pub floor: u16,
    /// Skyroad id.
    pub skyroad: u32,
    /// Direction of travel `[dx, dy]`.
    pub direction: [i8; 2],
    /// Centre `[x, y, z]`, metres.
    pub center: [f32; 3],
    /// Cells `[[ix, iy], ...]`.
    pub cells: Vec<[u32; 2]>,
}

/// The export document.
#[derive(Serialize)]
pub struct Export {
    /// Grid.
    pub grid: GridOut,
    /// Floors.
    pub floors: Vec<FloorOut>,
    /// Segments.
    pub segments: Vec<SegmentOut>,
    /// Edges `[from, to]`.
    pub edges: Vec<[u32; 2]>,
    /// Component per segment.
    pub components: Vec<u32>,
}

/// Builds the export document from a validated graph.
pub fn export(g: &GraphView<'_>) -> Export {
    let h = g.header();
    let mut segments: Vec<SegmentOut> = (0..h.segments)
        .filter_map(|id| g.segment(id).map(|s| (id, s)))
        .map(|(id, s)| SegmentOut {
            id,
            floor: s.floor + 1,
            skyroad: s.skyroad,
            direction: s.direction.vector(),
            center: s.center,
            cells: Vec::new(),
        })
        .collect();
    for f in 0..h.floors {
        for iy in 0..h.ny {
            for ix in 0..h.nx {
                if let Some(s) = g.cell_segment(f, ix, iy) {
                    segments[s as usize].cells.push([ix, iy]);
                }
            }
        }
    }
    Export {
        grid: GridOut {
            nx: h.nx,
            ny: h.ny,
            cell_m: h.cell_m,
        },
        floors: (0..h.floors)
            .filter_map(|f| g.floor(f).map(|fl| (f, fl)))
            .map(|(f, fl)| FloorOut {
                index: f + 1,
                altitude_m: fl.altitude_m,
                direction: fl.direction.vector(),
            })
            .collect(),
        edges: (0..h.segments)
            .flat_map(|a| g.successors(a).map(move |b| [a, b]))
            .collect(),
        components: (0..h.segments).filter_map(|s| g.component(s)).collect(),
        segments,
    }
}

/// `export`'s arguments.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The graph file.
    pub graph: std::path::PathBuf,
    /// Output JSON file: the whole graph.
    #[arg(long = "json")]
    pub out: Option<std::path::PathBuf>,
    /// Output GeoJSON file: every segment and every skyroad as a WGS84 polygon.
    #[arg(long)]
    pub geojson: Option<std::path::PathBuf>,
    /// Where the grid origin is, `LON,LAT` degrees (WGS84), for a graph without a
    /// georeference (a synthetic or hand-written city).
    #[arg(long, value_parser = parse_origin, allow_hyphen_values = true)]
    pub origin: Option<(f64, f64)>,
    /// The city file the graph was built from: its keep-out zones join the GeoJSON, one
    /// polygon per zone and floor (the graph itself holds only the skyroads).
    #[arg(long, requires = "geojson")]
    pub city: Option<std::path::PathBuf>,
}

/// Parses `LON,LAT` degrees (`--origin`).
pub fn parse_origin(s: &str) -> Result<(f64, f64), String> {
    let bad = || format!("{s:?}: expected LON,LAT in degrees, e.g. -74.0179,40.7031");
    let (a, b) = s.split_once(',').ok_or_else(bad)?;
    let (lon, lat): (f64, f64) = (
        a.trim().parse().map_err(|_| bad())?,
        b.trim().parse().map_err(|_| bad())?,
    );
    if !(lon.is_finite() && lat.is_finite() && lon.abs() <= 180.0 && lat.abs() <= 85.0) {
        return Err(format!(
            "{s:?}: longitude within +-180 and latitude within +-85 degrees"
        ));
    }
    Ok((lon, lat))
}

impl Args {
    /// Writes the exports asked for; prints nothing.
    pub fn run(self) -> anyhow::Result<super::Report> {
        if self.out.is_none() && self.geojson.is_none() {
            bail!("give --json OUT.json, --geojson OUT.geojson, or both");
        }
        if let (Some(json), Some(geo)) = (&self.out, &self.geojson) {
            crate::output::refuse_shared(&[("--json", json), ("--geojson", geo)])?;
        }
        if let Some(out) = &self.out {
            run(&self.graph, out)?;
        }
        if let Some(out) = &self.geojson {
            run_geojson(&self.graph, out, self.origin, self.city.as_deref())?;
        }
        let mut report = super::Report::default();
        if self.geojson.is_some() && self.city.is_none() {
            report.warnings.push(
                "the GeoJSON has no keep-out zones: the graph holds only the skyroads; give --city CITY.json for them".into(),
            );
        }
        Ok(report)
    }
}

/// The graph's city frame on the Earth and its rotation: from the graph's georeference, or,
/// for a graph without one, a frame whose origin is `origin` (`LON, LAT`), east-north.
pub fn frame_of(
    g: &GraphView<'_>,
    origin: Option<(f64, f64)>,
) -> anyhow::Result<(crate::city::georef::Frame, f64)> {
    use crate::city::georef::Geo;
    let (geo, rotation) = match (g.georef(), origin) {
        (Some(_), Some(_)) => bail!(
            "the graph carries its city's georeference; --origin is for a graph without one"
        ),
        (Some(r), None) => (
            Geo {
                projection: crate::city::georef::TRANSVERSE_MERCATOR.into(),
                centre_lon: r.centre_lon,
                centre_lat: r.centre_lat,
                origin_lon: r.origin_lon,
                origin_lat: r.origin_lat,
            },
            r.rotation_deg,
        ),
        (None, Some((lon, lat))) => (
            Geo {
                projection: crate::city::georef::TRANSVERSE_MERCATOR.into(),
                centre_lon: lon,
                centre_lat: lat,
                origin_lon: lon,
                origin_lat: lat,
            },
            0.0,
        ),
        (None, None) => bail!(
            "the graph has no georeference (its city had no `geo` block: a synthetic or hand-written city, or a graph format before 4); give --origin LON,LAT for its grid origin"
        ),
    };
    let frame = geo.frame(rotation)?;
    let h = g.header();
    let cell_m = f64::from(h.cell_m);
    let (w, ht) = (f64::from(h.nx) * cell_m, f64::from(h.ny) * cell_m);
    if let Some((lo, hi)) = frame.across_antimeridian(w, ht)? {
        let whose = match origin {
            Some((lon, lat)) => format!("--origin {lon},{lat}"),
            None => "the graph's georeference".to_string(),
        };
        bail!(
            "{whose}: the grid ({w} x {ht} m) reaches across the antimeridian (its outline spans longitudes {lo:.4} to {hi:.4}): not supported (a map would draw its rings round the globe), as import-geojson refuses such data"
        );
    }
    Ok((frame, rotation))
}

/// The graph's segments and skyroads as a GeoJSON FeatureCollection in WGS84: each
/// segment's cells outlined (holes kept), each skyroad the outline of its segments' cells,
/// with properties `kind` (`segment` or `skyroad`), `floor` (1-based), `altitude_m`,
/// `skyroad`, `segment` and `component` (segments only), `direction` (a compass bearing,
/// degrees clockwise from north), `cells` and `cell_m`. With the `city` the graph was built
/// from, each floor's keep-out zones too (`kind` `keep-out`, `floor`, `altitude_m`, `zone`,
/// `cells`, `cell_m`, `clearance_m`): the cells of the paper's R_h, buildings at least as tall as the floor
/// and no-fly volumes it crosses, grown by the clearance. Outer rings counter-clockwise,
/// holes clockwise (RFC 7946).
pub fn geojson(
    g: &GraphView<'_>,
    origin: Option<(f64, f64)>,
    city: Option<&crate::city::City>,
) -> anyhow::Result<serde_json::Value> {
    let (frame, rotation) = frame_of(g, origin)?;
    let cell_m = f64::from(g.header().cell_m);
    let h = g.header();
    // Spans per segment and per skyroad (with its floor), row by row.
    type Rows = BTreeMap<i64, Vec<(i64, i64)>>;
    let mut by_segment: BTreeMap<u32, Rows> = BTreeMap::new();
    let mut by_skyroad: BTreeMap<(u16, u32), (skyroad_shared::graph::Direction, Rows)> =
        BTreeMap::new();
    for floor in 0..h.floors {
        for iy in 0..h.ny {
            for (a, b, seg) in g.row_runs(floor, iy) {
                let Some(s) = seg else { continue };
                let span = (i64::from(a), i64::from(b));
                by_segment
                    .entry(s)
                    .or_default()
                    .entry(i64::from(iy))
                    .or_default()
                    .push(span);
                if let Some(rec) = g.segment(s) {
                    by_skyroad
                        .entry((floor, rec.skyroad))
                        .or_insert_with(|| (rec.direction, Rows::new()))
                        .1
                        .entry(i64::from(iy))
                        .or_default()
                        .push(span);
                }
            }
        }
    }
    let ring = |r: &[crate::outline::Vertex]| ring_wgs84(&frame, cell_m, r);
    let geometry = |rows: &Rows| -> anyhow::Result<serde_json::Value> {
        let polys: Vec<Vec<Vec<[f64; 2]>>> = crate::outline::outline(rows)
            .iter()
            .map(|p| {
                std::iter::once(&p.outer)
                    .chain(&p.holes)
                    .map(|r| ring(r))
                    .collect::<anyhow::Result<Vec<_>>>()
            })
            .collect::<anyhow::Result<_>>()?;
        Ok(match polys.len() {
            1 => serde_json::json!({"type": "Polygon", "coordinates": polys[0]}),
            _ => serde_json::json!({"type": "MultiPolygon", "coordinates": polys}),
        })
    };
    let bearing = |d: skyroad_shared::graph::Direction| {
        let [dx, dy] = d.vector();
        let a = f64::from(dy).atan2(f64::from(dx)).to_degrees() + rotation;
        (90.0 - a).rem_euclid(360.0)
    };
    let mut features = Vec::new();
    for (&s, rows) in &by_segment {
        let rec = g.segment(s).context("a segment of the cell map")?;
        let alt = g.floor(rec.floor).map_or(0.0, |f| f.altitude_m);
        features.push(serde_json::json!({
            "type": "Feature",
            "geometry": geometry(rows)?,
            "properties": {
                "kind": "segment", "segment": s, "floor": rec.floor + 1, "altitude_m": alt,
                "skyroad": rec.skyroad, "direction": bearing(rec.direction),
                "component": rec.component, "cells": rec.cells, "cell_m": cell_m,
            },
        }));
    }
    for (&(floor, road), (direction, rows)) in &by_skyroad {
        let dir = bearing(*direction);
        let alt = g.floor(floor).map_or(0.0, |f| f.altitude_m);
        let cells: i64 = rows.values().flatten().map(|(a, b)| b - a).sum();
        features.push(serde_json::json!({
            "type": "Feature",
            "geometry": geometry(rows)?,
            "properties": {
                "kind": "skyroad", "skyroad": road, "floor": floor + 1, "altitude_m": alt,
                "direction": dir, "cells": cells, "cell_m": cell_m,
            },
        }));
    }
    if let Some(city) = city {
        let keepout = crate::generate::keepout::KeepOut::new(city);
        let nx = h.nx as usize;
        for floor in 0..h.floors {
            let z = city.altitude(u32::from(floor));
            let ko = keepout.floor(city, z);
            let mut by_zone: BTreeMap<u32, Rows> = BTreeMap::new();
            for (iy, row) in ko.zone.chunks(nx).enumerate() {
                let mut a = 0;
                while a < row.len() {
                    let k = row[a];
                    let b = a + row[a..].iter().take_while(|&&v| v == k).count();
                    if k != 0 {
                        by_zone
                            .entry(k)
                            .or_default()
                            .entry(iy as i64)
                            .or_default()
                            .push((a as i64, b as i64));
                    }
                    a = b;
                }
            }
            for (zone, rows) in &by_zone {
                let cells = ko.zones.get(*zone as usize - 1).map_or(0, |z| z.cells);
                features.push(serde_json::json!({
                    "type": "Feature",
                    "geometry": geometry(rows)?,
                    "properties": {
                        "kind": "keep-out", "floor": floor + 1, "altitude_m": z,
                        "zone": zone, "cells": cells, "cell_m": cell_m,
                        "clearance_m": city.skyroads.clearance_m,
                    },
                }));
            }
        }
    }
    Ok(serde_json::json!({"type": "FeatureCollection", "features": features}))
}

/// A straight edge of the grid is a straight line of the projection, not of longitude and
/// latitude: edges longer than this get vertices this far apart, so that a polygon follows
/// its cells (a 1.85 km edge in Lower Manhattan bows 6 cm; at 50 m, 0.04 mm).
pub const DENSIFY_M: f64 = 50.0;

/// A closed ring of grid vertices (in cells) as `[lon, lat]` points, long edges densified
/// ([`DENSIFY_M`]); closed as the input is.
pub fn ring_wgs84(
    frame: &crate::city::georef::Frame,
    cell_m: f64,
    r: &[crate::outline::Vertex],
) -> anyhow::Result<Vec<[f64; 2]>> {
    let mut out = Vec::with_capacity(r.len());
    let mut put = |x: f64, y: f64| -> anyhow::Result<()> {
        let (lon, lat) = frame.to_wgs84(x * cell_m, y * cell_m)?;
        out.push([lon, lat]);
        Ok(())
    };
    for w in r.windows(2) {
        let ((x0, y0), (x1, y1)) = (
            (w[0].0 as f64, w[0].1 as f64),
            (w[1].0 as f64, w[1].1 as f64),
        );
        let len_m = (x1 - x0).hypot(y1 - y0) * cell_m;
        let n = (len_m / DENSIFY_M).ceil().max(1.0) as usize;
        for i in 0..n {
            let t = i as f64 / n as f64;
            put(x0 + t * (x1 - x0), y0 + t * (y1 - y0))?;
        }
    }
    if let Some(&(x, y)) = r.last() {
        put(x as f64, y as f64)?;
    }
    Ok(out)
}

/// Writes `graph`'s GeoJSON to `out` (atomically; nothing is written on an error), with the
/// keep-out zones of `city` (checked to be the graph's city) when given.
pub fn run_geojson(
    graph: &Path,
    out: &Path,
    origin: Option<(f64, f64)>,
    city: Option<&Path>,
) -> anyhow::Result<()> {
    let mut inputs = vec![("the graph file", graph)];
    inputs.extend(city.map(|c| ("the city file", c)));
    crate::output::refuse_same(out, &inputs)?;
    let bytes = super::inspect::load(graph)?;
    let g = super::inspect::view(graph, &bytes)?;
    let city = city
        .map(|c| super::inspect::city_of(c, g.header().city_hash))
        .transpose()?;
    let doc = geojson(&g, origin, city.as_ref()).with_context(|| format!("{}", graph.display()))?;
    crate::output::write(out, &serde_json::to_vec(&doc)?)
}

/// Writes the whole graph of `graph` as JSON to `out` (atomically).
pub fn run(graph: &Path, out: &Path) -> anyhow::Result<()> {
    crate::output::refuse_same(out, &[("the graph file", graph)])?;
    let bytes = super::inspect::load(graph)?;
    let g = super::inspect::view(graph, &bytes)?;
    let text = serde_json::to_vec(&export(&g))?;
    crate::output::write(out, &text)
}
