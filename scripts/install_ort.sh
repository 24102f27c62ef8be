#!/usr/bin/env bash
# Installs ONNX Runtime (CPU) for Node.js into DIR/node_modules (default: build/ort, or
# $VPRFILTER_BUILD_DIR/ort): the reference of the ort_match tests (tests/ort/) and of
# bench/ort_compare.sh. Idempotent: nothing happens when DIR/node_modules/onnxruntime-node is
# present. Installs Node.js and npm with apt-get first when either is missing (NodeSource's nodejs
# bundles npm and conflicts with Debian's npm). `npm install --ignore-scripts`: the package's
# install script would download GPU binaries; the CPU library ships in the package.
#
#   scripts/install_ort.sh [DIR]
#
# Needs the network for the npm registry the first time; fails (status 1) without it.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
dir=${1:-${VPRFILTER_BUILD_DIR:-$root/build}/ort}

need=()
command -v node >/dev/null 2>&1 || need+=(nodejs)
command -v npm >/dev/null 2>&1 || need+=(npm)
if [ ${#need[@]} -gt 0 ]; then
  SUDO=""
  [ "$(id -u)" -eq 0 ] || SUDO="sudo"
  echo "install_ort.sh: installing ${need[*]}"
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y --no-install-recommends "${need[@]}"
fi

mkdir -p "$dir"
cp "$root/bench/ort/package.json" "$dir/"
if [ ! -d "$dir/node_modules/onnxruntime-node" ]; then
  echo "install_ort.sh: npm install of $(grep -o '"onnxruntime-node": "[^"]*"' "$dir/package.json") into $dir"
  (cd "$dir" && npm install --ignore-scripts --no-audit --no-fund >/dev/null)
fi
