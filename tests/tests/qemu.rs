//! The real firmware binary in QEMU's mps2-an386, over its emulated UART. These need
//! `qemu-system-arm` and the ELF built by `scripts/build-firmware` (with the example graph);
//! `scripts/test-all` builds both and runs them with `--ignored`. Paths: the ELF from
//! `SKYROAD_FIRMWARE_ELF` (default: the board's release build), the graph in it from
//! `SKYROAD_GRAPH` (default: `target/graphs/paper-91.graph.bin`).

use std::path::PathBuf;
use std::time::Duration;

use host_tools::link::{qemu::default_elf, BoardSimLink, Client, Qemu, SimLink, Transport};
use host_tools::simulate::{random_requests, run, ScenarioConfig, SimLog};
use skyroad_shared::frame::{encode, from_payload, FrameReader, MAX_FRAME};
use skyroad_shared::protocol::{
    Command, DeviceFrame, DeviceMsg, Endpoint, FlightState, HostFrame, LinkError, Reply,
    PROTOCOL_VERSION,
};
use skyroad_shared::GraphView;

const NEEDS: &str = "needs qemu-system-arm and scripts/build-firmware; scripts/test-all runs it";

fn graph_bytes() -> Vec<u8> {
    let p = std::env::var_os("SKYROAD_GRAPH").map_or_else(
        || PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../target/graphs/paper-91.graph.bin"),
        PathBuf::from,
    );
    std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e} ({NEEDS})", p.display()))
}

fn start() -> Qemu {
    Qemu::start(&default_elf(), false).unwrap_or_else(|e| panic!("{e:#} ({NEEDS})"))
}

/// The stack the firmware may use at most, bytes (the board paints 64 KiB below its reset
/// stack pointer and reports the deepest word overwritten, `Status.stack_peak`).
const STACK_BUDGET: u32 = 32 * 1024;

/// After a scenario: the firmware's stack peak (start-up and the main loop: the board paints
/// the stack before it attaches the graph) was measured and is within [`STACK_BUDGET`].
fn stack_within_budget<T: Transport>(c: &mut Client<T>, what: &str) {
    let Reply::Status(st) = c.call(Command::Status).unwrap().reply else {
        panic!("{what}: no status");
    };
    eprintln!(
        "{what}: stack peak {} B (budget {STACK_BUDGET})",
        st.stack_peak
    );
    assert!(
        st.stack_peak > 1024,
        "{what}: stack not measured ({})",
        st.stack_peak
    );
    assert!(
        st.stack_peak <= STACK_BUDGET,
        "{what}: stack peak {} B over the budget of {STACK_BUDGET}",
        st.stack_peak
    );
}

/// Runs `cfg` against the firmware `elf` in QEMU and against the in-process supervisor with
/// the scenario's settings; both logs must be equal. Returns the emulated one.
fn decides_as_the_sim_link(elf: &std::path::Path, cfg: &ScenarioConfig) -> SimLog {
    let bytes = graph_bytes();
    let g = GraphView::from_bytes(&bytes).unwrap();
    let reqs = random_requests(&g, cfg).unwrap();
    let q = Qemu::start(elf, false).unwrap_or_else(|e| panic!("{e:#} ({NEEDS})"));
    let mut qc = Client::new(q);
    let emulated = run(&mut qc, &g, cfg, &reqs).unwrap();
    stack_within_budget(&mut qc, &elf.display().to_string());
    let sim = BoardSimLink::with_capacity(g, cfg.ground_station(), None).unwrap();
    let hosted = run(&mut Client::new(sim), &g, cfg, &reqs).unwrap();
    assert!(emulated.served() > 30, "served {}", emulated.served());
    assert_eq!(emulated.flights, hosted.flights);
    assert_eq!(emulated.events, hosted.events);
    emulated
}

#[test]
#[ignore = "needs qemu-system-arm and the firmware ELF (scripts/test-all runs it)"]
fn the_paper_scenario_in_qemu_decides_exactly_as_the_sim_link() {
    let cfg = ScenarioConfig {
        uas: 40,
        steps: 600,
        seed: 9,
        late_rate: 0.05,
        ..ScenarioConfig::default()
    };
    decides_as_the_sim_link(&default_elf(), &cfg);
}

/// The board built with physical motion (`--features physical`; `scripts/test-all` builds it
/// and passes its path in `SKYROAD_PHYSICAL_ELF`) decides as the in-process supervisor with
/// the same settings: speeds, Rule 1 in seconds, progress in metres, conformance events.
#[test]
#[ignore = "needs qemu-system-arm and the physical firmware ELF (scripts/test-all runs it)"]
fn the_physical_scenario_in_qemu_decides_exactly_as_the_sim_link() {
    use host_tools::simulate::{EventKind, MotionMode};
    let elf = std::env::var_os("SKYROAD_PHYSICAL_ELF")
        .map(PathBuf::from)
        .unwrap_or_else(|| panic!("SKYROAD_PHYSICAL_ELF not set ({NEEDS})"));
    let cfg = ScenarioConfig {
        uas: 40,
        steps: 600,
        seed: 9,
        late_rate: 0.3,
        speed_jitter: 0.5,
        motion: MotionMode::Physical,
        ..ScenarioConfig::default()
    };
    let emulated = decides_as_the_sim_link(&elf, &cfg);
    assert!(
        emulated
            .events
            .iter()
            .any(|e| e.kind == EventKind::Nonconforming),
        "the held-back flights are judged"
    );
}

/// Sends raw bytes and collects the device's frames until `want` have come.
fn exchange(q: &mut Qemu, bytes: &[u8], want: usize) -> Vec<DeviceMsg> {
    q.send(bytes).unwrap();
    let mut r = FrameReader::<MAX_FRAME>::new();
    let mut got = Vec::new();
    let mut buf = [0u8; 2048];
    // A fresh boot checks its graph's CRC first, and the tests run side by side on a busy
    // machine: wait up to a minute for what should come.
    let deadline = std::time::Instant::now() + Duration::from_secs(60);
    while got.len() < want && std::time::Instant::now() < deadline {
        let n = q.recv(&mut buf, Duration::from_millis(100)).unwrap();
        r.feed(&buf[..n], |f| {
            got.push(from_payload::<DeviceFrame>(f.unwrap().payload).unwrap().msg)
        });
    }
    assert_eq!(got.len(), want, "frames from the device");
    got
}

fn frame(req_id: u32, cmd: Command) -> Vec<u8> {
    let mut b = [0u8; MAX_FRAME];
    let n = encode(
        &HostFrame {
            seq: req_id,
            req_id,
            cmd,
        },
        &mut b,
    )
    .unwrap();
    b[..n].to_vec()
}

#[test]
#[ignore = "needs qemu-system-arm and the firmware ELF (scripts/test-all runs it)"]
fn garbage_and_malformed_frames_get_errors_and_the_firmware_keeps_serving() {
    let mut q = start();
    // Garbage before the session, with a delimiter: an error, no state.
    let got = exchange(&mut q, &[0x37, 0x99, 0x12, 0x00], 1);
    assert!(matches!(got[0], DeviceMsg::Error { req_id: None, .. }));
    // A command before hello.
    let got = exchange(&mut q, &frame(1, Command::Status), 1);
    assert_eq!(
        got[0],
        DeviceMsg::Error {
            req_id: Some(1),
            error: LinkError::NoSession
        }
    );
    let got = exchange(&mut q, &frame(2, Command::Hello), 1);
    assert!(
        matches!(&got[0], DeviceMsg::Reply { reply: Reply::Hello(h), .. } if h.protocol == PROTOCOL_VERSION)
    );
    // A flipped bit.
    let mut bad = frame(3, Command::Tick { k: 5 });
    bad[3] ^= 0x01;
    if bad[3] == 0 {
        bad[3] = 0x7f;
    }
    let got = exchange(&mut q, &bad, 1);
    assert!(matches!(
        got[0],
        DeviceMsg::Error {
            error: LinkError::BadCrc | LinkError::BadCobs | LinkError::Truncated,
            ..
        }
    ));
    // An oversized run of bytes.
    let mut long = vec![0x42u8; MAX_FRAME * 3];
    long.push(0);
    let got = exchange(&mut q, &long, 1);
    assert_eq!(
        got[0],
        DeviceMsg::Error {
            req_id: None,
            error: LinkError::Oversized
        }
    );
    // Garbage glued to the front of a good frame spoils that frame only; the next is served.
    let mut glued = vec![0x11, 0x22];
    glued.extend(frame(4, Command::Tick { k: 5 }));
    glued.extend(frame(5, Command::Tick { k: 6 }));
    let got = exchange(&mut q, &glued, 2);
    assert!(matches!(got[0], DeviceMsg::Error { .. }));
    assert!(matches!(
        got[1],
        DeviceMsg::Reply {
            req_id: 5,
            reply: Reply::Stepped { .. },
            ..
        }
    ));
    // Still serving, and counting.
    let mut c = Client::new(&mut q);
    c.hello().unwrap();
    match c.call(Command::Status).unwrap().reply {
        Reply::Status(s) => {
            assert_eq!(
                s.k, 6,
                "the tick before the garbage never ran, the one after did"
            );
            assert_eq!(s.frames_bad, 5);
        }
        other => panic!("{other:?}"),
    }
    assert!(
        q.exited().unwrap().is_none(),
        "QEMU still running: {}",
        q.stderr()
    );
}

#[test]
#[ignore = "needs qemu-system-arm and the firmware ELF (scripts/test-all runs it)"]
fn a_reconnect_mid_flight_keeps_the_allocation() {
    let bytes = graph_bytes();
    let g = GraphView::from_bytes(&bytes).unwrap();
    let main: Vec<u32> = (0..g.segment_count())
        .filter(|&s| g.component(s) == Some(0))
        .collect();
    let (a, b) = (main[3], main[main.len() / 3]);
    let mut q = start();
    let path = {
        let mut c = Client::new(&mut q);
        c.hello().unwrap();
        let r = c
            .call(Command::Submit {
                uas: 77,
                start: Endpoint::Segment(a),
                goal: Endpoint::Segment(b),
                submitted: 0,
                speed_cm_s: 0,
                fixed_wing: false,
            })
            .unwrap();
        let Reply::Allocated { path, t_check, .. } = r.reply else {
            panic!("{:?}", r.reply)
        };
        c.call(Command::Tick { k: 1 }).unwrap();
        c.call(Command::Progress {
            uas: 77,
            completed: 1,
        })
        .unwrap();
        (path, t_check)
    };
    let (path, t_check) = path;
    // The host goes away and comes back (a new process would do the same).
    q.disconnect();
    std::thread::sleep(Duration::from_millis(100));
    q.connect().unwrap();
    let mut c = Client::new(&mut q);
    c.hello().unwrap();
    let Reply::Flight(f) = c.call(Command::GetFlight { uas: 77 }).unwrap().reply else {
        panic!("flight lost")
    };
    assert_eq!(f.path, path);
    assert_eq!((f.state, f.completed), (FlightState::Flying, 1));
    // A second request for the same UAS is still a duplicate: the allocation stands.
    let r = c
        .call(Command::Submit {
            uas: 77,
            start: Endpoint::Segment(a),
            goal: Endpoint::Segment(b),
            submitted: 1,
            speed_cm_s: 0,
            fixed_wing: false,
        })
        .unwrap();
    assert!(matches!(r.reply, Reply::Rejected(_)), "{:?}", r.reply);
    // And it completes: arrival, then release at its T_check. A jump to the first multiple
    // of 50 past it is refused with the step to run first, the release steps on the way (its
    // T_check and any multiple of 50 before it) one by one; following the refusals gets there.
    c.call(Command::Arrived { uas: 77 }).unwrap();
    let jump = (t_check / 50 + 1) * 50;
    let on_the_way = (1..jump / 50).count() + usize::from(t_check % 50 != 0);
    let mut events = Vec::new();
    let mut k = jump;
    let mut refusals = 0;
    loop {
        let a = c.call(Command::Tick { k }).unwrap();
        events.extend(a.events);
        match a.reply {
            Reply::Refused(skyroad_shared::protocol::Refusal::SkipsReleaseStep { next }) => {
                refusals += 1;
                assert!(next < jump && refusals < 10);
                c.call(Command::Tick { k: next })
                    .unwrap()
                    .events
                    .into_iter()
                    .for_each(|e| events.push(e));
            }
            Reply::Stepped { released: true, .. } if k == jump => break,
            other => panic!("{other:?}"),
        }
        k = jump;
    }
    assert_eq!(
        refusals, on_the_way,
        "the release steps before {jump}: T_check {t_check} and the multiples of 50 before it"
    );
    let released: u16 = events
        .iter()
        .filter_map(|e| match e {
            skyroad_shared::protocol::WireEvent::Released { uas: 77, count, .. } => Some(*count),
            _ => None,
        })
        .sum();
    assert_eq!(usize::from(released), path.len());
}

/// The board built reserving in time (`--features time-windows`; `scripts/test-all` builds
/// it and passes its path in `SKYROAD_TIME_WINDOWS_ELF`).
fn time_windows_elf() -> PathBuf {
    std::env::var_os("SKYROAD_TIME_WINDOWS_ELF")
        .map(PathBuf::from)
        .unwrap_or_else(|| panic!("SKYROAD_TIME_WINDOWS_ELF not set ({NEEDS})"))
}

/// The board built reserving in time decides as the in-process
/// supervisor with `bench policy`'s settings: the same plans, windows and re-timings, with
/// UAS held back at random; both runs pass the replay from the wire.
#[test]
#[ignore = "needs qemu-system-arm and the time-windows firmware ELF (scripts/test-all runs it)"]
fn reservations_in_time_in_qemu_decide_exactly_as_the_sim_link() {
    use host_tools::policy_comparison::{fly_in_time, poisson_requests, time_windows_config};
    let elf = time_windows_elf();
    let bytes = graph_bytes();
    let g = GraphView::from_bytes(&bytes).unwrap();
    let reqs = poisson_requests(&g, 3000.0, 0.1, 4).unwrap();
    let q = Qemu::start(&elf, false).unwrap_or_else(|e| panic!("{e:#} ({NEEDS})"));
    let mut qc = Client::new(q);
    let emulated = fly_in_time(&mut qc, &g, &reqs, 500, 0.05, 2, true).unwrap();
    stack_within_budget(&mut qc, "reserving in time");
    let sim = SimLink::new(g, time_windows_config(1), None).unwrap();
    let hosted = fly_in_time(&mut Client::new(sim), &g, &reqs, 500, 0.05, 2, true).unwrap();
    emulated.replay().unwrap();
    assert!(
        emulated.flights.len() > 100,
        "served {}",
        emulated.flights.len()
    );
    assert!(emulated.retimed > 10, "re-timed {}", emulated.retimed);
    assert_eq!(emulated.flights, hosted.flights);
    assert_eq!(
        (emulated.rejected(), emulated.retimed, &emulated.conflicted),
        (hosted.rejected(), hosted.retimed, &hosted.conflicted)
    );
}

/// The firmware built with a signing key (`scripts/test-all` builds it with
/// `SKYROAD_KEY_FILE=tests/data/keys/test-only.hex` and passes its path in
/// `SKYROAD_SIGNED_ELF`): the paper scenario signed with the key decides as the in-process
/// supervisor; an unsigned frame, a wrong key, a replay and a flipped bit in the signature
/// are each refused and the firmware keeps serving.
#[test]
#[ignore = "needs qemu-system-arm and the signed firmware ELF (scripts/test-all runs it)"]
fn signed_frames_in_qemu_are_obeyed_and_forged_or_replayed_ones_refused() {
    use skyroad_shared::sign::Key;
    let elf = std::env::var_os("SKYROAD_SIGNED_ELF")
        .map(PathBuf::from)
        .unwrap_or_else(|| panic!("SKYROAD_SIGNED_ELF not set ({NEEDS})"));
    let key_path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/keys/test-only.hex");
    let key = host_tools::link::read_key(&key_path).unwrap();
    let bytes = graph_bytes();
    let g = GraphView::from_bytes(&bytes).unwrap();
    let cfg = ScenarioConfig {
        uas: 30,
        steps: 300,
        seed: 4,
        ..ScenarioConfig::default()
    };
    let reqs = random_requests(&g, &cfg).unwrap();
    let q = Qemu::start(&elf, false).unwrap_or_else(|e| panic!("{e:#} ({NEEDS})"));
    let mut c = Client::new(q).with_key(key.clone(), 1);
    let emulated = run(&mut c, &g, &cfg, &reqs).unwrap();
    // Start-up and the main loop of the signed build (the signature checks' buffers too).
    stack_within_budget(&mut c, "signed");
    let sim = BoardSimLink::with_capacity(g, cfg.ground_station(), None).unwrap();
    let hosted = run(&mut Client::new(sim), &g, &cfg, &reqs).unwrap();
    assert_eq!(emulated.flights, hosted.flights);
    assert!(emulated.served() > 20);

    // Frame by frame on a fresh boot.
    let mut q = Qemu::start(&elf, false).unwrap_or_else(|e| panic!("{e:#} ({NEEDS})"));
    let signed = |req_id: u32, cmd: Command, k: &Key, ts: u64| {
        let mut f = [0u8; MAX_FRAME];
        let m = skyroad_shared::frame::encode_signed(
            &HostFrame {
                seq: req_id,
                req_id,
                cmd,
            },
            Some((k, 1, ts)),
            &mut f,
        )
        .unwrap();
        f[..m].to_vec()
    };
    let err = |m: &DeviceMsg| match m {
        DeviceMsg::Error { error, .. } => *error,
        other => panic!("not an error: {other:?}"),
    };
    // Unsigned: refused before anything, even hello.
    assert_eq!(
        err(&exchange(&mut q, &frame(1, Command::Hello), 1)[0]),
        LinkError::Unsigned
    );
    let hello = signed(2, Command::Hello, &key, 10);
    let boot = match &exchange(&mut q, &hello, 1)[0] {
        DeviceMsg::Reply {
            reply: Reply::Hello(h),
            ..
        } => h.boot,
        other => panic!("{other:?}"),
    };
    // Nothing before the session attests this boot; then the attestation.
    assert_eq!(
        err(&exchange(&mut q, &signed(3, Command::Status, &key, 11), 1)[0]),
        LinkError::Unattested
    );
    assert!(matches!(
        exchange(&mut q, &signed(3, Command::Attest { boot }, &key, 12), 1)[0],
        DeviceMsg::Reply {
            reply: Reply::Ack,
            ..
        }
    ));
    let wrong = signed(3, Command::Status, &Key::new([1; 32]), 20);
    assert_eq!(
        err(&exchange(&mut q, &wrong, 1)[0]),
        LinkError::BadSignature
    );
    assert_eq!(err(&exchange(&mut q, &hello, 1)[0]), LinkError::Replay);
    // A flipped bit in the tag (the byte before the CRC's four and the delimiter; COBS
    // leaves non-zero bytes as they are, and the CRC is recomputed by hand here).
    let mut body = signed(4, Command::Status, &key, 30);
    body.pop();
    let mut dec = body.clone();
    let n = cobs::decode_in_place(&mut dec).unwrap();
    dec.truncate(n - 4);
    let last = dec.len() - 1;
    dec[last] ^= 0x01;
    let crc = skyroad_shared::graph::CRC32.checksum(&dec);
    dec.extend_from_slice(&crc.to_le_bytes());
    let mut enc = vec![0u8; cobs::max_encoding_length(dec.len())];
    let k = cobs::encode(&dec, &mut enc);
    enc.truncate(k);
    enc.push(0);
    assert_eq!(err(&exchange(&mut q, &enc, 1)[0]), LinkError::BadSignature);
    // And a genuine frame, newer than all, is served.
    assert!(matches!(
        exchange(&mut q, &signed(5, Command::Status, &key, 40), 1)[0],
        DeviceMsg::Reply {
            reply: Reply::Status(_),
            ..
        }
    ));
}

/// A signed session recorded on one boot and replayed byte for byte on the next is obeyed in
/// nothing, whatever the launcher does: a QEMU started without a boot seed (the RAM word
/// left zero, as a command line typed by hand leaves it) gives the firmware no boot id it can
/// vouch for, and the signed build refuses every signed command by name; a new seed is a new
/// boot, which the old session's attestation does not name.
#[test]
#[ignore = "needs qemu-system-arm and the signed firmware ELF (scripts/test-all runs it)"]
fn a_signed_session_replayed_after_a_reboot_is_refused_with_or_without_a_seed() {
    use skyroad_shared::sign::Key;
    let elf = std::env::var_os("SKYROAD_SIGNED_ELF")
        .map(PathBuf::from)
        .unwrap_or_else(|| panic!("SKYROAD_SIGNED_ELF not set ({NEEDS})"));
    let key_path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/keys/test-only.hex");
    let key: Key = host_tools::link::read_key(&key_path).unwrap();
    let bytes = graph_bytes();
    let g = GraphView::from_bytes(&bytes).unwrap();
    let main: Vec<u32> = (0..g.segment_count())
        .filter(|&i| g.component(i) == Some(0))
        .collect();
    let (a, b) = (main[0], main[main.len() / 2]);
    let signed = |req_id: u32, cmd: Command, ts: u64| {
        let mut f = [0u8; MAX_FRAME];
        let m = skyroad_shared::frame::encode_signed(
            &HostFrame {
                seq: req_id,
                req_id,
                cmd,
            },
            Some((&key, 1, ts)),
            &mut f,
        )
        .unwrap();
        f[..m].to_vec()
    };
    let submit = Command::Submit {
        uas: 5,
        start: Endpoint::Segment(a),
        goal: Endpoint::Segment(b),
        submitted: 0,
        speed_cm_s: 0,
        fixed_wing: false,
    };
    // Recorded on a boot with its seed.
    let mut q = Qemu::start_seeded(&elf, false, Some(0x0bad_5eed))
        .unwrap_or_else(|e| panic!("{e:#} ({NEEDS})"));
    let hello = signed(1, Command::Hello, 10);
    let boot = match &exchange(&mut q, &hello, 1)[0] {
        DeviceMsg::Reply {
            reply: Reply::Hello(h),
            ..
        } => h.boot,
        other => panic!("{other:?}"),
    };
    let attest = signed(2, Command::Attest { boot }, 11);
    let sub = signed(3, submit, 12);
    let session = [hello, attest, sub];
    let replies: Vec<DeviceMsg> = session[1..]
        .iter()
        .map(|f| exchange(&mut q, f, 1).remove(0))
        .collect();
    assert!(
        matches!(
            replies[1],
            DeviceMsg::Reply {
                reply: Reply::Allocated { .. },
                ..
            }
        ),
        "the genuine session is obeyed: {:?}",
        replies[1]
    );
    drop(q);

    // Replayed to a board started without a seed: nothing is obeyed, hello included.
    let mut q = Qemu::start_seeded(&elf, false, None).unwrap_or_else(|e| panic!("{e:#} ({NEEDS})"));
    for (i, f) in session.iter().enumerate() {
        match exchange(&mut q, f, 1).remove(0) {
            DeviceMsg::Error { req_id, error } => {
                assert_eq!((req_id, error), (Some(i as u32 + 1), LinkError::NoBootId))
            }
            other => panic!("frame {i} replayed to an unseeded board: {other:?}"),
        }
    }
    drop(q);

    // Replayed to a board with a new seed: its hello is answered (which changes nothing),
    // and the old attestation names another boot.
    let mut q = Qemu::start_seeded(&elf, false, Some(0x0bad_5eef))
        .unwrap_or_else(|e| panic!("{e:#} ({NEEDS})"));
    let DeviceMsg::Reply {
        reply: Reply::Hello(h),
        ..
    } = exchange(&mut q, &session[0], 1).remove(0)
    else {
        panic!("hello");
    };
    assert_ne!(h.boot, boot, "a new seed is a new boot id");
    for f in &session[1..] {
        let m = exchange(&mut q, f, 1).remove(0);
        assert!(
            matches!(
                m,
                DeviceMsg::Error {
                    error: LinkError::Unattested,
                    ..
                }
            ),
            "{m:?}"
        );
    }
}

/// The firmware in QEMU killed (the process, as a power cut) and started again at chosen
/// sends of the host: before the bytes reach it (`before`), or after it answered them and
/// before the host reads the answer (`after`: executed, the reply lost).
struct Restarting {
    elf: PathBuf,
    q: Qemu,
    before: std::collections::BTreeSet<u64>,
    after: std::collections::BTreeSet<u64>,
    sends: u64,
    restarts: u32,
}

impl Restarting {
    fn restart(&mut self) {
        // Dropping the old QEMU kills it; the new one is a new boot with a new seed.
        self.q = Qemu::start(&self.elf, false).unwrap_or_else(|e| panic!("{e:#} ({NEEDS})"));
        self.restarts += 1;
    }
}

impl Transport for Restarting {
    fn send(&mut self, bytes: &[u8]) -> std::io::Result<()> {
        self.sends += 1;
        if self.before.contains(&self.sends) {
            self.restart();
            return Ok(());
        }
        self.q.send(bytes)?;
        if self.after.contains(&self.sends) {
            // Wait until the device has answered (a whole frame back), then cut it off.
            let mut buf = [0u8; 4096];
            let deadline = std::time::Instant::now() + Duration::from_secs(5);
            while std::time::Instant::now() < deadline {
                let n = self.q.recv(&mut buf, Duration::from_millis(50))?;
                if buf[..n].contains(&0) {
                    break;
                }
            }
            self.restart();
        }
        Ok(())
    }

    fn recv(&mut self, buf: &mut [u8], timeout: Duration) -> std::io::Result<usize> {
        self.q.recv(buf, timeout)
    }
}

/// Resets lose nothing: the firmware is killed and restarted at many points of the paper
/// scenario, between a request and its reply too; the host restores it from its journal
/// each time, and the decisions and the log equal those of an uninterrupted run.
#[test]
#[ignore = "needs qemu-system-arm and the firmware ELF (scripts/test-all runs it)"]
fn killed_and_restarted_at_many_points_the_firmware_decides_as_an_uninterrupted_run() {
    let bytes = graph_bytes();
    let g = GraphView::from_bytes(&bytes).unwrap();
    let cfg = ScenarioConfig {
        uas: 30,
        steps: 240,
        seed: 5,
        late_rate: 0.1,
        closures: vec!["30:120:150,150,0,450,450,60".parse().unwrap()],
        ..ScenarioConfig::default()
    };
    let reqs = random_requests(&g, &cfg).unwrap();
    // Every start is a new boot, and the hello says so (the seed QEMU's loader leaves).
    let boots: Vec<u32> = (0..2)
        .map(|_| {
            let h = Client::new(start()).hello().unwrap();
            assert!(h.fresh);
            h.boot
        })
        .collect();
    assert!(
        boots[0] != 0 && boots[1] != 0 && boots[0] != boots[1],
        "{boots:x?}"
    );
    let dir = tempfile::tempdir().unwrap();
    // The uninterrupted run, journaled as the restarted one will be (same frames).
    let (hosted, sends) = {
        let j = host_tools::link::Journal::open(&dir.path().join("sim.journal"), &bytes).unwrap();
        let sim = BoardSimLink::with_capacity(g, cfg.ground_station(), None).unwrap();
        let mut c = Client::new(sim).with_journal(j);
        let log = run(&mut c, &g, &cfg, &reqs).unwrap();
        (log, c.stats().frames_sent)
    };
    // Restarts spread over the run: 8 lost sends, 8 lost replies.
    let at = |i: u64, off: u64| 5 + (i * sends / 8 + off * 97) % (sends - 5);
    let t = Restarting {
        elf: default_elf(),
        q: start(),
        before: (0..8).map(|i| at(i, 0)).collect(),
        after: (0..8).map(|i| at(i, 1) + sends / 16).collect(),
        sends: 0,
        restarts: 0,
    };
    let j = host_tools::link::Journal::open(&dir.path().join("qemu.journal"), &bytes).unwrap();
    let mut c = Client::new(t).with_journal(j);
    let emulated = run(&mut c, &g, &cfg, &reqs).unwrap_or_else(|e| panic!("{e:#}"));
    let restarts = c.transport().restarts;
    eprintln!(
        "{restarts} restarts, {} restores, {} served, {} journal records",
        c.restores(),
        emulated.served(),
        c.journal().unwrap().records()
    );
    assert!(restarts >= 14, "only {restarts} restarts");
    assert!(c.restores() >= 10, "only {} restores", c.restores());
    assert!(emulated.served() > 20, "served {}", emulated.served());
    assert_eq!(emulated.flights, hosted.flights);
    assert_eq!(emulated.events, hosted.events);
    assert_eq!(emulated.reserved, hosted.reserved);
}

/// Resets lose nothing when reserving in time either: the time-windows firmware is killed
/// and restarted at many points (between a request and its reply too), its flights come back
/// with their windows from the journal, and it decides as an uninterrupted in-process run:
/// the same plans, windows, re-timings and conflicts.
#[test]
#[ignore = "needs qemu-system-arm and the time-windows firmware ELF (scripts/test-all runs it)"]
fn reserving_in_time_killed_and_restarted_the_firmware_decides_as_an_uninterrupted_run() {
    use host_tools::policy_comparison::{fly_in_time, poisson_requests, time_windows_config};
    let elf = time_windows_elf();
    let bytes = graph_bytes();
    let g = GraphView::from_bytes(&bytes).unwrap();
    let reqs = poisson_requests(&g, 1500.0, 0.1, 7).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let steps = 240;
    let (hosted, sends) = {
        let j = host_tools::link::Journal::open(&dir.path().join("sim.journal"), &bytes).unwrap();
        let sim = SimLink::new(g, time_windows_config(1), None).unwrap();
        let mut c = Client::new(sim).with_journal(j);
        let run = fly_in_time(&mut c, &g, &reqs, steps, 0.1, 2, true).unwrap();
        (run, c.stats().frames_sent)
    };
    let at = |i: u64, off: u64| 5 + (i * sends / 8 + off * 97) % (sends - 5);
    let t = Restarting {
        q: Qemu::start(&elf, false).unwrap_or_else(|e| panic!("{e:#} ({NEEDS})")),
        elf,
        before: (0..8).map(|i| at(i, 0)).collect(),
        after: (0..8).map(|i| at(i, 1) + sends / 16).collect(),
        sends: 0,
        restarts: 0,
    };
    let j = host_tools::link::Journal::open(&dir.path().join("qemu.journal"), &bytes).unwrap();
    let mut c = Client::new(t).with_journal(j);
    let emulated =
        fly_in_time(&mut c, &g, &reqs, steps, 0.1, 2, true).unwrap_or_else(|e| panic!("{e:#}"));
    let restarts = c.transport().restarts;
    eprintln!(
        "in time: {restarts} restarts, {} restores, {} served, {} re-timed, {} journal records",
        c.restores(),
        emulated.flights.len(),
        emulated.retimed,
        c.journal().unwrap().records()
    );
    emulated.replay().unwrap();
    assert!(restarts >= 14, "only {restarts} restarts");
    assert!(c.restores() >= 10, "only {} restores", c.restores());
    assert!(
        emulated.flights.len() > 20,
        "served {}",
        emulated.flights.len()
    );
    assert!(emulated.retimed > 0, "no re-timing to restore");
    assert_eq!(emulated.flights, hosted.flights);
    assert_eq!(
        (emulated.rejected(), emulated.retimed, &emulated.conflicted),
        (hosted.rejected(), hosted.retimed, &hosted.conflicted)
    );
}
