//! The mission upload's exchange (`host-tools mission upload`) against an arbitrary vehicle:
//! never panics, never waits for a time already past, answers no more requests than its
//! bound, sends only items of the mission to the vehicle it found, and always ends: once the
//! input runs out the vehicle falls silent, and the upload must end by `Limits::deadline`.
//!
//! The first byte sets the mission's size (1 to 8 items), the retries (0 to 7) and the
//! timeout. Then each byte below 0x40 lets time pass (7 ms a unit); the others are a message
//! from the vehicle, its kind from the byte and its fields from the bytes after: a HEARTBEAT,
//! MISSION_REQUEST_INT, MISSION_REQUEST, MISSION_ACK or MISSION_COUNT, each from the vehicle
//! or another system or component, to us, to everyone or to someone else, for the mission or
//! a fence or rally points; or a length and that many bytes of raw frames, read by the same
//! parser the transports use.
#![no_main]
use std::time::Duration;

use host_tools::cmd::mission::exchange::{
    Exchange, Limits, Poll, Vehicle, GCS_COMPONENT, GCS_SYSTEM,
};
use host_tools::cmd::mission::items::Item;
use host_tools::cmd::mission::mavlink::dialects::common::{
    self, MavAutopilot, MavCmd, MavFrame, MavMessage, MavMissionResult, MavMissionType,
    MavModeFlag, MavState, MavType, HEARTBEAT_DATA, MISSION_ACK_DATA, MISSION_COUNT_DATA,
    MISSION_REQUEST_INT_DATA,
};
use host_tools::cmd::mission::mavlink::{MavHeader, MavlinkReader};
use libfuzzer_sys::fuzz_target;

/// The fuzzer's bytes, read from the front; zeros once they run out.
struct Bytes<'a>(&'a [u8]);

impl<'a> Bytes<'a> {
    fn next(&mut self) -> Option<u8> {
        let (&b, rest) = self.0.split_first()?;
        self.0 = rest;
        Some(b)
    }
    fn u8(&mut self) -> u8 {
        self.next().unwrap_or(0)
    }
    fn u16(&mut self) -> u16 {
        u16::from_le_bytes([self.u8(), self.u8()])
    }
    fn take(&mut self, n: usize) -> &'a [u8] {
        let (a, b) = self.0.split_at(n.min(self.0.len()));
        self.0 = b;
        a
    }
}

const VEHICLE: (u8, u8) = (1, 1);

fn header(b: &mut Bytes) -> MavHeader {
    let pick = b.u8();
    let (system_id, component_id) = match pick & 3 {
        0 => VEHICLE,
        1 => (VEHICLE.0, b.u8()),
        2 => (b.u8(), VEHICLE.1),
        _ => (GCS_SYSTEM, GCS_COMPONENT),
    };
    MavHeader {
        system_id,
        component_id,
        sequence: pick,
    }
}

fn target(b: &mut Bytes) -> (u8, u8) {
    match b.u8() & 3 {
        0 => (GCS_SYSTEM, GCS_COMPONENT),
        1 => (0, 0),
        2 => (b.u8(), GCS_COMPONENT),
        _ => (GCS_SYSTEM, b.u8()),
    }
}

fn mission_type(b: &mut Bytes) -> MavMissionType {
    match b.u8() % 5 {
        0 | 1 => MavMissionType::MAV_MISSION_TYPE_MISSION,
        2 => MavMissionType::MAV_MISSION_TYPE_FENCE,
        3 => MavMissionType::MAV_MISSION_TYPE_RALLY,
        _ => MavMissionType::MAV_MISSION_TYPE_ALL,
    }
}

/// A sequence number: mostly inside a mission of `n`, sometimes just past it, or anything.
fn seq(b: &mut Bytes, n: u16) -> u16 {
    let s = b.u16();
    match s >> 14 {
        0 | 1 => s % n,
        2 => n + (s & 1),
        _ => s,
    }
}

/// The messages one op byte stands for.
fn messages(op: u8, b: &mut Bytes, n: u16) -> Vec<(MavHeader, MavMessage)> {
    let h = header(b);
    let msg = match op % 7 {
        0 => MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: 0,
            mavtype: if b.u8() & 1 == 0 {
                MavType::MAV_TYPE_QUADROTOR
            } else {
                MavType::MAV_TYPE_GCS
            },
            autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
            base_mode: MavModeFlag::empty(),
            system_status: MavState::MAV_STATE_STANDBY,
            mavlink_version: 3,
        }),
        1 | 2 => {
            let seq = seq(b, n);
            let (target_system, target_component) = target(b);
            MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
                seq,
                target_system,
                target_component,
                mission_type: mission_type(b),
            })
        }
        3 => {
            let seq = seq(b, n);
            let (target_system, target_component) = target(b);
            let mission_type = mission_type(b);
            // MAVLink deprecated MISSION_REQUEST; vehicles still send it.
            #[allow(deprecated)]
            let m = MavMessage::MISSION_REQUEST(common::MISSION_REQUEST_DATA {
                seq,
                target_system,
                target_component,
                mission_type,
            });
            m
        }
        4 => {
            let (target_system, target_component) = target(b);
            let r = b.u8();
            MavMessage::MISSION_ACK(MISSION_ACK_DATA {
                target_system,
                target_component,
                mavtype: match r % 4 {
                    0 | 1 => MavMissionResult::MAV_MISSION_ACCEPTED,
                    2 => MavMissionResult::MAV_MISSION_ERROR,
                    _ => MavMissionResult::MAV_MISSION_INVALID_SEQUENCE,
                },
                mission_type: mission_type(b),
                opaque_id: 0,
            })
        }
        5 => {
            let (target_system, target_component) = target(b);
            MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
                count: b.u16(),
                target_system,
                target_component,
                mission_type: mission_type(b),
                opaque_id: 0,
            })
        }
        _ => {
            let len = usize::from(b.u8());
            let mut reader = MavlinkReader::new(b.take(len));
            let mut out = Vec::new();
            loop {
                match reader.read_any_message::<MavMessage>() {
                    Ok(m) => out.push(m),
                    Err(host_tools::cmd::mission::mavlink::error::MessageReadError::Io(_)) => {
                        return out
                    }
                    Err(_) => {}
                }
            }
        }
    };
    vec![(h, msg)]
}

/// What one poll round ended in: waiting until a time, or the end.
enum Round {
    Wait(Duration),
    Ended,
}

fuzz_target!(|data: &[u8]| {
    let mut b = Bytes(data);
    let Some(cfg) = b.next() else { return };
    let n = 1 + u16::from(cfg & 7);
    let limits = Limits {
        timeout: Duration::from_millis(50 + 50 * u64::from(cfg >> 6)),
        retries: u32::from((cfg >> 3) & 7),
        wait: Duration::from_millis(500),
    };
    let items: Vec<Item> = (0..n)
        .map(|i| Item {
            command: MavCmd::MAV_CMD_NAV_WAYPOINT,
            frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
            params: [0.0; 4],
            x: i32::from(i),
            y: 0,
            z: 25.0,
            autocontinue: true,
        })
        .collect();
    let mut ex = Exchange::new(&items, limits).expect("a mission of 1 to 8 items");
    let deadline = limits.deadline(n);
    let budget = limits.requests(n);
    let mut ended = false;
    let mut round = |ex: &mut Exchange, now: Duration| -> Round {
        // Each poll sends at most one message; more in a row than a reply and a resend
        // would be a loop.
        for _ in 0..4 {
            match ex.poll(now) {
                Poll::Send(h, msg) => {
                    assert!(!ended, "a message sent after the end");
                    assert_eq!((h.system_id, h.component_id), (GCS_SYSTEM, GCS_COMPONENT));
                    if let MavMessage::MISSION_ITEM_INT(it) = *msg {
                        assert!(it.seq < n, "item {} of {n}", it.seq);
                        assert_eq!(
                            ex.vehicle(),
                            Some(Vehicle {
                                system: it.target_system,
                                component: it.target_component
                            })
                        );
                    }
                }
                Poll::Wait(t) => {
                    assert!(!ended, "a wait after the end");
                    assert!(t > now, "a wait until {t:?} at {now:?}");
                    assert!(
                        t <= deadline,
                        "a wait until {t:?} past the deadline {deadline:?}"
                    );
                    return Round::Wait(t);
                }
                Poll::Done(u) => {
                    assert_eq!(u.items, usize::from(n));
                    ended = true;
                    return Round::Ended;
                }
                Poll::Failed(_) => {
                    ended = true;
                    return Round::Ended;
                }
            }
        }
        panic!("four messages to send in a row at {now:?}");
    };
    let mut now = Duration::ZERO;
    while let Some(op) = b.next() {
        if op < 0x40 {
            now += Duration::from_millis(7 * u64::from(op));
        } else {
            for (h, m) in messages(op, &mut b, n) {
                ex.receive(now, &h, &m);
            }
        }
        if let Round::Ended = round(&mut ex, now) {
            break;
        }
        assert!(
            ex.answered() <= budget + 1,
            "{} requests answered",
            ex.answered()
        );
    }
    // The vehicle falls silent: time runs to each wait, and the upload ends by its bound.
    let fell_silent = now;
    for _ in 0..100_000 {
        match round(&mut ex, now) {
            Round::Wait(t) => now = t,
            Round::Ended => {
                assert!(
                    now <= deadline.max(fell_silent),
                    "ended at {now:?}, past the deadline {deadline:?}"
                );
                return;
            }
        }
    }
    panic!("no end after 100 000 rounds of silence");
});
