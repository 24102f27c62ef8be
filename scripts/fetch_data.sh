#!/usr/bin/env bash
# Downloads Gardens Point Walking (day_left, day_right, night_right and the VPR-Bench ground-truth
# .npy) and SqueezeNet v1.0 (Caffe deploy.prototxt, LICENCE, dense .caffemodel) from their original
# publishers, checks every file against the SHA-256 sums kept in scripts/data.sha256, and lays them
# out like the shared data folder, so that VPRFILTER_SHARED=DIR works for the model cards and
# configs that use these files. Run with --help for the options.
#
# Needs the Debian packages curl and coreutils (sha256sum), and python3 to decode the SqueezeNet
# weights (only when the .caffemodel has to be made). Nothing is installed: --check-deps lists what
# is missing with the apt-get command to install it.
#
# The download from the real publishers has not been run where this was written (no internet);
# tests/scripts/fetch_data_test.sh checks the checksum and layout logic offline with a file:// mirror.
set -euo pipefail

root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
manifest="$root/scripts/data.sha256"
dest="${VPRFILTER_SHARED:-$root/../shared}"
base="${VPRFILTER_DATA_MIRROR:-https://raw.githubusercontent.com}"
verify_only=0

usage() {
  cat <<EOF
Usage: scripts/fetch_data.sh [--dest DIR] [--mirror URL] [--verify] [--check-deps] [--help]

Fetches Gardens Point Walking (data/GardensPointWalking/{day_left,day_right,night_right}/ImageNNN.jpg
and vprbench_ground_truth_new.npy) and SqueezeNet v1.0 (models/squeezenet_v1.0/
SqueezeNet_deploy.prototxt, LICENCE, squeezenet_v1.0_dc.caffemodel) into DIR, laid out like the
shared data folder: afterwards VPRFILTER_SHARED=DIR works for models/squeezenet_v1.0_caffe.json and
configs/gardens_point_*.json.

Sources (pinned commits, see scripts/data.sha256):
  github.com/aghagol/loop-detection          the 600 Gardens Point Walking images
  github.com/MubarizZaffar/VPR-Bench         vprbench_ground_truth_new.npy
  github.com/songhan/SqueezeNet-Deep-Compression
                                             SqueezeNet_deploy.prototxt, LICENCE, and
                                             compressed_SqueezeNet.net, decoded here to the dense
                                             squeezenet_v1.0_dc.caffemodel (needs python3)
Not fetched: squeezenet_v1.0_dc.onnx (no original publisher: it was exported from the same
weights), so models/squeezenet_v1.0_onnx.json does not work with DIR; nor the other shared folders.

Every file is checked against its SHA-256 in scripts/data.sha256. A file already present with the
right sum is not downloaded again; one with a wrong sum is downloaded again. Downloads go to a
temporary name (.NAME.part beside the file) and are renamed only after the check; a mismatch
deletes the download, names the file and both sums, and the script exits with status 1.

Options:
  --dest DIR     target folder (default: \$VPRFILTER_SHARED, else ../shared beside the repository;
                 now: $dest)
  --mirror URL   download base instead of https://raw.githubusercontent.com (also
                 \$VPRFILTER_DATA_MIRROR); a file's URL is BASE/<owner>/<repo>/<commit>/<path>,
                 e.g. file:///srv/mirror or https://example.org/raw
  --verify       only check the files present in DIR; download nothing (exit 1 if any is missing
                 or wrong)
  --check-deps   list the missing programs (with the Debian packages to install) and exit
  --help         this text

Exit status: 0 when every file is present with the right sum, 1 when a download or a check failed,
2 for a usage error.
EOF
}

die_usage() { echo "fetch_data.sh: $*" >&2; echo "Run scripts/fetch_data.sh --help." >&2; exit 2; }

# Program -> Debian package.
check_deps() {
  local missing=() need_python=$1
  command -v curl > /dev/null || missing+=("curl (package curl)")
  command -v sha256sum > /dev/null || missing+=("sha256sum (package coreutils)")
  if [[ $need_python == 1 ]]; then
    command -v python3 > /dev/null || missing+=("python3 (package python3)")
  fi
  if ((${#missing[@]})); then
    echo "fetch_data.sh: missing programs:" >&2
    printf '  %s\n' "${missing[@]}" >&2
    echo "Install them with: sudo apt-get install -y curl coreutils python3" >&2
    return 1
  fi
}

while (($#)); do
  case "$1" in
    --dest) (($# >= 2)) || die_usage "--dest needs a folder"; dest=$2; shift 2 ;;
    --dest=*) dest=${1#--dest=}; shift ;;
    --mirror) (($# >= 2)) || die_usage "--mirror needs a URL"; base=$2; shift 2 ;;
    --mirror=*) base=${1#--mirror=}; shift ;;
    --verify) verify_only=1; shift ;;
    --check-deps) if check_deps 1; then echo "fetch_data.sh: curl, sha256sum and python3 found"; exit 0; else exit 1; fi ;;
    -h | --help) usage; exit 0 ;;
    *) die_usage "unknown argument '$1'" ;;
  esac
done
[[ -n $dest ]] || die_usage "--dest is empty"
base=${base%/}
[[ -f $manifest ]] || { echo "fetch_data.sh: $manifest is missing" >&2; exit 1; }

# The manifest: sum, destination (relative), how:source.
sums=() paths=() hows=() sources=()
while read -r sum path spec; do
  [[ -z $sum || $sum == \#* ]] && continue
  if [[ ! $sum =~ ^[0-9a-f]{64}$ || -z $path || $spec != *:* || $path == /* || $path == *..* ]]; then
    echo "fetch_data.sh: malformed line in $manifest: $sum $path $spec" >&2
    exit 1
  fi
  sums+=("$sum") paths+=("$path") hows+=("${spec%%:*}") sources+=("${spec#*:}")
done < "$manifest"
total=${#paths[@]}

# sum_files FILE...: fills `got` (file -> SHA-256) in one sha256sum run; unreadable files are absent.
declare -A got
sum_files() {
  got=()
  (($#)) || return 0
  local s f
  while read -r s f; do got["$f"]=$s; done < <(sha256sum -- "$@" 2> /dev/null || true)
}
part_of() { part="${1%/*}/.${1##*/}.part"; }  # sets `part`: the temporary name of a file

# 1. What is already there.
existing=()
for i in "${!paths[@]}"; do
  [[ -f $dest/${paths[i]} ]] && existing+=("$dest/${paths[i]}")
done
sum_files "${existing[@]}"
todo=()
present=0
for i in "${!paths[@]}"; do
  f="$dest/${paths[i]}"
  if [[ -f $f ]]; then
    if [[ ${got[$f]:-} == "${sums[i]}" ]]; then
      present=$((present + 1))
      continue
    fi
    echo "${paths[i]}: present with the wrong SHA-256 (${got[$f]:-unreadable}, expected ${sums[i]}): fetching it again" >&2
  fi
  todo+=("$i")
done

if ((verify_only)); then
  for i in "${todo[@]}"; do
    [[ -f $dest/${paths[i]} ]] || echo "${paths[i]}: missing" >&2
  done
  echo "fetch_data.sh: $present of $total files present with the right SHA-256 in $dest"
  ((present == total)) && exit 0 || exit 1
fi

if ((${#todo[@]} == 0)); then
  echo "fetch_data.sh: all $total files present with the right SHA-256 in $dest; nothing downloaded"
  exit 0
fi

need_python=0
for i in "${todo[@]}"; do [[ ${hows[i]} == squeezenet-dc ]] && need_python=1; done
check_deps "$need_python" || exit 1
for i in "${todo[@]}"; do
  case "${hows[i]}" in get | squeezenet-dc) ;; *)
    echo "fetch_data.sh: unknown method '${hows[i]}' for ${paths[i]} in $manifest" >&2; exit 1 ;;
  esac
done

mkdir -p -- "$dest" || { echo "fetch_data.sh: cannot create $dest" >&2; exit 1; }
work=$(mktemp -d "${TMPDIR:-/tmp}/vprfilter_fetch.XXXXXX")
trap 'rm -rf -- "$work"' EXIT

# 2. Download into the temporary names, one curl for all files (it goes on after a failed file).
echo "fetch_data.sh: downloading ${#todo[@]} of $total files from $base into $dest"
: > "$work/curl.cfg"
declare -A made
for i in "${todo[@]}"; do
  f="$dest/${paths[i]}"
  if [[ -z ${made[${f%/*}]:-} ]]; then mkdir -p -- "${f%/*}"; made[${f%/*}]=1; fi
  part_of "$f"
  rm -f -- "$part"  # a partial earlier download is never resumed
  [[ ${hows[i]} == squeezenet-dc ]] && part="$work/download.$i"
  url="$base/${sources[i]}"
  printf 'url = "%s"\noutput = "%s"\n' "$url" "$part" >> "$work/curl.cfg"
done
curl --fail --silent --show-error --location --retry 3 --connect-timeout 30 -K "$work/curl.cfg" ||
  true  # every file is checked below; a failed one is missing or has the wrong sum

# SqueezeNet v1.0: the Deep Compression format of songhan/SqueezeNet-Deep-Compression (its
# decode.py, without Caffe): per conv layer in prototxt order, uint32 counts of stored weights,
# then per layer a codebook of 256 float32 (code 0 = 0.0), the float32 biases, one uint8 code per
# stored weight, and 4-bit gaps (low nibble first) to the previous stored position. Written as a
# Caffe NetParameter with the layer names, types and blobs (shape, data) only.
decode_squeezenet() {
  python3 - "$1" "$2" << 'PYTHON'
import struct, sys
layers = [("conv1", 96, 3, 7)]
cin = 96
for n, squeeze, expand in [(2, 16, 64), (3, 16, 64), (4, 32, 128), (5, 32, 128),
                           (6, 48, 192), (7, 48, 192), (8, 64, 256), (9, 64, 256)]:
    layers += [(f"fire{n}/conv1x1_1", squeeze, cin, 1), (f"fire{n}/conv1x1_2", expand, squeeze, 1),
               (f"fire{n}/conv3x3_2", expand, squeeze, 3)]
    cin = 2 * expand
layers.append(("conv_final", 1000, 512, 1))
src = open(sys.argv[1], "rb").read()
pos = 0
def take(n):
    global pos
    if pos + n > len(src):
        sys.exit(f"{sys.argv[1]}: truncated ({len(src)} bytes)")
    pos += n
    return src[pos - n:pos]
def varint(v):
    out = bytearray()
    while True:
        if v < 0x80:
            out.append(v)
            return bytes(out)
        out.append(v & 0x7F | 0x80)
        v >>= 7
def field(number, payload):  # a length-delimited protobuf field
    return varint(number << 3 | 2) + varint(len(payload)) + payload
def blob(dims, data):
    return field(7, field(1, b"".join(varint(d) for d in dims))) + field(5, data)
counts = struct.unpack(f"<{len(layers)}I", take(4 * len(layers)))
net = field(1, b"FireNet")
for (name, out, cin, k), n in zip(layers, counts):
    book = take(256 * 4)
    bias = take(out * 4)
    codes_in = take(n)
    gaps = take((n - 1) // 2 + 1) if n else b""
    size = out * cin * k * k
    codes = bytearray(size)
    p = -1
    for t in range(n):
        g = gaps[t >> 1]
        p += (g & 15 if t % 2 == 0 else g >> 4) + 1
        if p >= size:
            sys.exit(f"{sys.argv[1]}: layer {name}: position {p} past its {size} weights")
        codes[p] = codes_in[t]
    words = [book[4 * c:4 * c + 4] for c in range(256)]
    weights = b"".join(words[c] for c in codes)
    net += field(100, field(1, name.encode()) + field(2, b"Convolution") +
                 field(7, blob([out, cin, k, k], weights)) + field(7, blob([out], bias)))
if pos != len(src):
    sys.exit(f"{sys.argv[1]}: {len(src) - pos} bytes left over after the last layer")
open(sys.argv[2], "wb").write(net)
PYTHON
}

# 3. Check, then rename into place. Decoding first, then one sha256sum run over all downloads.
for i in "${todo[@]}"; do
  [[ ${hows[i]} == squeezenet-dc && -f $work/download.$i ]] || continue
  part_of "$dest/${paths[i]}"
  if ! decode_squeezenet "$work/download.$i" "$part"; then
    echo "ERROR: ${paths[i]}: decoding $base/${sources[i]} failed" >&2
    rm -f -- "$part"
    touch "$work/undecodable.$i"
  fi
done
parts=()
for i in "${todo[@]}"; do
  part_of "$dest/${paths[i]}"
  [[ -f $part ]] && parts+=("$part")
done
sum_files "${parts[@]}"
failed=0 fetched=0
for i in "${todo[@]}"; do
  f="$dest/${paths[i]}"
  part_of "$f"
  url="$base/${sources[i]}"
  if [[ -e $work/undecodable.$i ]]; then
    failed=$((failed + 1))
    continue
  fi
  if [[ ! -f $part ]]; then
    echo "ERROR: ${paths[i]}: download of $url failed" >&2
    failed=$((failed + 1))
    continue
  fi
  if [[ ${got[$part]:-} != "${sums[i]}" ]]; then
    what="the download of $url"
    [[ ${hows[i]} == squeezenet-dc ]] && what="the file decoded from $url"
    echo "ERROR: ${paths[i]}: SHA-256 mismatch: expected ${sums[i]}, got ${got[$part]:-unreadable} ($what); deleted" >&2
    rm -f -- "$part"
    failed=$((failed + 1))
    continue
  fi
  mv -f -- "$part" "$f"
  fetched=$((fetched + 1))
done

echo "fetch_data.sh: $present files were present, $fetched downloaded and verified, $failed failed (of $total) in $dest"
((failed == 0)) || exit 1
