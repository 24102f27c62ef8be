#!/usr/bin/env python3
"""NetworkOptions::precision bf16 against f32 in one process, pass by pass (issue 22, item 6).

On a shared machine the load changes from second to second; onnx_forward_bench processes
alternating (bench/bf16_compare.sh) pair only whole runs. Here both networks are loaded once and
each round times one f32 pass and then one bf16 pass on the same random batch, so the two sides of
a round see nearly the same load. Reported per model: the best pass of each precision, the median
of the per-round ratios f32 time / bf16 time, and the bf16 descriptors' difference from f32 on
that batch (max |bf16 - f32| / max |f32| per image, worst image; smallest cosine).

  PYTHONPATH=build/python /usr/bin/python3 bench/bf16_alternate.py MODEL.onnx [MODEL.onnx ...]
      [--batch 8] [--rounds 10] [--threads 2] [--layer descriptor]
"""

import argparse
import os
import statistics
import time

import numpy as np

import vprfilter


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("models", nargs="+")
    parser.add_argument("--batch", type=int, nargs="+", default=[8],
                        help="one batch size, or one per model")
    parser.add_argument("--rounds", type=int, default=10)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--layer", default="descriptor")
    args = parser.parse_args()
    batches = args.batch * len(args.models) if len(args.batch) == 1 else args.batch
    print(f"load average {os.getloadavg()[0]:.2f} at the start; {args.threads} threads; "
          f"{os.cpu_count()} cores; {args.rounds} rounds")
    print("| model | batch | f32 img/s (best) | bf16 img/s (best) | speed-up (best) | "
          "speed-up (median of rounds) | max rel. diff | min cosine |")
    print("|---|---|---|---|---|---|---|---|")
    for path, batch in zip(args.models, batches):
        nets = {p: vprfilter.Network(path, num_threads=args.threads, precision=p)
                for p in ("f32", "bf16")}
        f32 = nets["f32"]
        x = np.random.default_rng(1).uniform(0, 1, (batch, *f32.input_shape)).astype(np.float32)
        feeds = {f32.input_name: x}
        out = {}
        for p, net in nets.items():
            for _ in range(2):  # warm-up: the plan is built on the first pass
                out[p] = net.forward(feeds, outputs=[args.layer])[args.layer]
        times = {"f32": [], "bf16": []}
        for _ in range(args.rounds):
            for p, net in nets.items():
                start = time.perf_counter()
                net.forward(feeds, outputs=[args.layer])
                times[p].append(time.perf_counter() - start)
        a = out["f32"].reshape(batch, -1).astype(np.float64)
        b = out["bf16"].reshape(batch, -1).astype(np.float64)
        rel = (np.abs(b - a).max(axis=1) / np.abs(a).max(axis=1)).max()
        norms = np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1)
        cos = (np.sum(a * b, axis=1) / norms).min()
        best = {p: batch / min(t) for p, t in times.items()}
        ratio = statistics.median(f / h for f, h in zip(times["f32"], times["bf16"]))
        print(f"| {os.path.basename(path)} | {batch} | {best['f32']:.2f} | {best['bf16']:.2f} | "
              f"{best['bf16'] / best['f32']:.2f}x | {ratio:.2f}x | {rel:.2e} | {cos:.6f} |",
              flush=True)
    print(f"load average {os.getloadavg()[0]:.2f} at the end")


if __name__ == "__main__":
    main()
