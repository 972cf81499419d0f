//! The city file (`city.json`, format 1; see `docs/city-format.md`): parsing and validation.
//!
//! Every error names the file, the JSON path (`buildings[3].footprint`) and, for errors found
//! while parsing, the line and column. Limits are checked before anything is allocated for
//! the grid.
//!
//! The other readers of a city: [`geojson`] (building footprints from GeoJSON, as
//! `import-geojson` writes a city file) and [`synthetic`] (a generated city like the paper's).

pub mod geojson;
pub mod georef;
pub mod synthetic;

use std::fmt;
use std::path::Path;

use geo::{LineString, Polygon};
use serde::{Deserialize, Serialize};

/// City format version this build reads.
pub const CITY_FORMAT: u32 = 1;
/// Largest grid side, cells.
pub const MAX_SIDE: u32 = 16_384;
/// Largest total number of cells over all floors: a 10 x 10 km district at 2 m cells over 8
/// floors (200 M), even turned 45 degrees to its streets (400 M). What a build needs beyond
/// that is checked against the machine's memory before the solve
/// ([`crate::cmd::check_memory`]: [`crate::cmd::BYTES_PER_FLOOR_CELL`] per cell of the floors
/// in flight and [`crate::cmd::BYTES_PER_CELL_KEPT`] per cell of every floor).
pub const MAX_TOTAL_CELLS: u64 = 400_000_000;
/// Most floors.
pub const MAX_FLOORS: u32 = 64;
/// Most vertices in one footprint.
pub const MAX_VERTICES: usize = 100_000;
/// Highest floor altitude, metres (graph.bin stores altitudes as f32; no UAS floor is near).
pub const MAX_ALTITUDE_M: f64 = 100_000.0;
/// Largest side of the domain, metres (a city, not a continent: the local projection of
/// the importer and the f32 centres of graph.bin both assume it).
pub const MAX_EXTENT_M: f64 = 1_000_000.0;

/// A horizontal axis.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Axis {
    /// East-west.
    #[serde(rename = "x")]
    X,
    /// North-south.
    #[serde(rename = "y")]
    Y,
}

/// The grid.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Grid {
    /// Cells along x.
    pub nx: u32,
    /// Cells along y.
    pub ny: u32,
    /// Cell side, metres.
    pub cell_m: f64,
    /// The city frame's x axis, degrees counter-clockwise from east (the projection's x),
    /// when the frame is turned to the streets (`import-geojson --rotate`); absent: east.
    /// The skyroads run along the frame's axes, so this is what aligns them with the streets.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rotation_deg: Option<f64>,
}

/// The floors.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Floors {
    /// Number of floors.
    pub count: u32,
    /// Altitude of floor 1, metres.
    pub first_altitude_m: f64,
    /// Vertical spacing, metres.
    pub spacing_m: f64,
    /// Nominal direction of floor 1; floors alternate.
    pub first_direction: Axis,
}

impl Floors {
    /// The paper's: 8 floors 12.5 m apart from 12.5 m, floor 1 along x (the generator's and
    /// the importer's defaults).
    pub const PAPER: Floors = Floors {
        count: 8,
        first_altitude_m: 12.5,
        spacing_m: 12.5,
        first_direction: Axis::X,
    };
}

/// Skyroad parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SkyroadParams {
    /// Stream value on the psi_min side.
    pub psi_min: f64,
    /// Stream value on the psi_max side.
    pub psi_max: f64,
    /// Minimum skyroad width, metres.
    pub min_width_m: f64,
    /// Target segment length along the flow, metres.
    pub segment_length_m: f64,
    /// Horizontal clearance added around every keep-out footprint, metres.
    pub clearance_m: f64,
    /// Lane width, metres (optional, at least `min_width_m`): a skyroad at least two lanes
    /// wide is also cut across its flow, into stream tubes about this wide, so one segment
    /// (one UAS's reservation) does not span a wide skyroad. Absent: a segment spans its
    /// skyroad's whole width, as in the paper.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lane_width_m: Option<f64>,
    /// Zone-value lattice, in minimum widths (optional; absent: [`DEFAULT_ZONE_LATTICE`]; 0:
    /// the paper's exact values). Each keep-out zone's psi_o (the value of the undisturbed
    /// flow at its centroid, Assumption 1) is rounded to the nearest multiple of the stream
    /// value of this many minimum widths of undisturbed flow, so zones side by side across the
    /// flow share levels instead of leaving slivers between nearly equal ones. A zone's value
    /// moves by at most half a lattice step: at most one minimum width (the largest allowed
    /// lattice is 2).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub zone_lattice: Option<f64>,
}

/// The zone-value lattice when a city does not give one, in minimum widths.
pub const DEFAULT_ZONE_LATTICE: f64 = 1.5;
/// The largest zone-value lattice: half of it is one minimum width, the farthest a zone's
/// value may move from the paper's centre line.
pub const MAX_ZONE_LATTICE: f64 = 2.0;

impl SkyroadParams {
    /// The paper's: psi from 0 to 1, skyroads at least 10 m wide, 25 m segments, 2.5 m of
    /// clearance, no lanes, the default lattice (the generator's and the importer's
    /// defaults).
    pub const PAPER: SkyroadParams = SkyroadParams {
        psi_min: 0.0,
        psi_max: 1.0,
        min_width_m: 10.0,
        segment_length_m: 25.0,
        clearance_m: 2.5,
        lane_width_m: None,
        zone_lattice: None,
    };

    /// The zone-value lattice in minimum widths (0: off).
    pub fn zone_lattice(&self) -> f64 {
        self.zone_lattice.unwrap_or(DEFAULT_ZONE_LATTICE)
    }
}

/// A building: keep-out on every floor at or below its height.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Building {
    /// Outline `[[x, y], ...]`, metres; closing point optional.
    pub footprint: Vec<[f64; 2]>,
    /// Courtyards: rings inside the outline that are not part of the building (optional).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub holes: Vec<Vec<[f64; 2]>>,
    /// Height, metres.
    pub height_m: f64,
}

/// A no-fly volume: keep-out on every floor with `floor_m <= altitude <= ceiling_m`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoFly {
    /// Outline, metres.
    pub footprint: Vec<[f64; 2]>,
    /// Lower bound, metres.
    pub floor_m: f64,
    /// Upper bound, metres.
    pub ceiling_m: f64,
}

/// A city, as in `city.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct City {
    /// Must be [`CITY_FORMAT`].
    pub format: u32,
    /// Optional name.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// Grid.
    pub grid: Grid,
    /// Floors.
    pub floors: Floors,
    /// Skyroad parameters.
    pub skyroads: SkyroadParams,
    /// Buildings.
    pub buildings: Vec<Building>,
    /// No-fly volumes.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub no_fly: Vec<NoFly>,
    /// Where the city is on the Earth (`import-geojson` writes it; absent for synthetic and
    /// hand-written cities).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub geo: Option<georef::Geo>,
}

/// A city that failed to load.
#[derive(Debug, Clone, PartialEq)]
pub struct CityError {
    /// The file.
    pub file: String,
    /// JSON path of the offending value (empty for the whole document).
    pub path: String,
    /// 1-based line and column, when the parser knows them.
    pub position: Option<(usize, usize)>,
    /// What is wrong and what was expected.
    pub message: String,
}

impl fmt::Display for CityError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file)?;
        if let Some((line, col)) = self.position {
            write!(f, ":{line}:{col}")?;
        }
        if !self.path.is_empty() {
            write!(f, ": {}", self.path)?;
        }
        write!(f, ": {}", self.message)
    }
}

impl std::error::Error for CityError {}

impl City {
    /// Reads and validates a city file.
    pub fn load(path: &Path) -> Result<Self, CityError> {
        let file = path.display().to_string();
        let text =
            crate::input::read(path, crate::input::limits::CITY, "city file").map_err(|e| {
                // The message names the file already; the error shows it once.
                let message = format!("{e:#}");
                CityError {
                    message: message
                        .strip_prefix(&format!("{file}: "))
                        .unwrap_or(&message)
                        .to_string(),
                    file: file.clone(),
                    path: String::new(),
                    position: None,
                }
            })?;
        Self::parse(&text, &file)
    }

    /// Parses and validates city JSON; `file` names the source in errors.
    pub fn parse(text: &[u8], file: &str) -> Result<Self, CityError> {
        let mut de = serde_json::Deserializer::from_slice(text);
        let city: City = serde_path_to_error::deserialize(&mut de).map_err(|e| {
            let inner = e.inner();
            let position = (inner.line() > 0).then(|| (inner.line(), inner.column()));
            let path = e.path().to_string();
            let mut message = inner.to_string();
            // serde_json appends " at line L column C"; the position is already shown.
            if let Some(cut) = message.rfind(" at line ") {
                message.truncate(cut);
            }
            if text.iter().all(u8::is_ascii_whitespace) {
                message = "file is empty, expected a JSON object".into();
            }
            CityError {
                file: file.to_string(),
                path: if path == "." { String::new() } else { path },
                position,
                message,
            }
        })?;
        de.end().map_err(|e| CityError {
            file: file.to_string(),
            path: String::new(),
            position: Some((e.line(), e.column())),
            message: "trailing characters after the city object".into(),
        })?;
        city.validate().map_err(|(path, message)| CityError {
            file: file.to_string(),
            path,
            position: None,
            message,
        })?;
        Ok(city)
    }

    /// Width and height of the domain, metres.
    pub fn extent_m(&self) -> (f64, f64) {
        (
            f64::from(self.grid.nx) * self.grid.cell_m,
            f64::from(self.grid.ny) * self.grid.cell_m,
        )
    }

    /// Altitude of floor index `h` (0-based).
    pub fn altitude(&self, h: u32) -> f64 {
        self.floors.first_altitude_m + f64::from(h) * self.floors.spacing_m
    }

    /// Checks every semantic rule; the error is `(json path, message)`.
    pub fn validate(&self) -> Result<(), (String, String)> {
        let err = |p: &str, m: String| Err((p.to_string(), m));
        if self.format != CITY_FORMAT {
            return err(
                "format",
                format!(
                    "unsupported city format {} (this build reads format {CITY_FORMAT})",
                    self.format
                ),
            );
        }
        if let Some((field, why)) = self.geo.as_ref().and_then(georef::Geo::problem) {
            return err(&format!("geo.{field}"), why);
        }
        if let Some(c) = self
            .name
            .as_deref()
            .and_then(|n| n.chars().find(|c| c.is_control()))
        {
            // The name is printed to terminals: an escape sequence in it would act there.
            return err(
                "name",
                format!(
                    "contains the control character {:?}; expected printable text",
                    c
                ),
            );
        }
        let g = &self.grid;
        for (name, v) in [("grid.nx", g.nx), ("grid.ny", g.ny)] {
            if !(3..=MAX_SIDE).contains(&v) {
                return err(name, format!("expected 3..={MAX_SIDE} cells, got {v}"));
            }
        }
        positive("grid.cell_m", g.cell_m)?;
        if let Some(r) = g.rotation_deg {
            if !(r.is_finite() && r.abs() <= georef::MAX_ROTATION_DEG) {
                return err(
                    "grid.rotation_deg",
                    format!(
                        "expected degrees within +-{}, got {r}",
                        georef::MAX_ROTATION_DEG
                    ),
                );
            }
        }
        let f = &self.floors;
        if !(1..=MAX_FLOORS).contains(&f.count) {
            return err(
                "floors.count",
                format!("expected 1..={MAX_FLOORS} floors, got {}", f.count),
            );
        }
        let total = u64::from(g.nx) * u64::from(g.ny) * u64::from(f.count);
        if total > MAX_TOTAL_CELLS {
            return err(
                "grid",
                format!(
                    "{} x {} cells x {} floors = {total} cells exceeds the limit of {MAX_TOTAL_CELLS}; use a coarser cell_m",
                    g.nx, g.ny, f.count
                ),
            );
        }
        non_negative("floors.first_altitude_m", f.first_altitude_m)?;
        positive("floors.spacing_m", f.spacing_m)?;
        let top = f.first_altitude_m + f64::from(f.count - 1) * f.spacing_m;
        if top > MAX_ALTITUDE_M {
            return err(
                if f.first_altitude_m > MAX_ALTITUDE_M {
                    "floors.first_altitude_m"
                } else {
                    "floors.spacing_m"
                },
                format!(
                    "the top floor would be at {top} m (first_altitude_m {} + {} x spacing_m {}), above the limit of {MAX_ALTITUDE_M} m",
                    f.first_altitude_m,
                    f.count - 1,
                    f.spacing_m
                ),
            );
        }
        let (w, h) = self.extent_m();
        if w.max(h) > MAX_EXTENT_M {
            return err(
                "grid.cell_m",
                format!(
                    "the domain would be {w} x {h} m ({} x {} cells of {} m), larger than the limit of {MAX_EXTENT_M} m a side",
                    g.nx, g.ny, g.cell_m
                ),
            );
        }
        let s = &self.skyroads;
        finite("skyroads.psi_min", s.psi_min)?;
        finite("skyroads.psi_max", s.psi_max)?;
        if s.psi_min >= s.psi_max {
            return err(
                "skyroads.psi_max",
                format!(
                    "psi_max ({}) must be greater than psi_min ({})",
                    s.psi_max, s.psi_min
                ),
            );
        }
        positive("skyroads.min_width_m", s.min_width_m)?;
        if s.min_width_m < g.cell_m {
            return err(
                "skyroads.min_width_m",
                format!(
                    "min_width_m ({}) must be at least one cell ({} m): the grid cannot tell a narrower skyroad from none",
                    s.min_width_m, g.cell_m
                ),
            );
        }
        positive("skyroads.segment_length_m", s.segment_length_m)?;
        non_negative("skyroads.clearance_m", s.clearance_m)?;
        if let Some(lane) = s.lane_width_m {
            positive("skyroads.lane_width_m", lane)?;
            if lane < s.min_width_m {
                return err(
                    "skyroads.lane_width_m",
                    format!(
                        "lane_width_m ({lane}) must be at least min_width_m ({}): every lane is a skyroad's width for one UAS",
                        s.min_width_m
                    ),
                );
            }
        }
        if let Some(m) = s.zone_lattice {
            non_negative("skyroads.zone_lattice", m)?;
            if m > MAX_ZONE_LATTICE {
                return err(
                    "skyroads.zone_lattice",
                    format!(
                        "zone_lattice ({m}) must be at most {MAX_ZONE_LATTICE} minimum widths: a zone's value may move at most one minimum width from the paper's (0 turns the lattice off)"
                    ),
                );
            }
        }
        if s.min_width_m > w.min(h) / 2.0 {
            return err(
                "skyroads.min_width_m",
                format!(
                    "min_width_m ({}) leaves no room for two skyroads in a {w} x {h} m domain (at most {})",
                    s.min_width_m,
                    w.min(h) / 2.0
                ),
            );
        }
        if s.segment_length_m < g.cell_m {
            return err(
                "skyroads.segment_length_m",
                format!(
                    "segment_length_m ({}) must be at least one cell ({} m)",
                    s.segment_length_m, g.cell_m
                ),
            );
        }
        if s.segment_length_m > w.max(h) {
            return err(
                "skyroads.segment_length_m",
                format!(
                    "segment_length_m ({}) is longer than the domain ({} m)",
                    s.segment_length_m,
                    w.max(h)
                ),
            );
        }
        for (i, b) in self.buildings.iter().enumerate() {
            check_building(&format!("buildings[{i}]"), b, w, h)?;
        }
        for (i, z) in self.no_fly.iter().enumerate() {
            let p = format!("no_fly[{i}]");
            footprint(&format!("{p}.footprint"), &z.footprint, w, h)?;
            non_negative(&format!("{p}.floor_m"), z.floor_m)?;
            finite(&format!("{p}.ceiling_m"), z.ceiling_m)?;
            if z.ceiling_m < z.floor_m {
                return err(
                    &format!("{p}.ceiling_m"),
                    format!(
                        "ceiling_m ({}) is below floor_m ({})",
                        z.ceiling_m, z.floor_m
                    ),
                );
            }
        }
        Ok(())
    }
}

/// One edge of a ring, for the sweep in [`polygon_problem`].
#[derive(Clone, Copy, Debug)]
struct Edge {
    ring: usize,
    index: usize,
    ring_len: usize,
    line: geo::Line<f64>,
}

impl geo::algorithm::sweep::Cross for Edge {
    type Scalar = f64;
    fn line(&self) -> geo::Line<f64> {
        self.line
    }
}

/// What makes the rings (an outline, then its holes) not a valid polygon, if anything: a
/// ring crossing or touching itself or another ring, or a hole outside the outline. A sweep
/// over the edges (`geo`'s Bentley-Ottmann variant), O(n log n) on footprints: `geo`'s
/// validation compares every pair of edges, 39 s for one 100 000-point footprint.
pub fn polygon_problem(outline: &[[f64; 2]], holes: &[Vec<[f64; 2]>]) -> Option<String> {
    use geo::algorithm::sweep::Intersections;
    use geo::LineIntersection;
    let rings: Vec<Vec<[f64; 2]>> = std::iter::once(outline)
        .chain(holes.iter().map(Vec::as_slice))
        .map(|r| {
            let mut v = r.to_vec();
            // Without the closing point and repeated points: they make empty edges.
            v.dedup();
            if v.len() > 1 && v.first() == v.last() {
                v.pop();
            }
            v
        })
        .collect();
    let mut edges = Vec::new();
    for (k, r) in rings.iter().enumerate() {
        if r.len() < 3 {
            return Some(format!(
                "{} has fewer than 3 distinct points",
                if k == 0 { "the outline" } else { "a hole" }
            ));
        }
        for i in 0..r.len() {
            let (a, b) = (r[i], r[(i + 1) % r.len()]);
            edges.push(Edge {
                ring: k,
                index: i,
                ring_len: r.len(),
                line: geo::Line::new((a[0], a[1]), (b[0], b[1])),
            });
        }
    }
    for (a, b, x) in Intersections::from_iter(edges) {
        let adjacent = a.ring == b.ring
            && ((a.index + 1) % a.ring_len == b.index || (b.index + 1) % b.ring_len == a.index);
        let shared_vertex = |p: geo::Coord<f64>| {
            [a.line.start, a.line.end].contains(&p) && [b.line.start, b.line.end].contains(&p)
        };
        let fine = adjacent
            && matches!(x, LineIntersection::SinglePoint { intersection, .. } if shared_vertex(intersection));
        if !fine {
            let at = match x {
                LineIntersection::SinglePoint {
                    intersection: p, ..
                } => format!("({}, {})", p.x, p.y),
                LineIntersection::Collinear { intersection: l } => {
                    format!(
                        "({}, {}) to ({}, {}), overlapping",
                        l.start.x, l.start.y, l.end.x, l.end.y
                    )
                }
            };
            let what = |k: usize| {
                if k == 0 {
                    "the outline".to_string()
                } else {
                    format!("hole {}", k - 1)
                }
            };
            return Some(if a.ring == b.ring {
                format!("{} crosses itself at {at}", what(a.ring))
            } else {
                format!("{} and {} meet at {at}", what(a.ring), what(b.ring))
            });
        }
    }
    // No ring meets another: a hole is inside the outline if one of its points is.
    use geo::Contains as _;
    let outer = polygon(&rings[0]);
    for (k, r) in rings.iter().enumerate().skip(1) {
        if !outer.contains(&geo::Point::new(r[0][0], r[0][1])) {
            return Some(format!("hole {} lies outside the outline", k - 1));
        }
    }
    None
}

/// Checks one building as [`City::validate`] does, in a `w` x `h` m domain; `p` is its path
/// for messages (`buildings[3]`). Returns the field path and what is wrong.
pub fn check_building(p: &str, b: &Building, w: f64, h: f64) -> Result<(), (String, String)> {
    footprint(&format!("{p}.footprint"), &b.footprint, w, h)?;
    for (k, hole) in b.holes.iter().enumerate() {
        footprint(&format!("{p}.holes[{k}]"), hole, w, h)?;
    }
    if !b.holes.is_empty() {
        if let Some(v) = polygon_problem(&b.footprint, &b.holes) {
            return Err((
                format!("{p}.holes"),
                format!("invalid polygon with holes: {v}"),
            ));
        }
    }
    positive(&format!("{p}.height_m"), b.height_m)
}

fn finite(path: &str, v: f64) -> Result<(), (String, String)> {
    if v.is_finite() {
        Ok(())
    } else {
        Err((path.into(), format!("expected a finite number, got {v}")))
    }
}

fn positive(path: &str, v: f64) -> Result<(), (String, String)> {
    finite(path, v)?;
    if v > 0.0 {
        Ok(())
    } else {
        Err((path.into(), format!("expected a positive number, got {v}")))
    }
}

fn non_negative(path: &str, v: f64) -> Result<(), (String, String)> {
    finite(path, v)?;
    if v >= 0.0 {
        Ok(())
    } else {
        Err((path.into(), format!("expected a number >= 0, got {v}")))
    }
}

/// The footprint as a closed geo polygon (no validation).
pub fn polygon(points: &[[f64; 2]]) -> Polygon<f64> {
    polygon_with_holes(points, &[])
}

/// A footprint with its holes as a geo polygon (no validation).
pub fn polygon_with_holes(points: &[[f64; 2]], holes: &[Vec<[f64; 2]>]) -> Polygon<f64> {
    let ring =
        |pts: &[[f64; 2]]| LineString::from(pts.iter().map(|p| (p[0], p[1])).collect::<Vec<_>>());
    Polygon::new(ring(points), holes.iter().map(|h| ring(h)).collect())
}

fn footprint(path: &str, pts: &[[f64; 2]], w: f64, h: f64) -> Result<(), (String, String)> {
    let e = |m: String| Err((path.to_string(), m));
    let mut n = pts.len();
    if n >= 2 && pts.first() == pts.last() {
        n -= 1;
    }
    if n < 3 {
        return e(format!("polygon needs at least 3 points, got {n}"));
    }
    if n > MAX_VERTICES {
        return e(format!(
            "polygon has {n} points, more than the limit of {MAX_VERTICES}"
        ));
    }
    for (k, p) in pts.iter().enumerate() {
        if !(p[0].is_finite() && p[1].is_finite()) {
            return Err((format!("{path}[{k}]"), "expected finite coordinates".into()));
        }
    }
    // All on one line: say so, rather than that the ring overlaps itself.
    let (o, d) = (
        pts[0],
        pts.iter()
            .find(|p| **p != pts[0])
            .copied()
            .unwrap_or(pts[0]),
    );
    let collinear = pts
        .iter()
        .all(|p| (d[0] - o[0]) * (p[1] - o[1]) - (d[1] - o[1]) * (p[0] - o[0]) == 0.0);
    if collinear {
        return e("polygon has no area (its points are collinear)".into());
    }
    if let Some(v) = polygon_problem(pts, &[]) {
        return e(format!("invalid polygon: {v}"));
    }
    let poly = polygon(pts);
    {
        use geo::Area as _;
        if poly.unsigned_area() <= 0.0 {
            return e("polygon has no area (its points are collinear)".into());
        }
    }
    let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    for p in pts {
        x0 = x0.min(p[0]);
        y0 = y0.min(p[1]);
        x1 = x1.max(p[0]);
        y1 = y1.max(p[1]);
    }
    if x1 <= 0.0 || y1 <= 0.0 || x0 >= w || y0 >= h {
        return e(format!(
            "footprint [{x0}, {x1}] x [{y0}, {y1}] m lies outside the grid [0, {w}] x [0, {h}] m"
        ));
    }
    Ok(())
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    pub const VALID: &str = r#"{ "format": 1, "name": "t",
      "grid": { "nx": 20, "ny": 20, "cell_m": 5.0 },
      "floors": { "count": 2, "first_altitude_m": 12.5, "spacing_m": 12.5, "first_direction": "x" },
      "skyroads": { "psi_min": 0.0, "psi_max": 1.0, "min_width_m": 10.0, "segment_length_m": 25.0, "clearance_m": 2.5 },
      "buildings": [ { "footprint": [[20, 20], [40, 20], [40, 40], [20, 40]], "height_m": 30.0 } ] }"#;

    skyroad_shared::seeded_proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(3000))]
        /// The sweep agrees with `geo`'s pairwise validation on small rings over a coarse
        /// lattice, where crossings, touches and overlaps are common.
        #[test]
        fn the_sweep_finds_what_geo_validation_finds(
            pts in proptest::collection::vec((0i32..6, 0i32..6), 3..9),
        ) {
            let ring: Vec<[f64; 2]> = pts.iter().map(|&(x, y)| [f64::from(x), f64::from(y)]).collect();
            let mut distinct = ring.clone();
            distinct.dedup();
            if distinct.len() > 1 && distinct.first() == distinct.last() {
                distinct.pop();
            }
            proptest::prop_assume!(distinct.len() >= 3);
            use geo::{Area as _, Validation as _};
            let p = polygon(&distinct);
            proptest::prop_assume!(p.unsigned_area() > 0.0);
            let geo_says = p.check_validation().is_err();
            let ours = polygon_problem(&ring, &[]);
            proptest::prop_assert_eq!(ours.is_some(), geo_says, "{:?}: {:?}", distinct, ours);
        }
    }

    #[test]
    fn holes_are_checked_by_the_sweep() {
        let square =
            |x0: f64, y0: f64, s: f64| vec![[x0, y0], [x0 + s, y0], [x0 + s, y0 + s], [x0, y0 + s]];
        let outer = square(0.0, 0.0, 10.0);
        assert_eq!(polygon_problem(&outer, &[square(2.0, 2.0, 3.0)]), None);
        assert!(polygon_problem(&outer, &[square(20.0, 2.0, 3.0)])
            .unwrap()
            .contains("outside"));
        assert!(polygon_problem(&outer, &[square(8.0, 2.0, 5.0)])
            .unwrap()
            .contains("meet"));
        assert!(polygon_problem(&outer, &[vec![]])
            .unwrap()
            .contains("fewer than 3"));
        // A long ring is checked in a sweep, not pairwise: 100 000 points in well under a
        // second (the pairwise check took 39 s).
        let n = 100_000;
        let circle: Vec<[f64; 2]> = (0..n)
            .map(|i| {
                let t = std::f64::consts::TAU * f64::from(i) / f64::from(n);
                [100.0 * t.cos(), 100.0 * t.sin()]
            })
            .collect();
        assert_eq!(polygon_problem(&circle, &[]), None);
        let mut bow = circle.clone();
        bow.swap(10, 50_000);
        assert!(polygon_problem(&bow, &[])
            .unwrap()
            .contains("crosses itself"));
    }

    #[test]
    fn valid_city_parses() {
        let c = City::parse(VALID.as_bytes(), "t.json").unwrap();
        assert_eq!(c.grid.nx, 20);
        assert_eq!(c.floors.first_direction, Axis::X);
        assert!(c.no_fly.is_empty());
    }

    #[test]
    fn parse_errors_carry_path_and_position() {
        let bad = VALID.replace("\"nx\": 20", "\"nx\": \"20\"");
        let e = City::parse(bad.as_bytes(), "t.json").unwrap_err();
        assert_eq!(e.path, "grid.nx");
        assert_eq!(e.position.map(|p| p.0), Some(2));
        assert!(e.to_string().starts_with("t.json:2:"), "{e}");
    }
}
