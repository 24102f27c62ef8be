#!/usr/bin/env bash
# NetworkOptions::precision bf16 against f32 on Gardens Point Walking (issue 22, item 6): each
# model describes day_left (references) and night_right (queries) with --precision f32 and bf16
# (`vprfilter describe`; `vprfilter match` then reads the cached descriptors), and reports per
# model: the descriptors' difference from f32 (max |bf16 - f32| / max |f32| per image, worst
# image; the cosine of the two descriptors, smallest), R@1 of both (+-3 frames, the paper's
# tolerance) and the paired-bootstrap interval of the change with McNemar's test
# (vprfilter.compare, docs/metrics.md "Paired comparison").
#
#   bench/bf16_gardens_point.sh [--build DIR] [--out DIR] [--threads 2]
#
# Needs the build's vprfilter CLI and Python module; the data in ${VPRFILTER_SHARED:-../shared}.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
repo="$(dirname "$here")"
build="$repo/build" out="$repo/build/bf16_gardens_point" threads=2
while [ $# -gt 0 ]; do
  case "$1" in
    --build) build="$(cd "$2" && pwd)"; shift 2 ;;
    --out) out="$2"; shift 2 ;;
    --threads) threads="$2"; shift 2 ;;
    *) echo "bf16_gardens_point.sh: unknown option $1 (see the header of $0)" >&2; exit 2 ;;
  esac
done
export VPRFILTER_SHARED="${VPRFILTER_SHARED:-$(cd "$repo/.." && pwd)/shared}"
data="$VPRFILTER_SHARED/data/GardensPointWalking"
cli="$build/tools/vprfilter"
mkdir -p "$out"
cases=("squeezenet_onnx|$repo/models/squeezenet_v1.0_onnx.json|fire9/concat"
       "mobilenet_v2|$repo/models/mobilenet_v2_1.0_224.json|MobilenetV2/Conv_1/Relu6")
for c in "${cases[@]}"; do
  IFS='|' read -r name card layer <<<"$c"
  for p in f32 bf16; do
    for side in day_left night_right; do
      "$cli" describe --model "$card" --layer "$layer" --images "$data/$side" --threads "$threads" \
        --precision "$p" --cache-dir "$out/cache" --quiet --out "$out/${name}_${p}_${side}.npy"
    done
    "$cli" match --model "$card" --layer "$layer" --reference "$data/day_left" \
      --query "$data/night_right" --gt-tolerance 3 --threads "$threads" --precision "$p" \
      --cache-dir "$out/cache" --quiet --out "$out/${name}_${p}_match" >/dev/null
  done
done
PYTHONPATH="$build/python" /usr/bin/python3 - "$out" "${cases[@]}" <<'PY'
import sys
import numpy as np
import vprfilter

out = sys.argv[1]
print("| model | layer | D | max rel. diff (worst image) | min cosine | R@1 f32 | R@1 bf16 | "
      "delta R@1 [95% paired bootstrap] | McNemar b / c, p |")
print("|---|---|---|---|---|---|---|---|---|")
for case in sys.argv[2:]:
    name, _, layer = case.split("|")
    rel, cos = [], []
    for side in ("day_left", "night_right"):
        a = np.load(f"{out}/{name}_f32_{side}.npy").astype(np.float64)
        b = np.load(f"{out}/{name}_bf16_{side}.npy").astype(np.float64)
        rel.append((np.abs(b - a).max(axis=1) / np.abs(a).max(axis=1)).max())
        cos.append((np.sum(a * b, axis=1) /
                    (np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1))).min())
    d = {p: np.load(f"{out}/{name}_{p}_match/distances.npy") for p in ("f32", "bf16")}
    gt = vprfilter.GroundTruth.from_frame_tolerance(d["f32"].shape[1], d["f32"].shape[0], 3)
    r = vprfilter.compare(d["f32"], d["bf16"], gt)
    dr, m = r["delta_recall_at_1"], r["mcnemar"]
    print(f"| {name} | {layer} | {a.shape[1]} | {max(rel):.2e} | {min(cos):.6f} | "
          f"{r['a']['recall_at_1']:.3f} | {r['b']['recall_at_1']:.3f} | "
          f"{dr['delta']:+.3f} [{dr['lower']:+.3f}, {dr['upper']:+.3f}] | "
          f"{m['b']} / {m['c']}, {m['p_value']:.3g} |")
PY
