//! Where a city is on the Earth (the city format's optional `geo` block): the city frame's
//! metres against WGS84 longitude and latitude, both ways.
//!
//! `import-geojson` projects with a local transverse Mercator on WGS84 centred on the area
//! (`centre_lon`, `centre_lat`), turns the projection's axes by `grid.rotation_deg`
//! counter-clockwise when asked, and puts the grid's origin (the south-west corner of cell
//! (0, 0) in the city frame) at `origin_lon`, `origin_lat`. A point `(x, y)` of the city frame
//! is the origin's turned projection plus `(x, y)`, turned back and unprojected.

use anyhow::Context;
use proj4rs::Proj;
use serde::{Deserialize, Serialize};

/// The only projection the city format knows so far.
pub const TRANSVERSE_MERCATOR: &str = "tmerc";

/// The farthest the projection's centre may lie from the grid origin, degrees of arc: the
/// transverse Mercator is a local one (`import-geojson` centres it on the area, so the
/// origin is half the city away: at most 6.4 degrees for the largest city, 1 000 km a side).
pub const MAX_CENTRE_ARC_DEG: f64 = 10.0;

/// The largest `grid.rotation_deg` magnitude, degrees: a turn, either way.
pub const MAX_ROTATION_DEG: f64 = 360.0;

/// The great-circle angle between two points, degrees (on a sphere: the bound it is
/// checked against is coarse).
fn arc_deg((lon0, lat0): (f64, f64), (lon1, lat1): (f64, f64)) -> f64 {
    let (p0, p1) = (lat0.to_radians(), lat1.to_radians());
    let (dp, dl) = (p1 - p0, (lon1 - lon0).to_radians());
    let h = (dp / 2.0).sin().powi(2) + p0.cos() * p1.cos() * (dl / 2.0).sin().powi(2);
    (2.0 * h.sqrt().min(1.0).asin()).to_degrees()
}

/// The georeference of a city.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Geo {
    /// The projection: `"tmerc"`, a transverse Mercator on WGS84, scale 1 at its centre.
    pub projection: String,
    /// Its central meridian, degrees east.
    pub centre_lon: f64,
    /// Its latitude of origin, degrees north.
    pub centre_lat: f64,
    /// The grid origin's longitude, degrees east (WGS84).
    pub origin_lon: f64,
    /// The grid origin's latitude, degrees north (WGS84).
    pub origin_lat: f64,
}

/// A local transverse Mercator around `(lon0, lat0)`, metres, both ways.
pub(crate) struct Projection {
    latlong: Proj,
    tm: Proj,
}

impl Projection {
    pub(crate) fn new(lon0: f64, lat0: f64) -> anyhow::Result<Self> {
        let tm = Proj::from_proj_string(&format!(
            "+proj=tmerc +lat_0={lat0} +lon_0={lon0} +k=1 +x_0=0 +y_0=0 +ellps=WGS84 +units=m"
        ))
        .map_err(|e| anyhow::anyhow!("projection: {e}"))?;
        let latlong = Proj::from_proj_string("+proj=longlat +ellps=WGS84")
            .map_err(|e| anyhow::anyhow!("projection: {e}"))?;
        Ok(Self { latlong, tm })
    }

    /// Degrees to metres.
    pub(crate) fn forward(&self, lon: f64, lat: f64) -> anyhow::Result<(f64, f64)> {
        let mut p = (lon.to_radians(), lat.to_radians(), 0.0);
        proj4rs::transform::transform(&self.latlong, &self.tm, &mut p)
            .map_err(|e| anyhow::anyhow!("projecting ({lon}, {lat}): {e}"))?;
        Ok((p.0, p.1))
    }

    /// Metres to degrees.
    pub(crate) fn inverse(&self, x: f64, y: f64) -> anyhow::Result<(f64, f64)> {
        let mut p = (x, y, 0.0);
        proj4rs::transform::transform(&self.tm, &self.latlong, &mut p)
            .map_err(|e| anyhow::anyhow!("unprojecting ({x}, {y}) m: {e}"))?;
        Ok((p.0.to_degrees(), p.1.to_degrees()))
    }
}

/// Turns the projection's axes `deg` counter-clockwise (into the city frame).
fn turn(deg: f64, (x, y): (f64, f64)) -> (f64, f64) {
    let (s, c) = deg.to_radians().sin_cos();
    (x * c + y * s, -x * s + y * c)
}

impl Geo {
    /// The georeference of a city whose frame is the projection about `(centre_lon,
    /// centre_lat)` turned `rotation_deg`, with its origin at `(x0, y0)` metres of the turned
    /// projection.
    pub fn from_frame(
        centre_lon: f64,
        centre_lat: f64,
        rotation_deg: f64,
        (x0, y0): (f64, f64),
    ) -> anyhow::Result<Self> {
        let p = Projection::new(centre_lon, centre_lat)?;
        let (origin_lon, origin_lat) = {
            let (x, y) = turn(-rotation_deg, (x0, y0));
            p.inverse(x, y)?
        };
        Ok(Self {
            projection: TRANSVERSE_MERCATOR.into(),
            centre_lon,
            centre_lat,
            origin_lon,
            origin_lat,
        })
    }

    /// What is wrong with it, as (field, message), if anything.
    pub fn problem(&self) -> Option<(&'static str, String)> {
        if self.projection != TRANSVERSE_MERCATOR {
            return Some((
                "projection",
                format!(
                    "unknown projection {:?}: expected {TRANSVERSE_MERCATOR:?}",
                    self.projection
                ),
            ));
        }
        for (field, v, lim) in [
            ("centre_lon", self.centre_lon, 180.0),
            ("centre_lat", self.centre_lat, 85.0),
            ("origin_lon", self.origin_lon, 180.0),
            ("origin_lat", self.origin_lat, 85.0),
        ] {
            if !(v.is_finite() && v.abs() <= lim) {
                return Some((field, format!("{v}: expected degrees within +-{lim}")));
            }
        }
        let (centre, origin) = (
            (self.centre_lon, self.centre_lat),
            (self.origin_lon, self.origin_lat),
        );
        let arc = arc_deg(centre, origin);
        if arc > MAX_CENTRE_ARC_DEG {
            // Name the coordinate that is farther off.
            let along_lon = arc_deg(centre, (self.origin_lon, self.centre_lat));
            let along_lat = (self.centre_lat - self.origin_lat).abs();
            let field = if along_lon >= along_lat {
                "centre_lon"
            } else {
                "centre_lat"
            };
            return Some((
                field,
                format!(
                    "the projection's centre ({}, {}) is {arc:.1} degrees from the grid origin ({}, {}): expected at most {MAX_CENTRE_ARC_DEG} degrees (the projection is a local one, centred on the city)",
                    self.centre_lon, self.centre_lat, self.origin_lon, self.origin_lat
                ),
            ));
        }
        None
    }

    /// The transform of a city frame turned `rotation_deg` (`grid.rotation_deg`, 0 if absent).
    pub fn frame(&self, rotation_deg: f64) -> anyhow::Result<Frame> {
        if let Some((field, why)) = self.problem() {
            anyhow::bail!("geo.{field}: {why}");
        }
        let proj = Projection::new(self.centre_lon, self.centre_lat)?;
        let origin = proj
            .forward(self.origin_lon, self.origin_lat)
            .map(|p| turn(rotation_deg, p))
            .context("the grid origin")?;
        Ok(Frame {
            proj,
            rotation_deg,
            origin,
        })
    }
}

/// A city frame on the Earth: [`Geo::frame`].
pub struct Frame {
    proj: Projection,
    rotation_deg: f64,
    origin: (f64, f64),
}

impl Frame {
    /// City metres `(x, y)` to WGS84 `(lon, lat)` degrees.
    pub fn to_wgs84(&self, x: f64, y: f64) -> anyhow::Result<(f64, f64)> {
        let p = turn(-self.rotation_deg, (self.origin.0 + x, self.origin.1 + y));
        self.proj.inverse(p.0, p.1)
    }

    /// The westmost and eastmost longitudes of the domain `[0, w] x [0, h]` metres, when its
    /// outline crosses the antimeridian (its longitudes then span more than 180 degrees, the
    /// rule `import-geojson` refuses data by); `None` when it does not.
    pub fn across_antimeridian(&self, w: f64, h: f64) -> anyhow::Result<Option<(f64, f64)>> {
        // The outline's sides are curves on the globe: sample each, not only the corners.
        const PER_SIDE: u32 = 64;
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for i in 0..=PER_SIDE {
            let t = f64::from(i) / f64::from(PER_SIDE);
            for (x, y) in [(t * w, 0.0), (t * w, h), (0.0, t * h), (w, t * h)] {
                let (lon, _) = self.to_wgs84(x, y)?;
                lo = lo.min(lon);
                hi = hi.max(lon);
            }
        }
        Ok((hi - lo > 180.0).then_some((lo, hi)))
    }

    /// WGS84 `(lon, lat)` degrees to city metres `(x, y)`.
    pub fn from_wgs84(&self, lon: f64, lat: f64) -> anyhow::Result<(f64, f64)> {
        let (x, y) = turn(self.rotation_deg, self.proj.forward(lon, lat)?);
        Ok((x - self.origin.0, y - self.origin.1))
    }
}
