//! The rules `docs/protocol.md` gives a client that a byte-exact example cannot show, checked
//! against the firmware's link handler and supervisor in process: what the signature hashes,
//! which error a frame gets when several checks fail, what the retry cache holds, the restore
//! refusals' order, the time-windows restore rule, `Stepped.released`, the key file.

mod common;

use common::paper_graph;
use host_tools::link::{Client, SimLink};
use skyroad_firmware::link::Link;
use skyroad_firmware::{Config, ReferenceSupervisor};
use skyroad_shared::frame::{
    encode, encode_signed, from_payload, signature, FrameReader, MAX_DECODED, MAX_FRAME,
};
use skyroad_shared::graph::CRC32;
use skyroad_shared::protocol::{
    Area, Command, DeviceFrame, DeviceMsg, Endpoint, HostFrame, LinkError, Refusal, RejectReason,
    Reply, Restore, RestoreError, RestoredFlight, RestoredRequest, WireConformance, WireWindow,
    PROTOCOL_VERSION,
};
use skyroad_shared::sign::{Key, KeyError, SIGNED};
use skyroad_shared::GraphView;

/// The firmware's link handler and supervisor on the paper's graph, fed bytes directly.
struct Station {
    sup: Box<ReferenceSupervisor>,
    link: Box<Link>,
    g: GraphView<'static>,
    seq: u32,
}

/// The boot the signed stations report (a board gives a value it can vouch for).
const BOOT: u32 = 0x0b00_7123;

impl Station {
    fn new(key: Option<Key>) -> Self {
        let g = GraphView::from_bytes(paper_graph()).unwrap();
        let mut sup = Box::new(ReferenceSupervisor::new(Config::DEFAULT));
        sup.attach(&g).unwrap();
        let mut link = Box::new(Link::with_key(key));
        link.set_boot(BOOT);
        Self {
            sup,
            link,
            g,
            seq: 0,
        }
    }

    /// The device's frames for `bytes`, with whether each was signed.
    fn raw_signed(&mut self, bytes: &[u8]) -> Vec<(DeviceFrame, bool)> {
        let mut out = heapless::Vec::<u8, 8192>::new();
        self.link.receive(&mut *self.sup, &self.g, bytes, &mut out);
        let mut r = FrameReader::<MAX_FRAME>::new();
        let mut frames = Vec::new();
        r.feed(&out, |f| {
            let f = f.unwrap();
            frames.push((
                from_payload::<DeviceFrame>(f.payload).unwrap(),
                f.signature.is_some(),
            ))
        });
        frames
    }

    fn one(&mut self, bytes: &[u8]) -> DeviceMsg {
        let mut got = self.raw_signed(bytes);
        assert_eq!(got.len(), 1);
        got.remove(0).0.msg
    }

    fn call(&mut self, req_id: u32, cmd: Command) -> DeviceMsg {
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
        self.one(&buf[..n])
    }
}

fn signed(req_id: u32, cmd: Command, key: &Key, link: u8, ts: u64) -> Vec<u8> {
    let mut f = [0u8; MAX_FRAME];
    let m = encode_signed(
        &HostFrame {
            seq: 0,
            req_id,
            cmd,
        },
        Some((key, link, ts)),
        &mut f,
    )
    .unwrap();
    f[..m].to_vec()
}

/// A frame of decoded bytes `body` (version byte, payload, signature if any) with its CRC
/// appended, COBS-encoded and delimited, as a client in another language builds it.
fn framed(body: &[u8]) -> Vec<u8> {
    let mut decoded = body.to_vec();
    decoded.extend_from_slice(&CRC32.checksum(body).to_le_bytes());
    let mut out = vec![0u8; cobs::max_encoding_length(decoded.len())];
    let n = cobs::encode(&decoded, &mut out);
    out.truncate(n);
    out.push(0);
    out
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

/// The document's key, 00 01 .. 1f.
fn doc_key() -> Key {
    Key::new(core::array::from_fn(|i| i as u8))
}

/// The tag is SHA-256 over the padded key, then the version byte as sent, the signed flag
/// included (0x87 for protocol 7), the payload, the link and the timestamp.
#[test]
fn the_signature_hashes_the_version_byte_with_its_signed_flag() {
    use sha2::Digest;
    let payload = [0x00, 0x01, 0x00]; // HostFrame { seq: 0, req_id: 1, cmd: Hello }
    let (link, ts) = (1u8, 0x01_0203_0405u64);
    let tag_of = |version: u8| {
        let mut h = sha2::Sha256::new();
        h.update(core::array::from_fn::<u8, 32, _>(|i| i as u8));
        h.update([0u8; 32]);
        h.update([version]);
        h.update(payload);
        h.update([link]);
        h.update(&ts.to_le_bytes()[..6]);
        h.finalize()[..6].to_vec()
    };
    let sig = signature(&doc_key(), &[&payload], link, ts);
    assert_eq!(PROTOCOL_VERSION | SIGNED, 0x87);
    assert_eq!(sig.tag.to_vec(), tag_of(0x87));
    assert_ne!(sig.tag.to_vec(), tag_of(PROTOCOL_VERSION));
    // The document's example `hello-signed` carries that tag.
    assert_eq!(sig.tag, [0x2e, 0x89, 0xc7, 0xb2, 0x1b, 0xfa]);
}

/// Every signing refusal names the request id when the payload's first two fields decode,
/// and comes before decoding the command: a frame that fails both gets the signing error.
/// With a key, the device signs its error replies too.
#[test]
fn signing_errors_name_the_request_id_and_come_before_decoding() {
    let key = Key::new([0x42; 32]);
    let mut s = Station::new(Some(key.clone()));
    let hello = s.raw_signed(&signed(1, Command::Hello, &key, 1, 10));
    assert!(hello[0].1, "the reply is signed");
    let attest = signed(2, Command::Attest { boot: BOOT }, &key, 1, 11);
    assert_eq!(reply(s.one(&attest)), Reply::Ack);
    let status = |id, key: &Key, link, ts| signed(id, Command::Status, key, link, ts);
    let refused = |s: &mut Station, f: &[u8]| {
        let mut got = s.raw_signed(f);
        assert!(got[0].1, "an error reply is signed");
        error(got.remove(0).0.msg)
    };
    assert_eq!(
        refused(&mut s, &status(3, &Key::new([1; 32]), 1, 20)),
        (Some(3), LinkError::BadSignature)
    );
    assert_eq!(
        refused(&mut s, &status(4, &key, 1, 11)),
        (Some(4), LinkError::Replay)
    );
    let mut plain = [0u8; MAX_FRAME];
    let n = encode(
        &HostFrame {
            seq: 0,
            req_id: 5,
            cmd: Command::Status,
        },
        &mut plain,
    )
    .unwrap();
    assert_eq!(refused(&mut s, &plain[..n]), (Some(5), LinkError::Unsigned));
    // Three more links fill the four the device keeps; a fifth is refused.
    for link in 2..=4 {
        assert!(matches!(
            reply(s.one(&status(10 + u32::from(link), &key, link, 30))),
            Reply::Status(_)
        ));
    }
    assert_eq!(
        refused(&mut s, &status(20, &key, 5, 40)),
        (Some(20), LinkError::TooManyLinks)
    );
    // A command that does not decode, badly signed: the signature's error, with the id.
    let mut body = vec![PROTOCOL_VERSION | SIGNED, 0x00, 0x15, 200];
    let sig = signature(&Key::new([1; 32]), &[&body[1..]], 1, 50);
    body.extend_from_slice(&sig.to_bytes());
    assert_eq!(
        refused(&mut s, &framed(&body)),
        (Some(0x15), LinkError::BadSignature)
    );
    // Signed with the key, it gets BadMessage, still naming the id.
    let mut body = vec![PROTOCOL_VERSION | SIGNED, 0x00, 0x16, 200];
    let sig = signature(&key, &[&body[1..]], 1, 51);
    body.extend_from_slice(&sig.to_bytes());
    assert_eq!(
        refused(&mut s, &framed(&body)),
        (Some(0x16), LinkError::BadMessage)
    );
    // A device without a key refuses a signed frame NoKey, unsigned, with the id.
    let mut bare = Station::new(None);
    let got = bare.raw_signed(&status(7, &key, 1, 1));
    assert!(!got[0].1);
    assert_eq!(error(got[0].0.msg.clone()), (Some(7), LinkError::NoKey));
}

/// Link 0 is the device's own in its replies, but a host frame signed as link 0 is checked
/// as any host link's: obeyed, its timestamps kept, one of the four links the device keeps.
/// The device's own signed reply sent back to it does not decode as a host frame.
#[test]
fn a_host_frame_signed_as_link_0_is_one_more_host_link() {
    let key = Key::new([0x42; 32]);
    let mut s = Station::new(Some(key.clone()));
    assert!(matches!(
        reply(s.one(&signed(1, Command::Hello, &key, 0, 10))),
        Reply::Hello(_)
    ));
    assert_eq!(
        reply(s.one(&signed(2, Command::Attest { boot: BOOT }, &key, 0, 11))),
        Reply::Ack
    );
    assert_eq!(
        error(s.one(&signed(3, Command::Status, &key, 0, 11))),
        (Some(3), LinkError::Replay)
    );
    for link in 1..=3 {
        assert!(matches!(
            reply(s.one(&signed(
                10 + u32::from(link),
                Command::Status,
                &key,
                link,
                20
            ))),
            Reply::Status(_)
        ));
    }
    assert_eq!(
        error(s.one(&signed(20, Command::Status, &key, 4, 30))),
        (Some(20), LinkError::TooManyLinks),
        "link 0 took one of the four"
    );
    // A reply reflected back: signed by the device as link 0, newer than link 0's last.
    let mut out = heapless::Vec::<u8, 8192>::new();
    let poll = signed(21, Command::Poll, &key, 0, 40);
    s.link.receive(&mut *s.sup, &s.g, &poll, &mut out);
    let before = (s.sup.now(), s.sup.flights().count());
    let back = s.one(&out);
    assert!(
        matches!(error(back), (_, LinkError::BadMessage)),
        "a device frame is no host command"
    );
    assert_eq!((s.sup.now(), s.sup.flights().count()), before);
}

/// Hello's reply is cached under its request id like any other: the next command needs a
/// larger id, and another command under Hello's id is `RequestIdReused`; Hello itself is
/// always executed, never answered from the cache.
#[test]
fn hellos_reply_is_cached_under_its_id() {
    let mut s = Station::new(None);
    assert!(matches!(reply(s.call(5, Command::Hello)), Reply::Hello(_)));
    assert_eq!(
        error(s.call(5, Command::Status)),
        (Some(5), LinkError::RequestIdReused)
    );
    assert_eq!(
        error(s.call(4, Command::Status)),
        (Some(4), LinkError::StaleRequest)
    );
    assert!(matches!(
        reply(s.call(6, Command::Status)),
        Reply::Status(_)
    ));
    // Hello under an id the cache holds for another command: a new session, executed.
    assert!(matches!(reply(s.call(6, Command::Hello)), Reply::Hello(_)));
    assert_eq!(
        error(s.call(6, Command::Poll)),
        (Some(6), LinkError::RequestIdReused)
    );
}

/// A decoded frame longer than `MAX_DECODED` (2 579 to 2 588 bytes fit in the wire limit)
/// is not refused for its size: it goes through the checks, and no command is that long, so
/// it is `BadMessage` with the request id (or a signing error first). Longer on the wire
/// than `MAX_FRAME` is `Oversized`.
#[test]
fn a_decoded_frame_longer_than_the_largest_is_a_bad_message() {
    assert_eq!((MAX_DECODED, MAX_FRAME), (2578, 2590));
    let key = Key::new([0x42; 32]);
    for n in MAX_DECODED - 2..=MAX_DECODED + 10 {
        // Unsigned: version, seq 0, req_id 7, Status, then zeros (each costs one COBS byte).
        let mut body = vec![PROTOCOL_VERSION, 0x00, 0x07, 0x09];
        body.resize(n - 4, 0);
        let wire = framed(&body);
        assert!(wire.len() <= MAX_FRAME, "{n}: {} on the wire", wire.len());
        let mut s = Station::new(None);
        assert_eq!(
            error(s.one(&wire)),
            (Some(7), LinkError::BadMessage),
            "{n} bytes"
        );
        // Signed with the device's key.
        let mut payload = vec![0x00, 0x08, 0x09];
        payload.resize(n - 1 - 13 - 4, 0);
        let sig = signature(&key, &[&payload], 1, 5);
        let mut body = vec![PROTOCOL_VERSION | SIGNED];
        body.extend_from_slice(&payload);
        body.extend_from_slice(&sig.to_bytes());
        let mut s = Station::new(Some(key.clone()));
        assert_eq!(
            error(s.one(&framed(&body))),
            (Some(8), LinkError::BadMessage),
            "{n} bytes, signed"
        );
    }
    // 2 589 decoded bytes do not fit: the wire frame is too long.
    let mut body = vec![PROTOCOL_VERSION, 0x00, 0x07, 0x09];
    body.resize(MAX_DECODED + 11 - 4, 0);
    let wire = framed(&body);
    assert!(wire.len() > MAX_FRAME);
    assert_eq!(
        error(Station::new(None).one(&wire)),
        (None, LinkError::Oversized)
    );
}

/// `Stepped.released` says the tick ran a release step (`k mod N_T == 0`, or a flight's
/// T_check), whether or not it released anything; a tick to the current step runs nothing.
#[test]
fn stepped_released_says_the_step_was_a_release_step() {
    let mut s = Station::new(None);
    reply(s.call(1, Command::Hello));
    let main: Vec<u32> = (0..s.g.segment_count())
        .filter(|&i| s.g.component(i) == Some(0))
        .collect();
    let Reply::Allocated { t_check, .. } = reply(s.call(
        2,
        Command::Submit {
            uas: 1,
            start: Endpoint::Segment(main[0]),
            goal: Endpoint::Segment(main[10]),
            submitted: 0,
            speed_cm_s: 0,
            fixed_wing: false,
        },
    )) else {
        panic!("no allocation")
    };
    assert!(t_check > 1 && t_check < 50, "{t_check}");
    let tick = |s: &mut Station, id, k| reply(s.call(id, Command::Tick { k }));
    let stepped = |released, segments_released| Reply::Stepped {
        released,
        segments_released,
        served: 0,
    };
    assert_eq!(tick(&mut s, 3, 1), stepped(false, 0));
    // Its T_check is a release step; nothing travelled, nothing released.
    assert_eq!(tick(&mut s, 4, t_check), stepped(true, 0));
    assert_eq!(tick(&mut s, 5, t_check), stepped(false, 0), "already ran");
    // Travelled segments leave at the next release step, the periodic one.
    reply(s.call(
        6,
        Command::Progress {
            uas: 1,
            completed: 3,
        },
    ));
    assert_eq!(tick(&mut s, 7, t_check + 1), stepped(false, 0));
    assert_eq!(tick(&mut s, 8, 50), stepped(true, 3));
}

fn restored(slot: u16, uas: u32, path: &[u16]) -> RestoredFlight {
    RestoredFlight {
        slot,
        request: RestoredRequest {
            uas,
            start: u32::from(path[0]),
            goal: u32::from(*path.last().unwrap()),
            submitted: 0,
            speed_cm_s: 0,
            fixed_wing: false,
        },
        t_alloc: 0,
        t_max: path.len() as u32,
        t_check: path.len() as u32,
        completed: 0,
        released: 0,
        len: path.len() as u16,
        path: path.iter().copied().collect(),
        reported_m: 0.0,
        done: false,
        overdue: false,
        conformance: WireConformance::Conforming,
        conflict: false,
    }
}

/// The device's answer to `cmd`: `None` for an `Ack` (or any reply but a refusal).
fn refusal(c: &mut Client<SimLink<'_>>, cmd: Command) -> Option<RestoreError> {
    match c.call(cmd).unwrap().reply {
        Reply::Refused(Refusal::Restore(e)) => Some(e),
        Reply::Refused(r) => panic!("{r:?}"),
        _ => None,
    }
}

/// Paths one fresh station of `cfg` allocates for the pairs, in turn (UAS 1, 2, ...).
fn allocated(g: GraphView<'static>, cfg: Config, pairs: &[(u32, u32)]) -> Vec<Vec<u16>> {
    let mut c = Client::new(SimLink::new(g, cfg, None).unwrap());
    c.hello().unwrap();
    (1..)
        .zip(pairs)
        .map(|(uas, &(a, b))| {
            match c
                .call(Command::Submit {
                    uas,
                    start: Endpoint::Segment(a),
                    goal: Endpoint::Segment(b),
                    submitted: 0,
                    speed_cm_s: 0,
                    fixed_wing: false,
                })
                .unwrap()
                .reply
            {
                Reply::Allocated { path, .. } => path.to_vec(),
                r => panic!("{r:?}"),
            }
        })
        .collect()
}

fn main_component(g: &GraphView<'_>) -> Vec<u32> {
    (0..g.segment_count())
        .filter(|&i| g.component(i) == Some(0))
        .collect()
}

/// When a restore step breaks several rules, the refusal is the first in the document's
/// order: not restoring, incomplete, slot, duplicate, path shape, fields, path start, path
/// edges and goal, held, path store.
#[test]
fn restore_refusals_come_in_the_documented_order() {
    use RestoreError as E;
    let g = GraphView::from_bytes(paper_graph()).unwrap();
    let main = main_component(&g);
    // Two paths apart (the device held the first when it planned the second).
    let paths = allocated(
        g,
        Config::DEFAULT,
        &[(main[0], main[60]), (main[400], main[700])],
    );
    let (path, tail) = (&paths[0], &paths[1]);
    assert!(path.len() > 10 && tail.len() > 4, "{path:?} {tail:?}");
    let mut c = Client::new(SimLink::new(g, Config::DEFAULT, None).unwrap());
    c.hello().unwrap();
    let flight = |f: RestoredFlight| Command::Restore(Restore::Flight(f));
    // Not restoring beats everything but Begin.
    let mut worst = restored(200, 1, path);
    worst.path.clear();
    worst.released = 9;
    assert_eq!(
        refusal(&mut c, flight(worst.clone())),
        Some(E::NotRestoring)
    );
    assert_eq!(
        refusal(&mut c, Command::Restore(Restore::Begin { k: 5 })),
        None
    );
    assert_eq!(refusal(&mut c, flight(restored(0, 1, path))), None);
    // A repeated flight: its slot is taken and its UAS is back; the slot is named.
    assert_eq!(
        refusal(&mut c, flight(restored(0, 1, path))),
        Some(E::SlotTaken { slot: 0 })
    );
    // The same UAS in another slot, with an empty path and a bad field: Duplicate.
    assert_eq!(
        refusal(&mut c, flight(worst.clone())),
        Some(E::SlotTaken { slot: 200 })
    );
    worst.slot = 1;
    assert_eq!(refusal(&mut c, flight(worst.clone())), Some(E::Duplicate));
    worst.request.uas = 2;
    // The path's shape (empty, longer than `len` or the capacity) before the fields.
    assert_eq!(refusal(&mut c, flight(worst.clone())), Some(E::BadPath));
    // The fields before the path's start, its edges and its goal.
    let mut f = restored(1, 2, &[path[10], path[8]]);
    f.released = 1;
    f.request.start = u32::from(path[5]);
    assert_eq!(refusal(&mut c, flight(f.clone())), Some(E::BadField));
    f.released = 0;
    assert_eq!(refusal(&mut c, flight(f)), Some(E::BadPath));
    // Edges before held: a jump over the other flight's segments.
    let f = restored(1, 2, &[path[3], path[5]]);
    assert_eq!(refusal(&mut c, flight(f)), Some(E::BadPath));
    let f = restored(1, 2, &path[3..6]);
    assert_eq!(
        refusal(&mut c, flight(f)),
        Some(E::Held {
            segment: u32::from(path[3]),
            by: 1
        })
    );
    // A flight in parts: until it is whole everything else is Incomplete, even a flight
    // that would be refused otherwise.
    let mut part = restored(1, 2, &tail[..2]);
    part.len = tail.len() as u16;
    part.request.goal = u32::from(*tail.last().unwrap());
    assert_eq!(refusal(&mut c, flight(part)), None);
    assert_eq!(
        refusal(&mut c, flight(restored(0, 1, path))),
        Some(E::Incomplete)
    );
    let waiting = |uas, submitted| {
        Command::Restore(Restore::Waiting(RestoredRequest {
            uas,
            start: main[5],
            goal: main[9],
            submitted,
            speed_cm_s: 0,
            fixed_wing: false,
        }))
    };
    assert_eq!(refusal(&mut c, waiting(1, 99)), Some(E::Incomplete));
    assert_eq!(
        refusal(&mut c, Command::Restore(Restore::End)),
        Some(E::Incomplete)
    );
    // Commands that change state are refused Restoring, whatever else is wrong with them.
    match c.call(Command::Tick { k: 0 }).unwrap().reply {
        Reply::Refused(Refusal::Restore(E::Restoring)) => {}
        r => panic!("{r:?}"),
    }
    for part in tail[2..].chunks(64) {
        let step = Restore::Path {
            uas: 2,
            segments: part.iter().copied().collect(),
        };
        assert_eq!(refusal(&mut c, Command::Restore(step)), None);
    }
    // A waiting request: duplicate before its fields.
    assert_eq!(refusal(&mut c, waiting(1, 99)), Some(E::Duplicate));
    assert_eq!(refusal(&mut c, waiting(3, 99)), Some(E::BadField));
    assert_eq!(refusal(&mut c, waiting(3, 4)), None);
    assert_eq!(refusal(&mut c, waiting(4, 3)), Some(E::BadField), "order");
    assert_eq!(refusal(&mut c, Command::Restore(Restore::End)), None);
    assert_eq!(
        refusal(&mut c, Command::Restore(Restore::Begin { k: 5 })),
        Some(E::NotFresh)
    );
}

/// A restored path is any walk along the graph's edges from the request's start to its
/// goal within the device's path capacity: the device does not ask that it be the shortest,
/// or the one it would plan.
#[test]
fn a_restored_path_need_not_be_the_shortest() {
    let g = GraphView::from_bytes(paper_graph()).unwrap();
    let main = main_component(&g);
    let (a, m, b) = (main[0], main[300], main[60]);
    let one = |a, b| allocated(g, Config::DEFAULT, &[(a, b)]).remove(0);
    let (shortest, there, back) = (one(a, b), one(a, m), one(m, b));
    let mut walk = there.clone();
    walk.extend_from_slice(&back[1..]);
    let length = |path: &[u16]| -> f32 {
        path.windows(2)
            .map(|w| {
                let (p, q) = (
                    g.center(u32::from(w[0])).unwrap(),
                    g.center(u32::from(w[1])).unwrap(),
                );
                ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt()
            })
            .sum()
    };
    assert!(
        length(&walk) > 1.5 * length(&shortest),
        "{} m against {} m",
        length(&walk),
        length(&shortest)
    );
    assert!(walk.len() <= 256, "{} segments", walk.len());
    let mut c = Client::new(SimLink::new(g, Config::DEFAULT, None).unwrap());
    c.hello().unwrap();
    assert_eq!(
        refusal(&mut c, Command::Restore(Restore::Begin { k: 0 })),
        None
    );
    let mut f = restored(0, 1, &walk[..64.min(walk.len())]);
    f.len = walk.len() as u16;
    f.t_max = walk.len() as u32;
    f.t_check = walk.len() as u32;
    f.request.goal = b;
    assert_eq!(refusal(&mut c, Command::Restore(Restore::Flight(f))), None);
    for part in walk[64.min(walk.len())..].chunks(64) {
        let step = Restore::Path {
            uas: 1,
            segments: part.iter().copied().collect(),
        };
        assert_eq!(refusal(&mut c, Command::Restore(step)), None);
    }
    assert_eq!(refusal(&mut c, Command::Restore(Restore::End)), None);
    let sup = c.transport().supervisor();
    assert_eq!(sup.path(sup.flight(1).unwrap()), &walk[..]);
}

/// Reserving in time, a restored window is refused `Held` exactly when it shares a tick with
/// another flight's window of the same segment: the headway is not checked on restore (the
/// journal's windows are the device's own, which kept it), and the flight's consecutive
/// windows, which overlap while it crosses from one segment to the next, never conflict.
#[test]
fn restored_windows_are_held_only_where_they_share_a_tick_with_another_flights() {
    use RestoreError as E;
    let g = GraphView::from_bytes(paper_graph()).unwrap();
    let cfg = host_tools::policy_comparison::time_windows_config(2);
    let skyroad_firmware::supervisor::Reservation::TimeWindows { headway_ticks, .. } =
        cfg.reservation
    else {
        panic!("not in time")
    };
    assert!(headway_ticks > 2);
    let main = main_component(&g);
    let path = allocated(g, cfg, &[(main[0], main[60])]).remove(0);
    // One window per position: each starts 10 ticks after the previous and lasts 15, so
    // consecutive windows overlap by 5 ticks (on different segments).
    let windows = |first_after: u16| -> Vec<WireWindow> {
        (0..path.len())
            .map(|i| WireWindow {
                after: if i == 0 { first_after } else { 10 },
                ticks: 15,
            })
            .collect()
    };
    let win = |uas, w: &[WireWindow]| {
        Command::Restore(Restore::Windows {
            uas,
            windows: w.iter().copied().collect(),
        })
    };
    let mut c = Client::new(SimLink::new(g, cfg, None).unwrap());
    c.hello().unwrap();
    assert_eq!(
        refusal(&mut c, Command::Restore(Restore::Begin { k: 0 })),
        None
    );
    let flight = |slot, uas| Command::Restore(Restore::Flight(restored(slot, uas, &path)));
    assert_eq!(refusal(&mut c, flight(0, 1)), None);
    assert!(windows(0).len() <= 64);
    assert_eq!(
        refusal(&mut c, win(1, &windows(0))),
        None,
        "own windows overlap"
    );
    // UAS 2 on the same path: 14 ticks later each of its windows shares one tick with
    // UAS 1's of the same segment; 15 later none does, though well within the headway.
    assert_eq!(refusal(&mut c, flight(1, 2)), None);
    assert_eq!(
        refusal(&mut c, win(2, &windows(14))),
        Some(E::Held {
            segment: u32::from(path[0]),
            by: 1
        })
    );
    assert_eq!(refusal(&mut c, win(2, &windows(15))), None);
    assert_eq!(refusal(&mut c, Command::Restore(Restore::End)), None);
}

/// A key file: 64 hexadecimal digits, either case, the first two the key's first byte,
/// whitespace (a final newline) around them and nothing else.
#[test]
fn key_files_are_64_hex_digits() {
    let digits = "000102030405060708090a0b0c0d0e0f101112131415161718191A1B1C1D1E1F";
    assert_eq!(Key::from_hex(digits.as_bytes()), Ok(doc_key()));
    assert_eq!(
        Key::from_hex(format!("\n {digits}\r\n").as_bytes()),
        Ok(doc_key())
    );
    assert_eq!(
        Key::from_hex(format!("0x{digits}").as_bytes()),
        Err(KeyError::Length(66))
    );
    let spaced = format!("{} {}", &digits[..32], &digits[32..]);
    assert_eq!(Key::from_hex(spaced.as_bytes()), Err(KeyError::Length(65)));
    assert_eq!(
        Key::from_hex(&digits.as_bytes()[..62]),
        Err(KeyError::Length(62))
    );
    let mut bad = digits.as_bytes().to_vec();
    bad[7] = b'g';
    assert_eq!(Key::from_hex(&bad), Err(KeyError::NotHex(7)));
}

/// "Attesting, as a table": with a key, nothing but `Hello` and an attestation of this boot
/// until the session has made one; once attested, `Attest` is acked whatever it names; a new
/// `Hello` drops the attestation. Without a key every `Attest` is acked.
#[test]
fn attesting_follows_its_table() {
    let key = Key::new([0x42; 32]);
    let mut s = Station::new(Some(key.clone()));
    let mut ts = 0;
    let mut call = |s: &mut Station, id, cmd| {
        ts += 1;
        s.one(&signed(id, cmd, &key, 1, ts))
    };
    assert!(matches!(
        reply(call(&mut s, 1, Command::Hello)),
        Reply::Hello(_)
    ));
    assert_eq!(
        error(call(&mut s, 2, Command::Status)),
        (Some(2), LinkError::Unattested)
    );
    assert_eq!(
        error(call(&mut s, 3, Command::Attest { boot: BOOT ^ 1 })),
        (Some(3), LinkError::Unattested)
    );
    assert_eq!(
        reply(call(&mut s, 4, Command::Attest { boot: BOOT })),
        Reply::Ack
    );
    assert_eq!(
        reply(call(&mut s, 5, Command::Attest { boot: BOOT ^ 1 })),
        Reply::Ack
    );
    assert!(matches!(
        reply(call(&mut s, 6, Command::Status)),
        Reply::Status(_)
    ));
    assert!(matches!(
        reply(call(&mut s, 7, Command::Hello)),
        Reply::Hello(_)
    ));
    assert_eq!(
        error(call(&mut s, 8, Command::Status)),
        (Some(8), LinkError::Unattested)
    );
    // A frame refused after its signature checked keeps its timestamp: the same bytes again
    // are a replay.
    let early = signed(9, Command::Status, &key, 1, 1000);
    assert_eq!(error(s.one(&early)), (Some(9), LinkError::Unattested));
    assert_eq!(error(s.one(&early)), (Some(9), LinkError::Replay));
    let mut bare = Station::new(None);
    reply(bare.call(1, Command::Hello));
    assert_eq!(
        reply(bare.call(2, Command::Attest { boot: 12345 })),
        Reply::Ack
    );
}

/// When a `Submit` breaks several rules, the answer is the first of the protocol document's
/// "`Submit`, as a table": no such segment, then a submission in the future, then a duplicate
/// UAS, then a closed end; and a refused `Submit` changes nothing.
#[test]
fn submit_refusals_come_in_the_documented_order() {
    let g = GraphView::from_bytes(paper_graph()).unwrap();
    let main = main_component(&g);
    let (a, b, c) = (main[0], main[main.len() / 2], main[main.len() - 1]);
    let mut st = Client::new(SimLink::new(g, Config::DEFAULT, None).unwrap());
    st.hello().unwrap();
    fn submit(
        st: &mut Client<SimLink<'_>>,
        uas: u32,
        start: Endpoint,
        goal: u32,
        submitted: u32,
    ) -> Reply {
        st.call(Command::Submit {
            uas,
            start,
            goal: Endpoint::Segment(goal),
            submitted,
            speed_cm_s: 0,
            fixed_wing: false,
        })
        .unwrap()
        .reply
    }
    assert!(matches!(
        submit(&mut st, 1, Endpoint::Segment(a), b, 0),
        Reply::Allocated { .. }
    ));
    let rejected = |r: Reply| match r {
        Reply::Rejected(why) => why,
        r => panic!("{r:?}"),
    };
    // 1 before 2 and 3: no such segment, in the future, a duplicate UAS.
    assert_eq!(
        rejected(submit(&mut st, 1, Endpoint::Segment(u32::MAX), b, 1_000)),
        RejectReason::NoSuchSegment
    );
    // 2 before 3.
    assert_eq!(
        rejected(submit(&mut st, 1, Endpoint::Segment(c), b, 1_000)),
        RejectReason::SubmittedInFuture
    );
    // Closes or reopens segment `c`.
    let area = |st: &mut Client<SimLink<'_>>, close: bool| {
        let ids = Area::Segments(heapless::Vec::from_slice(&[c]).unwrap());
        let cmd = if close {
            Command::Close(ids)
        } else {
            Command::Reopen(ids)
        };
        let r = st.call(cmd).unwrap().reply;
        assert!(!matches!(r, Reply::Refused(_)), "{r:?}");
    };
    // 3 before 8: UAS 1 flies, and the start is closed.
    area(&mut st, true);
    assert_eq!(
        rejected(submit(&mut st, 1, Endpoint::Segment(c), b, 0)),
        RejectReason::DuplicateUas
    );
    // 8 alone: another UAS from the closed segment.
    assert_eq!(
        rejected(submit(&mut st, 2, Endpoint::Segment(c), b, 0)),
        RejectReason::Closed
    );
    // None of the refusals left anything behind: UAS 2, refused, is no flight and no
    // waiting request, and may ask again once the segment reopens.
    area(&mut st, false);
    let again = submit(&mut st, 2, Endpoint::Segment(c), main[main.len() / 4], 0);
    assert!(
        matches!(again, Reply::Allocated { .. } | Reply::Queued),
        "{again:?}"
    );
}
