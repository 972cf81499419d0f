//! The host's journal of what a ground station accepted, and the device state folded from it.
//!
//! A ground station keeps its reservations in RAM: a restart (watchdog, power, a flash
//! update) loses them. The host writes down every command the device accepted that changes
//! its state, with the reply and the events that came with it (and, for each flight
//! allocated by it, the device's own account of it: [`Command::GetFlight`], which says the
//! slot it is in). The record is on disk (written and `fsync`ed) before the command's caller
//! hears of it, so whatever a caller acted on survives a crash of either side.
//!
//! [`Journal::state`] folds the records into the device's state ([`DeviceState`]): the clock,
//! the closures, the flights as they stand, the waiting queue. After a restart the client
//! ([`super::Client::with_journal`]) puts that state back with [`Command::Restore`] before it
//! sends anything else; a command whose reply was lost in the restart is not in the journal,
//! so it is sent again and decided again on the same state.
//!
//! # Format
//!
//! A header, `SKYJOURN` and the format version (u16 little endian, [`FORMAT`]), then records
//! appended one after the other: a record's length (u32 LE), the CRC-32 (ISO-HDLC, the
//! graph's and the frames' CRC) of its bytes (u32 LE), the CRC-32 of those eight bytes (u32
//! LE), and the bytes, a postcard-encoded [`Record`] (the wire protocol's types inside).
//!
//! The length has a check of its own: a damaged length is told from a record cut short. Only
//! the end of the file may be cut off, and only what a crash during an append leaves there: a
//! record header or body that stops at the end of the file, a last record whose bytes do not
//! match their CRC, or zeros (space the file system gave and the write never filled). Anything
//! else, anywhere, is an error naming its byte offset, and the file is left as it is.
//!
//! Format 2 (before the length's check) is read, strictly: a record that would run past the
//! end is an error, since there a torn write and a damaged length look the same. Once read
//! whole, the file is rewritten in this format (a new file renamed over it).
//!
//! # One process a journal
//!
//! A journal is the record of one host driving one ground station: two processes appending
//! to it would each fold a state the other's records contradict. [`Journal::open`] takes an
//! exclusive advisory lock (`flock`) on `FILE.lock` beside it, which holds the owner's
//! process id, and a second opener is refused naming it ([`JournalError::InUse`]). The lock
//! goes with the process, however it ends; the lock file stays (removing it would let two
//! processes lock two different files of the same name).
//!
//! # Reservations in time
//!
//! A device that reserves in time holds windows, and they change without a command naming
//! them: a late flight is re-timed ([`WireEvent::Retimed`]), windows that have ended leave
//! the pool at a release step, a landed flight's windows go at the next steps. The journal
//! does not model those rules: with each record it keeps the device's own account
//! ([`Command::Schedule`]) of every flight whose windows the command may have changed (the
//! flights it allocated, those it re-timed, and at a step every landed flight, at a release
//! step every flight), so the windows restored are the device's exactly.

use std::collections::BTreeMap;
use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use skyroad_shared::graph::CRC32;
use skyroad_shared::protocol::{
    Area, Command, FlightInfo, FlightState, Reply, Restore, RestoredFlight, RestoredRequest,
    ScheduleInfo, WireConformance, WireEvent, WireWindow, MAX_AREA_IDS, RESTORE_CHUNK,
};
use skyroad_shared::GraphView;

/// The file's first bytes.
pub const MAGIC: &[u8; 8] = b"SKYJOURN";
/// The format version after the magic.
pub const FORMAT: u16 = 3;
/// The format before the length's check, still read ([`Journal::open`] upgrades it).
pub const FORMAT_2: u16 = 2;
const HEADER: usize = 10;
/// A record's header: length, the body's CRC, the CRC of those two.
pub const RECORD_HEADER: usize = 12;
/// The largest record body, bytes: far above any record the host writes (a command, its
/// reply and events, a few flights' paths and windows), so a length above it is damage.
pub const MAX_RECORD: usize = 1 << 24;

/// One entry of the journal.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
// A record is written once and read once: boxing the large one buys nothing.
#[allow(clippy::large_enum_variant)]
pub enum Record {
    /// A session opened on a device: its boot and its graph.
    Session {
        /// The device's boot identifier.
        boot: u32,
        /// Its graph's CRC.
        graph_crc: u32,
        /// It reserves in time (its hello says `WireReservation::TimeWindows`).
        time_windows: bool,
    },
    /// A command the device accepted (its reply not a refusal), the events that came with
    /// it, and for each flight it allocated (the reply, or an `Allocated` event) the
    /// device's [`FlightInfo`].
    Accepted {
        /// The command.
        cmd: Command,
        /// Its reply.
        reply: Reply,
        /// The events that came with it, oldest first.
        events: Vec<WireEvent>,
        /// The flights it allocated, as the device tells them.
        flights: Vec<FlightInfo>,
        /// Reserving in time: the windows of each flight the command may have changed, as
        /// the device tells them after it (a flight no longer there is left out).
        schedules: Vec<ScheduleInfo>,
    },
    /// The device of this boot got the state of the records before this one back.
    Restored {
        /// Its boot identifier.
        boot: u32,
    },
}

/// What went wrong with a journal.
#[derive(Debug, thiserror::Error)]
pub enum JournalError {
    /// Reading or writing the file.
    #[error("{path}: {error}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What failed (not the error's `source`: the message says it already, and a chain
        /// printed whole would say it twice).
        error: std::io::Error,
    },
    /// Not a journal, or a record that does not read.
    #[error("{path}: byte {offset}: {what}")]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// Where.
        offset: u64,
        /// What was expected.
        what: String,
    },
    /// Another process has the journal open.
    #[error("{path}: journal in use by {holder} (one process a journal: wait for it to finish, or stop it)")]
    InUse {
        /// The file.
        path: PathBuf,
        /// Who: `pid N`, or `another process` when it has not written its id yet.
        holder: String,
    },
    /// A journal that already holds a run, given to a command that starts one.
    #[error("{path}: {what}")]
    InUseByRun {
        /// The file.
        path: PathBuf,
        /// What it holds.
        what: String,
    },
    /// A record that does not fit the state before it (another device's journal, or a
    /// command the fold does not know).
    #[error("{path}: record {index}: {what}")]
    Inconsistent {
        /// The file.
        path: PathBuf,
        /// The record, from 0.
        index: usize,
        /// What does not fit.
        what: String,
    },
}

/// The device's state as the journal tells it.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DeviceState {
    /// The boot of the last session, and the graph's CRC.
    pub session: Option<(u32, u32)>,
    /// The step.
    pub k: u32,
    /// Closures covering each segment (those above 0).
    pub closures: BTreeMap<u32, u32>,
    /// Flights by UAS, as the device would tell them (`GetFlight`).
    pub flights: BTreeMap<u32, FlightInfo>,
    /// Waiting requests in the order the device retries them.
    pub waiting: Vec<RestoredRequest>,
    /// The device reserves in time.
    pub time_windows: bool,
    /// Reserving in time: each flight's windows, as [`ScheduleInfo::windows`] last told them.
    pub windows: BTreeMap<u32, Vec<WireWindow>>,
}

impl DeviceState {
    /// Whether there is nothing to restore.
    pub fn is_empty(&self) -> bool {
        self.k == 0
            && self.closures.is_empty()
            && self.flights.is_empty()
            && self.waiting.is_empty()
    }

    /// The commands that put this state back on a fresh device, in order: the clock, the
    /// closures (a segment closed twice is in two closes), the flights by slot (reserving
    /// in time, each with its windows), the waiting requests in their order, the end.
    pub fn restore_commands(&self) -> Vec<Command> {
        let mut out = vec![Command::Restore(Restore::Begin { k: self.k })];
        let most = self.closures.values().copied().max().unwrap_or(0);
        for times in 1..=most {
            let ids: Vec<u32> = self
                .closures
                .iter()
                .filter(|&(_, &n)| n >= times)
                .map(|(&s, _)| s)
                .collect();
            for chunk in ids.chunks(MAX_AREA_IDS) {
                let ids = chunk.iter().copied().collect();
                out.push(Command::Close(Area::Segments(ids)));
            }
        }
        let mut flights: Vec<&FlightInfo> = self.flights.values().collect();
        flights.sort_by_key(|f| f.slot);
        for f in flights {
            let mut parts = f.path.chunks(RESTORE_CHUNK);
            let first = parts.next().unwrap_or(&[]);
            out.push(Command::Restore(Restore::Flight(restored_of(f, first))));
            out.extend(parts.map(|p| {
                Command::Restore(Restore::Path {
                    uas: f.uas,
                    segments: p.iter().copied().collect(),
                })
            }));
            if self.time_windows {
                let windows = self.windows.get(&f.uas).map_or(&[][..], |w| &w[..]);
                out.extend(windows.chunks(RESTORE_CHUNK).map(|w| {
                    Command::Restore(Restore::Windows {
                        uas: f.uas,
                        windows: w.iter().copied().collect(),
                    })
                }));
            }
        }
        out.extend(
            self.waiting
                .iter()
                .map(|r| Command::Restore(Restore::Waiting(*r))),
        );
        out.push(Command::Restore(Restore::End));
        out
    }

    /// Applies one record; `Err` says what does not fit.
    fn apply(&mut self, g: &GraphView<'_>, r: &Record) -> Result<(), String> {
        match r {
            Record::Session {
                boot,
                graph_crc,
                time_windows,
            } => {
                if *graph_crc != g.header().crc {
                    return Err(format!(
                        "a session on graph {graph_crc:#010x}, this graph is {:#010x}",
                        g.header().crc
                    ));
                }
                if !self.is_empty() && *time_windows != self.time_windows {
                    return Err("a session reserving otherwise than the state before it".into());
                }
                self.session = Some((*boot, *graph_crc));
                self.time_windows = *time_windows;
                Ok(())
            }
            Record::Restored { .. } => Ok(()),
            Record::Accepted {
                cmd,
                reply,
                events,
                flights,
                schedules,
            } => {
                let info = |uas: u32| {
                    flights
                        .iter()
                        .find(|f| f.uas == uas)
                        .cloned()
                        .ok_or_else(|| format!("UAS {uas} allocated, and no account of its flight"))
                };
                self.command(g, cmd, reply, &info)?;
                // Reserving in time flights keep no released count: their windows go.
                let release_step =
                    !self.time_windows && matches!(reply, Reply::Stepped { released: true, .. });
                if release_step {
                    // Rule 2: every flight's travelled segments leave W-bar.
                    for f in self.flights.values_mut() {
                        f.released = f.completed;
                    }
                }
                for e in events {
                    self.event(e, &info)?;
                }
                if release_step {
                    let k = self.k;
                    self.flights.retain(|_, f| {
                        !(f.state == FlightState::Done
                            && usize::from(f.released) == f.path.len()
                            && k >= f.t_check)
                    });
                }
                for sch in schedules {
                    let f = self.flight(sch.uas)?;
                    if sch.windows.len() != f.path.len() {
                        return Err(format!(
                            "UAS {}: {} windows for a path of {}",
                            sch.uas,
                            sch.windows.len(),
                            f.path.len()
                        ));
                    }
                    self.windows.insert(sch.uas, sch.windows.to_vec());
                }
                let flights = &self.flights;
                self.windows.retain(|uas, _| flights.contains_key(uas));
                Ok(())
            }
        }
    }

    fn flight(&mut self, uas: u32) -> Result<&mut FlightInfo, String> {
        self.flights
            .get_mut(&uas)
            .ok_or_else(|| format!("UAS {uas} has no flight"))
    }

    fn command(
        &mut self,
        g: &GraphView<'_>,
        cmd: &Command,
        reply: &Reply,
        info: &dyn Fn(u32) -> Result<FlightInfo, String>,
    ) -> Result<(), String> {
        match (cmd, reply) {
            (Command::Submit { uas, .. }, Reply::Allocated { .. }) => {
                self.flights.insert(*uas, info(*uas)?);
            }
            (
                Command::Submit {
                    uas,
                    start,
                    goal,
                    submitted,
                    speed_cm_s,
                    fixed_wing,
                },
                Reply::Queued,
            ) => {
                let (Some(start), Some(goal)) = (start.segment(g), goal.segment(g)) else {
                    return Err(format!("UAS {uas} queued with an endpoint off the graph"));
                };
                let r = RestoredRequest {
                    uas: *uas,
                    start,
                    goal,
                    submitted: *submitted,
                    speed_cm_s: *speed_cm_s,
                    fixed_wing: *fixed_wing,
                };
                // The device's order: submission step, then arrival.
                let at = self
                    .waiting
                    .iter()
                    .position(|w| w.submitted > r.submitted)
                    .unwrap_or(self.waiting.len());
                self.waiting.insert(at, r);
            }
            (Command::Submit { .. }, _) => {}
            (Command::Progress { uas, completed }, Reply::Ack) => {
                self.flight(*uas)?.completed = *completed;
            }
            (Command::ProgressAt { uas, segment }, Reply::Ack) => {
                let f = self.flight(*uas)?;
                let from = usize::from(f.completed);
                let i = f
                    .path
                    .get(from..)
                    .and_then(|p| p.iter().position(|&s| u32::from(s) == *segment))
                    .ok_or_else(|| format!("UAS {uas}: segment {segment} not ahead on its path"))?;
                f.completed = (from + i) as u16;
            }
            (Command::ProgressM { uas, metres }, Reply::Ack) => {
                let f = self.flight(*uas)?;
                f.completed = skyroad_firmware::motion::completed_at(g, &f.path, *metres);
                f.reported_m = *metres;
            }
            (Command::Arrived { uas }, Reply::Ack) => {
                let f = self.flight(*uas)?;
                f.completed = f.path.len() as u16;
                f.state = FlightState::Done;
            }
            (Command::Cancel { uas }, Reply::Ack) => {
                self.waiting.retain(|w| w.uas != *uas);
                self.flights.remove(uas);
            }
            (Command::Close(area), Reply::Area { .. }) => {
                for s in area_segments(g, area) {
                    *self.closures.entry(s).or_insert(0) += 1;
                }
            }
            (Command::Reopen(area), Reply::Area { .. }) => {
                for s in area_segments(g, area) {
                    if let Some(n) = self.closures.get_mut(&s) {
                        *n -= 1;
                        if *n == 0 {
                            self.closures.remove(&s);
                        }
                    }
                }
            }
            (Command::Tick { k }, Reply::Stepped { .. }) => self.k = *k,
            (c, r) => {
                return Err(format!(
                    "{} answered {:?}: not a state change",
                    c.name(),
                    r.kind()
                ))
            }
        }
        Ok(())
    }

    fn event(
        &mut self,
        e: &WireEvent,
        info: &dyn Fn(u32) -> Result<FlightInfo, String>,
    ) -> Result<(), String> {
        match *e {
            WireEvent::Allocated { uas, .. } => {
                self.waiting.retain(|w| w.uas != uas);
                self.flights.insert(uas, info(uas)?);
            }
            WireEvent::Rejected { uas, .. } => self.waiting.retain(|w| w.uas != uas),
            WireEvent::Released { uas, from, count } => {
                let completed = self.flight(uas)?.completed;
                if self.time_windows {
                    // Reserving in time a flight's release is its last window's: it is gone.
                    self.flights.remove(&uas);
                } else if from + count > completed {
                    return Err(format!("UAS {uas}: released past its progress"));
                }
            }
            WireEvent::Overdue { uas, .. } => self.flight(uas)?.overdue = true,
            WireEvent::PathBlocked { .. } => {}
            WireEvent::Nonconforming { uas, .. } => {
                self.flight(uas)?.conformance = WireConformance::Nonconforming
            }
            WireEvent::Contingent { uas, .. } => {
                self.flight(uas)?.conformance = WireConformance::Contingent
            }
            WireEvent::Conforming { uas } => {
                self.flight(uas)?.conformance = WireConformance::Conforming
            }
            // The windows come with the record ([`Record::Accepted::schedules`]).
            WireEvent::Retimed { uas, .. } => self.flight(uas)?.conflict = false,
            WireEvent::Conflict { uas, .. } => self.flight(uas)?.conflict = true,
        }
        Ok(())
    }
}

/// The segments an area covers, as the device counts them (an id listed twice once).
fn area_segments(g: &GraphView<'_>, a: &Area) -> Vec<u32> {
    match a {
        Area::Segments(ids) => {
            let mut v: Vec<u32> = ids.iter().copied().collect();
            v.sort_unstable();
            v.dedup();
            v
        }
        Area::Box { min, max } => (0..g.segment_count())
            .filter(skyroad_firmware::supervisor::in_box(g, *min, *max))
            .collect(),
    }
}

/// What restores the flight a [`FlightInfo`] tells of, with `first`, the first part of its
/// path (the rest follows in [`Restore::Path`] steps).
pub fn restored_of(f: &FlightInfo, first: &[u16]) -> RestoredFlight {
    RestoredFlight {
        slot: f.slot,
        request: RestoredRequest {
            uas: f.uas,
            start: f.start,
            goal: f.goal,
            submitted: f.submitted,
            speed_cm_s: f.speed_cm_s,
            fixed_wing: f.fixed_wing,
        },
        t_alloc: f.t_alloc,
        t_max: f.t_max,
        t_check: f.t_check,
        completed: f.completed,
        released: f.released,
        len: f.path.len() as u16,
        path: first.iter().copied().collect(),
        reported_m: f.reported_m,
        done: f.state == FlightState::Done,
        overdue: f.overdue,
        conformance: f.conformance,
        conflict: f.conflict,
    }
}

/// The records a journal's bytes hold, each with its byte offset, and where the whole
/// records end (`end` short of the length: a torn tail to cut off).
#[derive(Debug)]
pub struct Contents {
    /// The file's format ([`FORMAT`] or [`FORMAT_2`]).
    pub format: u16,
    /// The records, oldest first, each with the offset of its header.
    pub records: Vec<(usize, Record)>,
    /// Where the last whole record ends.
    pub end: usize,
}

/// Reads a journal's bytes (the whole file): its records, or the offset of what is wrong and
/// what was expected there. Never panics, whatever the bytes ([`Journal::open`] folds the
/// records; the journal fuzz target feeds this arbitrary files).
pub fn parse(bytes: &[u8]) -> Result<Contents, (usize, String)> {
    let (Some(magic), Some(&[f0, f1])) = (bytes.get(..8), bytes.get(8..HEADER)) else {
        return Err((0, "not a skyroad journal (expected SKYJOURN)".into()));
    };
    if magic != MAGIC {
        return Err((0, "not a skyroad journal (expected SKYJOURN)".into()));
    }
    let format = u16::from_le_bytes([f0, f1]);
    let header = match format {
        FORMAT => RECORD_HEADER,
        FORMAT_2 => 8,
        _ => {
            return Err((
                8,
                format!("format {format}, this host reads {FORMAT_2} and {FORMAT}"),
            ))
        }
    };
    let word = |b: &[u8], i: usize| -> u32 {
        let mut w = [0u8; 4];
        if let Some(src) = b.get(i..i + 4) {
            w.copy_from_slice(src);
        }
        u32::from_le_bytes(w)
    };
    let (mut at, mut records) = (HEADER, Vec::new());
    while at < bytes.len() {
        let rest = bytes.get(at..).unwrap_or(&[]);
        let index = records.len();
        // What a crash during the last append may leave: the tail is cut off.
        let torn_tail = |why: &str| -> Result<(), (usize, String)> {
            if format == FORMAT {
                Ok(())
            } else {
                Err((
                    at,
                    format!(
                        "record {index} {why}: in format {FORMAT_2} a write cut short and a damaged length look the same; if the host stopped while writing, cut the file to {at} bytes (truncate -s {at})"
                    ),
                ))
            }
        };
        if rest.iter().all(|&b| b == 0) {
            torn_tail("is zeros to the end of the file")?;
            break;
        }
        if rest.len() < header {
            torn_tail("has its header cut short")?;
            break;
        }
        let len = word(rest, 0) as usize;
        let crc = word(rest, 4);
        if format == FORMAT && CRC32.checksum(rest.get(..8).unwrap_or(&[])) != word(rest, 8) {
            return Err((
                at,
                format!("record {index}: its header (length and CRC) does not match its check"),
            ));
        }
        if len > MAX_RECORD {
            return Err((
                at,
                format!(
                    "record {index}: a length of {len} bytes, more than a record's {MAX_RECORD}"
                ),
            ));
        }
        let Some(body) = rest.get(header..header + len) else {
            torn_tail("runs past the end of the file")?;
            break;
        };
        let last = at + header + len == bytes.len();
        if CRC32.checksum(body) != crc {
            if last {
                torn_tail("does not match its CRC")?;
                break;
            }
            return Err((at, format!("record {index}: CRC mismatch")));
        }
        let r: Record = postcard::from_bytes(body)
            .map_err(|e| (at, format!("record {index} does not decode: {e}")))?;
        records.push((at, r));
        at += header + len;
    }
    Ok(Contents {
        format,
        records,
        end: at.min(bytes.len()),
    })
}

/// The bytes [`Journal::append`] writes for a record's `body` (this format's header first).
pub fn framed(body: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(body.len() + RECORD_HEADER);
    out.extend_from_slice(&(body.len() as u32).to_le_bytes());
    out.extend_from_slice(&CRC32.checksum(body).to_le_bytes());
    let check = CRC32.checksum(&out);
    out.extend_from_slice(&check.to_le_bytes());
    out.extend_from_slice(body);
    out
}

/// Folds `records` into the state they tell, on graph `g`: the index of the first record
/// that does not fit, and why.
pub fn fold<'a>(
    g: &GraphView<'_>,
    records: impl IntoIterator<Item = &'a Record>,
) -> Result<DeviceState, (usize, String)> {
    let mut state = DeviceState::default();
    for (i, r) in records.into_iter().enumerate() {
        state.apply(g, r).map_err(|what| (i, what))?;
    }
    Ok(state)
}

/// An open journal: its file, for appending, the lock that makes it this process's, and the
/// state its records fold into.
pub struct Journal {
    path: PathBuf,
    file: File,
    /// `FILE.lock`, locked (`flock`) while this lives.
    _lock: File,
    /// The graph, checked once: a journal lives as long as the process that opened it, so
    /// its copy of the graph is leaked rather than parsed (and its CRC checked) again at
    /// every append.
    graph: GraphView<'static>,
    state: DeviceState,
    records: usize,
}

impl std::fmt::Debug for Journal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Journal")
            .field("path", &self.path)
            .field("records", &self.records)
            .finish_non_exhaustive()
    }
}

/// `path` with `.lock` after its name.
fn lock_path(path: &Path) -> PathBuf {
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(".lock");
    path.with_file_name(name)
}

/// Takes the journal's lock, `FILE.lock`, for this process: refused [`JournalError::InUse`]
/// naming the holder's process id when another has it.
fn lock(path: &Path) -> Result<File, JournalError> {
    use rustix::fs::{flock, FlockOperation};
    let lp = lock_path(path);
    let io = |error| JournalError::Io {
        path: lp.clone(),
        error,
    };
    let mut f = OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(&lp)
        .map_err(io)?;
    match flock(&f, FlockOperation::NonBlockingLockExclusive) {
        Ok(()) => {}
        Err(e) if e == rustix::io::Errno::WOULDBLOCK => {
            // The holder writes its id just after it takes the lock: give it a moment.
            let mut holder = "another process".to_string();
            for _ in 0..20 {
                let mut text = String::new();
                let _ = f.seek(SeekFrom::Start(0));
                let _ = (&f).take(64).read_to_string(&mut text);
                if let Ok(pid) = text.trim().parse::<u32>() {
                    holder = format!("pid {pid}");
                    break;
                }
                std::thread::sleep(std::time::Duration::from_millis(5));
            }
            return Err(JournalError::InUse {
                path: path.to_path_buf(),
                holder,
            });
        }
        Err(e) => return Err(io(e.into())),
    }
    f.set_len(0).map_err(io)?;
    f.seek(SeekFrom::Start(0)).map_err(io)?;
    writeln!(f, "{}", std::process::id()).map_err(io)?;
    Ok(f)
}

/// Reads the journal at `path` and folds it on `graph`, without taking it or changing it:
/// for looking at a journal another process has open. A torn tail is left out (and left in
/// the file).
pub fn read(path: &Path, graph: &[u8]) -> Result<DeviceState, JournalError> {
    let g = GraphView::from_bytes(graph).map_err(|e| JournalError::Inconsistent {
        path: path.to_path_buf(),
        index: 0,
        what: format!("the graph given does not read: {e}"),
    })?;
    let bytes =
        crate::input::read(path, crate::input::limits::JOURNAL, "journal").map_err(|e| {
            JournalError::Io {
                path: path.to_path_buf(),
                error: std::io::Error::other(
                    format!("{e:#}")
                        .trim_start_matches(&format!("{}: ", path.display()))
                        .to_string(),
                ),
            }
        })?;
    let contents = parse(&bytes).map_err(|(offset, what)| JournalError::Corrupt {
        path: path.to_path_buf(),
        offset: offset as u64,
        what,
    })?;
    fold(&g, contents.records.iter().map(|(_, r)| r)).map_err(|(index, what)| {
        JournalError::Inconsistent {
            path: path.to_path_buf(),
            index,
            what,
        }
    })
}

impl Journal {
    /// Opens the journal at `path` for the ground station running `graph` (a `graph.bin`),
    /// creating it if absent, and makes it this process's (its lock, `FILE.lock`); reads and
    /// folds every record. A torn tail (what a crash during an append leaves) is cut off, with
    /// a warning on stderr; anything else that does not read is an error naming its byte, and
    /// the file is left as it was. A format-2 journal is rewritten in this format.
    pub fn open(path: &Path, graph: &[u8]) -> Result<Self, JournalError> {
        let io = |error| JournalError::Io {
            path: path.to_path_buf(),
            error,
        };
        // Read and then appended to: a device or a FIFO would be read forever or not at all.
        crate::input::regular(path, "journal").map_err(|e| {
            io(std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                format!("{e:#}")
                    .trim_start_matches(&format!("{}: ", path.display()))
                    .to_string(),
            ))
        })?;
        let graph: &'static [u8] = Box::leak(graph.to_vec().into_boxed_slice());
        let g = GraphView::from_bytes(graph).map_err(|e| JournalError::Inconsistent {
            path: path.to_path_buf(),
            index: 0,
            what: format!("the graph given does not read: {e}"),
        })?;
        let lock = lock(path)?;
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(path)
            .map_err(io)?;
        let mut bytes = Vec::new();
        (&mut file)
            .take(crate::input::limits::JOURNAL + 1)
            .read_to_end(&mut bytes)
            .map_err(io)?;
        let corrupt = |offset: usize, what: String| JournalError::Corrupt {
            path: path.to_path_buf(),
            offset: offset as u64,
            what,
        };
        if bytes.len() as u64 > crate::input::limits::JOURNAL {
            return Err(corrupt(
                0,
                format!(
                    "larger than {} bytes, the most this host reads of a journal",
                    crate::input::limits::JOURNAL
                ),
            ));
        }
        if bytes.is_empty() {
            let mut h = MAGIC.to_vec();
            h.extend_from_slice(&FORMAT.to_le_bytes());
            file.write_all(&h).map_err(io)?;
            file.sync_all().map_err(io)?;
            sync_dir(path).map_err(io)?;
            bytes = h;
        }
        let contents = parse(&bytes).map_err(|(at, what)| corrupt(at, what))?;
        let state =
            fold(&g, contents.records.iter().map(|(_, r)| r)).map_err(|(index, what)| {
                JournalError::Inconsistent {
                    path: path.to_path_buf(),
                    index,
                    what,
                }
            })?;
        let records = contents.records.len();
        if contents.format == FORMAT_2 {
            file = upgrade(path, &contents.records).map_err(io)?;
        } else if contents.end < bytes.len() {
            eprintln!(
                "warning: {}: the last record was cut short by a crash during its write: {} bytes at byte {} cut off",
                path.display(),
                bytes.len() - contents.end,
                contents.end
            );
            file.set_len(contents.end as u64).map_err(io)?;
            file.sync_all().map_err(io)?;
        }
        file.seek(SeekFrom::End(0)).map_err(io)?;
        Ok(Self {
            path: path.to_path_buf(),
            file,
            _lock: lock,
            graph: g,
            state,
            records,
        })
    }

    /// [`Journal::open`], for a run that starts at step 0 on a fresh device (`simulate`): a
    /// journal that already holds a run is refused (restored, its clock would be ahead of
    /// the new run's first step).
    pub fn open_for_new_run(path: &Path, graph: &[u8]) -> Result<Self, JournalError> {
        let j = Self::open(path, graph)?;
        let st = j.state();
        if !st.is_empty() {
            return Err(JournalError::InUseByRun {
                path: path.to_path_buf(),
                what: format!(
                    "it holds a run up to step {} ({} flights, {} waiting, {} records), and this run starts at step 0: give a new journal file, or remove this one",
                    st.k,
                    st.flights.len(),
                    st.waiting.len(),
                    j.records
                ),
            });
        }
        Ok(j)
    }

    /// The device's state the records fold into.
    pub fn state(&self) -> &DeviceState {
        &self.state
    }

    /// Records so far.
    pub fn records(&self) -> usize {
        self.records
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Appends a record, durable (`fsync`) before this returns, and folds it in. A record
    /// that does not fit the state is refused before anything is written.
    pub fn append(&mut self, r: &Record) -> Result<(), JournalError> {
        let mut next = self.state.clone();
        next.apply(&self.graph, r)
            .map_err(|what| JournalError::Inconsistent {
                path: self.path.clone(),
                index: self.records,
                what,
            })?;
        let body = postcard::to_stdvec(r).map_err(|e| JournalError::Inconsistent {
            path: self.path.clone(),
            index: self.records,
            what: format!("does not encode: {e}"),
        })?;
        if body.len() > MAX_RECORD {
            return Err(JournalError::Inconsistent {
                path: self.path.clone(),
                index: self.records,
                what: format!("{} bytes, more than a record's {MAX_RECORD}", body.len()),
            });
        }
        let io = |error| JournalError::Io {
            path: self.path.clone(),
            error,
        };
        self.file.write_all(&framed(&body)).map_err(io)?;
        self.file.sync_data().map_err(io)?;
        self.state = next;
        self.records += 1;
        Ok(())
    }
}

/// Rewrites a format-2 journal's `records` in this format: a new file beside it, synced,
/// renamed over it. Returns the new file, open for appending.
fn upgrade(path: &Path, records: &[(usize, Record)]) -> std::io::Result<File> {
    let mut out = MAGIC.to_vec();
    out.extend_from_slice(&FORMAT.to_le_bytes());
    for (_, r) in records {
        let body = postcard::to_stdvec(r).map_err(std::io::Error::other)?;
        out.extend_from_slice(&framed(&body));
    }
    let dir = path.parent().filter(|p| !p.as_os_str().is_empty());
    let mut tmp = tempfile::NamedTempFile::new_in(dir.unwrap_or(Path::new(".")))?;
    tmp.write_all(&out)?;
    tmp.as_file().sync_all()?;
    let mut file = tmp.persist(path).map_err(|e| e.error)?;
    sync_dir(path)?;
    file.seek(SeekFrom::End(0))?;
    Ok(file)
}

/// Syncs the directory holding `path`, so that a file created or renamed there is there
/// after a crash too.
fn sync_dir(path: &Path) -> std::io::Result<()> {
    let dir = path.parent().filter(|p| !p.as_os_str().is_empty());
    File::open(dir.unwrap_or(Path::new(".")))?.sync_all()
}
