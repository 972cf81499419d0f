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
    print(
        f"shapely {shapely.__version__}: {len(segments)} segments and {len(roads)} skyroads valid, "
        f"CCW outer rings and CW holes, no overlap on a floor, areas within {100 * worst_area:.3f}% "
        f"of their cells'" + ("" if turned else ", inside the source data's bounding box")
    )


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], "--turned" in sys.argv[3:])
