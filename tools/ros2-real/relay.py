#!/usr/bin/env python3
"""One ROS 2 base played by rclpy on a real rmw_zenoh_cpp, for tools/ros2-real/check.

Usage: relay.py ID WORLD_CONFIG FIELD_CONFIG SECONDS

The base's body lives in `world-sim --ros2` (namespace /robot_ID, reached with the run's
credentials for robot ID: WORLD_CONFIG); its driver is an rclpy node on the field's
router (namespace /base_ID, FIELD_CONFIG), where `robot-node --ros2 --namespace
/base_ID` drives it as it would a real base. The node forwards what the body's sensors
give (Odometry, LaserScan) and what robot-node commands (Twist), message by message,
decoded and encoded again by rclpy: both sides of robot-node's traffic and of the
world's are then rmw_zenoh_cpp's own. Two rclpy contexts, one zenoh session each.
Exit 0 after SECONDS or on SIGTERM; 3 when a package is missing.
"""

import os
import signal
import sys
import threading
import time

try:
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import LaserScan
except ImportError as e:
    print(f"relay: {e}: run inside tools/ros2-real/check's environment", file=sys.stderr)
    sys.exit(3)

SCAN_QOS = QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT)


def context(config):
    # rmw_zenoh_cpp reads its session's configuration when a context starts.
    os.environ["ZENOH_SESSION_CONFIG_URI"] = config
    ctx = Context()
    rclpy.init(context=ctx)
    return ctx


def main():
    rid, world_conf, field_conf, seconds = sys.argv[1], sys.argv[2], sys.argv[3], float(sys.argv[4])
    wctx, fctx = context(world_conf), context(field_conf)
    world = rclpy.create_node(f"fluidswarm_relay_{rid}", namespace=f"/robot_{rid}", context=wctx)
    field = rclpy.create_node(f"fluidswarm_base_{rid}", namespace=f"/base_{rid}", context=fctx)
    counts = {"odom": 0, "scan": 0, "cmd_vel": 0}

    odom_out = field.create_publisher(Odometry, "odom", 10)
    scan_out = field.create_publisher(LaserScan, "scan", SCAN_QOS)
    cmd_out = world.create_publisher(Twist, "cmd_vel", 10)

    def fwd(name, pub):
        def cb(msg):
            counts[name] += 1
            pub.publish(msg)
        return cb

    world.create_subscription(Odometry, "odom", fwd("odom", odom_out), 10)
    world.create_subscription(LaserScan, "scan", fwd("scan", scan_out), SCAN_QOS)
    field.create_subscription(Twist, "cmd_vel", fwd("cmd_vel", cmd_out), 10)
    # Until robot-node commands, the body holds still (and the world sees a controller).
    cmd_out.publish(Twist())

    stop = threading.Event()
    threads = []
    for node, ctx in ((world, wctx), (field, fctx)):
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        t = threading.Thread(target=lambda ex=ex: [ex.spin_once(timeout_sec=0.05)
                                                   for _ in iter(stop.is_set, True)], daemon=True)
        t.start()
        threads.append(t)
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    stop.wait(seconds)
    stop.set()
    for t in threads:
        t.join(timeout=2)
    print(f"relay {rid}: forwarded {counts}", flush=True)
    world.destroy_node()
    field.destroy_node()
    rclpy.shutdown(context=wctx)
    rclpy.shutdown(context=fctx)
    return 0


if __name__ == "__main__":
    code = main()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)  # zenoh's threads can hold the interpreter's exit
