#!/usr/bin/env python3
"""fluidswarm-ros2's wire format checked by software nobody here wrote.

Run by crates/ros2/tests/python_cdr.rs with one directory argument, which holds what the
crate wrote:

- <type>.cdr (e.g. geometry_msgs.msg.Twist.cdr): a CDR payload of the golden message
  the Rust test built; decoded here with rosbags' Jazzy type store and checked field by
  field;
- hashes.txt: "<type> <RIHS01 hash>" lines the crate computed, compared with rosbags'
  hash_rihs01;
- attachment.bin: an rmw_zenoh attachment, compared with what zenoh's own serializer
  (eclipse-zenoh, zenoh.ext.z_serialize) writes for the same values.

It then writes py.<type>.cdr payloads (and py.be.geometry_msgs.msg.Twist.cdr, big
endian) that the Rust test decodes and checks. Exit status 0: all checks passed; 1: a
check failed; 3: a package is missing (the message names the pip command).
"""

import math
import sys
from pathlib import Path

try:
    import numpy as np
    from rosbags.typesys import Stores, get_typestore
except ImportError as e:
    print(f"ros2_cdr: {e}: python3 -m pip install 'rosbags==0.11.0'", file=sys.stderr)
    sys.exit(3)
try:
    import zenoh.ext as zext
except ImportError as e:
    print(f"ros2_cdr: {e}: python3 -m pip install 'eclipse-zenoh==1.10.2'", file=sys.stderr)
    sys.exit(3)

TS = get_typestore(Stores.ROS2_JAZZY)
CHECKS = 0


def expect(what, got, want):
    global CHECKS
    CHECKS += 1
    if got != want:
        raise AssertionError(f"{what}: got {got!r}, want {want!r}")


def f32(v):
    """The float a float32 field holds for the literal v."""
    return float(np.float32(v))


def T(name):
    return TS.types[name]


def header(sec, nanosec, frame):
    return T("std_msgs/msg/Header")(
        stamp=T("builtin_interfaces/msg/Time")(sec=sec, nanosec=nanosec), frame_id=frame
    )


def vec3(x, y, z):
    return T("geometry_msgs/msg/Vector3")(x=x, y=y, z=z)


def quat(x, y, z, w):
    return T("geometry_msgs/msg/Quaternion")(x=x, y=y, z=z, w=w)


def point(x, y, z):
    return T("geometry_msgs/msg/Point")(x=x, y=y, z=z)


def twist(lin, ang):
    return T("geometry_msgs/msg/Twist")(linear=vec3(*lin), angular=vec3(*ang))


def check_header(what, h, sec, nanosec, frame):
    expect(f"{what}.stamp.sec", h.stamp.sec, sec)
    expect(f"{what}.stamp.nanosec", h.stamp.nanosec, nanosec)
    expect(f"{what}.frame_id", h.frame_id, frame)


def xyz(v):
    return (v.x, v.y, v.z)


def xyzw(q):
    return (q.x, q.y, q.z, q.w)


def read(d, name):
    data = (d / f"{name.replace('/', '.')}.cdr").read_bytes()
    expect(f"{name} encapsulation", data[:4], b"\x00\x01\x00\x00")
    return TS.deserialize_cdr(data, name)


def write(d, name, msg, little_endian=True, prefix="py."):
    data = bytes(TS.serialize_cdr(msg, name, little_endian=little_endian))
    (d / f"{prefix}{name.replace('/', '.')}.cdr").write_bytes(data)


def check_ours(d):
    """(a) The golden messages of python_cdr.rs, decoded by rosbags."""
    m = read(d, "geometry_msgs/msg/Twist")
    expect("Twist.linear", xyz(m.linear), (0.5, -0.25, 0.0))
    expect("Twist.angular", xyz(m.angular), (0.0, 0.0, 1.25))

    m = read(d, "geometry_msgs/msg/TwistStamped")
    check_header("TwistStamped.header", m.header, 17, 250_000_000, "base_link")
    expect("TwistStamped.twist.angular", xyz(m.twist.angular), (0.0, 0.0, 1.25))

    m = read(d, "geometry_msgs/msg/PoseStamped")
    check_header("PoseStamped.header", m.header, 3, 4, "map")
    expect("PoseStamped.position", xyz(m.pose.position), (1.5, -2.0, 0.0))
    expect("PoseStamped.orientation", xyzw(m.pose.orientation), (0.0, 0.0, 0.6, 0.8))

    m = read(d, "nav_msgs/msg/Odometry")
    check_header("Odometry.header", m.header, 5, 6, "odom")
    expect("Odometry.child_frame_id", m.child_frame_id, "base_link")
    expect("Odometry.position", xyz(m.pose.pose.position), (1.0, 2.0, 0.0))
    expect("Odometry.orientation", xyzw(m.pose.pose.orientation), (0.0, 0.0, 0.6, 0.8))
    expect("Odometry.pose.covariance", [float(v) for v in m.pose.covariance],
           [i * 0.5 for i in range(36)])
    expect("Odometry.twist.linear", xyz(m.twist.twist.linear), (0.3, 0.0, 0.0))
    expect("Odometry.twist.angular", xyz(m.twist.twist.angular), (0.0, 0.0, -0.2))
    cov = [0.0] * 36
    cov[0], cov[35] = 0.01, 0.02
    expect("Odometry.twist.covariance", [float(v) for v in m.twist.covariance], cov)

    m = read(d, "sensor_msgs/msg/LaserScan")
    check_header("LaserScan.header", m.header, 7, 8, "base_scan")
    for field, v in [("angle_min", -1.5), ("angle_max", 1.5), ("angle_increment", 0.75),
                     ("time_increment", 0.001), ("scan_time", 0.1), ("range_min", 0.12),
                     ("range_max", 3.5)]:
        expect(f"LaserScan.{field}", f32(getattr(m, field)), f32(v))
    r = [float(v) for v in m.ranges]
    expect("LaserScan.ranges count", len(r), 5)
    expect("LaserScan.ranges finite", [r[0], r[3], r[4]], [1.0, f32(0.05), 2.5])
    expect("LaserScan.ranges[1] NaN", math.isnan(r[1]), True)
    expect("LaserScan.ranges[2] inf", r[2], math.inf)
    expect("LaserScan.intensities", [float(v) for v in m.intensities],
           [100.0, 0.0, 0.0, 5.0, 42.0])

    m = read(d, "tf2_msgs/msg/TFMessage")
    expect("TFMessage count", len(m.transforms), 2)
    a, b = m.transforms
    check_header("TFMessage[0].header", a.header, 9, 10, "odom")
    expect("TFMessage[0].child", a.child_frame_id, "base_link")
    expect("TFMessage[0].translation", xyz(a.transform.translation), (1.0, 2.0, 0.0))
    expect("TFMessage[0].rotation", xyzw(a.transform.rotation), (0.0, 0.0, 0.6, 0.8))
    check_header("TFMessage[1].header", b.header, 9, 10, "base_link")
    expect("TFMessage[1].child", b.child_frame_id, "base_scan")
    expect("TFMessage[1].translation", xyz(b.transform.translation), (0.1, 0.0, 0.2))
    expect("TFMessage[1].rotation", xyzw(b.transform.rotation), (0.0, 0.0, 0.0, 1.0))


def check_hashes(d):
    lines = (d / "hashes.txt").read_text().split("\n")
    pairs = [ln.split(" ") for ln in lines if ln]
    expect("hash count", len(pairs), 6)
    for name, ours in pairs:
        expect(f"{name} RIHS01", ours, TS.hash_rihs01(name))


def check_attachment(d):
    """rmw_zenoh's AttachmentData: int64 seq, int64 timestamp, uint8[16] gid, through
    zenoh-ext's serializer (a byte string is length-prefixed like an array)."""
    ours = (d / "attachment.bin").read_bytes()
    gid = bytes(range(0xA0, 0xB0))
    theirs = zext.z_serialize((zext.Int64(7), zext.Int64(1_734_000_000_123_456_789), gid))
    expect("attachment bytes", ours, theirs.to_bytes())
    seq, ts, g = zext.z_deserialize(tuple[zext.Int64, zext.Int64, bytes], theirs)
    expect("attachment values", (int(seq), int(ts), g), (7, 1_734_000_000_123_456_789, gid))


def write_theirs(d):
    """(b) Messages built and serialised by rosbags, for the Rust decoder."""
    write(d, "geometry_msgs/msg/Twist", twist((-1.0, 0.5, 0.0), (0.0, 0.0, -0.75)))
    write(d, "geometry_msgs/msg/Twist", twist((-1.0, 0.5, 0.0), (0.0, 0.0, -0.75)),
          little_endian=False, prefix="py.be.")
    write(d, "geometry_msgs/msg/TwistStamped", T("geometry_msgs/msg/TwistStamped")(
        header=header(42, 999_999_999, "robot_7/base_link"),
        twist=twist((0.2, 0.0, 0.0), (0.0, 0.0, 0.1))))
    write(d, "geometry_msgs/msg/PoseStamped", T("geometry_msgs/msg/PoseStamped")(
        header=header(1, 2, "map"),
        pose=T("geometry_msgs/msg/Pose")(position=point(-3.0, 4.0, 0.5),
                                         orientation=quat(0.0, 0.0, -0.6, 0.8))))
    pc = np.arange(36, dtype=np.float64) * -1.0
    tc = np.zeros(36, dtype=np.float64)
    tc[7] = 3.0
    write(d, "nav_msgs/msg/Odometry", T("nav_msgs/msg/Odometry")(
        header=header(11, 12, "odom"), child_frame_id="base_footprint",
        pose=T("geometry_msgs/msg/PoseWithCovariance")(
            pose=T("geometry_msgs/msg/Pose")(position=point(2.0, -1.0, 0.0),
                                             orientation=quat(0.0, 0.0, 0.8, 0.6)),
            covariance=pc),
        twist=T("geometry_msgs/msg/TwistWithCovariance")(
            twist=twist((0.4, 0.05, 0.0), (0.0, 0.0, 0.3)), covariance=tc)))
    write(d, "sensor_msgs/msg/LaserScan", T("sensor_msgs/msg/LaserScan")(
        header=header(13, 14, "laser"), angle_min=-3.0, angle_max=3.0,
        angle_increment=1.5, time_increment=0.0, scan_time=0.2, range_min=0.1,
        range_max=12.0,
        ranges=np.array([0.5, np.nan, np.inf, 11.5, 12.5], dtype=np.float32),
        intensities=np.array([], dtype=np.float32)))
    write(d, "tf2_msgs/msg/TFMessage", T("tf2_msgs/msg/TFMessage")(transforms=[
        T("geometry_msgs/msg/TransformStamped")(
            header=header(15, 16, "world"), child_frame_id="robot_7/odom",
            transform=T("geometry_msgs/msg/Transform")(
                translation=vec3(10.0, -5.0, 0.0), rotation=quat(0.0, 0.0, 0.0, 1.0)))]))


def main():
    d = Path(sys.argv[1])
    check_ours(d)
    check_hashes(d)
    check_attachment(d)
    write_theirs(d)
    print(f"ros2_cdr: {CHECKS} checks passed; wrote rosbags payloads to {d}")


if __name__ == "__main__":
    main()
