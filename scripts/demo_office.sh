#!/usr/bin/env bash
# The office demo: a paintbrush-server and a robot paintbrush-client talk Cyclone DDS over
# loopback. The robot drives the simulated office's loop with its VLP-16 (office_lidar), runs the
# people, chair and door detectors on every scan and sends the detections with its true pose; the
# server merges them into the map's object layer and publishes it. The robot then asks the layer
# ("nearest door", "objects of class chair within 3 m"), reads it back from the objects stream,
# prints it as a table and draws it over the office's ground truth, top down:
# build/demo/office/object_layer.png (filled discs: the layer; rings: the truth).
# Usage: scripts/demo_office.sh [scans]   (default 1000 = one loop of the office, ~45 s of driving here;
# PAINTBRUSH_OFFICE_DOMAIN picks the DDS domain, default 43; PAINTBRUSH_DEMO_BUILT=1 skips setup and
# build, as scripts/demo.sh has done them)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
scans="${1:-1000}"
domain="${PAINTBRUSH_OFFICE_DOMAIN:-43}"

if [[ -z "${PAINTBRUSH_DEMO_BUILT:-}" ]]; then
  scripts/setup.sh
  cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release -DPAINTBRUSH_NATIVE=ON  # as scripts/test.sh
  cmake --build build --target paintbrush-server paintbrush-client
fi

out="$root/build/demo/office"
rm -rf "$out"
mkdir -p "$out"
build/bin/paintbrush-server --domain "$domain" --stats-out "$out/server_stats.txt" \
  >"$out/server.log" 2>&1 &
server_pid=$!
trap 'kill "$server_pid" 2>/dev/null || true' EXIT

echo "demo: server started (pid $server_pid, DDS domain $domain); the robot drives the office for $scans scans"
# 25 scans a second: within the server's admission of detection messages (30 a second).
build/bin/paintbrush-client --domain "$domain" --role robot --source office_lidar \
  --client-id robot-1 --session-id office --frames "$scans" --rate 25 --layer-out "$out" \
  --command "nearest door; objects of class chair within 3 m" | tee "$out/robot.log"
kill -TERM "$server_pid"
wait "$server_pid" || true
trap - EXIT

echo
echo "demo: the object layer is in $out/object_layer.txt, drawn over the office's truth in $out/object_layer.png"
echo "demo: full server statistics in $out/server_stats.txt"
