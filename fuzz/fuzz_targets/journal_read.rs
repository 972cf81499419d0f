//! The host journal's reader on arbitrary files: `parse` gives records or the offset of what
//! is wrong, never a panic; the records it gives, written again as the journal writes them,
//! read back the same; and folding them on a graph, and the restore built from the fold,
//! never panic either.
#![no_main]
use std::sync::OnceLock;

use host_tools::city::City;
use host_tools::generate::build;
use host_tools::generate::laplace::SolveOptions;
use host_tools::link::journal::{fold, framed, parse, FORMAT, MAGIC};
use libfuzzer_sys::fuzz_target;
use skyroad_shared::graph::encode::encode as encode_graph;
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

fuzz_target!(|data: &[u8]| {
    let Ok(contents) = parse(data) else {
        return;
    };
    assert!(contents.end <= data.len());
    // Written again in the current format, the records read back the same and whole.
    let mut again = MAGIC.to_vec();
    again.extend_from_slice(&FORMAT.to_le_bytes());
    for (_, r) in &contents.records {
        again.extend_from_slice(&framed(&postcard::to_stdvec(r).expect("a record encodes")));
    }
    let back = parse(&again).expect("what the journal writes reads back");
    assert_eq!(back.end, again.len());
    assert_eq!(
        back.records.iter().map(|(_, r)| r).collect::<Vec<_>>(),
        contents.records.iter().map(|(_, r)| r).collect::<Vec<_>>()
    );
    let g = GraphView::from_bytes(graph()).expect("seed graph is valid");
    if let Ok(state) = fold(&g, contents.records.iter().map(|(_, r)| r)) {
        let _ = state.restore_commands();
    }
});
