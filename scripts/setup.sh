#!/usr/bin/env bash
# Installs every build and test dependency of vprfilter (Debian 12). Idempotent: apt-get skips what is present.
# --sanitizers also installs what scripts/check_sanitizers.sh needs (clang, its sanitizer and
# libFuzzer runtimes, llvm-symbolizer for the reports' stacks).
set -euo pipefail

packages=(
  build-essential cmake pkg-config
  libdnnl-dev
  libonnx-dev protobuf-compiler libprotobuf-dev
  libopencv-core-dev libopencv-imgproc-dev libopencv-imgcodecs-dev libopencv-dnn-dev
  nlohmann-json3-dev libcli11-dev libfmt-dev
  libgtest-dev libgmock-dev
  libssl-dev libmatio-dev zlib1g-dev
  # Approximate and exact search over large reference maps; MPI runs (mpirun) and their tests.
  libfaiss-dev libopenmpi-dev openmpi-bin
  # Python module (python/, pip install .) and its tests; Debian's /usr/bin/python3.
  python3-dev pybind11-dev python3-pybind11 python3-numpy python3-pytest python3-opencv
  python3-venv python3-setuptools python3-wheel python3-pip
  # Test-only: python/tests/test_compare.py checks the McNemar p-values against scipy's binomtest.
  python3-scipy
  # `localize --video` (OpenCV's videoio, CLI only); scripts/fetch_data.sh and its offline test.
  libopencv-videoio-dev curl
  # Test-only: ONNX's backend node tests, run by ctest onnx_conformance (docs/onnx_conformance.md).
  libonnx-testdata
  # Test-only: the ort_match tests (tests/ort/, docs/ort_match.md) export models/export/'s
  # architectures with PyTorch and run ONNX Runtime on them with Node.js (scripts/install_ort.sh
  # installs ONNX Runtime itself from npm into the build folder).
  python3-torch python3-torchvision python3-onnx
)
# Node.js and npm, unless a Node.js with npm is present (NodeSource's nodejs bundles npm and
# conflicts with Debian's npm package).
command -v node >/dev/null 2>&1 || packages+=(nodejs)
command -v npm >/dev/null 2>&1 || packages+=(npm)

if [ "${1:-}" = "--sanitizers" ]; then
  packages+=(clang libclang-rt-14-dev llvm)
elif [ $# -gt 0 ]; then
  echo "setup.sh: unknown argument '$1' (expected --sanitizers or nothing)" >&2
  exit 2
fi

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q 'install ok installed' || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then
  echo "setup: all ${#packages[@]} packages already installed"
  exit 0
fi
SUDO=""
[ "$(id -u)" -eq 0 ] || SUDO="sudo"
echo "setup: installing ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y --no-install-recommends "${missing[@]}"
