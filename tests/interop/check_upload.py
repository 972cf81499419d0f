"""A vehicle written with pymavlink receives `host-tools mission upload`.

Usage: check_upload.py HOST_TOOLS N.plan

The vehicle (a test fixture: heartbeats, and the mission protocol's receiving side as
https://mavlink.io/en/services/mission.html describes it, re-requesting an item it has
waited 0.3 s for) listens on UDP and drops each message in and out with probability 0.25.
Four runs:
1. the upload of the plan over the lossy link: host-tools succeeds, and the items the
   vehicle stored equal the plan's (command, frame, params 1 to 4, latitude and longitude
   in 1e-7 degrees, altitude);
2. a vehicle that sends heartbeats and never answers the mission protocol: host-tools fails
   within its retries, saying the vehicle stopped answering;
3. nobody at the address: host-tools fails, saying there was no vehicle heartbeat;
4. the other way round, as a simulator (PX4 or ArduPilot SITL) sends to a ground station's
   port: the vehicle sends to host-tools listening (`udpin`), and stores the plan's items.
"""
import json
import math
import os
import random
import subprocess
import sys
import threading
import time

os.environ["MAVLINK20"] = "1"  # MISSION_REQUEST_INT's mission_type is a MAVLink 2 extension
from pymavlink import mavutil  # noqa: E402

from udp import free_port  # noqa: E402

mav = mavutil.mavlink


class Vehicle(threading.Thread):
    def __init__(self, port, loss, answer=True, seed=1, mode="udpin"):
        super().__init__(daemon=True)
        self.conn = mavutil.mavlink_connection(
            f"{mode}:127.0.0.1:{port}", source_system=1, source_component=1
        )
        self.loss, self.answer = loss, answer
        self.rng = random.Random(seed)
        self.items, self.count, self.done = {}, None, False
        self.dropped = self.rerequests = 0
        self.stop = threading.Event()

    def send(self, msg):
        if self.rng.random() < self.loss:
            self.dropped += 1
            return
        self.conn.mav.send(msg)

    def request(self, seq):
        self.send(self.conn.mav.mission_request_int_encode(255, 190, seq, mav.MAV_MISSION_TYPE_MISSION))
        self.asked = time.monotonic()

    def run(self):
        beat = 0.0
        self.asked = time.monotonic()
        while not self.stop.is_set():
            now = time.monotonic()
            # Heartbeats go to whoever has spoken to us (pymavlink's udpin; none before that).
            if now - beat > 0.25:
                self.conn.mav.heartbeat_send(mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_PX4, 0, 0, mav.MAV_STATE_STANDBY)
                beat = now
            m = self.conn.recv_match(blocking=True, timeout=0.05)
            if m is not None and self.rng.random() < self.loss:
                self.dropped += 1
                m = None
            if m is not None and self.answer:
                t = m.get_type()
                if t == "MISSION_COUNT":
                    self.count, self.items, self.done = m.count, {}, False
                    self.request(0)
                elif t == "MISSION_ITEM_INT" and self.count is not None:
                    if self.done:
                        # Our ACK was lost: the sender re-sent the last item.
                        self.send(self.conn.mav.mission_ack_encode(255, 190, mav.MAV_MISSION_ACCEPTED, mav.MAV_MISSION_TYPE_MISSION))
                    elif m.seq == len(self.items):
                        self.items[m.seq] = m
                        if len(self.items) == self.count:
                            self.done = True
                            self.send(self.conn.mav.mission_ack_encode(255, 190, mav.MAV_MISSION_ACCEPTED, mav.MAV_MISSION_TYPE_MISSION))
                        else:
                            self.request(len(self.items))
            if self.answer and self.count is not None and not self.done and time.monotonic() - self.asked > 0.3:
                self.rerequests += 1
                self.request(len(self.items))


def run(host_tools, args, timeout=120):
    return subprocess.run([host_tools, *args], capture_output=True, text=True, timeout=timeout)


def main(host_tools, plan_path):
    plan = json.load(open(plan_path))
    want = plan["mission"]["items"]

    port = free_port()
    v = Vehicle(port, loss=0.25)
    v.start()
    r = run(host_tools, ["mission", "upload", "--mavlink", f"udpout:127.0.0.1:{port}", "--plan", plan_path, "--timeout-ms", "400", "--retries", "20"])
    time.sleep(0.5)
    v.stop.set()
    assert r.returncode == 0, (r.returncode, r.stdout, r.stderr)
    assert v.done and len(v.items) == len(want), (v.done, len(v.items), len(want))
    for i, w in enumerate(want):
        got = v.items[i]
        p = w["params"]
        assert (got.seq, got.command, got.frame) == (i, w["command"], w["frame"]), (i, got, w)
        for k in range(4):
            a, b = got.to_dict()[f"param{k + 1}"], p[k]
            assert (b is None and math.isnan(a)) or (b is not None and abs(a - b) < 1e-6), (i, k, a, b)
        assert got.x == round(p[4] * 1e7) and got.y == round(p[5] * 1e7), (i, got.x, got.y, p)
        assert abs(got.z - p[6]) < 1e-4, (i, got.z, p[6])
        assert got.autocontinue == int(w["autoContinue"])
    print(
        f"pymavlink vehicle stored the {len(want)} items of the plan as written, over a link "
        f"dropping 25% of messages ({v.dropped} dropped, {v.rerequests} re-requests): {r.stdout.strip()}"
    )

    port = free_port()
    v = Vehicle(port, loss=0.0, answer=False)
    v.start()
    t0 = time.monotonic()
    r = run(host_tools, ["mission", "upload", "--mavlink", f"udpout:127.0.0.1:{port}", "--plan", plan_path, "--timeout-ms", "200", "--retries", "3"])
    v.stop.set()
    assert r.returncode != 0 and "stopped answering" in r.stderr, (r.returncode, r.stderr)
    print(f"a vehicle that never answers: refused in {time.monotonic() - t0:.1f} s: {r.stderr.strip()}")

    port = free_port()
    r = run(host_tools, ["mission", "upload", "--mavlink", f"udpout:127.0.0.1:{port}", "--plan", plan_path, "--wait-s", "1"])
    assert r.returncode != 0 and "no vehicle HEARTBEAT" in r.stderr, (r.returncode, r.stderr)
    print(f"nobody there: {r.stderr.strip()}")

    port = free_port()
    v = Vehicle(port, loss=0.0, mode="udpout")
    v.start()
    r = run(host_tools, ["mission", "upload", "--mavlink", f"udpin:127.0.0.1:{port}", "--plan", plan_path])
    time.sleep(0.3)
    v.stop.set()
    assert r.returncode == 0 and v.done and len(v.items) == len(want), (r.returncode, r.stderr, len(v.items))
    assert all(v.items[i].x == round(w["params"][4] * 1e7) for i, w in enumerate(want))
    print(f"a vehicle sending to host-tools listening (udpin): {r.stdout.strip()}")


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
