//! The link handler: bytes from the serial link in, the supervisor driven, frames out.
//!
//! [`Link::receive`] takes bytes as they arrive, in any chunks, into a fixed buffer
//! ([`skyroad_shared::frame::FrameReader`]); each complete frame is checked (COBS, CRC,
//! version, decoding) and answered. A frame that fails any check gets a
//! [`DeviceMsg::Error`] and changes nothing; an oversized one is dropped up to the next
//! delimiter; garbage between frames costs at most the frame it lands in.
//!
//! - **Sessions.** [`Command::Hello`] opens one (and forgets the request ids of the previous
//!   one); any other command before it gets [`LinkError::NoSession`]. The supervisor's state
//!   survives new sessions: a host that reconnects finds its flights where it left them.
//! - **Idempotency.** The encoded replies to the last [`REPLY_CACHE`] request ids are kept. A
//!   command with a remembered id (a retry after a lost reply) gets that reply again, byte
//!   for byte after a fresh sequence number, and is not executed again; an older, forgotten
//!   id gets [`LinkError::StaleRequest`]; a remembered id with another command gets
//!   [`LinkError::RequestIdReused`] (the cache keys on the id and a CRC of the command).
//! - **Events** from the supervisor queue here (at most [`EVENT_QUEUE`]; beyond that they are
//!   counted as lost in the status) and ride on the next replies, [`MAX_EVENTS`] per reply,
//!   with the count still pending. Because replies are cached, a retried command hands back
//!   the same events: none is lost or repeated with a lossy link.
//!
//! Memory: see [`Link::BYTES`]: the receive buffer ([`MAX_FRAME`]), the reply cache
//! (`REPLY_CACHE * MAX_PAYLOAD`) and the event queue. Sending needs about 2 KiB of stack.
//!
//! The files: this one holds the link, its session state and the byte path in; `session`
//! a frame's checks and the commands' execution; `wire` what the supervisor's values are
//! on the wire; `station` the supervisor as the handler sees it ([`Station`]: one type
//! parameter instead of the supervisor's capacities and policy).

use heapless::{Deque, Vec};
use skyroad_shared::frame::{
    after_seq, frame_len_max, frame_parts_with, from_payload, request_id_of, signature, to_payload,
    to_payload_vec, Frame, FrameError, FrameReader, MAX_FRAME, MAX_PAYLOAD,
};
use skyroad_shared::graph::{CRC32, FORMAT_VERSION};
use skyroad_shared::protocol::{
    Area, Capacity, Command, DeviceMsg, FlightInfo, FlightState, HelloInfo, HostFrame, LinkError,
    Refusal, RejectReason, Reply, Restore, RestoreError, RestoredRequest, ScheduleInfo, StatusInfo,
    TimeInfo, VersionInfo, WireConformance, WireEvent, WireMotion, WireReservation, WireWindow,
    MAX_EVENTS, MAX_PATH, PROTOCOL_VERSION,
};
use skyroad_shared::sign::{verify, Key, Replay, SignError};
use skyroad_shared::GraphView;

use crate::astar::{SearchError, Seg};
use crate::motion::{self, Conformance, Motion};
use crate::sipp::SippError;
use crate::supervisor::{
    Airframe, CommandError, Event, Flight, Outbox, Rejected, Request, RequestReply, Reservation,
    Standing,
};
use crate::time::{Step, Tick};

mod session;
mod station;
mod wire;

pub use station::Station;
use wire::*;

/// Replies remembered for retries.
pub const REPLY_CACHE: usize = 4;
/// Events queued between replies.
pub const EVENT_QUEUE: usize = 128;

/// Firmware version reported by hello.
pub const FIRMWARE_VERSION: [u8; 3] = [0, 1, 0];

/// Where frames go: the UART transmit queue. A full queue refuses the whole frame (it is
/// counted, and the host's retry gets the cached reply).
pub trait Tx {
    /// Queues one whole frame.
    fn send(&mut self, frame: &[u8]) -> Result<(), TxFull>;
}

/// The transmit queue had no room for the frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TxFull;

impl<const N: usize> Tx for Vec<u8, N> {
    fn send(&mut self, frame: &[u8]) -> Result<(), TxFull> {
        self.extend_from_slice(frame).map_err(|_| TxFull)
    }
}

#[derive(Clone, Debug)]
struct Cached {
    req_id: u32,
    /// CRC-32 of the request id and the command as they arrived: a retransmission repeats
    /// them byte for byte, another command under the same id does not.
    cmd_crc: u32,
    msg: Vec<u8, MAX_PAYLOAD>,
}

/// The supervisor's events, waiting for the next reply.
#[derive(Clone, Debug)]
struct EventQueue<const E: usize> {
    q: Deque<Event, E>,
    lost: u32,
}

impl<const E: usize> Outbox for EventQueue<E> {
    fn push(&mut self, e: Event) -> Result<(), Event> {
        self.q.push_back(e).inspect_err(|_| {
            self.lost = self.lost.saturating_add(1);
        })
    }
}

/// Counters of the link.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct LinkStats {
    /// Frames acted on.
    pub frames_ok: u32,
    /// Frames rejected.
    pub frames_bad: u32,
    /// Replies answered from the cache.
    pub retries: u32,
    /// Frames the transmit queue refused.
    pub tx_dropped: u32,
}

/// What the last command other than `Cost` cost, in the clock's units ([`Command::Cost`]).
#[derive(Clone, Copy, Debug)]
struct Cost {
    /// Executing it.
    execute: u32,
    /// The whole frame, received to replied.
    frame: u32,
    /// Checking its signature (0 unsigned).
    check: u32,
    /// Signing the reply (0 unsigned).
    sign: u32,
}

/// Session state, apart from the receive buffer so both can be borrowed at once.
#[derive(Clone, Debug)]
struct Session<const E: usize> {
    /// Cost of the last command other than `Cost`.
    cost: Cost,
    seq: u32,
    open: bool,
    last_req: Option<u32>,
    cache: Deque<Cached, REPLY_CACHE>,
    events: EventQueue<E>,
    stats: LinkStats,
    /// With a key, every frame must be signed with it, and replies are.
    key: Option<Key>,
    /// The last timestamp accepted per host link.
    replay: Replay<SIGN_LINKS>,
    /// The timestamp of the last signed reply.
    sent_ts: u64,
    /// The board's measure of its stack peak (`Status`).
    stack_probe: Option<fn() -> u32>,
    /// This boot's identifier, in every frame sent.
    boot: u32,
    /// The board vouched for `boot` ([`Link::set_boot`]): without, a link with a key
    /// refuses every signed frame ([`LinkError::NoBootId`]).
    boot_known: bool,
    /// Between a restore's begin and end.
    restoring: bool,
    /// With a key: the session has attested this boot ([`Command::Attest`]).
    attested: bool,
}

/// Host links (signers) whose timestamps the device keeps.
pub const SIGN_LINKS: usize = 4;
/// The device's own link id in the signatures of its replies.
pub const DEVICE_LINK: u8 = 0;

/// The link handler, queueing up to `E` events between replies (the firmware's
/// [`EVENT_QUEUE`]; a host ground station with more flights may want more). `const fn new`,
/// so it can live in a static next to the supervisor.
#[derive(Clone, Debug)]
pub struct Link<const E: usize = EVENT_QUEUE> {
    rx: FrameReader<MAX_FRAME>,
    session: Session<E>,
}

impl<const E: usize> Default for Link<E> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const E: usize> Link<E> {
    /// RAM taken, bytes.
    pub const BYTES: usize = core::mem::size_of::<Self>();

    /// A link with no session, frames unsigned.
    pub const fn new() -> Self {
        Self::with_key(None)
    }

    /// A link with no session; with a key, one that accepts only frames signed with it
    /// (refusing others with an error and changing nothing) and signs its replies.
    pub const fn with_key(key: Option<Key>) -> Self {
        Self {
            rx: FrameReader::new(),
            session: Session {
                cost: Cost {
                    execute: 0,
                    frame: 0,
                    check: 0,
                    sign: 0,
                },
                seq: 0,
                open: false,
                last_req: None,
                cache: Deque::new(),
                events: EventQueue {
                    q: Deque::new(),
                    lost: 0,
                },
                stats: LinkStats {
                    frames_ok: 0,
                    frames_bad: 0,
                    retries: 0,
                    tx_dropped: 0,
                },
                key,
                replay: Replay::new(),
                sent_ts: 0,
                boot: 0,
                boot_known: false,
                restoring: false,
                attested: false,
                stack_probe: None,
            },
        }
    }

    /// Provisions (or removes) the signing key, as [`Link::with_key`] does; for a link in a
    /// zeroed static, which a key would otherwise move from `.bss` to flash. Forgets the
    /// timestamps seen: call it before the first frame.
    pub fn set_key(&mut self, key: Option<Key>) {
        self.session.key = key;
        self.session.replay = Replay::new();
        self.session.sent_ts = 0;
    }

    /// Sets this boot's identifier, sent in every frame and the hello: call it at start-up
    /// with a value no earlier boot had (a random number, or a counter kept in flash), so
    /// that a host sees the restart and restores what the device lost. A signed session
    /// attests it ([`Command::Attest`]): it is what keeps frames recorded on one boot from
    /// being obeyed on the next.
    pub fn set_boot(&mut self, boot: u32) {
        self.session.boot = boot;
        self.session.boot_known = true;
    }

    /// Says this boot has no identifier the board can vouch for (no entropy source, no
    /// seed): the boot reported is 0, and with a key every signed frame that passes the
    /// signature checks is refused [`LinkError::NoBootId`], since a session recorded now
    /// could be replayed after the next boot. A link that was never given a boot is in this
    /// state too.
    pub fn set_no_boot_id(&mut self) {
        self.session.boot = 0;
        self.session.boot_known = false;
    }

    /// Gives the board's measure of its stack, the bytes used at most since the boot, which
    /// [`Command::Status`] reports ([`StatusInfo::stack_peak`]; 0 without it).
    pub fn set_stack_probe(&mut self, probe: fn() -> u32) {
        self.session.stack_probe = Some(probe);
    }

    /// This boot's identifier.
    pub fn boot(&self) -> u32 {
        self.session.boot
    }

    /// Counters.
    pub fn stats(&self) -> LinkStats {
        self.session.stats
    }

    /// Events waiting for a reply.
    pub fn pending_events(&self) -> usize {
        self.session.events.q.len()
    }

    /// Takes received bytes; answers every frame they complete through `tx`.
    pub fn receive<Sup: Station>(
        &mut self,
        sup: &mut Sup,
        g: &GraphView<'_>,
        bytes: &[u8],
        tx: &mut impl Tx,
    ) {
        self.receive_timed(sup, g, bytes, tx, &mut || 0);
    }

    /// [`Link::receive`] with a clock (any monotonic counter, wrapping): the cost of each
    /// command is measured with it and answered by [`Command::Cost`].
    pub fn receive_timed<Sup: Station>(
        &mut self,
        sup: &mut Sup,
        g: &GraphView<'_>,
        bytes: &[u8],
        tx: &mut impl Tx,
        clock: &mut dyn FnMut() -> u32,
    ) {
        let session = &mut self.session;
        self.rx
            .feed(bytes, |frame| session.handle(frame, sup, g, tx, clock));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn memory_is_as_documented() {
        // Receive buffer + 4 cached replies of up to MAX_PAYLOAD + 128 queued events + the
        // signing state (key, last timestamps of the host links, its own) + the board's
        // stack probe.
        let event = core::mem::size_of::<Event>();
        let signing = core::mem::size_of::<Option<Key>>()
            + core::mem::size_of::<Replay<SIGN_LINKS>>()
            + core::mem::size_of::<u64>();
        std::println!(
            "Link::BYTES = {}, Event = {event} B, signing {signing} B",
            <Link>::BYTES
        );
        assert!(
            <Link>::BYTES
                <= MAX_FRAME
                    + REPLY_CACHE * (MAX_PAYLOAD + 16)
                    + EVENT_QUEUE * event
                    + signing
                    + core::mem::size_of::<Option<fn() -> u32>>()
                    + 128
        );
        // The host figure, pinned so a change shows up here and in docs/trust.md.
        assert_eq!(<Link>::BYTES, 17_272);
    }
}
