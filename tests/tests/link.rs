//! The serial link end to end: the host client and the firmware link handler over the
//! in-memory link, clean and with byte faults; every malformed frame kind; retries.

mod common;

use std::collections::BTreeMap;

use common::{paper_cell_graph, paper_graph};
use host_tools::link::{Client, Faults, SimLink};
use host_tools::simulate::{random_requests, run, EventKind, ScenarioConfig, SimLog, Status};
use skyroad_firmware::link::Link;
use skyroad_firmware::{Config, ReferenceSupervisor, Step};
use skyroad_shared::frame::{
    encode, frame_parts, from_payload, to_payload, FrameReader, MAX_FRAME, MAX_PAYLOAD,
};
use skyroad_shared::graph::CRC32;
use skyroad_shared::protocol::{
    Area, Capacity, Command, DeviceFrame, DeviceMsg, Endpoint, FlightInfo, FlightState, HelloInfo,
    HostFrame, LinkError, Refusal, RejectReason, Reply, Restore, RestoredFlight, RestoredRequest,
    StatusInfo, WireEvent, MAX_AREA_IDS, MAX_EVENTS, MAX_PATH, PROTOCOL_VERSION,
};
use skyroad_shared::sign::Key;
use skyroad_shared::GraphView;

fn simulate(cfg: &ScenarioConfig) -> (SimLog, u64) {
    let g = GraphView::from_bytes(paper_graph()).unwrap();
    let faults = (cfg.fault_rate > 0.0).then(|| Faults::new(cfg.fault_rate, cfg.seed));
    let link = SimLink::new(g, cfg.ground_station(), faults).unwrap();
    let mut client = Client::new(link);
    let reqs = random_requests(&g, cfg).unwrap();
    let log = run(&mut client, &g, cfg, &reqs).unwrap();
    (log, client.stats().retransmissions)
}

/// Replays the log's events: no segment is ever held by two flights, no flight is given a
/// closed segment, every served flight is allocated exactly once, and releases only free what
/// the flight holds.
fn check_exclusive(log: &SimLog) {
    let mut owner: BTreeMap<u16, u32> = BTreeMap::new();
    let mut allocations: BTreeMap<u32, usize> = BTreeMap::new();
    let mut closed = std::collections::BTreeSet::new();
    for e in &log.events {
        let Some(uas) = e.uas else {
            for s in &e.segments {
                match e.kind {
                    EventKind::Close => assert!(closed.insert(*s), "{s} closed twice"),
                    EventKind::Reopen => assert!(closed.remove(s), "{s} reopened while open"),
                    other => panic!("{other:?} without a UAS"),
                }
            }
            continue;
        };
        match e.kind {
            EventKind::Allocate => {
                *allocations.entry(uas).or_default() += 1;
                for s in &e.segments {
                    assert!(
                        !closed.contains(s),
                        "step {}: UAS {uas} given closed segment {s}",
                        e.k
                    );
                    if let Some(o) = owner.insert(*s, uas) {
                        panic!("step {}: segment {s} allocated to {uas}, held by {o}", e.k);
                    }
                }
            }
            EventKind::Release => {
                for s in &e.segments {
                    assert_eq!(owner.remove(s), Some(uas), "step {}: release of {s}", e.k);
                }
            }
            _ => {}
        }
    }
    for f in &log.flights {
        let n = allocations.get(&f.uas).copied().unwrap_or(0);
        assert_eq!(
            n,
            usize::from(f.t_alloc.is_some()),
            "UAS {} allocations",
            f.uas
        );
    }
}

#[test]
fn faults_change_no_decision_over_ten_thousand_requests() {
    let clean_cfg = ScenarioConfig {
        uas: 10_000,
        steps: 50_000,
        seed: 11,
        ..ScenarioConfig::default()
    };
    let (clean, clean_retx) = simulate(&clean_cfg);
    assert_eq!(clean_retx, 0);
    assert_eq!(clean.flights.len(), 10_000);
    // The scenario is busy enough to matter: most are served, some wait.
    assert!(clean.served() > 9_000, "served {}", clean.served());
    check_exclusive(&clean);
    let faulty_cfg = ScenarioConfig {
        fault_rate: 0.01,
        ..clean_cfg.clone()
    };
    let (faulty, retx) = simulate(&faulty_cfg);
    assert!(
        retx > 1_000,
        "only {retx} retransmissions: faults not exercised"
    );
    assert_eq!(faulty.flights, clean.flights);
    assert_eq!(faulty.events, clean.events);
    check_exclusive(&faulty);
}

/// Requests that waited (allocated or given up after their submission step) while a request
/// submitted after them was allocated, replayed from the log alone.
fn overtaken(log: &SimLog) -> (usize, usize) {
    let mut end: BTreeMap<u32, (u32, EventKind)> = BTreeMap::new();
    for e in &log.events {
        if let (Some(uas), EventKind::Allocate | EventKind::Reject) = (e.uas, e.kind) {
            end.entry(uas).or_insert((e.k, e.kind));
        }
    }
    let request: BTreeMap<u32, u32> = log.flights.iter().map(|f| (f.uas, f.t_request)).collect();
    let allocated: Vec<(u32, u32)> = end
        .iter()
        .filter(|(_, (_, kind))| *kind == EventKind::Allocate)
        .map(|(&uas, &(k, _))| (k, request[&uas]))
        .collect();
    let waited: Vec<(u32, u32)> = end
        .iter()
        .filter(|(uas, (k, _))| *k > request[uas])
        .map(|(uas, &(k, _))| (request[uas], k))
        .collect();
    let over = waited
        .iter()
        .filter(|&&(t, until)| allocated.iter().any(|&(k, tb)| tb > t && k < until))
        .count();
    (waited.len(), over)
}

#[test]
fn strict_order_serves_no_request_before_an_earlier_waiting_one() {
    let cfg = ScenarioConfig {
        uas: 1500,
        steps: 500,
        seed: 1,
        ..ScenarioConfig::default()
    };
    let (log, _) = simulate(&cfg);
    check_exclusive(&log);
    let (waited, over) = overtaken(&log);
    // The replay can tell: with overtaking, most of the waiting requests are overtaken.
    assert!(
        waited > 100 && over > waited / 2,
        "{waited} waited, {over} overtaken"
    );
    let strict = ScenarioConfig {
        queue: host_tools::simulate::QueueOrder::Strict,
        ..cfg
    };
    let (log, _) = simulate(&strict);
    check_exclusive(&log);
    let (waited, over) = overtaken(&log);
    assert!(waited > 100, "{waited} waited");
    assert_eq!(
        over, 0,
        "strict order: {over} of {waited} waiting requests overtaken"
    );
}

#[test]
fn the_paper_scenario_over_the_link_obeys_algorithm_1() {
    let cfg = ScenarioConfig::default();
    let (log, _) = simulate(&cfg);
    assert_eq!(log.flights.len(), 20);
    check_exclusive(&log);
    for f in &log.flights {
        if let (Some(a), Some(m), Some(c)) = (f.t_alloc, f.t_max, f.t_check) {
            assert_eq!(c, a + m, "Eq. 3 for UAS {}", f.uas);
            assert_eq!(m as usize, f.path.len(), "Rule 1 with alpha = 1");
            assert_eq!(f.path.first(), Some(&(f.start as u16)));
            assert_eq!(f.path.last(), Some(&(f.goal as u16)));
        }
    }
    // Releases happen only at multiples of N_T and at T_check steps.
    let checks: Vec<u32> = log.flights.iter().filter_map(|f| f.t_check).collect();
    for e in log.events.iter().filter(|e| e.kind == EventKind::Release) {
        assert!(e.k % 50 == 0 || checks.contains(&e.k), "release at {}", e.k);
    }
    // Same seed, same log.
    assert_eq!(simulate(&cfg).0, log);
}

/// The paper's own discretisation (one cell a segment, as its MATLAB run moves) has more
/// segments than the reference firmware holds; the host's supervisor runs it, and Algorithm
/// 1's rules hold on it as on the usual graph: T_max is the path's length in cells (Rule 1,
/// alpha 1), T_check = t_alloc + T_max (Eq. 3), releases only at N_T and T_check, no segment
/// held twice.
#[test]
fn the_papers_one_cell_segments_run_on_the_host() {
    let g = GraphView::from_bytes(paper_cell_graph()).unwrap();
    let n = g.segment_count() as usize;
    assert!(
        n > skyroad_firmware::REFERENCE_SEGMENTS,
        "{n} segments: no more than the reference firmware holds"
    );
    let cfg = ScenarioConfig {
        uas: 200,
        steps: 2000,
        seed: 3,
        ..ScenarioConfig::default()
    };
    let link = SimLink::new(g, cfg.ground_station(), None).unwrap();
    let mut client = Client::new(link);
    let reqs = random_requests(&g, &cfg).unwrap();
    let log = run(&mut client, &g, &cfg, &reqs).unwrap();
    check_exclusive(&log);
    assert!(log.served() > 150, "served {}", log.served());
    let mut t_max = Vec::new();
    for f in &log.flights {
        if let (Some(a), Some(m), Some(c)) = (f.t_alloc, f.t_max, f.t_check) {
            assert_eq!(c, a + m, "Eq. 3 for UAS {}", f.uas);
            assert_eq!(m as usize, f.path.len(), "Rule 1 with alpha = 1");
            assert!(f.path.iter().all(|&s| usize::from(s) < n));
            t_max.push(m);
        }
    }
    let checks: Vec<u32> = log.flights.iter().filter_map(|f| f.t_check).collect();
    for e in log.events.iter().filter(|e| e.kind == EventKind::Release) {
        assert!(
            e.k % cfg.clear_every == 0 || checks.contains(&e.k),
            "release at {}",
            e.k
        );
    }
    let (lo, hi) = (t_max.iter().min().unwrap(), t_max.iter().max().unwrap());
    println!(
        "one-cell segments: {n}; T_max from {lo} to {hi} steps over {} flights",
        t_max.len()
    );
}

#[test]
fn late_flights_are_reported_overdue_and_keep_their_segments() {
    let cfg = ScenarioConfig {
        uas: 60,
        steps: 1500,
        late_rate: 0.3,
        seed: 5,
        ..ScenarioConfig::default()
    };
    let (log, _) = simulate(&cfg);
    check_exclusive(&log);
    let overdue: Vec<_> = log
        .events
        .iter()
        .filter(|e| e.kind == EventKind::Overdue)
        .collect();
    assert!(!overdue.is_empty());
    for e in overdue {
        let f = log.flights.iter().find(|f| Some(f.uas) == e.uas).unwrap();
        assert!(e.k >= f.t_check.unwrap());
        assert!(f.t_arrive.is_none_or(|t| t > f.t_check.unwrap()));
    }
    // Late, not lost: every served flight arrives unless it started near the end.
    for f in log.flights.iter().filter(|f| f.t_alloc.is_some()) {
        let (a, m) = (f.t_alloc.unwrap(), f.t_max.unwrap());
        assert!(
            f.status == Status::Arrived || a + 4 * m > cfg.steps,
            "UAS {}",
            f.uas
        );
    }
}

// ---- the link handler directly, frame by frame ----

struct Station {
    sup: Box<ReferenceSupervisor>,
    link: Box<Link>,
    g: GraphView<'static>,
    seq: u32,
}

impl Station {
    fn new() -> Self {
        let g = GraphView::from_bytes(paper_graph()).unwrap();
        let mut sup = Box::new(ReferenceSupervisor::new(Config::DEFAULT));
        sup.attach(&g).unwrap();
        Self {
            sup,
            link: Box::new(Link::new()),
            g,
            seq: 0,
        }
    }

    fn raw(&mut self, bytes: &[u8]) -> Vec<DeviceFrame> {
        let mut out = heapless::Vec::<u8, 8192>::new();
        self.link.receive(&mut *self.sup, &self.g, bytes, &mut out);
        let mut r = FrameReader::<MAX_FRAME>::new();
        let mut frames = Vec::new();
        r.feed(&out, |f| {
            frames.push(from_payload::<DeviceFrame>(f.unwrap().payload).unwrap())
        });
        assert_eq!(r.partial(), 0);
        frames
    }

    fn frame(&mut self, req_id: u32, cmd: Command) -> Vec<u8> {
        let mut buf = [0u8; MAX_FRAME];
        let n = encode(
            &HostFrame {
                seq: self.seq,
                req_id,
                cmd,
            },
            &mut buf,
        )
        .unwrap();
        self.seq += 1;
        buf[..n].to_vec()
    }

    fn call(&mut self, req_id: u32, cmd: Command) -> DeviceMsg {
        let f = self.frame(req_id, cmd);
        let mut got = self.raw(&f);
        assert_eq!(got.len(), 1);
        got.remove(0).msg
    }

    /// Everything observable about the supervisor: the step, and the rest.
    fn state(&self) -> (u32, String) {
        let flights: Vec<_> = self.sup.flights().cloned().collect();
        let waiting: Vec<_> = self.sup.waiting().copied().collect();
        let owners: Vec<_> = (0..self.g.segment_count() as u16)
            .map(|i| (self.sup.owner_of(i), self.sup.is_closed(i)))
            .collect();
        (
            self.sup.now().get(),
            format!("{owners:?} {flights:?} {waiting:?}"),
        )
    }
}

fn reply(m: DeviceMsg) -> Reply {
    match m {
        DeviceMsg::Reply { reply, .. } => reply,
        other => panic!("not a reply: {other:?}"),
    }
}

fn error(m: DeviceMsg) -> (Option<u32>, LinkError) {
    match m {
        DeviceMsg::Error { req_id, error } => (req_id, error),
        other => panic!("not an error: {other:?}"),
    }
}

fn submit(uas: u32, start: u32, goal: u32) -> Command {
    Command::Submit {
        uas,
        start: Endpoint::Segment(start),
        goal: Endpoint::Segment(goal),
        submitted: 0,
        speed_cm_s: 0,
        fixed_wing: false,
    }
}

/// Two segments of the largest component with a path between them.
fn pair(s: &Station) -> (u32, u32) {
    let main: Vec<u32> = (0..s.g.segment_count())
        .filter(|&i| s.g.component(i) == Some(0))
        .collect();
    (main[0], main[main.len() / 2])
}

#[test]
fn commands_before_hello_are_refused() {
    let mut s = Station::new();
    let before = s.state();
    assert_eq!(
        error(s.call(1, Command::Status)),
        (Some(1), LinkError::NoSession)
    );
    let (a, b) = pair(&s);
    assert_eq!(
        error(s.call(2, submit(1, a, b))),
        (Some(2), LinkError::NoSession)
    );
    assert_eq!(s.state(), before);
    match reply(s.call(3, Command::Hello)) {
        Reply::Hello(h) => {
            assert_eq!(h.protocol, PROTOCOL_VERSION);
            assert_eq!(h.graph_crc, s.g.header().crc);
            assert_eq!(h.city_hash, [7; 32]);
            assert_eq!(h.segments, s.g.segment_count());
            assert_eq!(h.n_t, 50);
            assert_eq!(h.capacity.segments, 16_384);
            assert_eq!(h.capacity.path, 256);
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_retried_command_gets_the_same_reply_and_one_allocation() {
    let mut s = Station::new();
    reply(s.call(1, Command::Hello));
    let (a, b) = pair(&s);
    let f = s.frame(2, submit(9, a, b));
    let first = s.raw(&f);
    let after_first = s.state();
    assert!(matches!(
        reply(first[0].msg.clone()),
        Reply::Allocated { .. }
    ));
    // The same frame again (a retry), and the same command under a fresh frame sequence.
    let again = s.raw(&f);
    let f2 = s.frame(2, submit(9, a, b));
    let third = s.raw(&f2);
    assert_eq!(again[0].msg, first[0].msg);
    assert_eq!(third[0].msg, first[0].msg);
    assert!(again[0].seq > first[0].seq && third[0].seq > again[0].seq);
    assert_eq!(s.state(), after_first);
    assert_eq!(s.sup.flights().count(), 1);
    // A new request id for the same UAS is a new command: rejected as a duplicate.
    assert_eq!(
        reply(s.call(3, submit(9, a, b))),
        Reply::Rejected(RejectReason::DuplicateUas)
    );
    // An old id, no longer remembered, is stale; nothing runs.
    for id in 4..4 + 8 {
        reply(s.call(id, Command::Status));
    }
    assert_eq!(
        error(s.call(2, submit(9, a, b))),
        (Some(2), LinkError::StaleRequest)
    );
    assert_eq!(s.state(), after_first);
}

#[test]
fn every_malformed_frame_kind_gets_its_error_and_changes_nothing() {
    let mut s = Station::new();
    reply(s.call(1, Command::Hello));
    let (a, b) = pair(&s);
    reply(s.call(2, submit(5, a, b)));
    let before = s.state();
    let good = s.frame(3, Command::Tick { k: 1 });

    // Bad CRC: one flipped payload bit, in a frame that is valid COBS.
    let mut p = [0u8; 32];
    let n = to_payload(
        &HostFrame {
            seq: 5,
            req_id: 3,
            cmd: Command::Tick { k: 1 },
        },
        &mut p,
    )
    .unwrap();
    let mut flipped = raw_frame(PROTOCOL_VERSION, &p[..n]);
    // [code, version, seq = 5, ...]: 5 ^ 4 = 1 keeps the COBS valid.
    assert_eq!(flipped[2], 5);
    flipped[2] ^= 0x04;
    assert_eq!(
        error(s.raw(&flipped)[0].msg.clone()),
        (None, LinkError::BadCrc)
    );

    // Bad COBS: a code byte pointing past the delimiter.
    assert_eq!(
        error(s.raw(&[0x30, 1, 2, 3, 0])[0].msg.clone()),
        (None, LinkError::BadCobs)
    );
    // Truncated: fewer than version + CRC.
    assert_eq!(
        error(s.raw(&[3, 1, 2, 0])[0].msg.clone()),
        (None, LinkError::Truncated)
    );
    // Cut short: the first half of a good frame, then its delimiter.
    let mut cut = good[..good.len() / 2].to_vec();
    cut.push(0);
    assert!(matches!(
        error(s.raw(&cut)[0].msg.clone()),
        (
            None,
            LinkError::BadCrc | LinkError::BadCobs | LinkError::Truncated
        )
    ));

    // Unknown variant: a valid frame whose command tag does not exist (request id kept).
    let mut body = [0u8; 16];
    let n = to_payload(&(0u32, 44u32), &mut body).unwrap();
    body[n] = 200; // Command variant 200
    let mut f = [0u8; MAX_FRAME];
    let m = frame_parts(&[&body[..n + 1]], &mut f).unwrap();
    assert_eq!(
        error(s.raw(&f[..m])[0].msg.clone()),
        (Some(44), LinkError::BadMessage)
    );

    // Oversized: dropped up to the delimiter.
    let mut long = vec![0x55u8; MAX_FRAME + 100];
    long.push(0);
    assert_eq!(
        error(s.raw(&long)[0].msg.clone()),
        (None, LinkError::Oversized)
    );

    // Wrong version, valid CRC.
    assert_eq!(
        error(
            s.raw(&raw_frame(PROTOCOL_VERSION + 1, &p[..n]))[0]
                .msg
                .clone()
        ),
        (
            None,
            LinkError::VersionMismatch {
                device: PROTOCOL_VERSION
            }
        )
    );

    // Garbage without any delimiter, then the good frame: the garbage spoils only itself.
    let mut junk = vec![0x13u8; 40];
    junk.push(0);
    junk.extend_from_slice(&good);
    let got = s.raw(&junk);
    assert_eq!(got.len(), 2);
    assert!(matches!(got[0].msg, DeviceMsg::Error { req_id: None, .. }));
    assert_eq!(
        s.sup.now(),
        Step(1),
        "the good frame after garbage is served"
    );
    // Apart from the tick, nothing changed.
    assert_eq!(s.state().1, before.1);
    match reply(s.call(46, Command::Status)) {
        Reply::Status(st) => assert_eq!(st.frames_bad, 8),
        other => panic!("{other:?}"),
    }
}

/// A frame built by hand, as a client in another language would: version byte, payload, CRC,
/// then COBS and the delimiter.
fn raw_frame(version: u8, payload: &[u8]) -> Vec<u8> {
    let mut body = vec![version];
    body.extend_from_slice(payload);
    body.extend_from_slice(&CRC32.checksum(&body).to_le_bytes());
    let mut out = Vec::new();
    let mut code_at = 0;
    out.push(1);
    for &b in &body {
        if b == 0 {
            code_at = out.len();
            out.push(1);
        } else {
            out.push(b);
            out[code_at] += 1;
            if out[code_at] == 0xff {
                code_at = out.len();
                out.push(1);
            }
        }
    }
    out.push(0);
    out
}

#[test]
fn arbitrary_chunking_and_interleaved_garbage_are_survived() {
    let mut s = Station::new();
    reply(s.call(1, Command::Hello));
    let mut stream = Vec::new();
    for k in 0..50u32 {
        stream.extend_from_slice(&s.frame(2 + k, Command::Tick { k }));
        if k % 7 == 3 {
            stream.extend_from_slice(&[0x42, 0x99, 0x17]); // garbage before the next frame
        }
    }
    let mut replies = Vec::new();
    let mut out = heapless::Vec::<u8, 65536>::new();
    for chunk in stream.chunks(1 + (stream.len() % 13)) {
        s.link.receive(&mut *s.sup, &s.g, chunk, &mut out);
    }
    let mut r = FrameReader::<MAX_FRAME>::new();
    r.feed(&out, |f| {
        replies.push(from_payload::<DeviceFrame>(f.unwrap().payload).unwrap().msg)
    });
    let served: Vec<u32> = replies
        .iter()
        .filter_map(|m| match m {
            DeviceMsg::Reply { req_id, .. } => Some(*req_id),
            _ => None,
        })
        .collect();
    // Garbage spoils at most the frame it lands in: exactly the frames after it are lost.
    let lost = (0..50u32).filter(|k| k % 7 == 4).count();
    assert_eq!(served.len(), 50 - lost);
    assert_eq!(s.sup.now(), Step(49));
}

// ---- messages ----

fn max_path() -> heapless::Vec<u16, MAX_PATH> {
    (0..MAX_PATH as u16).map(|i| u16::MAX - i).collect()
}

fn every_command() -> Vec<Command> {
    let ids: heapless::Vec<u32, MAX_AREA_IDS> =
        (0..MAX_AREA_IDS as u32).map(|i| u32::MAX - i).collect();
    vec![
        Command::Hello,
        submit(u32::MAX, 0, u32::MAX),
        Command::Submit {
            uas: 1,
            start: Endpoint::Point([1.5, -2.0, f32::MAX]),
            goal: Endpoint::Point([0.0; 3]),
            submitted: u32::MAX,
            speed_cm_s: 0,
            fixed_wing: true,
        },
        Command::Progress {
            uas: 3,
            completed: u16::MAX,
        },
        Command::ProgressAt {
            uas: 3,
            segment: 77,
        },
        Command::Arrived { uas: 4 },
        Command::Cancel { uas: 5 },
        Command::Close(Area::Segments(ids.clone())),
        Command::Reopen(Area::Segments(ids)),
        Command::Close(Area::Box {
            min: [0.0, 1.0, 2.0],
            max: [3.0, 4.0, 5.0],
        }),
        Command::Reopen(Area::Box {
            min: [0.0; 3],
            max: [1e9; 3],
        }),
        Command::Tick { k: u32::MAX },
        Command::Status,
        Command::GetFlight { uas: 6 },
        Command::Poll,
        Command::Cost,
        Command::Version,
        Command::ProgressM {
            uas: u32::MAX,
            metres: f32::MAX,
        },
        Command::Schedule { uas: u32::MAX },
        Command::Restore(Restore::Begin { k: u32::MAX }),
        Command::Restore(Restore::Flight(RestoredFlight {
            slot: u16::MAX,
            request: max_restored_request(),
            t_alloc: u32::MAX,
            t_max: u32::MAX,
            t_check: u32::MAX,
            completed: u16::MAX,
            released: u16::MAX,
            len: u16::MAX,
            path: (0..skyroad_shared::protocol::RESTORE_CHUNK)
                .map(|_| u16::MAX)
                .collect(),
            reported_m: f32::MAX,
            done: true,
            overdue: true,
            conformance: skyroad_shared::protocol::WireConformance::Contingent,
            conflict: true,
        })),
        Command::Restore(Restore::Windows {
            uas: u32::MAX,
            windows: (0..skyroad_shared::protocol::RESTORE_CHUNK)
                .map(|_| skyroad_shared::protocol::WireWindow {
                    after: u16::MAX,
                    ticks: u16::MAX,
                })
                .collect(),
        }),
        Command::Restore(Restore::Path {
            uas: u32::MAX,
            segments: (0..skyroad_shared::protocol::RESTORE_CHUNK)
                .map(|_| u16::MAX)
                .collect(),
        }),
        Command::Restore(Restore::Waiting(max_restored_request())),
        Command::Restore(Restore::End),
    ]
}

fn max_restored_request() -> RestoredRequest {
    RestoredRequest {
        uas: u32::MAX,
        start: u32::MAX,
        goal: u32::MAX,
        submitted: u32::MAX,
        speed_cm_s: u32::MAX,
        fixed_wing: true,
    }
}

fn every_reply() -> Vec<Reply> {
    vec![
        Reply::Hello(HelloInfo {
            protocol: PROTOCOL_VERSION,
            firmware: [1, 2, 3],
            graph_format: 1,
            graph_crc: u32::MAX,
            city_hash: [0xff; 32],
            segments: u32::MAX,
            n_t: 50,
            alpha: f32::MAX,
            max_wait: u32::MAX,
            capacity: Capacity {
                segments: u32::MAX,
                flights: u16::MAX,
                path: u16::MAX,
                queue: u16::MAX,
                events: u16::MAX,
            },
            time: skyroad_shared::protocol::TimeInfo {
                motion: skyroad_shared::protocol::WireMotion::Physical,
                dt_ms: u32::MAX,
                max_speed_cm_s: u32::MAX,
                nonconforming_after_s: u32::MAX,
                contingent_after_s: u32::MAX,
                reservation: skyroad_shared::protocol::WireReservation::TimeWindows {
                    tick_ms: u32::MAX,
                    headway_ticks: u32::MAX,
                },
            },
            boot: u32::MAX,
            fresh: true,
        }),
        Reply::Allocated {
            path: max_path(),
            t_max: u32::MAX,
            t_check: u32::MAX,
            windows: max_windows(),
        },
        Reply::Queued,
        Reply::Rejected(RejectReason::GraphTooLarge),
        Reply::Ack,
        Reply::Area { changed: u32::MAX },
        Reply::Stepped {
            released: true,
            segments_released: u32::MAX,
            served: u32::MAX,
        },
        Reply::Status(StatusInfo {
            k: u32::MAX,
            flights: u16::MAX,
            waiting: u16::MAX,
            reserved: u32::MAX,
            closed: u32::MAX,
            lost_events: u32::MAX,
            frames_ok: u32::MAX,
            frames_bad: u32::MAX,
            stack_peak: u32::MAX,
        }),
        Reply::Flight(FlightInfo {
            uas: u32::MAX,
            state: FlightState::Overdue,
            start: u32::MAX,
            goal: u32::MAX,
            submitted: u32::MAX,
            t_alloc: u32::MAX,
            t_max: u32::MAX,
            t_check: u32::MAX,
            completed: u16::MAX,
            released: u16::MAX,
            path: max_path(),
            speed_cm_s: u32::MAX,
            reported_m: f32::MAX,
            conformance: skyroad_shared::protocol::WireConformance::Contingent,
            slot: u16::MAX,
            fixed_wing: true,
            overdue: true,
            conflict: true,
        }),
        Reply::Schedule(skyroad_shared::protocol::ScheduleInfo {
            uas: u32::MAX,
            t_alloc: u32::MAX,
            entry: (0..MAX_PATH).map(|_| u16::MAX).collect(),
            windows: max_windows(),
        }),
        Reply::Refused(Refusal::TimeWentBackwards { now: u32::MAX }),
        Reply::Refused(Refusal::Internal),
        Reply::Cost {
            execute: u32::MAX,
            frame: u32::MAX,
            check: u32::MAX,
            sign: u32::MAX,
        },
    ]
}

fn max_windows() -> heapless::Vec<skyroad_shared::protocol::WireWindow, MAX_PATH> {
    (0..MAX_PATH)
        .map(|_| skyroad_shared::protocol::WireWindow {
            after: u16::MAX,
            ticks: u16::MAX,
        })
        .collect()
}

fn max_events() -> heapless::Vec<WireEvent, MAX_EVENTS> {
    (0..MAX_EVENTS)
        .map(|_| WireEvent::Allocated {
            uas: u32::MAX,
            t_alloc: u32::MAX,
            t_max: u32::MAX,
            t_check: u32::MAX,
        })
        .collect()
}

#[test]
fn every_message_round_trips_and_the_largest_fits_a_frame() {
    let mut buf = [0u8; MAX_FRAME];
    for (i, cmd) in every_command().into_iter().enumerate() {
        let m = HostFrame {
            seq: u32::MAX,
            req_id: i as u32,
            cmd,
        };
        let n = encode(&m, &mut buf).unwrap_or_else(|e| panic!("{m:?}: {e}"));
        let mut r = FrameReader::<MAX_FRAME>::new();
        let mut got = Vec::new();
        r.feed(&buf[..n], |f| {
            got.push(from_payload::<HostFrame>(f.unwrap().payload).unwrap())
        });
        assert_eq!(got, [m]);
    }
    let mut largest = 0;
    for reply in every_reply() {
        let m = DeviceFrame {
            seq: u32::MAX,
            msg: DeviceMsg::Reply {
                req_id: u32::MAX,
                reply,
                events: max_events(),
                pending: u16::MAX,
                boot: u32::MAX,
            },
        };
        let mut p = [0u8; MAX_PAYLOAD];
        largest = largest.max(to_payload(&m, &mut p).unwrap_or_else(|e| panic!("{m:?}: {e}")));
        let n = encode(&m, &mut buf).unwrap();
        let mut r = FrameReader::<MAX_FRAME>::new();
        let mut got = Vec::new();
        r.feed(&buf[..n], |f| {
            got.push(from_payload::<DeviceFrame>(f.unwrap().payload).unwrap())
        });
        assert_eq!(got, [m]);
    }
    for error in [
        LinkError::BadCobs,
        LinkError::BadCrc,
        LinkError::Truncated,
        LinkError::VersionMismatch { device: 255 },
        LinkError::BadMessage,
        LinkError::Oversized,
        LinkError::NoSession,
        LinkError::StaleRequest,
        LinkError::Capacity,
    ] {
        let m = DeviceFrame {
            seq: 1,
            msg: DeviceMsg::Error {
                req_id: Some(u32::MAX),
                error,
            },
        };
        let n = encode(&m, &mut buf).unwrap();
        let mut r = FrameReader::<MAX_FRAME>::new();
        let mut got = Vec::new();
        r.feed(&buf[..n], |f| {
            got.push(from_payload::<DeviceFrame>(f.unwrap().payload).unwrap())
        });
        assert_eq!(got, [m]);
    }
    assert!(largest <= MAX_PAYLOAD, "largest reply {largest} bytes");
    assert!(
        largest > MAX_PAYLOAD / 2,
        "MAX_PAYLOAD is far too generous: {largest}"
    );
}

// ---- transports and commands ----

/// A ground station behind a real stream: reads until the peer closes, answers everything.
fn serve(mut sock: impl std::io::Read + std::io::Write) {
    let mut st = Station::new();
    let mut buf = [0u8; 512];
    loop {
        let n = match sock.read(&mut buf) {
            Ok(0) | Err(_) => return,
            Ok(n) => n,
        };
        let mut out = heapless::Vec::<u8, 8192>::new();
        st.link.receive(&mut *st.sup, &st.g, &buf[..n], &mut out);
        if sock.write_all(&out).is_err() {
            return;
        }
    }
}

/// `cfg` run over `--link spec` against the station `server` runs, and over the sim link.
fn over_a_socket_equals_sim(spec: &str, server: std::thread::JoinHandle<()>, cfg: &ScenarioConfig) {
    let g = GraphView::from_bytes(paper_graph()).unwrap();
    let mut client = Client::new(host_tools::link::open_device(spec).unwrap());
    let reqs = random_requests(&g, cfg).unwrap();
    let log = run(&mut client, &g, cfg, &reqs).unwrap();
    drop(client);
    server.join().unwrap();
    assert_eq!(log, simulate(cfg).0);
}

#[test]
fn the_scenario_over_tcp_matches_the_sim_link() {
    let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = listener.local_addr().unwrap();
    let server = std::thread::spawn(move || serve(listener.accept().unwrap().0));
    let cfg = ScenarioConfig {
        uas: 10,
        steps: 300,
        ..ScenarioConfig::default()
    };
    over_a_socket_equals_sim(&format!("tcp:{addr}"), server, &cfg);
}

#[test]
fn the_scenario_over_a_unix_socket_matches_the_sim_link() {
    let dir = tempfile::tempdir().unwrap();
    let sock = dir.path().join("station.sock");
    let listener = std::os::unix::net::UnixListener::bind(&sock).unwrap();
    let server = std::thread::spawn(move || serve(listener.accept().unwrap().0));
    over_a_socket_equals_sim(
        &format!("unix:{}", sock.display()),
        server,
        &ScenarioConfig::default(),
    );
}

#[test]
fn the_link_command_answers_in_json_lines() {
    let dir = tempfile::tempdir().unwrap();
    let graph = dir.path().join("g.bin");
    std::fs::write(&graph, paper_graph()).unwrap();
    let cmds = dir.path().join("cmds.jsonl");
    std::fs::write(
        &cmds,
        "# a comment\n\"Status\"\n{\"Submit\":{\"uas\":3,\"start\":{\"Segment\":0},\"goal\":{\"Segment\":999999},\"submitted\":0}}\n{\"Tick\":{\"k\":50}}\n",
    )
    .unwrap();
    let list = host_tools::cmd::link::read_commands(&cmds).unwrap();
    let lines = host_tools::cmd::link::run("sim", Some(&graph), &list, None, None).unwrap();
    assert_eq!(lines.len(), 4, "hello first, then the three commands");
    let v: Vec<serde_json::Value> = lines
        .iter()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert!(v[0]["reply"]["Hello"]["segments"].as_u64().unwrap() > 0);
    assert_eq!(v[1]["reply"]["Status"]["k"], 0);
    assert_eq!(v[2]["reply"]["Rejected"], "NoSuchSegment");
    assert_eq!(v[3]["reply"]["Stepped"]["released"], true);
    // A bad line names the file and the line.
    std::fs::write(&cmds, "\"Status\"\n{\"Tick\":{}}\n").unwrap();
    let e = format!(
        "{:#}",
        host_tools::cmd::link::read_commands(&cmds).unwrap_err()
    );
    assert!(e.contains("cmds.jsonl:2: not a command"), "{e}");
    // sim without a graph is refused with the reason.
    let e = format!(
        "{:#}",
        host_tools::cmd::link::run("sim", None, &list, None, None).unwrap_err()
    );
    assert!(e.contains("--graph"), "{e}");
    let e = format!(
        "{:#}",
        host_tools::link::open_device("carrier-pigeon")
            .err()
            .unwrap()
    );
    assert!(e.contains("expected sim, qemu[:ELF], tcp:HOST:PORT"), "{e}");
}

#[test]
fn simulate_reads_requests_and_refuses_bad_ones() {
    let dir = tempfile::tempdir().unwrap();
    let graph = dir.path().join("g.bin");
    std::fs::write(&graph, paper_graph()).unwrap();
    let g = GraphView::from_bytes(paper_graph()).unwrap();
    let main: Vec<u32> = (0..g.segment_count())
        .filter(|&i| g.component(i) == Some(0))
        .collect();
    let csv = dir.path().join("req.csv");
    std::fs::write(
        &csv,
        format!(
            "uas,t_request,start,goal\n1,3,{},{}\n2,3,{},{}\n",
            main[0], main[40], main[5], main[80]
        ),
    )
    .unwrap();
    let log_path = dir.path().join("log.json");
    let opts = host_tools::cmd::simulate::Options {
        graph: graph.clone(),
        scenario: ScenarioConfig {
            steps: 200,
            ..ScenarioConfig::default()
        },
        requests: Some(csv.clone()),
        link: "sim".into(),
        log: Some(log_path.clone()),
        key_file: None,
        journal: None,
    };
    let out = host_tools::cmd::simulate::run(&opts).unwrap();
    assert_eq!(out.log.flights.len(), 2);
    assert!(out.report.contains("served 2 of 2"), "{}", out.report);
    let log: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&log_path).unwrap()).unwrap();
    for key in [
        "uas",
        "t_request",
        "start",
        "goal",
        "status",
        "t_alloc",
        "path",
        "t_max",
        "t_check",
        "t_arrive",
    ] {
        assert!(log["flights"][0].get(key).is_some(), "flights[0].{key}");
    }
    assert_eq!(log["events"][0]["kind"], "allocate");
    for (text, want) in [
        ("uas,start\n", "expected the header"),
        (
            "uas,t_request,start,goal\n1,2,3\n",
            "req.csv:2: expected 4 fields, got 3",
        ),
        (
            "uas,t_request,start,goal\n1,x,3,4\n",
            "req.csv:2: t_request: expected a non-negative integer",
        ),
        (
            "uas,t_request,start,goal\n1,2,3,4\n1,5,6,7\n",
            "UAS 1 appears twice",
        ),
    ] {
        std::fs::write(&csv, text).unwrap();
        let _ = std::fs::remove_file(&log_path);
        let e = format!("{:#}", host_tools::cmd::simulate::run(&opts).unwrap_err());
        assert!(e.contains(want), "{text:?}: {e}");
        assert!(!log_path.exists(), "no log after a failure");
    }
}

#[test]
fn overlapping_closures_keep_the_airspace_closed_until_the_last_ends() {
    // The same box closed over 100..200 and over 150..300: the reopening at 200 ends one
    // closure only, and the box stays closed until 300.
    let a: host_tools::simulate::Closure = "100:200:0,0,0,200,455,40".parse().unwrap();
    let b: host_tools::simulate::Closure = "150:300:0,0,0,200,455,40".parse().unwrap();
    let cfg = ScenarioConfig {
        uas: 300,
        steps: 500,
        seed: 5,
        closures: vec![a, b],
        ..ScenarioConfig::default()
    };
    let (log, _) = simulate(&cfg);
    check_exclusive(&log);
    let g = GraphView::from_bytes(paper_graph()).unwrap();
    let boxed: Vec<u16> = (0..g.segment_count())
        .filter(|&s| a.contains(&g, s))
        .map(|s| s as u16)
        .collect();
    let at = |kind: EventKind, k: u32| {
        log.events
            .iter()
            .filter(|e| e.kind == kind && e.k == k)
            .map(|e| e.segments.clone())
            .collect::<Vec<_>>()
    };
    assert_eq!(at(EventKind::Close, 100), vec![boxed.clone()]);
    assert_eq!(
        at(EventKind::Close, 150),
        vec![Vec::<u16>::new()],
        "already closed"
    );
    assert_eq!(
        at(EventKind::Reopen, 200),
        vec![Vec::<u16>::new()],
        "one closure is left"
    );
    assert_eq!(at(EventKind::Reopen, 300), vec![boxed.clone()]);
    let mut during = 0;
    for e in log.events.iter().filter(|e| e.kind == EventKind::Allocate) {
        if (100..300).contains(&e.k) {
            during += 1;
            assert!(
                !e.segments.iter().any(|s| boxed.contains(s)),
                "step {}: UAS {:?} routed through airspace closed until 300",
                e.k,
                e.uas
            );
        }
    }
    assert!(during > 50, "{during} allocations while closed");
}

#[test]
fn the_wire_rules_of_the_protocol_document_hold() {
    let mut s = Station::new();
    let h = match reply(s.call(1, Command::Hello)) {
        Reply::Hello(h) => h,
        other => panic!("{other:?}"),
    };
    assert_eq!((h.alpha, h.max_wait), (1.0, 50));
    let (a, b) = pair(&s);
    // A remembered id with another command is refused, not answered with the other reply.
    let allocated = reply(s.call(2, submit(9, a, b)));
    assert!(matches!(allocated, Reply::Allocated { .. }));
    let before = s.state();
    assert_eq!(
        error(s.call(2, Command::Status)),
        (Some(2), LinkError::RequestIdReused)
    );
    assert_eq!(
        error(s.call(2, submit(10, a, b))),
        (Some(2), LinkError::RequestIdReused)
    );
    assert_eq!(s.state(), before);
    // An unused id below the newest is stale.
    reply(s.call(10, Command::Status));
    assert_eq!(
        error(s.call(5, Command::Status)),
        (Some(5), LinkError::StaleRequest)
    );
    // Tick to the current step: nothing runs again; past a release step: refused.
    let t_check = s.sup.flight(9).unwrap().t_check.get();
    assert_eq!(
        reply(s.call(11, Command::Tick { k: 0 })),
        Reply::Stepped {
            released: false,
            segments_released: 0,
            served: 0
        }
    );
    assert_eq!(
        reply(s.call(12, Command::Tick { k: t_check + 1 })),
        Reply::Refused(Refusal::SkipsReleaseStep {
            next: t_check.min(50)
        })
    );
    assert_eq!(s.sup.now(), Step(0));
    // Boxes: inverted and NaN refused; inclusive bounds; nested closures.
    for (min, max) in [
        ([10.0, 0.0, 0.0], [0.0, 10.0, 10.0]),
        ([0.0, f32::NAN, 0.0], [10.0, 10.0, 10.0]),
    ] {
        assert_eq!(
            reply(s.call(
                13 + u32::from(min[0] == 0.0),
                Command::Close(Area::Box { min, max })
            )),
            Reply::Refused(Refusal::BadBox)
        );
    }
    let c = s.g.center(a).unwrap();
    let point = Area::Box { min: c, max: c };
    let ids = |v: &[u32]| Area::Segments(heapless::Vec::from_slice(v).unwrap());
    assert_eq!(
        reply(s.call(20, Command::Close(point.clone()))),
        Reply::Area { changed: 1 },
        "a box whose bounds are a segment's centre holds that segment"
    );
    assert_eq!(
        reply(s.call(21, Command::Close(ids(&[a, a])))),
        Reply::Area { changed: 0 }
    );
    assert_eq!(
        reply(s.call(22, Command::Reopen(point))),
        Reply::Area { changed: 0 }
    );
    assert!(s.sup.is_closed(a as u16), "one closure still covers it");
    assert_eq!(
        reply(s.call(23, Command::Reopen(ids(&[a])))),
        Reply::Area { changed: 1 }
    );
    // Progress at a segment outside the graph names it.
    assert_eq!(
        reply(s.call(
            24,
            Command::ProgressAt {
                uas: 9,
                segment: u32::MAX
            }
        )),
        Reply::Refused(Refusal::NotASegment(u32::MAX))
    );
}

#[test]
fn a_full_flight_table_is_refused_at_once() {
    let g = GraphView::from_bytes(paper_graph()).unwrap();
    let mut sup = Box::new(skyroad_firmware::Supervisor::<16_384, 2, 256, 4>::new(
        Config::DEFAULT,
    ));
    sup.attach(&g).unwrap();
    let mut link: Box<Link> = Box::new(Link::new());
    let mut seq = 0;
    let mut call = |req_id: u32, cmd: Command| {
        let mut buf = [0u8; MAX_FRAME];
        let n = encode(&HostFrame { seq, req_id, cmd }, &mut buf).unwrap();
        seq += 1;
        let mut out = heapless::Vec::<u8, 4096>::new();
        link.receive(&mut *sup, &g, &buf[..n], &mut out);
        let mut got = None;
        FrameReader::<MAX_FRAME>::new().feed(&out, |f| {
            got = Some(from_payload::<DeviceFrame>(f.unwrap().payload).unwrap().msg)
        });
        reply(got.unwrap())
    };
    call(1, Command::Hello);
    let main: Vec<u32> = (0..g.segment_count())
        .filter(|&i| g.component(i) == Some(0))
        .collect();
    // Two flights on disjoint short paths fill the table.
    let mut id = 2;
    let mut flying = 0;
    for w in main.windows(2).step_by(50) {
        if flying == 2 {
            break;
        }
        id += 1;
        if let Reply::Allocated { .. } = call(id, submit(100 + id, w[0], w[1])) {
            flying += 1;
        }
    }
    assert_eq!(flying, 2);
    id += 1;
    assert_eq!(
        call(id, submit(1, main[3], main[main.len() - 3])),
        Reply::Rejected(RejectReason::FlightsFull)
    );
}

#[test]
fn closed_airspace_is_avoided_until_reopened() {
    let closure: host_tools::simulate::Closure = "100:400:0,0,0,200,455,40".parse().unwrap();
    let cfg = ScenarioConfig {
        uas: 200,
        steps: 600,
        seed: 3,
        closures: vec![closure],
        ..ScenarioConfig::default()
    };
    let (log, _) = simulate(&cfg);
    check_exclusive(&log);
    let closed: Vec<u16> = log
        .events
        .iter()
        .find(|e| e.kind == EventKind::Close)
        .map(|e| e.segments.clone())
        .unwrap();
    assert!(closed.len() > 50, "{} segments closed", closed.len());
    let reopened = log
        .events
        .iter()
        .find(|e| e.kind == EventKind::Reopen)
        .unwrap();
    assert_eq!((reopened.k, &reopened.segments), (400, &closed));
    let mut during = 0;
    let mut after = 0;
    for e in log.events.iter().filter(|e| e.kind == EventKind::Allocate) {
        let crosses = e.segments.iter().any(|s| closed.contains(s));
        if (100..400).contains(&e.k) {
            during += 1;
            assert!(
                !crosses,
                "step {}: UAS {:?} routed through closed airspace",
                e.k, e.uas
            );
        } else if e.k >= 400 {
            after += usize::from(crosses);
        }
    }
    assert!(during > 50);
    assert!(after > 0, "reopened airspace is used again");
    // Requests from or to the closed box are refused while it is closed.
    assert!(log
        .flights
        .iter()
        .any(|f| f.status == Status::Rejected && (100..400).contains(&f.t_request)));
}

/// A peer that never answers but floods the line (a UART at the wrong baud rate).
struct Flood {
    pattern: fn(usize) -> u8,
    at: usize,
}

impl host_tools::link::Transport for Flood {
    fn send(&mut self, _: &[u8]) -> std::io::Result<()> {
        Ok(())
    }
    fn recv(&mut self, buf: &mut [u8], _: std::time::Duration) -> std::io::Result<usize> {
        for b in buf.iter_mut().take(64) {
            *b = (self.pattern)(self.at);
            self.at += 1;
        }
        Ok(buf.len().min(64))
    }
}

#[test]
fn the_client_gives_up_at_its_deadline_while_the_peer_floods() {
    type Pattern = fn(usize) -> u8;
    let patterns: [(&str, Pattern); 3] = [
        ("zeros", |_| 0),
        ("random bytes", |i| {
            (i.wrapping_mul(2_654_435_761) >> 13) as u8
        }),
        ("no delimiter", |i| 1 + (i % 255) as u8),
    ];
    for (name, pattern) in patterns {
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let mut c = Client::new(Flood { pattern, at: 0 });
            c.timeout = std::time::Duration::from_millis(30);
            c.max_attempts = 3;
            let t0 = std::time::Instant::now();
            let r = c.call(Command::Status);
            let _ = tx.send((r.map(|_| ()).map_err(|e| e.to_string()), t0.elapsed()));
        });
        let (r, took) = rx
            .recv_timeout(std::time::Duration::from_secs(30))
            .unwrap_or_else(|_| panic!("{name}: the client still waits after 30 s"));
        let e = r.expect_err(name);
        assert!(e.contains("no reply after 3 attempts"), "{name}: {e}");
        // 3 attempts of at most 30 ms: far below a second, however loaded the machine.
        assert!(
            took < std::time::Duration::from_secs(10),
            "{name}: {took:?}"
        );
        if name != "zeros" {
            assert!(e.contains("bytes arrived but held no reply"), "{name}: {e}");
        }
    }
}

#[test]
fn the_session_rules_of_the_protocol_document_hold() {
    let mut s = Station::new();
    // The device's seq starts at 0 and counts every frame it sends, errors and cache replays
    // included, across sessions.
    let f = s.frame(1, Command::Status);
    assert_eq!(s.raw(&f)[0].seq, 0, "NoSession error is frame 0");
    let hello = s.frame(5, Command::Hello);
    assert_eq!(s.raw(&hello)[0].seq, 1);
    // Hello is never answered from the cache: the same frame runs again and still answers.
    let again = s.raw(&hello);
    assert!(matches!(reply(again[0].msg.clone()), Reply::Hello(_)));
    assert_eq!(again[0].seq, 2);
    // After Hello, its id is the newest: a smaller one is stale, a larger one runs.
    assert_eq!(
        error(s.call(4, Command::Status)),
        (Some(4), LinkError::StaleRequest)
    );
    let st = s.frame(6, Command::Status);
    let first = s.raw(&st);
    let replay = s.raw(&st);
    assert_eq!(
        first[0].msg, replay[0].msg,
        "a retry is answered from the cache"
    );
    assert_eq!(replay[0].seq, first[0].seq + 1);
    // Status counters: frames_ok counts acted-on frames (replays and the Status frame
    // itself); frames_bad every Error (NoSession and StaleRequest included).
    match reply(s.call(7, Command::Status)) {
        // ok: hello x2, status 6, its replay, this status; bad: NoSession, StaleRequest.
        Reply::Status(st) => assert_eq!((st.frames_ok, st.frames_bad), (5, 2)),
        other => panic!("{other:?}"),
    }
    // Request ids do not wrap: after 0xFFFFFFFF every id is stale until the next Hello.
    reply(s.call(u32::MAX, Command::Poll));
    assert_eq!(
        error(s.call(0, Command::Poll)),
        (Some(0), LinkError::StaleRequest)
    );
    assert!(matches!(reply(s.call(0, Command::Hello)), Reply::Hello(_)));
    assert_eq!(reply(s.call(1, Command::Poll)), Reply::Ack);
    // Progress for a request still waiting is UnknownFlight; completed may equal the path
    // length; Cancel frees the path at once with no Released event.
    let (a, b) = pair(&s);
    let Reply::Allocated { path, .. } = reply(s.call(2, submit(1, a, b))) else {
        panic!("no allocation")
    };
    let start = u32::from(path[1]);
    match reply(s.call(3, submit(2, start, b))) {
        Reply::Queued => {}
        other => panic!("expected a wait behind UAS 1: {other:?}"),
    }
    assert_eq!(
        reply(s.call(
            4,
            Command::Progress {
                uas: 2,
                completed: 1
            }
        )),
        Reply::Refused(Refusal::UnknownFlight)
    );
    let len = path.len() as u16;
    assert_eq!(
        reply(s.call(
            5,
            Command::Progress {
                uas: 1,
                completed: len
            }
        )),
        Reply::Ack
    );
    let DeviceMsg::Reply { events, .. } = s.call(6, Command::Cancel { uas: 1 }) else {
        panic!()
    };
    assert!(
        events.is_empty(),
        "no Released event for a cancel: {events:?}"
    );
    assert!(path.iter().all(|&x| s.sup.owner_of(x).is_none()));
}

#[test]
fn the_event_queue_drops_what_does_not_fit_and_counts_it() {
    // More events than the 128 the device queues: the overflow is counted as lost, and
    // every event is delivered, still queued, or counted.
    let mut s = Station::new();
    reply(s.call(1, Command::Hello));
    let main: Vec<u32> = (0..s.g.segment_count())
        .filter(|&i| s.g.component(i) == Some(0))
        .collect();
    // Flights on short paths, then closures of their segments: one PathBlocked each.
    let mut id = 2;
    let mut flights = Vec::new();
    for w in main.windows(2).step_by(7) {
        if flights.len() == 64 {
            break;
        }
        id += 1;
        let uas = 1000 + id;
        if let Reply::Allocated { path, .. } = reply(s.call(id, submit(uas, w[0], w[1]))) {
            flights.push((uas, path));
        }
    }
    assert!(flights.len() >= 40, "{} flights", flights.len());
    // Closing the whole airspace blocks every flight: one PathBlocked each, while a reply
    // carries 8; without Poll the rest pile up on the device.
    let all = Area::Box {
        min: [f32::NEG_INFINITY; 3],
        max: [f32::INFINITY; 3],
    };
    let mut delivered = 0;
    let mut pending = 0;
    for _ in 0..4 {
        for cmd in [Command::Close(all.clone()), Command::Reopen(all.clone())] {
            id += 1;
            let DeviceMsg::Reply {
                events, pending: p, ..
            } = s.call(id, cmd)
            else {
                panic!()
            };
            delivered += events.len();
            pending = p;
        }
    }
    let generated = 4 * flights.len();
    // The Status reply carries events too (events ride on any reply).
    let DeviceMsg::Reply {
        reply: Reply::Status(st),
        events,
        ..
    } = s.call(id + 1, Command::Status)
    else {
        panic!()
    };
    delivered += events.len();
    let lost = st.lost_events as usize;
    assert!(
        usize::from(pending) > 100,
        "the queue filled: {pending} pending"
    );
    assert!(lost > 0, "events beyond 128 are counted as lost");
    // Everything generated is delivered, still queued, or counted as lost: nothing vanishes.
    let DeviceMsg::Reply {
        events, pending: p, ..
    } = s.call(id + 2, Command::Poll)
    else {
        panic!()
    };
    assert_eq!(delivered + usize::from(p) + events.len() + lost, generated);
}

/// A device built with the next protocol version, as `docs/protocol.md` says one behaves: it
/// answers every frame of ours with `Error { req_id: None, VersionMismatch { device } }` in a
/// frame carrying its own version byte.
struct NextVersionDevice {
    seq: u32,
    out: Vec<u8>,
    frames_in: usize,
}

impl host_tools::link::Transport for NextVersionDevice {
    fn send(&mut self, bytes: &[u8]) -> std::io::Result<()> {
        let mut r = FrameReader::<MAX_FRAME>::new();
        let mut n = 0;
        r.feed(bytes, |_| n += 1);
        for _ in 0..n {
            self.frames_in += 1;
            let msg = DeviceFrame {
                seq: self.seq,
                msg: DeviceMsg::Error {
                    req_id: None,
                    error: LinkError::VersionMismatch {
                        device: PROTOCOL_VERSION + 1,
                    },
                },
            };
            self.seq += 1;
            let mut p = [0u8; 64];
            let len = to_payload(&msg, &mut p).unwrap();
            self.out.extend(raw_frame(PROTOCOL_VERSION + 1, &p[..len]));
        }
        Ok(())
    }
    fn recv(&mut self, buf: &mut [u8], _: std::time::Duration) -> std::io::Result<usize> {
        let n = self.out.len().min(buf.len());
        buf[..n].copy_from_slice(&self.out[..n]);
        self.out.drain(..n);
        Ok(n)
    }
    fn synchronous(&self) -> bool {
        true
    }
}

#[test]
fn a_device_of_another_protocol_version_is_named_at_once() {
    let mut dev = NextVersionDevice {
        seq: 0,
        out: Vec::new(),
        frames_in: 0,
    };
    let mut c = Client::new(&mut dev);
    let e = c.hello().unwrap_err();
    assert!(
        matches!(e, host_tools::link::ClientError::VersionSkew { device } if device == PROTOCOL_VERSION + 1),
        "{e:?}"
    );
    assert_eq!(
        e.to_string(),
        format!(
            "the device speaks protocol {}, this host speaks protocol {PROTOCOL_VERSION}",
            PROTOCOL_VERSION + 1
        )
    );
    drop(c);
    assert_eq!(dev.frames_in, 1, "no retry: the answer was an intact frame");
    // Our device, meeting a host of another version (a frame with another version byte and
    // a good CRC), answers in its own version, and our client names the skew the same way.
    let mut s = Station::new();
    let mut p = [0u8; 64];
    let n = to_payload(
        &HostFrame {
            seq: 0,
            req_id: 1,
            cmd: Command::Hello,
        },
        &mut p,
    )
    .unwrap();
    let got = s.raw(&raw_frame(PROTOCOL_VERSION + 1, &p[..n]));
    assert_eq!(
        got[0].msg,
        DeviceMsg::Error {
            req_id: None,
            error: LinkError::VersionMismatch {
                device: PROTOCOL_VERSION
            }
        }
    );
}

#[test]
fn version_answers_the_firmware_protocol_and_graph_format() {
    let g = GraphView::from_bytes(paper_graph()).unwrap();
    let mut c = Client::new(SimLink::new(g, Config::DEFAULT, None).unwrap());
    c.hello().unwrap();
    let a = c.call(Command::Version).unwrap();
    assert_eq!(
        a.reply,
        Reply::Version(skyroad_shared::protocol::VersionInfo {
            protocol: PROTOCOL_VERSION,
            firmware: skyroad_firmware::link::FIRMWARE_VERSION,
            graph_format: skyroad_shared::graph::FORMAT_VERSION,
        })
    );
    // Before a hello it is refused like any command but hello.
    let mut s = Station::new();
    let f = s.frame(1, Command::Version);
    assert!(matches!(
        s.raw(&f)[0].msg,
        DeviceMsg::Error {
            error: LinkError::NoSession,
            ..
        }
    ));
}

#[test]
fn physical_motion_over_protocol_3_speeds_metres_schedules_and_conformance() {
    use skyroad_firmware::motion::{self, Motion};
    use skyroad_shared::protocol::{WireConformance, WireMotion};
    let g = GraphView::from_bytes(paper_graph()).unwrap();
    let cfg = Config {
        motion: Motion::Physical,
        ..Config::DEFAULT
    };
    let mut c = Client::new(SimLink::new(g, cfg, None).unwrap());
    let hello = c.hello().unwrap();
    assert_eq!(hello.time.motion, WireMotion::Physical);
    assert_eq!((hello.time.dt_ms, hello.time.max_speed_cm_s), (1000, 1000));
    // Two segments far apart in the largest component.
    let n = g.segment_count();
    let main: Vec<u32> = (0..n).filter(|&s| g.component(s) == Some(0)).collect();
    let (start, goal) = (main[0], main[main.len() / 2]);
    let submit = |uas, speed_cm_s| Command::Submit {
        uas,
        start: Endpoint::Segment(start),
        goal: Endpoint::Segment(goal),
        submitted: 0,
        speed_cm_s,
        fixed_wing: false,
    };
    assert_eq!(
        c.call(submit(1, 1001)).unwrap().reply,
        Reply::Rejected(RejectReason::SpeedAboveMax)
    );
    let Reply::Allocated { path, t_max, .. } = c.call(submit(1, 500)).unwrap().reply else {
        panic!("not allocated")
    };
    // Rule 1 in seconds: the path's length at 5 m/s in 1 s steps.
    let length = motion::length_m(&g, &path);
    assert!(length > 50.0, "{length} m");
    assert_eq!(t_max, motion::t_max_steps(length, 5.0, 1.0, 1.0));
    // The schedule: one entry step per segment, from the geometry, non-decreasing, the last
    // one before T_max.
    let Reply::Schedule(s) = c.call(Command::Schedule { uas: 1 }).unwrap().reply else {
        panic!("no schedule")
    };
    let want: Vec<u16> = motion::entry_steps(&g, &path, 5.0, 1.0)
        .map(|t| t as u16)
        .collect();
    assert_eq!(s.entry.to_vec(), want);
    assert!(s.entry.windows(2).all(|w| w[0] <= w[1]));
    assert!(u32::from(*s.entry.last().unwrap()) <= t_max);
    // Progress in metres completes the segments left behind.
    let at = 0.6 * length;
    assert_eq!(
        c.call(Command::ProgressM { uas: 1, metres: at })
            .unwrap()
            .reply,
        Reply::Ack
    );
    let Reply::Flight(f) = c.call(Command::GetFlight { uas: 1 }).unwrap().reply else {
        panic!()
    };
    assert_eq!(f.completed, motion::completed_at(&g, &path, at));
    assert_eq!((f.reported_m, f.speed_cm_s), (at, 500));
    assert_eq!(
        c.call(Command::ProgressM {
            uas: 1,
            metres: f32::NAN
        })
        .unwrap()
        .reply,
        Reply::Refused(Refusal::BadDistance)
    );
    // It stays at 60%: late from 0.6 * length / 5 s after allocation on, Nonconforming 10 s
    // after that, Contingent 60 s after it; the events arrive over the wire in that order.
    let mut seen = Vec::new();
    for k in 1..=(t_max + 80) {
        for e in c.call(Command::Tick { k }).unwrap().events {
            match e {
                WireEvent::Nonconforming { .. }
                | WireEvent::Contingent { .. }
                | WireEvent::Conforming { .. } => seen.push((k, e)),
                _ => {}
            }
        }
    }
    let on_plan = (at / 5.0).floor() as u32;
    assert_eq!(
        seen,
        vec![
            (
                on_plan + 11,
                WireEvent::Nonconforming { uas: 1, late_s: 10 }
            ),
            (on_plan + 61, WireEvent::Contingent { uas: 1, late_s: 60 }),
        ],
        "on plan until step {on_plan}"
    );
    let Reply::Flight(f) = c.call(Command::GetFlight { uas: 1 }).unwrap().reply else {
        panic!()
    };
    assert_eq!(f.conformance, WireConformance::Contingent);
}

/// The physical scenario replayed from its log alone: speeds, Rule 1 in seconds, no segment
/// completed sooner than the speed allows, releases only behind the flight, conformance
/// states at exactly the steps the reported positions put them, in their order.
#[test]
fn physical_motion_scenarios_replay_consistently_from_their_logs() {
    use host_tools::simulate::MotionMode;
    use skyroad_firmware::motion;
    let g = GraphView::from_bytes(paper_graph()).unwrap();
    for (late_rate, jitter) in [(0.0, 0.0), (0.05, 0.5), (0.4, 0.3)] {
        let cfg = ScenarioConfig {
            uas: 300,
            steps: 600,
            seed: 3,
            late_rate,
            speed_jitter: jitter,
            motion: MotionMode::Physical,
            ..ScenarioConfig::default()
        };
        let (log, _) = simulate(&cfg);
        check_exclusive(&log);
        assert!(log.served() > 250, "served {}", log.served());
        let mut arrived = 0;
        for f in log.flights.iter().filter(|f| f.t_alloc.is_some()) {
            let v = f.speed_cm_s.expect("physical flights record their speed") as f32 / 100.0;
            assert!(v <= 10.0 && v >= 10.0 * (1.0 - jitter as f32) - 0.01, "{v}");
            let (t_alloc, path) = (f.t_alloc.unwrap(), &f.path);
            let length = motion::length_m(&g, path);
            // Rule 1 in seconds (dt 1 s, alpha 1), Eq. 3.
            assert_eq!(f.t_max, Some(motion::t_max_steps(length, v, 1.0, 1.0)));
            assert_eq!(f.t_check, Some(t_alloc + f.t_max.unwrap()));
            // Never faster than the speed: segment i completed at k needs (k - t_alloc) * v
            // metres at least.
            for (i, &k) in f.moves.iter().enumerate() {
                let flown = (k - t_alloc) as f32 * v;
                assert!(
                    usize::from(motion::completed_at(&g, path, flown + 1e-3)) > i
                        || flown + 1e-3 >= length,
                    "UAS {}: segment {i} completed at {k} after {flown} m",
                    f.uas
                );
            }
            if let Some(t) = f.t_arrive {
                arrived += 1;
                assert!(
                    (t - t_alloc) as f32 * v + 1e-3 >= length,
                    "UAS {} too fast",
                    f.uas
                );
                // On time unless held back.
                if late_rate == 0.0 {
                    assert_eq!(Some(t), f.t_check, "UAS {}", f.uas);
                }
            }
        }
        assert!(arrived > 200, "{arrived} arrived");
        // Releases only behind the flight.
        let flights: BTreeMap<u32, _> = log.flights.iter().map(|f| (f.uas, f)).collect();
        for e in log.events.iter().filter(|e| e.kind == EventKind::Release) {
            let f = flights[&e.uas.unwrap()];
            for s in &e.segments {
                let pos = f.path.iter().position(|p| p == s).unwrap();
                assert!(f.moves.get(pos).is_some_and(|&m| m <= e.k));
            }
        }
        // Conformance exactly as defined, from the reported positions alone: at every step
        // from allocation until arrival (a flight's last report standing on the steps it is
        // held back), lateness = elapsed - reported metres / speed, at least 0; more than
        // 60 s is Contingent for good, more than 10 s Nonconforming, else Conforming; each
        // change is one event at that step, and there are no others.
        let steps = cfg.steps;
        for f in log.flights.iter().filter(|f| f.t_alloc.is_some()) {
            let (t_alloc, v) = (f.t_alloc.unwrap(), f.speed_cm_s.unwrap() as f32 / 100.0);
            let mut want = Vec::new();
            let (mut now, mut reported, mut next) = (EventKind::Conforming, 0.0f32, 0);
            for k in t_alloc..f.t_arrive.unwrap_or(steps) {
                while let Some(&(at, m)) = f.reported.get(next).filter(|r| r.0 <= k) {
                    assert!(at > t_alloc, "UAS {}: a report before it flew", f.uas);
                    reported = m;
                    next += 1;
                }
                let late = ((k - t_alloc) as f32 * 1.0 - reported / v).max(0.0);
                let then = match now {
                    EventKind::Contingent => EventKind::Contingent,
                    _ if late > 60.0 => EventKind::Contingent,
                    _ if late > 10.0 => EventKind::Nonconforming,
                    _ => EventKind::Conforming,
                };
                if then != now {
                    want.push((k, then));
                    now = then;
                }
            }
            let got: Vec<(u32, EventKind)> = log
                .events
                .iter()
                .filter(|e| e.uas == Some(f.uas))
                .filter(|e| {
                    matches!(
                        e.kind,
                        EventKind::Nonconforming | EventKind::Contingent | EventKind::Conforming
                    )
                })
                .map(|e| (e.k, e.kind))
                .collect();
            assert_eq!(got, want, "UAS {}: conformance events", f.uas);
        }
        // Conformance: none on time; Conforming only after Nonconforming; nothing after
        // Contingent.
        let mut state: BTreeMap<u32, EventKind> = BTreeMap::new();
        let mut changes = 0;
        for e in &log.events {
            let (Some(uas), kind) = (e.uas, e.kind) else {
                continue;
            };
            if !matches!(
                kind,
                EventKind::Nonconforming | EventKind::Contingent | EventKind::Conforming
            ) {
                continue;
            }
            changes += 1;
            let before = state.get(&uas).copied();
            assert_ne!(
                before,
                Some(EventKind::Contingent),
                "UAS {uas} after contingent"
            );
            if kind == EventKind::Conforming {
                assert_eq!(before, Some(EventKind::Nonconforming), "UAS {uas}");
            }
            state.insert(uas, kind);
        }
        // No flight beats the straight line between its start and goal at its speed.
        let (mean, p95) = log.air_over_straight(&g).unwrap();
        assert!(mean >= 1.0 && p95 >= mean, "{mean} {p95}");
        let line = log.conformance_line(1000);
        assert!(log.table().contains(&line));
        if late_rate == 0.0 {
            assert_eq!(changes, 0, "on-time flights are always conforming");
            let all = log.served();
            assert!(
                line.starts_with(&format!("conformance: {all} of {all} flights conforming throughout (100.0%); 0 excursions, 0 contingent")),
                "{line}"
            );
        }
        if late_rate >= 0.4 {
            assert!(
                state.values().any(|&k| k == EventKind::Contingent),
                "a 40% hold-back makes some flights contingent"
            );
        }
    }
}

// ---- signed frames (docs/protocol.md, "Signing") ----

/// A host frame signed with `key` as `link` at `ts`.
fn signed_frame(seq: u32, req_id: u32, cmd: Command, key: &Key, link: u8, ts: u64) -> Vec<u8> {
    let mut f = [0u8; MAX_FRAME];
    let m = skyroad_shared::frame::encode_signed(
        &HostFrame { seq, req_id, cmd },
        Some((key, link, ts)),
        &mut f,
    )
    .unwrap();
    f[..m].to_vec()
}

/// The decoded bytes of a frame (COBS undone, delimiter dropped).
fn decoded(frame: &[u8]) -> Vec<u8> {
    let mut b = frame[..frame.len() - 1].to_vec();
    let n = cobs::decode_in_place(&mut b).unwrap();
    b.truncate(n);
    b
}

/// A frame from decoded bytes whose last four (the CRC) are recomputed: a change a CRC
/// does not catch, as a forger's would be.
fn reframed(mut body: Vec<u8>) -> Vec<u8> {
    body.truncate(body.len() - 4);
    raw_frame(body[0], &body[1..])
}

/// With a key provisioned, the device obeys only frames signed with it, newer than the last
/// on their link, and signs its replies; a wrong key, a replayed frame, a truncated
/// signature, a flipped bit in the signature and an unsigned frame each get their error and
/// change nothing; a device without a key refuses signed frames.
#[test]
fn signed_frames_are_obeyed_and_forged_replayed_or_unsigned_ones_change_nothing() {
    let key = Key::new([0x42; 32]);
    let mut s = Station::new();
    *s.link = Link::with_key(Some(key.clone()));
    s.link.set_boot(0x5eed_b007);
    let hello = signed_frame(0, 1, Command::Hello, &key, 1, 100);
    let mut out = heapless::Vec::<u8, 8192>::new();
    s.link.receive(&mut *s.sup, &s.g, &hello, &mut out);
    // The reply is signed with the key, by the device's link, after the host's timestamp.
    let mut r = FrameReader::<MAX_FRAME>::new();
    let mut sigs = Vec::new();
    r.feed(&out, |f| {
        let f = f.unwrap();
        let sig = f.signature.expect("a signed reply");
        let mut replay = skyroad_shared::sign::Replay::<1>::new();
        skyroad_shared::sign::verify(&key, f.body, &sig, &mut replay).unwrap();
        sigs.push(sig);
    });
    assert_eq!((sigs[0].link, sigs[0].timestamp > 100), (0, true));
    let (a, b) = pair(&s);
    // Nothing but the attestation of this boot until the session has made it.
    let early = signed_frame(1, 2, submit(5, a, b), &key, 1, 150);
    assert_eq!(
        error(s.raw(&early).remove(0).msg),
        (Some(2), LinkError::Unattested)
    );
    let other_boot = signed_frame(
        1,
        2,
        Command::Attest {
            boot: s.link.boot() ^ 1,
        },
        &key,
        1,
        160,
    );
    assert_eq!(
        error(s.raw(&other_boot).remove(0).msg),
        (Some(2), LinkError::Unattested)
    );
    let attest = signed_frame(
        1,
        2,
        Command::Attest {
            boot: s.link.boot(),
        },
        &key,
        1,
        170,
    );
    assert!(matches!(reply(s.raw(&attest).remove(0).msg), Reply::Ack));
    let sub = signed_frame(1, 3, submit(5, a, b), &key, 1, 200);
    assert!(matches!(
        reply(s.raw(&sub).remove(0).msg),
        Reply::Allocated { .. }
    ));
    let before = s.state();
    let tick = |ts| signed_frame(9, 4, Command::Tick { k: 1 }, &key, 1, ts);
    let refused = |s: &mut Station, f: &[u8]| error(s.raw(f).remove(0).msg);

    let wrong = signed_frame(2, 4, Command::Tick { k: 1 }, &Key::new([0x43; 32]), 1, 300);
    assert_eq!(refused(&mut s, &wrong), (Some(4), LinkError::BadSignature));
    // The same frame again, and an older timestamp on the same link.
    assert_eq!(refused(&mut s, &sub), (Some(3), LinkError::Replay));
    assert_eq!(refused(&mut s, &tick(150)), (Some(4), LinkError::Replay));
    // A bit flipped in the tag, the CRC made to match.
    let mut body = decoded(&tick(300));
    let tag = body.len() - 4 - 1;
    body[tag] ^= 0x10;
    assert_eq!(
        refused(&mut s, &reframed(body)),
        (Some(4), LinkError::BadSignature)
    );
    // The signature cut short (three bytes of the tag gone), the CRC made to match.
    let mut body = decoded(&tick(301));
    body.drain(body.len() - 7..body.len() - 4);
    assert!(matches!(
        refused(&mut s, &reframed(body)),
        (_, LinkError::BadSignature)
    ));
    // A signed frame shorter than a signature.
    assert_eq!(
        refused(&mut s, &raw_frame(PROTOCOL_VERSION | 0x80, &[1, 2, 3])),
        (None, LinkError::Truncated)
    );
    // Unsigned, with signing on.
    let plain = s.frame(4, Command::Tick { k: 1 });
    assert_eq!(refused(&mut s, &plain), (Some(4), LinkError::Unsigned));
    assert_eq!(s.state(), before, "nothing changed");
    // And the genuine frame still works, newer than everything before it.
    assert!(matches!(
        reply(s.raw(&tick(400)).remove(0).msg),
        Reply::Stepped { .. }
    ));
    assert_eq!(s.sup.now(), Step(1));

    // The device restarts (a new boot, the timestamps it had seen forgotten): the session's
    // frames replayed in order get it to obey nothing. The old hello opens a session, but
    // the old attestation names the old boot.
    let mut rebooted = Station::new();
    *rebooted.link = Link::with_key(Some(key.clone()));
    rebooted.link.set_boot(s.link.boot().wrapping_add(1));
    let fresh = rebooted.state();
    assert!(matches!(
        reply(rebooted.raw(&hello).remove(0).msg),
        Reply::Hello(_)
    ));
    assert_eq!(
        error(rebooted.raw(&attest).remove(0).msg),
        (Some(2), LinkError::Unattested)
    );
    assert_eq!(
        error(rebooted.raw(&sub).remove(0).msg),
        (Some(3), LinkError::Unattested)
    );
    assert_eq!(
        error(rebooted.raw(&tick(400)).remove(0).msg),
        (Some(4), LinkError::Unattested)
    );
    assert_eq!(
        rebooted.state(),
        fresh,
        "a replay after a restart changed nothing"
    );

    // Without a key, a signed frame is refused.
    let mut bare = Station::new();
    assert_eq!(
        error(
            bare.raw(&signed_frame(0, 1, Command::Hello, &key, 1, 1))
                .remove(0)
                .msg
        ),
        (Some(1), LinkError::NoKey)
    );
}

/// The paper scenario through a client and a device that share a key decides exactly as
/// without signing; a client with another key gets no reply it accepts.
/// A device with a key and no boot identifier it can vouch for (a board started without its
/// seed) obeys no signed frame, hello included: a session recorded now could be replayed
/// after its next boot, which would report the same identifier. The checks of the signature
/// come first, and the refusal names the request.
#[test]
fn a_signed_device_without_a_boot_id_refuses_every_signed_frame_and_changes_nothing() {
    let key = Key::new([0x42; 32]);
    let mut s = Station::new();
    *s.link = Link::with_key(Some(key.clone()));
    let fresh = s.state();
    assert_eq!(
        error(
            s.raw(&signed_frame(0, 1, Command::Hello, &key, 1, 100))
                .remove(0)
                .msg
        ),
        (Some(1), LinkError::NoBootId)
    );
    assert_eq!(
        error(
            s.raw(&signed_frame(
                1,
                2,
                Command::Attest { boot: 0 },
                &key,
                1,
                101
            ))
            .remove(0)
            .msg
        ),
        (Some(2), LinkError::NoBootId)
    );
    let (a, b) = pair(&s);
    assert_eq!(
        error(
            s.raw(&signed_frame(2, 3, submit(5, a, b), &key, 1, 102))
                .remove(0)
                .msg
        ),
        (Some(3), LinkError::NoBootId)
    );
    // A forged frame is still a bad signature, an unsigned one unsigned.
    assert_eq!(
        error(
            s.raw(&signed_frame(
                3,
                4,
                Command::Hello,
                &Key::new([7; 32]),
                1,
                103
            ))
            .remove(0)
            .msg
        ),
        (Some(4), LinkError::BadSignature)
    );
    assert_eq!(
        error({
            let f = s.frame(5, Command::Hello);
            s.raw(&f).remove(0).msg
        }),
        (Some(5), LinkError::Unsigned)
    );
    assert_eq!(s.state(), fresh, "nothing changed");
    // The board's start-up gives the boot, and the same key's frames are obeyed.
    s.link.set_boot(0x1234_5678);
    assert!(matches!(
        reply(
            s.raw(&signed_frame(5, 6, Command::Hello, &key, 1, 200))
                .remove(0)
                .msg
        ),
        Reply::Hello(_)
    ));
    // And a board whose entropy failed after all says so again.
    s.link.set_no_boot_id();
    assert_eq!(
        error(
            s.raw(&signed_frame(6, 7, Command::Status, &key, 1, 300))
                .remove(0)
                .msg
        ),
        (Some(7), LinkError::NoBootId)
    );
}

#[test]
fn a_signed_scenario_decides_as_an_unsigned_one() {
    let g = GraphView::from_bytes(paper_graph()).unwrap();
    let cfg = ScenarioConfig {
        uas: 30,
        steps: 200,
        ..ScenarioConfig::default()
    };
    let key = Key::new([7; 32]);
    let reqs = random_requests(&g, &cfg).unwrap();
    let plain = {
        let mut c = Client::new(SimLink::new(g, cfg.ground_station(), None).unwrap());
        run(&mut c, &g, &cfg, &reqs).unwrap()
    };
    let mut c = Client::new(
        SimLink::new(g, cfg.ground_station(), None)
            .unwrap()
            .with_key(key.clone()),
    )
    .with_key(key, 1);
    let signed = run(&mut c, &g, &cfg, &reqs).unwrap();
    assert_eq!(signed, plain);
    assert_eq!(c.stats().bad_frames, 0);
    let mut wrong = Client::new(
        SimLink::new(g, cfg.ground_station(), None)
            .unwrap()
            .with_key(Key::new([8; 32])),
    )
    .with_key(Key::new([7; 32]), 1);
    wrong.max_attempts = 3;
    assert!(wrong.hello().is_err());
}
