#!/usr/bin/env bash
# Runs clang-tidy (checks in .clang-tidy) on the C++ files changed against a base, or on the tree.
#   scripts/tidy.sh           files changed since the merge base with origin/main (else main; else
#                             HEAD~1), plus uncommitted changes
#   scripts/tidy.sh BASE      files changed since BASE (a commit, branch or tag)
#   scripts/tidy.sh --all     every translation unit of the build
# A changed header is checked through the .cc of the same name, when the build has one.
# Needs a configured build with its generated headers: BUILD_DIR (default build) holding
# compile_commands.json and build/proto/*.pb.h (scripts/test.sh makes both). Runs on JOBS (default
# 2) cores; findings go to stdout with a count per check at the end; exit 1 when there are any.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
build_dir=${BUILD_DIR:-build}
jobs=${JOBS:-2}
clang_tidy=${CLANG_TIDY:-clang-tidy}
database="$build_dir/compile_commands.json"
if [[ ! -f "$database" ]]; then
  echo "tidy.sh: no $database (configure a build first: cmake -S . -B $build_dir -G Ninja)" >&2
  exit 2
fi
if ! command -v "$clang_tidy" > /dev/null; then
  echo "tidy.sh: $clang_tidy not found (scripts/setup.sh installs it)" >&2
  exit 2
fi

# The translation units of the database, as paths relative to the root.
mapfile -t units < <(python3 -c '
import json, os, sys
root = sys.argv[2]
for entry in json.load(open(sys.argv[1])):
    path = os.path.relpath(os.path.join(entry["directory"], entry["file"]), root)
    if not path.startswith(".."):
        print(path)' "$database" "$root" | grep -v -E '^build' | sort -u)

changed_files() {
  local base=$1
  git diff --name-only --diff-filter=d "$base" -- '*.cc' '*.h'
  git ls-files --others --exclude-standard -- '*.cc' '*.h'
}

if [[ "${1:-}" == "--all" ]]; then
  files=("${units[@]}")
else
  base=${1:-}
  if [[ -z "$base" ]]; then
    for candidate in origin/main main; do
      if git rev-parse -q --verify "$candidate^{commit}" > /dev/null &&
        base=$(git merge-base HEAD "$candidate") && [[ "$base" != "$(git rev-parse HEAD)" ]]; then
        break
      fi
      base=""
    done
    base=${base:-HEAD~1}
  fi
  # Each changed file, or for a header the unit of the same stem, when the build compiles it.
  files=()
  while IFS= read -r file; do
    unit=$file
    [[ $file == *.h ]] && unit=${file%.h}.cc
    if printf '%s\n' "${units[@]}" | grep -qxF "$unit"; then files+=("$unit"); fi
  done < <(changed_files "$base" | sort -u)
  mapfile -t files < <(printf '%s\n' "${files[@]}" | sed '/^$/d' | sort -u)
  echo "tidy.sh: ${#files[@]} changed translation unit(s) against $(git rev-parse --short "$base")" >&2
fi
if [[ ${#files[@]} -eq 0 ]]; then
  echo "tidy.sh: nothing to check."
  exit 0
fi

# The database holds GCC's flags; clang does not know some warnings (-Wlogical-op, ...).
log=$(mktemp)
trap 'rm -f "$log"' EXIT
printf '%s\0' "${files[@]}" |
  xargs -0 -P "$jobs" -n 1 "$clang_tidy" -p "$build_dir" --quiet \
    --extra-arg=-Wno-unknown-warning-option > "$log" 2> /dev/null || true

cat "$log"
# A finding in a header is reported by every unit that includes it: count each once.
unique=$(grep -E ': (warning|error): .*\[[a-z0-9.,-]+\]$' "$log" | sort -u || true)
findings=$(sed '/^$/d' <<< "$unique" | wc -l)
echo
echo "tidy.sh: $findings finding(s) in ${#files[@]} translation unit(s); per check:"
grep -o -E '\[[a-z0-9.,-]+\]$' <<< "$unique" | sort | uniq -c | sort -rn || true
[[ "$findings" -eq 0 ]]
