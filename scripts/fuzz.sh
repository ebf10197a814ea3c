#!/usr/bin/env bash
# Builds the libFuzzer targets (tests/fuzz/) with clang, AddressSanitizer and
# UndefinedBehaviorSanitizer in build-fuzz/, and runs each for N inputs (default 100000) from its
# seed corpus (tests/fuzz/corpus/TARGET, copied so that the repository's stays small; the seeds of
# fuzz_server, fuzz_envelope and fuzz_manifest come from build-fuzz/bin/fuzz_seed_corpus).
# fuzz_server, the slowest, runs its N inputs as FUZZ_SERVER_PARTS processes (default 2).
#   scripts/fuzz.sh [N] [TARGET...]
# Prints one line per target and, last, {"fuzz_inputs": ..., "fuzz_crashes": ...}; exits 1 when
# a target crashed (its reproducer is in build-fuzz/crashes/TARGET/) or ran fewer than N inputs.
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

# Runs one part of a target (its share of the inputs, in a process of its own); its outcome goes
# to build-fuzz/TARGET.PART.result ("ok N" or "CRASH N").
run_part() {
  local target=$1 part=$2 part_runs=$3 corpus=build-fuzz/corpus/$1 artifacts=build-fuzz/crashes/$1/
  local log=build-fuzz/$1.$2.log status=ok
  if ! "build-fuzz/bin/$target" -runs="$part_runs" -max_len=65536 -timeout=10 -rss_limit_mb=2048 \
    -artifact_prefix="$artifacts" "$corpus" > "$log" 2>&1; then
    status=CRASH
  fi
  echo "$status $(grep -oE 'Done [0-9]+ runs' "$log" | grep -oE '[0-9]+' || echo 0)" \
    > "build-fuzz/$target.$part.result"
}

# How many processes share a target's inputs: fuzz_server (a MapServer and a small map per input)
# is about as slow as all the others together, so its inputs are split over both cores. The parts
# fuzz the same corpus folder (libFuzzer reloads it every second, so each part sees what the
# other found); every input still runs in a fresh MapServer, and a reproducer replays alone
# (build-fuzz/bin/TARGET FILE).
parts_of() {
  if [[ $1 == fuzz_server ]]; then echo "${FUZZ_SERVER_PARTS:-2}"; else echo 1; fi
}

# The slowest targets (inputs per second, slowest first) start first, so that the two slots end
# together instead of one slow target running alone at the end.
slow_first=(fuzz_server fuzz_manifest fuzz_pcap)
run_order=()
for target in "${slow_first[@]}"; do
  [[ " ${targets[*]} " == *" $target "* ]] && run_order+=("$target")
done
for target in "${targets[@]}"; do
  [[ " ${slow_first[*]} " == *" $target "* ]] || run_order+=("$target")
done

# The parts run FUZZ_JOBS at a time (default: one per core), each on one core.
jobs=${FUZZ_JOBS:-$(nproc)}
running=0
for target in "${run_order[@]}"; do
  mkdir -p "build-fuzz/corpus/$target" "build-fuzz/crashes/$target"
  cp -n tests/fuzz/corpus/"$target"/* "build-fuzz/corpus/$target"/ 2> /dev/null || true
  rm -f "build-fuzz/$target".*.result
  parts=$(parts_of "$target")
  for ((part = 1; part <= parts; ++part)); do
    # The first part takes what does not divide evenly.
    part_runs=$((runs / parts + (part == 1 ? runs % parts : 0)))
    run_part "$target" "$part" "$part_runs" &
    running=$((running + 1))
    if ((running >= jobs)); then
      wait -n || true
      running=$((running - 1))
    fi
  done
done
wait

inputs=0
crashes=0
short=0
for target in "${targets[@]}"; do
  status=ok
  target_runs=0
  for ((part = 1; part <= $(parts_of "$target"); ++part)); do
    read -r part_status part_runs < "build-fuzz/$target.$part.result" ||
      { part_status=CRASH part_runs=0; }
    [[ $part_status == ok ]] || status=CRASH
    target_runs=$((target_runs + part_runs))
  done
  [[ $status == ok ]] || crashes=$((crashes + 1))
  if [[ $status == ok ]] && ((target_runs < runs)); then
    status="SHORT (fewer than $runs)"
    short=$((short + 1))
  fi
  inputs=$((inputs + target_runs))
  echo "$target: $status, $target_runs inputs (logs build-fuzz/$target.*.log)"
done
# The last line, also kept for paintbrush-eval --suite hostile.
echo "{\"fuzz_inputs\": $inputs, \"fuzz_crashes\": $crashes}" | tee build-fuzz/fuzz_summary.json
[[ $crashes -eq 0 && $short -eq 0 ]]
