//! `docs/protocol.md` cannot drift: every example frame in it is re-encoded here and compared
//! byte for byte, and every variant index it lists is checked against the encoder.

mod common;

use std::path::Path;

use skyroad_shared::frame::{encode, to_payload, MAX_FRAME, MAX_PAYLOAD};
use skyroad_shared::protocol::{
    Area, Command, DeviceFrame, DeviceMsg, Endpoint, HostFrame, LinkError, Refusal, Reply, Restore,
    RestoreError, RestoredFlight, RestoredRequest, WireConformance, WireEvent, WireWindow,
};

fn hex(b: &[u8]) -> String {
    b.iter()
        .map(|x| format!("{x:02x}"))
        .collect::<Vec<_>>()
        .join(" ")
}

/// The bytes `Journal::append` writes for `r`, after a session on a small graph.
fn journal_tail(r: &host_tools::link::journal::Record) -> Vec<u8> {
    use host_tools::link::journal::{Journal, Record};
    let graph = common::tiny_graph();
    let crc = skyroad_shared::GraphView::from_bytes(graph)
        .unwrap()
        .header()
        .crc;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("j");
    let mut j = Journal::open(&path, graph).unwrap();
    j.append(&Record::Session {
        boot: BOOT,
        graph_crc: crc,
        time_windows: false,
    })
    .unwrap();
    let before = std::fs::metadata(&path).unwrap().len() as usize;
    j.append(r).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    assert_eq!(&bytes[..10], b"SKYJOURN\x03\x00", "the header");
    bytes[before..].to_vec()
}

/// The boot identifier of the example replies.
const BOOT: u32 = 0x5eed_b007;

fn examples() -> Vec<(&'static str, Vec<u8>, Vec<u8>)> {
    fn both<T: serde::Serialize>(m: &T) -> (Vec<u8>, Vec<u8>) {
        let mut p = [0u8; MAX_PAYLOAD];
        let n = to_payload(m, &mut p).unwrap();
        let mut f = [0u8; MAX_FRAME];
        let k = encode(m, &mut f).unwrap();
        (p[..n].to_vec(), f[..k].to_vec())
    }
    let host = |seq, req_id, cmd| both(&HostFrame { seq, req_id, cmd });
    let dev = |seq, msg| both(&DeviceFrame { seq, msg });
    let mut v = Vec::new();
    let mut add = |name, (p, f): (Vec<u8>, Vec<u8>)| v.push((name, p, f));
    add("hello", host(0, 1, Command::Hello));
    // Signed (docs/protocol.md, "Signing"): key 00 01 .. 1f, host link 1, timestamp
    // 0x0102030405.
    {
        let key = skyroad_shared::sign::Key::new(core::array::from_fn(|i| i as u8));
        let msg = HostFrame {
            seq: 0,
            req_id: 1,
            cmd: Command::Hello,
        };
        let (payload, _) = both(&msg);
        let mut f = [0u8; MAX_FRAME];
        let k = skyroad_shared::frame::encode_signed(&msg, Some((&key, 1, 0x01_0203_0405)), &mut f)
            .unwrap();
        add("hello-signed", (payload, f[..k].to_vec()));
    }
    add(
        "submit",
        host(
            1,
            2,
            Command::Submit {
                uas: 7,
                start: Endpoint::Segment(12),
                goal: Endpoint::Segment(300),
                submitted: 8,
                speed_cm_s: 0,
                fixed_wing: false,
            },
        ),
    );
    add(
        "submit-point",
        host(
            2,
            3,
            Command::Submit {
                uas: 8,
                start: Endpoint::Point([10.0, 20.0, 12.5]),
                goal: Endpoint::Segment(5),
                submitted: 9,
                speed_cm_s: 0,
                fixed_wing: false,
            },
        ),
    );
    add("tick", host(3, 4, Command::Tick { k: 50 }));
    add(
        "close",
        host(
            4,
            5,
            Command::Close(Area::Segments(heapless::Vec::from_slice(&[3, 4]).unwrap())),
        ),
    );
    add(
        "allocated",
        dev(
            1,
            DeviceMsg::Reply {
                req_id: 2,
                reply: Reply::Allocated {
                    path: heapless::Vec::from_slice(&[12, 13, 140, 300]).unwrap(),
                    t_max: 4,
                    t_check: 12,
                    windows: heapless::Vec::new(),
                },
                events: heapless::Vec::new(),
                pending: 0,
                boot: BOOT,
            },
        ),
    );
    // Reserving in time (ticks of 100 ms, allocated at step 8 = tick 80): the flight takes
    // off at tick 80 and holds 12 over [80, 92), 13 over [80, 104), 140 over [92, 116)
    // and the goal 300 over [104, 117).
    add(
        "allocated-windows",
        dev(
            2,
            DeviceMsg::Reply {
                req_id: 2,
                reply: Reply::Allocated {
                    path: heapless::Vec::from_slice(&[12, 13, 140, 300]).unwrap(),
                    t_max: 4,
                    t_check: 12,
                    windows: heapless::Vec::from_slice(&[
                        WireWindow {
                            after: 0,
                            ticks: 12,
                        },
                        WireWindow {
                            after: 0,
                            ticks: 24,
                        },
                        WireWindow {
                            after: 12,
                            ticks: 24,
                        },
                        WireWindow {
                            after: 12,
                            ticks: 13,
                        },
                    ])
                    .unwrap(),
                },
                events: heapless::Vec::new(),
                pending: 0,
                boot: BOOT,
            },
        ),
    );
    add(
        "stepped",
        dev(
            3,
            DeviceMsg::Reply {
                req_id: 4,
                reply: Reply::Stepped {
                    released: true,
                    segments_released: 2,
                    served: 0,
                },
                events: heapless::Vec::from_slice(&[WireEvent::Released {
                    uas: 7,
                    from: 0,
                    count: 2,
                }])
                .unwrap(),
                pending: 0,
                boot: BOOT,
            },
        ),
    );
    // Restoring after a restart ("Boots and restoring"): back to step 57, one flight of UAS 7
    // in slot 2 on 12 -> 13 -> 140 -> 300 (allocated at 50, one segment done, none released),
    // one request of UAS 9 waiting since 55.
    add(
        "restore-begin",
        host(10, 11, Command::Restore(Restore::Begin { k: 57 })),
    );
    let request = RestoredRequest {
        uas: 7,
        start: 12,
        goal: 300,
        submitted: 50,
        speed_cm_s: 0,
        fixed_wing: false,
    };
    add(
        "restore-flight",
        host(
            11,
            12,
            Command::Restore(Restore::Flight(RestoredFlight {
                slot: 2,
                request,
                t_alloc: 50,
                t_max: 4,
                t_check: 54,
                completed: 1,
                released: 0,
                len: 4,
                path: heapless::Vec::from_slice(&[12, 13]).unwrap(),
                reported_m: 0.0,
                done: false,
                overdue: true,
                conformance: WireConformance::Conforming,
                conflict: false,
            })),
        ),
    );
    add(
        "restore-path",
        host(
            12,
            13,
            Command::Restore(Restore::Path {
                uas: 7,
                segments: heapless::Vec::from_slice(&[140, 300]).unwrap(),
            }),
        ),
    );
    // Reserving in time, the same flight's windows: 12 from tick 500 (its allocation step's)
    // was passed and left the pool, 13 from 512 to 530, 140 from 522 to 540, 300 from 532.
    let w = |after, ticks| WireWindow { after, ticks };
    add(
        "restore-windows",
        host(
            12,
            13,
            Command::Restore(Restore::Windows {
                uas: 7,
                windows: heapless::Vec::from_slice(&[w(0, 0), w(12, 18), w(10, 18), w(10, 40)])
                    .unwrap(),
            }),
        ),
    );
    add(
        "restore-waiting",
        host(
            13,
            14,
            Command::Restore(Restore::Waiting(RestoredRequest {
                uas: 9,
                start: 5,
                goal: 80,
                submitted: 55,
                ..request
            })),
        ),
    );
    add("restore-end", host(14, 15, Command::Restore(Restore::End)));
    add(
        "restore-held",
        dev(
            5,
            DeviceMsg::Reply {
                req_id: 12,
                reply: Reply::Refused(Refusal::Restore(RestoreError::Held {
                    segment: 140,
                    by: 3,
                })),
                events: heapless::Vec::new(),
                pending: 0,
                boot: BOOT,
            },
        ),
    );
    // The journal's last record after a close was accepted, as the host wrote it to disk
    // ("The journal"): `frame` is length, CRC, check and the record, `payload` the record
    // alone.
    {
        let rec = journal_tail(&host_tools::link::journal::Record::Accepted {
            cmd: Command::Close(Area::Segments(heapless::Vec::from_slice(&[3, 4]).unwrap())),
            reply: Reply::Area { changed: 2 },
            events: Vec::new(),
            flights: Vec::new(),
            schedules: Vec::new(),
        });
        add("journal-close", (rec[12..].to_vec(), rec));
    }
    add(
        "error",
        dev(
            4,
            DeviceMsg::Error {
                req_id: None,
                error: LinkError::BadCrc,
            },
        ),
    );
    v
}

#[test]
fn the_example_frames_in_the_protocol_doc_are_what_the_code_sends() {
    let doc =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/protocol.md"))
            .unwrap();
    let lines: Vec<&str> = doc.lines().collect();
    // To regenerate after a protocol change: PRINT_EXAMPLES=1 cargo test --test protocol_doc
    if std::env::var_os("PRINT_EXAMPLES").is_some() {
        for (name, payload, frame) in examples() {
            println!(
                "example {name}\npayload  {}\nframe    {}\n",
                hex(&payload),
                hex(&frame)
            );
        }
    }
    for (name, payload, frame) in examples() {
        let at = lines
            .iter()
            .position(|l| l.trim() == format!("example {name}"))
            .unwrap_or_else(|| {
                panic!(
                    "docs/protocol.md lacks `example {name}`; it should read:\nexample {name}\npayload  {}\nframe    {}",
                    hex(&payload),
                    hex(&frame)
                )
            });
        let field = |key: &str| {
            lines[at + 1..]
                .iter()
                .take(3)
                .find_map(|l| l.trim().strip_prefix(key))
                .map(|s| s.trim().to_string())
                .unwrap_or_else(|| panic!("example {name}: no `{key}` line"))
        };
        assert_eq!(field("payload"), hex(&payload), "example {name}: payload");
        assert_eq!(field("frame"), hex(&frame), "example {name}: frame");
    }
}

/// The text of the section of `doc` that starts at the line `heading`, up to the next
/// heading of the same or a higher level.
fn section<'a>(doc: &'a str, heading: &str) -> &'a str {
    let start = doc
        .find(&format!("\n{heading}\n"))
        .unwrap_or_else(|| panic!("docs/protocol.md: no section {heading}"));
    let level = heading.split(' ').next().unwrap();
    let rest = &doc[start + heading.len() + 2..];
    let end = rest
        .match_indices("\n#")
        .find(|(k, _)| {
            let h = rest[k + 1..].split(' ').next().unwrap();
            h.len() <= level.len()
        })
        .map_or(rest.len(), |(k, _)| k);
    &rest[..end]
}

/// Every variant of `T` the decoder accepts, in wire order: variant `i` with all its fields
/// zero (postcard encodes every field type here with zeros as a valid value).
fn every_variant<T: serde::de::DeserializeOwned>() -> Vec<(u8, T)> {
    let mut out = Vec::new();
    for i in 0u8..=127 {
        let mut bytes = vec![i];
        let v = (0..64).find_map(|_| {
            let v = skyroad_shared::frame::from_payload::<T>(&bytes);
            bytes.push(0);
            v
        });
        match v {
            Some(v) => out.push((i, v)),
            None => break,
        }
    }
    out
}

fn variant_name<T: core::fmt::Debug>(v: &T) -> String {
    format!("{v:?}")
        .split(|c: char| !c.is_alphanumeric())
        .next()
        .unwrap()
        .to_string()
}

/// The protocol table: every command the decoder accepts has its row in the doc, with the
/// replies `Command::replies` gives, and every reply its row; a new variant cannot be added
/// without them.
#[test]
fn the_protocol_table_is_the_doc_table() {
    let doc =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/protocol.md"))
            .unwrap();
    let commands = every_variant::<Command>();
    assert!(commands.len() >= 14, "{} commands decode", commands.len());
    let table = section(&doc, "## Commands (`Command`)");
    for (i, cmd) in &commands {
        let name = variant_name(cmd);
        let row_start = format!("| {i} | `{name}` |");
        let row = table
            .lines()
            .find(|l| l.starts_with(&row_start))
            .unwrap_or_else(|| panic!("docs/protocol.md: no command row starting `{row_start}`"));
        // The reply column: the names in backticks before any parenthesis.
        let column = row.split('|').nth(4).unwrap();
        let column = column.split('(').next().unwrap();
        let documented: Vec<&str> = column.split('`').skip(1).step_by(2).collect();
        let table: Vec<String> = cmd.replies().iter().map(|r| format!("{r:?}")).collect();
        assert_eq!(
            documented, table,
            "docs/protocol.md: the replies of `{name}`"
        );
        // Each reply kind the table gives is a reply variant.
        assert!(!cmd.name().is_empty());
    }
    let replies = every_variant::<Reply>();
    let table = section(&doc, "### `Reply`");
    for (i, r) in &replies {
        assert_eq!(format!("{:?}", r.kind()), variant_name(r));
        let row_start = format!("| {i} | `{}` |", variant_name(r));
        assert!(
            table.lines().any(|l| l.starts_with(&row_start)),
            "docs/protocol.md: no reply row starting `{row_start}`"
        );
    }
    // The commands' table names no reply that does not exist.
    for (_, cmd) in &commands {
        for k in cmd.replies() {
            assert!(replies.iter().any(|(_, r)| r.kind() == *k), "{k:?}");
        }
    }
    // Envelopes and events too.
    let table = section(&doc, "### `WireEvent`");
    for (i, e) in every_variant::<WireEvent>() {
        let row_start = format!("| {i} | `{}` |", variant_name(&e));
        assert!(
            table.lines().any(|l| l.starts_with(&row_start)),
            "docs/protocol.md: no event row starting `{row_start}`"
        );
    }
}

#[test]
fn sizes_and_crc_are_as_documented() {
    let doc =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/protocol.md"))
            .unwrap();
    assert!(doc.contains(&format!("`MAX_PAYLOAD` = {MAX_PAYLOAD} bytes")));
    assert!(doc.contains(&format!("`MAX_FRAME` = {MAX_FRAME} bytes")));
    assert_eq!(
        skyroad_shared::graph::CRC32.checksum(b"123456789"),
        0xCBF4_3926
    );
}

/// The refusals and link errors the doc lists, by index, as the encoder writes them: a new
/// variant cannot be added without its line in the document.
#[test]
fn refusal_and_link_error_indices_match_the_doc() {
    use skyroad_shared::protocol::Refusal;
    let doc =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/protocol.md"))
            .unwrap();
    fn index<T: serde::Serialize>(v: &T) -> u8 {
        let mut p = [0u8; 16];
        to_payload(v, &mut p).unwrap();
        p[0]
    }
    fn name<T: core::fmt::Debug>(v: &T) -> String {
        format!("{v:?}")
            .split(|c: char| !c.is_alphanumeric())
            .next()
            .unwrap()
            .to_string()
    }
    let refusals = [
        Refusal::UnknownFlight,
        Refusal::NotFlying,
        Refusal::Backwards { completed: 0 },
        Refusal::BeyondPath { len: 0 },
        Refusal::NotASegment(0),
        Refusal::NotOnPath(0),
        Refusal::TimeWentBackwards { now: 0 },
        Refusal::Internal,
        Refusal::BadBox,
        Refusal::ClosureLimit(0),
        Refusal::SkipsReleaseStep { next: 0 },
        Refusal::BadDistance,
    ];
    let errors = [
        LinkError::BadCobs,
        LinkError::BadCrc,
        LinkError::Truncated,
        LinkError::VersionMismatch { device: 0 },
        LinkError::BadMessage,
        LinkError::Oversized,
        LinkError::NoSession,
        LinkError::StaleRequest,
        LinkError::Capacity,
        LinkError::RequestIdReused,
        LinkError::Unsigned,
        LinkError::BadSignature,
        LinkError::Replay,
        LinkError::NoKey,
        LinkError::TooManyLinks,
        LinkError::Unattested,
        LinkError::NoBootId,
    ];
    let restore = [
        RestoreError::NotFresh,
        RestoreError::NotRestoring,
        RestoreError::Restoring,
        RestoreError::SlotTaken { slot: 0 },
        RestoreError::Duplicate,
        RestoreError::BadPath,
        RestoreError::BadField,
        RestoreError::Held { segment: 0, by: 0 },
        RestoreError::QueueFull,
        RestoreError::PoolFull { needed: 0, free: 0 },
        RestoreError::Incomplete,
        RestoreError::PathsFull,
    ];
    let mut entries: Vec<(u8, String)> = refusals.iter().map(|r| (index(r), name(r))).collect();
    entries.extend(errors.iter().map(|e| (index(e), name(e))));
    entries.extend(restore.iter().map(|e| (index(e), name(e))));
    // The last of each table is the last the document lists: a new one needs its line.
    assert_eq!(index(errors.last().unwrap()), 16);
    assert_eq!(index(restore.last().unwrap()), 11);
    for (i, n) in entries {
        let want = format!("{i} `{n}");
        assert!(
            doc.contains(&want),
            "docs/protocol.md does not list `{want}`"
        );
    }
}

/// The title and the version history name this build's protocol version.
#[test]
fn the_version_history_ends_at_this_version() {
    let doc =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/protocol.md"))
            .unwrap();
    let v = skyroad_shared::PROTOCOL_VERSION;
    assert!(doc.starts_with(&format!("# Serial-link protocol, version {v}\n")));
    let history = section(&doc, "## Versions");
    assert!(
        history
            .trim_start()
            .starts_with(&format!("- **{v}** (this page)")),
        "docs/protocol.md: the version history does not start at {v}"
    );
    assert!(history.contains(&format!("`VersionMismatch {{ device: {v} }}`")));
}

/// Where the document says a client finds the graph CRC to compare with `HelloInfo`: the
/// little-endian u32 at byte offset 16 of graph.bin.
#[test]
fn the_graph_crc_is_where_the_document_says() {
    let doc =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/protocol.md"))
            .unwrap();
    assert!(
        doc.contains("the CRC is the `u32` at byte\n   offset 16 of `graph.bin`, little-endian")
    );
    let bytes = common::tiny_graph();
    let g = skyroad_shared::GraphView::from_bytes(bytes).unwrap();
    assert_eq!(
        u32::from_le_bytes(bytes[16..20].try_into().unwrap()),
        g.header().crc
    );
}
