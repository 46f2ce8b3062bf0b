#!/usr/bin/env bash
# Run a swarm by hand, without swarm-launch: world-sim plus N robot-node processes on one
# loopback zenoh endpoint. What swarm-launch does, spelt out in shell (docs/deployment.md).
#
#   launch/scripts/run-by-hand.sh                # 20 robots of launch/scenarios/spread.toml
#   N=5 RUN=small OUT=runs/small launch/scripts/run-by-hand.sh
#
# Environment (all optional):
#   SCENARIO      scenario file               (launch/scenarios/spread.toml)
#   N             robots to start, ids 0..N-1 (the scenario's robots.count)
#   RUN           run name, the key prefix    (by-hand)
#   OUT           run directory               (runs/by-hand)
#   HOST, PORT    world-sim's endpoint        (127.0.0.1, 7447)
#   READY_TIMEOUT seconds to wait for world-sim's port   (30)
#   GRACE         seconds robots get to leave after world-sim ended (5)
#   NO_BUILD=1    skip `cargo build`
#   RUST_LOG      log filter of every process (default: info, zenoh at warn)
# Logs: $OUT/logs/world-sim.log and $OUT/logs/robot-<id>.log.
# Every process this script started is gone when it exits, also on Ctrl-C or an error.
set -euo pipefail

cd "$(dirname "${BASH_SOURCE[0]}")/../.."

SCENARIO=${SCENARIO:-launch/scenarios/spread.toml}
RUN=${RUN:-by-hand}
OUT=${OUT:-runs/by-hand}
HOST=${HOST:-127.0.0.1}
PORT=${PORT:-7447}
READY_TIMEOUT=${READY_TIMEOUT:-30}
GRACE=${GRACE:-5}
BIN=target/release
ENDPOINT="tcp/$HOST:$PORT"

say() { echo "run-by-hand: $*" >&2; }
die() {
    say "$*"
    exit 1
}

[[ -f $SCENARIO ]] || die "no scenario file $SCENARIO"
if [[ -z ${N:-} ]]; then
    # robots.count of the scenario: the `count =` line inside its [robots] table.
    N=$(awk '/^\[/ { t = $0 } t == "[robots]" && $1 == "count" { print $3; exit }' "$SCENARIO")
    [[ $N =~ ^[0-9]+$ ]] || die "cannot read robots.count from $SCENARIO; set N"
fi

# --- every child we start, and how they all go away ------------------------------------
pids=()
cleanup() {
    local status=$?
    trap - EXIT INT TERM
    local alive=()
    for p in "${pids[@]}"; do
        kill -0 "$p" 2>/dev/null && alive+=("$p")
    done
    if ((${#alive[@]})); then
        say "stopping ${#alive[@]} process(es)"
        kill -TERM "${alive[@]}" 2>/dev/null || true
        # SIGTERM: world-sim and robot-node shut down cleanly; give them 3 s, then SIGKILL.
        for _ in $(seq 30); do
            local left=()
            for p in "${alive[@]}"; do
                kill -0 "$p" 2>/dev/null && left+=("$p")
            done
            ((${#left[@]})) || break
            sleep 0.1
        done
        kill -KILL "${alive[@]}" 2>/dev/null || true
    fi
    wait 2>/dev/null || true
    exit "$status"
}
trap cleanup EXIT
trap 'exit 130' INT
trap 'exit 143' TERM

port_open() { (exec 3<>"/dev/tcp/$HOST/$PORT") 2>/dev/null; }

# --- build ---------------------------------------------------------------------------
if [[ -z ${NO_BUILD:-} ]]; then
    say "building world-sim and robot-node (release)"
    cargo build --release -p world-sim -p robot-node
fi

# --- world-sim -----------------------------------------------------------------------
port_open && die "$HOST:$PORT already accepts connections: another bus is running there (set PORT)"
mkdir -p "$OUT/logs"
: >"$OUT/logs/world-sim.log"
say "world-sim: $SCENARIO, run $RUN, $N robots, listening on $ENDPOINT, writing $OUT"
"$BIN/world-sim" --scenario "$SCENARIO" --out "$OUT" --run "$RUN" --expect "$N" \
    --listen "$ENDPOINT" --log-file "$OUT/logs/world-sim.log" &
world=$!
pids+=("$world")

deadline=$((SECONDS + READY_TIMEOUT))
until port_open; do
    kill -0 "$world" 2>/dev/null || die "world-sim exited before listening; see $OUT/logs/world-sim.log"
    ((SECONDS < deadline)) || die "world-sim not listening on $HOST:$PORT after ${READY_TIMEOUT}s"
    sleep 0.1
done
# The port answered; make sure it was ours (a world-sim that lost the port exits at once).
sleep 0.2
kill -0 "$world" 2>/dev/null || die "world-sim exited; see $OUT/logs/world-sim.log"

# --- robots --------------------------------------------------------------------------
say "starting $N robot-node processes"
for ((i = 0; i < N; i++)); do
    : >"$OUT/logs/robot-$i.log"
    # No --spawn: each robot asks for the scenario's spawn position of its id.
    "$BIN/robot-node" --id "$i" --scenario "$SCENARIO" --run "$RUN" \
        --connect "$ENDPOINT" --log-file "$OUT/logs/robot-$i.log" &
    pids+=("$!")
done

# --- the run -------------------------------------------------------------------------
status=0
wait "$world" || status=$?
if ((status != 0)); then
    die "world-sim failed (exit $status); see $OUT/logs/world-sim.log"
fi
# world-sim published world/end: every robot leaves on it. Wait for them, then the trap
# stops whoever is still there.
deadline=$((SECONDS + GRACE))
for p in "${pids[@]:1}"; do
    while kill -0 "$p" 2>/dev/null && ((SECONDS < deadline)); do
        sleep 0.1
    done
done
say "done: $OUT/metrics.csv, $OUT/summary.json"
