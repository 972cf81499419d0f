"""An implementation that is not ours reads `host-tools export --geojson`: shapely.

Usage: check_geojson.py EXPORT.geojson SOURCE.geojson [--turned]

Checks every polygon valid (OGC) with counter-clockwise outer rings and clockwise holes
(RFC 7946), the segments of one floor never overlapping (by more than 0.01 m^2: where a
long edge was given vertices every 50 m, its chords and a neighbour's differ by far under a
millimetre), each polygon's area equal to its
cells' (within 0.1%: an area on the ellipsoid's local radii at the centroid, not the
projection's), and every segment
inside the source data's bounding box (give or take a cell, the grid's rounding), except
with `--turned`: a city frame turned to its streets covers the turned data, whose corners
lie outside the data's longitude-latitude box, and segments of free airspace lie there.

With keep-out zones in the export (`export --city`): no keep-out zone overlaps a segment of
its floor, and every source building at least as tall as a floor, grown by the clearance
(less 0.25 m for the projections' differences), lies inside that floor's keep-out zones
where it lies on the grid (the convex hull of every exported polygon, less 0.25 m).
"""
import json
import math
import sys

import shapely
from shapely.geometry import shape
from shapely.strtree import STRtree


def area_m2(geom):
    """Area in square metres, by an equirectangular projection about the centroid."""
    c = geom.centroid
    # WGS84's radii of curvature at the centroid's latitude.
    a, e2 = 6_378_137.0, 0.006_694_379_990_14
    phi = math.radians(c.y)
    w = math.sqrt(1 - e2 * math.sin(phi) ** 2)
    kx = math.radians(1) * a * math.cos(phi) / w
    ky = math.radians(1) * a * (1 - e2) / w**3
    scaled = shapely.transform(geom, lambda xy: xy * [kx, ky])
    return scaled.area


def height_of(props):
    """The importer's default rule: the first of height, height_m, render_height_m."""
    for k in ("height", "height_m", "render_height_m"):
        if props.get(k) is not None:
            return float(props[k])
    return None


def local_metres(lon0, lat0):
    """An equirectangular projection to metres about (lon0, lat0) on WGS84's local radii."""
    a, e2 = 6_378_137.0, 0.006_694_379_990_14
    phi = math.radians(lat0)
    w = math.sqrt(1 - e2 * math.sin(phi) ** 2)
    kx = math.radians(1) * a * math.cos(phi) / w
    ky = math.radians(1) * a * (1 - e2) / w**3
    return lambda geom: shapely.transform(geom, lambda xy: (xy - [lon0, lat0]) * [kx, ky])


def check_keep_out(feats, src, by_floor):
    """Keep-out zones: apart from the segments, and holding every tall enough building."""
    zones = [f for f in feats if f["properties"]["kind"] == "keep-out"]
    if not zones:
        return ""
    c = shape(zones[0]["geometry"]).centroid
    to_m = local_metres(c.x, c.y)
    floors = {}
    for f in zones:
        p = f["properties"]
        floors.setdefault(p["floor"], (p["altitude_m"], p["clearance_m"], []))[2].append(
            to_m(shape(f["geometry"]))
        )
    hull = shapely.union_all([to_m(shape(f["geometry"])) for f in feats]).convex_hull.buffer(-0.25)
    buildings = []
    for f in src["features"]:
        g, h = f.get("geometry"), height_of(f.get("properties") or {})
        if g and h is not None and g["type"] in ("Polygon", "MultiPolygon"):
            buildings.append((h, to_m(shape(g))))
    held = 0
    for floor, (alt, clearance, geoms) in sorted(floors.items()):
        union = shapely.union_all(geoms)
        for seg in by_floor.get(floor, []):
            inter = to_m(seg).intersection(union)
            assert inter.is_empty or inter.area <= 0.01, (floor, "a keep-out zone overlaps a segment", inter.area)
        for h, b in buildings:
            if h >= alt:
                grown = b.buffer(clearance - 0.25)
                outside = grown.intersection(hull).difference(union).area
                assert outside <= 0.01, (floor, alt, h, "building outside the keep-out zones", outside)
                held += 1
    return (
        f"; {len(zones)} keep-out zones on {len(floors)} floors apart from the segments, holding "
        f"every building that reaches a floor grown by the clearance ({held} building-floors)"
    )


def main(export_path, source_path, turned=False):
    doc = json.load(open(export_path))
    src = json.load(open(source_path))
    assert doc["type"] == "FeatureCollection", doc["type"]
    xs, ys = [], []
    for f in src["features"]:
        g = f.get("geometry")
        if g:
            b = shape(g).bounds
            xs += [b[0], b[2]]
            ys += [b[1], b[3]]
    bbox = (min(xs), min(ys), max(xs), max(ys))
    feats = doc["features"]
    segments = [f for f in feats if f["properties"]["kind"] == "segment"]
    roads = [f for f in feats if f["properties"]["kind"] == "skyroad"]
    assert segments and roads, (len(segments), len(roads))
    worst_area = 0.0
    by_floor = {}
    for f in feats:
        p = f["properties"]
        g = shape(f["geometry"])
        assert g.is_valid, (p, shapely.is_valid_reason(g))
        polys = list(g.geoms) if g.geom_type == "MultiPolygon" else [g]
        for poly in polys:
            assert poly.exterior.is_ccw, ("outer ring not counter-clockwise", p)
            for hole in poly.interiors:
                assert not hole.is_ccw, ("hole not clockwise", p)
        want = p["cells"] * p["cell_m"] ** 2
        got = area_m2(g)
        rel = abs(got - want) / want
        worst_area = max(worst_area, rel)
        assert rel < 0.001, (p, got, want)
        if p["kind"] == "segment":
            cell_deg = 2 * p["cell_m"] / 110_574.0
            b = g.bounds
            assert turned or (
                b[0] >= bbox[0] - cell_deg
                and b[1] >= bbox[1] - cell_deg
                and b[2] <= bbox[2] + cell_deg
                and b[3] <= bbox[3] + cell_deg
            ), (p, b, bbox)
            by_floor.setdefault(p["floor"], []).append(g)
    overlaps = 0
    for floor, geoms in by_floor.items():
        tree = STRtree(geoms)
        for i, g in enumerate(geoms):
            for j in tree.query(g):
                if j <= i:
                    continue
                inter = g.intersection(geoms[j])
                if not inter.is_empty and area_m2(inter) > 0.01:
                    overlaps += 1
    assert overlaps == 0, f"{overlaps} pairs of segments of one floor overlap"
    keep_out = check_keep_out(feats, src, by_floor)
    print(
        f"shapely {shapely.__version__}: {len(segments)} segments and {len(roads)} skyroads valid, "
        f"CCW outer rings and CW holes, no overlap on a floor, areas within {100 * worst_area:.3f}% "
        f"of their cells'" + ("" if turned else ", inside the source data's bounding box") + keep_out
    )


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], "--turned" in sys.argv[3:])
