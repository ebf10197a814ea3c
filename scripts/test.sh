#!/usr/bin/env bash
# Builds Paintbrush and runs every test: unit tests per module, loopback integration tests with
# real paintbrush-server and paintbrush-client processes over DDS, and scenario tests.
# Usage: scripts/test.sh [extra ctest arguments, e.g. -R Loopback]
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"

scripts/setup.sh
# ccache keys on paths relative to the folder above the clone, so a fresh clone in another folder
# (a CI checkout, a second worktree) hits the objects that an earlier build left in the cache.
export CCACHE_BASEDIR="${CCACHE_BASEDIR:-$(dirname "$root")}"
jobs="${PAINTBRUSH_JOBS:-$(nproc)}"
# Tuned for this machine (PAINTBRUSH_NATIVE=ON) by default, so that scripts/bench.sh and
# scripts/demo.sh reuse the same build; PAINTBRUSH_NATIVE=OFF tests the portable code, the CMake
# default, as CI does (both pass every test).
# PAINTBRUSH_WERROR=ON (as CI sets it) makes warnings in our code errors.
cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release \
  -DPAINTBRUSH_NATIVE="${PAINTBRUSH_NATIVE:-ON}" \
  -DPAINTBRUSH_WERROR="${PAINTBRUSH_WERROR:-OFF}"
cmake --build build -j "$jobs"

# Real recordings are read from $PAINTBRUSH_DATA (default ../shared/data); tests that need them
# skip with the path they looked at when it is missing.
export PAINTBRUSH_DATA="${PAINTBRUSH_DATA:-$root/../shared/data}"
cd build
# A test that fails is run once more, alone. If it then passes it is reported as flaky, with both
# outputs in the log above, and the run passes; a test that fails twice fails the run.
if ctest --output-on-failure -j "$jobs" --timeout 600 "$@"; then
  exit 0
fi
# The names of the tests the last ctest run failed.
failed_names() { sed 's/^[0-9]*://' Testing/Temporary/LastTestsFailed.log | tr '\n' ' ' || true; }
failed=$(failed_names)
echo "test.sh: failed in the full run: $failed; running them again, alone"
if ctest --output-on-failure --rerun-failed --timeout 600; then
  echo "test.sh: flaky (failed in the full run, passed alone): $failed"
  exit 0
fi
echo "test.sh: failed again alone: $(failed_names)"
exit 1
