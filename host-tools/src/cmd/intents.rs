//! `host-tools intents LOG.json --graph GRAPH.bin --epoch T --ground-w84-m H -o OUT.json`:
//! every flight of a simulation log as an ASTM F3548-21 operational intent (the USS-to-USS
//! API's `OperationalIntent`: `reference` and `details`), for exchange with UTM service
//! suppliers (InterUSS, Flight Blender).
//!
//! Under the paper's whole-path lock a flight holds each segment of its path from its
//! allocation to the release of that segment; reserving in time (a `simulate
//! --reservation time-windows` log), during its window on it, as last re-timed (the
//! reference's `version` counts the re-timings). Either way each segment is a `Volume4D` of
//! its own:
//! its cells' outline (one volume per part of a segment in several parts) from
//! `altitude_lower` to `altitude_upper` around its floor (halfway to the floor below and to
//! the one above, so that a climb between floors, over a cell the two segments share, lies in
//! their volumes,
//! W84 metres above the ellipsoid: the floor's altitude above the ground plus
//! `--ground-w84-m`), over the time it is held: whole path, from the allocation step to the
//! end of the step the segment was released (or the end of the log); in time, its window.
//! Times are RFC 3339, `--epoch` plus steps times the step (the log's `dt_ms` under
//! physical motion, else `--dt-s`).
//!
//! The reference's `state` is the last F3548 state the flight had in the log: `Accepted`
//! from allocation, `Activated` from the step after, `Nonconforming` at a Nonconforming
//! event or at its T_check (Overdue), `Contingent` at a Contingent event, back to
//! `Activated` at a Conforming one (in time: `Activated` at take-off, `Nonconforming` also
//! at a Conflict, when it is late with another flight in the way). F3548-21 has no `Ended` state on the wire (a USS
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
    /// Seconds a step, for a log of the paper's motion (a physical-motion log has its own):
    /// a whole number of milliseconds, the resolution of the times written.
    #[arg(long, value_parser = parse_dt_s, allow_hyphen_values = true)]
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
        use super::render::AnyLog;
        let mut refused = None;
        let flights = match super::render::read_any_log(&self.log)? {
            AnyLog::TimeWindows(log) => {
                super::render::check_timed_log_for(&self.log, &log, &g)?;
                if self.dt_s.is_some() {
                    bail!(
                        "{}: the log has its own step ({} ms); drop --dt-s",
                        self.log.display(),
                        log.dt_ms
                    );
                }
                refused = Some(
                    log.rejected
                        .iter()
                        .map(|(r, n)| json!({"reason": r, "requests": n}))
                        .collect::<Vec<_>>(),
                );
                in_time(&log)
            }
            AnyLog::WholePath(log) => {
                super::render::check_log_for(&self.log, &log, &g)?;
                let dt_s = match (log.dt_ms, self.dt_s) {
                (Some(ms), None) => f64::from(ms) / 1000.0,
                (Some(ms), Some(_)) => bail!(
                    "{}: the log has its own step ({ms} ms, physical motion); drop --dt-s",
                    self.log.display()
                ),
                (None, Some(s)) => s,
                (None, None) => bail!(
                    "{}: a log of the paper's motion counts steps, not seconds: give --dt-s, the seconds a step",
                    self.log.display()
                ),
            };
                whole_path(&log, dt_s)
            }
        };
        let doc = intents(
            &g,
            &flights,
            self.epoch,
            self.ground_w84_m,
            &self.uss_base_url,
            self.origin,
        )
        .with_context(|| format!("{}", self.log.display()))?;
        // A time-windows log counts refusals by reason, not by flight.
        let mut doc = doc;
        if let Some(r) = refused {
            doc["refused"] = Value::Array(r);
        }
        let n = doc["intents"].as_array().map_or(0, Vec::len);
        crate::output::write(&self.out, &serde_json::to_vec_pretty(&doc)?)?;
        Ok(super::Report::text(format!(
            "{n} operational intents ({} requests refused, not intents) -> {}\n",
            doc["refused"].as_array().map_or(0, |r| r
                .iter()
                .map(|x| x["requests"].as_u64().unwrap_or(1))
                .sum::<u64>()),
            self.out.display()
        )))
    }
}

/// The output's resolution: F3548 times are written to the millisecond.
const RESOLUTION_S: f64 = 0.001;

/// Parses `--dt-s`: a whole number of milliseconds (so every volume, at least a step long,
/// lasts at least one of the output's milliseconds), from one to a day.
fn parse_dt_s(text: &str) -> Result<f64, String> {
    let bad = || {
        format!(
            "{text}: expected seconds a step, a whole number of milliseconds (the resolution of the intents' times) from 0.001 to 86400"
        )
    };
    let s: f64 = text.trim().parse().map_err(|_| bad())?;
    let ms = s / RESOLUTION_S;
    if !(s.is_finite() && (1.0..=86_400_000.0).contains(&ms.round()))
        || (ms - ms.round()).abs() > 1e-6
    {
        return Err(bad());
    }
    Ok(s)
}

/// The latest time RFC 3339 can write: 9999-12-31T23:59:59.999Z.
fn latest_time() -> SystemTime {
    SystemTime::UNIX_EPOCH + Duration::from_millis(253_402_300_799_999)
}

/// Checks that every time of `flights`, `--epoch` plus its seconds, can be written.
fn check_epoch(epoch: SystemTime, flights: &[Flight4D]) -> anyhow::Result<()> {
    let last = flights
        .iter()
        .flat_map(|f| {
            let legs = f.legs.iter().map(|l| l.2);
            let states = f.states.iter().map(|s| s.0);
            legs.chain(states).chain([f.end_s])
        })
        .fold(0.0, f64::max);
    let room = latest_time()
        .duration_since(epoch)
        .map_or(0.0, |d| d.as_secs_f64());
    if last.is_nan() || last > room {
        bail!(
            "--epoch {}: the run lasts {last:.3} s after it, past 9999-12-31T23:59:59.999Z, the latest time RFC 3339 writes: give an earlier epoch",
            humantime::format_rfc3339(epoch)
        );
    }
    Ok(())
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

/// A flight in space and time, whatever held its segments: what becomes an intent.
#[derive(Debug)]
pub struct Flight4D {
    /// The UAS.
    pub uas: u32,
    /// Its request's step (with `uas`, the intent's id).
    pub t_request: u32,
    /// Its lifecycle: seconds after the epoch, F3548 state (or `Ended`).
    pub states: Vec<(f64, &'static str)>,
    /// Per segment held: the segment and its seconds `[from, until)`.
    pub legs: Vec<(u16, f64, f64)>,
    /// Seconds after the epoch the log ends.
    pub end_s: f64,
    /// Re-timings (the reference's version less one).
    pub retimed: u32,
    /// A flight never served: why (its status and reason).
    pub refused: Option<String>,
}

/// Pushes `s` at `t` unless it is the state already.
fn change(states: &mut Vec<(f64, &'static str)>, t: f64, s: &'static str) {
    if states.last().is_none_or(|&(_, last)| last != s) {
        let t = states.last().map_or(t, |&(u, _)| t.max(u));
        states.push((t, s));
    }
}

/// The flights of a whole-path log, `dt_s` seconds a step.
pub fn whole_path(log: &SimLog, dt_s: f64) -> Vec<Flight4D> {
    let end_k = f64::from(log.config.steps);
    // Read once for all flights: each segment's release steps (in order), each UAS's events.
    let mut released_at: BTreeMap<u16, Vec<u32>> = BTreeMap::new();
    let mut events_of: BTreeMap<u32, Vec<&crate::simulate::EventLog>> = BTreeMap::new();
    for e in &log.events {
        if e.kind == EventKind::Release {
            for &s in &e.segments {
                released_at.entry(s).or_default().push(e.k);
            }
        }
        if let Some(u) = e.uas {
            events_of.entry(u).or_default().push(e);
        }
    }
    log.flights
        .iter()
        .map(|f| {
            let Some(t_alloc) = f.t_alloc.filter(|_| !f.path.is_empty()) else {
                return Flight4D {
                    uas: f.uas,
                    t_request: f.t_request,
                    states: Vec::new(),
                    legs: Vec::new(),
                    end_s: end_k * dt_s,
                    retimed: 0,
                    refused: Some(format!(
                        "{:?}{}",
                        f.status,
                        f.reason
                            .as_ref()
                            .map_or(String::new(), |r| format!(": {r}"))
                    )),
                };
            };
            let alloc = f64::from(t_alloc);
            let mut states = vec![(alloc * dt_s, "Accepted")];
            if end_k >= alloc + 1.0 {
                change(&mut states, (alloc + 1.0) * dt_s, "Activated");
            }
            let mine = events_of.get(&f.uas).map_or(&[][..], Vec::as_slice);
            for e in mine.iter().filter(|e| e.k >= t_alloc) {
                let s = match e.kind {
                    EventKind::Nonconforming | EventKind::Overdue => "Nonconforming",
                    EventKind::Contingent => "Contingent",
                    EventKind::Conforming => "Activated",
                    _ => continue,
                };
                change(&mut states, f64::from(e.k) * dt_s, s);
            }
            if let Some(a) = f.t_arrive {
                change(&mut states, (f64::from(a) + 1.0) * dt_s, "Ended");
            }
            // Held until the first release of the segment at or after the allocation (one
            // flight holds a segment at a time), or the end of the log.
            let released = |s: u16| {
                let steps = released_at.get(&s).map_or(&[][..], Vec::as_slice);
                steps.get(steps.partition_point(|&k| k < t_alloc)).copied()
            };
            let mut seen = std::collections::BTreeSet::new();
            let legs = f
                .path
                .iter()
                .filter(|&&s| seen.insert(s))
                .map(|&s| {
                    let until = released(s).map_or(end_k, |k| (f64::from(k) + 1.0).min(end_k));
                    (s, alloc * dt_s, until * dt_s)
                })
                .collect();
            Flight4D {
                uas: f.uas,
                t_request: f.t_request,
                states,
                legs,
                end_s: end_k * dt_s,
                retimed: 0,
                refused: None,
            }
        })
        .collect()
}

/// The flights of a time-windows log: a leg per window not given back (empty).
pub fn in_time(log: &crate::policy_comparison::TimedLog) -> Vec<Flight4D> {
    use crate::policy_comparison::FlightChange;
    let tick_s = f64::from(log.tick_ms) / 1000.0;
    let step_s = f64::from(log.dt_ms) / 1000.0;
    let mut out: Vec<Flight4D> = log
        .flights
        .iter()
        .map(|f| {
            let mut states = vec![(f64::from(f.t_alloc) * step_s, "Accepted")];
            if let Some(&(a, _)) = f.windows.first() {
                change(&mut states, f64::from(a) * tick_s, "Activated");
            }
            for &(k, c) in &f.changes {
                let s = match c {
                    FlightChange::Retimed => continue,
                    FlightChange::Conflict | FlightChange::Nonconforming => "Nonconforming",
                    FlightChange::Contingent => "Contingent",
                    FlightChange::Conforming => "Activated",
                };
                change(&mut states, f64::from(k) * step_s, s);
            }
            if let Some(a) = f.arrived {
                change(&mut states, (f64::from(a) + 1.0) * step_s, "Ended");
            }
            Flight4D {
                uas: f.uas,
                t_request: f.t_request,
                states,
                legs: f
                    .path
                    .iter()
                    .zip(&f.windows)
                    .filter(|(_, w)| w.1 > w.0)
                    .map(|(&s, &(a, b))| (s, f64::from(a) * tick_s, f64::from(b) * tick_s))
                    .collect(),
                end_s: f64::from(log.steps) * step_s,
                retimed: f
                    .changes
                    .iter()
                    .filter(|c| c.1 == FlightChange::Retimed)
                    .count() as u32,
                refused: None,
            }
        })
        .collect();
    out.sort_by_key(|f| f.uas);
    out
}

/// The outer rings of segment `s`'s parts as F3548 `LatLngPoint`s (each vertex once).
fn outline_of(
    g: &GraphView<'_>,
    frame: &crate::city::georef::Frame,
    cell_m: f64,
    s: u16,
) -> anyhow::Result<Vec<Vec<Value>>> {
    let mut rows: BTreeMap<i64, Vec<(i64, i64)>> = BTreeMap::new();
    for (_, iy, a, b) in super::plan::runs_of(g, &[u32::from(s)]) {
        rows.entry(i64::from(iy))
            .or_default()
            .push((i64::from(a), i64::from(b)));
    }
    if rows.is_empty() {
        bail!("it has no cells");
    }
    crate::outline::outline(&rows)
        .iter()
        .map(|p| {
            let ring = super::export::ring_wgs84(frame, cell_m, &p.outer)?;
            Ok(ring[..ring.len().saturating_sub(1)]
                .iter()
                .map(|&[lng, lat]| json!({"lng": lng, "lat": lat}))
                .collect())
        })
        .collect()
}

/// An F3548 `Time`, `t` seconds after `epoch` (to the nearest millisecond: the steps are
/// whole milliseconds, so two times a step apart never print the same; [`check_epoch`] has
/// kept it within what RFC 3339 writes).
fn time(epoch: SystemTime, t: f64) -> Value {
    let ms = (t.max(0.0) / RESOLUTION_S).round() as u64;
    let t = epoch + Duration::from_millis(ms);
    json!({"value": humantime::format_rfc3339_millis(t).to_string(), "format": "RFC3339"})
}

/// The F3548 document of `flights` over `g`: `{"intents": [{"uas", "states",
/// "operational_intent"}], "refused": [...]}`.
pub fn intents(
    g: &GraphView<'_>,
    flights: &[Flight4D],
    epoch: SystemTime,
    ground_w84_m: f64,
    uss_base_url: &str,
    origin: Option<(f64, f64)>,
) -> anyhow::Result<Value> {
    check_epoch(epoch, flights)?;
    let (frame, _) = super::export::frame_of(g, origin)?;
    let cell_m = f64::from(g.header().cell_m);
    let floors: Vec<f64> = (0..g.header().floors)
        .filter_map(|f| g.floor(f))
        .map(|f| f64::from(f.altitude_m))
        .collect();
    // Per floor, how far its volumes reach down and up: halfway to the floor below and to the
    // one above (the bottom floor as far down as up, the top as far up as down; 5 m for a
    // single floor), so that a climb between two floors, which leaves the segment below
    // halfway up, lies in the two segments' volumes without a gap, however the floors are
    // spaced.
    let reach: Vec<(f64, f64)> = (0..floors.len())
        .map(|i| {
            let below = i
                .checked_sub(1)
                .map(|j| 0.5 * (floors[i] - floors[j]).abs());
            let above = floors.get(i + 1).map(|a| 0.5 * (a - floors[i]).abs());
            match (below, above) {
                (Some(b), Some(a)) => (b, a),
                (Some(b), None) => (b, b),
                (None, Some(a)) => (a, a),
                (None, None) => (5.0, 5.0),
            }
        })
        .collect();
    let crc = g.header().crc;
    let w84 = |m: f64| json!({"value": m, "reference": "W84", "units": "M"});
    // Each segment's outline, once: the outer rings of its parts, in WGS84.
    let mut outlines: BTreeMap<u16, Vec<Vec<Value>>> = BTreeMap::new();
    let mut intents = Vec::new();
    let mut refused = Vec::new();
    for f in flights {
        if let Some(why) = &f.refused {
            refused.push(json!({"uas": f.uas, "outcome": why}));
            continue;
        }
        let mut volumes: Vec<(f64, Value)> = Vec::new();
        for &(s, from, until) in &f.legs {
            let rec = g
                .segment(u32::from(s))
                .with_context(|| format!("flights: UAS {}: segment {s} of the path", f.uas))?;
            let parts = match outlines.entry(s) {
                std::collections::btree_map::Entry::Occupied(o) => o.into_mut(),
                std::collections::btree_map::Entry::Vacant(v) => {
                    v.insert(outline_of(g, &frame, cell_m, s).with_context(|| {
                        format!("flights: UAS {}: segment {s} of the path", f.uas)
                    })?)
                }
            };
            let alt = floors.get(usize::from(rec.floor)).copied().unwrap_or(0.0);
            let (down, up) = reach
                .get(usize::from(rec.floor))
                .copied()
                .unwrap_or((5.0, 5.0));
            for vertices in parts.iter() {
                volumes.push((
                    until,
                    json!({
                        "volume": {
                            "outline_polygon": {"vertices": vertices},
                            "altitude_lower": w84(ground_w84_m + alt - down),
                            "altitude_upper": w84(ground_w84_m + alt + up),
                        },
                        "time_start": time(epoch, from),
                        "time_end": time(epoch, until),
                    }),
                ));
            }
        }
        let state = f
            .states
            .iter()
            .rev()
            .map(|&(_, s)| s)
            .find(|&s| s != "Ended")
            .unwrap_or("Accepted");
        // Off-nominal: where an off-nominal flight may still be, the volumes it held when
        // it became so, to the end of the log.
        let off_since = f
            .states
            .iter()
            .rev()
            .find(|&&(_, s)| s != "Ended")
            .filter(|&&(_, s)| s == "Nonconforming" || s == "Contingent")
            .map(|&(t, _)| t);
        let off_nominal: Vec<Value> = match off_since {
            None => Vec::new(),
            Some(t) => volumes
                .iter()
                .filter(|&&(until, _)| until > t)
                .map(|(_, v)| {
                    let mut v = v.clone();
                    v["time_start"] = time(epoch, t);
                    v["time_end"] = time(epoch, f.end_s);
                    v
                })
                .collect(),
        };
        let start = f.legs.iter().map(|l| l.1).fold(f64::INFINITY, f64::min);
        let end = f.legs.iter().map(|l| l.2).fold(0.0, f64::max);
        let start = if start.is_finite() { start } else { 0.0 };
        let id = uuid_of(&format!(
            "skyroad {crc:08x} uas {} t {}",
            f.uas, f.t_request
        ));
        intents.push(json!({
            "uas": f.uas,
            "states": f.states.iter().map(|&(t, s)| json!({"state": s, "time": time(epoch, t)})).collect::<Vec<_>>(),
            "operational_intent": {
                "reference": {
                    "id": id,
                    "manager": "skyroad host-tools",
                    "uss_availability": "Normal",
                    "version": 1 + f.retimed,
                    "state": state,
                    "ovn": Value::Null,
                    "time_start": time(epoch, start),
                    "time_end": time(epoch, end.max(start)),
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
