#!/usr/bin/env bash
# The stack for a real stand (no simulator): tiltcal_tumble and
# tiltcal_correct, each with its file in params/, on the stand's topics.
# Runs until Ctrl-C or SIGTERM, then stops every node it started.
#
#   launch_scripts/stand_stack.sh --imu TOPIC [--reference TOPIC]
#       --calibration FILE [--journal DIR] [--namespace /NS]
#
# --imu: the stand's sensor_msgs/Imu topic; --reference: its
# tiltcal_msgs/StandReference topic (optional); --calibration: the
# calibration file the corrector starts with and a refit replaces.
# DDS stays on 127.0.0.1 unless ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET is set
# (a rig across machines). ROS_DOMAIN_ID default 42.
set -euo pipefail
source "$(dirname "$0")/common.sh"
IMU="" REF="" CAL="" JOURNAL="$ROOT/out/stand_stack/sessions" NS=""
while [ $# -gt 0 ]; do
    case "$1" in
        --imu) IMU="$2"; shift 2 ;;
        --reference) REF="$2"; shift 2 ;;
        --calibration) CAL="$2"; shift 2 ;;
        --journal) JOURNAL="$2"; shift 2 ;;
        --namespace) NS="$2"; shift 2 ;;
        -h|--help) sed -n '2,15p' "$0"; exit 0 ;;
        *) echo "stand_stack: unknown argument $1 (see --help)" >&2; exit 2 ;;
    esac
done
if [ -z "$IMU" ] || [ -z "$CAL" ]; then
    echo "stand_stack: --imu and --calibration are required (see --help)" >&2
    exit 2
fi
LOGS="$(dirname "$JOURNAL")"
mkdir -p "$LOGS"
: >"$LOGS/pids"
REMAP=(-r "imu/data_raw:=$IMU")
[ -n "$REF" ] && REMAP+=(-r "turntable/reference:=$REF")
[ -n "$NS" ] && REMAP+=(-r "__ns:=$NS")
trap 'stop_all; exit 0' INT TERM
trap stop_all EXIT
echo "launch: domain $ROS_DOMAIN_ID, discovery range $ROS_AUTOMATIC_DISCOVERY_RANGE, logs in $LOGS"
start tiltcal_tumble "$LOGS" "${REMAP[@]}" -p "journal_dir:=$JOURNAL" -p "calibration_file:=$CAL"
start tiltcal_correct "$LOGS" "${REMAP[@]}" -p "calibration_file:=$CAL"
echo "launch: all running; Ctrl-C stops them"
while true; do
    for pid in "${PIDS[@]}"; do
        if ! kill -0 "$pid" 2>/dev/null; then echo "launch: pid $pid exited; stopping the rest" >&2; exit 1; fi
    done
    sleep 0.5
done
