//! What `graph.bin` holds ([`GraphData`]): the segment records with their floor, skyroad,
//! direction, component and centre, the edges in CSR form, and the per-floor cell map.
use skyroad_shared::graph::encode::GraphData;
use skyroad_shared::graph::{Floor, NO_SEGMENT};
use skyroad_shared::Segment;

use super::edges::Connected;
use super::floor::FloorResult;
use super::BuildError;
use crate::city::City;

/// The graph's content, and the figures found on the way.
pub struct Assembled {
    /// The graph, ready to encode.
    pub data: GraphData,
    /// Segments with no way on along their floor.
    pub cul_de_sacs: usize,
    /// Narrowest skyroad, metres (0 without skyroads).
    pub min_width_m: f64,
    /// Keep-in cells over all floors.
    pub keep_in: usize,
    /// Of which in a segment.
    pub covered: usize,
}

/// Assembles the numbered floors and their edges into the graph of `city`.
pub fn assemble(
    city: &City,
    city_hash: [u8; 32],
    floors: &[FloorResult],
    n_seg: usize,
    next_road: usize,
    c: &Connected,
) -> Result<Assembled, BuildError> {
    let (nx, ny) = (city.grid.nx as usize, city.grid.ny as usize);
    let Connected {
        edges,
        component,
        sccs,
        has_floor_successor,
        ..
    } = c;
    let n_edges = u32::try_from(edges.len()).map_err(|_| BuildError::TooLarge(edges.len()))?;
    let global = |f: &FloorResult, i: usize| match f.segments.seg[i] {
        NO_SEGMENT => NO_SEGMENT,
        s => f.first_segment + s,
    };

    let mut segments = Vec::with_capacity(n_seg);
    let mut cul_de_sacs = 0;
    for (h, f) in floors.iter().enumerate() {
        for (k, s) in f.segments.segments.iter().enumerate() {
            let id = f.first_segment as usize + k;
            let piece = &f.skyroads.pieces[s.piece as usize];
            let dead = !has_floor_successor[id] && !s.at_outflow;
            cul_de_sacs += usize::from(dead);
            segments.push(Segment {
                floor: h as u16,
                direction: piece.direction,
                flags: if dead { Segment::FLAG_CUL_DE_SAC } else { 0 },
                skyroad: f.first_skyroad + s.piece,
                component: component[id],
                cells: s.cells,
                center: [s.center[0] as f32, s.center[1] as f32, f.altitude_m as f32],
            });
        }
    }
    let mut edge_offsets = Vec::with_capacity(n_seg + 1);
    let mut e = 0usize;
    for s in 0..n_seg as u32 {
        edge_offsets.push(e as u32);
        while e < edges.len() && edges[e].0 == s {
            e += 1;
        }
    }
    edge_offsets.push(n_edges);
    let edge_targets: Vec<u32> = edges.iter().map(|&(_, b)| b).collect();
    let mut cell_map = Vec::with_capacity(nx * ny * floors.len());
    for f in floors {
        cell_map.extend((0..nx * ny).map(|i| global(f, i)));
    }
    let min_width_m = floors
        .iter()
        .map(|f| f.skyroads.min_width_m)
        .fold(f64::INFINITY, f64::min);
    let min_width_m = if min_width_m.is_finite() {
        min_width_m
    } else {
        0.0
    };
    let keep_in: usize = floors.iter().map(|f| f.skyroads.keep_in).sum();
    let covered = cell_map.iter().filter(|&&c| c != NO_SEGMENT).count();
    let data = GraphData {
        city_hash,
        nx: city.grid.nx,
        ny: city.grid.ny,
        cell_m: city.grid.cell_m as f32,
        floors: floors
            .iter()
            .map(|f| Floor {
                altitude_m: f.altitude_m as f32,
                direction: f.direction,
            })
            .collect(),
        skyroads: next_road as u32,
        segments,
        edge_offsets,
        edge_targets,
        components: sccs.len() as u32,
        min_width_m: min_width_m as f32,
        cell_map,
        landmarks: None,
        georef: city.geo.as_ref().map(|g| skyroad_shared::graph::GeoRef {
            centre_lon: g.centre_lon,
            centre_lat: g.centre_lat,
            origin_lon: g.origin_lon,
            origin_lat: g.origin_lat,
            rotation_deg: city.grid.rotation_deg.unwrap_or(0.0),
        }),
    };
    Ok(Assembled {
        data,
        cul_de_sacs,
        min_width_m,
        keep_in,
        covered,
    })
}
