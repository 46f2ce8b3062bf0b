"""A run's console and viewer roles, seen from the eclipse-zenoh Python client.

Usage: roles.py ACCESS_DIR RUN
Loads ACCESS_DIR/console.json5 and ACCESS_DIR/viewer.json5 with zenoh.Config.from_file,
as docs/operator.md shows, and prints one JSON line of what each could do.
"""
import json
import sys
import time

import zenoh


def command(session, run, cmd):
    for reply in session.get(f"fluidswarm/{run}/ccl/command", payload=json.dumps(cmd), timeout=3.0):
        if reply.ok is not None:
            return json.loads(reply.ok.payload.to_string())
    return None


def telemetry(session, run, seconds):
    got = []
    sub = session.declare_subscriber(f"fluidswarm/{run}/telemetry/**", lambda s: got.append(str(s.key_expr)))
    time.sleep(seconds)
    sub.undeclare()
    return len(got)


def main():
    access, run = sys.argv[1], sys.argv[2]
    out = {}
    for role in ("console", "viewer"):
        conf = zenoh.Config.from_file(f"{access}/{role}.json5")
        with zenoh.open(conf) as session:
            out[role] = {
                "status": command(session, run, {"cmd": "status"}),
                "set": command(session, run, {"cmd": "set", "param": "gas_constant", "value": 0.5}),
                "telemetry": telemetry(session, run, 1.5),
            }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
