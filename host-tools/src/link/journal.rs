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
//! graph's and the frames' CRC) of its bytes (u32 LE), and the bytes, a postcard-encoded
//! [`Record`] (the wire protocol's types inside). A record cut short at the end (a crash
//! during the write) is dropped and the file truncated before the next append; a bad record
//! anywhere else is an error naming its byte offset.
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
pub const FORMAT: u16 = 2;
const HEADER: usize = 10;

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
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What failed.
        source: std::io::Error,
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

/// An open journal: its file, for appending, and the state its records fold into.
pub struct Journal {
    path: PathBuf,
    file: File,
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

impl Journal {
    /// Opens the journal at `path` for the ground station running `graph` (a `graph.bin`),
    /// creating it if absent; reads and folds every record (a torn last one is cut off).
    pub fn open(path: &Path, graph: &[u8]) -> Result<Self, JournalError> {
        let io = |source| JournalError::Io {
            path: path.to_path_buf(),
            source,
        };
        let graph: &'static [u8] = Box::leak(graph.to_vec().into_boxed_slice());
        let g = GraphView::from_bytes(graph).map_err(|e| JournalError::Inconsistent {
            path: path.to_path_buf(),
            index: 0,
            what: format!("the graph given does not read: {e}"),
        })?;
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(path)
            .map_err(io)?;
        let mut bytes = Vec::new();
        file.read_to_end(&mut bytes).map_err(io)?;
        let corrupt = |offset: usize, what: String| JournalError::Corrupt {
            path: path.to_path_buf(),
            offset: offset as u64,
            what,
        };
        if bytes.is_empty() {
            let mut h = MAGIC.to_vec();
            h.extend_from_slice(&FORMAT.to_le_bytes());
            file.write_all(&h).map_err(io)?;
            file.sync_all().map_err(io)?;
            bytes = h;
        }
        if bytes.len() < HEADER || &bytes[..8] != MAGIC {
            return Err(corrupt(
                0,
                "not a skyroad journal (expected SKYJOURN)".into(),
            ));
        }
        let format = u16::from_le_bytes([bytes[8], bytes[9]]);
        if format != FORMAT {
            return Err(corrupt(
                8,
                format!("format {format}, this host reads {FORMAT}"),
            ));
        }
        let (mut state, mut at, mut records) = (DeviceState::default(), HEADER, 0);
        while at < bytes.len() {
            let rest = &bytes[at..];
            let torn = || rest.len() < 8;
            if torn() {
                break;
            }
            let len = u32::from_le_bytes([rest[0], rest[1], rest[2], rest[3]]) as usize;
            let crc = u32::from_le_bytes([rest[4], rest[5], rest[6], rest[7]]);
            let Some(body) = rest.get(8..8 + len) else {
                // Cut short by a crash during its write: the last record only.
                break;
            };
            if CRC32.checksum(body) != crc {
                if at + 8 + len == bytes.len() {
                    break;
                }
                return Err(corrupt(at, format!("record {records}: CRC mismatch")));
            }
            let r: Record = postcard::from_bytes(body)
                .map_err(|e| corrupt(at, format!("record {records} does not decode: {e}")))?;
            state
                .apply(&g, &r)
                .map_err(|what| JournalError::Inconsistent {
                    path: path.to_path_buf(),
                    index: records,
                    what,
                })?;
            records += 1;
            at += 8 + len;
        }
        if at < bytes.len() {
            file.set_len(at as u64).map_err(io)?;
            file.sync_all().map_err(io)?;
        }
        file.seek(SeekFrom::End(0)).map_err(io)?;
        Ok(Self {
            path: path.to_path_buf(),
            file,
            graph: g,
            state,
            records,
        })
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
        let mut out = Vec::with_capacity(body.len() + 8);
        out.extend_from_slice(&(body.len() as u32).to_le_bytes());
        out.extend_from_slice(&CRC32.checksum(&body).to_le_bytes());
        out.extend_from_slice(&body);
        let io = |source| JournalError::Io {
            path: self.path.clone(),
            source,
        };
        self.file.write_all(&out).map_err(io)?;
        self.file.sync_data().map_err(io)?;
        self.state = next;
        self.records += 1;
        Ok(())
    }
}
