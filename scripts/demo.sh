#!/usr/bin/env bash
# The main job on the built-in street: a paintbrush-server and two pairs of simulated glasses talk
# Cyclone DDS over loopback, at the same time, in one shared session. The helper's glasses run the
# full glasses pipeline (laser tracker, stereo with the laser prior, visual odometry, strokes) in
# train mode and name each stroke's class as the helper would ("label tree"). The visually
# impaired user walks the same street a few metres behind as a pose-only member: her glasses run
# their own pipeline (stereo for her own visual odometry, which drifts, the laser for pointing) and
# send only poses, laser dots, keyframes for her relative pose and commands; her views come back in
# highlight + depth-to-brightness mode (the class under her dot highlighted, near is bright). When
# both are done the helper walks on in test mode and asks for label views. The last views of both
# users, a strip of the user's views before and after a re-estimation of her relative pose, and
# the server's figures (frames fused, labels, per-stage times, her alignment history) are written.
# The helper speaks the mode commands: espeak-ng says them into a WAV file, the client recognises
# them (PocketSphinx, client/voice/) and sends the commands; each user's spoken cues
# (confirmations, the class under the laser dot, object cues) are written as a WAV file beside that
# user's views.
# Usage: scripts/demo.sh [--secure] [helper_frames]   (default 600 = 40 s of walk, ~5 min here with
# both users; PAINTBRUSH_DEMO_DOMAIN picks the DDS domain, default 42). --secure runs it with DDS
# Security: deploy/security/make_security.sh makes a CA and identities for the server and both
# glasses under build/demo/security, and each process takes its profile through CYCLONEDDS_URI.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
secure=0
if [[ "${1:-}" == "--secure" ]]; then
  secure=1
  shift
fi
frames="${1:-600}"
user_frames=$((frames * 2 / 3))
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
  deploy/security/make_security.sh "$out/security" server:server helper:mapper \
    user:pose-only >/dev/null  # device names are the client ids
  echo "demo: DDS Security on (identities, governance and permissions in $out/security)"
fi
server_log="$out/server.log"
CYCLONEDDS_URI="$(as_device server)" build/bin/paintbrush-server --domain "$domain" --stats-out "$out/server_stats.txt" >"$server_log" 2>&1 &
server_pid=$!
pids=("$server_pid")
trap 'kill "${pids[@]}" 2>/dev/null || true' EXIT

# What the helper says (pauses between commands, as a person leaves them): train while walking,
# then test and show labels on the walk after.
espeak-ng -m -v en-us -w "$out/helper_says.wav" '<break time="500ms"/> train <break time="500ms"/>'
espeak-ng -m -v en-us -w "$out/helper_test_says.wav" 'test <break time="1s"/> show labels'
mkdir -p "$out/views_helper" "$out/views_user" "$out/views_test"  # the spoken cues go beside the views
# The user's glasses: pose-only, re-estimating her relative pose every 120 frames (the paper's 500
# is longer than this walk), her low-vision views at 320x240 (her cameras are 640x480; the server
# raycasts a quarter of the pixels, so her views come back sooner).
cat >"$out/user.pbtxt" <<'PBTXT'
role: "pose-only"
keyframe_every: 120
view_encoding: IMAGE_JPEG
view_width: 320
view_height: 240
PBTXT

echo "demo: server started (pid $server_pid, DDS domain $domain); the helper's glasses walk the street for $frames frames, painting"
CYCLONEDDS_URI="$(as_device helper)" build/bin/paintbrush-client --domain "$domain" --client-id helper --session-id street \
  --frames "$frames" --rate 0 --view-every 5 --voice "$out/helper_says.wav" \
  --speak-out "$out/views_helper/spoken_cues.wav" --label-strokes-from-truth --views-out "$out/views_helper" \
  >"$out/helper.log" 2>&1 &
helper_pid=$!
pids+=("$helper_pid")
# A few metres behind: she sets off once the helper has walked on for a while.
sleep 12
echo "demo: the visually impaired user follows, pose-only, for $user_frames frames: her own stereo and odometry, views in highlight + depth-to-brightness"
CYCLONEDDS_URI="$(as_device user)" build/bin/paintbrush-client --config "$out/user.pbtxt" --domain "$domain" --client-id user \
  --session-id street --frames "$user_frames" --rate 0 \
  --command "highlight what i point at with depth from 0.5 to 12" \
  --speak-out "$out/views_user/spoken_cues.wav" --views-out "$out/views_user" \
  --strip-out "$out/views_user/reestimation_strip.png" >"$out/user.log" 2>&1 &
user_pid=$!
pids+=("$user_pid")
status=0
wait "$helper_pid" || status=$?
wait "$user_pid" || status=$?
sed 's/^/helper: /' "$out/helper.log"
sed 's/^/user:   /' "$out/user.log"
if [ "$status" -ne 0 ]; then
  echo "demo: a client failed (exit $status)"
  exit "$status"
fi
echo
echo "demo: the helper walks on in test mode, seeing the learnt labels"
CYCLONEDDS_URI="$(as_device helper)" build/bin/paintbrush-client --domain "$domain" --client-id helper --session-id street \
  --first-frame "$frames" --frames 60 --rate 0 --voice "$out/helper_test_says.wav" \
  --speak-out "$out/views_test/spoken_cues.wav" --views-out "$out/views_test" | tee "$out/test.log"
kill -TERM "$server_pid"
wait "$server_pid" || true
trap - EXIT

echo
echo "demo: what the server measured:"
cat "$server_log"
echo
echo "demo: the user's view round trip (pose sent -> view received) and her relative pose:"
grep -o '"round_trip_ms_median": [0-9.]*' "$out/user.log" || true
grep -E 'alignment corrected|estimate rejected' "$out/user.log" || true
echo
echo "demo: last views (helper: shaded colour with the brush cursor; user: highlight + depth to brightness; test walk: class colours), depth in mm, depth false-colour:"
ls -1 "$out"/views_*/*.png
echo "demo: full server statistics (with the user's alignment history) in $out/server_stats.txt"
echo "demo: spoken cues beside the views: $out/views_helper/spoken_cues.wav, $out/views_user/spoken_cues.wav, $out/views_test/spoken_cues.wav (listen: aplay FILE, play FILE or paplay FILE; docs/voice.md)"
PAINTBRUSH_DEMO_BUILT=1 scripts/demo_office.sh  # the office: a robot's detections become the map's object layer (build/demo/office/)
