#!/usr/bin/env bash
# Builds Paintbrush (Release) and runs the benchmark and evaluation suites, then writes their
# figures, the machine and the commit to docs/performance.md (and prints the same Markdown).
# Unit tests are built but not run (scripts/test.sh).
#   scripts/bench.sh                 build in build/, results in build/bench/results.jsonl
#   scripts/bench.sh --quick         without the semantics evaluation (a few minutes of street walk)
#   BUILD_DIR=build-x scripts/bench.sh   another build folder
#   PERFORMANCE_MD=- scripts/bench.sh    print only, leave docs/performance.md as it is
# Each suite's last stdout line ({"suite": ..., "metrics": {...}}) goes into results.jsonl, in the
# order of SUITES below; progress goes to stderr. Timings depend on the load: it is recorded too.
set -euo pipefail

cd "$(dirname "$0")/.."
BUILD_DIR=${BUILD_DIR:-build}
PERFORMANCE_MD=${PERFORMANCE_MD:-docs/performance.md}
QUICK=0
[ "${1:-}" = "--quick" ] && QUICK=1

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
[ "$QUICK" = 1 ] || SUITES+=("paintbrush-eval semantics")

# Build logs go to stderr, so that stdout is the table alone (scripts/bench.sh > figures.md).
scripts/setup.sh >&2
# Tuned for this machine's CPU (PAINTBRUSH_NATIVE): the raycast suite is faster with its vector
# instructions (fusion is unchanged), and the figures are this machine's anyway. Binaries to ship
# are built without it (the option is off by default).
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

# The report. The programs print flat JSON of a fixed shape, so sed can take it apart.
report() {
  local commit cpu memory
  commit=$(git rev-parse --short HEAD 2>/dev/null || echo unknown)
  if [ -n "$(git status --porcelain --untracked-files=no 2>/dev/null)" ]; then
    commit="$commit (with uncommitted changes)"
  fi
  cpu=$(sed -n 's/^model name[[:space:]]*: //p' /proc/cpuinfo | head -n 1)
  memory=$(awk '/MemTotal/ { printf "%.0f GiB", $2 / 1048576 }' /proc/meminfo)
  echo "# Performance"
  echo
  echo "Written by \`scripts/bench.sh\` on $(date -u '+%Y-%m-%d %H:%M UTC'); do not edit by hand."
  echo
  echo "| | |"
  echo "|---|---|"
  echo "| commit | $commit |"
  echo "| machine | $(nproc) cores ($cpu), $memory, $(uname -sr) |"
  local cache="$BUILD_DIR/CMakeCache.txt" compiler
  compiler=$("$(sed -n 's/^CMAKE_CXX_COMPILER:[A-Z]*=//p' "$cache")" --version | head -n 1)
  echo "| build | $(sed -n 's/^CMAKE_BUILD_TYPE:[A-Z]*=//p' "$cache"), $compiler$(sed -n 's/^PAINTBRUSH_NATIVE:BOOL=ON$/, -march=native/p' "$cache") |"
  echo "| load average before / after | ${load_before##*load average: } / ${load_after##*load average: } |"
  echo
  echo "Timings vary with the virtual machine's speed, which drifts by 10-20 % within a day: compare"
  echo "two commits by alternating their binaries, not against this page. What each suite runs and"
  echo "what its metrics mean: [evaluation.md](evaluation.md)."
  local i=0 line program suite metrics pair name value
  while IFS= read -r line; do
    read -r program suite <<< "${SUITES[$i]}"
    i=$((i + 1))
    echo
    echo "## \`${program#paintbrush-} $suite\`"
    echo
    echo "| metric | value |"
    echo "|---|---|"
    metrics=$(sed -E 's/.*"metrics": \{(.*)\}\}$/\1/' <<< "$line")
    IFS=',' read -r -a pairs <<< "$metrics"
    for pair in "${pairs[@]}"; do
      name=$(sed -E 's/^ *"([^"]*)": *(.*)$/\1/' <<< "$pair")
      value=$(sed -E 's/^ *"([^"]*)": *(.*)$/\2/' <<< "$pair")
      echo "| $name | $value |"
    done
  done < "$results"
  echo
  echo "## JSON lines"
  echo
  echo '```'
  cat "$results"
  echo '```'
}

if [ "$PERFORMANCE_MD" = "-" ]; then
  report
else
  report | tee "$PERFORMANCE_MD"
  echo "bench.sh: wrote $PERFORMANCE_MD; results in $results" >&2
fi
