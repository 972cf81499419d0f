//! GeoJSON import: projection accuracy against geodesics, heights in feet and storeys, holes,
//! MultiPolygons, each kind of bad data reported (never a panic), and the real Lower
//! Manhattan data through to a graph.

use std::path::Path;

use geographiclib_rs::{Geodesic, InverseGeodesic};
use host_tools::city::geojson::{import, project, ImportOptions};

fn opts(cell_m: f64) -> ImportOptions {
    ImportOptions {
        name: Some("t".into()),
        ..ImportOptions::with_cell(cell_m)
    }
}

#[test]
fn projected_distances_match_geodesics_within_half_a_metre_over_5_km() {
    let (lon0, lat0): (f64, f64) = (-74.0075, 40.7075);
    // A ring of points up to 5 km out, and the centre.
    let mut pts = vec![(lon0, lat0)];
    for i in 0..16 {
        let a = f64::from(i) * std::f64::consts::PI / 8.0;
        let r = 5000.0 * f64::from(1 + i % 4) / 4.0;
        let (dlat, dlon) = (
            r * a.sin() / 111_000.0,
            r * a.cos() / (111_000.0 * lat0.to_radians().cos()),
        );
        pts.push((lon0 + dlon, lat0 + dlat));
    }
    let xy = project(lon0, lat0, &pts).unwrap();
    assert!(
        xy[0].0.abs() < 1e-6 && xy[0].1.abs() < 1e-6,
        "centre at {:?}",
        xy[0]
    );
    let g = Geodesic::wgs84();
    let mut worst: f64 = 0.0;
    for i in 0..pts.len() {
        for j in i + 1..pts.len() {
            let s: f64 = g.inverse(pts[i].1, pts[i].0, pts[j].1, pts[j].0);
            let d = ((xy[i].0 - xy[j].0).powi(2) + (xy[i].1 - xy[j].1).powi(2)).sqrt();
            if s <= 5000.0 {
                worst = worst.max((d - s).abs());
            }
        }
    }
    assert!(worst < 0.5, "worst error {worst} m");
    // North is up and east is right.
    let (n, e) = (
        project(lon0, lat0, &[(lon0, lat0 + 0.01)]).unwrap()[0],
        project(lon0, lat0, &[(lon0 + 0.01, lat0)]).unwrap()[0],
    );
    assert!(n.1 > 1000.0 && n.0.abs() < 1.0 && e.0 > 800.0 && e.1.abs() < 1.0);
}

/// A FeatureCollection around (-74.0, 40.7) from `(geometry, properties)` JSON snippets.
fn fc(features: &[(&str, &str)]) -> String {
    let f: Vec<String> = features
        .iter()
        .map(|(g, p)| format!(r#"{{"type":"Feature","geometry":{g},"properties":{p}}}"#))
        .collect();
    format!(
        r#"{{"type":"FeatureCollection","features":[{}]}}"#,
        f.join(",")
    )
}

fn square(lon: f64, lat: f64, d: f64) -> String {
    format!(
        "[[{lon},{lat}],[{},{lat}],[{},{}],[{lon},{}],[{lon},{lat}]]",
        lon + d,
        lon + d,
        lat + d,
        lat + d
    )
}

#[test]
fn heights_in_feet_and_storeys_holes_and_multipolygons() {
    let poly = |d: f64| {
        format!(
            r#"{{"type":"Polygon","coordinates":[{}]}}"#,
            square(-74.0, 40.7, d)
        )
    };
    let with_hole = format!(
        r#"{{"type":"Polygon","coordinates":[{},{}]}}"#,
        square(-74.0, 40.7, 0.002),
        square(-73.9995, 40.7005, 0.001)
    );
    let multi = format!(
        r#"{{"type":"MultiPolygon","coordinates":[[{}],[{}]]}}"#,
        square(-74.0, 40.703, 0.0005),
        square(-73.998, 40.703, 0.0005)
    );
    let text = fc(&[
        (&poly(0.0005), r#"{"height": 100}"#),
        (&with_hole, r#"{"height": 100}"#),
        (&multi, r#"{"height": 100}"#),
        (&poly(0.0004), r#"{"levels": 10}"#),
    ]);
    let mut o = opts(2.0);
    o.heights.feet = true;
    o.heights.levels_prop = Some("levels".into());
    let (city, report) = import(&text, "t.geojson", None, &o).unwrap();
    assert_eq!(report.imported, 5, "{report}");
    assert_eq!(report.from_levels, 1);
    let hs: Vec<f64> = city.buildings.iter().map(|b| b.height_m).collect();
    assert!(
        (hs[0] - 30.48).abs() < 1e-9,
        "100 ft = 30.48 m, got {}",
        hs[0]
    );
    assert!(
        (hs[4] - 30.0).abs() < 1e-9,
        "10 storeys of 3 m, got {}",
        hs[4]
    );
    assert_eq!(city.buildings[1].holes.len(), 1);
    // The hole is not keep-out; the ring around it is.
    let ko = host_tools::generate::keepout::KeepOut::new(&city).floor(&city, 12.5);
    let b = &city.buildings[1];
    let (cx, cy) = (
        b.holes[0].iter().map(|p| p[0]).sum::<f64>() / b.holes[0].len() as f64,
        b.holes[0].iter().map(|p| p[1]).sum::<f64>() / b.holes[0].len() as f64,
    );
    let cell = |x: f64, y: f64| {
        let (ix, iy) = ((x / city.grid.cell_m) as u32, (y / city.grid.cell_m) as u32);
        ko.zone[(iy * city.grid.nx + ix) as usize]
    };
    assert_eq!(cell(cx, cy), 0, "the courtyard is keep-in");
    let ring = b.footprint[0];
    assert_ne!(
        cell(ring[0] + 3.0, ring[1] + 3.0),
        0,
        "the building is keep-out"
    );
}

#[test]
fn bad_and_odd_data_is_reported_not_fatal() {
    let ok = format!(
        r#"{{"type":"Polygon","coordinates":[{}]}}"#,
        square(-74.0, 40.7, 0.0005)
    );
    let text = fc(&[
        (&ok, r#"{"height": 20}"#),
        (
            r#"{"type":"Point","coordinates":[-74.0,40.7]}"#,
            r#"{"height": 20}"#,
        ),
        (
            r#"{"type":"Polygon","coordinates":[]}"#,
            r#"{"height": 20}"#,
        ),
        (
            r#"{"type":"Polygon","coordinates":[[[-74.0,40.7],[-73.999,40.7],[-74.0,40.7]]]}"#,
            r#"{"height": 20}"#,
        ),
        (
            r#"{"type":"Polygon","coordinates":[[[-74.0,40.7],[-73.999,40.701],[-73.999,40.7],[-74.0,40.701],[-74.0,40.7]]]}"#,
            r#"{"height": 20}"#,
        ),
        (&ok, r#"{"height": "120 ft"}"#),
        (&ok, r#"{"height": ""}"#),
        (&ok, r#"{"height": null}"#),
        (&ok, r#"{"height": -5}"#),
        ("null", r#"{"height": 20}"#),
    ]);
    let (city, r) = import(&text, "t.geojson", None, &opts(2.0)).unwrap();
    assert_eq!(r.features, 10);
    assert_eq!(r.imported, 1, "{r}");
    assert_eq!(city.buildings.len(), 1);
    let has = |k: &str| r.skipped.keys().any(|s| s.contains(k));
    for k in [
        "geometry Point",
        "empty polygon",
        "degenerate polygon",
        "invalid polygon (self-intersecting",
        "unparsable height (height: \"120 ft\" is not a number)",
        "no height",
        "height -5 is not positive",
        "no geometry",
    ] {
        assert!(has(k), "no report of {k:?} in {r}");
    }
    assert_eq!(r.skipped.values().sum::<usize>(), 9, "{r}");
    // A default height keeps the ones without one.
    let mut o = opts(2.0);
    o.heights.default_height_m = Some(15.0);
    let (_, r) = import(&text, "t.geojson", None, &o).unwrap();
    assert_eq!((r.imported, r.defaulted), (3, 2), "{r}");
    // Outside the bbox.
    let mut o = opts(2.0);
    o.bbox = Some([-73.99, 40.71, -73.98, 40.72]);
    let far = format!(
        r#"{{"type":"Polygon","coordinates":[{}]}}"#,
        square(-73.985, 40.715, 0.0005)
    );
    let (_, r) = import(
        &fc(&[(&ok, r#"{"height": 20}"#), (&far, r#"{"height": 20}"#)]),
        "t.geojson",
        None,
        &o,
    )
    .unwrap();
    assert_eq!(r.imported, 1);
    assert!(
        r.skipped.keys().any(|s| s.contains("outside the area")),
        "{r}"
    );
    // Not GeoJSON at all: an error naming the file.
    let e = format!(
        "{:#}",
        import("{\"type\": 5}", "x.geojson", None, &opts(2.0)).unwrap_err()
    );
    assert!(e.contains("x.geojson: not GeoJSON"), "{e}");
}

#[test]
fn lower_manhattan_imports_and_builds_a_reachable_graph() {
    let data =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("data/nyc-lower-manhattan/buildings.geojson");
    let text = std::fs::read_to_string(&data).unwrap();
    let (city, r) = import(&text, "buildings.geojson", None, &opts(5.0)).unwrap();
    assert_eq!(r.features, 650);
    assert!(r.imported >= 640, "{r}");
    let tallest = city
        .buildings
        .iter()
        .map(|b| b.height_m)
        .fold(0.0, f64::max);
    assert!(
        (tallest - 429.0).abs() < 1.0,
        "One World Trade Center is {tallest} m"
    );
    // About 1.85 km x 1.33 km.
    let (w, h) = (f64::from(city.grid.nx) * 5.0, f64::from(city.grid.ny) * 5.0);
    assert!(
        (1800.0..1900.0).contains(&w) && (1300.0..1380.0).contains(&h),
        "{w} x {h} m"
    );
    let built = host_tools::generate::build(&city, [0; 32], &Default::default()).unwrap();
    // graph.bin carries where the city is.
    let bytes = skyroad_shared::graph::encode::encode(&built.data).unwrap();
    let g = skyroad_shared::GraphView::from_bytes(&bytes).unwrap();
    let (geo, r) = (city.geo.as_ref().unwrap(), g.georef().unwrap());
    assert_eq!(
        (
            r.centre_lon,
            r.centre_lat,
            r.origin_lon,
            r.origin_lat,
            r.rotation_deg
        ),
        (
            geo.centre_lon,
            geo.centre_lat,
            geo.origin_lon,
            geo.origin_lat,
            0.0
        )
    );
    let s = &built.summary;
    assert!(s.segments > 2000, "{} segments", s.segments);
    assert!(
        s.largest_component as f64 >= 0.98 * s.segments as f64,
        "{} of {}",
        s.largest_component,
        s.segments
    );
    assert!(s.min_width_m >= 10.0 - 1e-9);
    assert!(s.worst_residual <= 1e-8);
}

/// A street grid at 30 degrees: `--rotate auto` (the command's default) finds the angle, turns the frame
/// so that the footprints' edges lie along the city's axes, keeps their areas, records the
/// turn; with `--rotate none` the frame stays east-north and the report suggests the turn; and
/// the same blocks scattered at random angles are no street grid, so `auto` leaves them
/// east-north.
#[test]
fn a_street_grid_off_the_axes_is_turned_to_its_streets() {
    let (lon0, lat0): (f64, f64) = (-74.0, 40.7);
    let (m_lon, m_lat) = (1.0 / (111_320.0 * lat0.to_radians().cos()), 1.0 / 110_950.0);
    let (s, c) = 30f64.to_radians().sin_cos();
    // A 40 m square block at 30 m high, each corner (dx, dy) placed by `at` in metres east and
    // north of (lon0, lat0).
    let block = |at: &dyn Fn(f64, f64) -> (f64, f64)| {
        let ring: Vec<String> = [
            (0.0, 0.0),
            (40.0, 0.0),
            (40.0, 40.0),
            (0.0, 40.0),
            (0.0, 0.0),
        ]
        .iter()
        .map(|&(dx, dy)| {
            let (u, v) = at(dx, dy);
            format!("[{},{}]", lon0 + u * m_lon, lat0 + v * m_lat)
        })
        .collect();
        (
            format!(
                r#"{{"type":"Polygon","coordinates":[[{}]]}}"#,
                ring.join(",")
            ),
            r#"{"height": 30}"#.to_string(),
        )
    };
    // 5 x 5 blocks, 20 m streets, turned 30 degrees about the origin.
    let mut feats = Vec::new();
    for i in 0..5 {
        for j in 0..5 {
            let (x0, y0) = (f64::from(i) * 60.0, f64::from(j) * 60.0);
            feats.push(block(&|dx, dy| {
                let (x, y) = (x0 + dx, y0 + dy);
                (x * c - y * s, x * s + y * c)
            }));
        }
    }
    let refs: Vec<(&str, &str)> = feats
        .iter()
        .map(|(g, p)| (g.as_str(), p.as_str()))
        .collect();
    let text = fc(&refs);
    let auto = ImportOptions {
        rotation: host_tools::city::geojson::Rotation::Auto,
        ..opts(1.0)
    };
    let (city, report) = import(&text, "grid.geojson", None, &auto).unwrap();
    let (angle, share) = report.dominant_edge.unwrap();
    assert!((angle - 30.0).abs() < 0.5, "angle {angle}");
    assert!(share > 0.95, "share {share}");
    let turn = city.grid.rotation_deg.unwrap();
    assert!((turn - angle).abs() < 1e-9);
    for b in &city.buildings {
        let p = &b.footprint;
        for k in 0..p.len() - 1 {
            let (dx, dy) = (p[k + 1][0] - p[k][0], p[k + 1][1] - p[k][1]);
            // Every edge along an axis of the city frame (to within the projection's and the
            // angle estimate's error over 40 m).
            assert!(dx.abs().min(dy.abs()) < 0.5, "edge ({dx}, {dy})");
        }
        // Shoelace area.
        let area = 0.5
            * p.windows(2)
                .map(|w| w[0][0] * w[1][1] - w[1][0] * w[0][1])
                .sum::<f64>()
                .abs();
        assert!((area - 1600.0).abs() < 5.0, "area {area}");
    }
    // A --bbox over the middle blocks, turned: the grid covers the box's corners turned, and
    // takes every building that reaches into it, so more than the box holds.
    let (u_min, u_max, v_min, v_max) = (60.0, 200.0, 80.0, 220.0);
    let bbox = [
        lon0 + u_min * m_lon,
        lat0 + v_min * m_lat,
        lon0 + u_max * m_lon,
        lat0 + v_max * m_lat,
    ];
    let in_box = feats
        .iter()
        .filter(|(g, _)| {
            let v: serde_json::Value = serde_json::from_str(g).unwrap();
            v["coordinates"][0].as_array().unwrap().iter().any(|p| {
                let (lon, lat) = (p[0].as_f64().unwrap(), p[1].as_f64().unwrap());
                (bbox[0]..=bbox[2]).contains(&lon) && (bbox[1]..=bbox[3]).contains(&lat)
            })
        })
        .count();
    let boxed = ImportOptions {
        bbox: Some(bbox),
        ..auto.clone()
    };
    let (city, report) = import(&text, "grid.geojson", None, &boxed).unwrap();
    assert!(city.grid.rotation_deg.is_some());
    assert!(
        report.imported > in_box && in_box > 0,
        "{} imported, {in_box} in the box: {report}",
        report.imported
    );
    let (cw, ch) = (
        f64::from(city.grid.nx) * city.grid.cell_m,
        f64::from(city.grid.ny) * city.grid.cell_m,
    );
    for b in &city.buildings {
        assert!(
            b.footprint
                .iter()
                .any(|p| (0.0..=cw).contains(&p[0]) && (0.0..=ch).contains(&p[1])),
            "a building outside the grid was imported"
        );
    }
    // Asked not to: the frame stays east-north, and the report suggests the turn.
    let mut o = opts(1.0);
    o.rotation = host_tools::city::geojson::Rotation::None;
    let (plain, report) = import(&text, "grid.geojson", None, &o).unwrap();
    assert_eq!(plain.grid.rotation_deg, None);
    assert!(report.to_string().contains("--rotate auto"), "{report}");
    // Each block turned its own way (golden-angle steps, so no two alike): no direction
    // holds 30% of the edge length, and the default does not turn.
    let scattered: Vec<(String, String)> = (0..25)
        .map(|k| {
            let (s, c) = (f64::from(k) * 137.507_764).to_radians().sin_cos();
            let (x0, y0) = (f64::from(k % 5) * 60.0, f64::from(k / 5) * 60.0);
            block(&|dx, dy| (x0 + dx * c - dy * s, y0 + dx * s + dy * c))
        })
        .collect();
    let refs: Vec<(&str, &str)> = scattered
        .iter()
        .map(|(g, p)| (g.as_str(), p.as_str()))
        .collect();
    let (city, report) = import(&fc(&refs), "scattered.geojson", None, &auto).unwrap();
    let (_, share) = report.dominant_edge.unwrap();
    assert!(
        share < host_tools::city::geojson::STREET_GRID_SHARE,
        "share {share}"
    );
    assert_eq!(city.grid.rotation_deg, None);
    assert!(report.to_string().contains("no street grid"), "{report}");
}

/// The city records where it is (`geo`): every footprint vertex imported from GeoJSON, taken
/// back to WGS84 through the city's own georeference, lands within 0.1 m (geodesic) of the
/// vertex it came from, in an east-north frame and in one turned to its streets; and a
/// hand-written city's bad `geo` is refused naming the field.
#[test]
fn a_footprint_vertex_goes_back_to_where_it_came_from() {
    let geod = Geodesic::wgs84();
    let sources: Vec<(f64, f64)> = [(-74.0, 40.7), (-73.996, 40.703), (-74.003, 40.698)]
        .iter()
        .flat_map(|&(lon, lat)| {
            [
                (lon, lat),
                (lon + 0.0007, lat),
                (lon + 0.0007, lat + 0.0005),
                (lon, lat + 0.0005),
            ]
        })
        .collect();
    let feats: Vec<String> = sources
        .chunks(4)
        .map(|c| {
            let ring: Vec<String> = c
                .iter()
                .chain(&c[..1])
                .map(|(lon, lat)| format!("[{lon},{lat}]"))
                .collect();
            format!(
                r#"{{"type":"Polygon","coordinates":[[{}]]}}"#,
                ring.join(",")
            )
        })
        .collect();
    let refs: Vec<(&str, &str)> = feats
        .iter()
        .map(|g| (g.as_str(), r#"{"height": 30}"#))
        .collect();
    let text = fc(&refs);
    for rotation in [
        host_tools::city::geojson::Rotation::None,
        host_tools::city::geojson::Rotation::Degrees(30.0),
    ] {
        let mut o = opts(2.0);
        o.rotation = rotation;
        let (city, _) = import(&text, "t.geojson", None, &o).unwrap();
        let geo = city
            .geo
            .as_ref()
            .expect("an imported city is georeferenced");
        let frame = geo.frame(city.grid.rotation_deg.unwrap_or(0.0)).unwrap();
        let mut worst = 0.0f64;
        for b in &city.buildings {
            for p in &b.footprint {
                let (lon, lat) = frame.to_wgs84(p[0], p[1]).unwrap();
                let d = sources
                    .iter()
                    .map(|&(slon, slat)| {
                        let m: f64 = geod.inverse(lat, lon, slat, slon);
                        m
                    })
                    .fold(f64::MAX, f64::min);
                worst = worst.max(d);
                // And forward again: the city's own metres.
                let (x, y) = frame.from_wgs84(lon, lat).unwrap();
                assert!(
                    (x - p[0]).hypot(y - p[1]) < 1e-6,
                    "({x}, {y}) against {p:?}"
                );
            }
        }
        assert!(
            worst < 0.1,
            "{rotation:?}: a vertex came back {worst} m off"
        );
        // The city file keeps it: written and read back, the same georeference.
        let back: host_tools::city::City =
            serde_json::from_str(&serde_json::to_string(&city).unwrap()).unwrap();
        assert_eq!(back.geo, city.geo);
    }
    // A bad block is refused with its field.
    let (mut city, _) = import(&text, "t.geojson", None, &opts(2.0)).unwrap();
    city.geo.as_mut().unwrap().origin_lat = 91.0;
    let (path, why) = city.validate().unwrap_err();
    assert_eq!(path, "geo.origin_lat", "{why}");
    city.geo.as_mut().unwrap().origin_lat = 40.7;
    city.geo.as_mut().unwrap().projection = "utm".into();
    assert_eq!(city.validate().unwrap_err().0, "geo.projection");
}
