"""An implementation that is not ours reads `host-tools intents`: InterUSS's uas-standards.

Usage: check_intents.py INTENTS.json LOG.json EXPORT.geojson EPOCH GROUND_W84_M

Every entry's `operational_intent` parses as uas-standards' ASTM F3548-21 `OperationalIntent`
(implicitdict: every field present and of its type, the state one of F3548's); the entry's
lifecycle states are F3548's or Ended. Independently of host-tools' own reading of the log,
for every flight and every segment of its path: some volume's outline covers the segment's
polygon in the GeoJSON export (within 0.01 m^2), its altitudes hold the floor's (ground plus
the floor's altitude), and its times cover every moment the log has the flight hold the
segment. Under the whole-path lock (a `simulate` log): from the flight's Allocate event to
the first Release event after it that names the segment (or the end of the log). Reserving
in time (a `simulate --reservation time-windows` log): every step the flight was in the
segment (its track), unless the ground station reported it in conflict; and no two
flights' volumes of one segment overlap in time.
"""
import json
import math
import sys
from datetime import datetime, timedelta, timezone

import shapely
from implicitdict import ImplicitDict
from shapely.geometry import Polygon, shape
from uas_standards.astm.f3548.v21 import api


def t(v):
    return datetime.fromisoformat(v["value"].replace("Z", "+00:00"))


def main(intents_path, log_path, geojson_path, epoch, ground):
    doc = json.load(open(intents_path))
    log = json.load(open(log_path))
    gj = json.load(open(geojson_path))
    epoch = datetime.fromisoformat(epoch.replace("Z", "+00:00")).astimezone(timezone.utc)
    dt = log["dt_ms"] / 1000.0
    steps = log["steps"] if "steps" in log else log["config"]["steps"]
    segs = {
        f["properties"]["segment"]: (shape(f["geometry"]), f["properties"]["altitude_m"])
        for f in gj["features"]
        if f["properties"]["kind"] == "segment"
    }
    c = next(iter(segs.values()))[0].centroid
    a, e2 = 6_378_137.0, 0.006_694_379_990_14
    phi = math.radians(c.y)
    w = math.sqrt(1 - e2 * math.sin(phi) ** 2)
    scale = [math.radians(1) * a * math.cos(phi) / w, math.radians(1) * a * (1 - e2) / w**3]
    to_m = lambda g: shapely.transform(g, lambda xy: (xy - [c.x, c.y]) * scale)
    timed = log.get("reservation") == "time-windows"
    flights = {f["uas"]: f for f in log["flights"]}
    states = {s.value for s in api.OperationalIntentState}
    checked = volumes = 0
    by_state = {}
    by_segment = {}
    for entry in doc["intents"]:
        oi = ImplicitDict.parse(entry["operational_intent"], api.OperationalIntent)
        assert oi.reference.state in states, oi.reference.state
        st = getattr(oi.reference.state, "value", oi.reference.state)
        by_state[st] = by_state.get(st, 0) + 1
        for s in entry["states"]:
            assert s["state"] in states or s["state"] == "Ended", s
        f = flights[entry["uas"]]
        vols = [
            (
                to_m(Polygon([(p.lng, p.lat) for p in v.volume.outline_polygon.vertices])),
                v.volume.altitude_lower.value,
                v.volume.altitude_upper.value,
                t(v.time_start),
                t(v.time_end),
            )
            for v in oi.details.volumes
        ]
        for poly, lo, hi, _, _ in vols:
            assert poly.is_valid, shapely.is_valid_reason(poly)
        volumes += len(vols)
        if timed:
            step = log["dt_ms"] / 1000.0
            conflicted = any(c[1] == "conflict" for c in f["changes"])
            moments = {}
            for when, i, _ in f["track"]:
                moments.setdefault(f["path"][i], []).append(epoch + timedelta(seconds=when * step))
        else:
            alloc = next(
                e["k"] for e in log["events"] if e["kind"] == "allocate" and e["uas"] == f["uas"]
            )
        for s in dict.fromkeys(f["path"]):
            geom, alt = segs[s]
            seg = to_m(geom)
            z = ground + alt
            mine = [v for v in vols if v[1] <= z <= v[2] and v[0].intersects(seg)]
            mine = [v for v in mine if v[0].intersection(seg).area > 0.01]
            if timed and not mine:
                # A window given back on arrival (never entered) has no volume.
                assert s not in moments, (f["uas"], s, "was in a segment it has no volume of")
                continue
            covered = shapely.union_all([v[0] for v in mine]) if mine else Polygon()
            assert seg.difference(covered).area <= 0.01, (f["uas"], s, "segment outside its volumes")
            if timed:
                for v in mine:
                    by_segment.setdefault(s, []).append((v[3], v[4], f["uas"]))
                if not conflicted:
                    for m in moments.get(s, []):
                        assert any(v[3] <= m <= v[4] for v in mine), (f["uas"], s, m, [(v[3], v[4]) for v in mine])
            else:
                release = next(
                    (
                        e["k"]
                        for e in log["events"]
                        if e["kind"] == "release" and e["k"] >= alloc and s in e["segments"]
                    ),
                    steps,
                )
                held = (epoch + timedelta(seconds=alloc * dt), epoch + timedelta(seconds=release * dt))
                for v in mine:
                    assert v[3] <= held[0] and held[1] <= v[4], (f["uas"], s, held, v[3], v[4])
            checked += 1
    apart = 0
    for s, ws in by_segment.items():
        ws.sort()
        for (a0, b0, u0), (a1, b1, u1) in zip(ws, ws[1:]):
            assert u0 == u1 or b0 <= a1, (s, "two flights' volumes overlap in time", u0, b0, u1, a1)
            apart += 1
    print(
        f"uas-standards F3548-21: {len(doc['intents'])} operational intents parsed "
        f"({', '.join(f'{n} {s}' for s, n in sorted(by_state.items()))}), {volumes} volumes; "
        f"{checked} path segments each inside volumes at its floor's altitude for every moment "
        f"the log has it held" + (f"; {apart} pairs of volumes of one segment apart in time" if timed else "")
    )


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4], float(sys.argv[5]))
