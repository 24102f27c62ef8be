#!/usr/bin/env bash
# The generalisation study of docs/generalisation.md: every config of configs/generalisation/
# through `vprfilter experiment` (each into build/generalisation/<config name>/; finished filters
# and descriptors are reused on a rerun), then the random-removal curves, activation scales and
# transfer rows (scripts/generalisation_study.py), then the summary tables
# (build/generalisation/summary.md). Data from $VPRFILTER_SHARED (default ../shared);
# VPRFILTER_STUDY_OUT moves the output, VPRFILTER_CLI / VPRFILTER_NO_BUILD=1 use another binary,
# VPRFILTER_STUDY_SUMMARY=0 skips the summary.
#   scripts/generalisation_study.sh [CONFIG_NAME ...]   (default: all, in the order below)
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
shared=$(cd "${VPRFILTER_SHARED:-$root/../shared}" 2>/dev/null && pwd) || {
  echo "error: the shared data folder ${VPRFILTER_SHARED:-$root/../shared} is missing (set VPRFILTER_SHARED; see README.md)" >&2
  exit 1
}
export VPRFILTER_SHARED=$shared
build=${VPRFILTER_BUILD_DIR:-$root/build}
if [ -z "${VPRFILTER_NO_BUILD:-}" ]; then
  "$root/scripts/setup.sh"
  "$root/scripts/build.sh"
fi
cli=${VPRFILTER_CLI:-$build/tools/vprfilter}
out=${VPRFILTER_STUDY_OUT:-$build/generalisation}
mkdir -p "$out"
# The cheap soft runs first, then the greedy variants, then the count sweeps.
default=(gp_night_soft nordland_squeezenet_soft nordland_mobilenetv2_soft gp_day_soft
         gp_night_soft_cosine nordland_squeezenet_soft_cosine nordland_mobilenetv2_soft_cosine
         gp_day_soft_cosine gp_night_soft_layers nordland_mobilenetv2_soft_layers gp_night_greedy
         nordland_mobilenetv2_greedy gp_night_cosine gp_night_validated
         nordland_mobilenetv2_cosine nordland_mobilenetv2_validated nordland_squeezenet_greedy
         nordland_squeezenet_cosine nordland_squeezenet_validated nordland_mobilenetv2_soft_5
         nordland_mobilenetv2_soft_10 nordland_mobilenetv2_soft_25 nordland_squeezenet_soft_10
         nordland_squeezenet_soft_25 gp_day_greedy gp_day_cosine gp_day_validated)
names=("$@")
[ ${#names[@]} -gt 0 ] || names=("${default[@]}")
for name in "${names[@]}"; do
  config=$root/configs/generalisation/$name.json
  [ -f "$config" ] || { echo "error: no config $config" >&2; exit 1; }
  echo "== $name" >&2
  start=$(date +%s)
  "$cli" experiment "$config" --out "$out/$name" --quiet
  echo "   $(( $(date +%s) - start )) s" >&2
done
# VPRFILTER_STUDY_SUMMARY=0: the experiments only (the summary reads every run done so far).
[ "${VPRFILTER_STUDY_SUMMARY:-1}" = 0 ] && exit 0
PYTHONPATH=$build/python /usr/bin/python3 "$root/scripts/generalisation_study.py" --out "$out"
