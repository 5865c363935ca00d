#!/usr/bin/env bash
# Builds the Fast DDS peer (tests/peers/fastdds/peer.cpp) into
# target/fastdds-peer/: fastddsgen makes the type support from types.idl
# there (generated code never goes into the repository), g++ links it with
# Debian's Fast DDS 2.9 (apt-get install -y libfastrtps-dev fastddsgen g++).
# Idempotent: does nothing when the binary is newer than its sources.
# Prints the path of the binary last; exits non-zero on any failure.
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/../../.." && pwd)"
build="${FASTDDS_PEER_BUILD_DIR:-$root/target/fastdds-peer}"
bin="$build/peer"
sources=("$here/types.idl" "$here/peer.cpp" "$here/build.sh")

say() { echo "fastdds-peer: $*" >&2; }

mkdir -p "$build"
# One build at a time, also when several tests start it at once.
exec 9>"$build/.lock"
if ! flock -w 300 9; then
    say "another build holds $build/.lock for more than 300 s"
    exit 1
fi

fresh=1
if [[ -x "$bin" ]]; then
    for s in "${sources[@]}"; do
        if [[ "$s" -nt "$bin" ]]; then fresh=0; fi
    done
else
    fresh=0
fi
if [[ $fresh -eq 1 ]]; then
    say "up to date: $bin"
    echo "$bin"
    exit 0
fi

for tool in fastddsgen g++; do
    if ! command -v "$tool" >/dev/null; then
        say "$tool not found (apt-get install -y libfastrtps-dev fastddsgen g++)"
        exit 1
    fi
done
if [[ ! -f /usr/include/fastdds/dds/domain/DomainParticipant.hpp ]]; then
    say "Fast DDS headers not found (apt-get install -y libfastrtps-dev)"
    exit 1
fi

say "generating type support from $here/types.idl into $build/gen"
rm -rf "$build/gen" "$build/gen.tmp"
mkdir -p "$build/gen.tmp"
cp "$here/types.idl" "$build/types.idl"
(cd "$build" && fastddsgen -d gen.tmp -replace types.idl >&2)
mv "$build/gen.tmp" "$build/gen"

say "compiling $bin"
t0=$(date +%s)
g++ -std=c++17 -O1 -Wall -o "$bin.tmp" "$here/peer.cpp" "$build"/gen/*.cxx \
    -I"$build" -I"$build/gen" -lfastrtps -lfastcdr
mv "$bin.tmp" "$bin"
say "built $bin in $(( $(date +%s) - t0 )) s"
echo "$bin"
