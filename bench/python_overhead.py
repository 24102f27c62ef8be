#!/usr/bin/python3
"""Python overhead of Describer.describe against the C++ call on the same images.

Requirement: `Describer.describe` from Python vs the C++ call on the same 64 images, within 3 %.

The C++ side is build/bench/describer_call_bench (bench/describer_call_bench.cc): the best-of-R
seconds of one Describer::DescribePixels call on the first N images of a folder (natural order),
decoded with cv::imread, resized to the first image's size, as one N x H x W x 3 uint8 BGR buffer.
This script builds the same array with numpy (cv2.imread, cv2.resize), times d.describe(array)
best of R in this process, and runs the C++ binary; the two sides alternate over --rounds rounds
(the machine is shared and noisy: one run, interleaved, best of several) and the best time of
each side is compared. The same is done for a list of image files (d.describe(paths) against
Describer::DescribeFiles, decoding included, descriptor cache off on both sides).

The descriptors are checked: the Python result equals a second d.describe of the same array, and
equals the C++ binary's output (written as .npy) bit for bit.

With --localize it compares online localization instead (requirement: Python within 10 % of the
CLI's frames/s, quiet and beside 2 busy processes, default environment). A database of --images
is built once with `vprfilter build-database`; the frames are the first --frames images of
--queries. Each side runs in a fresh process of its own, in the default environment (the
caller's, without OMP_WAIT_POLICY and OMP_NUM_THREADS): `Localizer.open(db).localize(path)` frame
by frame in /usr/bin/python3, timed in the loop after one warm-up frame, against `vprfilter
localize --database db --images DIR` (one frame per forward pass as well), timed as the whole
process with --frames + 1 frames minus the whole process with 1 frame (startup, model load and the
first frame cancel). The sides alternate for --rounds rounds, first quiet, then with 2 busy
processes (`yes > /dev/null`) beside them; the verdict compares the median frames/s of each side.

Needs Debian's Python (/usr/bin/python3) with python3-numpy and python3-opencv, and the vprfilter
package; from the repository root after a build:
  PYTHONPATH=build/python /usr/bin/python3 bench/python_overhead.py [--threads 2]
  PYTHONPATH=build/python /usr/bin/python3 bench/python_overhead.py --localize [--rounds 5]
Exits 0 when both overheads are within --limit percent, 1 otherwise, 77 without the data.
"""

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import vprfilter  # before cv2, which would load OpenMP with its default wait policy first

import cv2  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("VPRFILTER_SHARED", ROOT.parent / "shared"))



def load_pixels(paths):
    """N x H x W x 3 uint8 BGR, every image resized to the first one's size (as the C++ side)."""
    first = cv2.imread(paths[0])
    height, width = first.shape[:2]
    pixels = np.empty((len(paths), height, width, 3), dtype=np.uint8)
    for i, path in enumerate(paths):
        image = cv2.imread(path)
        if image.shape[:2] != (height, width):
            image = cv2.resize(image, (width, height))  # bilinear, as cv::resize's default
        pixels[i] = image
    return pixels


def best_of(repeats, call):
    """(best seconds, last result) of `repeats` calls."""
    best, result = float("inf"), None
    for _ in range(repeats):
        start = time.perf_counter()
        result = call()
        best = min(best, time.perf_counter() - start)
    return best, result


def run_cpp(args, npy, mode):
    command = [args.cpp_bench, args.model, args.layer, args.images, str(args.count),
               str(args.repeats), str(args.threads), npy] + ([mode] if mode == "files" else [])
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode != 0:
        sys.exit("error: {} failed ({}):\n{}".format(" ".join(command), done.returncode,
                                                     done.stderr))
    return float(done.stdout.strip().splitlines()[-1])


def report(name, python_times, cpp_times, limit):
    py_best, cpp_best = min(python_times), min(cpp_times)
    overhead = 100.0 * (py_best / cpp_best - 1.0)
    within = overhead <= limit
    print("{}: Python {:.4f} s, C++ {:.4f} s (best of {} rounds), overhead {:+.2f} % -> {}".format(
        name, py_best, cpp_best, len(python_times), overhead,
        "within {:g} %".format(limit) if within else "ABOVE {:g} %".format(limit)))
    print("  rounds, Python: {}".format(" ".join("{:.4f}".format(t) for t in python_times)))
    print("  rounds, C++:    {}".format(" ".join("{:.4f}".format(t) for t in cpp_times)))
    # Each round's two sides ran back to back: their ratio is less exposed to the machine's slow
    # phases than the ratio of the two bests (printed for information; the verdict uses the bests).
    ratios = sorted(p / c for p, c in zip(python_times, cpp_times))
    print("  per-round overhead, median: {:+.2f} % (range {:+.2f} .. {:+.2f} %)".format(
        100.0 * (float(np.median(ratios)) - 1.0), 100.0 * (ratios[0] - 1.0),
        100.0 * (ratios[-1] - 1.0)))
    return within


# The Python side of --localize, run as its own process: prints frames/s of the loop.
LOCALIZE_CHILD = """
import sys, time
import vprfilter
paths = sys.argv[2:]
loc = vprfilter.Localizer.open(sys.argv[1])
loc.localize(paths[0])  # warm-up: oneDNN primitives are created on the first frame
start = time.perf_counter()
for path in paths[1:]:
    loc.localize(path)
print(len(paths[1:]) / (time.perf_counter() - start))
print(vprfilter.__version_info__["omp_wait_policy"], vprfilter.__version_info__["omp_wait_policy_origin"])
"""


def default_environment():
    """The caller's environment as a user has it: no OpenMP policy or thread count chosen."""
    return {k: v for k, v in os.environ.items() if k not in ("OMP_WAIT_POLICY", "OMP_NUM_THREADS")}


def localize_comparison(args):
    """Python Localizer.localize against `vprfilter localize`, frames/s, quiet and busy."""
    if not Path(args.cli).exists():
        sys.exit("error: {} not found (cmake --build build --target vprfilter_cli)".format(args.cli))
    env = default_environment()
    queries = vprfilter.list_images(args.queries)[:args.frames + 1]
    ok = True
    with tempfile.TemporaryDirectory(prefix="python_localize.") as scratch:
        scratch = Path(scratch)
        database = scratch / "references.vpr"
        subprocess.run([args.cli, "build-database", "--model", args.model, "--layer", args.layer,
                        "--images", args.images, "--out", str(database), "--quiet"],
                       env=env, check=True)
        folders = {}
        for name, frames in (("all", queries), ("one", queries[:1])):
            folders[name] = scratch / name
            folders[name].mkdir()
            for i, path in enumerate(frames):
                (folders[name] / "{:04d}{}".format(i, Path(path).suffix)).symlink_to(path)

        def cli_seconds(folder):
            start = time.perf_counter()
            subprocess.run([args.cli, "localize", "--database", str(database), "--images",
                            str(folder), "--out", str(scratch / "out.jsonl"), "--quiet"],
                           env=env, check=True)
            return time.perf_counter() - start

        def cli_fps():
            return args.frames / (cli_seconds(folders["all"]) - cli_seconds(folders["one"]))

        def python_fps():
            done = subprocess.run(["/usr/bin/python3", "-c", LOCALIZE_CHILD, str(database)] +
                                  queries, env=env, capture_output=True, text=True, check=True)
            lines = done.stdout.split("\n")
            return float(lines[0]), lines[1]

        print("localize: {} frames of {} against {} references of {} ({}, {}), default "
              "environment, {} rounds per condition".format(
                  args.frames, args.queries, len(vprfilter.list_images(args.images)), args.images,
                  Path(args.model).stem, args.layer, args.rounds))
        for condition in ("quiet", "beside 2 busy processes"):
            busy = []
            if condition != "quiet":
                busy = [subprocess.Popen("exec yes > /dev/null", shell=True) for _ in range(2)]
            try:
                python_rates, cli_rates, policy = [], [], ""
                for r in range(args.rounds):
                    for side in (("py", "cli") if r % 2 == 0 else ("cli", "py")):
                        if side == "py":
                            rate, policy = python_fps()
                            python_rates.append(rate)
                        else:
                            cli_rates.append(cli_fps())
            finally:
                for p in busy:
                    p.kill()  # the shell; `exec` below makes it the yes process itself
                    p.wait()
            py_median, cli_median = float(np.median(python_rates)), float(np.median(cli_rates))
            ratio = 100.0 * (py_median / cli_median - 1.0)
            within = ratio >= -10.0
            ok &= within
            print("{}: Python {:.1f} frames/s, CLI {:.1f} frames/s (medians), Python {:+.1f} % "
                  "-> {} (Python's OpenMP wait policy: {})".format(
                      condition, py_median, cli_median, ratio,
                      "within 10 %" if within else "MORE THAN 10 % SLOWER", policy))
            print("  rounds, Python: {}".format(" ".join("{:.1f}".format(x) for x in python_rates)))
            print("  rounds, CLI:    {}".format(" ".join("{:.1f}".format(x) for x in cli_rates)))
    return 0 if ok else 1


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", default=str(ROOT / "models" / "squeezenet_v1.0_caffe.json"))
    parser.add_argument("--layer", default="fire9/concat")
    parser.add_argument("--images", default=str(SHARED / "data" / "GardensPointWalking" /
                                                "day_left"))
    parser.add_argument("--count", type=int, default=64, help="images per call")
    parser.add_argument("--repeats", type=int, default=5, help="calls per round (best is kept)")
    parser.add_argument("--rounds", type=int, default=4, help="interleaved rounds per side")
    parser.add_argument("--threads", type=int, default=0, help="forward threads, 0 = all cores")
    parser.add_argument("--cpp-bench", default=str(ROOT / "build" / "bench" /
                                                   "describer_call_bench"))
    parser.add_argument("--no-files", action="store_true",
                        help="skip the comparison on image files")
    parser.add_argument("--limit", type=float, default=3.0, help="allowed overhead, percent")
    parser.add_argument("--localize", action="store_true",
                        help="compare Localizer.localize with `vprfilter localize` instead")
    parser.add_argument("--queries", default=str(SHARED / "data" / "GardensPointWalking" /
                                                 "night_right"),
                        help="--localize: the frames' folder")
    parser.add_argument("--frames", type=int, default=60, help="--localize: frames timed")
    parser.add_argument("--cli", default=str(ROOT / "build" / "tools" / "vprfilter"))
    args = parser.parse_args()
    for path in (args.model, args.images) + ((args.queries,) if args.localize else ()):
        if not Path(path).exists():
            print("skipped: {} does not exist (set VPRFILTER_SHARED)".format(path),
                  file=sys.stderr)
            return 77
    if args.localize:
        return localize_comparison(args)
    if not Path(args.cpp_bench).exists():
        sys.exit("error: {} not found (cmake --build build --target describer_call_bench)"
                 .format(args.cpp_bench))

    paths = vprfilter.list_images(args.images)[:args.count]
    pixels = load_pixels(paths)
    d = vprfilter.Describer(args.model, layer=args.layer, threads=args.threads, cache=False)
    print("{}, {}: {} images of {}x{} from {}, {} threads, best of {} calls x {} rounds".format(
        d.model_name, args.layer, len(paths), pixels.shape[2], pixels.shape[1], args.images,
        args.threads or "all", args.repeats, args.rounds))

    ok = True
    with tempfile.TemporaryDirectory(prefix="python_overhead.") as scratch:
        for mode in ("array",) + (() if args.no_files else ("files",)):
            call = (lambda: d.describe(pixels)) if mode == "array" else (lambda: d.describe(paths))
            call()  # warm-up: oneDNN primitives are created on the first call
            npy = str(Path(scratch) / "cpp_{}.npy".format(mode))
            python_times, cpp_times, result = [], [], None
            for r in range(args.rounds):
                # Alternate which side goes first, so that a slow phase of the machine does not
                # always fall on the same side.
                order = ("py", "cpp") if r % 2 == 0 else ("cpp", "py")
                for side in order:
                    if side == "py":
                        seconds, result = best_of(args.repeats, call)
                        python_times.append(seconds)
                    else:
                        cpp_times.append(run_cpp(args, npy, mode))
            again = call()
            cpp = np.load(npy)
            same_again = np.array_equal(result, again)
            same_cpp = result.shape == cpp.shape and result.dtype == cpp.dtype and \
                np.array_equal(result.view(np.uint32), cpp.view(np.uint32))
            name = ("describe(uint8 array {}x{}x{}x3)".format(*pixels.shape[:3]) if mode == "array"
                    else "describe(list of {} paths)".format(len(paths)))
            ok &= report(name, python_times, cpp_times, args.limit)
            print("  descriptors {}x{}: same as a second Python call: {}; bitwise equal to C++: {}"
                  .format(result.shape[0], result.shape[1], same_again, same_cpp))
            ok &= same_again and same_cpp
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
