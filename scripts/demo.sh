#!/usr/bin/env bash
# The main job on the built-in scene: a paintbrush-server and one paintbrush-client (glasses) talk
# Cyclone DDS over loopback for ~10 s; the last views are written as PNG files and the server's
# figures (frames fused, active voxels, memory, per-stage times) are printed.
# Usage: scripts/demo.sh [seconds]   (PAINTBRUSH_DEMO_DOMAIN picks the DDS domain, default 42)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
seconds="${1:-10}"
domain="${PAINTBRUSH_DEMO_DOMAIN:-42}"

scripts/setup.sh
cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release
cmake --build build --target paintbrush-server paintbrush-client

out="$root/build/demo"
rm -rf "$out"
mkdir -p "$out"
server_log="$out/server.log"
build/bin/paintbrush-server --domain "$domain" --stats-out "$out/server_stats.txt" >"$server_log" 2>&1 &
server_pid=$!
trap 'kill "$server_pid" 2>/dev/null || true' EXIT

echo "demo: server started (pid $server_pid, DDS domain $domain); client (simulated glasses) walks the street world for ${seconds} s"
build/bin/paintbrush-client --domain "$domain" --run-for "$seconds" --views-out "$out/views" \
  | tee "$out/client.log"
kill -TERM "$server_pid"
wait "$server_pid" || true
trap - EXIT

echo
echo "demo: what the server measured:"
cat "$server_log"
echo
echo "demo: last views (shaded colour, depth in mm, depth false-colour):"
ls -1 "$out"/views/*.png
echo "demo: full server statistics in $out/server_stats.txt"
