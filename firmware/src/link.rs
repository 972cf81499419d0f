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
    Standing, Supervisor,
};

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

/// Session state, apart from the receive buffer so both can be borrowed at once.
#[derive(Clone, Debug)]
struct Session<const E: usize> {
    /// Cost of the last command other than `Cost`: (execute, whole frame, checking its
    /// signature, signing the reply).
    cost: (u32, u32, u32, u32),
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
                cost: (0, 0, 0, 0),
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
    pub fn receive<
        const S: usize,
        const F: usize,
        const P: usize,
        const Q: usize,
        const W: usize,
        const T: usize,
        const C: usize,
        const L: usize,
    >(
        &mut self,
        sup: &mut Supervisor<S, F, P, Q, W, T, C, L>,
        g: &GraphView<'_>,
        bytes: &[u8],
        tx: &mut impl Tx,
    ) {
        self.receive_timed(sup, g, bytes, tx, &mut || 0);
    }

    /// [`Link::receive`] with a clock (any monotonic counter, wrapping): the cost of each
    /// command is measured with it and answered by [`Command::Cost`].
    pub fn receive_timed<
        const S: usize,
        const F: usize,
        const P: usize,
        const Q: usize,
        const W: usize,
        const T: usize,
        const C: usize,
        const L: usize,
    >(
        &mut self,
        sup: &mut Supervisor<S, F, P, Q, W, T, C, L>,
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

impl<const E: usize> Session<E> {
    fn handle<
        const S: usize,
        const F: usize,
        const P: usize,
        const Q: usize,
        const W: usize,
        const T: usize,
        const C: usize,
        const L: usize,
    >(
        &mut self,
        frame: Result<Frame<'_>, FrameError>,
        sup: &mut Supervisor<S, F, P, Q, W, T, C, L>,
        g: &GraphView<'_>,
        tx: &mut impl Tx,
        clock: &mut dyn FnMut() -> u32,
    ) {
        let t0 = clock();
        let frame = match frame {
            Ok(f) => f,
            Err(e) => return self.refuse(None, e.into(), tx),
        };
        let signed = match (&self.key, &frame.signature) {
            (None, None) => Ok(()),
            (None, Some(_)) => Err(SignError::NoKey),
            (Some(_), None) => Err(SignError::Unsigned),
            (Some(k), Some(sig)) => verify(k, frame.body, sig, &mut self.replay),
        };
        let checked = clock().wrapping_sub(t0);
        let payload = frame.payload;
        if let Err(e) = signed {
            return self.refuse(request_id_of(payload), e.into(), tx);
        }
        if self.key.is_some() && !self.boot_known {
            return self.refuse(request_id_of(payload), LinkError::NoBootId, tx);
        }
        let Some(hf) = from_payload::<HostFrame>(payload) else {
            return self.refuse(request_id_of(payload), LinkError::BadMessage, tx);
        };
        let req_id = hf.req_id;
        let cmd_crc = CRC32.checksum(after_seq(payload).unwrap_or(payload));
        if let Command::Hello = hf.cmd {
            // Always executed (it only opens a session), never answered from the cache: a
            // new host may reuse request ids of the previous one.
            self.open = true;
            self.attested = false;
            self.cache.clear();
            self.last_req = None;
        } else if !self.open {
            return self.refuse(Some(req_id), LinkError::NoSession, tx);
        } else if let Some(c) = self.cache.iter().find(|c| c.req_id == req_id) {
            if c.cmd_crc != cmd_crc {
                return self.refuse(Some(req_id), LinkError::RequestIdReused, tx);
            }
            let msg = c.msg.clone();
            self.stats.frames_ok = self.stats.frames_ok.wrapping_add(1);
            self.stats.retries = self.stats.retries.wrapping_add(1);
            return self.send(&msg, tx);
        } else if self.last_req.is_some_and(|last| req_id <= last) {
            return self.refuse(Some(req_id), LinkError::StaleRequest, tx);
        } else if self.key.is_some() && !self.attested {
            // A signed session proves it is this boot's before anything else: the device
            // forgot the timestamps it had seen when it restarted, so frames recorded before
            // would pass the replay check.
            match hf.cmd {
                Command::Attest { boot } if boot == self.boot => self.attested = true,
                _ => return self.refuse(Some(req_id), LinkError::Unattested, tx),
            }
        }
        self.stats.frames_ok = self.stats.frames_ok.wrapping_add(1);
        let measured = !matches!(hf.cmd, Command::Cost);
        let t1 = clock();
        let reply = self.execute(hf.cmd, sup, g);
        let t2 = clock();
        let mut events = Vec::new();
        while events.len() < MAX_EVENTS {
            let Some(e) = self.events.q.pop_front() else {
                break;
            };
            // Cannot fail: the loop stops at capacity.
            let _ = events.push(wire_event(e));
        }
        let msg = DeviceMsg::Reply {
            req_id,
            reply,
            events,
            pending: self.events.q.len() as u16,
            boot: self.boot,
        };
        // Into a vector, not a zeroed buffer of the largest payload (about 1 000
        // instructions a frame); borrowed by the encoder, never moved (a move copies it whole).
        let mut payload: Vec<u8, MAX_PAYLOAD> = Vec::new();
        if to_payload_vec(&msg, &mut payload).is_err() {
            return self.refuse(Some(req_id), LinkError::Capacity, tx);
        }
        self.last_req = Some(req_id);
        let signing = self.send_timed(&payload, tx, clock);
        if self.cache.is_full() {
            self.cache.pop_front();
        }
        // Cannot fail: one slot was just made.
        let _ = self.cache.push_back(Cached {
            req_id,
            cmd_crc,
            msg: payload,
        });
        if measured {
            let (check, sign) = if self.key.is_some() {
                (checked, signing)
            } else {
                (0, 0)
            };
            self.cost = (t2.wrapping_sub(t1), clock().wrapping_sub(t0), check, sign);
        }
    }

    fn refuse(&mut self, req_id: Option<u32>, error: LinkError, tx: &mut impl Tx) {
        self.stats.frames_bad = self.stats.frames_bad.wrapping_add(1);
        // Encoded as replies are (one serialiser of `DeviceMsg` in the binary, not two).
        let mut buf: Vec<u8, MAX_PAYLOAD> = Vec::new();
        if to_payload_vec(&DeviceMsg::Error { req_id, error }, &mut buf).is_ok() {
            self.send(&buf, tx);
        }
    }

    /// Sends a message after a fresh sequence number.
    fn send(&mut self, msg: &[u8], tx: &mut impl Tx) {
        self.send_timed(msg, tx, &mut || 0);
    }

    /// [`Session::send`]; returns what signing it took by `clock`. Not inlined: one copy
    /// of the framing and signing for every caller (the signing's flash, measured).
    #[inline(never)]
    fn send_timed(&mut self, msg: &[u8], tx: &mut impl Tx, clock: &mut dyn FnMut() -> u32) -> u32 {
        let mut head = [0u8; 5];
        let Ok(n) = to_payload(&self.seq, &mut head) else {
            return 0;
        };
        self.seq = self.seq.wrapping_add(1);
        let parts = [head.get(..n).unwrap_or(&[]), msg];
        // Only the bytes this frame can take are zeroed, not a whole largest frame.
        let mut out: Vec<u8, MAX_FRAME> = Vec::new();
        let len = parts.iter().map(|p| p.len()).sum();
        let need = frame_len_max(len, self.key.is_some()).min(MAX_FRAME);
        if out.resize(need, 0).is_err() {
            self.stats.tx_dropped = self.stats.tx_dropped.wrapping_add(1);
            return 0;
        }
        // A reply's timestamp is newer than its last and than any the host sent (the
        // device has no clock of its own: MAVLink's rule for such a system).
        let t = clock();
        let sig = self.key.as_ref().map(|k| {
            self.sent_ts = (self.sent_ts + 1).max(self.replay.newest() + 1);
            signature(k, &parts, DEVICE_LINK, self.sent_ts)
        });
        let signing = clock().wrapping_sub(t);
        let sent = frame_parts_with(&parts, sig.as_ref(), &mut out)
            .ok()
            .and_then(|len| out.get(..len))
            .map(|frame| tx.send(frame));
        if sent != Some(Ok(())) {
            self.stats.tx_dropped = self.stats.tx_dropped.wrapping_add(1);
        }
        signing
    }

    /// A restore step ([`Command::Restore`]).
    fn restore<
        const S: usize,
        const F: usize,
        const P: usize,
        const Q: usize,
        const W: usize,
        const T: usize,
        const C: usize,
        const L: usize,
    >(
        &mut self,
        step: Restore,
        sup: &mut Supervisor<S, F, P, Q, W, T, C, L>,
        g: &GraphView<'_>,
    ) -> Reply {
        let r = match step {
            Restore::Begin { k } => {
                // A restore that started over (the host restarted during it) begins afresh:
                // everything it put back came from the host, and nothing else happened.
                if self.restoring && sup.attach(g).is_err() {
                    return Reply::Refused(Refusal::Internal);
                }
                sup.restore_clock(k).map(|()| self.restoring = true)
            }
            _ if !self.restoring => {
                return Reply::Refused(Refusal::Restore(RestoreError::NotRestoring))
            }
            Restore::Flight(f) => {
                let st = Standing {
                    t_alloc: f.t_alloc,
                    t_max: f.t_max,
                    t_check: f.t_check,
                    completed: f.completed,
                    released: f.released,
                    reported_m: f.reported_m,
                    done: f.done,
                    overdue: f.overdue,
                    conformance: match f.conformance {
                        WireConformance::Conforming => Conformance::Conforming,
                        WireConformance::Nonconforming => Conformance::Nonconforming,
                        WireConformance::Contingent => Conformance::Contingent,
                    },
                    conflict: f.conflict,
                };
                let req = request_of(&f.request);
                sup.restore_flight(g, usize::from(f.slot), req, (&f.path, f.len), st)
            }
            Restore::Path { uas, segments } => sup.restore_path(g, uas, &segments),
            Restore::Windows { uas, windows } => sup.restore_windows(
                uas,
                windows
                    .iter()
                    .map(|w| (u32::from(w.after), u32::from(w.ticks))),
            ),
            Restore::Waiting(r) => sup.restore_waiting(request_of(&r)),
            Restore::End if !sup.restore_complete() => {
                Err(crate::supervisor::RestoreError::Incomplete)
            }
            Restore::End => {
                self.restoring = false;
                Ok(())
            }
        };
        match r {
            Ok(()) => Reply::Ack,
            Err(e) => Reply::Refused(Refusal::Restore(restore_error(e))),
        }
    }

    fn execute<
        const S: usize,
        const F: usize,
        const P: usize,
        const Q: usize,
        const W: usize,
        const T: usize,
        const C: usize,
        const L: usize,
    >(
        &mut self,
        cmd: Command,
        sup: &mut Supervisor<S, F, P, Q, W, T, C, L>,
        g: &GraphView<'_>,
    ) -> Reply {
        let ack = |r: Result<(), CommandError>| match r {
            Ok(()) => Reply::Ack,
            Err(e) => Reply::Refused(refusal(e)),
        };
        // While restoring, only closures change state (they are part of the restore).
        if self.restoring && cmd.changes_state() && !matches!(cmd, Command::Close(_)) {
            return Reply::Refused(Refusal::Restore(RestoreError::Restoring));
        }
        let out = &mut self.events;
        match cmd {
            Command::Restore(step) => self.restore(step, sup, g),
            Command::Attest { .. } => Reply::Ack,
            Command::Hello => Reply::Hello(HelloInfo {
                protocol: PROTOCOL_VERSION,
                firmware: FIRMWARE_VERSION,
                graph_format: FORMAT_VERSION,
                graph_crc: g.header().crc,
                city_hash: g.header().city_hash,
                segments: g.segment_count(),
                n_t: sup.config().n_t,
                alpha: sup.config().alpha,
                max_wait: sup.config().no_path.max_wait(),
                capacity: Capacity {
                    segments: S as u32,
                    flights: F as u16,
                    path: P.min(MAX_PATH) as u16,
                    queue: Q as u16,
                    events: E as u16,
                },
                time: time_info(sup.config()),
                boot: self.boot,
                fresh: sup.is_fresh() && !self.restoring,
            }),
            Command::Submit {
                uas,
                start,
                goal,
                submitted,
                speed_cm_s,
                fixed_wing,
            } => {
                let (Some(start), Some(goal)) = (start.segment(g), goal.segment(g)) else {
                    return Reply::Rejected(RejectReason::NoSuchSegment);
                };
                let req = request_of(&RestoredRequest {
                    uas,
                    start,
                    goal,
                    submitted,
                    speed_cm_s,
                    fixed_wing,
                });
                match sup.submit(g, req) {
                    Ok(RequestReply::Allocated { t_max, t_check, .. }) => Reply::Allocated {
                        path: sup
                            .flight(uas)
                            .map(|f| wire_path(sup.path(f)))
                            .unwrap_or_default(),
                        t_max,
                        t_check,
                        windows: wire_windows(sup, uas),
                    },
                    Ok(RequestReply::Queued) => Reply::Queued,
                    Ok(RequestReply::Rejected(r)) => Reply::Rejected(reject_reason(r)),
                    Err(e) => Reply::Refused(refusal(e)),
                }
            }
            Command::Progress { uas, completed } => ack(sup.progress(uas, completed)),
            Command::ProgressAt { uas, segment } => ack(sup.progress_at(uas, segment)),
            Command::Arrived { uas } => ack(sup.arrived(uas)),
            Command::Cancel { uas } => ack(sup.cancel(uas)),
            Command::Close(Area::Segments(ids)) => area(sup.close(&ids, out)),
            Command::Reopen(Area::Segments(ids)) => area(sup.reopen(&ids, out)),
            Command::Close(Area::Box { min, max }) => area(sup.close_box(g, min, max, out)),
            Command::Reopen(Area::Box { min, max }) => area(sup.reopen_box(g, min, max, out)),
            Command::Tick { k } => match sup.step(g, k, out) {
                Ok(r) => Reply::Stepped {
                    released: r.released,
                    segments_released: r.segments_released,
                    served: r.served,
                },
                Err(e) => Reply::Refused(refusal(e)),
            },
            Command::Status => {
                let (reserved, closed) = sup.occupancy();
                Reply::Status(StatusInfo {
                    k: sup.now(),
                    flights: sup.flights().count() as u16,
                    waiting: sup.waiting().count() as u16,
                    reserved,
                    closed,
                    lost_events: self.events.lost,
                    frames_ok: self.stats.frames_ok,
                    frames_bad: self.stats.frames_bad,
                    stack_peak: self.stack_probe.map_or(0, |f| f()),
                })
            }
            Command::GetFlight { uas } => {
                if let Some(f) = sup.flight(uas) {
                    let slot = sup.slot_of_uas(uas).map_or(u16::MAX, |s| s as u16);
                    Reply::Flight(flight_info(f, sup.path(f), sup.now(), slot))
                } else if let Some(r) = sup.waiting().find(|r| r.uas == uas) {
                    Reply::Flight(FlightInfo {
                        uas,
                        state: FlightState::Waiting,
                        start: r.start,
                        goal: r.goal,
                        submitted: r.submitted,
                        t_alloc: 0,
                        t_max: 0,
                        t_check: 0,
                        completed: 0,
                        released: 0,
                        path: Vec::new(),
                        speed_cm_s: r.speed_cm_s,
                        reported_m: 0.0,
                        conformance: WireConformance::Conforming,
                        slot: u16::MAX,
                        fixed_wing: !r.airframe.hovers(),
                        overdue: false,
                        conflict: false,
                    })
                } else {
                    Reply::Refused(Refusal::UnknownFlight)
                }
            }
            Command::Poll => Reply::Ack,
            Command::Cost => Reply::Cost {
                execute: self.cost.0,
                frame: self.cost.1,
                check: self.cost.2,
                sign: self.cost.3,
            },
            Command::Version => Reply::Version(VersionInfo {
                protocol: PROTOCOL_VERSION,
                firmware: FIRMWARE_VERSION,
                graph_format: FORMAT_VERSION,
            }),
            Command::ProgressM { uas, metres } => ack(sup.progress_m(g, uas, metres)),
            Command::Schedule { uas } => match sup.flight(uas) {
                Some(f) => Reply::Schedule(schedule(g, f, sup)),
                None => Reply::Refused(Refusal::UnknownFlight),
            },
        }
    }
}

fn area(r: Result<crate::supervisor::AreaReport, CommandError>) -> Reply {
    match r {
        Ok(a) => Reply::Area { changed: a.changed },
        Err(e) => Reply::Refused(refusal(e)),
    }
}

fn wire_path(path: &[Seg]) -> Vec<u16, MAX_PATH> {
    collect_at_most(path.iter().copied())
}

/// The first `N` items into a `Vec` (heapless's `collect` panics past its capacity).
fn collect_at_most<T, const N: usize>(items: impl Iterator<Item = T>) -> Vec<T, N> {
    let mut v = Vec::new();
    for x in items.take(N) {
        // Cannot fail: at most `N` pushed.
        let _ = v.push(x);
    }
    v
}

/// The windows of `uas`'s flight as the wire carries them (the supervisor refuses a plan
/// whose gaps or lengths do not fit a `u16` of ticks).
fn wire_windows<
    const S: usize,
    const F: usize,
    const P: usize,
    const Q: usize,
    const W: usize,
    const T: usize,
    const C: usize,
    const L: usize,
>(
    sup: &Supervisor<S, F, P, Q, W, T, C, L>,
    uas: u32,
) -> Vec<WireWindow, MAX_PATH> {
    let Some(f) = sup.flight(uas) else {
        return Vec::new();
    };
    if !matches!(sup.config().reservation, Reservation::TimeWindows { .. }) {
        return Vec::new();
    }
    let mut prev = sup.ticks(f.t_alloc);
    // A window that has left the pool (passed) is sent empty, at the previous start.
    collect_at_most(
        (0..usize::from(f.path_len())).map(|i| match sup.window_of(uas, i) {
            Some((_, start, end)) => {
                let w = WireWindow {
                    after: u16::try_from(start.saturating_sub(prev)).unwrap_or(u16::MAX),
                    ticks: u16::try_from(end.saturating_sub(start)).unwrap_or(u16::MAX),
                };
                prev = start;
                w
            }
            None => WireWindow { after: 0, ticks: 0 },
        }),
    )
}

fn flight_info(f: &Flight, path: &[Seg], now: u32, slot: u16) -> FlightInfo {
    let state = if f.done() {
        FlightState::Done
    } else if f.overdue() || now >= f.t_check {
        FlightState::Overdue
    } else {
        FlightState::Flying
    };
    FlightInfo {
        uas: f.request.uas,
        state,
        start: f.request.start,
        goal: f.request.goal,
        submitted: f.request.submitted,
        t_alloc: f.t_alloc,
        t_max: f.t_max,
        t_check: f.t_check,
        completed: f.completed,
        released: f.released,
        path: wire_path(path),
        speed_cm_s: f.speed_cm_s,
        reported_m: f.reported_m,
        conformance: match f.conformance() {
            Conformance::Conforming => WireConformance::Conforming,
            Conformance::Nonconforming => WireConformance::Nonconforming,
            Conformance::Contingent => WireConformance::Contingent,
        },
        slot,
        fixed_wing: !f.request.airframe.hovers(),
        overdue: f.overdue(),
        conflict: f.conflict(),
    }
}

/// The supervisor's request for the wire's (a submit's fields, once its endpoints are
/// segments, or a restored one).
fn request_of(r: &RestoredRequest) -> Request {
    Request {
        uas: r.uas,
        start: r.start,
        goal: r.goal,
        submitted: r.submitted,
        speed_cm_s: r.speed_cm_s,
        airframe: if r.fixed_wing {
            Airframe::FIXED_WING
        } else {
            Airframe::MULTIROTOR
        },
    }
}

fn restore_error(e: crate::supervisor::RestoreError) -> RestoreError {
    use crate::supervisor::RestoreError as E;
    match e {
        E::NotFresh => RestoreError::NotFresh,
        E::SlotTaken(slot) => RestoreError::SlotTaken {
            slot: u16::try_from(slot).unwrap_or(u16::MAX),
        },
        E::Duplicate => RestoreError::Duplicate,
        E::BadPath => RestoreError::BadPath,
        E::BadField => RestoreError::BadField,
        E::Held { segment, by } => RestoreError::Held {
            segment: u32::from(segment),
            by,
        },
        E::QueueFull => RestoreError::QueueFull,
        E::PoolFull { needed, free } => RestoreError::PoolFull {
            needed: u16::try_from(needed).unwrap_or(u16::MAX),
            free: u16::try_from(free).unwrap_or(u16::MAX),
        },
        E::Incomplete => RestoreError::Incomplete,
        E::PathsFull => RestoreError::PathsFull,
    }
}

fn time_info(c: &crate::supervisor::Config) -> TimeInfo {
    TimeInfo {
        motion: match c.motion {
            Motion::Paper => WireMotion::Paper,
            Motion::Physical => WireMotion::Physical,
        },
        dt_ms: c.dt_ms,
        max_speed_cm_s: c.max_speed_cm_s,
        nonconforming_after_s: c.nonconforming_after_s,
        contingent_after_s: c.contingent_after_s,
        reservation: match c.reservation {
            Reservation::WholePath => WireReservation::WholePath,
            Reservation::TimeWindows {
                tick_ms,
                headway_ticks,
            } => WireReservation::TimeWindows {
                tick_ms,
                headway_ticks,
            },
        },
    }
}

/// When the device expects flight `f` in each segment of its path.
fn schedule<
    const S: usize,
    const F: usize,
    const P: usize,
    const Q: usize,
    const W: usize,
    const T: usize,
    const C: usize,
    const L: usize,
>(
    g: &GraphView<'_>,
    f: &Flight,
    sup: &Supervisor<S, F, P, Q, W, T, C, L>,
) -> ScheduleInfo {
    let c = sup.config();
    let path = sup.path(f);
    let path = path.get(..MAX_PATH.min(path.len())).unwrap_or(&[]);
    let entry = match (c.motion, c.reservation) {
        // Reserving in time: the step each window starts in (rounded down).
        (_, Reservation::TimeWindows { .. }) => {
            let (from, per_step) = (sup.ticks(f.t_alloc), sup.ticks(1).max(1));
            collect_at_most((0..path.len()).map(|i| {
                let start = sup.window_of(f.request.uas, i).map_or(0, |w| w.1);
                u16::try_from(start.saturating_sub(from) / per_step).unwrap_or(u16::MAX)
            }))
        }
        // One segment a step.
        (Motion::Paper, _) => collect_at_most((0..path.len()).map(|i| i as u16)),
        (Motion::Physical, _) => collect_at_most(
            motion::entry_steps(
                g,
                path,
                f.speed_cm_s as f32 / 100.0,
                c.dt_ms as f32 / 1000.0,
            )
            .map(|t| u16::try_from(t).unwrap_or(u16::MAX)),
        ),
    };
    ScheduleInfo {
        uas: f.request.uas,
        t_alloc: f.t_alloc,
        entry,
        windows: wire_windows(sup, f.request.uas),
    }
}

fn wire_event(e: Event) -> WireEvent {
    match e {
        Event::Allocated {
            uas,
            t_alloc,
            t_max,
            t_check,
        } => WireEvent::Allocated {
            uas,
            t_alloc,
            t_max,
            t_check,
        },
        Event::Rejected { uas, reason } => WireEvent::Rejected {
            uas,
            reason: reject_reason(reason),
        },
        Event::Released {
            uas,
            from,
            segments,
        } => WireEvent::Released {
            uas,
            from,
            count: segments,
        },
        Event::Overdue { uas, t_check } => WireEvent::Overdue { uas, t_check },
        Event::PathBlocked { uas, segment } => WireEvent::PathBlocked { uas, segment },
        Event::Nonconforming { uas, late_s } => WireEvent::Nonconforming { uas, late_s },
        Event::Contingent { uas, late_s } => WireEvent::Contingent { uas, late_s },
        Event::Conforming { uas } => WireEvent::Conforming { uas },
        Event::Retimed { uas, from, ticks } => WireEvent::Retimed { uas, from, ticks },
        Event::Conflict { uas, segment, with } => WireEvent::Conflict { uas, segment, with },
    }
}

fn reject_reason(r: Rejected) -> RejectReason {
    match r {
        Rejected::FlightsFull => RejectReason::FlightsFull,
        Rejected::QueueFull => RejectReason::QueueFull,
        Rejected::DuplicateUas => RejectReason::DuplicateUas,
        Rejected::SubmittedInFuture => RejectReason::SubmittedInFuture,
        Rejected::NoPath => RejectReason::NoPath,
        Rejected::SpeedAboveMax => RejectReason::SpeedAboveMax,
        Rejected::Search(e) => match e {
            SearchError::NotASegment(_) => RejectReason::NoSuchSegment,
            SearchError::Inaccessible(_) => RejectReason::Closed,
            SearchError::DifferentComponents => RejectReason::Unreachable,
            SearchError::NoPath => RejectReason::NoPath,
            SearchError::PathTooLong { .. } => RejectReason::PathTooLong,
            SearchError::BudgetExhausted { .. } => RejectReason::BudgetExhausted,
            SearchError::GraphTooLarge { .. } => RejectReason::GraphTooLarge,
            // The search's memory, as the planner's states are reserving in time.
            SearchError::ScratchFull { .. } => RejectReason::PlannerFull,
        },
        Rejected::Plan(e) => match e {
            SippError::NotASegment => RejectReason::NoSuchSegment,
            SippError::NoPlan => RejectReason::NoPath,
            SippError::StatesFull => RejectReason::PlannerFull,
            SippError::BudgetExhausted => RejectReason::BudgetExhausted,
            SippError::PathTooLong => RejectReason::PathTooLong,
            // The speed is a request's cm/s or the configured maximum, which attach checked
            // to be above 0: a step's distance is positive.
            SippError::BadSpeed => RejectReason::SpeedAboveMax,
        },
        Rejected::WindowsFull => RejectReason::WindowsFull,
        Rejected::PathsFull => RejectReason::PathsFull,
    }
}

fn refusal(e: CommandError) -> Refusal {
    match e {
        CommandError::UnknownFlight => Refusal::UnknownFlight,
        CommandError::NotFlying => Refusal::NotFlying,
        CommandError::Backwards { completed } => Refusal::Backwards { completed },
        CommandError::BeyondPath { len } => Refusal::BeyondPath { len },
        CommandError::NotASegment(s) => Refusal::NotASegment(s),
        CommandError::NotOnPath(s) => Refusal::NotOnPath(s),
        CommandError::TimeWentBackwards { now } => Refusal::TimeWentBackwards { now },
        CommandError::BadBox => Refusal::BadBox,
        CommandError::ClosureLimit(s) => Refusal::ClosureLimit(s),
        CommandError::SkipsReleaseStep { next } => Refusal::SkipsReleaseStep { next },
        CommandError::BadDistance => Refusal::BadDistance,
        // The link always passes the graph it attached: another one is a firmware bug.
        CommandError::WrongGraph => Refusal::Internal,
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
