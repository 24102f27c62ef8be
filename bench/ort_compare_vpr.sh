#!/usr/bin/env bash
# Our forward pass against ONNX Runtime's (CPU) on today's VPR architectures (issue 22, item 6):
# models/export/'s full-size families with random weights and a free batch, to the descriptor,
# the same ONNX file for both, the same threads, alternating ours and ONNX Runtime for --rounds
# rounds (the best of each reported with every round's numbers), peak resident memory of each
# process (/usr/bin/time), and with --busy N, N CPU-bound processes beside the measurement.
# --precision P runs ours with NetworkOptions::precision P (f32, bf16, f32-winograd; ONNX Runtime
# stays on its default f32 CPU path).
#
#   bench/ort_compare_vpr.sh [--build DIR] [--rounds 3] [--busy 0] [--threads 2] [--precision f32]
#                            [--cases vitb14_224,vitb14_322,resnet50_224,s14salad_322,salad_322]
#
# Cases (family, size, batch): vitb14_224 = dinov2_vitb14_reg 224x224 batch 8, vitb14_322 = the
# same at 322x322, resnet50_224 = resnet50_gem (ResNet-50 + GeM + FC) 224x224 batch 16,
# s14salad_322 = dinov2_vits14_salad (DINOv2-S/14 + SALAD, 8448-D) 322x322 batch 8, salad_322 =
# dinov2_salad (ViT-B/14 + SALAD) 322x322 batch 8. The exports are written
# once into BUILD/ort_vpr (about 2 minutes each for the ViT-B ones) and reused.
#
# Needs the build's onnx_forward_bench, Debian's python3-torch/-torchvision/-onnx, and ONNX
# Runtime in BUILD/ort (scripts/install_ort.sh, run here).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
repo="$(dirname "$here")"
build="$repo/build" rounds=3 busy=0 threads=2 precision=f32 cases="vitb14_224,vitb14_322,resnet50_224,s14salad_322,salad_322"
while [ $# -gt 0 ]; do
  case "$1" in
    --build) build="$(cd "$2" && pwd)"; shift 2 ;;
    --rounds) rounds="$2"; shift 2 ;;
    --busy) busy="$2"; shift 2 ;;
    --threads) threads="$2"; shift 2 ;;
    --precision) precision="$2"; shift 2 ;;
    --cases) cases="$2"; shift 2 ;;
    *) echo "ort_compare_vpr.sh: unknown option $1 (see the header of $0)" >&2; exit 2 ;;
  esac
done
ours="$build/bench/onnx_forward_bench"
[ -x "$ours" ] || { echo "ort_compare_vpr.sh: $ours is missing: cmake --build $build --target onnx_forward_bench" >&2; exit 1; }
"$repo/scripts/install_ort.sh" "$build/ort" >/dev/null
out="$build/ort_vpr"
mkdir -p "$out"

declare -A family size batch
family[vitb14_224]=dinov2_vitb14_reg size[vitb14_224]=224x224 batch[vitb14_224]=8
family[vitb14_322]=dinov2_vitb14_reg size[vitb14_322]=322x322 batch[vitb14_322]=8
family[resnet50_224]=resnet50_gem size[resnet50_224]=224x224 batch[resnet50_224]=16
family[s14salad_322]=dinov2_vits14_salad size[s14salad_322]=322x322 batch[s14salad_322]=8
family[salad_322]=dinov2_salad size[salad_322]=322x322 batch[salad_322]=8

burners=()
stop_burners() { [ ${#burners[@]} -eq 0 ] || kill "${burners[@]}" 2>/dev/null || true; }
trap stop_burners EXIT

IFS=',' read -r -a list <<<"$cases"
for c in "${list[@]}"; do
  [ -n "${family[$c]:-}" ] || { echo "ort_compare_vpr.sh: unknown case $c" >&2; exit 2; }
  model="$out/$c.onnx"
  if [ ! -f "$model" ]; then
    /usr/bin/python3 "$repo/models/export/export_onnx.py" --family "${family[$c]}" --variant full \
      --size "${size[$c]}" --dynamic-batch --out "$model.tmp.onnx" >/dev/null
    mv "$model.tmp.onnx" "$model"
  fi
done

for _ in $(seq 1 "$busy"); do
  (while :; do :; done) &
  burners+=($!)
done
echo "load average $(cut -d' ' -f1 /proc/loadavg) at the start; $busy busy processes; $threads threads; $(nproc) cores; ours in $precision"
echo "| case | model | batch | ours img/s | ORT img/s | ratio | ours peak MB | ORT peak MB | rounds ours / ORT |"
echo "|---|---|---|---|---|---|---|---|---|"
for c in "${list[@]}"; do
  model="$out/$c.onnx" n="${batch[$c]}" hw="${size[$c]}"
  h="${hw%x*}" w="${hw#*x}"
  ours_all=() ort_all=() ours_mem=0 ort_mem=0
  for _ in $(seq 1 "$rounds"); do
    r=$(env -u OMP_WAIT_POLICY /usr/bin/time -f "%M" -o "$out/mem" "$ours" "$model" descriptor "$n" "$threads" 3 "$precision")
    ours_all+=("$r"); m=$(tail -1 "$out/mem"); [ "$m" -gt "$ours_mem" ] && ours_mem=$m
    r=$(NODE_PATH="$build/ort/node_modules" /usr/bin/time -f "%M" -o "$out/mem" node \
      "$here/ort/ort_forward.js" "$model" image descriptor 3 "$h" "$w" "$n" "$threads" 3)
    ort_all+=("$r"); m=$(tail -1 "$out/mem"); [ "$m" -gt "$ort_mem" ] && ort_mem=$m
  done
  best() { printf '%s\n' "$@" | sort -g | tail -1; }
  b_ours="$(best "${ours_all[@]}")" b_ort="$(best "${ort_all[@]}")"
  printf '| %s | %s %s | %s | %s | %s | %s | %d | %d | %s / %s |\n' "$c" "${family[$c]}" "$hw" "$n" \
    "$b_ours" "$b_ort" "$(awk -v a="$b_ours" -v b="$b_ort" 'BEGIN { printf "%.3f", a / b }')" \
    $((ours_mem / 1024)) $((ort_mem / 1024)) "${ours_all[*]}" "${ort_all[*]}"
done
echo "load average $(cut -d' ' -f1 /proc/loadavg) at the end"
