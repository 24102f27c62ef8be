#!/usr/bin/env bash
# The main job on the embedded default: Gardens Point Walking with SqueezeNet v1.0 (Caffe) from
# $VPRFILTER_SHARED (default ../shared beside the repository). Runs the short version of the
# paper's experiment (configs/gardens_point_short.json): reference day_left, query night_right,
# a filter calibrated at fire3/concat on queries 20, 60, 100, 140, 180, descriptors at fire9/concat,
# tested on the other 195 queries with a +-3 frame tolerance; no filter vs calibrated vs random.
# The first run builds the CLI only (not the tests and benchmarks, which scripts/test.sh builds)
# and calibrates (4 to 8 minutes on 2 cores); a second run reuses the filter and the cached
# descriptors.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
shared=${VPRFILTER_SHARED:-$root/../shared}
export VPRFILTER_SHARED=$shared
data=$shared/data/GardensPointWalking
if [ ! -d "$data/day_left" ] || [ ! -d "$data/night_right" ]; then
  echo "error: Gardens Point Walking not found under $data (set VPRFILTER_SHARED; see README.md)" >&2
  exit 1
fi
"$root/scripts/setup.sh"
"$root/scripts/build.sh" --target vprfilter_cli
build=${VPRFILTER_BUILD_DIR:-$root/build}
out=${VPRFILTER_OUT:-$root/out/default}
"$build/tools/vprfilter" experiment "$root/configs/gardens_point_short.json" --out "$out"
