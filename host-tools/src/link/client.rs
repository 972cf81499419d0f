//! A typed client: one command at a time, retransmitted under the same request id until its
//! reply arrives, so a lossy link never makes the device execute a command twice.

use std::io;
use std::time::{Duration, Instant};

use skyroad_shared::frame::{encode_signed, from_payload, FrameError, FrameReader, MAX_FRAME};
use skyroad_shared::protocol::{
    Command, DeviceFrame, DeviceMsg, HelloInfo, HostFrame, LinkError, Reply, ReplyKind, WireEvent,
    PROTOCOL_VERSION,
};
use skyroad_shared::sign::{verify, Key, Replay};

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
        }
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
    pub fn hello(&mut self) -> Result<HelloInfo, ClientError> {
        let t = self.timeout;
        self.timeout = t.max(Duration::from_secs(2));
        let r = self.call(Command::Hello);
        self.timeout = t;
        match r?.reply {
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

    /// Sends a command and waits for its reply; then polls until no event is pending.
    pub fn call(&mut self, cmd: Command) -> Result<Answer, ClientError> {
        let (reply, mut events, mut pending) = self.exchange(&cmd)?;
        if !cmd.replies().contains(&reply.kind()) {
            return Err(ClientError::UnexpectedReply {
                command: cmd.name(),
                got: reply.kind(),
                expected: cmd.replies(),
            });
        }
        if self.profile && !matches!(cmd, Command::Cost) {
            if let (Reply::Cost { execute, frame }, more, p) = self.exchange(&Command::Cost)? {
                events.extend(more);
                pending = p;
                self.costs.push(CostSample {
                    command: cmd.name(),
                    allocated: matches!(reply, Reply::Allocated { .. }),
                    released: matches!(reply, Reply::Stepped { released: true, .. }),
                    execute,
                    frame,
                });
            }
        }
        while pending > 0 {
            let (_, more, p) = self.exchange(&Command::Poll)?;
            events.extend(more);
            pending = p;
        }
        self.stats.commands += 1;
        Ok(Answer { reply, events })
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
                        } if id == req_id && reply.is_none() => {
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
