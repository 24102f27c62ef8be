"""Where one calibration set's time goes (issue 11, item 1), from oneDNN's own profiler.

Runs build/bench/calibration_bench twice on the same set: once plain, for the search's wall and
CPU time (how busy the cores were), and once with ONEDNN_VERBOSE=1, which makes oneDNN print every
primitive it executes with its time. The primitives between the bench's header and its "-- end of
the search" line are the search's. Prints the time per primitive kind (convolution, pooling, LRN,
concat, reorder, ...), the convolutions per shape with their GFLOP/s, and what remains of the
profiled run's wall time outside oneDNN (our code: the C1 update's bookkeeping, descriptors,
objective, copies, and threads waiting).

    /usr/bin/python3 bench/calibration_profile.py [--build build] [--model hybridnet|squeezenet]
                                                  [--cap 0.5]
"""
import argparse
import collections
import os
import re
import subprocess
import sys


def run(bench, model, cap, verbose):
    env = dict(os.environ, OMP_WAIT_POLICY=os.environ.get("OMP_WAIT_POLICY", "PASSIVE"))
    if verbose:
        env["ONEDNN_VERBOSE"] = "1"
    cmd = [bench, "--model", model, "--cap", str(cap), "--naive-samples", "1"]
    out = subprocess.run(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                         text=True, check=False)
    if out.returncode != 0:
        sys.exit("calibration_profile: {} failed:\n{}".format(" ".join(cmd), out.stdout[-2000:]))
    return out.stdout.splitlines()


def conv_flops(desc):
    """2 x MACs of a convolution from oneDNN's problem descriptor (mb.._g.._ic..oc.._ih..oh..kh..)."""
    v = {k: int(n) for k, n in re.findall(r"([a-z]+)(\d+)", desc)}
    groups = v.get("g", 1)
    return (2.0 * v["mb"] * v["oc"] * v["oh"] * v["ow"] * (v["ic"] // groups) * v["kh"] * v["kw"])


def main():
    here = os.path.dirname(os.path.abspath(__file__))
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--build", default=os.path.join(here, "..", "build"))
    parser.add_argument("--model", default="hybridnet", choices=["hybridnet", "squeezenet"])
    parser.add_argument("--cap", type=float, default=0.5)
    args = parser.parse_args()
    bench = os.path.join(args.build, "bench", "calibration_bench")
    if not os.access(bench, os.X_OK):
        sys.exit("calibration_profile: {} is missing: cmake --build {} --target calibration_bench"
                 .format(bench, args.build))

    def end_of_search(lines):
        return next((float(m.group(1)), float(m.group(2)), int(m.group(3))) for line in lines
                    for m in [re.match(r"-- end of the search \(([\d.]+) s, ([\d.]+) CPU s on "
                                       r"(\d+) threads\)", line)] if m)

    plain_wall, cpu, threads = end_of_search(run(bench, args.model, args.cap, False))
    lines = run(bench, args.model, args.cap, True)
    wall = end_of_search(lines)[0]  # the profiled run's own, so that the shares add up
    start = next(i for i, line in enumerate(lines) if line.startswith("== "))
    end = next(i for i, line in enumerate(lines) if line.startswith("-- end of the search"))
    kinds = collections.defaultdict(lambda: [0.0, 0])
    convs = collections.defaultdict(lambda: [0.0, 0])
    for line in lines[start:end]:
        if not line.startswith("onednn_verbose,exec,"):
            continue
        fields = line.split(",")
        kind, desc, ms = fields[3], fields[-2], float(fields[-1])
        kinds[kind][0] += ms
        kinds[kind][1] += 1
        if kind == "convolution":
            convs[desc][0] += ms
            convs[desc][1] += 1
    onednn = sum(t for t, _ in kinds.values()) / 1e3
    print(lines[start])
    print("plain run: search {:.1f} s wall, {:.1f} CPU s on {} threads (cores busy {:.0f} %); "
          "profiled run: search {:.1f} s wall, oneDNN primitives {:.1f} s"
          .format(plain_wall, cpu, threads, 100 * cpu / (plain_wall * threads), wall, onednn))
    print("\n| phase | seconds | share of wall | executions |\n|---|---|---|---|")
    for kind, (ms, count) in sorted(kinds.items(), key=lambda kv: -kv[1][0]):
        print("| {} | {:.2f} | {:.1f} % | {} |".format(kind, ms / 1e3, 100 * ms / 1e3 / wall,
                                                      count))
    print("| outside oneDNN (our code, waits) | {:.2f} | {:.1f} % | |".format(
        wall - onednn, 100 * (wall - onednn) / wall))
    print("\n| convolution (oneDNN problem) | seconds | executions | GFLOP/s |\n|---|---|---|---|")
    for desc, (ms, count) in sorted(convs.items(), key=lambda kv: -kv[1][0])[:10]:
        print("| `{}` | {:.2f} | {} | {:.1f} |".format(desc, ms / 1e3, count,
                                                    conv_flops(desc) * count / (ms / 1e3) / 1e9))


if __name__ == "__main__":
    main()
