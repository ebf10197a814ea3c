#!/usr/bin/env bash
# Installs every Debian package that Paintbrush's build, tests, benchmarks and demo need.
# Idempotent: when everything is already installed it says so and changes nothing.
set -euo pipefail

PACKAGES=(
  build-essential cmake ninja-build ccache pkg-config git
  libeigen3-dev
  libopencv-dev
  cyclonedds-dev cyclonedds-tools
  libdraco-dev
  libopenvdb-dev libboost-iostreams-dev libtbb-dev
  libprotobuf-dev protobuf-compiler
  libgtest-dev libgmock-dev libbenchmark-dev
  # Code checks (scripts/format.sh, scripts/tidy.sh, .ci/run): the formatter and linter the tree
  # is held to, and python3 for tidy.sh's database reading and layout_report.py.
  clang-format clang-tidy python3
  # Sanitizer and fuzz builds: clang for libFuzzer (scripts/fuzz.sh); curl and xz to fetch
  # oneTBB's Debian source for the ThreadSanitizer build of libtbb (scripts/tsan_tbb.sh).
  clang curl xz-utils
  # Voice (client/voice): PocketSphinx and its US English models for spoken commands, espeak-ng
  # for spoken feedback, ALSA for live audio, sox to listen to and convert the WAV cues.
  libpocketsphinx-dev pocketsphinx-en-us libespeak-ng-dev espeak-ng libasound2-dev sox
  # The viewer's web page (client/viewer): HTTP + WebSocket from websocketpp on standalone Asio,
  # Chromium for the headless page test (npm, from Node.js, fetches the page's JavaScript below).
  libwebsocketpp-dev libasio-dev chromium
  # DDS Security (deploy/security/make_security.sh makes certificates with openssl) and the
  # security test's capture of the loopback traffic.
  openssl tcpdump
)

# The web page's JavaScript (three.js with its DRACOLoader, draco3d), pinned by the committed
# package-lock.json, into client/viewer/web/node_modules (gitignored), which paintbrush-viewer
# serves: no CDN at run time. `npm ci` only when the lock's versions are not there yet.
web_dir="$(cd "$(dirname "$0")/.." && pwd)/client/viewer/web"
install_web() {
  if [ -f "$web_dir/node_modules/.package-lock.json" ] &&
      cmp -s <(sed -n '/"node_modules\//,$p' "$web_dir/package-lock.json") \
             <(sed -n '/"node_modules\//,$p' "$web_dir/node_modules/.package-lock.json"); then
    echo "setup.sh: web packages already installed."
    return
  fi
  if ! command -v npm >/dev/null 2>&1; then
    echo "setup.sh: npm (Node.js) is needed for the viewer's web page; install it and run again." >&2
    exit 1
  fi
  echo "setup.sh: installing the web page's packages (npm ci) in $web_dir"
  (cd "$web_dir" && npm ci --no-audit --no-fund)
}

missing=()
for p in "${PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "setup.sh: all ${#PACKAGES[@]} packages already installed; nothing to do."
  install_web
  exit 0
fi

echo "setup.sh: installing ${#missing[@]} missing package(s): ${missing[*]}"
if [ "$(id -u)" -eq 0 ]; then
  SUDO=()
elif command -v sudo >/dev/null 2>&1 && sudo -n true 2>/dev/null; then
  SUDO=(sudo -n)
else
  echo "setup.sh: these packages are missing and installing them needs root." >&2
  echo "          Run 'sudo scripts/setup.sh' (or as root), or install: ${missing[*]}" >&2
  exit 1
fi

export DEBIAN_FRONTEND=noninteractive
"${SUDO[@]}" apt-get update -q
"${SUDO[@]}" apt-get install -y -q --no-install-recommends "${missing[@]}"
install_web
echo "setup.sh: done."
