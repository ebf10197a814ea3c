#!/usr/bin/env bash
# Builds the libFuzzer targets (tests/fuzz/) with clang, AddressSanitizer and
# UndefinedBehaviorSanitizer in build-fuzz/, and runs each for N inputs (default 100000) from its
# seed corpus (tests/fuzz/corpus/TARGET, copied so that the repository's stays small; the seeds of
# fuzz_server, fuzz_envelope and fuzz_manifest come from build-fuzz/bin/fuzz_seed_corpus).
#   scripts/fuzz.sh [N] [TARGET...]
# Prints one line per target and, last, {"fuzz_inputs": ..., "fuzz_crashes": ...}; exits 1 when
# a target crashed (its reproducer is in build-fuzz/crashes/TARGET/).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."

runs=${1:-100000}
shift || true
targets=("$@")
if [[ ${#targets[@]} -eq 0 ]]; then
  targets=(fuzz_frame fuzz_command fuzz_class_name fuzz_options fuzz_server fuzz_envelope fuzz_pcap
    fuzz_manifest)
fi

CC=clang CXX=clang++ cmake -S . -B build-fuzz -G Ninja -DCMAKE_BUILD_TYPE=Release \
  -DPAINTBRUSH_FUZZ=ON -DPAINTBRUSH_SANITIZE=address,undefined -DPAINTBRUSH_BUILD_TESTS=OFF \
  > /dev/null
cmake --build build-fuzz -j 2 --target "${targets[@]}"

# Runs one target; its outcome goes to build-fuzz/TARGET.result ("ok N" or "CRASH N").
run_target() {
  local target=$1 corpus=build-fuzz/corpus/$1 artifacts=build-fuzz/crashes/$1/
  local log=build-fuzz/$1.log status=ok
  mkdir -p "$corpus" "$artifacts"
  cp -n tests/fuzz/corpus/"$target"/* "$corpus"/ 2> /dev/null || true
  if ! "build-fuzz/bin/$target" -runs="$runs" -max_len=65536 -timeout=10 -rss_limit_mb=2048 \
    -artifact_prefix="$artifacts" "$corpus" > "$log" 2>&1; then
    status=CRASH
  fi
  echo "$status $(grep -oE 'Done [0-9]+ runs' "$log" | grep -oE '[0-9]+' || echo 0)" \
    > "build-fuzz/$target.result"
}

# The targets run FUZZ_JOBS at a time (default: one per core), each on one core.
jobs=${FUZZ_JOBS:-$(nproc)}
running=0
for target in "${targets[@]}"; do
  rm -f "build-fuzz/$target.result"
  run_target "$target" &
  running=$((running + 1))
  if ((running >= jobs)); then
    wait -n || true
    running=$((running - 1))
  fi
done
wait

inputs=0
crashes=0
for target in "${targets[@]}"; do
  read -r status done_runs < "build-fuzz/$target.result" || { status=CRASH done_runs=0; }
  [[ $status == ok ]] || crashes=$((crashes + 1))
  inputs=$((inputs + done_runs))
  echo "$target: $status, $done_runs inputs (log build-fuzz/$target.log)"
done
# The last line, also kept for paintbrush-eval --suite hostile.
echo "{\"fuzz_inputs\": $inputs, \"fuzz_crashes\": $crashes}" | tee build-fuzz/fuzz_summary.json
[[ $crashes -eq 0 ]]
