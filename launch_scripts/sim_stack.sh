#!/usr/bin/env bash
# The stack on the simulated stand: tiltcal_sim, tiltcal_tumble and
# tiltcal_correct, each with its file in params/, DDS on 127.0.0.1.
# Runs until Ctrl-C or SIGTERM, then stops every node it started.
#
#   launch_scripts/sim_stack.sh [--work-dir DIR]
#
# Environment: ROS_DOMAIN_ID (default 42), BIN_DIR (default target/release,
# else target/debug). The corrector starts with params/example_calibration.yaml
# copied into the work dir; a refit through tiltcal_tumble replaces that copy
# and the corrector reloads it.
set -euo pipefail
source "$(dirname "$0")/common.sh"
WORK="$ROOT/out/sim_stack"
while [ $# -gt 0 ]; do
    case "$1" in
        --work-dir) WORK="$2"; shift 2 ;;
        -h|--help) sed -n '2,13p' "$0"; exit 0 ;;
        *) echo "sim_stack: unknown argument $1 (see --help)" >&2; exit 2 ;;
    esac
done
mkdir -p "$WORK"
: >"$WORK/pids"
[ -f "$WORK/calibration.yaml" ] || cp "$ROOT/params/example_calibration.yaml" "$WORK/calibration.yaml"
trap 'stop_all; exit 0' INT TERM
trap stop_all EXIT
echo "launch: domain $ROS_DOMAIN_ID on 127.0.0.1, work dir $WORK"
start tiltcal_sim "$WORK" -p "truth_file:=$WORK/truth.yaml"
start tiltcal_tumble "$WORK" -p "journal_dir:=$WORK/sessions" -p "calibration_file:=$WORK/calibration.yaml"
start tiltcal_correct "$WORK" -p "calibration_file:=$WORK/calibration.yaml"
echo "launch: all running; Ctrl-C stops them"
while true; do
    for pid in "${PIDS[@]}"; do
        if ! kill -0 "$pid" 2>/dev/null; then echo "launch: pid $pid exited; stopping the rest" >&2; exit 1; fi
    done
    sleep 0.5
done
