# Shared by the stack scripts: DDS on 127.0.0.1, start a node with its
# parameter file, stop every process we started (by PID) on exit.
# Sourced, not run.

# tiltcal's nodes stay on 127.0.0.1 unless told otherwise; say so explicitly.
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-42}"
export RUST_LOG="${RUST_LOG:-warn,rustdds::rtps::writer=error}"

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
PIDS=()

find_bin() {
    local name="$1"
    if [ -n "${BIN_DIR:-}" ]; then echo "$BIN_DIR/$name"; return; fi
    for d in "$ROOT/target/release" "$ROOT/target/debug"; do
        if [ -x "$d/$name" ]; then echo "$d/$name"; return; fi
    done
    echo "launch: $name is not built: run 'cargo build --release --bins' first" >&2
    exit 1
}

# start NAME LOGDIR ARGS...: starts a node, waits for its ready line.
start() {
    local name="$1" logdir="$2"; shift 2
    local bin; bin="$(find_bin "$name")"
    "$bin" --ros-args --params-file "$ROOT/params/$name.yaml" "$@" 2>"$logdir/$name.log" &
    local pid=$!
    PIDS+=("$pid")
    echo "$pid" >>"$logdir/pids"
    for _ in $(seq 1 200); do
        if grep -q "ready:" "$logdir/$name.log" 2>/dev/null; then
            echo "launch: $name running (pid $pid): $(grep -m1 'ready:' "$logdir/$name.log" | sed 's/.*ready: //')"
            return 0
        fi
        if ! kill -0 "$pid" 2>/dev/null; then
            echo "launch: $name exited at start; its log:" >&2
            cat "$logdir/$name.log" >&2
            exit 1
        fi
        sleep 0.1
    done
    echo "launch: $name not ready after 20 s (log $logdir/$name.log)" >&2
    exit 1
}

stop_all() {
    for pid in "${PIDS[@]}"; do kill -TERM "$pid" 2>/dev/null || true; done
    for pid in "${PIDS[@]}"; do
        for _ in $(seq 1 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
        kill -KILL "$pid" 2>/dev/null || true
    done
    PIDS=()
    echo "launch: stopped"
}
