//! `host-tools export GRAPH.bin --json OUT.json`: the whole graph for other tools.
use std::path::Path;

use serde::Serialize;
use skyroad_shared::GraphView;

/// `grid` of the export.
#[derive(Serialize)]
pub struct GridOut {
    /// Cells along x.
    pub nx: u32,
    /// Cells along y.
    pub ny: u32,
    /// Cell side, metres.
    pub cell_m: f32,
}

/// One floor of the export.
#[derive(Serialize)]
pub struct FloorOut {
    /// 1-based floor index.
    pub index: u16,
    /// Altitude, metres.
    pub altitude_m: f32,
    /// Nominal direction `[dx, dy]`.
    pub direction: [i8; 2],
}

/// One segment of the export.
#[derive(Serialize)]
pub struct SegmentOut {
    /// Id, `0..n`.
    pub id: u32,
    /// 1-based floor.
    pub floor: u16,
    /// Skyroad id.
    pub skyroad: u32,
    /// Direction of travel `[dx, dy]`.
    pub direction: [i8; 2],
    /// Centre `[x, y, z]`, metres.
    pub center: [f32; 3],
    /// Cells `[[ix, iy], ...]`.
    pub cells: Vec<[u32; 2]>,
}

/// The export document.
#[derive(Serialize)]
pub struct Export {
    /// Grid.
    pub grid: GridOut,
    /// Floors.
    pub floors: Vec<FloorOut>,
    /// Segments.
    pub segments: Vec<SegmentOut>,
    /// Edges `[from, to]`.
    pub edges: Vec<[u32; 2]>,
    /// Component per segment.
    pub components: Vec<u32>,
}

/// Builds the export document from a validated graph.
pub fn export(g: &GraphView<'_>) -> Export {
    let h = g.header();
    let mut segments: Vec<SegmentOut> = (0..h.segments)
        .filter_map(|id| g.segment(id).map(|s| (id, s)))
        .map(|(id, s)| SegmentOut {
            id,
            floor: s.floor + 1,
            skyroad: s.skyroad,
            direction: s.direction.vector(),
            center: s.center,
            cells: Vec::new(),
        })
        .collect();
    for f in 0..h.floors {
        for iy in 0..h.ny {
            for ix in 0..h.nx {
                if let Some(s) = g.cell_segment(f, ix, iy) {
                    segments[s as usize].cells.push([ix, iy]);
                }
            }
        }
    }
    Export {
        grid: GridOut {
            nx: h.nx,
            ny: h.ny,
            cell_m: h.cell_m,
        },
        floors: (0..h.floors)
            .filter_map(|f| g.floor(f).map(|fl| (f, fl)))
            .map(|(f, fl)| FloorOut {
                index: f + 1,
                altitude_m: fl.altitude_m,
                direction: fl.direction.vector(),
            })
            .collect(),
        edges: (0..h.segments)
            .flat_map(|a| g.successors(a).map(move |b| [a, b]))
            .collect(),
        components: (0..h.segments).filter_map(|s| g.component(s)).collect(),
        segments,
    }
}

/// Runs the command.
/// `export`'s arguments.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The graph file.
    pub graph: std::path::PathBuf,
    /// Output JSON file.
    #[arg(long = "json")]
    pub out: std::path::PathBuf,
}

impl Args {
    /// Writes the export; prints nothing.
    pub fn run(self) -> anyhow::Result<super::Report> {
        run(&self.graph, &self.out).map(|()| super::Report::default())
    }
}

/// Writes the whole graph of `graph` as JSON to `out` (atomically).
pub fn run(graph: &Path, out: &Path) -> anyhow::Result<()> {
    crate::output::refuse_same(out, &[("the graph file", graph)])?;
    let bytes = super::inspect::load(graph)?;
    let g = super::inspect::view(graph, &bytes)?;
    let text = serde_json::to_vec(&export(&g))?;
    crate::output::write(out, &text)
}
