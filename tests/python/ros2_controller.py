#!/usr/bin/env python3
"""A ROS 2 controller of `world-sim --ros2`, played by software nobody here wrote
(eclipse-zenoh and rosbags), for tests/tests/field.rs.

Usage: ros2_controller.py ENDPOINT OUT_DIR

world-sim serves tests/scenarios/ros2-world.toml: robot 0 at (2, 5) and robot 1 0.6 m
ahead of it, both facing +x, radius 0.1, 36 beams out to 1.5 m. This script connects as
a client, reads /robot_0's odom, scan, tf and pose on the keys rosbags' RIHS01 hashes
give (a wrong hash in world-sim would mean nothing arrives), declares an rmw_zenoh
cmd_vel publisher token for both bodies (the world waits for a controller on each) and
publishes geometry_msgs/Twist with rmw_zenoh's attachment. Phases:

  before   the world publishes while it waits: the first odometry and scan
  back     robot 0: v = -0.3 for 2 s (robot 1: zero)
  turn     robot 0: ω = 1.0 for 1.5 s
  silent   nothing for 1.5 s: the world's watchdog stops the base
  bad      garbage CDR and a NaN Twist on robot 0's cmd_vel (the world must refuse both)

Writes OUT_DIR/result.json (the test asserts on it). Exit 0: done; 1: a check failed;
3: a package is missing.
"""

import json
import math
import sys
import threading
import time
from pathlib import Path

try:
    from rosbags.typesys import Stores, get_typestore
except ImportError as e:
    print(f"ros2_controller: {e}: python3 -m pip install 'rosbags==0.11.0'", file=sys.stderr)
    sys.exit(3)
try:
    import zenoh
    import zenoh.ext as zext
except ImportError as e:
    print(f"ros2_controller: {e}: python3 -m pip install 'eclipse-zenoh==1.10.2'", file=sys.stderr)
    sys.exit(3)

TS = get_typestore(Stores.ROS2_JAZZY)
TWIST = "geometry_msgs/msg/Twist"


def T(name):
    return TS.types[name]


def dds(name):
    pkg, sub, base = name.split("/")
    return f"{pkg}::{sub}::dds_::{base}_"


def key(ns, topic, name):
    return f"0/{ns.strip('/')}/{topic}/{dds(name)}/{TS.hash_rihs01(name)}"


def yaw(q):
    return math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))


class Inbox:
    """Every message of one topic, decoded by rosbags, with its attachment."""

    def __init__(self, session, ns, topic, name):
        self.name = name
        self.lock = threading.Lock()
        self.msgs = []  # (receive time, message, seq)
        self.bad_attachment = 0
        self.sub = session.declare_subscriber(key(ns, topic, name), self.on)

    def on(self, sample):
        m = TS.deserialize_cdr(sample.payload.to_bytes(), self.name)
        seq = None
        try:
            s, _t, g = zext.z_deserialize(tuple[zext.Int64, zext.Int64, bytes], sample.attachment)
            seq = int(s) if len(g) == 16 else None
        except Exception:  # noqa: BLE001 - counted, reported in the result
            pass
        with self.lock:
            if seq is None:
                self.bad_attachment += 1
            self.msgs.append((time.time(), m, seq))

    def last(self):
        with self.lock:
            return self.msgs[-1] if self.msgs else None

    def seqs(self):
        with self.lock:
            return [s for _, _, s in self.msgs]


class Controller:
    """A cmd_vel publisher of one body: the data key, its rmw_zenoh token, its gid."""

    def __init__(self, session, zid, ns, entity):
        self.pub = session.declare_publisher(key(ns, "cmd_vel", TWIST))
        mangled = ns.replace("/", "%")
        topic = f"{ns}/cmd_vel".replace("/", "%")
        self.token = (f"@ros2_lv/0/{zid}/0/{entity}/MP/%/{mangled}/py_controller/{topic}/"
                      f"{dds(TWIST)}/{TS.hash_rihs01(TWIST)}/::,10:,:,:,,")
        self.live = session.liveliness().declare_token(self.token)
        self.gid = bytes(range(entity, entity + 16))
        self.seq = 0

    def put_bytes(self, payload):
        self.seq += 1
        att = zext.z_serialize((zext.Int64(self.seq), zext.Int64(time.time_ns()), self.gid))
        self.pub.put(payload, attachment=att)

    def send(self, v, omega):
        V = T("geometry_msgs/msg/Vector3")
        m = T(TWIST)(linear=V(x=v, y=0.0, z=0.0), angular=V(x=0.0, y=0.0, z=omega))
        self.put_bytes(bytes(TS.serialize_cdr(m, TWIST)))


def drive(ctls, commands, seconds):
    end = time.time() + seconds
    while time.time() < end:
        for c, (v, w) in zip(ctls, commands):
            c.send(v, w)
        time.sleep(0.05)


def state(inbox):
    got = inbox.last()
    if got is None:
        return None
    _, o, _ = got
    p = o.pose.pose
    return {"x": p.position.x, "y": p.position.y, "yaw": yaw(p.orientation),
            "v": o.twist.twist.linear.x, "omega": o.twist.twist.angular.z,
            "frame": o.header.frame_id, "child": o.child_frame_id}


def main():
    endpoint, out_dir = sys.argv[1:3]
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    session = zenoh.open(conf)
    zid = str(session.info.zid())
    ns = "/robot_0"
    odom = Inbox(session, ns, "odom", "nav_msgs/msg/Odometry")
    scan = Inbox(session, ns, "scan", "sensor_msgs/msg/LaserScan")
    tf = Inbox(session, ns, "tf", "tf2_msgs/msg/TFMessage")
    pose = Inbox(session, ns, "pose", "geometry_msgs/msg/PoseStamped")
    result = {}

    # before: the world publishes while it waits for controllers.
    deadline = time.time() + 30
    while time.time() < deadline and (odom.last() is None or scan.last() is None):
        time.sleep(0.05)
    result["before"] = state(odom)
    s = scan.last()
    if s is not None:
        m = s[1]
        result["scan"] = {"n": len(m.ranges), "range_max": float(m.range_max),
                          "angle_min": float(m.angle_min),
                          "angle_increment": float(m.angle_increment),
                          "frame": m.header.frame_id,
                          "ranges": [None if math.isinf(r) else float(r) for r in m.ranges]}
    toks = []
    for reply in session.liveliness().get("@ros2_lv/0/**", timeout=2.0):
        if reply.ok is not None:
            toks.append(str(reply.ok.key_expr))
    result["tokens"] = sorted(t for t in toks if "%robot_0/" in t and "fluidswarm_world" in t)

    ctls = [Controller(session, zid, "/robot_0", 10), Controller(session, zid, "/robot_1", 30)]
    # The world starts once it sees both tokens; zero until then.
    drive(ctls, [(0.0, 0.0), (0.0, 0.0)], 1.0)
    result["start"] = state(odom)
    drive(ctls, [(-0.3, 0.0), (0.0, 0.0)], 2.0)
    result["back"] = state(odom)
    drive(ctls, [(0.0, 1.0), (0.0, 0.0)], 1.5)
    result["turn"] = state(odom)
    t = tf.last()
    if t is not None:
        tr = t[1].transforms[0]
        result["tf"] = {"x": tr.transform.translation.x, "y": tr.transform.translation.y,
                        "yaw": yaw(tr.transform.rotation), "frame": tr.header.frame_id,
                        "child": tr.child_frame_id}
    p = pose.last()
    if p is not None:
        result["pose"] = {"x": p[1].pose.position.x, "y": p[1].pose.position.y,
                          "yaw": yaw(p[1].pose.orientation)}
    time.sleep(1.5)  # silent: the watchdog
    result["silent"] = state(odom)
    ctls[0].put_bytes(b"\x00\x01\x00\x00\x01\x02")
    nan = T(TWIST)(linear=T("geometry_msgs/msg/Vector3")(x=float("nan"), y=0.0, z=0.0),
                   angular=T("geometry_msgs/msg/Vector3")(x=0.0, y=0.0, z=0.0))
    ctls[0].put_bytes(bytes(TS.serialize_cdr(nan, TWIST)))
    time.sleep(0.5)
    result["bad"] = state(odom)
    result["seqs"] = {"odom": odom.seqs(), "scan_bad_attachments": scan.bad_attachment,
                      "odom_bad_attachments": odom.bad_attachment}
    Path(out_dir, "result.json").write_text(json.dumps(result))
    session.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
