#!/usr/bin/env bash
# Builds libtbb, the version Debian installed (package libtbb12), with ThreadSanitizer into
# PREFIX (default build/tsan-tbb), from the orig tarball of Debian's own source package (the
# archive's pool, checked against the SHA-256 of the archive's Sources index).
#
# Why: TSan sees synchronisation only in instrumented code. With Debian's libtbb, every hand-off
# of a task between TBB's threads (ours, OpenCV's and OpenVDB's) looks unsynchronised and TSan
# reports races that are not. The tsan preset links every binary with an rpath to PREFIX/lib, so
# the tests, the server and client processes they start, OpenCV and OpenVDB all load this libtbb.
#
# Idempotent: a prefix already built for the installed version is kept.
# Usage: scripts/tsan_tbb.sh [PREFIX]     (DEBIAN_MIRROR overrides http://deb.debian.org/debian)
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."

prefix=$(realpath -m "${1:-build/tsan-tbb}")
mirror=${DEBIAN_MIRROR:-http://deb.debian.org/debian}
version=$(dpkg-query -W -f='${Version}' libtbb12)
upstream=${version#*:}
upstream=${upstream%%-*}
orig="onetbb_${upstream}.orig.tar.xz"

if [[ -f "$prefix/lib/libtbb.so.12" && "$(cat "$prefix/.version" 2> /dev/null)" == "$version" ]]; then
  echo "tsan_tbb: $prefix has libtbb $version built with ThreadSanitizer"
  exit 0
fi

work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
. /etc/os-release
# Every suite the machine installs from may carry the version; the orig tarball is shared by all
# of its Debian revisions.
sha=""
for suite in "$VERSION_CODENAME" "$VERSION_CODENAME-updates"; do
  curl -fsS "$mirror/dists/$suite/main/source/Sources.xz" | xz -d > "$work/Sources" || continue
  sha=$(awk -v orig="$orig" '$3 == orig && length($1) == 64 { print $1; exit }' "$work/Sources")
  [[ -n "$sha" ]] && break
done
if [[ -z "$sha" ]]; then
  echo "tsan_tbb: $orig is not in the Sources index of $mirror ($VERSION_CODENAME)" >&2
  exit 1
fi
curl -fsS -o "$work/$orig" "$mirror/pool/main/o/onetbb/$orig"
echo "$sha  $work/$orig" | sha256sum --check --quiet
tar -xJf "$work/$orig" -C "$work"
src=$(find "$work" -maxdepth 1 -type d -name 'oneTBB-*' | head -n 1)

# gcc, as for our code: both must use the same libtsan.
cmake -S "$src" -B "$work/build" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DCMAKE_CXX_COMPILER=g++ -DCMAKE_INSTALL_PREFIX="$prefix" \
  -DCMAKE_INSTALL_LIBDIR=lib -DTBB_SANITIZE=thread -DTBB_TEST=OFF -DTBB_EXAMPLES=OFF \
  -DTBB_STRICT=OFF -DTBBMALLOC_BUILD=OFF > "$work/configure.log" ||
  { cat "$work/configure.log" >&2; exit 1; }
cmake --build "$work/build" -j "${JOBS:-$(nproc)}" > "$work/build.log" ||
  { tail -n 40 "$work/build.log" >&2; exit 1; }
rm -rf "$prefix"
cmake --install "$work/build" > /dev/null
echo "$version" > "$prefix/.version"
echo "tsan_tbb: built libtbb $version with ThreadSanitizer into $prefix"
