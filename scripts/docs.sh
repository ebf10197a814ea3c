#!/usr/bin/env bash
# Renders the diagrams in docs/ from their text sources (graphviz `dot`, installed by setup.sh).
#   scripts/docs.sh           regenerate docs/*.svg
#   scripts/docs.sh --check   exit 1 when an SVG is older than its source's rendering
set -euo pipefail
cd "$(dirname "$0")/.."
status=0
for dot_file in docs/*.dot; do
  svg="${dot_file%.dot}.svg"
  if [ "${1:-}" = "--check" ]; then
    if ! diff -q <(dot -Tsvg "$dot_file") "$svg" > /dev/null; then
      echo "docs.sh: $svg is not the rendering of $dot_file (run scripts/docs.sh)" >&2
      status=1
    fi
  else
    dot -Tsvg "$dot_file" -o "$svg"
    echo "docs.sh: wrote $svg"
  fi
done
exit $status
