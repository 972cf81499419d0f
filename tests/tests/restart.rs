//! Resets lose nothing: the simulated ground station restarts at many points of a scenario
//! (before a command reaches it, and after it executed one whose reply is then lost), the
//! host restores it from its journal, and the run decides exactly as an uninterrupted one.
//! Restores that would conflict are refused with the reason; the journal survives a torn
//! write and names a corrupt record's byte.

mod common;

use std::collections::BTreeSet;

use common::{paper_graph, tiny_graph};
use host_tools::link::journal::{Journal, JournalError};
use host_tools::link::{Client, ClientError, Restarts, SimLink};
use host_tools::simulate::{
    random_requests, run, Closure, MotionMode, RequestSpec, ScenarioConfig, SimLog,
};
use skyroad_shared::protocol::{
    Command, Endpoint, Refusal, Reply, Restore, RestoreError, RestoredFlight, RestoredRequest,
    WireConformance, WireWindow,
};
use skyroad_shared::GraphView;

/// What the device holds at the end: per flight (by slot) its UAS, path, progress and
/// checks, the waiting UAS, the closures, the step.
fn device_state(link: &SimLink<'_>) -> String {
    let sup = link.supervisor();
    let g = GraphView::from_bytes(paper_graph()).unwrap();
    let flights: Vec<String> = sup
        .flights()
        .map(|f| {
            format!(
                "slot {:?} uas {} path {:?} done {} completed {} released {} t {} {} {} {:?} {}",
                sup.slot_of_uas(f.request.uas),
                f.request.uas,
                sup.path(f),
                f.done(),
                f.completed,
                f.released,
                f.t_alloc,
                f.t_max,
                f.t_check,
                f.conformance(),
                f.overdue(),
            )
        })
        .collect();
    let waiting: Vec<u32> = sup.waiting().map(|r| r.uas).collect();
    let closed: Vec<(u32, u8)> = (0..g.segment_count())
        .map(|s| (s, sup.closures_of(s as u16)))
        .filter(|&(_, c)| c > 0)
        .collect();
    format!(
        "k {}\n{}\nwaiting {waiting:?}\nclosed {closed:?}",
        sup.now(),
        flights.join("\n")
    )
}

/// About 40 restarts a run of `sends` frames, lost sends and lost replies alike, at points
/// drawn from the run's own frames (the restores add frames, so later points shift).
fn restart_plan(seed: u64, sends: u64) -> Restarts {
    let mut x = seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1;
    let mut next = || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        1 + x % sends
    };
    Restarts {
        before: (0..20).map(|_| next()).collect::<BTreeSet<_>>(),
        after: (0..20).map(|_| next()).collect::<BTreeSet<_>>(),
        done: 0,
    }
}

/// The journal on disk alone gives the device's state back: read again, it folds to the
/// state the client kept.
fn journal_reads_back(c: &Client<SimLink<'_>>) {
    let j = c.journal().unwrap();
    let reread = host_tools::link::journal::read(j.path(), paper_graph()).unwrap();
    assert_eq!(&reread, j.state());
}

fn scenarios() -> Vec<ScenarioConfig> {
    vec![
        // The paper's motion, late UAS (overdue flights), a closure over part of the city.
        ScenarioConfig {
            uas: 40,
            steps: 260,
            late_rate: 0.2,
            closures: vec!["40:140:100,100,0,500,500,60".parse::<Closure>().unwrap()],
            ..ScenarioConfig::default()
        },
        // Physical motion at jittered speeds: progress in metres, conformance events.
        ScenarioConfig {
            uas: 30,
            steps: 200,
            late_rate: 0.1,
            motion: MotionMode::Physical,
            speed_jitter: 0.5,
            seed: 11,
            ..ScenarioConfig::default()
        },
    ]
}

#[test]
fn restarts_at_many_points_decide_as_an_uninterrupted_run() {
    let g = GraphView::from_bytes(paper_graph()).unwrap();
    for cfg in scenarios() {
        let reqs = random_requests(&g, &cfg).unwrap();
        let (plain, sends, plain_state) = {
            let mut c = Client::new(SimLink::new(g, cfg.ground_station(), None).unwrap());
            let log = run(&mut c, &g, &cfg, &reqs).unwrap();
            let st = device_state(c.transport());
            (log, c.stats().frames_sent, st)
        };
        assert!(plain.served() > 10, "a scenario worth restarting");
        for seed in 0..3u64 {
            let plan = restart_plan(seed ^ 0xdead_beef, sends);
            let dir = tempfile::tempdir().unwrap();
            let journal =
                Journal::open(&dir.path().join("station.journal"), paper_graph()).unwrap();
            let link = SimLink::new(g, cfg.ground_station(), None)
                .unwrap()
                .with_restarts(plan);
            let mut c = Client::new(link).with_journal(journal);
            let log: SimLog = run(&mut c, &g, &cfg, &reqs).unwrap();
            let restarts = c.transport().restarts();
            eprintln!(
                "seed {seed}: {restarts} restarts, {} restores, {} served, {} journal records",
                c.restores(),
                log.served(),
                c.journal().unwrap().records()
            );
            assert!(restarts >= 20, "seed {seed}: only {restarts} restarts");
            assert!(c.restores() >= 1, "seed {seed}: never restored");
            assert_eq!(
                serde_json::to_value(&log).unwrap(),
                serde_json::to_value(&plain).unwrap(),
                "seed {seed}: a run with {restarts} restarts decided otherwise"
            );
            assert_eq!(device_state(c.transport()), plain_state, "seed {seed}");
            journal_reads_back(&c);
        }
    }
}

#[test]
fn without_a_journal_a_restart_is_an_error_that_says_so() {
    let (g, cfg, reqs) = small_scenario();
    let plan = Restarts {
        before: [40].into(),
        ..Restarts::default()
    };
    let link = SimLink::new(g, cfg.ground_station(), None)
        .unwrap()
        .with_restarts(plan);
    let mut c = Client::new(link);
    let e = format!("{:#}", run(&mut c, &g, &cfg, &reqs).unwrap_err());
    assert!(e.contains("restarted") && e.contains("--journal"), "{e}");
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

fn refusal(c: &mut Client<SimLink<'_>>, cmd: Command) -> Option<Refusal> {
    match c.call(cmd).unwrap().reply {
        Reply::Refused(r) => Some(r),
        _ => None,
    }
}

#[test]
fn restores_that_conflict_are_refused_with_the_reason_and_change_nothing() {
    let g = GraphView::from_bytes(paper_graph()).unwrap();
    let link = SimLink::new(g, skyroad_firmware::Config::DEFAULT, None).unwrap();
    let mut c = Client::new(link);
    assert!(c.hello().unwrap().fresh);
    // A real path from the device itself, then a fresh device to restore into.
    let main: Vec<u32> = (0..g.segment_count())
        .filter(|&i| g.component(i) == Some(0))
        .collect();
    let mut allocate = |uas, a: u32, b: u32| match c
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
    };
    let path = allocate(1, main[0], main[60]);
    // Another, apart from it (the device held the first when it planned this one).
    let other = allocate(2, main[400], main[700]);
    assert!(other.len() > 7, "{other:?}");
    assert!(
        !c.hello().unwrap().fresh,
        "a device with a flight is not fresh"
    );
    use RestoreError as E;
    let not = |e| Some(Refusal::Restore(e));
    assert_eq!(
        refusal(&mut c, Command::Restore(Restore::Begin { k: 5 })),
        not(E::NotFresh)
    );
    let mut c = Client::new(SimLink::new(g, skyroad_firmware::Config::DEFAULT, None).unwrap());
    c.hello().unwrap();
    let flight = |slot, uas, p: &[u16]| Command::Restore(Restore::Flight(restored(slot, uas, p)));
    assert_eq!(refusal(&mut c, flight(0, 1, &path)), not(E::NotRestoring));
    assert_eq!(
        refusal(&mut c, Command::Restore(Restore::Begin { k: 5 })),
        None
    );
    assert_eq!(refusal(&mut c, flight(0, 1, &path)), None);
    let before = device_state(c.transport());
    // Another flight over one of its segments: refused, naming the segment and its holder.
    let mut overlap = path[3..].to_vec();
    overlap.truncate(4);
    assert_eq!(
        refusal(&mut c, flight(1, 2, &overlap)),
        not(E::Held {
            segment: u32::from(overlap[0]),
            by: 1
        })
    );
    assert_eq!(
        refusal(&mut c, flight(0, 3, &path[8..])),
        not(E::SlotTaken { slot: 0 })
    );
    assert_eq!(refusal(&mut c, flight(2, 1, &path[8..])), not(E::Duplicate));
    // A path that jumps (not along the graph's edges), or ends elsewhere.
    let jump = [path[8], path[10]];
    assert_eq!(refusal(&mut c, flight(2, 4, &jump)), not(E::BadPath));
    let mut bad = restored(2, 5, &path[8..]);
    bad.request.goal = u32::from(path[9]);
    assert_eq!(
        refusal(&mut c, Command::Restore(Restore::Flight(bad))),
        not(E::BadPath)
    );
    let mut bad = restored(2, 5, &path[8..]);
    bad.released = 2;
    assert_eq!(
        refusal(&mut c, Command::Restore(Restore::Flight(bad))),
        not(E::BadField),
        "released beyond completed"
    );
    let mut bad = restored(200, 5, &path[8..]);
    bad.slot = 200;
    assert_eq!(
        refusal(&mut c, Command::Restore(Restore::Flight(bad))),
        not(E::SlotTaken { slot: 200 })
    );
    // Nothing that changes state but closures until the restore ends.
    assert_eq!(refusal(&mut c, Command::Tick { k: 6 }), not(E::Restoring));
    assert_eq!(
        refusal(
            &mut c,
            Command::Submit {
                uas: 9,
                start: Endpoint::Segment(main[100]),
                goal: Endpoint::Segment(main[120]),
                submitted: 5,
                speed_cm_s: 0,
                fixed_wing: false,
            }
        ),
        not(E::Restoring)
    );
    assert_eq!(
        device_state(c.transport()),
        before,
        "refusals changed the device"
    );
    // A path in parts: nothing else until it is whole; a part that does not follow on, or
    // that continues another flight, is refused.
    let mut part = restored(3, 6, &other[..4]);
    part.len = other.len() as u16;
    part.request.goal = u32::from(*other.last().unwrap());
    assert_eq!(
        refusal(&mut c, Command::Restore(Restore::Flight(part))),
        None
    );
    let more = |uas, p: &[u16]| {
        Command::Restore(Restore::Path {
            uas,
            segments: p.iter().copied().collect(),
        })
    };
    assert_eq!(
        refusal(&mut c, Command::Restore(Restore::End)),
        not(E::Incomplete)
    );
    assert_eq!(
        refusal(&mut c, flight(4, 7, &path[8..])),
        not(E::Incomplete)
    );
    assert_eq!(refusal(&mut c, more(1, &other[4..])), not(E::Incomplete));
    assert_eq!(
        refusal(&mut c, more(6, &other[5..])),
        not(E::BadPath),
        "a gap"
    );
    assert_eq!(refusal(&mut c, more(6, &other[4..6])), None);
    assert_eq!(refusal(&mut c, more(6, &other[6..])), None);
    assert_eq!(
        refusal(&mut c, more(6, &other[6..])),
        not(E::Incomplete),
        "past its end"
    );
    assert_eq!(refusal(&mut c, Command::Restore(Restore::End)), None);
    assert_eq!(refusal(&mut c, Command::Tick { k: 6 }), None);
    assert_eq!(
        c.transport().supervisor().owner_of(path[5]),
        Some(1),
        "the restored flight holds its path"
    );
    let sup = c.transport().supervisor();
    assert_eq!(sup.path(sup.flight(6).unwrap()), &other[..]);
}

/// Every frame's decoding moves a whole `Command`: the restore steps are no larger than a
/// close of 64 segments (a flight's path goes in parts of `RESTORE_CHUNK`).
#[test]
fn no_restore_step_makes_a_command_larger_than_a_close() {
    use skyroad_shared::protocol::Area;
    let cmd = std::mem::size_of::<Command>();
    let close = std::mem::size_of::<Area>();
    assert!(cmd <= close + 8, "Command {cmd} B, Area {close} B");
}

/// 12 UAS over 80 steps of the paper's city.
fn small_scenario() -> (GraphView<'static>, ScenarioConfig, Vec<RequestSpec>) {
    let g = GraphView::from_bytes(paper_graph()).unwrap();
    let cfg = ScenarioConfig {
        uas: 12,
        steps: 80,
        ..ScenarioConfig::default()
    };
    let reqs = random_requests(&g, &cfg).unwrap();
    (g, cfg, reqs)
}

#[test]
fn the_journal_survives_a_torn_write_and_names_a_corrupt_record() {
    let (g, cfg, reqs) = small_scenario();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("j");
    let link = SimLink::new(g, cfg.ground_station(), None).unwrap();
    let mut c = Client::new(link).with_journal(Journal::open(&path, paper_graph()).unwrap());
    run(&mut c, &g, &cfg, &reqs).unwrap();
    let full = c.journal().unwrap().state().clone();
    let records = c.journal().unwrap().records();
    drop(c);
    let bytes = std::fs::read(&path).unwrap();
    // A crash in the middle of the last record's write: that record is dropped, the rest
    // read, and the file cut back so the next append follows the last whole record.
    std::fs::write(&path, &bytes[..bytes.len() - 3]).unwrap();
    let j = Journal::open(&path, paper_graph()).unwrap();
    assert_eq!(j.records(), records - 1);
    assert!(std::fs::metadata(&path).unwrap().len() < bytes.len() as u64 - 3);
    drop(j);
    std::fs::write(&path, &bytes).unwrap();
    assert_eq!(Journal::open(&path, paper_graph()).unwrap().state(), &full);
    // A flipped byte inside an earlier record: an error naming the record's offset.
    let mut bad = bytes.clone();
    bad[40] ^= 0xff;
    std::fs::write(&path, &bad).unwrap();
    let e = Journal::open(&path, paper_graph()).unwrap_err();
    assert!(matches!(e, JournalError::Corrupt { .. }), "{e}");
    assert!(e.to_string().contains("byte "), "{e}");
    std::fs::write(&path, b"not a journal at all").unwrap();
    let e = Journal::open(&path, paper_graph()).unwrap_err().to_string();
    assert!(e.contains("byte 0") && e.contains("SKYJOURN"), "{e}");
}

/// A journal of the small scenario, as bytes, with its records' offsets and final state.
fn small_journal() -> (Vec<u8>, Vec<usize>, host_tools::link::journal::DeviceState) {
    let (g, cfg, reqs) = small_scenario();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("j");
    let link = SimLink::new(g, cfg.ground_station(), None).unwrap();
    let mut c = Client::new(link).with_journal(Journal::open(&path, paper_graph()).unwrap());
    run(&mut c, &g, &cfg, &reqs).unwrap();
    let full = c.journal().unwrap().state().clone();
    drop(c);
    let bytes = std::fs::read(&path).unwrap();
    let offsets = host_tools::link::journal::parse(&bytes)
        .unwrap()
        .records
        .iter()
        .map(|(at, _)| *at)
        .collect();
    (bytes, offsets, full)
}

/// One flipped bit in any record's length (or its CRC) anywhere but in a torn tail is an
/// error naming that record's byte, and the file is left exactly as it was: nothing is cut,
/// so no record the device acted on is forgotten.
#[test]
fn a_flipped_bit_in_a_record_header_is_an_error_and_the_file_is_untouched() {
    let (bytes, offsets, _) = small_journal();
    assert!(offsets.len() > 20, "{} records", offsets.len());
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("j");
    // Every bit of the length and the body's CRC of a first, a middle and the last record.
    for &at in [
        offsets[0],
        offsets[offsets.len() / 2],
        *offsets.last().unwrap(),
    ]
    .iter()
    {
        for bit in 0..64 {
            let mut bad = bytes.clone();
            bad[at + bit / 8] ^= 1 << (bit % 8);
            std::fs::write(&path, &bad).unwrap();
            let e = Journal::open(&path, paper_graph()).unwrap_err();
            assert!(
                matches!(e, JournalError::Corrupt { offset, .. } if offset == at as u64),
                "bit {bit} of the record at {at}: {e}"
            );
            assert_eq!(std::fs::read(&path).unwrap(), bad, "the file is untouched");
        }
    }
}

/// What a crash during the last append leaves (the record cut at any byte, or the space
/// the file system gave left zeros) is cut off, with every record before it kept.
#[test]
fn only_a_torn_last_record_is_cut_off() {
    let (bytes, offsets, _) = small_journal();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("j");
    let last = *offsets.last().unwrap();
    for cut in last + 1..bytes.len() {
        std::fs::write(&path, &bytes[..cut]).unwrap();
        let j = Journal::open(&path, paper_graph()).unwrap();
        assert_eq!(j.records(), offsets.len() - 1, "cut at {cut}");
        drop(j);
        assert_eq!(
            std::fs::read(&path).unwrap(),
            &bytes[..last],
            "cut at {cut}"
        );
    }
    // Zeros where the last record's bytes should be, and zeros after the whole file.
    let mut zeroed = bytes.clone();
    zeroed[last..].fill(0);
    let mut grown = bytes.clone();
    grown.extend_from_slice(&[0; 4096]);
    for (what, b, keep) in [("zeroed", &zeroed, last), ("grown", &grown, bytes.len())] {
        std::fs::write(&path, b).unwrap();
        drop(Journal::open(&path, paper_graph()).unwrap());
        assert_eq!(std::fs::read(&path).unwrap(), &bytes[..keep], "{what}");
    }
    // A middle record cut short is not a torn tail.
    let mid = offsets[offsets.len() / 2];
    let mut holed = bytes[..mid + 5].to_vec();
    holed.extend_from_slice(&bytes[offsets[offsets.len() / 2 + 1]..]);
    std::fs::write(&path, &holed).unwrap();
    let e = Journal::open(&path, paper_graph()).unwrap_err();
    assert!(matches!(e, JournalError::Corrupt { .. }), "{e}");
    assert_eq!(std::fs::read(&path).unwrap(), holed);
}

/// A journal of the format before the length's check is read strictly (there a torn tail
/// and a damaged length look the same: both are errors) and, once read whole, rewritten in
/// the current format with the same state.
#[test]
fn a_format_2_journal_is_read_strictly_and_upgraded() {
    use host_tools::link::journal::{read, FORMAT, FORMAT_2, RECORD_HEADER};
    let (bytes, offsets, full) = small_journal();
    // The same records as format 2 wrote them: length, CRC, body.
    let mut old = bytes[..8].to_vec();
    old.extend_from_slice(&FORMAT_2.to_le_bytes());
    let mut ends = offsets[1..].to_vec();
    ends.push(bytes.len());
    for (&at, &end) in offsets.iter().zip(&ends) {
        old.extend_from_slice(&bytes[at..at + 8]);
        old.extend_from_slice(&bytes[at + RECORD_HEADER..end]);
    }
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("j");
    std::fs::write(&path, &old[..old.len() - 3]).unwrap();
    let e = Journal::open(&path, paper_graph()).unwrap_err().to_string();
    assert!(e.contains("truncate -s"), "{e}");
    assert_eq!(std::fs::read(&path).unwrap(), &old[..old.len() - 3]);
    std::fs::write(&path, &old).unwrap();
    let j = Journal::open(&path, paper_graph()).unwrap();
    assert_eq!(j.state(), &full);
    drop(j);
    let now = std::fs::read(&path).unwrap();
    assert_eq!(&now[8..10], &FORMAT.to_le_bytes());
    assert_eq!(
        now, bytes,
        "rewritten byte for byte as the current format writes it"
    );
    assert_eq!(read(&path, paper_graph()).unwrap(), full);
}

/// One process a journal: a second opener is refused naming the holder's process id, and
/// gets it once the first is gone. A device file is refused before anything reads it.
#[test]
fn a_journal_in_use_is_refused_naming_its_process_and_special_files_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("j");
    let first = Journal::open(&path, paper_graph()).unwrap();
    let e = Journal::open(&path, paper_graph()).unwrap_err();
    let pid = std::process::id();
    assert!(
        e.to_string()
            .contains(&format!("journal in use by pid {pid}")),
        "{e}"
    );
    drop(first);
    drop(Journal::open(&path, paper_graph()).unwrap());
    for dev in ["/dev/full", "/dev/zero", "/dev/null"] {
        let e = Journal::open(std::path::Path::new(dev), paper_graph()).unwrap_err();
        assert!(e.to_string().contains("regular file"), "{dev}: {e}");
    }
}

#[test]
fn a_host_restart_resumes_and_a_foreign_device_is_refused() {
    let (g, cfg, reqs) = small_scenario();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("j");
    let open = || Journal::open(&path, paper_graph()).unwrap();
    let mut link = SimLink::new(g, cfg.ground_station(), None).unwrap();
    {
        let mut c = Client::new(&mut link).with_journal(open());
        run(&mut c, &g, &cfg, &reqs).unwrap();
        assert!(!c.journal().unwrap().state().is_empty());
    }
    let held = device_state(&link);
    // The host restarts, the device did not: same boot, nothing restored, the journal goes
    // on from where it was.
    {
        let mut c = Client::new(&mut link).with_journal(open());
        let h = c.hello().unwrap();
        assert!(!h.fresh);
        assert_eq!(c.restores(), 0);
        c.call(Command::Tick { k: cfg.steps }).unwrap();
    }
    let held_after = device_state(&link);
    // Both restart: a fresh device gets the journal's state at hello.
    let mut fresh = SimLink::new(g, cfg.ground_station(), None).unwrap();
    {
        let mut c = Client::new(&mut fresh).with_journal(open());
        c.hello().unwrap();
        assert_eq!(c.restores(), 1);
    }
    assert_ne!(
        held, held_after,
        "the tick after the host restart was journaled"
    );
    assert_eq!(device_state(&fresh), held_after);
    // Another device (another boot) with state of its own: refused, not overwritten.
    let mut other = SimLink::new(g, cfg.ground_station(), None).unwrap();
    {
        let mut plain = Client::new(&mut other);
        plain.hello().unwrap();
        plain.call(Command::Tick { k: 1 }).unwrap();
    }
    let mut c = Client::new(&mut other).with_journal(open());
    let e = c.hello().unwrap_err();
    assert!(matches!(e, ClientError::ForeignState { .. }), "{e}");
}

/// `host-tools link --journal`: every `--link sim` invocation is a new device, fresh from its
/// boot; the journal gives each the state the ones before it accepted.
#[test]
fn link_commands_with_a_journal_find_the_flights_of_earlier_invocations() {
    let dir = tempfile::tempdir().unwrap();
    let graph = dir.path().join("g.bin");
    std::fs::write(&graph, paper_graph()).unwrap();
    let journal = dir.path().join("station.journal");
    let g = GraphView::from_bytes(paper_graph()).unwrap();
    let main: Vec<u32> = (0..g.segment_count())
        .filter(|&i| g.component(i) == Some(0))
        .collect();
    let link = |cmds: &[Command]| {
        host_tools::cmd::link::run("sim", Some(&graph), cmds, None, Some(&journal)).unwrap()
    };
    let submit = link(&[Command::Submit {
        uas: 4,
        start: Endpoint::Segment(main[1]),
        goal: Endpoint::Segment(main[90]),
        submitted: 0,
        speed_cm_s: 0,
        fixed_wing: false,
    }]);
    assert!(submit[1].contains("Allocated"), "{submit:?}");
    link(&[
        Command::Tick { k: 1 },
        Command::Progress {
            uas: 4,
            completed: 1,
        },
    ]);
    let shown = link(&[Command::GetFlight { uas: 4 }]);
    let v: serde_json::Value = serde_json::from_str(&shown[1]).unwrap();
    let f = &v["reply"]["Flight"];
    assert_eq!(f["completed"], 1, "{shown:?}");
    assert_eq!(f["start"], main[1]);
    // The same journal against another graph: refused, naming the file.
    let other = dir.path().join("other.bin");
    std::fs::write(&other, tiny_graph()).unwrap();
    let e = host_tools::cmd::link::run(
        "sim",
        Some(&other),
        &[Command::Status],
        None,
        Some(&journal),
    )
    .unwrap_err();
    let e = format!("{e:#}");
    assert!(e.contains("station.journal") && e.contains("graph"), "{e}");
    // Without --graph there is nothing to fold the journal on.
    let e = host_tools::cmd::link::run(
        "tcp:127.0.0.1:1",
        None,
        &[Command::Status],
        None,
        Some(&journal),
    )
    .unwrap_err();
    assert!(format!("{e:#}").contains("--graph"), "{e:#}");
}

/// Over a signed link too: after each restart the client opens a session, attests the new
/// boot, restores and goes on; the run decides as an uninterrupted one.
#[test]
fn a_signed_link_restores_after_restarts_as_well() {
    let (g, cfg, reqs) = small_scenario();
    let key = skyroad_shared::sign::Key::new([9; 32]);
    let plain = {
        let mut c = Client::new(SimLink::new(g, cfg.ground_station(), None).unwrap());
        run(&mut c, &g, &cfg, &reqs).unwrap()
    };
    let dir = tempfile::tempdir().unwrap();
    let plan = Restarts {
        before: [20, 120, 250].into(),
        after: [60, 180, 330].into(),
        done: 0,
    };
    let link = SimLink::new(g, cfg.ground_station(), None)
        .unwrap()
        .with_key(key.clone())
        .with_restarts(plan);
    let mut c = Client::new(link)
        .with_key(key, 1)
        .with_journal(Journal::open(&dir.path().join("j"), paper_graph()).unwrap());
    let log = run(&mut c, &g, &cfg, &reqs).unwrap();
    let restarts = c.transport().restarts();
    assert!(restarts >= 4, "{restarts} restarts");
    assert!(c.restores() >= 3, "{} restores", c.restores());
    assert_eq!(
        serde_json::to_value(&log).unwrap(),
        serde_json::to_value(&plain).unwrap()
    );
}

/// Reserving in time, what the device holds beyond [`device_state`]: per flight (by slot)
/// its windows by path position (`None`: left the pool) and whether it was told it is in
/// conflict.
fn windows_state(link: &SimLink<'_>) -> String {
    let sup = link.supervisor();
    let flights: Vec<String> = sup
        .flights()
        .map(|f| {
            let uas = f.request.uas;
            let w: Vec<_> = (0..usize::from(f.path_len()))
                .map(|i| sup.window_of(uas, i).map(|(_, a, b)| (a, b)))
                .collect();
            format!("uas {uas} conflict {} windows {w:?}", f.conflict())
        })
        .collect();
    format!("{}\n{}", device_state(link), flights.join("\n"))
}

#[test]
fn reserving_in_time_restarts_decide_as_an_uninterrupted_run() {
    let g = GraphView::from_bytes(paper_graph()).unwrap();
    // Physical motion, a fifth of the UAS slow (re-timed, some in conflict), releases every
    // 5 steps: windows allocated, re-timed, expired and handed back between restarts.
    let cfg = ScenarioConfig {
        uas: 30,
        steps: 240,
        motion: MotionMode::Physical,
        seed: 5,
        ..ScenarioConfig::default()
    };
    let reqs = random_requests(&g, &cfg).unwrap();
    let gs = skyroad_firmware::Config {
        n_t: 5,
        ..host_tools::policy_comparison::time_windows_config(2)
    };
    let fly = |c: &mut Client<SimLink<'_>>| {
        host_tools::policy_comparison::fly_in_time(c, &g, &reqs, cfg.steps, 0.2, 3, true).unwrap()
    };
    let (plain, sends, plain_state) = {
        let mut c = Client::new(SimLink::new(g, gs, None).unwrap());
        let run = fly(&mut c);
        let st = windows_state(c.transport());
        (
            run.log(g.header().crc, cfg.steps),
            c.stats().frames_sent,
            st,
        )
    };
    let plain_json = serde_json::to_value(&plain).unwrap();
    assert!(plain.flights.len() > 10, "a scenario worth restarting");
    // The journal's windows are the device's after every kind of step (a release step, a
    // step between, one with landed flights): runs cut at those steps, without restarts.
    for steps in [40, 63, 91, 137] {
        let dir = tempfile::tempdir().unwrap();
        let journal = Journal::open(&dir.path().join("j"), paper_graph()).unwrap();
        let mut c = Client::new(SimLink::new(g, gs, None).unwrap()).with_journal(journal);
        host_tools::policy_comparison::fly_in_time(&mut c, &g, &reqs, steps, 0.2, 3, true).unwrap();
        let st = c.journal().unwrap().state().clone();
        assert!(!st.flights.is_empty(), "{steps} steps: flights in the air");
        assert_eq!(
            st.windows.keys().collect::<Vec<_>>(),
            st.flights.keys().collect::<Vec<_>>(),
            "{steps} steps"
        );
        for (uas, journaled) in &st.windows {
            let Reply::Schedule(s) = c.call(Command::Schedule { uas: *uas }).unwrap().reply else {
                panic!("{steps} steps: no schedule of UAS {uas}");
            };
            assert_eq!(&s.windows[..], &journaled[..], "{steps} steps: UAS {uas}");
        }
    }
    for seed in 0..3u64 {
        let plan = restart_plan(seed ^ 0x5eed, sends);
        let dir = tempfile::tempdir().unwrap();
        let journal = Journal::open(&dir.path().join("station.journal"), paper_graph()).unwrap();
        let link = SimLink::new(g, gs, None).unwrap().with_restarts(plan);
        let mut c = Client::new(link).with_journal(journal);
        let run = fly(&mut c);
        let restarts = c.transport().restarts();
        let windows: usize = c
            .journal()
            .unwrap()
            .state()
            .windows
            .values()
            .map(Vec::len)
            .sum();
        eprintln!(
            "in time, seed {seed}: {restarts} restarts, {} restores, {} served, {} re-timings, {} journal records, {windows} windows journaled at the end",
            c.restores(),
            run.flights.len(),
            run.retimed,
            c.journal().unwrap().records()
        );
        assert!(restarts >= 20, "seed {seed}: only {restarts} restarts");
        assert!(c.restores() >= 1, "seed {seed}: never restored");
        assert_eq!(
            serde_json::to_value(run.log(g.header().crc, cfg.steps)).unwrap(),
            plain_json,
            "seed {seed}: a run with {restarts} restarts decided otherwise"
        );
        assert_eq!(windows_state(c.transport()), plain_state, "seed {seed}");
        journal_reads_back(&c);
    }
}

#[test]
fn windows_restored_in_time_are_checked_and_a_refusal_changes_nothing() {
    let g = GraphView::from_bytes(paper_graph()).unwrap();
    let gs = host_tools::policy_comparison::time_windows_config(2);
    let main: Vec<u32> = (0..g.segment_count())
        .filter(|&i| g.component(i) == Some(0))
        .collect();
    // A real plan and its windows, from the device itself.
    let mut c = Client::new(SimLink::new(g, gs, None).unwrap());
    c.hello().unwrap();
    let path = match c
        .call(Command::Submit {
            uas: 1,
            start: Endpoint::Segment(main[0]),
            goal: Endpoint::Segment(main[60]),
            submitted: 0,
            speed_cm_s: 0,
            fixed_wing: false,
        })
        .unwrap()
        .reply
    {
        Reply::Allocated { path, .. } => path.to_vec(),
        r => panic!("{r:?}"),
    };
    let Reply::Schedule(s) = c.call(Command::Schedule { uas: 1 }).unwrap().reply else {
        panic!("no schedule");
    };
    let windows = s.windows.to_vec();
    assert_eq!(windows.len(), path.len());
    assert!(windows.iter().all(|w| w.ticks > 0), "{windows:?}");

    use RestoreError as E;
    let not = |e| Some(Refusal::Restore(e));
    let win = |uas, w: &[WireWindow]| {
        Command::Restore(Restore::Windows {
            uas,
            windows: w.iter().copied().collect(),
        })
    };
    let mut c = Client::new(SimLink::new(g, gs, None).unwrap());
    c.hello().unwrap();
    assert_eq!(
        refusal(&mut c, Command::Restore(Restore::Begin { k: 0 })),
        None
    );
    let flight = |slot, uas, p: &[u16]| Command::Restore(Restore::Flight(restored(slot, uas, p)));
    assert_eq!(refusal(&mut c, flight(0, 1, &path)), None);
    let before = windows_state(c.transport());
    // Until its windows are whole nothing else is restored, and only its own are taken.
    let waiting = Command::Restore(Restore::Waiting(RestoredRequest {
        uas: 9,
        start: main[5],
        goal: main[9],
        submitted: 0,
        speed_cm_s: 0,
        fixed_wing: false,
    }));
    assert_eq!(refusal(&mut c, waiting.clone()), not(E::Incomplete));
    assert_eq!(refusal(&mut c, flight(1, 2, &path)), not(E::Incomplete));
    assert_eq!(
        refusal(&mut c, Command::Restore(Restore::End)),
        not(E::Incomplete)
    );
    assert_eq!(refusal(&mut c, win(2, &windows)), not(E::Incomplete));
    // An empty window with a gap; more windows than positions.
    let mut bad = windows.clone();
    bad[1] = WireWindow { after: 5, ticks: 0 };
    assert_eq!(refusal(&mut c, win(1, &bad)), not(E::BadField));
    let mut long = windows.clone();
    long.push(windows[0]);
    assert_eq!(refusal(&mut c, win(1, &long)), not(E::Incomplete));
    assert_eq!(
        windows_state(c.transport()),
        before,
        "refusals changed nothing"
    );
    // In two steps, as a long path's would come.
    let (a, b) = windows.split_at(3);
    assert_eq!(refusal(&mut c, win(1, a)), None);
    assert_eq!(refusal(&mut c, win(1, b)), None);
    assert_eq!(
        refusal(&mut c, win(1, b)),
        not(E::Incomplete),
        "whole already"
    );
    // A second flight on the same path at the same times: the first held segment named.
    assert_eq!(refusal(&mut c, flight(1, 2, &path)), None);
    let before = windows_state(c.transport());
    assert_eq!(
        refusal(&mut c, win(2, &windows)),
        not(E::Held {
            segment: u32::from(path[0]),
            by: 1
        })
    );
    assert_eq!(
        windows_state(c.transport()),
        before,
        "a refusal changed nothing"
    );
    // Later by far, it fits; then the waiting request and the end.
    let mut later = windows.clone();
    later[0].after += 3000;
    assert_eq!(refusal(&mut c, win(2, &later)), None);
    assert_eq!(refusal(&mut c, waiting), None);
    assert_eq!(refusal(&mut c, Command::Restore(Restore::End)), None);
    let sup = c.transport().supervisor();
    assert_eq!(sup.window_of(1, 0).map(|(s, ..)| s), Some(path[0]));
    let (_, a1, _) = sup.window_of(1, 0).unwrap();
    let (_, a2, _) = sup.window_of(2, 0).unwrap();
    assert_eq!(a2.since(a1), 3000);
}
