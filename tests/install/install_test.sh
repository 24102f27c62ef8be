#!/usr/bin/env bash
# Install test (ctest `install_find_package`): installs the build folder into a temporary prefix,
# then (1) configures, builds and runs tests/install/consumer with find_package(vprfilter CONFIG)
# and vprfilter::vprfilter, and builds and runs examples/cpp the same way, (2) checks `pkg-config --cflags --libs vprfilter` against the prefix
# and builds the same program with those flags, (3) checks the installed CLI runs and that the
# library does not link OpenCV's dnn module. No Python involved.
# Usage: install_test.sh SOURCE_DIR BUILD_DIR
set -euo pipefail
src=$1
build=$2
tmp=$(mktemp -d "${TMPDIR:-/tmp}/vprfilter-install.XXXXXX")
trap 'rm -rf "$tmp"' EXIT
prefix=$tmp/prefix
# A sanitizer build's library in a program built without the sanitizer (the consumers below)
# needs the sanitizer runtime preloaded (tests/CMakeLists.txt passes it).
run=()
if [ -n "${VPRFILTER_SANITIZER_RUNTIME:-}" ]; then
  run=(env "LD_PRELOAD=$VPRFILTER_SANITIZER_RUNTIME")
fi

cmake --install "$build" --prefix "$prefix" >"$tmp/install.log"
lib=$(find "$prefix" -name 'libvprfilter.so' | head -n 1)
[ -n "$lib" ] || { echo "FAIL: no libvprfilter.so under $prefix"; exit 1; }
libdir=$(dirname "$lib")
for f in "$prefix/include/vprfilter/core/error.h" "$prefix/include/vprfilter/evaluation/metrics.h" \
         "$libdir/cmake/vprfilter/vprfilterConfig.cmake" \
         "$libdir/cmake/vprfilter/vprfilterConfigVersion.cmake" \
         "$libdir/cmake/vprfilter/vprfilterTargets.cmake" "$libdir/pkgconfig/vprfilter.pc"; do
  [ -f "$f" ] || { echo "FAIL: $f not installed"; exit 1; }
done
if find "$prefix" -name '_vprfilter*' | grep -q .; then
  echo "FAIL: the Python extension belongs to the python component only"; exit 1
fi
if readelf -d "$lib" | grep -q 'opencv_dnn'; then
  echo "FAIL: libvprfilter.so links OpenCV dnn"; exit 1
fi
"$prefix/bin/vprfilter" --version | grep -q '^vprfilter ' || { echo "FAIL: installed CLI"; exit 1; }

# (1) CMake consumer.
cmake -S "$src/tests/install/consumer" -B "$tmp/consumer" -DCMAKE_BUILD_TYPE=Release \
      -DCMAKE_PREFIX_PATH="$prefix" >"$tmp/consumer-configure.log" ||
  { cat "$tmp/consumer-configure.log"; exit 1; }
cmake --build "$tmp/consumer" >"$tmp/consumer-build.log" || { cat "$tmp/consumer-build.log"; exit 1; }
"${run[@]+"${run[@]}"}" "$tmp/consumer/vprfilter_consumer"
if ldd "$tmp/consumer/vprfilter_consumer" | grep 'libvprfilter' | grep -qv "$prefix"; then
  echo "FAIL: the consumer does not load the installed libvprfilter.so"; exit 1
fi

# (1b) The shipped C++ examples build the same way and print their usage without arguments.
for example in "$src"/examples/cpp; do
  [ -f "$example/CMakeLists.txt" ] || continue
  cmake -S "$example" -B "$tmp/example" -DCMAKE_BUILD_TYPE=Release -DCMAKE_PREFIX_PATH="$prefix" \
        -DCMAKE_CXX_FLAGS=-Werror >"$tmp/example-configure.log" ||
    { cat "$tmp/example-configure.log"; exit 1; }
  cmake --build "$tmp/example" >"$tmp/example-build.log" || { cat "$tmp/example-build.log"; exit 1; }
  status=0
  "${run[@]+"${run[@]}"}" "$tmp/example/calibrate_and_localize" >"$tmp/example-run.log" 2>&1 || status=$?
  if [ "$status" -ne 2 ] || ! grep -q '^usage: ' "$tmp/example-run.log"; then
    echo "FAIL: examples/cpp/calibrate_and_localize without arguments (exit $status):"
    cat "$tmp/example-run.log"; exit 1
  fi
  echo "examples/cpp built against the install"
  # (1c) ... and runs: calibrate -> database -> localize on Gardens Point when the shared data is
  # there (same-layer filtering at fire9/concat: seconds, where fire3 -> fire9 takes minutes).
  shared=${VPRFILTER_SHARED:-$src/../shared}
  gp=$shared/data/GardensPointWalking
  if [ -d "$gp/night_right" ] && [ -d "$shared/models/squeezenet_v1.0" ]; then
    "${run[@]+"${run[@]}"}" "$tmp/example/calibrate_and_localize" "$src/models/squeezenet_v1.0_caffe.json" fire9/concat \
        fire9/concat "$gp/day_left" "$gp/night_right" 20:80:180 10 3 "$tmp/example-out" \
        >"$tmp/example-gp.log" 2>&1 || { cat "$tmp/example-gp.log"; exit 1; }
    cat "$tmp/example-gp.log"
    grep -q '^calibrated: [0-9]* of 512 maps of fire9/concat removed' "$tmp/example-gp.log" ||
      { echo "FAIL: the example did not calibrate"; exit 1; }
    percent=$(sed -n 's/^localized 200 frames against 200 references: [0-9]* within 3 frames (\([0-9.]*\) %)$/\1/p' \
              "$tmp/example-gp.log")
    # SqueezeNet fire9/concat, night against day, +-3 frames: about 50 % (measured); far below
    # that means the example is broken.
    awk -v p="${percent:-0}" 'BEGIN { exit !(p >= 30) }' ||
      { echo "FAIL: the example localized too few frames (${percent:-none} %)"; exit 1; }
    [ -f "$tmp/example-out/filter.json" ] && [ -f "$tmp/example-out/references.vpr" ] ||
      { echo "FAIL: the example's filter or database is missing"; exit 1; }
  else
    echo "examples/cpp not run on data: Gardens Point or SqueezeNet missing under $shared"
  fi
done

# (2) pkg-config.
export PKG_CONFIG_PATH="$libdir/pkgconfig"
flags=$(pkg-config --cflags --libs vprfilter)
echo "pkg-config --cflags --libs vprfilter: $flags"
real_prefix=$(realpath "$prefix")
includedir=$(realpath "$(pkg-config --variable=includedir vprfilter)")
pc_libdir=$(realpath "$(pkg-config --variable=libdir vprfilter)")
[ "$includedir" = "$real_prefix/include" ] || { echo "FAIL: includedir $includedir"; exit 1; }
[ "$pc_libdir" = "$(realpath "$libdir")" ] || { echo "FAIL: libdir $pc_libdir"; exit 1; }
echo " $flags " | grep -q -- " -lvprfilter " || { echo "FAIL: no -lvprfilter"; exit 1; }
# shellcheck disable=SC2086
c++ -std=c++20 -Wall -Wextra -Werror "$src/tests/install/consumer/main.cc" -o "$tmp/consumer_pc" $flags \
    -Wl,-rpath,"$libdir"
"${run[@]+"${run[@]}"}" "$tmp/consumer_pc"
echo "install test passed"
