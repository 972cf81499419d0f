"""MAVSDK reads the `.plan` that `host-tools plan` writes.

Usage: check_plan.py N.plan LOG.json EXPORT.geojson UAS

MAVSDK (the mavsdk-grpc package and the mavsdk_server it ships) imports the plan with
`mission_raw.import_qgroundcontrol_mission`, with a pymavlink heartbeat standing in for the
vehicle that mavsdk_server waits for. The items it reads equal the ones we wrote (command,
frame, params 1 to 4, latitude and longitude in 1e-7 degrees, altitude); the first is a
take-off, the last a landing, and between them a waypoint for each segment of the flight's
path (in the log), and at each change of floor two more (the end of the leg on the old floor
and the top of the climb, straight above it), each inside its segment's polygon in the
GeoJSON export, at its floor's altitude. The geofence it reads has the plan's polygon
vertices.
"""
import asyncio
import json
import math
import os
import sys
import threading
import time

os.environ["MAVLINK20"] = "1"
from mavsdk_grpc import System  # noqa: E402
from pymavlink import mavutil  # noqa: E402

from udp import free_port  # noqa: E402
from shapely.geometry import Point, shape  # noqa: E402


def heartbeat(port, stop):
    m = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1, source_component=1)
    while not stop.is_set():
        m.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_QUADROTOR, mavutil.mavlink.MAV_AUTOPILOT_PX4, 0, 0, 0)
        time.sleep(0.2)


async def import_plan(path):
    stop = threading.Event()
    port = free_port()
    threading.Thread(target=heartbeat, args=(port, stop), daemon=True).start()
    drone = System(port=free_port())
    await drone.connect(system_address=f"udpin://127.0.0.1:{port}")
    async for s in drone.core.connection_state():
        if s.is_connected:
            break
    data = await drone.mission_raw.import_qgroundcontrol_mission(path)
    stop.set()
    drone._stop_mavsdk_server()
    return data


def main(plan_path, log_path, geojson_path, uas):
    plan = json.load(open(plan_path))
    log = json.load(open(log_path))
    gj = json.load(open(geojson_path))
    data = asyncio.run(asyncio.wait_for(import_plan(os.path.abspath(plan_path)), 120))
    want = plan["mission"]["items"]
    got = data.mission_items
    assert len(got) == len(want), (len(got), len(want))
    for i, (g, w) in enumerate(zip(got, want)):
        p = w["params"]
        assert (g.seq, g.command, g.frame) == (i, w["command"], w["frame"]), (i, g.command, g.frame, w)
        for k, a in enumerate([g.param1, g.param2, g.param3, g.param4]):
            b = p[k]
            assert (b is None and math.isnan(a)) or (b is not None and abs(a - b) < 1e-6), (i, k, a, b)
        assert (g.x, g.y) == (round(p[4] * 1e7), round(p[5] * 1e7)), (i, g.x, g.y, p)
        assert abs(g.z - p[6]) < 1e-4, (i, g.z, p)
    assert (got[0].command, got[-1].command) == (22, 21), "take-off first, land last"
    flight = next(f for f in log["flights"] if f["uas"] == uas)
    segs = {
        f["properties"]["segment"]: f
        for f in gj["features"]
        if f["properties"]["kind"] == "segment"
    }
    path = flight["path"]
    floor = {s: f["properties"]["floor"] for s, f in segs.items()}
    # The segment each waypoint must lie in: the path's, and a climb's two at a change of floor.
    want_segs = []
    for i, s in enumerate(path):
        want_segs.append(s)
        if i + 1 < len(path) and floor[path[i + 1]] != floor[s]:
            want_segs += [s, path[i + 1]]
    climbs = len(want_segs) - len(path)
    assert len(got) == len(want_segs) + 2, (len(got), len(want_segs))
    for i, s in enumerate(want_segs):
        g = got[i + 1]
        f = segs[s]
        pt = Point(g.y / 1e7, g.x / 1e7)
        assert shape(f["geometry"]).contains(pt), (i, s, g.x, g.y)
        assert abs(g.z - f["properties"]["altitude_m"]) < 1e-3, (i, s, g.z, f["properties"]["altitude_m"])
        if i > 0 and floor[want_segs[i - 1]] != floor[s]:
            prev = got[i]
            assert (prev.x, prev.y) == (g.x, g.y), ("a climb is vertical", i, prev.x, g.x)
    fence = [(round(v[0] * 1e7), round(v[1] * 1e7)) for p in plan["geoFence"]["polygons"] for v in p["polygon"]]
    got_fence = [(g.x, g.y) for g in data.geofence_items]
    assert got_fence == fence, (len(got_fence), len(fence))
    print(
        f"MAVSDK imported the plan of UAS {uas}: {len(got)} items as written (take-off, "
        f"{len(path)} waypoints and {climbs // 2} climbs of two, each inside its path segment at its floor's altitude, land), "
        f"{len(got_fence)} geofence vertices as written"
    )


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4]))
