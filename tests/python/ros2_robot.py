#!/usr/bin/env python3
"""Two ROS 2 robots on rmw_zenoh, played by software nobody here wrote, for
`robot-node --ros2` (tests/tests/field.rs starts it first, then two robot-nodes).

Usage: ros2_robot.py ENDPOINT DOMAIN NS_A NS_B OUT_DIR STALE_MS

It opens a zenoh router on ENDPOINT (as rmw_zenohd would be), publishes
nav_msgs/Odometry on <ns>/odom and sensor_msgs/LaserScan on <ns>/scan on the exact
rmw_zenoh keys (built here from rmw_zenoh's rules and rosbags' RIHS01 hashes, CDR by
rosbags), and records the geometry_msgs/Twist each robot-node sends on <ns>/cmd_vel with
its attachment (read with zenoh's own deserializer). Robot A sits at (0, 0), B behind it
at (-2, 0) (heard, beyond R_d), both facing +x. Phases:

  quiet   no inputs: commands must be zero; the liveliness tokens are collected
  nowall  both robots, empty scans (control for "wall")
  wall    A's scan shows a wall on its front left
  pair    B moves to A's left at (0, 1.2)
  stale   A's odometry stops (its scan goes on) and only bad odometry comes (garbage
          CDR, a zero quaternion): none may be adopted; then valid odometry resumes
  term    OUT_DIR/term is written: the test SIGTERMs A; A's last command is read

Writes OUT_DIR/result.json (the test asserts on it). Exit 0: done; 1: a check failed;
3: a package is missing (the message names the pip command).
"""

import json
import math
import sys
import threading
import time
from pathlib import Path

try:
    import numpy as np
    from rosbags.typesys import Stores, get_typestore
except ImportError as e:
    print(f"ros2_robot: {e}: python3 -m pip install 'rosbags==0.11.0'", file=sys.stderr)
    sys.exit(3)
try:
    import zenoh
    import zenoh.ext as zext
except ImportError as e:
    print(f"ros2_robot: {e}: python3 -m pip install 'eclipse-zenoh==1.10.2'", file=sys.stderr)
    sys.exit(3)

TS = get_typestore(Stores.ROS2_JAZZY)
RATE = 20.0  # Hz, a TurtleBot's odometry is 30, its scan 5–10


def T(name):
    return TS.types[name]


def dds(name):
    """rmw_zenoh's DDS type name: geometry_msgs/msg/Twist -> geometry_msgs::msg::dds_::Twist_."""
    pkg, sub, base = name.split("/")
    return f"{pkg}::{sub}::dds_::{base}_"


def key(domain, ns, topic, name):
    return f"{domain}/{ns.strip('/')}/{topic}/{dds(name)}/{TS.hash_rihs01(name)}"


def header(t, frame):
    sec = int(t)
    return T("std_msgs/msg/Header")(
        stamp=T("builtin_interfaces/msg/Time")(sec=sec, nanosec=int((t - sec) * 1e9)),
        frame_id=frame)


def odometry(t, x, y, yaw):
    q = T("geometry_msgs/msg/Quaternion")(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))
    zero3 = T("geometry_msgs/msg/Vector3")(x=0.0, y=0.0, z=0.0)
    return T("nav_msgs/msg/Odometry")(
        header=header(t, "odom"), child_frame_id="base_footprint",
        pose=T("geometry_msgs/msg/PoseWithCovariance")(
            pose=T("geometry_msgs/msg/Pose")(
                position=T("geometry_msgs/msg/Point")(x=x, y=y, z=0.0), orientation=q),
            covariance=np.zeros(36, dtype=np.float64)),
        twist=T("geometry_msgs/msg/TwistWithCovariance")(
            twist=T("geometry_msgs/msg/Twist")(linear=zero3, angular=zero3),
            covariance=np.zeros(36, dtype=np.float64)))


BEAMS = 72  # every 5°, from -180°


def scan(t, wall):
    """A 360° scan; with `wall`, returns at 0.4 m between 20° and 70° (front left)."""
    ranges = np.full(BEAMS, np.inf, dtype=np.float32)
    if wall:
        for i in range(BEAMS):
            a = -180 + 5 * i
            if 20 <= a <= 70:
                ranges[i] = 0.4
    return T("sensor_msgs/msg/LaserScan")(
        header=header(t, "base_scan"), angle_min=-math.pi, angle_max=math.pi - math.radians(5),
        angle_increment=math.radians(5), time_increment=0.0, scan_time=0.2,
        range_min=0.12, range_max=3.5, ranges=ranges,
        intensities=np.array([], dtype=np.float32))


class Robot:
    """One simulated ROS 2 base: its input publishers and the commands it receives."""

    def __init__(self, session, domain, ns):
        self.ns = ns
        self.odom = session.declare_publisher(key(domain, ns, "odom", "nav_msgs/msg/Odometry"))
        self.scan = session.declare_publisher(key(domain, ns, "scan", "sensor_msgs/msg/LaserScan"))
        self.cmd_key = key(domain, ns, "cmd_vel", "geometry_msgs/msg/Twist")
        self.lock = threading.Lock()
        self.cmds = []  # (receive time, v, omega, seq, timestamp ns, gid hex, other components)
        self.sub = session.declare_subscriber(self.cmd_key, self.on_cmd)
        self.pose = (0.0, 0.0, 0.0)
        self.wall = False
        self.odom_on = True
        self.bad_odom = False
        self.attach_bad = 0

    def on_cmd(self, sample):
        now = time.time()
        m = TS.deserialize_cdr(sample.payload.to_bytes(), "geometry_msgs/msg/Twist")
        seq = ts = None
        gid = ""
        if sample.attachment is not None:
            try:
                s, t, g = zext.z_deserialize(tuple[zext.Int64, zext.Int64, bytes], sample.attachment)
                seq, ts, gid = int(s), int(t), g.hex()
            except Exception:  # noqa: BLE001 - counted, reported in the result
                self.attach_bad += 1
        else:
            self.attach_bad += 1
        rest = [m.linear.y, m.linear.z, m.angular.x, m.angular.y]
        with self.lock:
            self.cmds.append((now, float(m.linear.x), float(m.angular.z), seq, ts, gid, rest))

    def publish(self, t):
        x, y, yaw = self.pose
        if self.odom_on:
            self.odom.put(bytes(TS.serialize_cdr(odometry(t, x, y, yaw), "nav_msgs/msg/Odometry")))
        elif self.bad_odom:
            self.odom.put(b"\x00\x01\x00\x00" + b"\xff" * 7)
            o = odometry(t, x, y, yaw)
            o.pose.pose.orientation = T("geometry_msgs/msg/Quaternion")(x=0.0, y=0.0, z=0.0, w=0.0)
            self.odom.put(bytes(TS.serialize_cdr(o, "nav_msgs/msg/Odometry")))
        self.scan.put(bytes(TS.serialize_cdr(scan(t, self.wall), "sensor_msgs/msg/LaserScan")))

    def since(self, t0, t1=None):
        with self.lock:
            return [c for c in self.cmds if c[0] >= t0 and (t1 is None or c[0] < t1)]


def run_for(robots, seconds):
    end = time.time() + seconds
    while time.time() < end:
        t = time.time()
        for r in robots:
            r.publish(t)
        time.sleep(1.0 / RATE)


def summary(cmds):
    return {
        "n": len(cmds),
        "v": [c[1] for c in cmds],
        "omega": [c[2] for c in cmds],
    }


def tokens(session):
    out = []
    for reply in session.liveliness().get("@ros2_lv/**", timeout=2.0):
        if reply.ok is not None:
            out.append(str(reply.ok.key_expr))
    return sorted(out)


def main():
    endpoint, domain, ns_a, ns_b, out_dir, stale_ms = sys.argv[1:7]
    out = Path(out_dir)
    conf = zenoh.Config()
    conf.insert_json5("mode", '"router"')
    conf.insert_json5("listen/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    session = zenoh.open(conf)
    a = Robot(session, domain, ns_a)
    b = Robot(session, domain, ns_b)
    a.pose = (0.0, 0.0, 0.0)
    b.pose = (-2.0, 0.0, 0.0)
    result = {"zid": str(session.info.zid())}

    # quiet: wait for both nodes' tokens and a few commands from each, sending nothing.
    deadline = time.time() + 60
    toks = []
    while time.time() < deadline:
        toks = tokens(session)
        nodes = [t for t in toks if "/NN/" in t]
        if len(nodes) >= 2 and len(a.since(0)) >= 5 and len(b.since(0)) >= 5:
            break
        time.sleep(0.2)
    result["tokens"] = toks
    result["quiet"] = {"a": summary(a.since(0)), "b": summary(b.since(0))}

    run_for([a, b], 1.0)  # settle: inputs reach both nodes, broadcasts each other
    t0 = time.time()
    run_for([a, b], 2.0)
    result["nowall"] = summary(a.since(t0))

    a.wall = True
    run_for([a, b], 0.5)
    t0 = time.time()
    run_for([a, b], 2.0)
    result["wall"] = summary(a.since(t0))
    a.wall = False

    b.pose = (0.0, 1.2, 0.0)
    run_for([a, b], 1.0)
    t0 = time.time()
    run_for([a, b], 2.0)
    result["pair"] = {"a": summary(a.since(t0)), "b": summary(b.since(t0))}

    # stale: A's odometry stops; its scan and B go on.
    before = time.time()
    run_for([a, b], 0.5)
    result["stale_before"] = summary(a.since(before))
    a.odom_on = False
    a.bad_odom = True
    stopped = time.time()
    run_for([a, b], 1.5 + float(stale_ms) / 1000.0)
    cmds = a.since(stopped)
    first_zero = next((c[0] for c in cmds if c[1] == 0.0 and c[2] == 0.0), None)
    result["stale"] = {
        "after": summary(cmds),
        "first_zero_s": None if first_zero is None else first_zero - stopped,
        "tail": summary([c for c in cmds if c[0] > stopped + float(stale_ms) / 1000.0 + 0.3]),
    }
    a.odom_on = True
    a.bad_odom = False
    run_for([a, b], 1.0)
    t0 = time.time()
    run_for([a, b], 1.0)
    result["resumed"] = summary(a.since(t0))

    # term: the test SIGTERMs A while it is driving; its last command must be zero.
    t0 = time.time()
    run_for([a, b], 0.5)  # a few driving commands before the signal
    (out / "term").write_text("now")
    deadline = time.time() + 20
    while time.time() < deadline:
        run_for([a, b], 0.2)
        last = a.since(t0)
        if last and time.time() - last[-1][0] > 1.0:
            break
    result["term"] = summary(a.since(t0))

    with a.lock, b.lock:
        result["attachments"] = {
            r.ns: {"bad": r.attach_bad, "seq": [c[3] for c in r.cmds], "ts": [c[4] for c in r.cmds],
                   "gid": sorted({c[5] for c in r.cmds}),
                   "others_zero": all(all(x == 0.0 for x in c[6]) for c in r.cmds)}
            for r in (a, b)
        }
    (out / "result.json").write_text(json.dumps(result))
    session.close()
    print("ros2_robot: done")


if __name__ == "__main__":
    main()
