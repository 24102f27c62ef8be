#!/bin/bash
# The gradient-screened calibration against the exact one, as a user meets them: for each case one
# experiment (one F -> E pair) with the exact search and one with `calibration.search` screened,
# then a table of the agreement (Jaccard index of the final filters, mean Jaccard of the sets'
# selections, iterations removing the same maps) and of the test max F1 and R@1 of both filters.
#
#   bench/screened_agreement.sh [--build DIR] [--out DIR] [--screen M] [--cases a,b,c]
#
# Cases: gp_squeezenet (Gardens Point, SqueezeNet v1.0 fire3/concat -> fire9/concat, its real
# weights, configs/gardens_point_short.json), gp_hybridnet (the same sets, HybridNet relu2 -> relu5
# with random weights written by bench/random_caffemodel), nordland_squeezenet (Nordland, 10 sets,
# configs/variants/nordland_squeezenet_paper.json). An experiment reuses the filter files already
# in its output folder when their options match (docs/experiment.md), so a rerun with another
# --screen only calibrates the screened side.
set -euo pipefail

here="$(cd "$(dirname "$0")/.." && pwd)"
build="$here/build"
out="$here/build/screened_agreement"
screen=16
cases="gp_squeezenet,gp_hybridnet,nordland_squeezenet"
while [[ $# -gt 0 ]]; do
  case "$1" in
    --build) build="$(realpath "$2")"; shift 2 ;;
    --out) out="$(realpath -m "$2")"; shift 2 ;;
    --screen) screen="$2"; shift 2 ;;
    --cases) cases="$2"; shift 2 ;;
    *) echo "screened_agreement.sh: unknown argument '$1'" >&2; exit 2 ;;
  esac
done
cli="$build/tools/vprfilter"
for tool in "$cli" "$build/bench/random_caffemodel"; do
  [[ -x "$tool" ]] || { echo "screened_agreement.sh: $tool is missing (build the project first)" >&2; exit 1; }
done
shared="${VPRFILTER_SHARED:-$here/../shared}"
[[ -d "$shared/data" ]] || { echo "screened_agreement.sh: no shared data at $shared (set VPRFILTER_SHARED)" >&2; exit 1; }
export VPRFILTER_SHARED="$shared"
python=/usr/bin/python3
mkdir -p "$out/configs"

# HybridNet's architecture with random weights, as a model card.
if [[ ",$cases," == *",gp_hybridnet,"* && ! -f "$out/hybridnet_random.json" ]]; then
  "$build/bench/random_caffemodel" "$shared/models/hybridnet_architecture/HybridNet_deploy.prototxt" \
    "$out/hybridnet_random.caffemodel" --seed 1
  "$python" - "$here/models/hybridnet.json" "$out/hybridnet_random.caffemodel" "$out/hybridnet_random.json" <<'EOF'
import json, os, sys
card = json.load(open(sys.argv[1]))
card["name"] = "hybridnet (random weights, seed 1)"
card["weights"] = sys.argv[2]
card.pop("weights_hint", None)
tmp = sys.argv[3] + ".tmp"
json.dump(card, open(tmp, "w"), indent=2)
os.replace(tmp, sys.argv[3])
EOF
fi

# Writes the exact and the screened config of a case: model paths made absolute, the screened one
# with calibration.search / screen and its own name (the name is part of the filters' options).
make_configs() {
  local case="$1" base="$2" model="$3" filter="$4" extract="$5"
  "$python" - "$base" "$model" "$filter" "$extract" "$screen" "$out/configs/$case" <<'EOF'
import json, os, sys
base, model, filter_layer, extract, screen, prefix = sys.argv[1:]
config = json.load(open(base))
config["model"] = model or os.path.normpath(os.path.join(os.path.dirname(base), config["model"]))
if filter_layer:
    config["filter_layers"], config["extraction_layers"] = [filter_layer], [extract]
    config["name"] += f" [{filter_layer} -> {extract}]"
for mode in ("exact", "screened"):
    c = json.loads(json.dumps(config))
    if mode == "screened":
        c["calibration"]["search"], c["calibration"]["screen"] = "screened", int(screen)
        c["name"] += f" [screened {screen}]"
    tmp = f"{prefix}_{mode}.json.tmp"
    json.dump(c, open(tmp, "w"), indent=2)
    os.replace(tmp, f"{prefix}_{mode}.json")
EOF
}

IFS=',' read -ra wanted <<< "$cases"
for case in "${wanted[@]}"; do
  case "$case" in
    gp_squeezenet) make_configs "$case" "$here/configs/gardens_point_short.json" "" "" "" ;;
    gp_hybridnet)
      make_configs "$case" "$here/configs/gardens_point_short.json" "$out/hybridnet_random.json" \
        relu2 relu5 ;;
    nordland_squeezenet)
      make_configs "$case" "$here/configs/variants/nordland_squeezenet_paper.json" "" "" "" ;;
    *) echo "screened_agreement.sh: unknown case '$case'" >&2; exit 2 ;;
  esac
  for mode in exact screened; do
    dir="$out/$case/$mode"
    [[ "$mode" == screened ]] && dir="$out/$case/screened_$screen"
    echo "== $case, $mode search -> $dir"
    "$cli" experiment "$out/configs/${case}_$mode.json" --out "$dir" --quiet
  done
done

"$python" - "$out" "$screen" "${wanted[@]}" <<'EOF'
import csv, glob, json, sys
out, screen, cases = sys.argv[1], sys.argv[2], sys.argv[3:]

def early_row(folder):
    with open(f"{folder}/results.csv") as f:
        return next(r for r in csv.DictReader(f) if r["kind"] == "early" and not r["sequence"])

def jaccard(a, b):
    a, b = set(a), set(b)
    return len(a & b) / len(a | b) if a | b else 1.0

print(f"| case | search | s per set | maps removed | Jaccard (final filter) | mean Jaccard (sets) "
      f"| same iterations | max F1 | R@1 |")
print("|---|---|---|---|---|---|---|---|---|")
for case in cases:
    exact_dir, screened_dir = f"{out}/{case}/exact", f"{out}/{case}/screened_{screen}"
    files = {d: json.load(open(glob.glob(f"{d}/filters/*.json")[0])) for d in (exact_dir, screened_dir)}
    e, s = files[exact_dir], files[screened_dir]
    set_jaccard = [jaccard(a["selected_channels"], b["selected_channels"])
                   for a, b in zip(e["sets"], s["sets"])]
    # Iterations of the common prefix of two sets' selections that remove the same maps.
    b = e["options"]["batch_size"]
    same = total = 0
    for x, y in zip(e["sets"], s["sets"]):
        n = min(len(x["selected_channels"]), len(y["selected_channels"])) // b
        for k in range(n):
            same += sorted(x["selected_channels"][k * b:(k + 1) * b]) == \
                    sorted(y["selected_channels"][k * b:(k + 1) * b])
            total += 1
    for name, f, d in (("exact", e, exact_dir), (f"screened {screen}", s, screened_dir)):
        row = early_row(d)
        agreement = (f"{jaccard(e['removed_channels'], s['removed_channels']):.2f} | "
                     f"{sum(set_jaccard) / len(set_jaccard):.2f} | {same}/{total}"
                     if f is s else " | | ")
        print(f"| {case} | {name} | {f['timings']['mean_seconds_per_set']:.1f} | "
              f"{len(f['removed_channels'])} | {agreement} | {float(row['max_f1_paper']):.4f} | "
              f"{float(row['recall_at_1']):.4f} |")
EOF
