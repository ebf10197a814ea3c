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
)

missing=()
for p in "${PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "setup.sh: all ${#PACKAGES[@]} packages already installed; nothing to do."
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
echo "setup.sh: done."
