#!/usr/bin/env bash
# Formats the tree's C++ files (.cc, .h) with the repo's .clang-format, or checks them (CI).
#   scripts/format.sh            rewrite every file that differs, in place
#   scripts/format.sh --check    change nothing: list the files that differ, exit 1 if there are any
#   scripts/format.sh [--check] FILE...   only these files
# Tracked and new (not ignored) files are covered, build folders are not. CLANG_FORMAT picks the
# binary (default clang-format; Debian 12 has version 14, the one the tree is formatted with).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."

check=false
if [[ "${1:-}" == "--check" ]]; then
  check=true
  shift
fi
clang_format=${CLANG_FORMAT:-clang-format}
if ! command -v "$clang_format" > /dev/null; then
  echo "format.sh: $clang_format not found (scripts/setup.sh installs it)" >&2
  exit 2
fi

if [[ $# -gt 0 ]]; then
  files=("$@")
else
  mapfile -t files < <(git ls-files --cached --others --exclude-standard -- '*.cc' '*.h')
fi

if ! $check; then
  printf '%s\0' "${files[@]}" | xargs -0 -r "$clang_format" -i
  exit 0
fi

# One clang-format for all files; it names each file that differs in its "code should be
# clang-formatted" errors.
mapfile -t differ < <(
  "$clang_format" --dry-run --Werror "${files[@]}" 2>&1 |
    sed -n -E 's/^(.*):[0-9]+:[0-9]+: error: code should be clang-formatted.*/\1/p' | sort -u)
if [[ ${#differ[@]} -gt 0 ]]; then
  echo "format.sh: ${#differ[@]} of ${#files[@]} file(s) differ from .clang-format" \
    "(fix with scripts/format.sh):" >&2
  printf '  %s\n' "${differ[@]}" >&2
  exit 1
fi
echo "format.sh: ${#files[@]} file(s) match .clang-format."
