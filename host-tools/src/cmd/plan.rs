//! `host-tools plan LOG.json --graph GRAPH.bin --uas N -o N.plan`: one flight of a simulation
//! log (or `--link SPEC`: of a live ground station) as a QGroundControl plan (`fileType` Plan, version 1): take-off, a waypoint inside
//! each segment of its path at the segment's floor altitude, and at each change of floor two
//! more, the end of the leg on the old floor and the top (or bottom) of the climb, at the
//! climb point (where the route metric has the UAS change floor: along the old floor's axis
//! from its segment's centre to the next centre's line, in a cell the two segments share),
//! then land; the corridor (the path segments' cells seen from above) as the geofence's
//! inclusion polygons, its holes as exclusion polygons.
use std::collections::BTreeMap;
use std::path::PathBuf;

use anyhow::{bail, Context};
use serde_json::{json, Value};
use skyroad_shared::GraphView;

/// MAV_CMD_NAV_WAYPOINT.
pub const MAV_CMD_NAV_WAYPOINT: u16 = 16;
/// MAV_CMD_NAV_LAND.
pub const MAV_CMD_NAV_LAND: u16 = 21;
/// MAV_CMD_NAV_TAKEOFF.
pub const MAV_CMD_NAV_TAKEOFF: u16 = 22;
/// MAV_FRAME_GLOBAL_RELATIVE_ALT: altitudes above the home position.
pub const MAV_FRAME_GLOBAL_RELATIVE_ALT: u8 = 3;

/// `plan`'s arguments.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// A `simulate --log` file (or give --link).
    #[arg(required_unless_present = "link", conflicts_with = "link")]
    pub log: Option<PathBuf>,
    /// A live ground station (`tcp:HOST:PORT`, `unix:PATH`, `serial:/dev/ttyX[@BAUD]`,
    /// `qemu[:ELF]`, or `sim` for one run here on the graph): the path of its flight `--uas`
    /// (GetFlight), or with `--submit` the path in its Allocated reply.
    #[arg(long)]
    pub link: Option<String>,
    /// With --link: submit `START,GOAL` (segment ids) for `--uas` first, and plan the path
    /// the ground station allocates.
    #[arg(long, requires = "link", conflicts_with = "log", value_parser = parse_pair)]
    pub submit: Option<(u32, u32)>,
    /// The graph the simulation ran on (or the ground station runs: checked by its CRC).
    #[arg(long)]
    pub graph: PathBuf,
    /// The flight's UAS.
    #[arg(long)]
    pub uas: u32,
    /// Output `.plan` file.
    #[arg(short, long)]
    pub out: PathBuf,
    /// Where the grid origin is, `LON,LAT` degrees (WGS84), for a graph without a
    /// georeference.
    #[arg(long, value_parser = super::export::parse_origin, allow_hyphen_values = true)]
    pub origin: Option<(f64, f64)>,
}

/// Parses `START,GOAL`.
fn parse_pair(s: &str) -> Result<(u32, u32), String> {
    let bad = || format!("{s:?}: expected START,GOAL segment ids, e.g. 12,830");
    let (a, b) = s.split_once(',').ok_or_else(bad)?;
    Ok((
        a.trim().parse().map_err(|_| bad())?,
        b.trim().parse().map_err(|_| bad())?,
    ))
}

impl Args {
    /// Writes the plan (atomically; nothing on an error); prints nothing.
    pub fn run(self) -> anyhow::Result<super::Report> {
        let mut inputs = vec![("the graph file", self.graph.as_path())];
        inputs.extend(self.log.as_deref().map(|l| ("the log", l)));
        crate::output::refuse_same(&self.out, &inputs)?;
        let bytes = super::inspect::load(&self.graph)?;
        let g = super::inspect::view(&self.graph, &bytes)?;
        let doc = match (&self.log, &self.link) {
            (Some(l), _) => match super::render::read_any_log(l)? {
                super::render::AnyLog::WholePath(log) => {
                    super::render::check_log_for(l, &log, &g)?;
                    plan(&g, &log, self.uas, self.origin)
                        .with_context(|| format!("{}", l.display()))?
                }
                super::render::AnyLog::TimeWindows(log) => {
                    super::render::check_timed_log_for(l, &log, &g)?;
                    plan_in_time(&g, &log, self.uas, self.origin)
                        .with_context(|| format!("{}", l.display()))?
                }
            },
            (None, Some(spec)) => {
                let (path, speed) = live_path(spec, &g, self.uas, self.submit)
                    .with_context(|| format!("--link {spec}"))?;
                plan_of_path(&g, &path, speed, self.origin)?
            }
            (None, None) => bail!("give LOG.json or --link SPEC"),
        };
        crate::output::write(&self.out, &serde_json::to_vec_pretty(&doc)?)?;
        Ok(super::Report::default())
    }
}

/// The path of UAS `uas` on the ground station at `spec` and its speed (m/s, `None` in the
/// paper's motion): of the flight it holds (GetFlight), after submitting `submit` first and
/// getting an Allocated reply.
fn live_path(
    spec: &str,
    g: &GraphView<'_>,
    uas: u32,
    submit: Option<(u32, u32)>,
) -> anyhow::Result<(Vec<u32>, Option<f64>)> {
    use skyroad_shared::protocol::{Command, Endpoint, Reply};
    let t = crate::link::open(
        spec,
        *g,
        skyroad_firmware::supervisor::Config::DEFAULT,
        None,
    )?;
    let mut client = crate::link::Client::new(t);
    let hello = match client.call(Command::Hello)?.reply {
        Reply::Hello(h) => h,
        other => bail!("hello: {other:?}"),
    };
    if hello.graph_crc != g.header().crc {
        bail!(
            "the ground station runs graph {:#010x}, --graph is {:#010x}",
            hello.graph_crc,
            g.header().crc
        );
    }
    if let Some((start, goal)) = submit {
        let now = match client.call(Command::Status)?.reply {
            Reply::Status(s) => s.k,
            other => bail!("status: {other:?}"),
        };
        let cmd = Command::Submit {
            uas,
            start: Endpoint::Segment(start),
            goal: Endpoint::Segment(goal),
            submitted: now,
            speed_cm_s: 0,
            fixed_wing: false,
        };
        match client.call(cmd)?.reply {
            Reply::Allocated { .. } => {}
            Reply::Queued => bail!(
                "UAS {uas} is queued, no path yet: once it is allocated, plan --link {spec} --uas {uas} fetches it"
            ),
            other => bail!("submit of UAS {uas}: {other:?}"),
        }
    }
    // The flight as the device holds it (after a submit, the path of its Allocated reply):
    // path and speed in one reply.
    let f = match client.call(Command::GetFlight { uas })?.reply {
        Reply::Flight(f) if !f.path.is_empty() => f,
        Reply::Flight(f) => bail!("UAS {uas} has no path yet ({:?})", f.state),
        Reply::Refused(r) => bail!("UAS {uas}: {r}"),
        other => bail!("flight of UAS {uas}: {other:?}"),
    };
    let path: Vec<u32> = f.path.iter().map(|&s| u32::from(s)).collect();
    let speed = (f.speed_cm_s > 0).then(|| f64::from(f.speed_cm_s) / 100.0);
    Ok((path, speed))
}

/// The cell-map runs of the segments of `segs`: `(segment, iy, a, b)` for cells `a..b` of
/// row `iy` on the segment's floor, from one pass over the floors they are on.
pub(crate) fn runs_of(g: &GraphView<'_>, segs: &[u32]) -> Vec<(u32, u32, u32, u32)> {
    let floors: std::collections::BTreeSet<u16> = segs
        .iter()
        .filter_map(|&s| g.segment(s))
        .map(|r| r.floor)
        .collect();
    let mut out = Vec::new();
    for f in floors {
        for iy in 0..g.header().ny {
            for (a, b, seg) in g.row_runs(f, iy) {
                if let Some(s) = seg.filter(|s| segs.contains(s)) {
                    out.push((s, iy, a, b));
                }
            }
        }
    }
    out
}

/// For each segment of `runs`, the cell of it nearest its centre: a point inside it (the
/// centre of an L-shaped segment may lie outside it).
fn inside_cells(g: &GraphView<'_>, runs: &[(u32, u32, u32, u32)]) -> BTreeMap<u32, (u32, u32)> {
    let cell_m = f64::from(g.header().cell_m);
    let mut best: BTreeMap<u32, ((u32, u32), f64)> = BTreeMap::new();
    for &(s, iy, a, b) in runs {
        let Some(rec) = g.segment(s) else { continue };
        let (cx, cy) = (f64::from(rec.center[0]), f64::from(rec.center[1]));
        let y = (f64::from(iy) + 0.5) * cell_m;
        // The nearest cell of the run: the centre's column, clamped to the run.
        let ix = ((cx / cell_m).floor() as i64).clamp(i64::from(a), i64::from(b) - 1) as u32;
        let x = (f64::from(ix) + 0.5) * cell_m;
        let d = (x - cx).hypot(y - cy);
        let e = best.entry(s).or_insert(((ix, iy), f64::MAX));
        if d < e.1 {
            *e = ((ix, iy), d);
        }
    }
    best.into_iter().map(|(s, (c, _))| (s, c)).collect()
}

/// Where the hop from segment `a` to segment `b` (on another floor) climbs: the cell the two
/// share nearest the point the route metric climbs at (from `a`'s centre along `a`'s axis to
/// `b`'s centre's line, [`skyroad_firmware::astar::legs`]), from the cell-map runs of both
/// (`runs`, as [`runs_of`] gives them). `None` when they share no cell.
pub(crate) fn climb_cell(
    g: &GraphView<'_>,
    runs: &[(u32, u32, u32, u32)],
    a: u32,
    b: u32,
) -> Option<(u32, u32)> {
    let (ra, rb) = (g.segment(a)?, g.segment(b)?);
    let cell_m = f64::from(g.header().cell_m);
    let along_x = ra.direction.is_parallel(skyroad_shared::Direction::PlusX);
    let [px, py] =
        skyroad_firmware::astar::climb_point(ra.center, along_x, rb.center).map(f64::from);
    let rows = |s: u32| -> BTreeMap<u32, Vec<(u32, u32)>> {
        let mut m: BTreeMap<u32, Vec<(u32, u32)>> = BTreeMap::new();
        for &(seg, iy, lo, hi) in runs {
            if seg == s {
                m.entry(iy).or_default().push((lo, hi));
            }
        }
        m
    };
    let (of_a, of_b) = (rows(a), rows(b));
    let mut best: Option<((u32, u32), f64)> = None;
    for (iy, spans_a) in &of_a {
        let Some(spans_b) = of_b.get(iy) else {
            continue;
        };
        let y = (f64::from(*iy) + 0.5) * cell_m;
        for &(a0, a1) in spans_a {
            for &(b0, b1) in spans_b {
                let (lo, hi) = (a0.max(b0), a1.min(b1));
                if lo >= hi {
                    continue;
                }
                let ix =
                    ((px / cell_m).floor() as i64).clamp(i64::from(lo), i64::from(hi) - 1) as u32;
                let x = (f64::from(ix) + 0.5) * cell_m;
                let d = (x - px).hypot(y - py);
                if best.is_none_or(|(_, b)| d < b) {
                    best = Some(((ix, *iy), d));
                }
            }
        }
    }
    best.map(|(c, _)| c)
}

/// The plan of UAS `uas`'s flight in `log` over `g`.
pub fn plan(
    g: &GraphView<'_>,
    log: &crate::simulate::SimLog,
    uas: u32,
    origin: Option<(f64, f64)>,
) -> anyhow::Result<Value> {
    let Some(f) = log.flights.iter().find(|f| f.uas == uas) else {
        let (lo, hi) = (
            log.flights.iter().map(|f| f.uas).min().unwrap_or(0),
            log.flights.iter().map(|f| f.uas).max().unwrap_or(0),
        );
        bail!("flights: no UAS {uas} in the log (it has UAS {lo} to {hi})");
    };
    if f.path.is_empty() {
        bail!(
            "flights: UAS {uas} never got a path ({:?}{}): nothing to fly",
            f.status,
            f.reason
                .as_ref()
                .map_or(String::new(), |r| format!(": {r}"))
        );
    }
    let path: Vec<u32> = f.path.iter().map(|&s| u32::from(s)).collect();
    plan_of_path(g, &path, f.speed_cm_s.map(|v| f64::from(v) / 100.0), origin)
}

/// The plan of UAS `uas`'s flight in the time-windows log `log` over `g` (its path; the
/// windows' timing is not part of a QGroundControl plan), at the speed such runs fly.
pub fn plan_in_time(
    g: &GraphView<'_>,
    log: &crate::policy_comparison::TimedLog,
    uas: u32,
    origin: Option<(f64, f64)>,
) -> anyhow::Result<Value> {
    let Some(f) = log.flights.iter().find(|f| f.uas == uas) else {
        bail!(
            "flights: no UAS {uas} among the log's {} allocated flights (a time-windows log keeps only those)",
            log.flights.len()
        );
    };
    let path: Vec<u32> = f.path.iter().map(|&s| u32::from(s)).collect();
    let speed = f64::from(crate::policy_comparison::SPEED_M_S);
    plan_of_path(g, &path, Some(speed), origin)
}

/// The plan of a flight along `path` at `speed` m/s (`None`: 10 m/s in the plan's cruise
/// and hover speeds).
pub fn plan_of_path(
    g: &GraphView<'_>,
    path: &[u32],
    speed: Option<f64>,
    origin: Option<(f64, f64)>,
) -> anyhow::Result<Value> {
    if path.is_empty() {
        bail!("an empty path: nothing to fly");
    }
    let (frame, _) = super::export::frame_of(g, origin)?;
    let cell_m = f64::from(g.header().cell_m);
    let runs = runs_of(g, path);
    let cells = inside_cells(g, &runs);
    let at_cell = |s: u32, (ix, iy): (u32, u32)| -> anyhow::Result<(f64, f64, f64)> {
        let rec = g
            .segment(s)
            .with_context(|| format!("segment {s} of the path"))?;
        let (lon, lat) = frame.to_wgs84(
            (f64::from(ix) + 0.5) * cell_m,
            (f64::from(iy) + 0.5) * cell_m,
        )?;
        let alt = g
            .floor(rec.floor)
            .map_or(0.0, |fl| f64::from(fl.altitude_m));
        Ok((lat, lon, alt))
    };
    let at = |s: u32| -> anyhow::Result<(f64, f64, f64)> {
        let &c = cells
            .get(&s)
            .with_context(|| format!("segment {s} has no cells"))?;
        at_cell(s, c)
    };
    let floor_of = |s: u32| g.segment(s).map(|r| r.floor);
    let item = |n: usize, command: u16, (lat, lon, alt): (f64, f64, f64)| {
        json!({
            "type": "SimpleItem", "autoContinue": true, "command": command,
            "doJumpId": n, "frame": MAV_FRAME_GLOBAL_RELATIVE_ALT,
            "params": [0, 0, 0, null, lat, lon, alt],
            "Altitude": alt, "AltitudeMode": 1, "AMSLAltAboveTerrain": null,
        })
    };
    let first = at(path[0])?;
    let last = at(*path.last().context("empty path")?)?;
    let mut items = vec![item(1, MAV_CMD_NAV_TAKEOFF, first)];
    for (i, &s) in path.iter().enumerate() {
        items.push(item(items.len() + 1, MAV_CMD_NAV_WAYPOINT, at(s)?));
        let Some(&next) = path.get(i + 1) else { break };
        if floor_of(next) != floor_of(s) {
            // The climb: the end of the leg on this floor, then the top of the climb, both
            // over a cell the two segments share.
            let c = climb_cell(g, &runs, s, next).with_context(|| {
                format!("segments {s} and {next} of the path change floor but share no cell")
            })?;
            items.push(item(items.len() + 1, MAV_CMD_NAV_WAYPOINT, at_cell(s, c)?));
            items.push(item(
                items.len() + 1,
                MAV_CMD_NAV_WAYPOINT,
                at_cell(next, c)?,
            ));
        }
    }
    items.push(item(
        items.len() + 1,
        MAV_CMD_NAV_LAND,
        (last.0, last.1, 0.0),
    ));
    // The corridor from above: every path segment's cells, all floors together.
    let mut rows: BTreeMap<i64, Vec<(i64, i64)>> = BTreeMap::new();
    for &(_, iy, a, b) in &runs {
        rows.entry(i64::from(iy))
            .or_default()
            .push((i64::from(a), i64::from(b)));
    }
    let latlon = |r: &[crate::outline::Vertex]| -> anyhow::Result<Vec<[f64; 2]>> {
        // QGroundControl lists a polygon's vertices once (no closing repeat).
        let ring = super::export::ring_wgs84(&frame, cell_m, r)?;
        Ok(ring[..ring.len().saturating_sub(1)]
            .iter()
            .map(|&[lon, lat]| [lat, lon])
            .collect())
    };
    let mut fences = Vec::new();
    for p in crate::outline::outline(&rows) {
        fences.push(json!({"inclusion": true, "polygon": latlon(&p.outer)?, "version": 1}));
        for h in &p.holes {
            fences.push(json!({"inclusion": false, "polygon": latlon(h)?, "version": 1}));
        }
    }
    let speed = speed.unwrap_or(10.0);
    Ok(json!({
        "fileType": "Plan",
        "version": 1,
        "groundStation": "skyroad host-tools",
        "mission": {
            "version": 2,
            "firmwareType": 12,
            "vehicleType": 2,
            "cruiseSpeed": speed,
            "hoverSpeed": speed,
            "globalPlanAltitudeMode": 1,
            "plannedHomePosition": [first.0, first.1, 0],
            "items": items,
        },
        "geoFence": {"version": 2, "circles": [], "polygons": fences},
        "rallyPoints": {"version": 2, "points": []},
    }))
}
