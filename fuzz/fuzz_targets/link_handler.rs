//! The firmware link handler, with a supervisor behind it, on arbitrary bytes: never panics,
//! and the supervisor stays consistent. A session is opened first so commands reach the
//! supervisor. Inputs starting with an even byte go to the handler raw, in chunks; the others
//! are cut at `0xff` into payloads that are framed properly (valid COBS and CRC), so the
//! fuzzer gets past the checksum into decoding and execution. Bit 2 of the first byte runs the
//! supervisor in physical motion; bit 4 provisions the link with a key, and then the framed
//! payloads are signed with it (timestamps from the payload's last byte, so replays and
//! stale frames come too), the raw bytes meet the signature check. Bit 5 restores the device
//! first from the data (`Restore` steps: flights on walks along the graph's edges, so paths
//! are often valid and overlap, with fields drawn from the bytes, some out of range), then
//! goes on as above on the restored state; every segment held must lie on its holder's path.
#![no_main]
use std::sync::OnceLock;

use host_tools::city::City;
use host_tools::generate::build;
use host_tools::generate::laplace::SolveOptions;
use libfuzzer_sys::fuzz_target;
use skyroad_firmware::link::Link;
use skyroad_firmware::{Config, Policy, Supervisor, TimeWindows, WholePath};
use skyroad_shared::frame::{encode_signed, frame_parts_signed, MAX_FRAME};
use skyroad_shared::graph::encode::encode as encode_graph;
use skyroad_shared::protocol::{
    Command, HostFrame, Restore, RestoredFlight, RestoredRequest, WireConformance, WireWindow,
};
use skyroad_shared::sign::Key;
use skyroad_shared::GraphView;

fn graph() -> &'static [u8] {
    static G: OnceLock<Vec<u8>> = OnceLock::new();
    G.get_or_init(|| {
        let city = City::parse(include_bytes!("../seeds/tiny-city.json"), "tiny-city.json")
            .expect("seed city parses");
        let built = build(&city, [0; 32], &SolveOptions::default()).expect("seed city builds");
        encode_graph(&built.data).expect("seed graph encodes")
    })
}

/// The fuzzed supervisor's path store, segments.
const POOL: usize = 128;

fuzz_target!(|data: &[u8]| {
    let g = GraphView::from_bytes(graph()).expect("seed graph is valid");
    // Bit 2 of the first byte picks physical motion (speeds, metres, conformance), bit 3
    // reservations in time with it (SIPP, windows, re-timing).
    let first = data.first().copied().unwrap_or(0);
    let motion = if first & 12 != 0 {
        skyroad_firmware::motion::Motion::Physical
    } else {
        skyroad_firmware::motion::Motion::Paper
    };
    let reservation = if first & 8 != 0 {
        skyroad_firmware::Reservation::TimeWindows {
            tick_ms: 250,
            headway_ticks: 2,
        }
    } else {
        skyroad_firmware::Reservation::WholePath
    };
    let cfg = Config {
        motion,
        reservation,
        ..Config::DEFAULT
    };
    // Few A* slots (or planner states) and a small path store, so that searches run out of
    // slots, paths out of room, and the store is packed. The policy is the supervisor's type,
    // as on a board.
    if first & 8 != 0 {
        run(
            Box::new(Supervisor::<256, 8, 64, 8, TimeWindows<256, 64, 256>, POOL>::new(cfg)),
            g,
            data,
            first,
        );
    } else {
        run(
            Box::new(Supervisor::<256, 8, 64, 8, WholePath<256, 64>, POOL>::new(
                cfg,
            )),
            g,
            data,
            first,
        );
    }
});

/// The run on `data` against `sup`, whose first byte is `first`.
fn run<P: Policy>(
    mut sup: Box<Supervisor<256, 8, 64, 8, P, POOL>>,
    g: GraphView<'_>,
    data: &[u8],
    first: u8,
) {
    sup.attach(&g).expect("seed graph fits");
    let key = (first & 16 != 0).then(|| Key::new([0x5a; 32]));
    let mut link: Box<Link> = Box::new(Link::with_key(key.clone()));
    // A quarter of the runs are a board that started without a boot id (no seed): signed,
    // it refuses everything.
    if first & 96 != 96 {
        link.set_boot(0x5eed_b007);
    }
    let mut out = heapless::Vec::<u8, 65536>::new();
    let mut hello = [0u8; MAX_FRAME];
    let hello_msg = HostFrame {
        seq: 0,
        req_id: 0,
        cmd: Command::Hello,
    };
    let n =
        encode_signed(&hello_msg, key.as_ref().map(|k| (k, 1, 1)), &mut hello).expect("hello fits");
    link.receive(&mut *sup, &g, &hello[..n], &mut out);
    // A signed session attests this boot before anything else.
    let attest = HostFrame {
        seq: 1,
        req_id: 1,
        cmd: Command::Attest { boot: link.boot() },
    };
    let n =
        encode_signed(&attest, key.as_ref().map(|k| (k, 1, 2)), &mut hello).expect("attest fits");
    link.receive(&mut *sup, &g, &hello[..n], &mut out);
    let Some((&mode, rest)) = data.split_first() else {
        return;
    };
    let mut req_id = 2;
    let mut send = |cmd: Command,
                    link: &mut Link,
                    sup: &mut Supervisor<256, 8, 64, 8, P, POOL>,
                    out: &mut heapless::Vec<u8, 65536>| {
        let mut f = [0u8; MAX_FRAME];
        let msg = HostFrame {
            seq: req_id,
            req_id,
            cmd,
        };
        if let Ok(n) = encode_signed(
            &msg,
            key.as_ref().map(|k| (k, 1, 1 + u64::from(req_id))),
            &mut f,
        ) {
            out.clear();
            link.receive(sup, &g, &f[..n], out);
        }
        req_id += 1;
    };
    let rest = if first & 32 != 0 {
        let (restore, rest) = rest.split_at(rest.len().min(80));
        let k = u32::from(restore.first().copied().unwrap_or(0));
        send(
            Command::Restore(Restore::Begin { k }),
            &mut link,
            &mut sup,
            &mut out,
        );
        for c in restore.chunks(8).skip(1) {
            let b = |i: usize| c.get(i).copied().unwrap_or(0);
            let segs = g.segment_count().max(1);
            let mut at = u32::from(u16::from_le_bytes([b(0), b(1)])) % segs;
            let len = usize::from(b(2) % 12) + 1;
            let mut path = heapless::Vec::new();
            for j in 0..len {
                let _ = path.push(at as u16);
                let n = g.successors(at).count();
                if n == 0 {
                    break;
                }
                at = g
                    .successors(at)
                    .nth(usize::from(b(3 + j % 5)) % n)
                    .unwrap_or(at);
            }
            let len = path.len() as u16;
            let request = RestoredRequest {
                uas: u32::from(b(5) % 6),
                start: u32::from(path.first().copied().unwrap_or(0)),
                goal: u32::from(path.last().copied().unwrap_or(0)),
                submitted: k.saturating_sub(u32::from(b(6) % 4)),
                speed_cm_s: u32::from(b(7)) * 8,
                fixed_wing: false,
            };
            let cmd = if b(4) & 0x80 != 0 {
                Restore::Waiting(request)
            } else {
                let completed = u16::from(b(6)) % (len + 2);
                let t_alloc = k.saturating_sub(u32::from(b(7) % 3));
                Restore::Flight(RestoredFlight {
                    slot: u16::from(b(4) % 10),
                    request,
                    t_alloc,
                    t_max: u32::from(len),
                    t_check: t_alloc + u32::from(len) + u32::from(b(3) % 2),
                    completed,
                    released: completed.saturating_sub(u16::from(b(1) % 3)),
                    // Now and then longer than the part sent: the rest comes as a `Path`.
                    len: len + u16::from(b(0) % 4 == 0) * 2,
                    path,
                    reported_m: f32::from(b(2)),
                    done: b(6) & 0x40 != 0,
                    overdue: b(6) & 0x20 != 0,
                    conformance: WireConformance::Conforming,
                    conflict: b(6) & 0x10 != 0,
                })
            };
            send(Command::Restore(cmd), &mut link, &mut sup, &mut out);
            if b(0) % 4 == 0 {
                // Two more segments along the walk (or not, to be refused).
                let n = g.successors(at).count().max(1);
                let next = g.successors(at).nth(usize::from(b(7)) % n).unwrap_or(at);
                let segments = [at as u16, next as u16].into_iter().collect();
                send(
                    Command::Restore(Restore::Path {
                        uas: u32::from(b(5) % 6),
                        segments,
                    }),
                    &mut link,
                    &mut sup,
                    &mut out,
                );
            }
            if first & 8 != 0 {
                // Reserving in time: windows for its positions (some empty, now and then
                // more than it has), in one step or two.
                let n = usize::from(len) + usize::from(b(0) % 4 == 0) * 2;
                let w: heapless::Vec<WireWindow, 16> = (0..n)
                    .map(|j| WireWindow {
                        after: u16::from(b(j % 8) % 16),
                        ticks: u16::from(b((j + 3) % 8) % 6),
                    })
                    .collect();
                let cut = if b(1) % 2 == 0 { w.len() } else { w.len() / 2 };
                for part in [&w[..cut], &w[cut..]] {
                    if part.is_empty() {
                        continue;
                    }
                    send(
                        Command::Restore(Restore::Windows {
                            uas: u32::from(b(5) % 6),
                            windows: part.iter().copied().collect(),
                        }),
                        &mut link,
                        &mut sup,
                        &mut out,
                    );
                }
            }
        }
        send(
            Command::Restore(Restore::End),
            &mut link,
            &mut sup,
            &mut out,
        );
        rest
    } else {
        rest
    };
    // After the restore's timestamps.
    let base = 2 + u64::from(req_id);
    if mode % 2 == 0 {
        let chunk = usize::from(mode / 2).max(1);
        for c in rest.chunks(chunk) {
            out.clear();
            link.receive(&mut *sup, &g, c, &mut out);
        }
    } else {
        for (i, payload) in rest.split(|&b| b == 0xff).enumerate() {
            let mut f = [0u8; MAX_FRAME];
            let ts = base + i as u64 - u64::from(payload.last().copied().unwrap_or(0) % 3 == 0);
            if let Ok(n) = frame_parts_signed(&[payload], key.as_ref().map(|k| (k, 1, ts)), &mut f)
            {
                out.clear();
                link.receive(&mut *sup, &g, &f[..n], &mut out);
            }
        }
    }
    let (reserved, closed) = sup.occupancy();
    assert!(reserved <= g.segment_count() && closed <= g.segment_count());
    let held: usize = sup.flights().map(|f| sup.path(f).len()).sum();
    assert!(held <= sup.paths_held() && sup.paths_held() <= POOL);
    assert!(reserved as usize <= held);
    // No two flights' windows share a step of a segment.
    let mut windows = std::vec::Vec::new();
    for f in sup.flights() {
        assert_eq!(sup.path(f).len(), usize::from(f.path_len()));
        for i in 0..sup.path(f).len() {
            if let Some(w) = sup.window_of(f.request.uas, i) {
                windows.push((w, f.request.uas));
            }
        }
    }
    for (i, &((s, a, b), u)) in windows.iter().enumerate() {
        for &((t, c, d), v) in &windows[i + 1..] {
            assert!(
                s != t || u == v || b <= c || d <= a,
                "segment {s}: {u} holds {a}..{b}, {v} holds {c}..{d}"
            );
        }
    }
    for s in 0..g.segment_count() as u16 {
        if let Some(uas) = sup.owner_of(s) {
            let f = sup.flight(uas).expect("a holder is a flight");
            assert!(
                sup.path(f).contains(&s),
                "segment {s} held by {uas} off its path"
            );
        }
    }
}
