#!/usr/bin/env bash
# The ort_match comparison (tests/ort/ort_match.py, docs/ort_match.md) on the full variants of
# every family of models/export/ at its default size, batches 1 and 8: the published sizes
# (ViT-B, ResNet-50, VGG16), not run by ctest. About 10 to 20 minutes on 2 cores; up to 1.2 GB of
# disk per export while it runs (removed after its family) and about 3 GB of memory.
#
#   scripts/ort_match_full.sh [--build DIR] [--out DIR] [--families a,b] [--batches 1,8]
#
# Needs the build's Python module (cmake --build DIR --target _vprfilter); installs ONNX Runtime
# into DIR/ort (scripts/install_ort.sh). Writes OUT/results.md (the per-output table and the
# per-family summary) and OUT/results.json; OUT defaults to DIR/ort_match_full. ONNX Runtime and
# our engine each use $ORT_MATCH_THREADS threads (default 2). Exit status as ort_match.py's.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
build=${VPRFILTER_BUILD_DIR:-$root/build} out="" families=all batches=1,8
while [ $# -gt 0 ]; do
  case "$1" in
    --build) build="$(cd "$2" && pwd)"; shift 2 ;;
    --out) out="$2"; shift 2 ;;
    --families) families="$2"; shift 2 ;;
    --batches) batches="$2"; shift 2 ;;
    *) echo "ort_match_full.sh: unknown option $1 (see the header of $0)" >&2; exit 2 ;;
  esac
done
out=${out:-$build/ort_match_full}
[ -d "$build/python/vprfilter" ] ||
  { echo "ort_match_full.sh: no Python module in $build: cmake --build $build --target _vprfilter" >&2; exit 1; }
"$root/scripts/install_ort.sh" "$build/ort"
mkdir -p "$out"
threads=${ORT_MATCH_THREADS:-2}
echo "ort_match_full.sh: load average $(cut -d' ' -f1 /proc/loadavg) at the start, $(nproc) cores"
status=0
PYTHONPATH="$build/python" ORT_THREADS=$threads OMP_NUM_THREADS=$threads \
  /usr/bin/python3 "$root/tests/ort/ort_match.py" --variant full --family "$families" \
  --batches "$batches" --ort "$build/ort" --json "$out/results.json" \
  --markdown "$out/results.md" || status=$?
echo "ort_match_full.sh: $out/results.md, $out/results.json (exit status $status)"
exit $status
