//! The wire protocol between a host and the ground station: every message that crosses the
//! serial link, with the capacities both sides are built with. `docs/protocol.md` specifies
//! the same thing for clients in other languages; its hex examples are checked against this
//! module by a test.
//!
//! - The host sends [`HostFrame`]s: a frame sequence number, a request id and a [`Command`].
//! - The ground station sends [`DeviceFrame`]s: its own sequence number and either a reply to
//!   a request id (with the events that happened since the last reply, oldest first) or a
//!   link-level [`LinkError`].
//! - A command repeated with the same request id (a retry after a lost reply) gets the very
//!   same reply again and is never executed twice.
//!
//! Framing (CRC, COBS, delimiter, version byte) lives in [`crate::frame`].
//!
//! # The table
//!
//! [`Command`] is the protocol's table: its variants in wire order, and for each one
//! [`Command::name`] (its name in logs, the CLI and `docs/protocol.md`) and
//! [`Command::replies`] (the [`Reply`] variants it may be answered with, which the client
//! checks). Those are exhaustive matches, so a new command does not compile until it has its
//! row here and its handler in the firmware's link; `docs/protocol.md` lists the same table,
//! and a test walks every variant the decoder accepts against it. The conversions between
//! the firmware's types and these wire types are exhaustive too (no wildcard arm).

// Fixed-capacity messages (no heap to box into) make some variants far larger than others;
// that is the price of no allocation, and the largest size is what the buffers are sized for.
#![allow(clippy::large_enum_variant)]

use heapless::Vec;
use serde::{Deserialize, Serialize};

pub use crate::PROTOCOL_VERSION;
/// Most segments in a path carried by a message (the firmware's path capacity may be lower).
pub const MAX_PATH: usize = 256;
/// Most segment ids in one close or reopen command.
pub const MAX_AREA_IDS: usize = 64;
/// Most events carried by one reply; the rest wait for the next reply (see `pending`).
pub const MAX_EVENTS: usize = 8;

pub use crate::graph::Seg;

/// A host-to-device frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct HostFrame {
    /// Frame sequence number, incremented by the host for every frame it sends (retries too).
    pub seq: u32,
    /// Request id: the same for every retry of one command, increasing between commands.
    pub req_id: u32,
    /// The command.
    pub cmd: Command,
}

/// A device-to-host frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DeviceFrame {
    /// Frame sequence number, incremented by the device for every frame it sends.
    pub seq: u32,
    /// The message.
    pub msg: DeviceMsg,
}

/// Where a flight starts or ends.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Endpoint {
    /// A segment id.
    Segment(u32),
    /// A point in metres (x east, y north, z altitude): the segment holding the cell under it
    /// on the floor nearest `z`.
    Point([f32; 3]),
}

impl Endpoint {
    /// The segment it names on `g`: the id if it is one, or the segment at the point
    /// ([`crate::GraphView::locate`]); `None` if there is none.
    pub fn segment(&self, g: &crate::GraphView<'_>) -> Option<u32> {
        match *self {
            Self::Segment(s) => (s < g.segment_count()).then_some(s),
            Self::Point([x, y, z]) => g.locate(x, y, z),
        }
    }
}

/// Part of the airspace.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Area {
    /// These segments.
    Segments(Vec<u32, MAX_AREA_IDS>),
    /// Every segment whose centre lies in the box `[min, max]`, metres.
    Box {
        /// Lower corner.
        min: [f32; 3],
        /// Upper corner.
        max: [f32; 3],
    },
}

/// What the host asks. The variant order is the wire format: append only.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Command {
    /// Opens a session: the device answers [`Reply::Hello`]. Must come first.
    Hello,
    /// A UAS asks for a path.
    Submit {
        /// The UAS.
        uas: u32,
        /// Start.
        start: Endpoint,
        /// Goal.
        goal: Endpoint,
        /// Step of submission (`<=` the device's current step).
        submitted: u32,
        /// Speed, cm/s, for a device in physical motion (0: its maximum; ignored in the
        /// paper's motion). Optional in the JSON form (`host-tools link --file`): 0.
        #[serde(default)]
        speed_cm_s: u32,
        /// The UAS cannot hover (a fixed wing): a device reserving in time plans no wait in
        /// the air for it. Optional in the JSON form: false.
        #[serde(default)]
        fixed_wing: bool,
    },
    /// Segments of its path completed so far.
    Progress {
        /// The UAS.
        uas: u32,
        /// Segments completed.
        completed: u16,
    },
    /// The segment the UAS is in now.
    ProgressAt {
        /// The UAS.
        uas: u32,
        /// Segment id.
        segment: u32,
    },
    /// The UAS reached its goal.
    Arrived {
        /// The UAS.
        uas: u32,
    },
    /// Withdraws a flight or a waiting request.
    Cancel {
        /// The UAS.
        uas: u32,
    },
    /// Closes airspace (an anomaly).
    Close(Area),
    /// Reopens airspace.
    Reopen(Area),
    /// Advances the clock to step `k` and runs Algorithm 1 for it.
    Tick {
        /// The new step.
        k: u32,
    },
    /// Counters.
    Status,
    /// One flight, with its path.
    GetFlight {
        /// The UAS.
        uas: u32,
    },
    /// Nothing: fetches pending events.
    Poll,
    /// What the previous command cost the device ([`Reply::Cost`]).
    Cost,
    /// The firmware's and the protocol's versions ([`Reply::Version`]).
    Version,
    /// How far along its path a UAS is, metres (physical motion; the segments it has left
    /// count as completed).
    ProgressM {
        /// The UAS.
        uas: u32,
        /// Metres along the path from the start segment's centre.
        metres: f32,
    },
    /// When the device expects a flight in each segment of its path ([`Reply::Schedule`]).
    Schedule {
        /// The UAS.
        uas: u32,
    },
    /// Puts back state the device lost in a restart, from the host's journal: accepted only
    /// by a device that has done nothing since it booted ([`Restore::Begin`]) until
    /// [`Restore::End`]; meanwhile every other command that changes state but
    /// [`Command::Close`] is refused ([`RestoreError::Restoring`]). Answered
    /// [`Reply::Ack`], or [`Reply::Refused`] with [`Refusal::Restore`] (nothing changed).
    Restore(Restore),
    /// On a signed link, proves the session is this boot's: `boot` is the hello's
    /// ([`HelloInfo::boot`]). A device with a key answers every other command of a session
    /// before it with [`LinkError::Unattested`], so a signed hello and commands recorded
    /// before the device restarted (which forgot the timestamps it had seen) cannot be
    /// replayed to it. Answered [`Reply::Ack`]; a device without a key acks it as well.
    Attest {
        /// The device's boot identifier, from its hello.
        boot: u32,
    },
}

/// Most path segments in one restore step ([`RestoredFlight::path`], [`Restore::Path`]): a
/// longer path follows its flight in `Path` steps, so that no command is larger than a
/// [`Command::Close`] (every frame's decoding moves a whole `Command`).
pub const RESTORE_CHUNK: usize = 64;

/// A step of restoring a device's state ([`Command::Restore`]), in this order: `Begin`, the
/// closures (plain [`Command::Close`]s, as many times as each segment was closed), every
/// `Flight` (each followed by the `Path` steps of a path longer than [`RESTORE_CHUNK`] and,
/// on a device reserving in time, by the `Windows` steps of its whole path), every
/// `Waiting` request in the order they wait, `End`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Restore {
    /// Starts restoring: sets the clock to step `k` (its release, if it is one, counts as
    /// run).
    Begin {
        /// The step the device was at.
        k: u32,
    },
    /// A flight as the device held it.
    Flight(RestoredFlight),
    /// More of the path of the flight restored last, until it has [`RestoredFlight::len`]
    /// segments; nothing else is accepted until then.
    Path {
        /// The flight's UAS.
        uas: u32,
        /// The next segments of its path.
        segments: Vec<Seg, RESTORE_CHUNK>,
    },
    /// Reserving in time: the windows of the flight restored last, for the next positions
    /// of its path (from position 0, in steps of at most [`RESTORE_CHUNK`], until every
    /// position of its path has one), as [`ScheduleInfo::windows`] gives them: relative to
    /// the previous window's start (the first to the tick of its allocation step), and a
    /// window that has left the pool empty (`ticks` 0). The windows are held as given,
    /// headway included (as the device computed them): one that shares a tick with another
    /// flight's window on the same segment refuses it ([`RestoreError::Held`]); nothing else
    /// is accepted until the flight has them all.
    Windows {
        /// The flight's UAS.
        uas: u32,
        /// The windows of the next positions of its path.
        windows: Vec<WireWindow, RESTORE_CHUNK>,
    },
    /// A request waiting for a path, after those already restored.
    Waiting(RestoredRequest),
    /// Restoring is over: commands are accepted again.
    End,
}

/// A flight to put back ([`Restore::Flight`]): what [`FlightInfo`] tells of it, in its slot.
/// The segments it has not released (`path[released..]`) are held again; any of them held by
/// another flight refuses it ([`RestoreError::Held`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RestoredFlight {
    /// Its slot on the device ([`FlightInfo::slot`]): the order flights are handled in.
    pub slot: u16,
    /// The request it serves.
    pub request: RestoredRequest,
    /// Step of allocation.
    pub t_alloc: u32,
    /// Rule 1.
    pub t_max: u32,
    /// Eq. 3 (`t_alloc + t_max`).
    pub t_check: u32,
    /// Segments completed.
    pub completed: u16,
    /// Segments released (`<= completed`).
    pub released: u16,
    /// Segments in the whole path, start and goal included.
    pub len: u16,
    /// Its first segments (at most [`RESTORE_CHUNK`]; the rest in [`Restore::Path`] steps),
    /// each a successor of the one before.
    pub path: Vec<Seg, RESTORE_CHUNK>,
    /// The last reported distance along the path, metres (physical motion; 0 otherwise).
    pub reported_m: f32,
    /// Arrived.
    pub done: bool,
    /// Told overdue at a release step ([`WireEvent::Overdue`]).
    pub overdue: bool,
    /// Its standing ([`WireEvent::Nonconforming`], [`WireEvent::Contingent`]).
    pub conformance: WireConformance,
    /// Reserving in time: told that it could not be re-timed ([`WireEvent::Conflict`], not
    /// told again until a re-timing succeeds).
    pub conflict: bool,
}

/// A request to put back ([`Restore::Waiting`], and the request of a [`RestoredFlight`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct RestoredRequest {
    /// The UAS.
    pub uas: u32,
    /// Start segment.
    pub start: u32,
    /// Goal segment.
    pub goal: u32,
    /// Step of submission.
    pub submitted: u32,
    /// Speed asked for, cm/s (0: the device's maximum).
    pub speed_cm_s: u32,
    /// A fixed wing (no hovering).
    pub fixed_wing: bool,
}

/// Why a [`Command::Restore`] was refused. Nothing changed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum RestoreError {
    /// `Begin` to a device that has state already (it did something since it booted).
    NotFresh,
    /// A restore step without `Begin` first.
    NotRestoring,
    /// A command that changes state while restoring: send [`Restore::End`] first.
    Restoring,
    /// The slot is outside the device's flights or holds a flight already.
    SlotTaken {
        /// The slot.
        slot: u16,
    },
    /// This UAS is restored already.
    Duplicate,
    /// The path is empty, too long, leaves the graph, does not follow its edges, or does not
    /// run from the start to the goal.
    BadPath,
    /// Fields that contradict each other or the device: `released > completed`,
    /// `completed > len`, `t_check != t_alloc + t_max`, an allocation or submission after
    /// the clock, a speed above the maximum, a distance that is not a number >= 0.
    BadField,
    /// A segment the flight holds is held by another restored flight: the journal is not
    /// this device's state.
    Held {
        /// The segment.
        segment: u32,
        /// The flight holding it.
        by: u32,
    },
    /// The waiting queue is full.
    QueueFull,
    /// Reserving in time: the device's pool of windows has fewer free than the step holds.
    PoolFull {
        /// Windows in the step.
        needed: u16,
        /// Free in the pool.
        free: u16,
    },
    /// A flight's path or windows are not complete: its `Path` and `Windows` steps come
    /// first (or a `Path` or `Windows` step that continues no flight, or goes beyond its
    /// length).
    Incomplete,
    /// The device's path store has too little room left for the flight's path.
    PathsFull,
}

/// The kind of a [`Reply`] (its variant, without the fields).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ReplyKind {
    /// [`Reply::Hello`].
    Hello,
    /// [`Reply::Allocated`].
    Allocated,
    /// [`Reply::Queued`].
    Queued,
    /// [`Reply::Rejected`].
    Rejected,
    /// [`Reply::Ack`].
    Ack,
    /// [`Reply::Area`].
    Area,
    /// [`Reply::Stepped`].
    Stepped,
    /// [`Reply::Status`].
    Status,
    /// [`Reply::Flight`].
    Flight,
    /// [`Reply::Refused`].
    Refused,
    /// [`Reply::Cost`].
    Cost,
    /// [`Reply::Version`].
    Version,
    /// [`Reply::Schedule`].
    Schedule,
}

impl Command {
    /// The command's name (snake case): logs, the CLI's `link` subcommands, the docs.
    pub const fn name(&self) -> &'static str {
        match self {
            Self::Hello => "hello",
            Self::Submit { .. } => "submit",
            Self::Progress { .. } => "progress",
            Self::ProgressAt { .. } => "progress_at",
            Self::Arrived { .. } => "arrived",
            Self::Cancel { .. } => "cancel",
            Self::Close(_) => "close",
            Self::Reopen(_) => "reopen",
            Self::Tick { .. } => "tick",
            Self::Status => "status",
            Self::GetFlight { .. } => "get_flight",
            Self::Poll => "poll",
            Self::Cost => "cost",
            Self::Version => "version",
            Self::ProgressM { .. } => "progress_m",
            Self::Schedule { .. } => "schedule",
            Self::Restore(_) => "restore",
            Self::Attest { .. } => "attest",
        }
    }

    /// Whether the command changes the device's state when accepted (what a host journals to
    /// restore a device after a restart; `docs/protocol.md`, "Boots and restoring"). The
    /// restore steps themselves are not: they put back state, from the journal.
    pub const fn changes_state(&self) -> bool {
        match self {
            Self::Submit { .. }
            | Self::Progress { .. }
            | Self::ProgressAt { .. }
            | Self::ProgressM { .. }
            | Self::Arrived { .. }
            | Self::Cancel { .. }
            | Self::Close(_)
            | Self::Reopen(_)
            | Self::Tick { .. } => true,
            Self::Hello
            | Self::Status
            | Self::GetFlight { .. }
            | Self::Poll
            | Self::Cost
            | Self::Version
            | Self::Schedule { .. }
            | Self::Restore(_)
            | Self::Attest { .. } => false,
        }
    }

    /// The replies the device may answer this command with.
    pub const fn replies(&self) -> &'static [ReplyKind] {
        use ReplyKind as R;
        match self {
            Self::Hello => &[R::Hello],
            Self::Submit { .. } => &[R::Allocated, R::Queued, R::Rejected, R::Refused],
            Self::Progress { .. }
            | Self::ProgressAt { .. }
            | Self::Arrived { .. }
            | Self::Cancel { .. } => &[R::Ack, R::Refused],
            Self::Close(_) | Self::Reopen(_) => &[R::Area, R::Refused],
            Self::Tick { .. } => &[R::Stepped, R::Refused],
            Self::Status => &[R::Status],
            Self::GetFlight { .. } => &[R::Flight, R::Refused],
            Self::Poll => &[R::Ack],
            Self::Cost => &[R::Cost],
            Self::Version => &[R::Version],
            Self::ProgressM { .. } => &[R::Ack, R::Refused],
            Self::Schedule { .. } => &[R::Schedule, R::Refused],
            Self::Restore(_) => &[R::Ack, R::Refused],
            Self::Attest { .. } => &[R::Ack],
        }
    }
}

/// What the device sends.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum DeviceMsg {
    /// The answer to a command.
    Reply {
        /// The command's request id.
        req_id: u32,
        /// The answer.
        reply: Reply,
        /// Events since the previous reply, oldest first.
        events: Vec<WireEvent, MAX_EVENTS>,
        /// Events still queued on the device after these (send [`Command::Poll`]).
        pending: u16,
        /// The device's boot identifier: the same in every reply until the device restarts,
        /// and then another ([`HelloInfo::boot`]). Last, so that `Error` (and the version
        /// mismatch in it) keeps its layout across versions.
        boot: u32,
    },
    /// A frame that could not be acted on. Nothing changed.
    Error {
        /// The request id, when the frame was readable enough to tell.
        req_id: Option<u32>,
        /// What was wrong.
        error: LinkError,
    },
}

/// The answer to a command.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Reply {
    /// Session open.
    Hello(HelloInfo),
    /// A path was reserved.
    Allocated {
        /// The path, start and goal included.
        path: Vec<Seg, MAX_PATH>,
        /// Rule 1.
        t_max: u32,
        /// Eq. 3.
        t_check: u32,
        /// Reserving in time ([`WireReservation::TimeWindows`]): the window held on each
        /// segment of the path, in path order; empty under the whole-path lock.
        windows: Vec<WireWindow, MAX_PATH>,
    },
    /// No path now: waiting; an [`WireEvent::Allocated`] or [`WireEvent::Rejected`] follows.
    Queued,
    /// The request was refused.
    Rejected(RejectReason),
    /// Done.
    Ack,
    /// Close or reopen done.
    Area {
        /// Segments whose state changed.
        changed: u32,
    },
    /// Tick done.
    Stepped {
        /// Whether the step was a release step.
        released: bool,
        /// Segments returned to W.
        segments_released: u32,
        /// Waiting requests served.
        served: u32,
    },
    /// Counters.
    Status(StatusInfo),
    /// One flight.
    Flight(FlightInfo),
    /// The command was refused; nothing changed.
    Refused(Refusal),
    /// What the previous command (not a `Cost`) cost, in the device clock's units: Cortex-M
    /// instructions on the QEMU board under `-icount shift=0`, 0 where there is no clock.
    Cost {
        /// Executing the command (the supervisor's work).
        execute: u32,
        /// The whole frame: decoding, executing, encoding and queueing the reply.
        frame: u32,
        /// Of `frame`, checking the request's signature (0 unsigned).
        check: u32,
        /// Of `frame`, signing the reply (0 unsigned).
        sign: u32,
    },
    /// Versions.
    Version(VersionInfo),
    /// A flight's schedule.
    Schedule(ScheduleInfo),
}

impl Reply {
    /// Its kind.
    pub const fn kind(&self) -> ReplyKind {
        use ReplyKind as R;
        match self {
            Self::Hello(_) => R::Hello,
            Self::Allocated { .. } => R::Allocated,
            Self::Queued => R::Queued,
            Self::Rejected(_) => R::Rejected,
            Self::Ack => R::Ack,
            Self::Area { .. } => R::Area,
            Self::Stepped { .. } => R::Stepped,
            Self::Status(_) => R::Status,
            Self::Flight(_) => R::Flight,
            Self::Refused(_) => R::Refused,
            Self::Cost { .. } => R::Cost,
            Self::Version(_) => R::Version,
            Self::Schedule(_) => R::Schedule,
        }
    }
}

/// What [`Command::Schedule`] answers: per segment of the path, the step the device expects
/// the flight to enter it, as an offset from `t_alloc` (the paper's motion: one a step; the
/// physical one: from the path's length through the segments and the flight's speed).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ScheduleInfo {
    /// The UAS.
    pub uas: u32,
    /// Step of allocation.
    pub t_alloc: u32,
    /// Per path segment, its expected entry step minus `t_alloc`.
    pub entry: Vec<u16, MAX_PATH>,
    /// Reserving in time: the windows held now, as in [`Reply::Allocated`] (re-timing
    /// included); empty under the whole-path lock.
    pub windows: Vec<WireWindow, MAX_PATH>,
}

/// The window a flight holds on one segment of its path (reservations in time), in ticks of
/// [`WireReservation::TimeWindows`]'s `tick_ms`: it starts `after` ticks after the previous
/// window of the path started (the first: after the tick of the allocation step,
/// `t_alloc * dt_ms / tick_ms`) and lasts `ticks`. Consecutive windows overlap: a flight
/// holds both segments while it crosses from one centre to the next.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct WireWindow {
    /// Ticks after the previous window's start.
    pub after: u16,
    /// Length, ticks.
    pub ticks: u16,
}

/// How the device holds the segments of a path ([`TimeInfo`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum WireReservation {
    /// The paper's: the whole path from allocation until the release after the flight passed.
    WholePath,
    /// Each segment only while the flight is in it ([`WireWindow`]).
    TimeWindows {
        /// A tick of the windows, milliseconds.
        tick_ms: u32,
        /// Ticks kept between two flights' windows of a segment.
        headway_ticks: u32,
    },
}

/// How the device moves flights ([`TimeInfo`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum WireMotion {
    /// The paper's: one segment a step; progress in segments.
    Paper,
    /// At a speed in steps of `dt_ms`; progress in metres; conformance watched.
    Physical,
}

/// The device's time model (part of [`HelloInfo`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct TimeInfo {
    /// How flights move.
    pub motion: WireMotion,
    /// A step, milliseconds.
    pub dt_ms: u32,
    /// The fastest a request may fly, cm/s.
    pub max_speed_cm_s: u32,
    /// Seconds late before a flight is Nonconforming.
    pub nonconforming_after_s: u32,
    /// Seconds late before a flight is Contingent.
    pub contingent_after_s: u32,
    /// How segments are held.
    pub reservation: WireReservation,
}

/// A flight's standing against its plan (ASTM F3548-21).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum WireConformance {
    /// Within the tolerance (always, in the paper's motion).
    Conforming,
    /// More than the tolerance late; keeps its reservations.
    Nonconforming,
    /// More than the second limit late; for the operator to act.
    Contingent,
}

/// What [`Command::Version`] answers.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct VersionInfo {
    /// [`PROTOCOL_VERSION`] of the device.
    pub protocol: u8,
    /// Firmware version, major, minor, patch.
    pub firmware: [u8; 3],
    /// The graph format version the firmware reads.
    pub graph_format: u16,
}

/// The device's identity and capacities.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct HelloInfo {
    /// [`PROTOCOL_VERSION`] of the device.
    pub protocol: u8,
    /// Firmware version, major, minor, patch.
    pub firmware: [u8; 3],
    /// Format version of the graph in flash.
    pub graph_format: u16,
    /// CRC of the graph in flash (its header field).
    pub graph_crc: u32,
    /// SHA-256 of the city file the graph was built from.
    pub city_hash: [u8; 32],
    /// Segments in the graph.
    pub segments: u32,
    /// N_T, the supervisor's release period.
    pub n_t: u32,
    /// alpha of Rule 1: `T_max = ceil(alpha * path segments)`.
    pub alpha: f32,
    /// Longest wait of a request without a path, steps after its submission (0: refused at
    /// once).
    pub max_wait: u32,
    /// Capacities: segments, flights, path length, waiting requests, queued events.
    pub capacity: Capacity,
    /// The time model.
    pub time: TimeInfo,
    /// This boot's identifier (also in every [`DeviceFrame`]): another value after every
    /// restart of the device.
    pub boot: u32,
    /// Whether the device has done nothing since it booted (no state to lose): a
    /// [`Restore::Begin`] is accepted only then.
    pub fresh: bool,
}

/// The device's capacities.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Capacity {
    /// Segments.
    pub segments: u32,
    /// Flights at once.
    pub flights: u16,
    /// Segments per path.
    pub path: u16,
    /// Waiting requests.
    pub queue: u16,
    /// Events queued between replies.
    pub events: u16,
}

/// Counters.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct StatusInfo {
    /// Current step.
    pub k: u32,
    /// Flights (flying, or arrived and not yet released).
    pub flights: u16,
    /// Waiting requests.
    pub waiting: u16,
    /// Segments reserved (W-bar).
    pub reserved: u32,
    /// Segments closed.
    pub closed: u32,
    /// Events lost because the event queue was full.
    pub lost_events: u32,
    /// Frames received and acted on.
    pub frames_ok: u32,
    /// Frames rejected (COBS, CRC, version, decoding, oversized).
    pub frames_bad: u32,
    /// Bytes of stack used at most since the boot (the board paints its stack at reset and
    /// finds the deepest word overwritten); 0 where it is not measured.
    pub stack_peak: u32,
}

/// State of a flight.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum FlightState {
    /// Waiting for a path.
    Waiting,
    /// Flying within its T_check.
    Flying,
    /// Flying past its T_check.
    Overdue,
    /// Arrived; segments not yet all released.
    Done,
}

/// One flight.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FlightInfo {
    /// The UAS.
    pub uas: u32,
    /// State.
    pub state: FlightState,
    /// Start segment.
    pub start: u32,
    /// Goal segment.
    pub goal: u32,
    /// Submission step.
    pub submitted: u32,
    /// Allocation step (0 while waiting).
    pub t_alloc: u32,
    /// Rule 1 (0 while waiting).
    pub t_max: u32,
    /// Eq. 3 (0 while waiting).
    pub t_check: u32,
    /// Segments completed.
    pub completed: u16,
    /// Segments released.
    pub released: u16,
    /// The path (empty while waiting).
    pub path: Vec<Seg, MAX_PATH>,
    /// Speed, cm/s (0 in the paper's motion).
    pub speed_cm_s: u32,
    /// The last reported distance along the path, metres (physical motion).
    pub reported_m: f32,
    /// Standing against its plan.
    pub conformance: WireConformance,
    /// Its slot on the device (the order flights are handled in at a step; what a
    /// [`RestoredFlight`] puts it back into). `u16::MAX` while waiting.
    pub slot: u16,
    /// A fixed wing (no hovering).
    pub fixed_wing: bool,
    /// Told overdue at a release step.
    pub overdue: bool,
    /// Reserving in time: told that it could not be re-timed ([`WireEvent::Conflict`]; until
    /// a re-timing succeeds).
    pub conflict: bool,
}

/// Something that happened on the device.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum WireEvent {
    /// A waiting request got its path (fetch it with [`Command::GetFlight`]).
    Allocated {
        /// The UAS.
        uas: u32,
        /// Step of allocation.
        t_alloc: u32,
        /// Rule 1.
        t_max: u32,
        /// Eq. 3.
        t_check: u32,
    },
    /// A waiting request gave up.
    Rejected {
        /// The UAS.
        uas: u32,
        /// Why.
        reason: RejectReason,
    },
    /// Path segments `from .. from + count` of a flight left W-bar.
    Released {
        /// The UAS.
        uas: u32,
        /// Index on the path of the first segment released.
        from: u16,
        /// Segments released.
        count: u16,
    },
    /// A flight is still flying at or after its T_check.
    Overdue {
        /// The UAS.
        uas: u32,
        /// Its T_check.
        t_check: u32,
    },
    /// A closed segment lies on the remaining path of a flight.
    PathBlocked {
        /// The UAS.
        uas: u32,
        /// The first closed segment ahead.
        segment: Seg,
    },
    /// A flight fell behind its plan by more than the tolerance (physical motion only).
    Nonconforming {
        /// The UAS.
        uas: u32,
        /// Seconds behind.
        late_s: u32,
    },
    /// A flight fell behind by more than the second limit (physical motion only).
    Contingent {
        /// The UAS.
        uas: u32,
        /// Seconds behind.
        late_s: u32,
    },
    /// A Nonconforming flight is back within the tolerance (physical motion only).
    Conforming {
        /// The UAS.
        uas: u32,
    },
    /// Reserving in time: a late flight was re-timed `ticks` later from path position
    /// `from` (the centre it is at, or the first segment of the leg it is on): the end of
    /// window `from` and of every later window moved, and the start of every window after
    /// `from` but window `from + 1` if it had begun at the step's tick (the flight may be in
    /// that segment already).
    Retimed {
        /// The UAS.
        uas: u32,
        /// First path position moved.
        from: u16,
        /// Ticks later.
        ticks: u32,
    },
    /// Reserving in time: a late flight could not be re-timed, flight `with` holds
    /// `segment` then; it keeps its windows and is Nonconforming.
    Conflict {
        /// The UAS.
        uas: u32,
        /// The segment in the way.
        segment: Seg,
        /// The flight holding it.
        with: u32,
    },
}

/// Why a request was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum RejectReason {
    /// Every flight slot is in use.
    FlightsFull,
    /// The waiting queue is full.
    QueueFull,
    /// This UAS already has a flight or a waiting request.
    DuplicateUas,
    /// The submission step lies in the future.
    SubmittedInFuture,
    /// No path (and the wait, if any, ran out).
    NoPath,
    /// The start or goal is not a segment, or no segment lies at the point given.
    NoSuchSegment,
    /// The start or goal is closed.
    Closed,
    /// Start and goal are in different strongly connected components: never reachable.
    Unreachable,
    /// The path is longer than the path capacity.
    PathTooLong,
    /// The search's expansion budget ran out.
    BudgetExhausted,
    /// The graph is larger than the device was built for.
    GraphTooLarge,
    /// Faster than the device's maximum speed (physical motion only).
    SpeedAboveMax,
    /// The search ran out of working memory: the planner's states reserving in time, the
    /// A*'s slots (the most segments one search may reach) under the whole-path lock.
    PlannerFull,
    /// Reserving in time: too few free windows in the device's pool.
    WindowsFull,
    /// The device's path store (shared by every flight's path) has too little room left
    /// for the path found: retry when flights have finished.
    PathsFull,
}

/// Why a command was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Refusal {
    /// No flight of this UAS.
    UnknownFlight,
    /// The flight has arrived or was cancelled.
    NotFlying,
    /// Progress went backwards.
    Backwards {
        /// Segments completed so far.
        completed: u16,
    },
    /// Progress beyond the end of the path.
    BeyondPath {
        /// Path length.
        len: u16,
    },
    /// A segment id outside the graph.
    NotASegment(u32),
    /// The segment is not on the rest of the flight's path.
    NotOnPath(u32),
    /// Time went backwards.
    TimeWentBackwards {
        /// The device's step.
        now: u32,
    },
    /// The device's own state was inconsistent (a firmware bug; please report it).
    Internal,
    /// A box with a NaN bound or a minimum above its maximum.
    BadBox,
    /// The segment is already under as many closures as the device counts (255).
    ClosureLimit(u32),
    /// The tick jumps over a release step that has not run: tick `next` first.
    SkipsReleaseStep {
        /// The release step that must come first.
        next: u32,
    },
    /// A distance along a path that is not a finite number of metres >= 0.
    BadDistance,
    /// A restore step refused ([`Command::Restore`]).
    Restore(RestoreError),
}

/// A frame the device could not act on. Nothing changed on the device.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum LinkError {
    /// The bytes between two delimiters are not valid COBS.
    BadCobs,
    /// The CRC does not match.
    BadCrc,
    /// Too short to hold a version byte and a CRC.
    Truncated,
    /// The frame's protocol version is not the device's.
    VersionMismatch {
        /// The device's [`PROTOCOL_VERSION`].
        device: u8,
    },
    /// The payload does not decode as a [`HostFrame`] (unknown variant, bad field, trailing
    /// bytes, a list over its capacity).
    BadMessage,
    /// Longer than the largest frame; dropped up to the next delimiter.
    Oversized,
    /// A command before [`Command::Hello`].
    NoSession,
    /// A request id older than the last one and no longer remembered.
    StaleRequest,
    /// The reply would not fit in a frame.
    Capacity,
    /// The request id of a remembered command, with another command: a request id names
    /// one command only.
    RequestIdReused,
    /// Signing is on and the frame is not signed ([`crate::sign`]).
    Unsigned,
    /// The frame's signature is not the device key's.
    BadSignature,
    /// The frame's timestamp is not newer than the last one its link sent.
    Replay,
    /// A signed frame, and the device has no key.
    NoKey,
    /// More signing links than the device keeps timestamps for.
    TooManyLinks,
    /// A signed session that has not attested this boot ([`Command::Attest`]), or an
    /// attestation of another boot.
    Unattested,
    /// The device has a key and no boot identifier it can vouch for (no entropy source or
    /// seed at boot): a recorded session could be replayed after its next boot, so it obeys
    /// no signed command, `Hello` included.
    NoBootId,
}

impl From<crate::sign::SignError> for LinkError {
    fn from(e: crate::sign::SignError) -> Self {
        use crate::sign::SignError as S;
        match e {
            S::Unsigned => Self::Unsigned,
            S::BadSignature => Self::BadSignature,
            S::Replay => Self::Replay,
            S::NoKey => Self::NoKey,
            S::TooManyLinks => Self::TooManyLinks,
        }
    }
}

impl core::fmt::Display for LinkError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::BadCobs => write!(f, "frame is not valid COBS"),
            Self::BadCrc => write!(f, "frame CRC mismatch"),
            Self::Truncated => write!(f, "frame too short"),
            Self::VersionMismatch { device } => write!(
                f,
                "protocol version mismatch: the device speaks version {device}, this host {PROTOCOL_VERSION}"
            ),
            Self::BadMessage => write!(f, "frame payload does not decode"),
            Self::Oversized => write!(f, "frame longer than the largest frame"),
            Self::NoSession => write!(f, "no session: send hello first"),
            Self::StaleRequest => write!(f, "request id older than the last one"),
            Self::Capacity => write!(f, "reply does not fit in a frame"),
            Self::RequestIdReused => {
                write!(f, "request id already used by another command")
            }
            Self::Unsigned => write!(f, "unsigned frame, and the device requires signing"),
            Self::BadSignature => write!(f, "bad signature (not the device key's)"),
            Self::Replay => write!(f, "replayed frame (timestamp not newer than its link's last)"),
            Self::NoKey => write!(f, "signed frame, and the device has no key"),
            Self::TooManyLinks => write!(f, "more signing links than the device keeps"),
            Self::Unattested => write!(
                f,
                "signed session not attested: send attest with the boot of the hello first"
            ),
            Self::NoBootId => write!(
                f,
                "the device has no boot identifier (no entropy source or seed at boot), so it refuses signed commands"
            ),
        }
    }
}

impl core::error::Error for LinkError {}

impl From<crate::frame::FrameError> for LinkError {
    fn from(e: crate::frame::FrameError) -> Self {
        use crate::frame::FrameError as F;
        match e {
            F::BadCobs => Self::BadCobs,
            F::BadCrc => Self::BadCrc,
            F::Truncated => Self::Truncated,
            F::Oversized => Self::Oversized,
            // The device answers with its own version: the host's is in the frame it sent.
            F::Version { .. } => Self::VersionMismatch {
                device: PROTOCOL_VERSION,
            },
        }
    }
}

impl core::fmt::Display for RejectReason {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            Self::FlightsFull => "every flight slot is in use",
            Self::QueueFull => "the waiting queue is full",
            Self::DuplicateUas => "this UAS already has a flight or a waiting request",
            Self::SubmittedInFuture => "submission step lies in the future",
            Self::NoPath => "no path through the accessible segments",
            Self::NoSuchSegment => "no such segment",
            Self::Closed => "start or goal is closed",
            Self::Unreachable => "goal unreachable from start",
            Self::PathTooLong => "path longer than the path capacity",
            Self::BudgetExhausted => "search budget exhausted",
            Self::GraphTooLarge => "graph larger than the device's capacity",
            Self::SpeedAboveMax => "faster than the device's maximum speed",
            Self::PlannerFull => "the search ran out of working memory",
            Self::WindowsFull => "the device's pool of time windows is full",
            Self::PathsFull => "the device's path store is full",
        })
    }
}

impl core::fmt::Display for RestoreError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::NotFresh => write!(f, "the device has state already (not fresh from a boot)"),
            Self::NotRestoring => write!(f, "not restoring: send restore begin first"),
            Self::Restoring => write!(
                f,
                "restoring: only restore steps and close until restore end"
            ),
            Self::SlotTaken { slot } => {
                write!(f, "flight slot {slot} is taken or outside the device")
            }
            Self::Duplicate => write!(f, "this UAS is restored already"),
            Self::BadPath => write!(f, "the path does not follow the graph from start to goal"),
            Self::BadField => write!(f, "fields contradict each other or the device"),
            Self::Held { segment, by } => {
                write!(f, "segment {segment} is held by UAS {by} already")
            }
            Self::QueueFull => write!(f, "the waiting queue is full"),
            Self::PoolFull { needed, free } => write!(
                f,
                "{needed} windows to restore, {free} free in the device's pool"
            ),
            Self::Incomplete => write!(f, "a restored flight's path or windows are not complete"),
            Self::PathsFull => write!(f, "the device's path store has no room for the path"),
        }
    }
}

impl core::fmt::Display for Refusal {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::UnknownFlight => write!(f, "no flight of this UAS"),
            Self::NotFlying => write!(f, "the flight has arrived or was cancelled"),
            Self::Backwards { completed } => {
                write!(f, "progress went backwards ({completed} already completed)")
            }
            Self::BeyondPath { len } => write!(f, "progress beyond the path of {len} segments"),
            Self::NotASegment(s) => write!(f, "{s} is not a segment"),
            Self::NotOnPath(s) => write!(f, "segment {s} is not on the rest of the path"),
            Self::TimeWentBackwards { now } => write!(f, "time went backwards (now {now})"),
            Self::Internal => write!(f, "internal error on the device"),
            Self::BadBox => write!(f, "box bounds must be numbers with min <= max"),
            Self::ClosureLimit(s) => write!(f, "segment {s} is under too many closures"),
            Self::SkipsReleaseStep { next } => {
                write!(f, "step {next} is a release step: tick it first")
            }
            Self::BadDistance => write!(f, "a distance must be a finite number of metres >= 0"),
            Self::Restore(e) => write!(f, "restore refused: {e}"),
        }
    }
}
