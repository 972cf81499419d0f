//! Pictures of a skyroad graph and of a run over it (plotters; PNG or SVG by extension).
//!
//! - [`floor`]: one floor: keep-out cells filled, streamlines (psi contours, when psi is
//!   known), skyroads in alternating colours with direction arrows, segment boundaries, axes
//!   in metres and a legend.
//! - [`all_floors`]: every floor in a grid, like the paper's "Fixed skyroads across Levels".
//! - [`at_step`]: a run at step K, as the paper draws it: per floor and in an isometric 3D
//!   view, each allocated flight's path still ahead in blue and the part travelled in red
//!   (a flight that arrived: its whole path red), its position (a black cross), buildings as
//!   boxes in the 3D view.
//! - [`all_paths`]: every path allocated over a run, per floor and in 3D (the paper's
//!   "all allocated paths").
//!
//! Output is deterministic for the same inputs; text uses the bundled DejaVu Sans (no system
//! fonts needed).

use std::path::Path;
use std::sync::Once;

use anyhow::{anyhow, bail, Context};
use image::ImageEncoder;
use plotters::coord::Shift;
use plotters::prelude::*;
use skyroad_shared::{Direction, GraphView};

use crate::city::City;
use crate::simulate::SimLog;

static FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

fn fonts() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The bundled font is valid; a failure here would only lose the text.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// What the pictures are drawn from.
pub struct Scene<'a> {
    /// The graph.
    pub graph: GraphView<'a>,
    /// psi per floor (`ny * nx`, row-major by `iy`), for the streamlines.
    pub psi: Option<Vec<Vec<f64>>>,
    /// The city, for the buildings of the 3D view.
    pub city: Option<&'a City>,
}

/// Picture size in pixels.
#[derive(Clone, Copy, Debug)]
pub struct Size {
    /// Width.
    pub width: u32,
    /// Height.
    pub height: u32,
}

const KEEP_OUT: RGBColor = RGBColor(110, 110, 110);
const UNUSED: RGBColor = RGBColor(225, 225, 225);
const STREAMLINE: RGBColor = RGBColor(40, 60, 160);
const BOUNDARY: RGBColor = RGBColor(30, 30, 30);

/// Skyroad colours, alternating so neighbours differ.
fn skyroad_color(skyroad: u32) -> RGBColor {
    const P: [RGBColor; 6] = [
        RGBColor(252, 205, 140),
        RGBColor(160, 215, 175),
        RGBColor(250, 170, 170),
        RGBColor(170, 200, 240),
        RGBColor(230, 200, 240),
        RGBColor(240, 235, 150),
    ];
    P[skyroad as usize % P.len()]
}

fn vector(d: Direction) -> (f64, f64) {
    let v = d.vector();
    (f64::from(v[0]), f64::from(v[1]))
}

fn err<E: std::fmt::Display>(e: E) -> anyhow::Error {
    anyhow!("drawing: {e}")
}

/// Something drawn onto a whole picture, on any backend.
trait Picture {
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> anyhow::Result<()>;
}

/// Draws `pic` into `path` (PNG or SVG by its extension), atomically.
fn to_file(path: &Path, size: Size, pic: &impl Picture) -> anyhow::Result<()> {
    fonts();
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    let bytes = match ext.as_deref() {
        Some("png") => {
            let mut buf = vec![0u8; size.width as usize * size.height as usize * 3];
            {
                let area = BitMapBackend::with_buffer(&mut buf, (size.width, size.height))
                    .into_drawing_area();
                area.fill(&WHITE).map_err(err)?;
                pic.draw(&area)?;
                area.present().map_err(err)?;
            }
            let mut png = Vec::new();
            image::codecs::png::PngEncoder::new(&mut png)
                .write_image(&buf, size.width, size.height, image::ColorType::Rgb8)
                .context("encoding PNG")?;
            png
        }
        Some("svg") => {
            let mut s = String::new();
            {
                let area =
                    SVGBackend::with_string(&mut s, (size.width, size.height)).into_drawing_area();
                area.fill(&WHITE).map_err(err)?;
                pic.draw(&area)?;
                area.present().map_err(err)?;
            }
            s.into_bytes()
        }
        _ => bail!("{}: expected a .png or .svg file name", path.display()),
    };
    crate::output::write(path, &bytes)
}

/// Flights to show: (path, segments travelled, still flying).
type Shown<'a> = Vec<(&'a [u16], usize, bool)>;

/// The paper's colours: a path still ahead, and travelled.
const AHEAD: RGBColor = RGBColor(0, 60, 200);
const TRAVELLED: RGBColor = RGBColor(200, 0, 0);

/// Every flight allocated by step `k`, arrived ones included (their whole path travelled).
fn flights_at(log: &SimLog, k: u32) -> Shown<'_> {
    log.flights
        .iter()
        .filter(|f| f.t_alloc.is_some_and(|a| a <= k))
        .map(|f| {
            let arrived = f.t_arrive.is_some_and(|t| t <= k);
            let done = if arrived {
                f.path.len()
            } else {
                f.moves.iter().filter(|&&m| m <= k).count()
            };
            (f.path.as_slice(), done, !arrived)
        })
        .collect()
}

/// Every flight ever allocated, its whole path ahead (none travelled).
fn all_allocated(log: &SimLog) -> Shown<'_> {
    log.flights
        .iter()
        .filter(|f| f.t_alloc.is_some())
        .map(|f| (f.path.as_slice(), 0, false))
        .collect()
}

/// Draws floor `h` (0-based) into `area`, with `flights` on it if given.
fn draw_floor<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    scene: &Scene<'_>,
    h: u16,
    flights: Option<&Shown<'_>>,
    legend: bool,
) -> anyhow::Result<()> {
    let g = &scene.graph;
    let hd = g.header();
    let (nx, ny, c) = (hd.nx, hd.ny, f64::from(hd.cell_m));
    let (w, hh) = (f64::from(nx) * c, f64::from(ny) * c);
    let floor = g.floor(h).context("no such floor")?;
    let caption = format!(
        "Level {} ({} m, {})",
        h + 1,
        floor.altitude_m,
        match floor.direction {
            Direction::PlusX | Direction::MinusX => "along x",
            _ => "along y",
        }
    );
    let font = (area.dim_in_pixel().1 / 28).clamp(10, 24);
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", font))
        .margin(8)
        .x_label_area_size(font * 2)
        .y_label_area_size(font * 3)
        .build_cartesian_2d(0.0..w, 0.0..hh)
        .map_err(err)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("x (m)")
        .y_desc("y (m)")
        .x_labels(5)
        .y_labels(5)
        .x_label_formatter(&|v| format!("{v:.0}"))
        .y_label_formatter(&|v| format!("{v:.0}"))
        .label_style(("sans-serif", font * 3 / 4))
        .draw()
        .map_err(err)?;
    let seg = |ix: u32, iy: u32| g.cell_segment(h, ix, iy);
    // Cells: keep-out (no segment, and psi constant there when known) or skyroad.
    let psi = scene.psi.as_ref().and_then(|p| p.get(usize::from(h)));
    let zones = scene.city.map(|city| {
        crate::generate::keepout::KeepOut::new(city)
            .floor(city, city.altitude(u32::from(h)))
            .zone
    });
    let mut keep_out = Vec::new();
    let mut unused = Vec::new();
    let mut roads = Vec::new();
    for iy in 0..ny {
        for ix in 0..nx {
            let r = [
                (f64::from(ix) * c, f64::from(iy) * c),
                (f64::from(ix + 1) * c, f64::from(iy + 1) * c),
            ];
            match seg(ix, iy) {
                Some(s) => {
                    let road = g.segment(s).map_or(0, |s| s.skyroad);
                    roads.push(Rectangle::new(r, skyroad_color(road).filled()));
                }
                None => {
                    let out = zones
                        .as_ref()
                        .is_none_or(|z| z.get((iy * nx + ix) as usize).is_some_and(|&z| z != 0));
                    if out {
                        keep_out.push(Rectangle::new(r, KEEP_OUT.filled()));
                    } else {
                        unused.push(Rectangle::new(r, UNUSED.filled()));
                    }
                }
            }
        }
    }
    chart.draw_series(roads).map_err(err)?;
    chart
        .draw_series(keep_out)
        .map_err(err)?
        .label(if scene.city.is_some() {
            "keep-out"
        } else {
            "keep-out or too narrow"
        })
        .legend(|(x, y)| Rectangle::new([(x, y - 5), (x + 12, y + 5)], KEEP_OUT.filled()));
    if !unused.is_empty() {
        chart
            .draw_series(unused)
            .map_err(err)?
            .label("too narrow, dead water")
            .legend(|(x, y)| Rectangle::new([(x, y - 5), (x + 12, y + 5)], UNUSED.filled()));
    }
    // Streamlines.
    if let Some(psi) = psi {
        let (lo, hi) = psi
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
                (a.min(v), b.max(v))
            });
        let thresholds: Vec<f64> = (1..24)
            .map(|i| lo + (hi - lo) * f64::from(i) / 24.0)
            .collect();
        let lines = contour::ContourBuilder::new(nx as usize, ny as usize, true)
            .x_origin(0.5 * c)
            .y_origin(0.5 * c)
            .x_step(c)
            .y_step(c)
            .lines(psi, &thresholds)
            .map_err(|e| anyhow!("contours: {e:?}"))?;
        let mut first = true;
        for l in &lines {
            for ls in l.geometry() {
                let pts: Vec<(f64, f64)> = ls.points().map(|p| (p.x(), p.y())).collect();
                let s = chart
                    .draw_series(std::iter::once(PathElement::new(
                        pts,
                        STREAMLINE.stroke_width(1),
                    )))
                    .map_err(err)?;
                if first {
                    s.label("streamline (psi contour)").legend(|(x, y)| {
                        PathElement::new(vec![(x, y), (x + 12, y)], STREAMLINE.stroke_width(1))
                    });
                    first = false;
                }
            }
        }
    }
    // Segment boundaries.
    let mut edges = Vec::new();
    for iy in 0..ny {
        for ix in 0..nx {
            let here = seg(ix, iy);
            if ix + 1 < nx
                && here != seg(ix + 1, iy)
                && (here.is_some() || seg(ix + 1, iy).is_some())
            {
                let x = f64::from(ix + 1) * c;
                edges.push(vec![(x, f64::from(iy) * c), (x, f64::from(iy + 1) * c)]);
            }
            if iy + 1 < ny
                && here != seg(ix, iy + 1)
                && (here.is_some() || seg(ix, iy + 1).is_some())
            {
                let y = f64::from(iy + 1) * c;
                edges.push(vec![(f64::from(ix) * c, y), (f64::from(ix + 1) * c, y)]);
            }
        }
    }
    chart
        .draw_series(
            edges
                .into_iter()
                .map(|e| PathElement::new(e, BOUNDARY.stroke_width(1))),
        )
        .map_err(err)?
        .label("segment boundary")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 12, y)], BOUNDARY.stroke_width(1)));
    // Direction arrows at segment centres.
    let len = 2.0 * c;
    let mut arrows = Vec::new();
    for s in 0..g.segment_count() {
        let Some(sg) = g.segment(s) else { continue };
        if sg.floor != h {
            continue;
        }
        let (dx, dy) = vector(sg.direction);
        let (cx, cy) = (f64::from(sg.center[0]), f64::from(sg.center[1]));
        let tip = (cx + dx * len / 2.0, cy + dy * len / 2.0);
        let tail = (cx - dx * len / 2.0, cy - dy * len / 2.0);
        let (px, py) = (-dy, dx);
        let head = 0.35 * len;
        arrows.push(vec![tail, tip]);
        arrows.push(vec![
            (
                tip.0 - dx * head + px * head * 0.6,
                tip.1 - dy * head + py * head * 0.6,
            ),
            tip,
            (
                tip.0 - dx * head - px * head * 0.6,
                tip.1 - dy * head - py * head * 0.6,
            ),
        ]);
    }
    chart
        .draw_series(
            arrows
                .into_iter()
                .map(|a| PathElement::new(a, BLACK.stroke_width(1))),
        )
        .map_err(err)?
        .label("direction of travel")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 12, y)], BLACK.stroke_width(1)));
    // Flights on this floor.
    if let Some(shown) = flights {
        for &(path, done, flying) in shown {
            let pts: Vec<(usize, (f64, f64))> = path
                .iter()
                .enumerate()
                .filter_map(|(k, &s)| {
                    let sg = g.segment(u32::from(s))?;
                    (sg.floor == h)
                        .then_some((k, (f64::from(sg.center[0]), f64::from(sg.center[1]))))
                })
                .collect();
            // Runs of consecutive path positions on this floor.
            let mut runs: Vec<Vec<(usize, (f64, f64))>> = Vec::new();
            for p in pts {
                match runs.last_mut() {
                    Some(r) if r.last().is_some_and(|q| q.0 + 1 == p.0) => r.push(p),
                    _ => runs.push(vec![p]),
                }
            }
            for r in &runs {
                // The part ahead (from the segment the UAS is in), then the part travelled
                // over it: they meet at the current segment.
                let ahead: Vec<(f64, f64)> =
                    r.iter().filter(|p| p.0 >= done).map(|p| p.1).collect();
                let travelled: Vec<(f64, f64)> = r
                    .iter()
                    .filter(|p| done > 0 && p.0 <= done)
                    .map(|p| p.1)
                    .collect();
                for (pts, col) in [(ahead, AHEAD), (travelled, TRAVELLED)] {
                    if pts.len() == 1 {
                        chart
                            .draw_series(std::iter::once(Circle::new(pts[0], 3, col.filled())))
                            .map_err(err)?;
                    } else if pts.len() >= 2 {
                        chart
                            .draw_series(std::iter::once(PathElement::new(
                                pts,
                                col.stroke_width(3),
                            )))
                            .map_err(err)?;
                    }
                }
            }
            let at = done.min(path.len().saturating_sub(1));
            if let Some(sg) = path.get(at).and_then(|&s| g.segment(u32::from(s))) {
                if flying && sg.floor == h {
                    chart
                        .draw_series(std::iter::once(Cross::new(
                            (f64::from(sg.center[0]), f64::from(sg.center[1])),
                            7,
                            BLACK.stroke_width(3),
                        )))
                        .map_err(err)?;
                }
            }
        }
    }
    if legend {
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .label_font(("sans-serif", font * 3 / 4))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(err)?;
    }
    Ok(())
}

/// An isometric view of all floors with the buildings and the flights.
fn draw_3d<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    scene: &Scene<'_>,
    shown: &Shown<'_>,
    caption: &str,
) -> anyhow::Result<()> {
    let g = &scene.graph;
    let hd = g.header();
    let c = f64::from(hd.cell_m);
    let (w, d) = (f64::from(hd.nx) * c, f64::from(hd.ny) * c);
    let top = (0..hd.floors)
        .filter_map(|f| g.floor(f))
        .map(|f| f64::from(f.altitude_m))
        .fold(0.0, f64::max)
        * 1.1;
    let font = (area.dim_in_pixel().1 / 28).clamp(10, 24);
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", font))
        .margin(10)
        .build_cartesian_3d(0.0..w, 0.0..top, 0.0..d)
        .map_err(err)?;
    chart.with_projection(|mut p| {
        p.yaw = 0.7;
        p.pitch = 0.45;
        p.scale = 0.85;
        p.into_matrix()
    });
    chart
        .configure_axes()
        .label_style(("sans-serif", font * 2 / 3))
        .draw()
        .map_err(err)?;
    if let Some(city) = scene.city {
        for b in &city.buildings {
            let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
            for p in &b.footprint {
                x0 = x0.min(p[0]);
                y0 = y0.min(p[1]);
                x1 = x1.max(p[0]);
                y1 = y1.max(p[1]);
            }
            let hgt = b.height_m.min(top);
            chart
                .draw_series(std::iter::once(Cubiod::new(
                    [(x0, 0.0, y0), (x1, hgt, y1)],
                    RGBColor(150, 150, 150).mix(0.35),
                    RGBColor(90, 90, 90).mix(0.8),
                )))
                .map_err(err)?;
        }
    }
    for &(path, done, flying) in shown {
        let pts: Vec<(f64, f64, f64)> = path
            .iter()
            .filter_map(|&s| g.center(u32::from(s)))
            .map(|p| (f64::from(p[0]), f64::from(p[2]), f64::from(p[1])))
            .collect();
        let split = done.min(pts.len().saturating_sub(1));
        let (travelled, ahead) = (&pts[..(split + 1).min(pts.len())], &pts[split..]);
        for (part, col) in [(ahead, AHEAD), (travelled, TRAVELLED)] {
            if part.len() >= 2 && !(col == TRAVELLED && done == 0) {
                chart
                    .draw_series(std::iter::once(PathElement::new(
                        part.to_vec(),
                        col.stroke_width(2),
                    )))
                    .map_err(err)?;
            }
        }
        if let Some(&p) = pts.get(split).filter(|_| flying) {
            chart
                .draw_series(std::iter::once(Cross::new(p, 6, BLACK.stroke_width(3))))
                .map_err(err)?;
        }
    }
    Ok(())
}

fn grid(floors: u16) -> (usize, usize) {
    let cols = if floors <= 2 {
        usize::from(floors.max(1))
    } else {
        4
    };
    (usize::from(floors).div_ceil(cols), cols)
}

struct OneFloor<'s, 'a>(&'s Scene<'a>, u16);

impl Picture for OneFloor<'_, '_> {
    fn draw<DB: DrawingBackend>(&self, a: &DrawingArea<DB, Shift>) -> anyhow::Result<()> {
        draw_floor(a, self.0, self.1, None, true)
    }
}

struct AllFloors<'s, 'a>(&'s Scene<'a>);

impl Picture for AllFloors<'_, '_> {
    fn draw<DB: DrawingBackend>(&self, a: &DrawingArea<DB, Shift>) -> anyhow::Result<()> {
        let n = self.0.graph.floor_count();
        for (h, part) in a
            .split_evenly(grid(n))
            .iter()
            .enumerate()
            .take(usize::from(n))
        {
            draw_floor(part, self.0, h as u16, None, h == 0)?;
        }
        Ok(())
    }
}

/// Flights on every floor and in 3D, under a caption for the 3D view.
struct AtStep<'s, 'a>(&'s Scene<'a>, Shown<'s>, String);

impl Picture for AtStep<'_, '_> {
    fn draw<DB: DrawingBackend>(&self, a: &DrawingArea<DB, Shift>) -> anyhow::Result<()> {
        let n = self.0.graph.floor_count();
        let (left, right) = a.split_horizontally((62).percent_width());
        for (h, part) in left
            .split_evenly(grid(n))
            .iter()
            .enumerate()
            .take(usize::from(n))
        {
            draw_floor(part, self.0, h as u16, Some(&self.1), false)?;
        }
        draw_3d(&right, self.0, &self.1, &self.2)
    }
}

/// One floor (0-based `h`).
pub fn floor(scene: &Scene<'_>, h: u16, out: &Path, size: Size) -> anyhow::Result<()> {
    if h >= scene.graph.floor_count() {
        bail!(
            "--floor {}: the graph has floors 1..={}",
            h + 1,
            scene.graph.floor_count()
        );
    }
    to_file(out, size, &OneFloor(scene, h))
}

/// All floors in a grid.
pub fn all_floors(scene: &Scene<'_>, out: &Path, size: Size) -> anyhow::Result<()> {
    to_file(out, size, &AllFloors(scene))
}

/// The run at step `k`: every floor with its flights, and the 3D view.
pub fn at_step(
    scene: &Scene<'_>,
    log: &SimLog,
    k: u32,
    out: &Path,
    size: Size,
) -> anyhow::Result<()> {
    let caption = format!("All levels at k = {k}");
    to_file(out, size, &AtStep(scene, flights_at(log, k), caption))
}

/// Every path allocated over the run (blue), on every floor and in 3D.
pub fn all_paths(scene: &Scene<'_>, log: &SimLog, out: &Path, size: Size) -> anyhow::Result<()> {
    let shown = all_allocated(log);
    let caption = format!("All {} allocated paths", shown.len());
    to_file(out, size, &AtStep(scene, shown, caption))
}

/// Most pictures one `render --frames` writes.
pub const MAX_FRAMES: u32 = 100_000;

/// Whether a file name is one `frames` writes (`step-` digits `.png`).
fn is_frame_name(name: &str) -> bool {
    name.strip_prefix("step-")
        .and_then(|r| r.strip_suffix(".png"))
        .is_some_and(|d| !d.is_empty() && d.bytes().all(|b| b.is_ascii_digit()))
}

/// One picture per step into `dir` (`step-00000.png`, ...), every `every` steps. Pictures of
/// an earlier run in `dir` (the same names) are removed first, so the folder holds this
/// run's only; other files are left alone.
pub fn frames(
    scene: &Scene<'_>,
    log: &SimLog,
    dir: &Path,
    every: u32,
    size: Size,
) -> anyhow::Result<usize> {
    std::fs::create_dir_all(dir).with_context(|| format!("{}: cannot create", dir.display()))?;
    crate::output::remove_own(dir, is_frame_name)?;
    let mut n = 0;
    let mut k = 0;
    while k < log.config.steps {
        at_step(scene, log, k, &dir.join(format!("step-{k:05}.png")), size)?;
        n += 1;
        k += every.max(1);
    }
    Ok(n)
}

/// One line of [`policy_plot`]: a name and its `(demand an hour, flights an hour)` points.
pub struct PolicyLine<'a> {
    /// Legend.
    pub name: &'a str,
    /// Points, by demand.
    pub points: Vec<(f64, f64)>,
}

struct PolicyPlot<'l, 'a>(&'l [PolicyLine<'a>], &'l str);

impl Picture for PolicyPlot<'_, '_> {
    fn draw<DB: DrawingBackend>(&self, a: &DrawingArea<DB, Shift>) -> anyhow::Result<()> {
        let all = || self.0.iter().flat_map(|l| l.points.iter());
        let x_max = all().map(|p| p.0).fold(1.0, f64::max) * 1.05;
        let y_max = all().map(|p| p.1).fold(1.0, f64::max) * 1.1;
        let font = (a.dim_in_pixel().1 / 30).clamp(12, 24);
        let mut chart = ChartBuilder::on(a)
            .caption(self.1, ("sans-serif", font))
            .margin(16)
            .x_label_area_size(font * 3)
            .y_label_area_size(font * 4)
            .build_cartesian_2d(0.0..x_max, 0.0..y_max)
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc("requests an hour")
            .y_desc("flights an hour")
            .x_label_formatter(&|v| format!("{v:.0}"))
            .y_label_formatter(&|v| format!("{v:.0}"))
            .label_style(("sans-serif", font * 3 / 4))
            .draw()
            .map_err(err)?;
        let colours = [
            RGBColor(200, 40, 40),
            RGBColor(30, 90, 200),
            RGBColor(20, 140, 60),
        ];
        for (line, &c) in self.0.iter().zip(colours.iter().cycle()) {
            chart
                .draw_series(LineSeries::new(
                    line.points.iter().copied(),
                    c.stroke_width(2),
                ))
                .map_err(err)?
                .label(line.name)
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                });
            chart
                .draw_series(line.points.iter().map(|&p| Circle::new(p, 4, c.filled())))
                .map_err(err)?;
        }
        chart
            .configure_series_labels()
            .border_style(BLACK)
            .background_style(WHITE.mix(0.9))
            .label_font(("sans-serif", font * 3 / 4))
            .position(SeriesLabelPosition::UpperLeft)
            .draw()
            .map_err(err)?;
        Ok(())
    }
}

/// A line chart of flights an hour against demand, one line per policy (`bench policy
/// --plot`), PNG or SVG by the extension, written atomically.
pub fn policy_plot(
    lines: &[PolicyLine<'_>],
    caption: &str,
    out: &Path,
    size: Size,
) -> anyhow::Result<()> {
    to_file(out, size, &PolicyPlot(lines, caption))
}
