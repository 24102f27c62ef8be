#!/usr/bin/env bash
# Our forward pass against ONNX Runtime's (CPU) on the same ONNX files (issue 11, item 4):
# SqueezeNet v1.0 to fire9/concat and MobileNetV2 to its global average pooling, batch 16,
# 2 threads each, alternating ours and ONNX Runtime for --rounds rounds (the machines are noisy:
# the best of each is reported with every round's numbers). With --busy N, N CPU-bound processes
# run beside the whole measurement (a robot runs other processes too).
#
#   bench/ort_compare.sh [--build DIR] [--rounds 5] [--busy 0] [--threads 2] [--batch 16]
#                        [--omp-wait default|passive]
#
# --omp-wait sets OMP_WAIT_POLICY for our process only: default leaves it unset (GNU OpenMP then
# spins a while before sleeping, what a user gets), passive makes idle threads sleep at once.
#
# Needs the build's onnx_forward_bench (cmake --build build --target onnx_forward_bench) and the
# models under $VPRFILTER_SHARED (default ../shared). It installs what it needs beyond the build
# (idempotent apt-get of python3-onnx), and Node.js, npm and ONNX Runtime into BUILD/ort through
# scripts/install_ort.sh.
set -euo pipefail

/usr/bin/python3 -c "import onnx" 2>/dev/null || {
  SUDO=""
  [ "$(id -u)" -eq 0 ] || SUDO="sudo"
  echo "ort_compare.sh: installing python3-onnx"
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y --no-install-recommends python3-onnx
}

here="$(cd "$(dirname "$0")" && pwd)"
repo="$(dirname "$here")"
build="$repo/build" rounds=5 busy=0 threads=2 batch=16 omp_wait=default
while [ $# -gt 0 ]; do
  case "$1" in
    --build) build="$(cd "$2" && pwd)"; shift 2 ;;
    --rounds) rounds="$2"; shift 2 ;;
    --busy) busy="$2"; shift 2 ;;
    --threads) threads="$2"; shift 2 ;;
    --batch) batch="$2"; shift 2 ;;
    --omp-wait) omp_wait="$2"; shift 2 ;;
    *) echo "ort_compare.sh: unknown option $1 (see the header of $0)" >&2; exit 2 ;;
  esac
done
shared="${VPRFILTER_SHARED:-$repo/../shared}"
ours="$build/bench/onnx_forward_bench"
[ -x "$ours" ] || { echo "ort_compare.sh: $ours is missing: cmake --build $build --target onnx_forward_bench" >&2; exit 1; }
for f in squeezenet_v1.0/squeezenet_v1.0_dc.onnx mobilenet_v2_1.0_224/mobilenet_v2_1.0_224_quant.onnx; do
  [ -f "$shared/models/$f" ] || { echo "ort_compare.sh: $shared/models/$f is missing (VPRFILTER_SHARED)" >&2; exit 1; }
done

ort="$build/ort"
"$repo/scripts/install_ort.sh" "$ort"  # Node.js, npm and ONNX Runtime, when missing
cp "$here/ort/ort_forward.js" "$ort/"
# model file | input | layer | C H W
models=(
  "squeezenet_v1.0/squeezenet_v1.0_dc.onnx|data|fire9/concat|3 227 227"
  "mobilenet_v2_1.0_224/mobilenet_v2_1.0_224_quant.onnx|input|MobilenetV2/Logits/AvgPool|3 224 224"
)
for m in "${models[@]}"; do
  IFS='|' read -r file input layer chw <<<"$m"
  /usr/bin/python3 "$here/ort/onnx_add_output.py" "$shared/models/$file" "$layer" \
    "$ort/$(basename "$file" .onnx).to_output.onnx"
done

burners=()
stop_burners() { [ ${#burners[@]} -eq 0 ] || kill "${burners[@]}" 2>/dev/null || true; }
trap stop_burners EXIT
for _ in $(seq 1 "$busy"); do
  (while :; do :; done) &
  burners+=($!)
done

case "$omp_wait" in default | passive) ;; *) echo "ort_compare.sh: --omp-wait must be default or passive" >&2; exit 2 ;; esac
echo "load average $(cut -d' ' -f1 /proc/loadavg) at the start; $busy busy processes; batch $batch, $threads threads; our OMP_WAIT_POLICY $omp_wait; $(nproc) cores"
for m in "${models[@]}"; do
  IFS='|' read -r file input layer chw <<<"$m"
  ours_all=() ort_all=()
  for r in $(seq 1 "$rounds"); do
    if [ "$omp_wait" = passive ]; then
      ours_all+=("$(OMP_WAIT_POLICY=passive "$ours" "$shared/models/$file" "$layer" "$batch" "$threads" 5)")
    else
      ours_all+=("$(env -u OMP_WAIT_POLICY "$ours" "$shared/models/$file" "$layer" "$batch" "$threads" 5)")
    fi
    # shellcheck disable=SC2086
    ort_all+=("$(node "$ort/ort_forward.js" "$ort/$(basename "$file" .onnx).to_output.onnx" \
      "$input" "$layer" $chw "$batch" "$threads" 5)")
  done
  best() { printf '%s\n' "$@" | sort -g | tail -1; }
  b_ours="$(best "${ours_all[@]}")" b_ort="$(best "${ort_all[@]}")"
  printf '%s to %s: ours %s img/s, ONNX Runtime %s img/s (ratio %s); rounds: ours %s | ORT %s\n' \
    "$(basename "$file")" "$layer" "$b_ours" "$b_ort" \
    "$(awk -v a="$b_ours" -v b="$b_ort" 'BEGIN { printf "%.3f", a / b }')" \
    "${ours_all[*]}" "${ort_all[*]}"
done
echo "load average $(cut -d' ' -f1 /proc/loadavg) at the end"
