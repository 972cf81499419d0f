//! `GraphView::from_bytes` on arbitrary bytes: never panics; whatever it accepts, every
//! accessor answers without panicking. Each input is tried as it is and with its CRC field
//! fixed up, so the fuzzer gets past the checksum into the section checks.
#![no_main]
use libfuzzer_sys::fuzz_target;
use skyroad_shared::graph::CRC32;
use skyroad_shared::GraphView;

fn exercise(data: &[u8]) {
    if let Ok(g) = GraphView::from_bytes(data) {
        for s in 0..g.segment_count().saturating_add(2) {
            let _ = g.segment(s);
            let _ = g.successors(s).count();
        }
        let h = *g.header();
        for f in 0..h.floors.saturating_add(1) {
            let _ = g.floor(f);
            let _ = g.cell_segment(f, h.nx / 2, h.ny / 2);
            // What the reader accepted is consistent: a row's runs tile 0..nx, the lookup
            // agrees with them, and every segment named is one of the floor's.
            let range = g.floor_segments(f);
            for iy in [0, h.ny / 2, h.ny.saturating_sub(1)] {
                let mut at = 0;
                for (a, b, seg) in g.row_runs(f, iy) {
                    assert!(a == at && b > a, "runs do not tile the row");
                    assert_eq!(g.cell_segment(f, a, iy), seg);
                    assert_eq!(g.cell_segment(f, b - 1, iy), seg);
                    if let (Some(s), Some(r)) = (seg, &range) {
                        assert!(r.contains(&s), "segment of another floor");
                        assert_eq!(g.segment(s).map(|s| s.floor), Some(f));
                    }
                    at = b;
                }
                if f < h.floors && iy < h.ny {
                    assert_eq!(at, h.nx, "runs stop short of the row's end");
                }
            }
        }
        let _ = g.locate(1.0, 1.0, 10.0);
    }
}

fuzz_target!(|data: &[u8]| {
    exercise(data);
    if data.len() >= 20 {
        let mut fixed = data.to_vec();
        let crc = CRC32.checksum(&fixed[20..]);
        fixed[16..20].copy_from_slice(&crc.to_le_bytes());
        exercise(&fixed);
    }
});
