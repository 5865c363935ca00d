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

have="$("$PY" -c 'import importlib.metadata as m; print(m.version("cyclonedds"))' 2>/dev/null || true)"
if [ "$have" = "$CYCLONEDDS_VERSION" ] && "$PY" -c 'import cyclonedds.domain, cyclonedds.idl' 2>/dev/null; then
    echo "setup_venv: cyclonedds $have already installed"
else
    echo "setup_venv: installing cyclonedds==$CYCLONEDDS_VERSION (found: ${have:-none})"
    "$PY" -m pip install --disable-pip-version-check -q "cyclonedds==$CYCLONEDDS_VERSION"
    "$PY" -c 'import cyclonedds.domain, cyclonedds.idl' \
        || { echo "setup_venv: cyclonedds import failed after install" >&2; exit 1; }
    echo "setup_venv: installed cyclonedds $("$PY" -c 'import importlib.metadata as m; print(m.version("cyclonedds"))')"
fi
BAG_PACKAGES=("mcap==1.6.0" "mcap-ros2-support==0.6.0" "rosbags==0.11.9")
if "$PY" -c 'import mcap, mcap_ros2, rosbags.rosbag2' 2>/dev/null; then
    echo "setup_venv: bag readers already installed"
else
    echo "setup_venv: installing ${BAG_PACKAGES[*]}"
    "$PY" -m pip install --disable-pip-version-check -q "${BAG_PACKAGES[@]}"
    "$PY" -c 'import mcap, mcap_ros2, rosbags.rosbag2' \
        || { echo "setup_venv: bag readers import failed after install" >&2; exit 1; }
fi
echo "setup_venv: ok ($PY)"
