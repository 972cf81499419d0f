//! `host-tools mission upload --mavlink ADDRESS (--plan N.plan | --log LOG --graph G --uas N)`:
//! a flight's mission to a vehicle, or an autopilot in simulation, by the MAVLink mission
//! protocol (the `mavlink` crate, common dialect, with MAVLink 2's extension fields):
//! MISSION_COUNT, then one MISSION_ITEM_INT for each MISSION_REQUEST_INT (or legacy
//! MISSION_REQUEST) the vehicle sends, until its MISSION_ACK. As the protocol says, the sender
//! re-sends its last message when the vehicle says nothing for the timeout, up to the
//! retries, and answers a repeated request again (the vehicle re-asks for an item it lost).
//!
//! - [`items`]: the `.plan`'s items (QGroundControl's `SimpleItem`s, params 5 to 7 as
//!   latitude, longitude and altitude, sent as degrees times 1e7), each checked.
//! - [`exchange`]: the upload as a state machine with no I/O, every way through it bounded.
//! - [`transport`]: the address, UDP or a serial line with every read bounded, the loop.
pub mod exchange;
pub mod items;
pub mod transport;

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{bail, Context};
use serde_json::Value;

/// The `mavlink` crate these speak (common dialect, MAVLink 2 extensions), for callers that
/// build messages for an [`Exchange`]: the fuzz target, tests.
pub use mavlink;

pub use exchange::{Exchange, Failure, Limits, Poll, Uploaded};
pub use items::{items_of_plan, Item};
pub use transport::{Address, Link};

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
        let address = Address::parse(&self.mavlink)?;
        if self.timeout_ms == 0 || self.timeout_ms > 60_000 {
            bail!("--timeout-ms {}: expected 1 to 60 000", self.timeout_ms);
        }
        if self.retries > 100 {
            bail!("--retries {}: expected 0 to 100", self.retries);
        }
        if !(self.wait_s > 0.0 && self.wait_s <= 600.0) {
            bail!("--wait-s {}: expected above 0 and at most 600", self.wait_s);
        }
        let (items, from) = match (&self.plan, &self.log, &self.graph, self.uas) {
            (Some(p), _, _, _) => {
                let text = crate::input::read_to_string(p, crate::input::limits::PLAN, "plan")?;
                let doc: Value = serde_json::from_str(&text)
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
        let limits = Limits {
            timeout: Duration::from_millis(self.timeout_ms),
            retries: self.retries,
            wait: Duration::from_secs_f64(self.wait_s),
        };
        let done = upload(&address, &items, limits)
            .with_context(|| format!("mission upload to {}", self.mavlink))?;
        Ok(super::Report::text(format!(
            "uploaded {} mission items of {from} to {} in {:.2} s ({} sent again after a timeout, {} asked for again)\n",
            done.items,
            self.mavlink,
            done.took.as_secs_f64(),
            done.resent,
            done.rerequested
        )))
    }
}

/// Uploads `items` to the vehicle at `address`, within `limits`.
pub fn upload(address: &Address, items: &[Item], limits: Limits) -> anyhow::Result<Uploaded> {
    let mut exchange = Exchange::new(items, limits)?;
    let mut link = Link::open(address, limits.timeout)?;
    transport::run(&mut exchange, &mut link)
}
