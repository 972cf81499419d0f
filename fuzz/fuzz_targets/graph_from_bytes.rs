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
