//! Host side of the skyroad C-UTM system (std): the pipeline from a city to a flash-ready
//! segment graph, following the paper's "Skyroad Generation" section.
//!
//! `city` -> `keepout` -> `stream` (boundary conditions) + `laplace` (solver) -> `skyroads`
//! (bands) -> `segments` -> `segment_graph` (edges, reachability, `graph.bin`).
//! The `cmd` module holds one function per CLI command, callable from tests.
pub mod city;
pub mod cmd;
pub mod gen_city;
pub mod grid;
pub mod import;
pub mod keepout;
pub mod laplace;
pub mod link;
pub mod output;
pub mod quality;
pub mod render;
pub mod segment_graph;
pub mod segments;
pub mod simulate;
pub mod skyroads;
pub mod stream;
