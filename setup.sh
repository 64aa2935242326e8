#!/usr/bin/env bash
# tendon's one setup script: installs the Debian packages that are missing
# (apt-get, non-interactive, only what is not installed yet), configures and
# builds, then does what was asked.
#
#   ./setup.sh run     set up, build, and run the main job (a dry run of the
#                      bundled clip on a bundled rig against the simulator)
#   ./setup.sh test    set up, build, and run the whole test suite (ctest)
#   ./setup.sh bench   set up, build, and run the benchmarks
#   ./setup.sh build   set up and build only
#
# Environment: BUILD_DIR (default ./build), TN_MOCAP_DIR (the shared mocap
# folder, default ../shared/data/mocap), CMAKE_ARGS (extra configure flags).
set -euo pipefail
cd "$(dirname "$0")"
here=$(pwd)
build=${BUILD_DIR:-$here/build}
action=${1:-build}

# The last four run the USB tests against a real kernel in a qemu guest
# (tests/vm/run.sh); without them that one test is skipped, visibly.
packages=(build-essential cmake pkg-config libfyaml-dev libcmocka-dev
          libusb-1.0-0-dev libhidapi-dev libmodbus-dev clang libclang-rt-14-dev
          qemu-system-x86 busybox-static kmod cpio)

install_missing() {
  local missing=() p
  for p in "${packages[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q 'install ok installed' ||
      missing+=("$p")
  done
  [ ${#missing[@]} -eq 0 ] && return 0
  echo "setup: installing ${missing[*]}" >&2
  local sudo=()
  [ "$(id -u)" -eq 0 ] || sudo=(sudo)
  "${sudo[@]}" env DEBIAN_FRONTEND=noninteractive apt-get update -qq
  "${sudo[@]}" env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq \
    --no-install-recommends "${missing[@]}"
}

configure_and_build() {
  local mocap=${TN_MOCAP_DIR:-$here/../shared/data/mocap}
  # shellcheck disable=SC2086
  cmake -S "$here" -B "$build" -DTN_MOCAP_DIR="$mocap" ${CMAKE_ARGS:-} >/dev/null
  cmake --build "$build" -j"$(nproc)"
}

case "$action" in
  run|test|bench|build) ;;
  *) echo "usage: $0 run|test|bench|build" >&2; exit 2 ;;
esac

install_missing
configure_and_build

case "$action" in
  run)
    clip="$build/clips/wave.bvh"
    "$build/tendon" play "$clip" --rig config/rigs/bust.yaml --sim
    ;;
  test)
    ctest --test-dir "$build" --output-on-failure -j"$(nproc)"
    ;;
  bench)
    for b in "$build"/bench_*; do
      [ -x "$b" ] || continue
      echo "== $(basename "$b")"
      "$b"
    done
    ;;
  build) ;;
esac
