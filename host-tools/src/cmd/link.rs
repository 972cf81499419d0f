//! `host-tools link --link L COMMAND`: one-off commands to a ground station, or a JSON-lines
//! file of them, for driving a real one by hand. Each reply is printed as one JSON line.
use std::io::BufRead;
use std::path::Path;

use anyhow::{bail, Context};
use skyroad_firmware::supervisor::Config;
use skyroad_shared::protocol::Command;

use crate::link::{self, Client};

/// Parses a JSON-lines command file: one command per line in serde's JSON form, e.g.
/// `"Status"`, `{"Tick":{"k":5}}`, `{"Close":{"Segments":[3,4]}}`. Blank lines and lines
/// starting with `#` are skipped.
pub fn read_commands(path: &Path) -> anyhow::Result<Vec<Command>> {
    let f =
        std::fs::File::open(path).with_context(|| format!("{}: cannot open", path.display()))?;
    let mut out = Vec::new();
    for (i, line) in std::io::BufReader::new(f).lines().enumerate() {
        let line = line.with_context(|| format!("{}: cannot read", path.display()))?;
        let t = line.trim();
        if t.is_empty() || t.starts_with('#') {
            continue;
        }
        let cmd = serde_json::from_str(t)
            .with_context(|| format!("{}:{}: not a command", path.display(), i + 1))?;
        out.push(cmd);
    }
    Ok(out)
}

/// Opens a session (hello first, unless the commands start with one) and sends each command;
/// returns one JSON object per reply: `{"command", "reply", "events"}`.
pub fn run(spec: &str, graph: Option<&Path>, commands: &[Command]) -> anyhow::Result<Vec<String>> {
    let bytes = match graph {
        Some(p) => Some(super::inspect::load(p)?),
        None if spec == "sim" => bail!("--link sim needs --graph GRAPH.bin (the graph it runs)"),
        None => None,
    };
    let g = match (&bytes, graph) {
        (Some(b), Some(p)) => Some(super::inspect::view(p, b)?),
        _ => None,
    };
    let t: Box<dyn link::Transport> = match g {
        Some(g) => link::open(spec, g, Config::DEFAULT, None)?,
        None => link::open_device(spec)?,
    };
    let mut client = Client::new(t);
    let mut out = Vec::new();
    let mut all = commands.to_vec();
    if !matches!(all.first(), Some(Command::Hello)) {
        all.insert(0, Command::Hello);
    }
    for cmd in all {
        let a = client
            .call(cmd.clone())
            .with_context(|| format!("{cmd:?} over --link {spec}"))?;
        if let (Command::Hello, skyroad_shared::protocol::Reply::Hello(h), Some(g)) =
            (&cmd, &a.reply, g)
        {
            if h.graph_crc != g.header().crc {
                bail!(
                    "the ground station runs graph {:#010x}, --graph is {:#010x}",
                    h.graph_crc,
                    g.header().crc
                );
            }
        }
        out.push(serde_json::to_string(&serde_json::json!({
            "command": cmd,
            "reply": a.reply,
            "events": a.events,
        }))?);
    }
    Ok(out)
}
