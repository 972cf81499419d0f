//! `host-tools inspect GRAPH.bin [--city CITY.json] [--json] [--hop-cost MODEL]`.
use std::fmt::Write as _;
use std::path::Path;

use serde::Serialize;
use skyroad_shared::graph::{RouteMetric, Segment, FORMAT_VERSION, MIN_FORMAT_VERSION};
use skyroad_shared::GraphView;

use crate::quality::HopCost;

/// `inspect`'s arguments.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The graph file.
    pub graph: std::path::PathBuf,
    /// The city it was built from (checked): adds the layout figures per floor.
    #[arg(long)]
    pub city: Option<std::path::PathBuf>,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
    /// How the route figures cost a hop between floors: `axes`, as flown, is the firmware's
    /// route metric; the others are what-ifs.
    #[arg(long, value_enum, default_value_t = HopCost::Axes)]
    pub hop_cost: HopCost,
}

impl Args {
    /// The summary.
    pub fn run(self) -> anyhow::Result<super::Report> {
        run(&self.graph, self.city.as_deref(), self.json, self.hop_cost).map(super::Report::text)
    }
}

/// What `inspect` reports.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Inspection {
    /// Format version of the blob.
    pub format_version: u16,
    /// File size in bytes (what goes into flash).
    pub bytes: usize,
    /// CRC-32 of the blob: the graph's identity.
    pub crc: String,
    /// SHA-256 of the source city, hex.
    pub city_sha256: String,
    /// Grid `[nx, ny]`.
    pub grid: [u32; 2],
    /// Cell size, metres.
    pub cell_m: f32,
    /// Floors.
    pub floors: u16,
    /// Skyroads.
    pub skyroads: u32,
    /// Segments.
    pub segments: u32,
    /// Directed edges.
    pub edges: u32,
    /// Strongly connected components.
    pub components: u32,
    /// Segments in the largest component.
    pub largest_component: u32,
    /// Whether the whole graph is one component.
    pub strongly_connected: bool,
    /// Narrowest skyroad, metres.
    pub min_width_m: f32,
    /// Segments per floor, bottom up.
    pub segments_per_floor: Vec<u32>,
    /// Cul-de-sac segments.
    pub cul_de_sacs: u32,
    /// Bytes of the blob that are the cell map (the firmware may leave them out of flash).
    pub cell_map_bytes: usize,
    /// The A*'s landmark segments (empty without).
    pub landmarks: Vec<u32>,
    /// Their distance unit, metres.
    pub landmark_unit_m: Option<f32>,
    /// The route metric they were computed under: `flown` (format 6 on) or `centres` (older
    /// formats, refused by the firmware); `null` without landmarks.
    pub landmark_metric: Option<&'static str>,
    /// Header length, bytes (96 from format 6 on, 92 before).
    pub header_bytes: u16,
    /// Bytes of the landmark section.
    pub landmark_bytes: usize,
    /// Where the city is: `[centre_lon, centre_lat, origin_lon, origin_lat, rotation_deg]`
    /// (`null` without a georeference).
    pub georef: Option<[f64; 5]>,
    /// Per floor, the layout figures (with `--city`: the keep-out zones come from the city;
    /// `null` without it).
    pub layout: Option<Vec<crate::quality::FloorLayout>>,
    /// Route figures over the fixed-seed sample of pairs (`backward_hops` needs `--city`).
    pub routes: crate::quality::Routes,
}

/// Reads the city at `path` and checks that it is the one a graph whose header holds
/// `city_hash` was built from (the SHA-256 of its bytes).
pub fn city_of(path: &Path, city_hash: [u8; 32]) -> anyhow::Result<crate::city::City> {
    use sha2::Digest;
    let text = crate::input::read(path, crate::input::limits::CITY, "city file")?;
    let hash: [u8; 32] = sha2::Sha256::digest(&text).into();
    if hash != city_hash {
        anyhow::bail!(
            "{}: not the city this graph was built from (its SHA-256 differs from the graph's)",
            path.display()
        );
    }
    Ok(crate::city::City::parse(
        &text,
        &path.display().to_string(),
    )?)
}

/// Reads a graph file (validate it with [`view`]).
pub fn load(path: &Path) -> anyhow::Result<Vec<u8>> {
    crate::input::read(path, crate::input::limits::GRAPH, "graph")
}

/// Validates a graph read from `path`, once; errors name the file. Beyond what the no_std
/// reader checks, the host also checks that every segment record's cell count is the number
/// of cells the cell map gives it (a CRC-valid file with an inflated count would make the
/// tools size their buffers by it).
pub fn view<'a>(path: &Path, bytes: &'a [u8]) -> anyhow::Result<GraphView<'a>> {
    let g = GraphView::from_bytes(bytes).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    let h = g.header();
    let mut counted = vec![0u64; h.segments as usize];
    for f in 0..h.floors {
        for iy in 0..h.ny {
            for (start, stop, seg) in g.row_runs(f, iy) {
                if let Some(c) = seg.and_then(|s| counted.get_mut(s as usize)) {
                    *c += u64::from(stop.saturating_sub(start));
                }
            }
        }
    }
    for (id, &n) in counted.iter().enumerate() {
        let record = g.segment(id as u32).map_or(0, |s| u64::from(s.cells));
        if record != n {
            anyhow::bail!(
                "{}: segment {id}: its record says {record} cells, the cell map gives it {n}",
                path.display()
            );
        }
    }
    Ok(g)
}

/// Summarises a validated graph.
pub fn inspect(g: &GraphView<'_>, bytes: usize) -> Inspection {
    let h = g.header();
    let mut per_floor = vec![0u32; usize::from(h.floors)];
    let mut comp_size = vec![0u32; h.components as usize];
    let mut cul = 0;
    for s in (0..h.segments).filter_map(|i| g.segment(i)) {
        per_floor[usize::from(s.floor)] += 1;
        comp_size[s.component as usize] += 1;
        cul += u32::from(s.flags & Segment::FLAG_CUL_DE_SAC != 0);
    }
    Inspection {
        format_version: h.format_version,
        bytes,
        crc: format!("{:#010x}", h.crc),
        city_sha256: h.city_hash.iter().fold(String::new(), |mut s, b| {
            let _ = write!(s, "{b:02x}");
            s
        }),
        grid: [h.nx, h.ny],
        cell_m: h.cell_m,
        floors: h.floors,
        skyroads: h.skyroads,
        segments: h.segments,
        edges: h.edges,
        components: h.components,
        largest_component: comp_size.iter().copied().max().unwrap_or(0),
        strongly_connected: h.components == 1,
        min_width_m: h.min_width_m,
        segments_per_floor: per_floor,
        cul_de_sacs: cul,
        cell_map_bytes: g.cell_map_bytes(),
        landmarks: g
            .landmarks()
            .map(|l| (0..l.count()).filter_map(|k| l.segment(k)).collect())
            .unwrap_or_default(),
        landmark_unit_m: g.landmarks().map(|l| l.unit()),
        landmark_metric: g.landmarks().map(|l| match l.metric() {
            RouteMetric::Flown => "flown",
            RouteMetric::Centres => "centres",
        }),
        header_bytes: h.header_len,
        landmark_bytes: g.landmark_bytes(),
        georef: g.georef().map(|r| {
            [
                r.centre_lon,
                r.centre_lat,
                r.origin_lon,
                r.origin_lat,
                r.rotation_deg,
            ]
        }),
        layout: None,
        routes: crate::quality::RouteGraph::of_view(g).routes(crate::quality::ROUTE_SEED, None),
    }
}

/// The layout figures of `g`'s floors, with the keep-out zones of `city` (the city the graph
/// was built from).
pub fn layout(g: &GraphView<'_>, city: &crate::city::City) -> Vec<crate::quality::FloorLayout> {
    let h = g.header();
    let (nx, ny) = (h.nx as usize, h.ny as usize);
    let keepout = crate::generate::keepout::KeepOut::new(city);
    (0..h.floors)
        .map(|f| {
            let zone = keepout
                .floor(city, f64::from(g.floor(f).map_or(0.0, |fl| fl.altitude_m)))
                .zone;
            let nominal = g.floor(f).map(|fl| fl.direction);
            let mut road = vec![crate::generate::grid::NONE; nx * ny];
            let mut against = std::collections::HashMap::new();
            for iy in 0..h.ny {
                for (start, stop, seg) in g.row_runs(f, iy) {
                    let Some(s) = seg.and_then(|s| g.segment(s)) else {
                        continue;
                    };
                    against.insert(s.skyroad, Some(s.direction) != nominal);
                    for ix in start..stop.min(h.nx) {
                        road[iy as usize * nx + ix as usize] = s.skyroad;
                    }
                }
            }
            crate::quality::floor_layout(nx, ny, &zone, &road, |r| against[&r])
        })
        .collect()
}

/// Runs the command; returns the text to print. With `city`, the city the graph was built
/// from (checked by its SHA-256), the layout figures too.
///
/// `hop_cost` other than the firmware's ([`HopCost::Axes`]) recomputes the route figures
/// with hops costed that way (a what-if: the graph and the firmware's A* stay as they are).
pub fn run(
    path: &Path,
    city: Option<&Path>,
    json: bool,
    hop_cost: HopCost,
) -> anyhow::Result<String> {
    let bytes = load(path)?;
    let g = view(path, &bytes)?;
    crate::generate::landmarks::verify(&g).map_err(|e| {
        anyhow::anyhow!(
            "{}: the landmark section does not hold the graph's distances: {e}",
            path.display()
        )
    })?;
    let mut i = inspect(&g, bytes.len());
    let mut segment_length = None;
    if let Some(c) = city {
        let city = city_of(c, g.header().city_hash)?;
        i.layout = Some(layout(&g, &city));
        segment_length = Some(city.skyroads.segment_length_m);
    }
    if city.is_some() || hop_cost != HopCost::Axes {
        i.routes = crate::quality::RouteGraph::of_view(&g)
            .with_hop_cost(hop_cost)
            .routes(crate::quality::ROUTE_SEED, segment_length.map(|l| 0.5 * l));
    }
    if json {
        return Ok(serde_json::to_string_pretty(&i)? + "\n");
    }
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{}: graph format {} (this build reads {MIN_FORMAT_VERSION} to {FORMAT_VERSION}), {} bytes ({} header, {} cell map), crc {}",
        path.display(),
        i.format_version,
        i.bytes,
        i.header_bytes,
        i.cell_map_bytes,
        i.crc
    );
    let _ = match i.landmark_unit_m {
        Some(unit) => writeln!(
            out,
            "landmarks: {} (segments {:?}), unit {unit} m, {} bytes, {}; every distance checked against the edges",
            i.landmarks.len(),
            i.landmarks,
            i.landmark_bytes,
            match i.landmark_metric {
                Some("flown") => "priced as flown",
                _ => "priced centre to centre (format 5 or older): a looser bound, and the firmware refuses the graph; rebuild it",
            }
        ),
        None => writeln!(
            out,
            "landmarks: none (format 2, or --landmarks 0): the A* uses the geometric heuristic alone (the horizontal distance plus the climb)"
        ),
    };
    let _ = match i.georef {
        Some([clon, clat, olon, olat, rot]) => writeln!(
            out,
            "georeference: grid origin at {olon:.7}, {olat:.7} (WGS84), transverse Mercator about {clon:.7}, {clat:.7}, frame turned {rot} degrees"
        ),
        None => writeln!(
            out,
            "georeference: none (a format before 4, or a city without one): geographic exports need --origin LON,LAT"
        ),
    };
    let _ = writeln!(
        out,
        "grid {} x {} cells of {} m, {} floors; {} skyroads, {} segments {:?}, {} edges",
        i.grid[0],
        i.grid[1],
        i.cell_m,
        i.floors,
        i.skyroads,
        i.segments,
        i.segments_per_floor,
        i.edges
    );
    let _ = writeln!(
        out,
        "{} component(s), largest {} segments{}; min skyroad width {:.2} m; {} cul-de-sacs",
        i.components,
        i.largest_component,
        if i.strongly_connected {
            " (strongly connected)"
        } else {
            ""
        },
        i.min_width_m,
        i.cul_de_sacs
    );
    let _ = writeln!(out, "city sha256 {}", i.city_sha256);
    out += &crate::quality::report(
        i.layout.as_deref().unwrap_or(&[]),
        Some(&i.routes),
        segment_length.map(|l| 0.5 * l),
    );
    if i.layout.is_none() {
        out += "(--city CITY.json adds the layout figures: they need the keep-out zones)\n";
    }
    Ok(out)
}
