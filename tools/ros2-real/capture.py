#!/usr/bin/env python3
"""Golden bytes from a real rmw_zenoh_cpp, for crates/ros2/src/golden.rs.

Usage (inside the environment tools/ros2-real/check sets up):
    capture.py OUT.json

An eclipse-zenoh session listens on loopback and records everything that reaches it:
every liveliness token under @ros2_lv, and every sample's key, payload and attachment.
rclpy, on RMW_IMPLEMENTATION=rmw_zenoh_cpp, connects to it as a client and publishes
fixed messages (the constants below, which golden.rs builds again with crates/ros2)
from publishers and subscriptions of several QoS profiles. OUT.json holds the bytes in
hex with what was published, and the versions that wrote them.

Exit 0: written; 1: something expected never arrived; 3: a package is missing.
"""

import atexit
import json
import math
import os
import socket
import sys
import tempfile
import time

try:
    import zenoh
except ImportError as e:
    print(f"capture: {e}: pip install 'eclipse-zenoh==1.10.2' into this python", file=sys.stderr)
    sys.exit(3)
try:
    import rclpy
    from rclpy.qos import (
        DurabilityPolicy,
        HistoryPolicy,
        QoSProfile,
        ReliabilityPolicy,
    )
    from rclpy.duration import Duration
    from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import LaserScan
except ImportError as e:
    print(f"capture: {e}: run inside tools/ros2-real/check's environment", file=sys.stderr)
    sys.exit(3)

NS = "/golden"
NODE = "fluidswarm_golden"
STAMP = (1766534400, 123456789)  # 2025-12-24T00:00:00Z + 0.123456789 s
REPEAT = 3


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def stamp(header, frame):
    header.stamp.sec, header.stamp.nanosec = STAMP
    header.frame_id = frame


def twist(t, vx, wz):
    t.linear.x, t.linear.y, t.linear.z = vx, -0.0, 0.0
    t.angular.x, t.angular.y, t.angular.z = 0.0, 0.0, wz


def messages():
    """Each topic's message, as golden.rs builds it."""
    odom = Odometry()
    stamp(odom.header, "odom")
    odom.child_frame_id = "base_link"
    odom.pose.pose.position.x, odom.pose.pose.position.y = 1.5, -2.25
    # Unit quaternions of exact decimals, so that both languages hold the same bits.
    odom.pose.pose.orientation.z, odom.pose.pose.orientation.w = 0.6, 0.8
    odom.pose.covariance = [0.01 * (i + 1) if i % 7 == 0 else 0.0 for i in range(36)]
    twist(odom.twist.twist, 0.3, -0.2)
    odom.twist.covariance = [1e-3 if i % 7 == 0 else 0.0 for i in range(36)]

    scan = LaserScan()
    stamp(scan.header, "base_scan")
    scan.angle_min = 0.0
    scan.angle_increment = 2 * math.pi / 36
    scan.angle_max = scan.angle_increment * 35
    scan.time_increment = 0.0
    scan.scan_time = 0.05
    scan.range_min = 0.05
    scan.range_max = 3.5
    scan.ranges = [math.inf if i % 3 else 0.5 + 0.1 * i for i in range(36)]
    scan.intensities = []

    scan_i = LaserScan()
    stamp(scan_i.header, "laser")
    scan_i.angle_min = -1.5
    scan_i.angle_max = 1.5
    scan_i.angle_increment = 1.0
    scan_i.scan_time = 0.1
    scan_i.range_min = 0.1
    scan_i.range_max = 10.0
    scan_i.ranges = [1.0, 2.5, math.inf, 0.25]
    scan_i.intensities = [100.0, 50.0, 0.0, 7.5]

    cmd = Twist()
    twist(cmd, 0.22, 1.5)

    cmd_stamped = TwistStamped()
    stamp(cmd_stamped.header, "base_link")
    twist(cmd_stamped.twist, -0.1, -0.75)

    pose = PoseStamped()
    stamp(pose.header, "map")
    pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = 3.0, 4.0, 0.0
    pose.pose.orientation.z, pose.pose.orientation.w = -0.28, 0.96
    return {
        "odom": (Odometry, odom),
        "scan": (LaserScan, scan),
        "scan_intensities": (LaserScan, scan_i),
        "cmd_vel": (Twist, cmd),
        "cmd_vel_stamped": (TwistStamped, cmd_stamped),
        "pose": (PoseStamped, pose),
    }


def qos_profiles():
    """QoS of each publisher: rclpy's default, sensor data's, a latched one, keep-all
    with a deadline and a lifespan, and a manual liveliness lease."""
    return {
        "odom": QoSProfile(depth=10),
        "scan": QoSProfile(
            depth=5,
            reliability=ReliabilityPolicy.BEST_EFFORT,
            history=HistoryPolicy.KEEP_LAST,
        ),
        "scan_intensities": QoSProfile(
            depth=1,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL,
        ),
        "cmd_vel": QoSProfile(depth=10),
        "cmd_vel_stamped": QoSProfile(
            history=HistoryPolicy.KEEP_ALL,
            depth=0,
            deadline=Duration(seconds=1, nanoseconds=500000000),
            lifespan=Duration(seconds=2),
        ),
        "pose": QoSProfile(depth=7, durability=DurabilityPolicy.VOLATILE),
    }


def main():
    out_path = sys.argv[1]
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("listen/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    tokens, samples = set(), []
    session = zenoh.open(conf)
    session.liveliness().declare_subscriber(
        "@ros2_lv/**", lambda s: tokens.add(str(s.key_expr)), history=True
    )
    session.declare_subscriber(
        "**",
        lambda s: samples.append(
            {
                "key": str(s.key_expr),
                "payload": s.payload.to_bytes().hex(),
                "attachment": None if s.attachment is None else s.attachment.to_bytes().hex(),
            }
        ),
    )

    rmw_conf = tempfile.NamedTemporaryFile("w", suffix=".json5", delete=False)
    # rmw_zenoh keeps a transient-local publisher's history (rosout's) in a publication
    # cache, which needs zenoh's timestamping.
    rmw_conf.write(json.dumps({"mode": "peer", "connect": {"endpoints": [endpoint]},
                               "scouting": {"multicast": {"enabled": False}},
                               "timestamping": {"enabled": True}}))
    rmw_conf.close()
    atexit.register(os.unlink, rmw_conf.name)  # rmw_zenoh reads it by name
    os.environ["ZENOH_SESSION_CONFIG_URI"] = rmw_conf.name

    os.environ.setdefault("ZENOH_ROUTER_CHECK_ATTEMPTS", "-1")
    rclpy.init()
    node = rclpy.create_node(NODE, namespace=NS, start_parameter_services=False)
    qos = qos_profiles()
    msgs = messages()
    pubs = {t: node.create_publisher(ty, t, qos[t]) for t, (ty, _) in msgs.items()}
    subs = [
        node.create_subscription(Twist, "cmd_vel_in", lambda m: None, 10),
        node.create_subscription(
            LaserScan, "scan_in", lambda m: None,
            QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT),
        ),
    ]
    time.sleep(1.5)  # the declarations reach the listener
    for _ in range(REPEAT):
        for t, (_, m) in msgs.items():
            pubs[t].publish(m)
        time.sleep(0.1)
    deadline = time.time() + 5
    want = len(msgs) * REPEAT
    mine = lambda: [s for s in samples if f"/golden/" in "/" + s["key"]]
    while time.time() < deadline and len(mine()) < want:
        time.sleep(0.1)
    got = mine()
    lv = sorted(t for t in tokens if "/%golden/" in t)
    result = {
        "about": "Written by tools/ros2-real/capture.py from a real rmw_zenoh_cpp; "
                 "checked by crates/ros2/src/golden.rs.",
        "rmw_zenoh_cpp": os.environ.get("FLUIDSWARM_RMW_ZENOH_VERSION", "unknown"),
        "ros_distro_wheels": os.environ.get("FLUIDSWARM_ROS_WHEELS", "unknown"),
        "namespace": NS,
        "node": NODE,
        "stamp": list(STAMP),
        "tokens": lv,
        "samples": sorted(got, key=lambda s: s["key"]),
    }
    for t in subs:
        node.destroy_subscription(t)
    node.destroy_node()
    rclpy.shutdown()
    session.close()
    with open(out_path, "w") as f:
        json.dump(result, f, indent=1)
        f.write("\n")
    print(f"capture: {len(lv)} tokens, {len(got)} of {want} samples -> {out_path}")
    kinds = {t.split("/")[5] for t in lv if len(t.split("/")) > 5}
    if len(got) < want or not {"NN", "MP", "MS"} <= kinds:
        print(f"capture: incomplete (token kinds {sorted(kinds)})", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    code = main()
    sys.stdout.flush()
    sys.stderr.flush()
    # zenoh's and rmw_zenoh's threads can hold the interpreter's exit; all is written.
    os._exit(code)
