#!/usr/bin/env bash
# Configures and builds vprfilter in Release into build/ (or $VPRFILTER_BUILD_DIR). Uses at most
# 2 parallel jobs: the development and CI machines have 2 cores.
# Usage: build.sh [--target NAME]... [CMAKE_CONFIGURE_ARGS...]
#   --target NAME  build only NAME (e.g. vprfilter_cli, the executable) instead of everything
#                  (the library, the CLI, every test and benchmark); may be repeated.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
build=${VPRFILTER_BUILD_DIR:-$root/build}
jobs=${VPRFILTER_JOBS:-2}
targets=()
configure=()
while [ $# -gt 0 ]; do
  case "$1" in
    --target)
      [ $# -ge 2 ] || { echo "build.sh: --target needs a target name" >&2; exit 2; }
      targets+=(--target "$2")
      shift 2
      ;;
    *)
      configure+=("$1")
      shift
      ;;
  esac
done
cmake -S "$root" -B "$build" -DCMAKE_BUILD_TYPE=Release "${configure[@]+"${configure[@]}"}" >/dev/null
cmake --build "$build" -j "$jobs" "${targets[@]+"${targets[@]}"}"
