#!/usr/bin/env bash
# The main job on the built-in street: a paintbrush-server and two pairs of simulated glasses talk
# Cyclone DDS over loopback. The helper's glasses run the full glasses pipeline (laser tracker,
# stereo with the laser prior, visual odometry, strokes) in train mode and name each stroke's
# class as the helper would ("label tree"); then a second user's glasses walk on, switch the map
# to test mode and ask for label views. The last views of both are written as PNG files and the
# server's figures (frames fused, labels, per-stage times) are printed. Both users speak their
# mode commands: espeak-ng says them into a WAV file, the client recognises them (PocketSphinx,
# client/voice/) and sends the commands; each user's spoken cues (confirmations, the class under
# the laser dot, object cues) are written as a WAV file beside that user's views.
# Usage: scripts/demo.sh [--secure] [helper_frames]   (default 600 = 40 s of walk, ~2.5 min here;
# PAINTBRUSH_DEMO_DOMAIN picks the DDS domain, default 42). --secure runs it with DDS Security:
# deploy/security/make_security.sh makes a CA and identities for the server and both glasses under
# build/demo/security, and each process takes its profile through CYCLONEDDS_URI.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
secure=0
if [[ "${1:-}" == "--secure" ]]; then
  secure=1
  shift
fi
frames="${1:-600}"
domain="${PAINTBRUSH_DEMO_DOMAIN:-42}"

scripts/setup.sh
cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release -DPAINTBRUSH_NATIVE=ON  # as scripts/test.sh
cmake --build build --target paintbrush-server paintbrush-client

out="$root/build/demo"
rm -rf "$out"
mkdir -p "$out"
# as_device NAME: the DDS profile of NAME's identity (empty without --secure: the loopback profile).
as_device() { ((secure)) && echo "file://$out/security/$1.xml" || echo "${CYCLONEDDS_URI:-}"; }
if ((secure)); then
  deploy/security/make_security.sh "$out/security" server:server helper-glasses:mapper \
    user-glasses:mapper >/dev/null
  echo "demo: DDS Security on (identities, governance and permissions in $out/security)"
fi
server_log="$out/server.log"
CYCLONEDDS_URI="$(as_device server)" build/bin/paintbrush-server --domain "$domain" --stats-out "$out/server_stats.txt" >"$server_log" 2>&1 &
server_pid=$!
trap 'kill "$server_pid" 2>/dev/null || true' EXIT

# What the helper and the user say (pauses between commands, as a person leaves them).
espeak-ng -m -v en-us -w "$out/helper_says.wav" '<break time="500ms"/> train <break time="500ms"/>'
espeak-ng -m -v en-us -w "$out/user_says.wav" 'test <break time="1s"/> show labels'
mkdir -p "$out/views_helper" "$out/views_user"  # the spoken cues go beside the views

echo "demo: server started (pid $server_pid, DDS domain $domain); the helper's glasses walk the street for $frames frames, painting"
CYCLONEDDS_URI="$(as_device helper-glasses)" build/bin/paintbrush-client --domain "$domain" --client-id helper --session-id helper \
  --frames "$frames" --rate 0 --view-every 5 --voice "$out/helper_says.wav" \
  --speak-out "$out/views_helper/spoken_cues.wav" --label-strokes-from-truth --views-out "$out/views_helper" \
  | tee "$out/helper.log"
echo
echo "demo: the second user's glasses walk on in test mode, seeing the learnt labels"
CYCLONEDDS_URI="$(as_device user-glasses)" build/bin/paintbrush-client --domain "$domain" --client-id user --session-id user \
  --first-frame "$frames" --frames 60 --rate 0 --voice "$out/user_says.wav" \
  --speak-out "$out/views_user/spoken_cues.wav" --views-out "$out/views_user" | tee "$out/user.log"
kill -TERM "$server_pid"
wait "$server_pid" || true
trap - EXIT

echo
echo "demo: what the server measured:"
cat "$server_log"
echo
echo "demo: last views (helper: shaded colour with the brush cursor; user: class colours), depth in mm, depth false-colour:"
ls -1 "$out"/views_*/*.png
echo "demo: full server statistics in $out/server_stats.txt"
echo "demo: spoken cues beside the views: $out/views_helper/spoken_cues.wav, $out/views_user/spoken_cues.wav (listen: aplay FILE, play FILE or paplay FILE; docs/voice.md)"
PAINTBRUSH_DEMO_BUILT=1 scripts/demo_office.sh  # the office: a robot's detections become the map's object layer (build/demo/office/)
