//! A typed client: one command at a time, retransmitted under the same request id until its
//! reply arrives, so a lossy link never makes the device execute a command twice.

use std::io;
use std::time::{Duration, Instant};

use skyroad_shared::frame::{encode_signed, from_payload, FrameError, FrameReader, MAX_FRAME};
use skyroad_shared::protocol::{
    Command, DeviceFrame, DeviceMsg, FlightState, HelloInfo, HostFrame, LinkError, Refusal, Reply,
    ReplyKind, ScheduleInfo, WireEvent, PROTOCOL_VERSION,
};
use skyroad_shared::sign::{verify, Key, Replay};

use super::journal::{Journal, JournalError, Record};
use super::Transport;

/// After a damaged frame, how long the line must stay quiet before the retransmission.
const GARBLED_WAIT: Duration = Duration::from_millis(20);

/// A reply with the events that came with it (and with the polls it took to drain them).
#[derive(Clone, Debug, PartialEq)]
pub struct Answer {
    /// The reply.
    pub reply: Reply,
    /// Events, oldest first.
    pub events: Vec<WireEvent>,
}

/// Why a command got no reply.
#[derive(Debug, thiserror::Error)]
pub enum ClientError {
    /// The transport failed.
    #[error("link: {0}")]
    Io(#[from] io::Error),
    /// No reply after every attempt.
    #[error("no reply after {attempts} attempts in {waited:.1?} (at most {timeout:?} each){}", if *.received > 0 { format!("; {} bytes arrived but held no reply (wrong baud rate or not a ground station?)", .received) } else { String::new() })]
    Timeout {
        /// Attempts made.
        attempts: u32,
        /// Longest wait per attempt.
        timeout: Duration,
        /// Time spent on the command.
        waited: Duration,
        /// Bytes that arrived meanwhile.
        received: u64,
    },
    /// The device refused the frame for a reason a retry cannot fix.
    #[error("ground station: {0}")]
    Device(LinkError),
    /// The command does not fit in a frame.
    #[error("command too large for a frame")]
    TooLarge,
    /// The device's frames carry another protocol version (intact frames: their CRC
    /// matches), or the device refused ours for that reason.
    #[error("the device speaks protocol {device}, this host speaks protocol {PROTOCOL_VERSION}")]
    VersionSkew {
        /// The device's protocol version.
        device: u8,
    },
    /// The device restarted and lost its state, and this client keeps no journal to restore
    /// it from ([`Client::with_journal`]).
    #[error("the ground station restarted (boot {boot:#010x}) and lost its state: run with a journal (--journal FILE) to restore it")]
    Restarted {
        /// Its new boot identifier.
        boot: u32,
    },
    /// The journal could not be read or written.
    #[error("journal: {0}")]
    Journal(#[from] JournalError),
    /// The device refused to take back the journal's state.
    #[error("restoring the ground station (boot {boot:#010x}): {step} refused: {refusal}")]
    RestoreRefused {
        /// Its boot identifier.
        boot: u32,
        /// The restore step.
        step: String,
        /// Why.
        refusal: skyroad_shared::protocol::Refusal,
    },
    /// The journal is of a ground station reserving otherwise than this one.
    #[error("the journal holds a ground station that reserves {journal}, and this one reserves {device}: use the journal of this ground station (or run it with the journal's policy)")]
    PolicyMismatch {
        /// The journal's policy.
        journal: &'static str,
        /// The device's.
        device: &'static str,
    },
    /// The device holds state the journal does not know (another boot, not fresh).
    #[error("the ground station (boot {boot:#010x}) holds state this journal does not know (it was written with boot {journal:#010x}): use the journal of this ground station")]
    ForeignState {
        /// The device's boot.
        boot: u32,
        /// The journal's last boot.
        journal: u32,
    },
    /// The device answered with a reply the command cannot get ([`Command::replies`]).
    #[error("the device answered {command} with {got:?}, expected one of {expected:?}")]
    UnexpectedReply {
        /// The command's name.
        command: &'static str,
        /// What came.
        got: ReplyKind,
        /// What the protocol table allows.
        expected: &'static [ReplyKind],
    },
}

/// Counters.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ClientStats {
    /// Commands completed.
    pub commands: u64,
    /// Frames sent, retries included.
    pub frames_sent: u64,
    /// Retransmissions.
    pub retransmissions: u64,
    /// Bytes sent.
    pub bytes_sent: u64,
    /// Bytes received.
    pub bytes_received: u64,
    /// Frames received that could not be read (corrupted on the way back).
    pub bad_frames: u64,
}

/// What one command cost the device (`Command::Cost` after it), with what it did.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub struct CostSample {
    /// Variant of the command.
    pub command: &'static str,
    /// A submit answered with a path.
    pub allocated: bool,
    /// A tick that was a release step.
    pub released: bool,
    /// Executing it, device clock units.
    pub execute: u32,
    /// The whole frame, device clock units.
    pub frame: u32,
    /// Of `frame`, checking the request's signature (0 unsigned).
    pub check: u32,
    /// Of `frame`, signing the reply (0 unsigned).
    pub sign: u32,
}

/// The client over a transport.
pub struct Client<T> {
    /// After each command, ask the device what it cost and keep the sample.
    pub profile: bool,
    costs: Vec<CostSample>,
    t: T,
    seq: u32,
    next_req: u32,
    rx: FrameReader<MAX_FRAME>,
    /// Wait for a reply before retransmitting (ignored by synchronous transports).
    pub timeout: Duration,
    /// Attempts per command before giving up.
    pub max_attempts: u32,
    stats: ClientStats,
    /// Signing: the key, this host's link id, and the device's last reply timestamp.
    signing: Option<Signing>,
    /// What the device accepted, to restore it after a restart.
    journal: Option<Journal>,
    /// The boot of the open session, and of the last frame read.
    session_boot: Option<u32>,
    last_boot: Option<u32>,
    /// Restarts seen and restored.
    restores: u32,
}

/// A client's signing state.
struct Signing {
    key: Key,
    link: u8,
    last_sent: u64,
    replies: Replay<1>,
}

/// Now in MAVLink's signing units: 10 microseconds since 2015-01-01 UTC.
fn mavlink_timestamp() -> u64 {
    const EPOCH_2015: u64 = 1_420_070_400;
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| {
            (d.as_secs().saturating_sub(EPOCH_2015)) * 100_000 + u64::from(d.subsec_micros() / 10)
        })
}

impl<T: Transport> Client<T> {
    /// A client with a 200 ms timeout and 20 attempts (enough for a UART; the simulated link
    /// sets more, as its fault rates are harsh).
    pub fn new(t: T) -> Self {
        let max_attempts = if t.synchronous() { 100_000 } else { 20 };
        Self {
            profile: false,
            costs: Vec::new(),
            t,
            seq: 0,
            next_req: 1,
            rx: FrameReader::new(),
            timeout: Duration::from_millis(200),
            max_attempts,
            stats: ClientStats::default(),
            signing: None,
            journal: None,
            session_boot: None,
            last_boot: None,
            restores: 0,
        }
    }

    /// Journals every command the device accepts that changes its state
    /// ([`super::journal`]), and when the device restarts (a new boot), restores its state
    /// from the journal before anything else, then sends the command again.
    pub fn with_journal(mut self, journal: Journal) -> Self {
        self.journal = Some(journal);
        self
    }

    /// The journal, if any.
    pub fn journal(&self) -> Option<&Journal> {
        self.journal.as_ref()
    }

    /// Restarts of the device restored from the journal.
    pub fn restores(&self) -> u32 {
        self.restores
    }

    /// The boot identifier of the device's last frame.
    pub fn device_boot(&self) -> Option<u32> {
        self.last_boot
    }

    /// Signs every frame with `key` as host link `link` (1 and up: 0 is the device's) and
    /// accepts only replies signed with it, newer than the last (a forged, replayed or
    /// unsigned reply is dropped as a damaged one and the command retried).
    pub fn with_key(mut self, key: Key, link: u8) -> Self {
        self.signing = Some(Signing {
            key,
            link,
            last_sent: 0,
            replies: Replay::new(),
        });
        self
    }

    /// The transport.
    pub fn transport(&self) -> &T {
        &self.t
    }

    /// Counters.
    pub fn stats(&self) -> ClientStats {
        self.stats
    }

    /// Opens a session; returns the device's identity and capacities. Waits at least 2 s
    /// per attempt: a device just out of reset checks its graph's CRC first.
    /// With a journal, a device that restarted since the journal's last session gets the
    /// journal's state back first.
    pub fn hello(&mut self) -> Result<HelloInfo, ClientError> {
        loop {
            match self.open_session() {
                Err(ClientError::Device(LinkError::NoSession)) if self.journal.is_some() => {}
                r => return r,
            }
        }
    }

    /// Hello, then the journal's state back on a device that lost it.
    fn open_session(&mut self) -> Result<HelloInfo, ClientError> {
        let h = self.plain_hello()?;
        self.session_boot = Some(h.boot);
        let Some(j) = self.journal.as_ref() else {
            return Ok(h);
        };
        let time_windows =
            h.time.reservation != skyroad_shared::protocol::WireReservation::WholePath;
        let st = j.state();
        let known = st.session.map(|(boot, _)| boot);
        // A fresh device lost whatever the journal holds (its boot tells a restart, its
        // freshness that nothing is left: a board without a source of boot ids still says
        // that); a device with state of its own under another boot is not the journal's.
        if !st.is_empty() && st.time_windows != time_windows {
            return Err(ClientError::PolicyMismatch {
                journal: policy_name(st.time_windows),
                device: policy_name(time_windows),
            });
        }
        if !st.is_empty() && h.fresh {
            self.restore(h.boot)?;
        } else if !st.is_empty() && known != Some(h.boot) {
            return Err(ClientError::ForeignState {
                boot: h.boot,
                journal: known.unwrap_or(0),
            });
        }
        if known != Some(h.boot) {
            let rec = Record::Session {
                boot: h.boot,
                graph_crc: h.graph_crc,
                time_windows,
            };
            self.journal_append(&rec)?;
        }
        Ok(h)
    }

    fn journal_append(&mut self, r: &Record) -> Result<(), ClientError> {
        if let Some(j) = self.journal.as_mut() {
            j.append(r)?;
        }
        Ok(())
    }

    /// Puts the journal's state back on a fresh device of boot `boot`.
    fn restore(&mut self, boot: u32) -> Result<(), ClientError> {
        let cmds = self
            .journal
            .as_ref()
            .map(|j| j.state().restore_commands())
            .unwrap_or_default();
        for cmd in cmds {
            let (reply, _, _) = self.exchange(&cmd)?;
            match reply {
                Reply::Ack | Reply::Area { .. } => {}
                Reply::Refused(refusal) => {
                    return Err(ClientError::RestoreRefused {
                        boot,
                        step: {
                            let full = format!("{cmd:?}");
                            match full.char_indices().nth(120) {
                                Some((i, _)) => format!("{}...", &full[..i]),
                                None => full,
                            }
                        },
                        refusal,
                    })
                }
                r => {
                    return Err(ClientError::UnexpectedReply {
                        command: cmd.name(),
                        got: r.kind(),
                        expected: cmd.replies(),
                    })
                }
            }
        }
        self.restores += 1;
        self.journal_append(&Record::Restored { boot })
    }

    fn plain_hello(&mut self) -> Result<HelloInfo, ClientError> {
        let t = self.timeout;
        self.timeout = t.max(Duration::from_secs(2));
        let r = self.call_once(Command::Hello);
        self.timeout = t;
        let r = r?;
        // A signed session attests the boot before anything else (protocol.md, "Signing").
        if let (Some(_), Reply::Hello(h)) = (&self.signing, &r.reply) {
            let attest = Command::Attest { boot: h.boot };
            let a = self.call_once(attest.clone())?;
            if a.reply != Reply::Ack {
                return Err(ClientError::UnexpectedReply {
                    command: attest.name(),
                    got: a.reply.kind(),
                    expected: attest.replies(),
                });
            }
        }
        match r.reply {
            Reply::Hello(h) if h.protocol != PROTOCOL_VERSION => {
                Err(ClientError::VersionSkew { device: h.protocol })
            }
            Reply::Hello(h) => Ok(h),
            r => Err(ClientError::UnexpectedReply {
                command: Command::Hello.name(),
                got: r.kind(),
                expected: Command::Hello.replies(),
            }),
        }
    }

    /// The cost samples gathered with [`Client::profile`] on.
    pub fn costs(&self) -> &[CostSample] {
        &self.costs
    }

    /// Sends a command and waits for its reply; then polls until no event is pending. With
    /// a journal, the command is journaled (durably) before this returns, and a device that
    /// restarted meanwhile gets its state back from the journal and the command again.
    pub fn call(&mut self, cmd: Command) -> Result<Answer, ClientError> {
        if matches!(cmd, Command::Hello) {
            return self.hello().map(|h| Answer {
                reply: Reply::Hello(h),
                events: Vec::new(),
            });
        }
        let mut restarts = 0;
        loop {
            match self.call_once(cmd.clone()) {
                Err(ClientError::Device(LinkError::NoSession)) if self.session_boot.is_some() => {
                    let boot = self.last_boot.unwrap_or(0);
                    if self.journal.is_none() {
                        return Err(ClientError::Restarted { boot });
                    }
                    restarts += 1;
                    if restarts > 8 {
                        return Err(ClientError::Restarted { boot });
                    }
                    self.hello()?;
                }
                // Another hello (a replayed one, or another host's) opened a new session that
                // has not attested this boot: attest again, as a host does after its hello.
                Err(ClientError::Device(LinkError::Unattested))
                    if self.session_boot.is_some() && restarts < 8 =>
                {
                    restarts += 1;
                    self.hello()?;
                }
                r => return r,
            }
        }
    }

    fn call_once(&mut self, cmd: Command) -> Result<Answer, ClientError> {
        let (reply, mut events, mut pending) = self.exchange(&cmd)?;
        if !cmd.replies().contains(&reply.kind()) {
            return Err(ClientError::UnexpectedReply {
                command: cmd.name(),
                got: reply.kind(),
                expected: cmd.replies(),
            });
        }
        // Not after a hello: a signed session attests first, and nothing else is answered.
        if self.profile && !matches!(cmd, Command::Cost | Command::Hello) {
            if let (
                Reply::Cost {
                    execute,
                    frame,
                    check,
                    sign,
                },
                more,
                p,
            ) = self.exchange(&Command::Cost)?
            {
                events.extend(more);
                pending = p;
                self.costs.push(CostSample {
                    command: cmd.name(),
                    allocated: matches!(reply, Reply::Allocated { .. }),
                    released: matches!(reply, Reply::Stepped { released: true, .. }),
                    execute,
                    frame,
                    check,
                    sign,
                });
            }
        }
        while pending > 0 {
            let (_, more, p) = self.exchange(&Command::Poll)?;
            events.extend(more);
            pending = p;
        }
        if self.journal.is_some() && cmd.changes_state() && !matches!(reply, Reply::Refused(_)) {
            // The device's account of each flight allocated: its path and slot.
            let mut allocated: Vec<u32> = events
                .iter()
                .filter_map(|e| match e {
                    WireEvent::Allocated { uas, .. } => Some(*uas),
                    _ => None,
                })
                .collect();
            if let (Command::Submit { uas, .. }, Reply::Allocated { .. }) = (&cmd, &reply) {
                allocated.insert(0, *uas);
            }
            let mut flights = Vec::with_capacity(allocated.len());
            let schedules = self.schedules_changed(&reply, &mut events, &allocated)?;
            for uas in allocated {
                let (r, more, _) = self.exchange(&Command::GetFlight { uas })?;
                // A flight allocated by this command has no events of its own yet.
                events.extend(more);
                match r {
                    Reply::Flight(f) => flights.push(f),
                    r => {
                        return Err(ClientError::UnexpectedReply {
                            command: "get_flight",
                            got: r.kind(),
                            expected: Command::GetFlight { uas }.replies(),
                        })
                    }
                }
            }
            let rec = Record::Accepted {
                cmd: cmd.clone(),
                reply: reply.clone(),
                events: events.clone(),
                flights,
                schedules,
            };
            self.journal_append(&rec)?;
        }
        self.stats.commands += 1;
        Ok(Answer { reply, events })
    }

    /// Reserving in time: the device's `Schedule` of every flight whose windows the command
    /// answered `reply` may have changed (those it allocated or re-timed; at a step every
    /// landed flight, whose windows go, and at a release step every flight, whose ended
    /// windows leave the pool). A flight gone by then is left out. Events that come with
    /// the answers join `events`, as with `GetFlight`.
    fn schedules_changed(
        &mut self,
        reply: &Reply,
        events: &mut Vec<WireEvent>,
        allocated: &[u32],
    ) -> Result<Vec<ScheduleInfo>, ClientError> {
        let Some(st) = self.journal.as_ref().map(|j| j.state()) else {
            return Ok(Vec::new());
        };
        if !st.time_windows {
            return Ok(Vec::new());
        }
        let mut want: std::collections::BTreeSet<u32> = allocated.iter().copied().collect();
        want.extend(events.iter().filter_map(|e| match e {
            WireEvent::Retimed { uas, .. } => Some(*uas),
            _ => None,
        }));
        if let Reply::Stepped { released, .. } = reply {
            want.extend(
                st.flights
                    .values()
                    .filter(|f| *released || f.state == FlightState::Done)
                    .map(|f| f.uas),
            );
        }
        let mut out = Vec::with_capacity(want.len());
        for uas in want {
            let (r, more, _) = self.exchange(&Command::Schedule { uas })?;
            events.extend(more);
            match r {
                Reply::Schedule(s) => out.push(s),
                Reply::Refused(Refusal::UnknownFlight) => {}
                r => {
                    return Err(ClientError::UnexpectedReply {
                        command: "schedule",
                        got: r.kind(),
                        expected: Command::Schedule { uas }.replies(),
                    })
                }
            }
        }
        Ok(out)
    }

    fn exchange(&mut self, cmd: &Command) -> Result<(Reply, Vec<WireEvent>, u16), ClientError> {
        let req_id = self.next_req;
        self.next_req = self.next_req.wrapping_add(1);
        let mut frame = [0u8; MAX_FRAME + 1];
        let mut buf = [0u8; 4096];
        let started = Instant::now();
        let received_before = self.stats.bytes_received;
        for attempt in 0..self.max_attempts {
            let msg = HostFrame {
                seq: self.seq,
                req_id,
                cmd: cmd.clone(),
            };
            self.seq = self.seq.wrapping_add(1);
            // A retry starts with a delimiter: it ends whatever half-frame the device holds.
            let lead = usize::from(attempt > 0);
            let sign = self.signing.as_mut().map(|s| {
                s.last_sent = mavlink_timestamp().max(s.last_sent + 1);
                (&s.key, s.link, s.last_sent)
            });
            let n =
                encode_signed(&msg, sign, &mut frame[lead..]).map_err(|_| ClientError::TooLarge)?;
            if lead == 1 {
                frame[0] = 0;
            }
            self.t.send(&frame[..lead + n])?;
            self.stats.frames_sent += 1;
            self.stats.bytes_sent += (lead + n) as u64;
            if attempt > 0 {
                self.stats.retransmissions += 1;
            }
            // The attempt ends at its deadline whatever arrives: a peer that floods the line
            // (a UART at the wrong baud rate) must not keep the client waiting for ever.
            let deadline = Instant::now() + self.timeout;
            let mut garbled_at: Option<Instant> = None;
            loop {
                let now = Instant::now();
                // After a damaged frame, retry once the line is quiet, or 20 ms after the
                // damage at the latest.
                let until = garbled_at.map_or(deadline, |t| (t + GARBLED_WAIT).min(deadline));
                if now >= until {
                    break;
                }
                let got = self
                    .t
                    .recv(&mut buf, until.saturating_duration_since(now))?;
                if got == 0 {
                    if self.t.synchronous() || garbled_at.is_some() {
                        break;
                    }
                    continue;
                }
                self.stats.bytes_received += got as u64;
                let (mut reply, mut error, mut bad, mut skew) = (None, None, 0, None);
                let mut boot = None;
                let signing = &mut self.signing;
                self.rx.feed(&buf[..got], |f| {
                    let payload = match f {
                        Ok(p) => {
                            let ok = match (signing.as_mut(), &p.signature) {
                                (None, None) => true,
                                (Some(s), Some(sig)) => {
                                    verify(&s.key, p.body, sig, &mut s.replies).is_ok()
                                }
                                _ => false,
                            };
                            if !ok {
                                bad += 1;
                                return;
                            }
                            p.payload
                        }
                        // An intact frame of another version: no retry will change it.
                        Err(FrameError::Version { found }) => {
                            skew = Some(found);
                            return;
                        }
                        Err(_) => {
                            bad += 1;
                            return;
                        }
                    };
                    let Some(frame) = from_payload::<DeviceFrame>(payload) else {
                        bad += 1;
                        return;
                    };
                    match frame.msg {
                        DeviceMsg::Reply {
                            req_id: id,
                            reply: r,
                            events,
                            pending,
                            boot: b,
                        } if id == req_id && reply.is_none() => {
                            boot = Some(b);
                            reply = Some((r, events.into_iter().collect(), pending));
                        }
                        DeviceMsg::Error {
                            req_id: id,
                            error: e,
                        } if id == Some(req_id) || id.is_none() => {
                            error = Some((e, id.is_some()));
                        }
                        // A late reply to an earlier command, or a duplicate.
                        _ => {}
                    }
                });
                self.stats.bad_frames += bad;
                if boot.is_some() {
                    self.last_boot = boot;
                }
                if let Some(device) = skew {
                    self.rx.reset();
                    return Err(ClientError::VersionSkew { device });
                }
                if let Some(r) = reply {
                    self.rx.reset();
                    return Ok(r);
                }
                match error {
                    // An error naming our request id answers the frame as it was sent: the
                    // same bytes would get it again (docs/protocol.md, "Errors").
                    Some((LinkError::VersionMismatch { device }, _)) => {
                        return Err(ClientError::VersionSkew { device })
                    }
                    Some((e, true)) => return Err(ClientError::Device(e)),
                    // Our frame (or garbage before it) arrived damaged: retry soon.
                    Some(_) => {
                        garbled_at.get_or_insert_with(Instant::now);
                    }
                    None if bad > 0 => {
                        garbled_at.get_or_insert_with(Instant::now);
                    }
                    None => {}
                }
            }
        }
        Err(ClientError::Timeout {
            attempts: self.max_attempts,
            timeout: self.timeout,
            waited: started.elapsed(),
            received: self.stats.bytes_received - received_before,
        })
    }
}

/// A reservation policy as errors name it.
fn policy_name(time_windows: bool) -> &'static str {
    if time_windows {
        "in time (time windows)"
    } else {
        "whole paths"
    }
}
