#!/usr/bin/env bash
# Creates repo-root/.venv with cyclonedds==11.0.1 for the Cyclone DDS test peer,
# and the independent bag readers and writer: Foxglove's mcap and
# mcap-ros2-support, and rosbags (a pure Python rosbag2 reader).
# Idempotent: re-running only installs what is missing.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
VENV="${VENV:-$ROOT/.venv}"
CYCLONEDDS_VERSION="11.0.1"
PY="$VENV/bin/python"

if [ ! -x "$PY" ]; then
    echo "setup_venv: creating virtualenv at $VENV"
    python3 -m venv "$VENV" || { echo "setup_venv: python3 -m venv failed (apt-get install python3-venv?)" >&2; exit 1; }
else
    echo "setup_venv: virtualenv already exists at $VENV"
fi

# install WHAT IMPORTS SPEC...: pip-installs the SPECs (name==version) unless
# each is at its version and IMPORTS import.
install() {
    local what="$1" imports="$2"
    shift 2
    local missing=() spec have
    for spec in "$@"; do
        have="$("$PY" -c "import importlib.metadata as m; print(m.version('${spec%%==*}'))" 2>/dev/null || true)"
        [ "$have" = "${spec##*==}" ] || missing+=("$spec")
    done
    if [ ${#missing[@]} -eq 0 ] && "$PY" -c "import $imports" 2>/dev/null; then
        echo "setup_venv: $what already installed"
        return
    fi
    echo "setup_venv: installing $*"
    "$PY" -m pip install --disable-pip-version-check -q "$@"
    "$PY" -c "import $imports" \
        || { echo "setup_venv: $what import failed after install" >&2; exit 1; }
}

install "cyclonedds" "cyclonedds.domain, cyclonedds.idl" "cyclonedds==$CYCLONEDDS_VERSION"
install "the bag readers" "mcap, mcap_ros2, rosbags.rosbag2" \
    "mcap==1.6.0" "mcap-ros2-support==0.6.0" "rosbags==0.11.9"
echo "setup_venv: ok ($PY)"
