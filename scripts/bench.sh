#!/usr/bin/env bash
# Builds Paintbrush (Release) and runs the benchmark and evaluation suites, then prints their
# figures as a Markdown table for the README. Unit tests are built but not run (scripts/test.sh).
#   scripts/bench.sh                 build in build/, results in build/bench/results.jsonl
#   BUILD_DIR=build-x scripts/bench.sh   another build folder
# Each suite's last stdout line ({"suite": ..., "metrics": {...}}) goes into results.jsonl, in the
# order of SUITES below; progress goes to stderr. Timings depend on the load: it is printed too.
set -euo pipefail

cd "$(dirname "$0")/.."
BUILD_DIR=${BUILD_DIR:-build}

# program suite: the runs, in the order of results.jsonl.
SUITES=(
  "paintbrush-bench fusion"
  "paintbrush-bench raycast"
  "paintbrush-eval fusion"
  "paintbrush-eval room"
  "paintbrush-bench sim"
  "paintbrush-bench raycast_street"
  "paintbrush-bench client"
  "paintbrush-bench semantics"
  "paintbrush-eval stereo"
  "paintbrush-eval vo"
  "paintbrush-eval laser"
)

# Build logs go to stderr, so that stdout is the table alone (scripts/bench.sh > figures.md).
scripts/setup.sh >&2
# Tuned for this machine's CPU (PAINTBRUSH_NATIVE): the raycast suite is faster with its vector
# instructions (fusion is unchanged), and the figures are this machine's anyway. Binaries to ship
# are built without it: the option is off by default, and scripts/test.sh turns it off again.
cmake -S . -B "$BUILD_DIR" -G Ninja -DCMAKE_BUILD_TYPE=Release -DPAINTBRUSH_NATIVE=ON >&2
cmake --build "$BUILD_DIR" >&2

out_dir="$BUILD_DIR/bench"
results="$out_dir/results.jsonl"
mkdir -p "$out_dir"
: > "$results"
load_before=$(uptime)
for run in "${SUITES[@]}"; do
  read -r program suite <<< "$run"
  echo "bench.sh: $program --suite $suite" >&2
  if ! output=$("$BUILD_DIR/bin/$program" --suite "$suite" --json); then
    echo "bench.sh: $program --suite $suite failed (see above)" >&2
    exit 1
  fi
  line=$(tail -n 1 <<< "$output")
  if [[ "$line" != "{\"suite\": \"$suite\", \"metrics\": {"*"}}" ]]; then
    echo "bench.sh: $program --suite $suite: last line is not its JSON result: $line" >&2
    exit 1
  fi
  echo "$line" >> "$results"
done
load_after=$(uptime)

# The table. The programs print flat JSON of a fixed shape, so sed can take it apart.
echo
echo "| suite | metric | value |"
echo "|---|---|---|"
i=0
while IFS= read -r line; do
  read -r program suite <<< "${SUITES[$i]}"
  i=$((i + 1))
  metrics=$(sed -E 's/.*"metrics": \{(.*)\}\}$/\1/' <<< "$line")
  IFS=',' read -r -a pairs <<< "$metrics"
  for pair in "${pairs[@]}"; do
    name=$(sed -E 's/^ *"([^"]*)": *(.*)$/\1/' <<< "$pair")
    value=$(sed -E 's/^ *"([^"]*)": *(.*)$/\2/' <<< "$pair")
    echo "| ${program#paintbrush-} $suite | $name | $value |"
  done
done < "$results"
echo
commit=$(git rev-parse --short HEAD 2>/dev/null || echo unknown)
cpu=$(sed -n 's/^model name[[:space:]]*: //p' /proc/cpuinfo | head -n 1)
echo "Commit $commit, $(nproc) cores ($cpu), Release."
echo "Load before: ${load_before##*load average: }; after: ${load_after##*load average: }."
echo "Results: $results"
