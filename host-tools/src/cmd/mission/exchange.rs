//! The sending side of the MAVLink mission upload as a state machine that does no I/O, like
//! smoltcp's `poll`: messages from the vehicle come in through [`Exchange::receive`], time as
//! an argument, and [`Exchange::poll`] says what to send, until when to wait, or how it
//! ended. The same machine runs over UDP, a serial line and the fuzz target.
//!
//! Every way through it ends, and by a bound derived from the options alone ([`Limits`]):
//! no HEARTBEAT by `wait`; no answer to a message in `timeout` times `1 + retries`; more
//! requests answered than [`Limits::requests`] (a vehicle that re-asks for an item forever);
//! the whole upload past [`Limits::deadline`]. Requests and acks addressed to another
//! system, component or mission type are not ours and change nothing.
use std::fmt;
use std::time::Duration;

use mavlink::dialects::common::{
    MavAutopilot, MavMessage, MavMissionResult, MavMissionType, MavModeFlag, MavState, MavType,
    HEARTBEAT_DATA, MISSION_COUNT_DATA, MISSION_ITEM_INT_DATA,
};
use mavlink::MavHeader;

use super::items::Item;

/// Our own system id, a ground station's (MAVLink's convention for a GCS is 255).
pub const GCS_SYSTEM: u8 = 255;
/// MAV_COMP_ID_MISSIONPLANNER.
pub const GCS_COMPONENT: u8 = 190;
/// How often our HEARTBEAT goes out while we look for the vehicle (a vehicle on UDP learns
/// where we are from it).
pub const HEARTBEAT_EVERY: Duration = Duration::from_millis(500);

/// The options that bound an upload.
#[derive(Clone, Copy, Debug)]
pub struct Limits {
    /// Silence after a message before it is sent again.
    pub timeout: Duration,
    /// Times a message is sent again before the upload fails.
    pub retries: u32,
    /// Time to wait for the vehicle's first HEARTBEAT.
    pub wait: Duration,
}

impl Limits {
    /// Tries each message gets: the first and its retries.
    fn tries(&self) -> u64 {
        u64::from(self.retries) + 1
    }

    /// Item requests answered at most, for a mission of `count` items: each message's tries
    /// (the count's and every item's) twice over. A vehicle re-asks for what it lost as we
    /// re-send what got no answer; one asking more is stuck.
    pub fn requests(&self, count: u16) -> u64 {
        2 * (u64::from(count) + 1) * self.tries()
    }

    /// The longest an upload of `count` items may take: the wait for a HEARTBEAT, then every
    /// message (the count and each item) taking all its tries.
    pub fn deadline(&self, count: u16) -> Duration {
        let tries = (u64::from(count) + 1) * self.tries();
        self.wait.saturating_add(
            self.timeout
                .saturating_mul(u32::try_from(tries).unwrap_or(u32::MAX)),
        )
    }
}

/// What an upload did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Uploaded {
    /// Items the vehicle accepted.
    pub items: usize,
    /// Messages sent again after a timeout.
    pub resent: u32,
    /// Items sent again because the vehicle asked again.
    pub rerequested: u32,
    /// Time from the start to the vehicle's acceptance.
    pub took: Duration,
}

/// The last message of the exchange sent, the one a timeout sends again.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Sent {
    /// MISSION_COUNT.
    Count,
    /// MISSION_ITEM_INT of this sequence number.
    Item(u16),
}

impl fmt::Display for Sent {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Count => f.write_str("MISSION_COUNT"),
            Self::Item(i) => write!(f, "MISSION_ITEM_INT {i}"),
        }
    }
}

/// Why an upload failed.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub enum Failure {
    /// No mission items: a MISSION_COUNT of 0 would erase the vehicle's mission.
    NoItems,
    /// More items than MISSION_COUNT can count.
    TooManyItems(usize),
    /// No vehicle HEARTBEAT in the wait.
    NoHeartbeat {
        /// The wait.
        wait: Duration,
    },
    /// No answer to a message after all its retries.
    StoppedAnswering {
        /// The message.
        last: Sent,
        /// Its retries.
        retries: u32,
        /// The timeout of each.
        timeout: Duration,
    },
    /// The vehicle asked for an item past the mission's end.
    AskedBeyond {
        /// The item asked for.
        seq: u16,
        /// The mission's items.
        count: u16,
    },
    /// The vehicle refused the mission.
    Refused(MavMissionResult),
    /// The vehicle asked for items more often than [`Limits::requests`].
    TooManyRequests {
        /// Requests answered.
        answered: u64,
        /// The mission's items.
        count: u16,
        /// The item asked for most, and how often.
        item: u16,
        /// Times it was asked for.
        times: u32,
    },
    /// The upload ran past [`Limits::deadline`] without the vehicle's acceptance.
    TooLong {
        /// The deadline.
        deadline: Duration,
        /// Requests answered by then.
        answered: u64,
    },
}

impl fmt::Display for Failure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::NoItems => f.write_str("no mission items (an upload of none would erase the vehicle's mission)"),
            Self::TooManyItems(n) => write!(f, "{n} mission items, more than MAVLink's 65 535"),
            Self::NoHeartbeat { wait } => write!(
                f,
                "no vehicle HEARTBEAT in {:.1} s: is the vehicle (or simulator) running, and is this its address?",
                wait.as_secs_f64()
            ),
            Self::StoppedAnswering { last, retries, timeout } => write!(
                f,
                "the vehicle stopped answering: no reply to {last} after {retries} retries of {} ms",
                timeout.as_millis()
            ),
            Self::AskedBeyond { seq, count } => {
                write!(f, "the vehicle asked for item {seq} of a mission of {count}")
            }
            Self::Refused(r) => write!(f, "the vehicle refused the mission: {r:?}"),
            Self::TooManyRequests { answered, count, item, times } => write!(
                f,
                "the vehicle asked for items {answered} times for a mission of {count} (item {item} {times} times) \
                 without accepting it: more than this upload answers (twice each message's tries); is it stuck re-asking?"
            ),
            Self::TooLong { deadline, answered } => write!(
                f,
                "the vehicle did not accept the mission in {:.1} s (the wait, then every message taking all its \
                 tries), after {answered} item requests answered",
                deadline.as_secs_f64()
            ),
        }
    }
}

impl std::error::Error for Failure {}

/// What the caller does next.
#[derive(Clone, Debug, PartialEq)]
pub enum Poll {
    /// Send this message, then poll again.
    Send(MavHeader, Box<MavMessage>),
    /// Receive until this time (from the start) or until a message comes, then poll again.
    /// Always later than the `now` it was polled at.
    Wait(Duration),
    /// The vehicle accepted the mission.
    Done(Uploaded),
    /// The upload failed.
    Failed(Failure),
}

/// The vehicle found by its first HEARTBEAT: system and component.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Vehicle {
    /// Its system id.
    pub system: u8,
    /// Its component id.
    pub component: u8,
}

#[derive(Clone, Copy, Debug)]
enum Phase {
    /// Looking for the vehicle; our next HEARTBEAT is due then.
    Finding {
        beat: Duration,
    },
    /// `last` sent at `since`, sent again `tries` times.
    Sending {
        vehicle: Vehicle,
        last: Sent,
        since: Duration,
        tries: u32,
    },
    Ended(Result<Uploaded, Failure>),
}

/// One upload of a mission's items.
pub struct Exchange<'a> {
    items: &'a [Item],
    count: u16,
    limits: Limits,
    phase: Phase,
    /// A message to send at the next poll: the answer to a request, or the count. A newer
    /// answer replaces one not yet sent, so nothing queues up.
    reply: Option<MavMessage>,
    /// Items sent at least once.
    sent: Vec<bool>,
    /// Times each item was asked for.
    asked: Vec<u32>,
    answered: u64,
    stats: Uploaded,
    sequence: u8,
}

impl<'a> Exchange<'a> {
    /// An upload of `items` bounded by `limits`, starting at time zero.
    pub fn new(items: &'a [Item], limits: Limits) -> Result<Self, Failure> {
        if items.is_empty() {
            return Err(Failure::NoItems);
        }
        let count = u16::try_from(items.len()).map_err(|_| Failure::TooManyItems(items.len()))?;
        Ok(Self {
            items,
            count,
            limits,
            phase: Phase::Finding {
                beat: Duration::ZERO,
            },
            reply: None,
            sent: vec![false; items.len()],
            asked: vec![0; items.len()],
            answered: 0,
            stats: Uploaded {
                items: items.len(),
                ..Uploaded::default()
            },
            sequence: 0,
        })
    }

    /// Item requests answered so far.
    pub fn answered(&self) -> u64 {
        self.answered
    }

    /// The vehicle, once its HEARTBEAT came.
    pub fn vehicle(&self) -> Option<Vehicle> {
        match self.phase {
            Phase::Sending { vehicle, .. } => Some(vehicle),
            _ => None,
        }
    }

    /// A message from the link, received at `now`.
    pub fn receive(&mut self, now: Duration, header: &MavHeader, msg: &MavMessage) {
        match self.phase {
            Phase::Finding { .. } => {
                if let MavMessage::HEARTBEAT(hb) = msg {
                    if hb.mavtype != MavType::MAV_TYPE_GCS && header.system_id != GCS_SYSTEM {
                        self.phase = Phase::Sending {
                            vehicle: Vehicle {
                                system: header.system_id,
                                component: header.component_id,
                            },
                            last: Sent::Count,
                            since: now,
                            tries: 0,
                        };
                        self.reply = Some(self.count_msg());
                    }
                }
            }
            Phase::Sending { vehicle, .. } => {
                if (header.system_id, header.component_id) != (vehicle.system, vehicle.component) {
                    return;
                }
                self.vehicle_said(now, msg);
            }
            Phase::Ended(_) => {}
        }
    }

    /// What to do at `now`.
    pub fn poll(&mut self, now: Duration) -> Poll {
        if let Phase::Ended(r) = self.phase {
            return ended(r);
        }
        if let Some(msg) = self.reply.take() {
            return self.send(msg);
        }
        let deadline = self.limits.deadline(self.count);
        if now >= deadline {
            return self.fail(Failure::TooLong {
                deadline,
                answered: self.answered,
            });
        }
        match self.phase {
            Phase::Finding { beat } => {
                if now >= self.limits.wait {
                    return self.fail(Failure::NoHeartbeat {
                        wait: self.limits.wait,
                    });
                }
                if now >= beat {
                    self.phase = Phase::Finding {
                        beat: now + HEARTBEAT_EVERY,
                    };
                    return self.send(heartbeat());
                }
                Poll::Wait(beat.min(self.limits.wait))
            }
            Phase::Sending {
                vehicle,
                last,
                since,
                tries,
            } => {
                let due = since.saturating_add(self.limits.timeout);
                if now < due {
                    return Poll::Wait(due.min(deadline));
                }
                if tries >= self.limits.retries {
                    return self.fail(Failure::StoppedAnswering {
                        last,
                        retries: self.limits.retries,
                        timeout: self.limits.timeout,
                    });
                }
                self.phase = Phase::Sending {
                    vehicle,
                    last,
                    since: now,
                    tries: tries + 1,
                };
                self.stats.resent += 1;
                let msg = match last {
                    Sent::Count => self.count_msg(),
                    Sent::Item(i) => self.item_msg(i, vehicle),
                };
                self.send(msg)
            }
            Phase::Ended(r) => ended(r),
        }
    }

    fn vehicle_said(&mut self, now: Duration, msg: &MavMessage) {
        let Phase::Sending { vehicle, .. } = self.phase else {
            return;
        };
        // MAVLink deprecated MISSION_REQUEST, saying to answer it as MISSION_REQUEST_INT.
        #[allow(deprecated)]
        let (seq, to, kind) = match msg {
            MavMessage::MISSION_REQUEST_INT(r) => {
                (r.seq, (r.target_system, r.target_component), r.mission_type)
            }
            MavMessage::MISSION_REQUEST(r) => {
                (r.seq, (r.target_system, r.target_component), r.mission_type)
            }
            MavMessage::MISSION_ACK(ack) => {
                if ours(ack.target_system, ack.target_component)
                    && ack.mission_type == MavMissionType::MAV_MISSION_TYPE_MISSION
                {
                    self.acked(now, ack.mavtype);
                }
                return;
            }
            _ => return,
        };
        if !ours(to.0, to.1) || kind != MavMissionType::MAV_MISSION_TYPE_MISSION {
            return;
        }
        if seq >= self.count {
            self.fail(Failure::AskedBeyond {
                seq,
                count: self.count,
            });
            return;
        }
        let i = usize::from(seq);
        self.answered += 1;
        self.asked[i] = self.asked[i].saturating_add(1);
        if self.answered > self.limits.requests(self.count) {
            let (item, times) = self
                .asked
                .iter()
                .enumerate()
                .max_by_key(|&(i, &t)| (t, std::cmp::Reverse(i)))
                .map_or((0, 0), |(i, &t)| (i as u16, t));
            self.fail(Failure::TooManyRequests {
                answered: self.answered,
                count: self.count,
                item,
                times,
            });
            return;
        }
        if self.sent[i] {
            self.stats.rerequested += 1;
        }
        self.sent[i] = true;
        self.reply = Some(self.item_msg(seq, vehicle));
        self.phase = Phase::Sending {
            vehicle,
            last: Sent::Item(seq),
            since: now,
            tries: 0,
        };
    }

    fn acked(&mut self, now: Duration, result: MavMissionResult) {
        match result {
            MavMissionResult::MAV_MISSION_ACCEPTED if self.sent.iter().all(|&s| s) => {
                self.phase = Phase::Ended(Ok(Uploaded {
                    took: now,
                    ..self.stats
                }));
            }
            // An ack to a MISSION_COUNT of a mission already being sent, or a stray one
            // before any item, is not the end.
            MavMissionResult::MAV_MISSION_ACCEPTED => {}
            r => {
                self.fail(Failure::Refused(r));
            }
        }
    }

    fn fail(&mut self, f: Failure) -> Poll {
        self.reply = None;
        self.phase = Phase::Ended(Err(f));
        Poll::Failed(f)
    }

    fn send(&mut self, msg: MavMessage) -> Poll {
        let header = MavHeader {
            system_id: GCS_SYSTEM,
            component_id: GCS_COMPONENT,
            sequence: self.sequence,
        };
        self.sequence = self.sequence.wrapping_add(1);
        Poll::Send(header, Box::new(msg))
    }

    fn count_msg(&self) -> MavMessage {
        let vehicle = self.vehicle().unwrap_or(Vehicle {
            system: 0,
            component: 0,
        });
        MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
            count: self.count,
            target_system: vehicle.system,
            target_component: vehicle.component,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            opaque_id: 0,
        })
    }

    fn item_msg(&self, i: u16, vehicle: Vehicle) -> MavMessage {
        let it = &self.items[usize::from(i)];
        MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
            param1: it.params[0],
            param2: it.params[1],
            param3: it.params[2],
            param4: it.params[3],
            x: it.x,
            y: it.y,
            z: it.z,
            seq: i,
            command: it.command,
            target_system: vehicle.system,
            target_component: vehicle.component,
            frame: it.frame,
            current: u8::from(i == 0),
            autocontinue: u8::from(it.autocontinue),
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        })
    }
}

fn ended(r: Result<Uploaded, Failure>) -> Poll {
    match r {
        Ok(u) => Poll::Done(u),
        Err(f) => Poll::Failed(f),
    }
}

/// Whether a message's target is us: our ids, or 0 (MAVLink's broadcast) for either.
fn ours(system: u8, component: u8) -> bool {
    (system == GCS_SYSTEM || system == 0) && (component == GCS_COMPONENT || component == 0)
}

fn heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_GCS,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::common::{MavCmd, MavFrame, MISSION_ACK_DATA, MISSION_REQUEST_INT_DATA};

    const LIMITS: Limits = Limits {
        timeout: Duration::from_millis(200),
        retries: 3,
        wait: Duration::from_secs(1),
    };

    fn items(n: u16) -> Vec<Item> {
        (0..n)
            .map(|i| Item {
                command: MavCmd::MAV_CMD_NAV_WAYPOINT,
                frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
                params: [0.0; 4],
                x: i32::from(i),
                y: 0,
                z: 25.0,
                autocontinue: true,
            })
            .collect()
    }

    fn vehicle_header() -> MavHeader {
        MavHeader {
            system_id: 1,
            component_id: 1,
            sequence: 0,
        }
    }

    fn request(seq: u16) -> MavMessage {
        MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
            seq,
            target_system: GCS_SYSTEM,
            target_component: GCS_COMPONENT,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        })
    }

    fn ack(result: MavMissionResult) -> MavMessage {
        MavMessage::MISSION_ACK(MISSION_ACK_DATA {
            target_system: GCS_SYSTEM,
            target_component: GCS_COMPONENT,
            mavtype: result,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            opaque_id: 0,
        })
    }

    fn vehicle_heartbeat() -> MavMessage {
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            mavtype: MavType::MAV_TYPE_QUADROTOR,
            ..heartbeat_data()
        })
    }

    fn heartbeat_data() -> HEARTBEAT_DATA {
        match heartbeat() {
            MavMessage::HEARTBEAT(h) => h,
            _ => unreachable!(),
        }
    }

    /// What a simulated run did.
    struct Run {
        end: Poll,
        at: Duration,
        /// Every message the host sent.
        sent: Vec<MavMessage>,
    }

    /// Runs `ex` against a simulated vehicle in virtual time. The vehicle's heartbeat comes
    /// at 10 ms; `vehicle` answers each message the host sends with messages (and their
    /// headers) to deliver after a delay.
    fn simulate(
        ex: &mut Exchange<'_>,
        mut vehicle: impl FnMut(Duration, &MavMessage) -> Vec<(Duration, MavHeader, MavMessage)>,
    ) -> Run {
        let mut now = Duration::ZERO;
        let mut queue = vec![(
            Duration::from_millis(10),
            vehicle_header(),
            vehicle_heartbeat(),
        )];
        let mut sent = Vec::new();
        for _ in 0..1_000_000 {
            match ex.poll(now) {
                Poll::Send(_, msg) => {
                    for (delay, h, m) in vehicle(now, &msg) {
                        queue.push((now + delay, h, m));
                    }
                    sent.push(*msg);
                }
                Poll::Wait(until) => {
                    assert!(until > now, "a wait until {until:?} at {now:?}");
                    queue.sort_by_key(|q| std::cmp::Reverse(q.0));
                    match queue.last() {
                        Some(q) if q.0 < until => {
                            let (t, h, m) = queue.pop().unwrap();
                            now = now.max(t);
                            ex.receive(now, &h, &m);
                        }
                        _ => now = until,
                    }
                }
                end => return Run { end, at: now, sent },
            }
        }
        panic!("no end after a million polls");
    }

    fn items_sent(run: &Run) -> usize {
        run.sent
            .iter()
            .filter(|m| matches!(m, MavMessage::MISSION_ITEM_INT(_)))
            .count()
    }

    #[test]
    fn an_honest_vehicle_over_a_lossy_link_gets_every_item() {
        let items = items(20);
        // A quarter of the messages lost each way: a try fails 44% of the time.
        let limits = Limits {
            retries: 10,
            ..LIMITS
        };
        let mut ex = Exchange::new(&items, limits).unwrap();
        let mut got = [None; 20];
        let mut x = 12345_u32;
        let mut lost = move || {
            x = x.wrapping_mul(1_103_515_245).wrapping_add(12_345);
            (x >> 16) % 4 == 0
        };
        let run = simulate(&mut ex, |_, msg| {
            if lost() {
                return vec![];
            }
            let next = match msg {
                MavMessage::MISSION_COUNT(_) => request(0),
                MavMessage::MISSION_ITEM_INT(it) => {
                    got[usize::from(it.seq)] = Some(it.x);
                    match got.iter().position(Option::is_none) {
                        Some(i) => request(i as u16),
                        None => ack(MavMissionResult::MAV_MISSION_ACCEPTED),
                    }
                }
                _ => return vec![],
            };
            if lost() {
                return vec![];
            }
            vec![(Duration::from_millis(5), vehicle_header(), next)]
        });
        let Poll::Done(done) = run.end else {
            panic!("{:?}", run.end)
        };
        assert_eq!(done.items, 20);
        assert!(done.resent > 0);
        assert!(got.iter().enumerate().all(|(i, x)| *x == Some(i as i32)));
    }

    /// Before the bound, a vehicle re-asking for item 0 forever kept the host answering
    /// (88 000 requests in 10 s).
    #[test]
    fn a_vehicle_re_asking_one_item_forever_is_cut_off() {
        let items = items(5);
        let mut ex = Exchange::new(&items, LIMITS).unwrap();
        let run = simulate(&mut ex, |_, msg| match msg {
            MavMessage::MISSION_COUNT(_) | MavMessage::MISSION_ITEM_INT(_) => {
                vec![(Duration::from_micros(100), vehicle_header(), request(0))]
            }
            _ => vec![],
        });
        let budget = LIMITS.requests(5);
        assert_eq!(budget, 2 * 6 * 4);
        let Poll::Failed(f) = run.end else {
            panic!("{:?}", run.end)
        };
        assert_eq!(
            f,
            Failure::TooManyRequests {
                answered: budget + 1,
                count: 5,
                item: 0,
                times: (budget + 1) as u32
            }
        );
        assert_eq!(items_sent(&run) as u64, budget);
        assert!(f.to_string().contains("(item 0 49 times)"), "{f}");
        assert!(run.at < Duration::from_secs(2), "{:?}", run.at);
    }

    /// One that re-asks just before each timeout ends too, by the request bound or the
    /// deadline, whichever comes first.
    #[test]
    fn a_slow_re_asker_ends_by_the_deadline() {
        let items = items(3);
        let limits = Limits {
            retries: 0,
            ..LIMITS
        };
        let mut ex = Exchange::new(&items, limits).unwrap();
        let run = simulate(&mut ex, |_, msg| match msg {
            MavMessage::MISSION_COUNT(_) | MavMessage::MISSION_ITEM_INT(_) => {
                vec![(Duration::from_millis(199), vehicle_header(), request(0))]
            }
            _ => vec![],
        });
        assert!(
            matches!(
                run.end,
                Poll::Failed(Failure::TooManyRequests { .. } | Failure::TooLong { .. })
            ),
            "{:?}",
            run.end
        );
        assert!(run.at <= limits.deadline(3), "{:?}", run.at);
    }

    /// Requests and acks for another ground station, another component or a fence or rally
    /// upload change nothing: no item goes out, and the count times out as if unanswered.
    #[test]
    fn requests_not_ours_are_ignored() {
        let items = items(3);
        let mut ex = Exchange::new(&items, LIMITS).unwrap();
        let not_ours = |t: (u8, u8), kind: MavMissionType| {
            MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
                seq: 0,
                target_system: t.0,
                target_component: t.1,
                mission_type: kind,
            })
        };
        let mission = MavMissionType::MAV_MISSION_TYPE_MISSION;
        let run = simulate(&mut ex, |_, msg| {
            let ms = Duration::from_millis(1);
            let h = vehicle_header();
            let other_component = MavHeader {
                component_id: 2,
                ..h
            };
            let other_system = MavHeader { system_id: 2, ..h };
            match msg {
                MavMessage::MISSION_COUNT(_) => vec![
                    (ms, h, not_ours((42, GCS_COMPONENT), mission)),
                    (ms, h, not_ours((GCS_SYSTEM, 7), mission)),
                    (
                        ms,
                        h,
                        not_ours(
                            (GCS_SYSTEM, GCS_COMPONENT),
                            MavMissionType::MAV_MISSION_TYPE_FENCE,
                        ),
                    ),
                    (
                        ms,
                        h,
                        not_ours(
                            (GCS_SYSTEM, GCS_COMPONENT),
                            MavMissionType::MAV_MISSION_TYPE_RALLY,
                        ),
                    ),
                    (ms, other_component, request(0)),
                    (ms, other_system, request(0)),
                    (
                        ms,
                        h,
                        MavMessage::MISSION_ACK(MISSION_ACK_DATA {
                            target_system: 42,
                            target_component: GCS_COMPONENT,
                            mavtype: MavMissionResult::MAV_MISSION_ERROR,
                            mission_type: mission,
                            opaque_id: 0,
                        }),
                    ),
                    (
                        ms,
                        h,
                        MavMessage::MISSION_ACK(MISSION_ACK_DATA {
                            mission_type: MavMissionType::MAV_MISSION_TYPE_FENCE,
                            ..match ack(MavMissionResult::MAV_MISSION_ERROR) {
                                MavMessage::MISSION_ACK(a) => a,
                                _ => unreachable!(),
                            }
                        }),
                    ),
                ],
                _ => vec![],
            }
        });
        assert_eq!(items_sent(&run), 0);
        assert_eq!(
            run.end,
            Poll::Failed(Failure::StoppedAnswering {
                last: Sent::Count,
                retries: 3,
                timeout: LIMITS.timeout
            })
        );
        assert_eq!(ex.answered(), 0);
    }

    /// A broadcast target (0) is ours, as MAVLink's routing says.
    #[test]
    fn a_broadcast_request_is_answered() {
        let items = items(1);
        let mut ex = Exchange::new(&items, LIMITS).unwrap();
        let run = simulate(&mut ex, |_, msg| match msg {
            MavMessage::MISSION_COUNT(_) => vec![(
                Duration::from_millis(1),
                vehicle_header(),
                MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
                    seq: 0,
                    target_system: 0,
                    target_component: 0,
                    mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
                }),
            )],
            MavMessage::MISSION_ITEM_INT(_) => vec![(
                Duration::from_millis(1),
                vehicle_header(),
                ack(MavMissionResult::MAV_MISSION_ACCEPTED),
            )],
            _ => vec![],
        });
        assert!(matches!(run.end, Poll::Done(_)), "{:?}", run.end);
    }

    #[test]
    fn no_vehicle_fails_at_the_wait_with_heartbeats_meanwhile() {
        let items = items(1);
        let mut ex = Exchange::new(&items, LIMITS).unwrap();
        let mut now = Duration::ZERO;
        let mut beats = 0;
        let end = loop {
            match ex.poll(now) {
                Poll::Send(..) => beats += 1,
                Poll::Wait(t) => now = t,
                end => break end,
            }
        };
        assert_eq!(
            end,
            Poll::Failed(Failure::NoHeartbeat { wait: LIMITS.wait })
        );
        assert_eq!(now, LIMITS.wait);
        assert_eq!(beats, 2);
        assert_eq!(Exchange::new(&[], LIMITS).err(), Some(Failure::NoItems));
    }
}
