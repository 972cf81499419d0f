//! `host-tools link --link L COMMAND`: one-off commands to a ground station, or a JSON-lines
//! file of them, for driving a real one by hand. Each reply is printed as one JSON line.
use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use skyroad_firmware::supervisor::Config;
use skyroad_shared::protocol::Command;

use crate::link::{self, Client};

/// `link`'s arguments.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// `sim`, `tcp:HOST:PORT`, `unix:PATH` or `serial:/dev/ttyX[@BAUD]`.
    #[arg(
        long,
        default_value = "sim",
        help = "sim, tcp:HOST:PORT, unix:PATH, serial:/dev/ttyX[@BAUD] or qemu[:ELF] (the firmware in QEMU)"
    )]
    pub link: String,
    /// The graph (required by --link sim; checked against the device otherwise).
    #[arg(long)]
    pub graph: Option<PathBuf>,
    /// A JSON-lines file of commands (serde form: "Status", {"Tick":{"k":5}}, ...).
    #[arg(long)]
    pub file: Option<PathBuf>,
    /// Sign every frame with the key in this file (64 hex digits) and accept only replies
    /// signed with it; `--link sim` runs a ground station provisioned with the same key.
    #[arg(long)]
    pub key_file: Option<PathBuf>,
    /// Journal what the ground station accepts to this file (created if absent; the same
    /// file for every invocation against one ground station; needs --graph), and restore the device from it when
    /// it restarts (docs/protocol.md, "Boots and restoring").
    #[arg(long)]
    pub journal: Option<PathBuf>,
    /// One command.
    #[command(subcommand)]
    pub command: Option<LinkCommand>,
}

impl Args {
    /// Sends the commands; one JSON line per reply.
    pub fn run(self) -> anyhow::Result<super::Report> {
        if let (Some(j), Some(f)) = (&self.journal, &self.file) {
            crate::output::refuse_same(j, &[("the command file", f)])?;
        }
        let mut cmds = match &self.file {
            Some(f) => read_commands(f)?,
            None => Vec::new(),
        };
        if let Some(c) = self.command {
            cmds.push(c.command()?);
        }
        if cmds.is_empty() {
            bail!("give a command or --file COMMANDS.jsonl");
        }
        let lines = run(
            &self.link,
            self.graph.as_deref(),
            &cmds,
            self.key_file.as_deref(),
            self.journal.as_deref(),
        )?;
        Ok(super::Report::text(
            lines.iter().map(|l| format!("{l}\n")).collect::<String>(),
        ))
    }
}

/// One command on the command line: an arm per wire command a person types.
#[derive(clap::Subcommand, Debug)]
pub enum LinkCommand {
    /// Open a session; print the device's identity and capacities.
    Hello,
    /// The firmware's, the protocol's and the graph format's versions.
    Version,
    /// Counters.
    Status,
    /// Ask for a path.
    Submit {
        /// The UAS.
        #[arg(long)]
        uas: u32,
        /// Start segment.
        #[arg(long)]
        start: u32,
        /// Goal segment.
        #[arg(long)]
        goal: u32,
        /// Submission step [default: 0].
        #[arg(long, default_value_t = 0)]
        at: u32,
        /// Speed, cm/s, for a device in physical motion [default: 0, its maximum].
        #[arg(long, default_value_t = 0)]
        speed_cm_s: u32,
        /// The UAS cannot hover (a device reserving in time plans no wait in the air).
        #[arg(long)]
        fixed_wing: bool,
    },
    /// Report segments completed.
    Progress {
        /// The UAS.
        #[arg(long)]
        uas: u32,
        /// Segments completed.
        #[arg(long)]
        completed: u16,
    },
    /// Report arrival.
    Arrived {
        /// The UAS.
        #[arg(long)]
        uas: u32,
    },
    /// Withdraw a flight or request.
    Cancel {
        /// The UAS.
        #[arg(long)]
        uas: u32,
    },
    /// Close segments (comma-separated ids).
    Close {
        /// Segment ids, e.g. 3,4,5.
        #[arg(value_delimiter = ',')]
        segments: Vec<u32>,
    },
    /// Reopen segments (comma-separated ids).
    Reopen {
        /// Segment ids.
        #[arg(value_delimiter = ',')]
        segments: Vec<u32>,
    },
    /// Advance the clock to step K.
    Tick {
        /// The step.
        k: u32,
    },
    /// One flight with its path.
    Flight {
        /// The UAS.
        #[arg(long)]
        uas: u32,
    },
    /// Report metres flown along the path (physical motion).
    ProgressM {
        /// The UAS.
        #[arg(long)]
        uas: u32,
        /// Metres along the path.
        #[arg(long)]
        metres: f32,
    },
    /// When the device expects a flight in each segment of its path.
    Schedule {
        /// The UAS.
        #[arg(long)]
        uas: u32,
    },
}

impl LinkCommand {
    /// The wire command.
    pub fn command(self) -> anyhow::Result<Command> {
        use skyroad_shared::protocol::{Area, Endpoint, MAX_AREA_IDS};
        let ids = |v: Vec<u32>| {
            heapless::Vec::<u32, MAX_AREA_IDS>::from_slice(&v)
                .map_err(|()| anyhow::anyhow!("at most {MAX_AREA_IDS} segment ids per command"))
        };
        Ok(match self {
            Self::Hello => Command::Hello,
            Self::Version => Command::Version,
            Self::Status => Command::Status,
            Self::Submit {
                uas,
                start,
                goal,
                at,
                speed_cm_s,
                fixed_wing,
            } => Command::Submit {
                uas,
                start: Endpoint::Segment(start),
                goal: Endpoint::Segment(goal),
                submitted: at,
                speed_cm_s,
                fixed_wing,
            },
            Self::Progress { uas, completed } => Command::Progress { uas, completed },
            Self::Arrived { uas } => Command::Arrived { uas },
            Self::Cancel { uas } => Command::Cancel { uas },
            Self::Close { segments } => Command::Close(Area::Segments(ids(segments)?)),
            Self::Reopen { segments } => Command::Reopen(Area::Segments(ids(segments)?)),
            Self::Tick { k } => Command::Tick { k },
            Self::Flight { uas } => Command::GetFlight { uas },
            Self::ProgressM { uas, metres } => Command::ProgressM { uas, metres },
            Self::Schedule { uas } => Command::Schedule { uas },
        })
    }
}

/// Parses a JSON-lines command file: one command per line in serde's JSON form, e.g.
/// `"Status"`, `{"Tick":{"k":5}}`, `{"Close":{"Segments":[3,4]}}`. Blank lines and lines
/// starting with `#` are skipped.
pub fn read_commands(path: &Path) -> anyhow::Result<Vec<Command>> {
    let text = crate::input::read_to_string(path, crate::input::limits::COMMANDS, "command file")?;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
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
pub fn run(
    spec: &str,
    graph: Option<&Path>,
    commands: &[Command],
    key_file: Option<&Path>,
    journal: Option<&Path>,
) -> anyhow::Result<Vec<String>> {
    let bytes = match graph {
        Some(p) => Some(super::inspect::load(p)?),
        None if spec == "sim" => bail!("--link sim needs --graph GRAPH.bin (the graph it runs)"),
        None => None,
    };
    let g = match (&bytes, graph) {
        (Some(b), Some(p)) => Some(super::inspect::view(p, b)?),
        _ => None,
    };
    if journal.is_some() && bytes.is_none() {
        bail!("--journal needs --graph GRAPH.bin (the journal folds the device's state on it)");
    }
    let mut client = match g {
        Some(g) => link::client_for(spec, g, Config::DEFAULT, None, key_file)?,
        None => {
            let c = Client::new(link::open_device(spec)?);
            match key_file {
                Some(k) => c.with_key(link::read_key(k)?, 1),
                None => c,
            }
        }
    };
    if let (Some(path), Some(b), Some(gp)) = (journal, &bytes, graph) {
        let mut inputs = vec![("the graph file", gp)];
        inputs.extend(key_file.map(|k| ("the key file", k)));
        crate::output::refuse_same(path, &inputs)?;
        client = client.with_journal(link::Journal::open(path, b)?);
    }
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
