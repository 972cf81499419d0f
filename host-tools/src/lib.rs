//! Host side of the skyroad C-UTM system (std): the pipeline from a city to a flash-ready
//! segment graph, following the paper's "Skyroad Generation" section, and the tools around it.
//!
//! ```text
//! city/       the city: city.json (mod.rs), GeoJSON footprints (geojson), synthetic (synthetic)
//!   |
//! generate/   the pipeline, one file per stage, driven by generate::build
//!   keepout     footprints and no-fly volumes -> keep-out cells and zones per floor
//!   stream      the paper's boundary conditions -> psi (laplace: the solver)
//!   skyroads    psi -> levels -> bands -> skyroads (minimum width, one-way, opposite neighbours)
//!   segments    skyroads -> segments and the edges along them
//!   edges       passing zones between floors, reachability (strongly connected components)
//!   graph       records, CSR edges and the cell map: graph.bin's GraphData
//!   |
//! quality     the layout and route figures of a floor and a graph
//! cmd/        one module per CLI command (arguments, checks, work, report)
//! link/       the host end of the serial link: transports and the client
//! simulate    the paper's scenario through a link; render: pictures; output: atomic writes;
//!             input: bounded reads of every input file
//! outline     a set of grid cells as polygons (the GeoJSON export's segments and skyroads)
//! ```
#![deny(clippy::unwrap_used, clippy::expect_used)]
// Tests may unwrap: that is how they fail.
#![cfg_attr(test, allow(clippy::unwrap_used, clippy::expect_used))]

pub mod city;
pub mod cmd;
pub mod generate;
pub mod input;
pub mod link;
pub mod outline;
pub mod output;
pub mod policy_comparison;
pub mod quality;
pub mod render;
pub mod simulate;
