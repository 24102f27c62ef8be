#!/usr/bin/env bash
# NetworkOptions::precision bf16 against f32 (issue 22, item 6): onnx_forward_bench on
# models/export's full-size families (random weights) to the descriptor, the same file, batch and
# threads for both, alternating f32 and bf16 for --rounds rounds (the best of each reported with
# every round's numbers).
#
#   bench/bf16_compare.sh [--build DIR] [--models DIR] [--rounds 3] [--threads 2]
#                         [--cases vitb14_224,resnet50_224]
#
# Cases as in bench/ort_compare_vpr.sh, which writes the exports into BUILD/ort_vpr (--models
# reads them from another folder): vitb14_224 = dinov2_vitb14_reg 224x224 batch 8, resnet50_224 =
# resnet50_gem 224x224 batch 16, vitb14_322 = dinov2_vitb14_reg 322x322 batch 8.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
repo="$(dirname "$here")"
build="$repo/build" models="" rounds=3 threads=2 cases="vitb14_224,resnet50_224"
while [ $# -gt 0 ]; do
  case "$1" in
    --build) build="$(cd "$2" && pwd)"; shift 2 ;;
    --models) models="$(cd "$2" && pwd)"; shift 2 ;;
    --rounds) rounds="$2"; shift 2 ;;
    --threads) threads="$2"; shift 2 ;;
    --cases) cases="$2"; shift 2 ;;
    *) echo "bf16_compare.sh: unknown option $1 (see the header of $0)" >&2; exit 2 ;;
  esac
done
[ -n "$models" ] || models="$build/ort_vpr"
ours="$build/bench/onnx_forward_bench"
[ -x "$ours" ] || { echo "bf16_compare.sh: $ours is missing: cmake --build $build --target onnx_forward_bench" >&2; exit 1; }
declare -A batch=([vitb14_224]=8 [vitb14_322]=8 [resnet50_224]=16)
echo "load average $(cut -d' ' -f1 /proc/loadavg) at the start; $threads threads; $(nproc) cores"
echo "| case | batch | f32 img/s | bf16 img/s | speed-up | rounds f32 / bf16 |"
echo "|---|---|---|---|---|---|"
IFS=',' read -r -a list <<<"$cases"
for c in "${list[@]}"; do
  model="$models/$c.onnx" n="${batch[$c]:-}"
  [ -n "$n" ] || { echo "bf16_compare.sh: unknown case $c" >&2; exit 2; }
  [ -f "$model" ] || { echo "bf16_compare.sh: $model is missing: run bench/ort_compare_vpr.sh --cases $c first" >&2; exit 1; }
  f32_all=() bf16_all=()
  for _ in $(seq 1 "$rounds"); do
    f32_all+=("$(env -u OMP_WAIT_POLICY "$ours" "$model" descriptor "$n" "$threads" 3 f32)")
    bf16_all+=("$(env -u OMP_WAIT_POLICY "$ours" "$model" descriptor "$n" "$threads" 3 bf16)")
  done
  best() { printf '%s\n' "$@" | sort -g | tail -1; }
  b_f32="$(best "${f32_all[@]}")" b_bf16="$(best "${bf16_all[@]}")"
  echo "| $c | $n | $b_f32 | $b_bf16 | $(awk -v a="$b_bf16" -v b="$b_f32" 'BEGIN{printf "%.2fx", a/b}') | ${f32_all[*]} / ${bf16_all[*]} |"
done
echo "load average $(cut -d' ' -f1 /proc/loadavg) at the end"
