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

inputs=0
crashes=0
for target in "${targets[@]}"; do
  corpus=build-fuzz/corpus/$target
  artifacts=build-fuzz/crashes/$target/
  mkdir -p "$corpus" "$artifacts"
  cp -n tests/fuzz/corpus/"$target"/* "$corpus"/ 2> /dev/null || true
  log=build-fuzz/$target.log
  if "build-fuzz/bin/$target" -runs="$runs" -max_len=65536 -timeout=10 -rss_limit_mb=2048 \
      -artifact_prefix="$artifacts" "$corpus" > "$log" 2>&1; then
    status=ok
  else
    status=CRASH
    crashes=$((crashes + 1))
  fi
  done_runs=$(grep -oE 'Done [0-9]+ runs' "$log" | grep -oE '[0-9]+' || echo 0)
  inputs=$((inputs + done_runs))
  echo "$target: $status, $done_runs inputs (log $log)"
done
# The last line, also kept for paintbrush-eval --suite hostile.
echo "{\"fuzz_inputs\": $inputs, \"fuzz_crashes\": $crashes}" | tee build-fuzz/fuzz_summary.json
[[ $crashes -eq 0 ]]
