#!/usr/bin/env python3
"""rclpy on a real rmw_zenoh_cpp against `world-sim --ros2`, for tools/ros2-real/check.

Usage: world_check.py MODE NS OUT.json [SECONDS]
  drive  in NS: read the graph, odom, scan and pose; publish zero Twists for 3 s, then
         v = -0.3 m/s for 4 s, then zero (the world starts once every body has a
         controller)
  hold   in NS: publish zero Twists and record odom (the body must not move)
  spoof  in NS (another body's): publish v = +0.5 m/s Twists with credentials that
         are not NS's (the ACL must drop them: the body must not move from them)
  send   in NS: subscribe to nothing (an rmw_zenoh of the older attachment aborts on
         the first sample it receives from a newer peer); zero Twists for 2 s, then
         v = -0.2 m/s for 2 s, then zero

The zenoh session's credentials come from ZENOH_SESSION_CONFIG_URI (a run's
`access/robots/robot-<id>.json5`). Writes OUT.json; exit 0 when the mode ran its
course, 3 when a package is missing.
"""

import json
import os
import math
import sys
import threading
import time

try:
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from geometry_msgs.msg import PoseStamped, Twist
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import LaserScan
except ImportError as e:
    print(f"world_check: {e}: run inside tools/ros2-real/check's environment", file=sys.stderr)
    sys.exit(3)


def yaw(q):
    return math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))


def main():
    mode, ns, out_path = sys.argv[1], sys.argv[2], sys.argv[3]
    seconds = float(sys.argv[4]) if len(sys.argv) > 4 else 20.0
    rclpy.init()
    node = rclpy.create_node(f"fluidswarm_check_{mode}", namespace=ns)
    lock = threading.Lock()
    odom, scans, poses, infos = [], [], [], []
    t0 = time.time()

    def on_odom(msg, info):
        # Two parameters: rclpy hands over the MessageInfo, which rmw_zenoh fills from
        # the sample's attachment.
        with lock:
            p = msg.pose.pose
            odom.append([time.time() - t0, p.position.x, p.position.y, yaw(p.orientation),
                         msg.header.frame_id, msg.child_frame_id])
            infos.append([info["publication_sequence_number"], info["source_timestamp"]])

    def on_scan(msg):
        with lock:
            if not scans:
                scans.append({
                    "n": len(msg.ranges),
                    "angle_min": msg.angle_min,
                    "angle_increment": msg.angle_increment,
                    "range_max": msg.range_max,
                    "ranges": [r if math.isfinite(r) else None for r in msg.ranges],
                    "frame": msg.header.frame_id,
                })
            else:
                scans[0]["count"] = scans[0].get("count", 1) + 1

    def on_pose(msg):
        with lock:
            poses.append([msg.pose.position.x, msg.pose.position.y, msg.header.frame_id])

    if mode != "send":
        node.create_subscription(Odometry, "odom", on_odom, 10)
        node.create_subscription(
            LaserScan, "scan", on_scan,
            QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT),
        )
        node.create_subscription(PoseStamped, "pose", on_pose, 10)
    cmd = node.create_publisher(Twist, "cmd_vel", 10)
    stop = threading.Event()
    spin = threading.Thread(target=lambda: [rclpy.spin_once(node, timeout_sec=0.05)
                                            for _ in iter(stop.is_set, True)], daemon=True)
    spin.start()

    graph = {}

    def read_graph():
        topics = dict(node.get_topic_names_and_types())
        graph["topics"] = {k: v for k, v in topics.items() if k.startswith(ns + "/")}
        graph["other_topics"] = sorted(k for k in topics if not k.startswith(ns + "/"))
        graph["nodes"] = [list(n) for n in node.get_node_names_and_namespaces()]
        graph["odom_publishers"] = [
            {"node": i.node_name, "namespace": i.node_namespace,
             "gid": bytes(i.endpoint_gid).hex(),
             "reliability": str(i.qos_profile.reliability), "depth": i.qos_profile.depth}
            for i in node.get_publishers_info_by_topic(f"{ns}/odom")
        ]
        graph["cmd_vel_subscriptions"] = [
            {"node": i.node_name, "namespace": i.node_namespace}
            for i in node.get_subscriptions_info_by_topic(f"{ns}/cmd_vel")
        ]

    def send(v, w=0.0):
        m = Twist()
        m.linear.x, m.angular.z = v, w
        cmd.publish(m)

    phases = []
    start = time.time()
    while time.time() - start < seconds:
        t = time.time() - start
        if mode == "drive":
            v = -0.3 if 3.0 <= t < 7.0 else 0.0
        elif mode == "spoof":
            v = 0.5
        elif mode == "send":
            v = -0.2 if 2.0 <= t < 4.0 else 0.0
        else:
            v = 0.0
        send(v)
        if mode == "drive" and "topics" not in graph and t >= 2.5:
            read_graph()  # the world's tokens have had 2.5 s to arrive
        if not phases or phases[-1][1] != v:
            phases.append([round(time.time() - t0, 3), v])
        time.sleep(0.05)
    send(0.0)
    time.sleep(0.3)
    stop.set()
    spin.join(timeout=2)
    with lock:
        result = {
            "mode": mode,
            "ns": ns,
            "graph": graph,
            "odom": odom,
            "infos": infos,
            "scan": scans[0] if scans else None,
            "poses": poses[:3] + poses[-3:],
            "pose_count": len(poses),
            "phases": phases,
        }
    with open(out_path, "w") as f:
        json.dump(result, f)
    node.destroy_node()
    rclpy.shutdown()
    return 0


if __name__ == "__main__":
    code = main()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)  # zenoh's threads can hold the interpreter's exit
