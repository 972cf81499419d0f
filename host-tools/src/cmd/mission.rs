//! `host-tools mission upload --mavlink ADDRESS (--plan N.plan | --log LOG --graph G --uas N)`:
//! a flight's mission to a vehicle, or an autopilot in simulation, by the MAVLink mission
//! protocol (the `mavlink` crate, common dialect): MISSION_COUNT, then one MISSION_ITEM_INT
//! for each MISSION_REQUEST_INT (or legacy MISSION_REQUEST) the vehicle sends, until its
//! MISSION_ACK. As the protocol says, the sender re-sends its last message when the vehicle
//! says nothing for the timeout, up to the retries, and answers a repeated request again
//! (the vehicle re-asks for an item it lost). The `mavlink` crate's common dialect has no
//! MAVLink 2 extension fields, so `mission_type` goes out as 0: the mission, not a fence or
//! rally points.
//!
//! The items are the `.plan`'s (QGroundControl's `SimpleItem`s, params 5 to 7 as latitude,
//! longitude and altitude, sent as degrees times 1e7), or those
//! `plan` would write for a flight of a log.
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use mavlink::dialects::common::{
    MavAutopilot, MavCmd, MavFrame, MavMessage, MavMissionResult, MavModeFlag, MavState, MavType,
    HEARTBEAT_DATA, MISSION_COUNT_DATA, MISSION_ITEM_INT_DATA,
};
use mavlink::{Connectable, MavConnection, MavHeader};
use num_traits::FromPrimitive;
use serde_json::Value;

/// `mission`'s arguments.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// `mission`'s commands.
#[derive(clap::Subcommand, Debug)]
pub enum Command {
    /// Upload a flight's mission to a vehicle over MAVLink.
    Upload(Upload),
}

/// `mission upload`'s arguments.
#[derive(clap::Args, Debug)]
pub struct Upload {
    /// The vehicle: `udpout:HOST:PORT` (send to a vehicle listening there), `udpin:HOST:PORT`
    /// (listen for one) or `serial:DEVICE@BAUD`.
    #[arg(long)]
    pub mavlink: String,
    /// A QGroundControl `.plan` (from `host-tools plan`).
    #[arg(long, conflicts_with_all = ["log", "graph", "uas", "origin"], required_unless_present = "log")]
    pub plan: Option<PathBuf>,
    /// A `simulate --log` file: the mission of one of its flights (with --graph and --uas).
    #[arg(long, requires_all = ["graph", "uas"])]
    pub log: Option<PathBuf>,
    /// The graph the simulation ran on.
    #[arg(long)]
    pub graph: Option<PathBuf>,
    /// The flight's UAS.
    #[arg(long)]
    pub uas: Option<u32>,
    /// Where the grid origin is, `LON,LAT` degrees, for a graph without a georeference.
    #[arg(long, value_parser = super::export::parse_origin, allow_hyphen_values = true)]
    pub origin: Option<(f64, f64)>,
    /// Milliseconds without an answer before the last message is sent again (the mission
    /// protocol's default).
    #[arg(long, default_value_t = 1500)]
    pub timeout_ms: u64,
    /// Times the last message is sent again before the upload fails.
    #[arg(long, default_value_t = 5)]
    pub retries: u32,
    /// Seconds to wait for the vehicle's first HEARTBEAT.
    #[arg(long, default_value_t = 10.0)]
    pub wait_s: f64,
}

/// One mission item, as MISSION_ITEM_INT carries it.
#[derive(Clone, Debug, PartialEq)]
pub struct Item {
    /// MAV_CMD.
    pub command: MavCmd,
    /// MAV_FRAME (the plan's: MAVLink made the `_INT` twins of the global frames synonyms).
    pub frame: MavFrame,
    /// Params 1 to 4 (a null param is NaN: "use the vehicle's default").
    pub params: [f32; 4],
    /// Latitude, degrees times 1e7.
    pub x: i32,
    /// Longitude, degrees times 1e7.
    pub y: i32,
    /// Altitude, metres in the frame.
    pub z: f32,
    /// Continue to the next item when done.
    pub autocontinue: bool,
}

/// The mission items of a QGroundControl plan document; `file` names it in errors.
pub fn items_of_plan(doc: &Value, file: &str) -> anyhow::Result<Vec<Item>> {
    if doc["fileType"] != "Plan" {
        bail!("{file}: fileType: expected \"Plan\" (a QGroundControl plan)");
    }
    let Some(items) = doc["mission"]["items"].as_array() else {
        bail!("{file}: mission.items: expected an array of mission items");
    };
    let mut out = Vec::with_capacity(items.len());
    for (i, it) in items.iter().enumerate() {
        let at = |field: &str| format!("{file}: mission.items[{i}].{field}");
        if it["type"] != "SimpleItem" {
            bail!(
                "{}: {}: only SimpleItem is uploaded (a survey or other complex item needs QGroundControl)",
                at("type"),
                it["type"]
            );
        }
        let command = it["command"]
            .as_u64()
            .and_then(|c| u32::try_from(c).ok())
            .and_then(MavCmd::from_u32)
            .with_context(|| format!("{}: expected a MAV_CMD number", at("command")))?;
        let frame = it["frame"]
            .as_u64()
            .and_then(|c| u8::try_from(c).ok())
            .and_then(MavFrame::from_u8)
            .with_context(|| format!("{}: expected a MAV_FRAME number", at("frame")))?;
        let params = it["params"]
            .as_array()
            .filter(|p| p.len() == 7)
            .with_context(|| format!("{}: expected 7 params", at("params")))?;
        let num = |k: usize| -> anyhow::Result<f64> {
            match &params[k] {
                Value::Null => Ok(f64::NAN),
                v => v.as_f64().with_context(|| {
                    format!("{}: expected a number or null", at(&format!("params[{k}]")))
                }),
            }
        };
        let deg = |k: usize| -> anyhow::Result<i32> {
            let v = num(k)?;
            let limit = if k == 4 { 90.0 } else { 180.0 };
            if v.is_nan() {
                return Ok(0);
            }
            if v.abs() > limit {
                bail!(
                    "{}: {v}: outside +-{limit} degrees",
                    at(&format!("params[{k}]"))
                );
            }
            Ok((v * 1e7).round() as i32)
        };
        out.push(Item {
            command,
            frame,
            params: [
                num(0)? as f32,
                num(1)? as f32,
                num(2)? as f32,
                num(3)? as f32,
            ],
            x: deg(4)?,
            y: deg(5)?,
            z: num(6)? as f32,
            autocontinue: it["autoContinue"].as_bool().unwrap_or(true),
        });
    }
    Ok(out)
}

/// What an upload did.
#[derive(Debug, Default)]
pub struct Uploaded {
    /// Items the vehicle accepted.
    pub items: usize,
    /// Messages sent again after a timeout.
    pub resent: u32,
    /// Items sent again because the vehicle asked again.
    pub rerequested: u32,
    /// Wall time, seconds.
    pub seconds: f64,
}

/// The vehicle found by its first HEARTBEAT: system and component.
#[derive(Clone, Copy, Debug)]
struct Vehicle {
    system: u8,
    component: u8,
}

/// Our own system id, a ground station's (MAVLink's convention for a GCS is 255).
const GCS_SYSTEM: u8 = 255;
/// MAV_COMP_ID_MISSIONPLANNER.
const GCS_COMPONENT: u8 = 190;

/// The last message sent, to send again after a timeout.
#[derive(Clone, Copy, Debug)]
enum Last {
    Count,
    Item(u16),
}

/// Uploads `items` over `conn` (a connection whose reads time out after a short while).
pub fn upload(
    conn: &dyn MavConnection<MavMessage>,
    items: &[Item],
    timeout: Duration,
    retries: u32,
    wait: Duration,
) -> anyhow::Result<Uploaded> {
    let start = Instant::now();
    let n = u16::try_from(items.len()).context("more than 65 535 mission items")?;
    let mut seq = 0u8;
    let mut send = |msg: &MavMessage| -> anyhow::Result<()> {
        let header = MavHeader {
            system_id: GCS_SYSTEM,
            component_id: GCS_COMPONENT,
            sequence: seq,
        };
        seq = seq.wrapping_add(1);
        conn.send(&header, msg).context("cannot send")?;
        Ok(())
    };
    let heartbeat = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_GCS,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    });
    // The vehicle: the first HEARTBEAT that is not a ground station's. Ours go out twice a
    // second meanwhile, so a vehicle listening on UDP learns where we are.
    let deadline = start + wait;
    let mut beat = Instant::now() - Duration::from_secs(1);
    let vehicle = loop {
        if Instant::now() >= deadline {
            bail!(
                "no vehicle HEARTBEAT in {:.1} s: is the vehicle (or simulator) running, and is this its address?",
                wait.as_secs_f64()
            );
        }
        if beat.elapsed() >= Duration::from_millis(500) {
            send(&heartbeat)?;
            beat = Instant::now();
        }
        if let Some((h, MavMessage::HEARTBEAT(hb))) = recv(conn)? {
            if hb.mavtype != MavType::MAV_TYPE_GCS && h.system_id != GCS_SYSTEM {
                break Vehicle {
                    system: h.system_id,
                    component: h.component_id,
                };
            }
        }
    };
    let item_msg = |i: u16| {
        let it = &items[usize::from(i)];
        MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
            param1: it.params[0],
            param2: it.params[1],
            param3: it.params[2],
            param4: it.params[3],
            x: it.x,
            y: it.y,
            z: it.z,
            seq: i,
            command: it.command,
            target_system: vehicle.system,
            target_component: vehicle.component,
            frame: it.frame,
            current: u8::from(i == 0),
            autocontinue: u8::from(it.autocontinue),
        })
    };
    let count = MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
        count: n,
        target_system: vehicle.system,
        target_component: vehicle.component,
    });
    let mut done = Uploaded {
        items: items.len(),
        ..Uploaded::default()
    };
    let mut last = Last::Count;
    let mut sent = vec![false; items.len()];
    send(&count)?;
    let mut since = Instant::now();
    let mut tries = 0;
    loop {
        if since.elapsed() >= timeout {
            if tries >= retries {
                bail!(
                    "the vehicle stopped answering: no reply to {} after {retries} retries of {} ms",
                    match last {
                        Last::Count => "MISSION_COUNT".to_string(),
                        Last::Item(i) => format!("MISSION_ITEM_INT {i}"),
                    },
                    timeout.as_millis()
                );
            }
            tries += 1;
            done.resent += 1;
            match last {
                Last::Count => send(&count)?,
                Last::Item(i) => send(&item_msg(i))?,
            }
            since = Instant::now();
        }
        let Some((h, msg)) = recv(conn)? else {
            continue;
        };
        if h.system_id != vehicle.system {
            continue;
        }
        // MAVLink deprecated MISSION_REQUEST, saying to answer it as MISSION_REQUEST_INT.
        #[allow(deprecated)]
        let asked = match &msg {
            MavMessage::MISSION_REQUEST_INT(r) => Some(r.seq),
            MavMessage::MISSION_REQUEST(r) => Some(r.seq),
            _ => None,
        };
        if let Some(i) = asked {
            if i >= n {
                bail!("the vehicle asked for item {i} of a mission of {n}");
            }
            if sent[usize::from(i)] {
                done.rerequested += 1;
            }
            sent[usize::from(i)] = true;
            send(&item_msg(i))?;
            last = Last::Item(i);
            since = Instant::now();
            tries = 0;
            continue;
        }
        if let MavMessage::MISSION_ACK(ack) = msg {
            // An ack to a MISSION_COUNT of a mission already being sent, or a stray one
            // before any item, is not the end.
            match ack.mavtype {
                MavMissionResult::MAV_MISSION_ACCEPTED if sent.iter().all(|&s| s) => {
                    done.seconds = start.elapsed().as_secs_f64();
                    return Ok(done);
                }
                MavMissionResult::MAV_MISSION_ACCEPTED => {}
                r => bail!("the vehicle refused the mission: {r:?}"),
            }
        }
    }
}

/// One message, or `None` when the read timed out (or a frame was garbled: MAVLink's CRC
/// drops it, and the protocol's timeouts recover).
fn recv(conn: &dyn MavConnection<MavMessage>) -> anyhow::Result<Option<(MavHeader, MavMessage)>> {
    use mavlink::error::MessageReadError;
    match conn.recv() {
        Ok(m) => Ok(Some(m)),
        Err(MessageReadError::Io(e))
            if matches!(
                e.kind(),
                std::io::ErrorKind::WouldBlock
                    | std::io::ErrorKind::TimedOut
                    | std::io::ErrorKind::Interrupted
            ) =>
        {
            Ok(None)
        }
        Err(MessageReadError::Io(e)) => Err(e).context("cannot read from the vehicle"),
        Err(_) => Ok(None),
    }
}

/// Opens `address` (`udpout:HOST:PORT`, `udpin:HOST:PORT` or `serial:DEVICE@BAUD`) with
/// reads that time out after `poll`.
pub fn open(address: &str, poll: Duration) -> anyhow::Result<mavlink::Connection<MavMessage>> {
    let bad = || {
        anyhow::anyhow!(
            "--mavlink {address:?}: expected udpout:HOST:PORT, udpin:HOST:PORT or serial:DEVICE@BAUD"
        )
    };
    let (kind, rest) = address.split_once(':').ok_or_else(bad)?;
    let conn = match kind {
        "udpout" | "udpin" => {
            let mode = if kind == "udpout" {
                mavlink::UdpMode::Udpout
            } else {
                mavlink::UdpMode::Udpin
            };
            mavlink::UdpConfig::new(rest.to_string(), mode)
                .read_timeout(poll)
                .connect::<MavMessage>()
        }
        "serial" => {
            let (dev, baud) = rest.rsplit_once('@').ok_or_else(bad)?;
            let baud: u32 = baud.parse().map_err(|_| bad())?;
            mavlink::SerialConfig::new(dev.to_string(), baud)
                .timeout(poll)
                .connect::<MavMessage>()
        }
        _ => return Err(bad()),
    };
    let mut conn = conn.with_context(|| format!("--mavlink {address}: cannot open"))?;
    // Many vehicles and tools (pymavlink by default) still speak MAVLink 1; we send 2.
    conn.set_allow_recv_any_version(true);
    Ok(conn)
}

impl Args {
    /// Runs the command.
    pub fn run(self) -> anyhow::Result<super::Report> {
        match self.command {
            Command::Upload(u) => u.run(),
        }
    }
}

impl Upload {
    /// Uploads; says what it took.
    pub fn run(self) -> anyhow::Result<super::Report> {
        let (items, from) = match (&self.plan, &self.log, &self.graph, self.uas) {
            (Some(p), _, _, _) => {
                let text =
                    std::fs::read(p).with_context(|| format!("{}: cannot read", p.display()))?;
                let doc: Value = serde_json::from_slice(&text)
                    .with_context(|| format!("{}: not JSON", p.display()))?;
                (
                    items_of_plan(&doc, &p.display().to_string())?,
                    p.display().to_string(),
                )
            }
            (None, Some(l), Some(g), Some(uas)) => {
                let bytes = super::inspect::load(g)?;
                let view = super::inspect::view(g, &bytes)?;
                let log = super::render::read_log_for(l, &view)?;
                let doc = super::plan::plan(&view, &log, uas, self.origin)
                    .with_context(|| format!("{}", l.display()))?;
                let name = format!("{} UAS {uas}", l.display());
                (items_of_plan(&doc, &name)?, name)
            }
            _ => bail!("give --plan N.plan, or --log LOG.json --graph GRAPH.bin --uas N"),
        };
        if self.timeout_ms == 0 || self.timeout_ms > 60_000 {
            bail!("--timeout-ms {}: expected 1 to 60 000", self.timeout_ms);
        }
        if !(self.wait_s > 0.0 && self.wait_s <= 600.0) {
            bail!("--wait-s {}: expected above 0 and at most 600", self.wait_s);
        }
        let timeout = Duration::from_millis(self.timeout_ms);
        let conn = open(&self.mavlink, Duration::from_millis(20).min(timeout))?;
        let done = upload(
            &conn,
            &items,
            timeout,
            self.retries,
            Duration::from_secs_f64(self.wait_s),
        )
        .with_context(|| format!("mission upload to {}", self.mavlink))?;
        Ok(super::Report::text(format!(
            "uploaded {} mission items of {from} to {} in {:.2} s ({} sent again after a timeout, {} asked for again)\n",
            done.items, self.mavlink, done.seconds, done.resent, done.rerequested
        )))
    }
}
