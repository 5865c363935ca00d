#!/usr/bin/env bash
# Installs what the tests need, every time it is missing: Debian's Fast DDS
# (libfastrtps-dev, fastddsgen, g++) for the Fast DDS peer, iproute2 and
# tcpdump for the cross-host test (network namespaces), and a venv with
# the cyclonedds Python package for the Cyclone DDS peer. Idempotent.
set -euo pipefail
cd "$(dirname "$0")/.."

need=()
for p in libfastrtps-dev fastddsgen g++ iproute2 tcpdump; do
    dpkg -s "$p" >/dev/null 2>&1 || need+=("$p")
done
if [ ${#need[@]} -gt 0 ]; then
    sudo=""
    [ "$(id -u)" -ne 0 ] && sudo=sudo
    echo "tests/setup.sh: installing ${need[*]}"
    $sudo apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq "${need[@]}"
else
    echo "tests/setup.sh: Debian packages present"
fi
bash tests/peers/setup_venv.sh
