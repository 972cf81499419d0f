//! `host-tools intents LOG.json --graph GRAPH.bin --epoch T --ground-w84-m H -o OUT.json`:
//! every flight of a simulation log as an ASTM F3548-21 operational intent (the USS-to-USS
//! API's `OperationalIntent`: `reference` and `details`), for exchange with UTM service
//! suppliers (InterUSS, Flight Blender).
//!
//! Under the paper's whole-path lock a flight holds each segment of its path from its
//! allocation to the release of that segment, so each segment is a `Volume4D` of its own:
//! its cells' outline (one volume per part of a segment in several parts) from
//! `altitude_lower` to `altitude_upper` around its floor (half the floor spacing either way,
//! W84 metres above the ellipsoid: the floor's altitude above the ground plus
//! `--ground-w84-m`), from the allocation step to the end of the step the segment was
//! released (or the end of the log). Times are RFC 3339, `--epoch` plus steps times the
//! step (the log's `dt_ms` under physical motion, else `--dt-s`).
//!
//! The reference's `state` is the last F3548 state the flight had in the log: `Accepted`
//! from allocation, `Activated` from the step after, `Nonconforming` at a Nonconforming
//! event or at its T_check (Overdue), `Contingent` at a Contingent event, back to
//! `Activated` at a Conforming one. F3548-21 has no `Ended` state on the wire (a USS
//! removes an ended intent from the DSS), so the end of a flight is in each entry's
//! `states` (its lifecycle, with `Ended` at the arrival), beside the F3548 object.
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::{Duration, SystemTime};

use anyhow::{bail, Context};
use serde_json::{json, Value};
use sha2::Digest;
use skyroad_shared::GraphView;

use crate::simulate::{EventKind, SimLog};

/// `intents`' arguments.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// A `simulate --log` file.
    pub log: PathBuf,
    /// The graph the simulation ran on.
    #[arg(long)]
    pub graph: PathBuf,
    /// Output JSON file.
    #[arg(short, long)]
    pub out: PathBuf,
    /// The moment of the log's step 0, RFC 3339 in UTC (e.g. 2026-12-16T12:00:00Z).
    #[arg(long, value_parser = parse_epoch)]
    pub epoch: SystemTime,
    /// Seconds a step, for a log of the paper's motion (a physical-motion log has its own).
    #[arg(long)]
    pub dt_s: Option<f64>,
    /// The ground's height above the WGS84 ellipsoid, metres: floors are altitudes above
    /// the ground, F3548 altitudes are W84 (in Lower Manhattan about -28: 5 m above the
    /// geoid, which lies 33 m below the ellipsoid).
    #[arg(long, allow_hyphen_values = true)]
    pub ground_w84_m: f64,
    /// The `uss_base_url` of the references.
    #[arg(long, default_value = "https://uss.skyroad.invalid")]
    pub uss_base_url: String,
    /// Where the grid origin is, `LON,LAT` degrees (WGS84), for a graph without a
    /// georeference.
    #[arg(long, value_parser = super::export::parse_origin, allow_hyphen_values = true)]
    pub origin: Option<(f64, f64)>,
}

/// Parses `--epoch`.
fn parse_epoch(s: &str) -> Result<SystemTime, String> {
    humantime::parse_rfc3339(s)
        .map_err(|e| format!("{s:?}: {e}; expected RFC 3339 in UTC, e.g. 2026-12-16T12:00:00Z"))
}

impl Args {
    /// Writes the intents (atomically; nothing on an error); says how many.
    pub fn run(self) -> anyhow::Result<super::Report> {
        crate::output::refuse_same(
            &self.out,
            &[("the graph file", &self.graph), ("the log", &self.log)],
        )?;
        if !self.ground_w84_m.is_finite() || self.ground_w84_m.abs() > 10_000.0 {
            bail!(
                "--ground-w84-m {}: expected metres above the ellipsoid, within +-10 km",
                self.ground_w84_m
            );
        }
        let bytes = super::inspect::load(&self.graph)?;
        let g = super::inspect::view(&self.graph, &bytes)?;
        let log = super::render::read_log_for(&self.log, &g)?;
        let dt_s = match (log.dt_ms, self.dt_s) {
            (Some(ms), None) => f64::from(ms) / 1000.0,
            (Some(ms), Some(_)) => bail!(
                "{}: the log has its own step ({ms} ms, physical motion); drop --dt-s",
                self.log.display()
            ),
            (None, Some(s)) if s.is_finite() && s > 0.0 && s <= 86_400.0 => s,
            (None, Some(s)) => bail!("--dt-s {s}: expected seconds a step, above 0 and at most a day"),
            (None, None) => bail!(
                "{}: a log of the paper's motion counts steps, not seconds: give --dt-s, the seconds a step",
                self.log.display()
            ),
        };
        let when = When {
            epoch: self.epoch,
            dt_s,
        };
        let doc = intents(
            &g,
            &log,
            &when,
            self.ground_w84_m,
            &self.uss_base_url,
            self.origin,
        )
        .with_context(|| format!("{}", self.log.display()))?;
        let n = doc["intents"].as_array().map_or(0, Vec::len);
        crate::output::write(&self.out, &serde_json::to_vec_pretty(&doc)?)?;
        Ok(super::Report::text(format!(
            "{n} operational intents ({} flights refused, not intents) -> {}\n",
            doc["refused"].as_array().map_or(0, Vec::len),
            self.out.display()
        )))
    }
}

/// Steps to RFC 3339 times.
pub struct When {
    /// Step 0.
    pub epoch: SystemTime,
    /// Seconds a step.
    pub dt_s: f64,
}

impl When {
    /// Step `k` (a fraction allowed) as an F3548 `Time`.
    fn time(&self, k: f64) -> Value {
        let t = self.epoch + Duration::from_secs_f64(k.max(0.0) * self.dt_s);
        json!({"value": humantime::format_rfc3339_millis(t).to_string(), "format": "RFC3339"})
    }
}

/// A UUID (version 4's layout) drawn from `what`'s SHA-256: the same flight of the same
/// log gets the same id.
fn uuid_of(what: &str) -> String {
    let h = sha2::Sha256::digest(what.as_bytes());
    let mut b = [0u8; 16];
    b.copy_from_slice(&h[..16]);
    uuid::Builder::from_random_bytes(b)
        .into_uuid()
        .hyphenated()
        .to_string()
}

/// The release step of each segment a flight holds, from its allocation at step `from`:
/// the first Release event at or after `from` naming the segment (each segment is held by
/// one flight at a time), else `None` (held to the end of the log).
fn releases(log: &SimLog, from: u32, path: &[u16]) -> BTreeMap<u16, u32> {
    let mut out = BTreeMap::new();
    for e in log
        .events
        .iter()
        .filter(|e| e.kind == EventKind::Release && e.k >= from)
    {
        for &s in &e.segments {
            if path.contains(&s) {
                out.entry(s).or_insert(e.k);
            }
        }
    }
    out
}

/// The F3548 document of every flight of `log` over `g`: `{"intents": [{"uas", "states",
/// "operational_intent"}], "refused": [...]}`.
pub fn intents(
    g: &GraphView<'_>,
    log: &SimLog,
    when: &When,
    ground_w84_m: f64,
    uss_base_url: &str,
    origin: Option<(f64, f64)>,
) -> anyhow::Result<Value> {
    let (frame, _) = super::export::frame_of(g, origin)?;
    let cell_m = f64::from(g.header().cell_m);
    let floors: Vec<f64> = (0..g.header().floors)
        .filter_map(|f| g.floor(f))
        .map(|f| f64::from(f.altitude_m))
        .collect();
    // Half the smallest floor spacing either side of a floor (5 m for a single floor).
    let half = floors
        .windows(2)
        .map(|w| (w[1] - w[0]).abs())
        .fold(f64::INFINITY, f64::min);
    let half = if half.is_finite() { 0.5 * half } else { 5.0 };
    let end_k = f64::from(log.config.steps);
    let crc = log.graph_crc.unwrap_or(0);
    let mut intents = Vec::new();
    let mut refused = Vec::new();
    for f in &log.flights {
        let Some(t_alloc) = f.t_alloc.filter(|_| !f.path.is_empty()) else {
            refused.push(json!({
                "uas": f.uas, "status": format!("{:?}", f.status),
                "reason": f.reason,
            }));
            continue;
        };
        // Lifecycle.
        let mut states: Vec<(f64, &str)> = vec![(f64::from(t_alloc), "Accepted")];
        let first_move = f64::from(t_alloc) + 1.0;
        if end_k >= first_move {
            states.push((first_move, "Activated"));
        }
        for e in log.events.iter().filter(|e| e.uas == Some(f.uas)) {
            let s = match e.kind {
                EventKind::Nonconforming | EventKind::Overdue => "Nonconforming",
                EventKind::Contingent => "Contingent",
                EventKind::Conforming => "Activated",
                _ => continue,
            };
            let k = f64::from(e.k);
            if states.last().is_some_and(|&(_, last)| last != s) && k >= f64::from(t_alloc) {
                states.push((k.max(first_move), s));
            }
        }
        if let Some(a) = f.t_arrive {
            states.push((f64::from(a) + 1.0, "Ended"));
        }
        let state = states
            .iter()
            .rev()
            .map(|&(_, s)| s)
            .find(|&s| s != "Ended")
            .unwrap_or("Accepted");
        // Volumes, one per segment (per part of one).
        let released = releases(log, t_alloc, &f.path);
        let path: Vec<u32> = f.path.iter().map(|&s| u32::from(s)).collect();
        let mut rows: BTreeMap<u32, BTreeMap<i64, Vec<(i64, i64)>>> = BTreeMap::new();
        for (s, iy, a, b) in super::plan::runs_of(g, &path) {
            rows.entry(s)
                .or_default()
                .entry(i64::from(iy))
                .or_default()
                .push((i64::from(a), i64::from(b)));
        }
        let mut volumes = Vec::new();
        let mut seen = std::collections::BTreeSet::new();
        for &s in &f.path {
            if !seen.insert(s) {
                continue;
            }
            let rec = g
                .segment(u32::from(s))
                .with_context(|| format!("flights: UAS {}: segment {s} of the path", f.uas))?;
            let alt = floors.get(usize::from(rec.floor)).copied().unwrap_or(0.0);
            let until = released
                .get(&s)
                .map_or(end_k, |&k| (f64::from(k) + 1.0).min(end_k));
            let Some(cells) = rows.get(&u32::from(s)) else {
                bail!("flights: UAS {}: segment {s} has no cells", f.uas);
            };
            for p in crate::outline::outline(cells) {
                let ring = super::export::ring_wgs84(&frame, cell_m, &p.outer)?;
                // F3548 lists a polygon's vertices once (no closing repeat).
                let vertices: Vec<Value> = ring[..ring.len().saturating_sub(1)]
                    .iter()
                    .map(|&[lng, lat]| json!({"lng": lng, "lat": lat}))
                    .collect();
                let w84 = |m: f64| json!({"value": m, "reference": "W84", "units": "M"});
                volumes.push((
                    until,
                    json!({
                        "volume": {
                            "outline_polygon": {"vertices": vertices},
                            "altitude_lower": w84(ground_w84_m + alt - half),
                            "altitude_upper": w84(ground_w84_m + alt + half),
                        },
                        "time_start": when.time(f64::from(t_alloc)),
                        "time_end": when.time(until),
                    }),
                ));
            }
        }
        // Off-nominal: where an off-nominal flight may still be, the volumes it held when
        // it became so, to the end of the log.
        let off_since = states
            .iter()
            .rev()
            .find(|&&(_, s)| s != "Ended")
            .filter(|&&(_, s)| s == "Nonconforming" || s == "Contingent")
            .map(|&(k, _)| k);
        let off_nominal: Vec<Value> = match off_since {
            None => Vec::new(),
            Some(k) => volumes
                .iter()
                .filter(|&&(until, _)| until > k)
                .map(|(_, v)| {
                    let mut v = v.clone();
                    v["time_start"] = when.time(k);
                    v["time_end"] = when.time(end_k);
                    v
                })
                .collect(),
        };
        let t_end = f
            .t_arrive
            .map_or(end_k, |a| (f64::from(a) + 1.0).min(end_k));
        let id = uuid_of(&format!(
            "skyroad {crc:08x} uas {} t {}",
            f.uas, f.t_request
        ));
        intents.push(json!({
            "uas": f.uas,
            "states": states.iter().map(|&(k, s)| json!({"state": s, "time": when.time(k)})).collect::<Vec<_>>(),
            "operational_intent": {
                "reference": {
                    "id": id,
                    "manager": "skyroad host-tools",
                    "uss_availability": "Normal",
                    "version": 1,
                    "state": state,
                    "ovn": Value::Null,
                    "time_start": when.time(f64::from(t_alloc)),
                    "time_end": when.time(t_end.max(f64::from(t_alloc))),
                    "uss_base_url": uss_base_url,
                    "subscription_id": uuid_of(&format!("skyroad {crc:08x} subscription")),
                },
                "details": {
                    "volumes": volumes.into_iter().map(|(_, v)| v).collect::<Vec<_>>(),
                    "off_nominal_volumes": off_nominal,
                    "priority": 0,
                },
            },
        }));
    }
    Ok(json!({"intents": intents, "refused": refused}))
}
