#!/usr/bin/env bash
# pip install test (ctest `python_pip_install`): makes a venv from Debian's /usr/bin/python3
# (system site packages: numpy, setuptools, wheel), runs exactly the README's command
#   VENV/bin/pip install --no-build-isolation --no-index .
# from the repository root with VPRFILTER_BUILD_DIR pointing at the existing build folder (so the
# C++ is not compiled again), then imports the installed package from outside the source tree and
# checks that it loads its own bundled libvprfilter.so.
# Usage: pip_install_test.sh SOURCE_DIR BUILD_DIR
set -euo pipefail
src=$1
build=$2
tmp=$(mktemp -d "${TMPDIR:-/tmp}/vprfilter-pip.XXXXXX")
trap 'rm -rf "$tmp"' EXIT
/usr/bin/python3 -m venv --system-site-packages "$tmp/venv"
# No wheel cache in ~/.cache/pip for a test.
export PIP_NO_CACHE_DIR=1
cd "$src"
VPRFILTER_BUILD_DIR=$build "$tmp/venv/bin/pip" install --no-build-isolation --no-index . \
  >"$tmp/pip.log" 2>&1 || { cat "$tmp/pip.log"; exit 1; }
cd "$tmp"
# A sanitizer build's package needs the sanitizer runtime preloaded into python (and CPython's
# own allocations left alone by the leak checker).
preload=()
if [ -n "${VPRFILTER_SANITIZER_RUNTIME:-}" ]; then
  preload=(env "LD_PRELOAD=$VPRFILTER_SANITIZER_RUNTIME" ASAN_OPTIONS=halt_on_error=1:detect_leaks=0)
fi
"${preload[@]+"${preload[@]}"}" "$tmp/venv/bin/python" - <<'PY'
import os
import numpy as np
import vprfilter

package = os.path.dirname(vprfilter.__file__)
assert "site-packages" in package, package
assert issubclass(vprfilter.Error, RuntimeError)
# The extension must use the libvprfilter.so installed beside it, not the build folder's.
with open("/proc/self/maps") as maps:
    loaded = {line.split()[-1] for line in maps if "libvprfilter.so" in line}
assert loaded and all(path.startswith(package) for path in loaded), loaded
gt = vprfilter.GroundTruth.from_frame_tolerance(5, 5, 0)
d = np.full((5, 5), 0.9, dtype=np.float32)
np.fill_diagonal(d, 0.1)
summary = vprfilter.evaluate(d, gt)
assert summary["recall_at_1"] == 1.0, summary
print("pip install ok:", vprfilter.__version__, package)
PY
