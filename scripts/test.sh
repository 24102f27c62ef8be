#!/usr/bin/env bash
# Sets up the dependencies, builds in Release and runs every test with ctest.
# Each test runs oneDNN and OpenCV on one thread (OMP_NUM_THREADS=1, OPENCV_FOR_THREADS_NUM=1, set
# per test in tests/CMakeLists.txt), two tests at a time, so
# the 2 cores are not oversubscribed. Tests that need ../shared skip with a message if it is absent.
# ctest also runs the Python suite (`python_pytest`: Debian's /usr/bin/python3 -m pytest
# python/tests against the package in the build folder), the pip install into a fresh venv
# (`python_pip_install`) and the install/find_package/pkg-config test (`install_find_package`).
# The ort_match tests (tests/ort/) compare the engine with ONNX Runtime, which
# scripts/install_ort.sh installs from npm into BUILD/ort; without the network they are skipped.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
"$root/scripts/setup.sh"
"$root/scripts/build.sh"
build=${VPRFILTER_BUILD_DIR:-$root/build}
"$root/scripts/install_ort.sh" "$build/ort" ||
  echo "test.sh: ONNX Runtime could not be installed into $build/ort; the ort_match tests will be skipped" >&2
ctest --test-dir "$build" --output-on-failure -j 2
