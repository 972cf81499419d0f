//! Graphs the system tests share: the paper's example city and the fuzz seeds' tiny one,
//! built once per test binary.
#![allow(dead_code)]

use std::path::Path;
use std::sync::OnceLock;

use host_tools::city::City;
use host_tools::generate::build;
use host_tools::generate::laplace::SolveOptions;
use skyroad_shared::graph::encode::encode as encode_graph;

fn built(city: &str, hash: [u8; 32]) -> Vec<u8> {
    let city = City::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join(city)).unwrap();
    let built = build(&city, hash, &SolveOptions::default()).unwrap();
    encode_graph(&built.data).unwrap()
}

/// `examples/paper-91.json`'s graph (city hash `[7; 32]`).
pub fn paper_graph() -> &'static [u8] {
    static G: OnceLock<Vec<u8>> = OnceLock::new();
    G.get_or_init(|| built("../examples/paper-91.json", [7; 32]))
}

/// `examples/paper-91.json` cut as the paper's own run moves through it, one cell a segment
/// (city hash `[7; 32]`): more segments than the reference firmware holds.
pub fn paper_cell_graph() -> &'static [u8] {
    static G: OnceLock<Vec<u8>> = OnceLock::new();
    G.get_or_init(|| {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/paper-91.json");
        let mut city = City::load(&path).unwrap();
        city.skyroads.segment_length_m = city.grid.cell_m;
        let built = build(&city, [7; 32], &SolveOptions::default()).unwrap();
        encode_graph(&built.data).unwrap()
    })
}

/// `fuzz/seeds/tiny-city.json`'s graph (city hash `[1; 32]`).
pub fn tiny_graph() -> &'static [u8] {
    static G: OnceLock<Vec<u8>> = OnceLock::new();
    G.get_or_init(|| built("../fuzz/seeds/tiny-city.json", [1; 32]))
}
