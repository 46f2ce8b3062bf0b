#!/usr/bin/env python3
"""Judges what tools/ros2-real/check recorded. Usage: judge.py world|robots|old OUT_DIR.

Every band is written here before the run; each check prints PASS or FAIL with the
value it measured, and the exit status is 1 when any failed.
"""

import json
import math
import sys
import time
from pathlib import Path

failed = []


def check(name, ok, measured):
    print(f"{'PASS' if ok else 'FAIL'} {name}: {measured}")
    if not ok:
        failed.append(name)


def load(out, name):
    p = out / f"{name}.json"
    if not p.exists():
        log = (out / f"{name}.log").read_text(errors="replace") if (out / f"{name}.log").exists() else ""
        print(f"FAIL {name}: no result; its log ends:\n{log[-2000:]}")
        failed.append(name)
        return None
    return json.loads(p.read_text())


def x_at(odom, t):
    """Body x at process time t (the last odometry at or before t)."""
    before = [o for o in odom if o[0] <= t]
    return before[-1][1] if before else None


def world(out):
    drive, hold, spoof = load(out, "drive"), load(out, "hold"), load(out, "spoof")
    if not drive or not hold:
        return
    g = drive["graph"]
    want = {
        "/robot_0/odom": "nav_msgs/msg/Odometry",
        "/robot_0/scan": "sensor_msgs/msg/LaserScan",
        "/robot_0/tf": "tf2_msgs/msg/TFMessage",
        "/robot_0/pose": "geometry_msgs/msg/PoseStamped",
        "/robot_0/cmd_vel": "geometry_msgs/msg/Twist",
    }
    topics = g.get("topics", {})
    check("graph: world-sim's topics and types seen by rclpy",
          all(want[t] in topics.get(t, []) for t in want), topics)
    check("graph: node fluidswarm_world in /robot_0",
          ["fluidswarm_world", "/robot_0"] in g.get("nodes", []), g.get("nodes"))
    pubs = g.get("odom_publishers", [])
    check("graph: /robot_0/odom published by fluidswarm_world, with a gid",
          any(p["node"] == "fluidswarm_world" and p["gid"].strip("0") for p in pubs), pubs)
    subs = g.get("cmd_vel_subscriptions", [])
    check("graph: fluidswarm_world subscribes /robot_0/cmd_vel",
          any(s["node"] == "fluidswarm_world" for s in subs), subs)
    check("control: robot 0's credentials show no other namespace's topics",
          "other_topics" in g and not any(t.startswith("/robot_1/") for t in g["other_topics"]),
          g.get("other_topics"))

    odom = drive["odom"]
    check("odom: at least 100 messages in 14 s", len(odom) >= 100, len(odom))
    if odom:
        first = odom[0]
        check("odom: the start pose (2, 5, 0) in odom -> base_link",
              abs(first[1] - 2.0) < 1e-6 and abs(first[2] - 5.0) < 1e-6 and abs(first[3]) < 1e-6
              and first[4:] == ["odom", "base_link"], first)
    infos = drive["infos"]
    seqs = [i[0] for i in infos]
    check("attachment: rmw_zenoh reads our sequence numbers, +1 each",
          len(seqs) > 10 and all(b == a + 1 for a, b in zip(seqs, seqs[1:])),
          f"{len(seqs)} from {seqs[:1]} to {seqs[-1:]}")
    now_ns = time.time() * 1e9
    ts = [i[1] for i in infos]
    check("attachment: source timestamps within 120 s of now",
          bool(ts) and all(abs(now_ns - t) < 120e9 for t in ts), f"{len(ts)} stamps")
    s = drive["scan"]
    check("scan: 36 beams to 1.5 m, beam 0 on robot 1's disc at 0.5 m, beam 18 no return",
          s is not None and s["n"] == 36 and abs(s["range_max"] - 1.5) < 1e-6
          and abs(s["ranges"][0] - 0.5) < 1e-3 and s["ranges"][18] is None
          and s.get("count", 1) >= 20,
          None if s is None else {k: s[k] for k in ("n", "range_max", "frame")}
          | {"beam0": s["ranges"][0], "beam18": s["ranges"][18], "count": s.get("count", 1)})
    check("pose: PoseStamped in odom", drive["pose_count"] >= 100
          and all(p[2] == "odom" for p in drive["poses"]), drive["pose_count"])

    # Steering: zero for 3 s while robot 1's credentials push +0.5 m/s on /robot_0
    # (refused by the ACL), then -0.3 m/s for 4 s.
    phases = drive["phases"]
    back = next((p[0] for p in phases if p[1] < 0), None)
    stop = next((p[0] for p in phases if back and p[0] > back and p[1] == 0), None)
    if back is None or stop is None or not odom:
        check("steer: the drive phases ran", False, phases)
        return
    quiet = (x_at(odom, back - 2.0), x_at(odom, back))
    check("control: robot 1's credentials on /robot_0/cmd_vel move nothing (|dx| < 0.01 m)",
          None not in quiet and abs(quiet[1] - quiet[0]) < 0.01,
          f"x {quiet}, spoofer sent {spoof and spoof['phases']}")
    moved = x_at(odom, stop + 0.5) - x_at(odom, back)
    check("steer: 4 s of -0.3 m/s on /robot_0/cmd_vel moves body 0 back by 0.8-1.3 m",
          -1.3 <= moved <= -0.8, f"dx {moved:.3f} m")
    h = hold["odom"]
    still = max((abs(o[1] - h[0][1]) + abs(o[2] - h[0][2]) for o in h), default=math.inf)
    check("control: body 1 (zero Twists) does not move (< 0.01 m)",
          len(h) >= 100 and still < 0.01, f"{len(h)} odom, moved {still:.4f} m")


def metrics(path):
    import csv
    with open(path) as f:
        rows = list(csv.DictReader(f))
    return rows


def robots(out):
    """The bands of docs/field.md, "Native and ROS 2 runs agree within these bands"."""
    native, ros2 = out / "native" / "metrics.csv", out / "ros2" / "metrics.csv"
    for p in (native, ros2):
        if not p.exists():
            check(f"{p.parent.name}: metrics.csv written", False, "missing")
            return
    n, r = metrics(native), metrics(ros2)
    check("both runs wrote metrics over 20 s", len(n) >= 30 and len(r) >= 30, (len(n), len(r)))
    for name, rows in (("native", n), ("ros2", r)):
        a, b = float(rows[0]["nearest_spacing"]), float(rows[-1]["nearest_spacing"])
        check(f"control: the {name} run spreads (nearest_spacing at the end >= 2 x at t = 0)",
              b >= 2 * a, f"{a:.3f} -> {b:.3f} m")
    for col in ("nearest_spacing", "coverage_m2"):
        ratio = float(r[-1][col]) / float(n[-1][col])
        check(f"{col}, ROS 2 / native, in [0.9, 1.1]", 0.9 <= ratio <= 1.1,
              f"{float(r[-1][col]):.3f} / {float(n[-1][col]):.3f} = {ratio:.3f}")
    relays = sorted(out.glob("relay-*.log"))
    forwarded = [l for p in relays for l in p.read_text(errors="replace").splitlines()
                 if l.startswith("relay ")]
    print(f"     {len(relays)} bases; " + "; ".join(forwarded[:3]))


def old(out):
    log = (out / "world-sim-old.log").read_text(errors="replace")
    named = [l for l in log.splitlines() if "rmw_zenoh_cpp ≥ 0.6" in l]
    check("old peer: world-sim names it with the versions that work",
          any("/robot_0" in l for l in named), [l[l.find("old rmw"):][:160] + " …" for l in named])
    for node in ("fluidswarm_check_send", "fluidswarm_check_hold"):
        check(f"old peer: {node} named once", sum(f"`{node}`" in l for l in named) == 1,
              sum(f"`{node}`" in l for l in named))
    check("control: the new peer in /robot_1 is not named",
          not any("/robot_1" in l for l in named), f"{len(named)} named, none in /robot_1")
    rc = out / "old-send0.rc"
    check("old peer: its Twist-only node ran to its end",
          not rc.exists(), rc.read_text().strip() if rc.exists() else "rc 0")
    # Its Twists (the labelled attachment) were read: 2 s of -0.2 m/s moved body 0 back.
    poses = out / "old-run" / "poses.csv"
    xs = [float(r.split(",")[2]) for r in poses.read_text().splitlines()[1:]
          if r.split(",")[1] == "0"] if poses.exists() else []
    dx = xs[-1] - xs[0] if xs else math.nan
    check("old peer: its Twists drive body 0 (2 s of -0.2 m/s: back 0.2-0.45 m)",
          -0.45 <= dx <= -0.2, f"dx {dx:.3f} m")
    summary = out / "old-run" / "summary.json"
    rejected = json.loads(summary.read_text()).get("rejected") if summary.exists() else None
    check("old peer: none of its commands refused", rejected == {}, rejected)
    sub = out / "old-sub0.rc"
    if sub.exists():
        print(f"     note: an old node subscribing to /robot_0/odom exited with {sub.read_text().strip()}")


if __name__ == "__main__":
    what, out = sys.argv[1], Path(sys.argv[2])
    {"world": world, "robots": robots, "old": old}[what](out)
    sys.exit(1 if failed else 0)
