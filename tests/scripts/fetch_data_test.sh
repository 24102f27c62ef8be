#!/usr/bin/env bash
# shellcheck disable=SC2015  # "A && pass || fail": pass and fail always succeed
# Offline test of scripts/fetch_data.sh: its checksum and layout logic, not the real download.
# Builds a file:// mirror in a temporary folder, arranged like the publishers' URLs
# (BASE/<owner>/<repo>/<commit>/<path>), from the shared data ($VPRFILTER_SHARED, default ../shared
# beside the repository): symlinks to the shared files, and for SqueezeNet a compressed_SqueezeNet.net
# encoded from the shared dense .caffemodel (tests/scripts/encode_squeezenet_dc.py). Then checks:
#   1. a fresh fetch lays out every file of scripts/data.sha256 with the right sum (and the bytes of
#      the shared file), and no temporary file is left;
#   2. a second run downloads nothing (the mirror is moved away, so any download would fail);
#   3. a tampered image and a tampered compressed model make the script exit non-zero, with a
#      message naming the file and both sums, and leave nothing under the final names;
#   4. a truncated file under the final name and a partial earlier download (.NAME.part) are
#      replaced by the verified file.
# Exit status 77 (ctest SKIP_RETURN_CODE) when the shared data is missing.
set -uo pipefail

root=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
shared="${VPRFILTER_SHARED:-$root/../shared}"
script="$root/scripts/fetch_data.sh"
manifest="$root/scripts/data.sha256"

for need in data/GardensPointWalking/day_left data/GardensPointWalking/day_right \
  data/GardensPointWalking/night_right models/squeezenet_v1.0/squeezenet_v1.0_dc.caffemodel; do
  if [[ ! -e $shared/$need ]]; then
    echo "SKIPPED: shared data not found ($need under \$VPRFILTER_SHARED or ../shared): fetch_data test skipped"
    exit 77
  fi
done
for program in curl sha256sum python3; do
  if ! command -v "$program" > /dev/null; then
    echo "SKIPPED: $program is not installed: fetch_data test skipped"
    exit 77
  fi
done

tmp=$(mktemp -d "${TMPDIR:-/tmp}/vprfilter_fetch_test.XXXXXX")
trap 'rm -rf -- "$tmp"' EXIT
failures=0
fail() { echo "FAIL: $*"; failures=$((failures + 1)); }
pass() { echo "ok: $*"; }

# The manifest, as the test reads it (independently of the script).
sums=() paths=() hows=() sources=()
while read -r sum path spec; do
  [[ -z $sum || $sum == \#* ]] && continue
  sums+=("$sum") paths+=("$path") hows+=("${spec%%:*}") sources+=("${spec#*:}")
done < "$manifest"
total=${#paths[@]}
((total > 600)) || { echo "FAIL: only $total entries in $manifest"; exit 1; }

# The mirror.
mirror="$tmp/mirror"
for i in "${!paths[@]}"; do
  src="$mirror/${sources[i]}"
  [[ -d ${src%/*} ]] || mkdir -p "${src%/*}"
  case "${hows[i]}" in
    get) ln -s "$shared/${paths[i]}" "$src" ;;
    squeezenet-dc) python3 "$root/tests/scripts/encode_squeezenet_dc.py" "$shared/${paths[i]}" "$src" ||
      { echo "FAIL: cannot encode ${paths[i]}"; exit 1; } ;;
    *) echo "FAIL: unknown method ${hows[i]} in $manifest"; exit 1 ;;
  esac
done

run() {  # run DEST [MIRROR]: the script's output in $tmp/out, its status in $status
  VPRFILTER_DATA_MIRROR="file://${2:-$mirror}" "$script" --dest "$1" > "$tmp/out" 2>&1
  status=$?
}

# Every file of the manifest under DEST with the right sum; prints the problems.
check_layout() {
  local dest=$1 bad=0 list="$tmp/sums.txt"
  : > "$list"
  for i in "${!paths[@]}"; do printf '%s  %s\n' "${sums[i]}" "${paths[i]}" >> "$list"; done
  (cd "$dest" && sha256sum --quiet -c "$list") || bad=1
  local extra
  extra=$(cd "$dest" && find . -type f | sed 's|^\./||' | sort | comm -23 - <(printf '%s\n' "${paths[@]}" | sort))
  [[ -z $extra ]] || { echo "unexpected files: $extra"; bad=1; }
  return $bad
}

# --help and a usage error.
"$script" --help > "$tmp/out" 2>&1 && grep -q -- "--dest DIR" "$tmp/out" && pass "--help" || fail "--help"
"$script" --no-such-flag > "$tmp/out" 2>&1
[[ $? == 2 ]] && pass "unknown flag: exit 2" || fail "unknown flag: expected exit 2"

# 1. Fresh fetch.
dest="$tmp/dest"
run "$dest"
if [[ $status == 0 ]] && check_layout "$dest"; then
  pass "fresh fetch: all $total files laid out with the right SHA-256"
else
  fail "fresh fetch (exit $status)"; cat "$tmp/out"
fi
grep -q "$total downloaded and verified" "$tmp/out" || fail "fresh fetch: expected '$total downloaded' in: $(tail -1 "$tmp/out")"

# 2. Second run, with the mirror gone: nothing may be downloaded.
mv "$mirror" "$mirror.away"
run "$dest"
mv "$mirror.away" "$mirror"
if [[ $status == 0 ]] && grep -q "nothing downloaded" "$tmp/out"; then
  pass "second run: nothing downloaded"
else
  fail "second run (exit $status)"; cat "$tmp/out"
fi

# --verify on the complete folder, and on an empty one.
"$script" --verify --dest "$dest" > "$tmp/out" 2>&1 && pass "--verify: complete folder" ||
  { fail "--verify on the complete folder"; cat "$tmp/out"; }
"$script" --verify --dest "$tmp/empty" > "$tmp/out" 2>&1 && fail "--verify on an empty folder exited 0" ||
  pass "--verify: empty folder exits non-zero"
[[ ! -e $tmp/empty ]] || fail "--verify created $tmp/empty"

# 3. Tampered mirror: one image changed, and one byte of the compressed model's first codebook.
image=data/GardensPointWalking/day_right/Image100.jpg
model=models/squeezenet_v1.0/squeezenet_v1.0_dc.caffemodel
for i in "${!paths[@]}"; do
  [[ ${paths[i]} == "$image" ]] && image_i=$i
  [[ ${paths[i]} == "$model" ]] && model_i=$i
done
image_src="$mirror/${sources[image_i]}"
model_src="$mirror/${sources[model_i]}"
rm "$image_src"
{ cat "$shared/$image"; printf 'x'; } > "$image_src"
tampered_sum=$(sha256sum "$image_src" | cut -d' ' -f1)
cp "$model_src" "$tmp/model.net.orig"
offset=$((26 * 4 + 4 * 7 + 3))  # the sign/exponent byte of codebook entry 7 of conv1
byte=$(od -An -tu1 -j "$offset" -N1 "$model_src" | tr -d ' ')
printf '%b' "\\x$(printf %02x $((byte ^ 0x40)))" | dd of="$model_src" bs=1 seek="$offset" conv=notrunc status=none
cmp -s "$model_src" "$tmp/model.net.orig" && fail "the compressed model was not changed"
dest3="$tmp/dest3"
run "$dest3"
if [[ $status != 0 ]]; then pass "tampered mirror: exit $status"; else fail "tampered mirror: exit 0"; fi
grep -q "$image: SHA-256 mismatch: expected ${sums[image_i]}, got $tampered_sum" "$tmp/out" &&
  pass "tampered image: message names the file and both sums" ||
  { fail "tampered image: message"; cat "$tmp/out"; }
grep -q "$model: SHA-256 mismatch: expected ${sums[model_i]}, got [0-9a-f]\{64\}" "$tmp/out" &&
  pass "tampered model: message names the file and both sums" ||
  { fail "tampered model: message"; cat "$tmp/out"; }
for f in "$image" "$model"; do
  [[ ! -e $dest3/$f ]] || fail "tampered mirror: $f exists under its final name"
done
leftover=$(find "$dest3" -name '*.part')
[[ -z $leftover ]] || fail "tampered mirror: temporary files left: $leftover"
good=$(find "$dest3" -type f | wc -l)
[[ $good == $((total - 2)) ]] && pass "tampered mirror: the other $good files are in place" ||
  fail "tampered mirror: $good files in place, expected $((total - 2))"
rm "$image_src"
ln -s "$shared/$image" "$image_src"
cp "$tmp/model.net.orig" "$model_src"

# 4. Truncated file under the final name, and a partial earlier download.
truncated=data/GardensPointWalking/night_right/Image007.jpg
partial=data/GardensPointWalking/day_left/Image150.jpg
head -c 1000 "$shared/$truncated" > "$dest/$truncated"
rm "$dest/$partial"
partial_tmp="$dest/$(dirname "$partial")/.$(basename "$partial").part"
head -c 2000 "$shared/$partial" > "$partial_tmp"
run "$dest"
if [[ $status == 0 ]] && check_layout "$dest"; then
  pass "truncated and partial files replaced"
else
  fail "truncated/partial (exit $status)"; cat "$tmp/out"
fi
grep -q "$truncated: present with the wrong SHA-256" "$tmp/out" || fail "truncated file not reported"
grep -q "2 downloaded and verified" "$tmp/out" || fail "expected 2 downloads: $(tail -1 "$tmp/out")"
[[ ! -e $partial_tmp ]] || fail "the partial download $partial_tmp is still there"

if ((failures)); then
  echo "fetch_data_test: $failures check(s) failed"
  exit 1
fi
echo "fetch_data_test: all checks passed"
