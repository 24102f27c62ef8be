"""Exports every family and compares ONNX Runtime (bench/ort/ort_reference.js) against
PyTorch's own forward pass on the descriptor and every recorded intermediate (issue 22).

    /usr/bin/python3 models/export/verify_exports.py --ort BUILD/ort [--work DIR] [--full]
        [--families a,b] [--opset 17]

--ort: a folder with node_modules/onnxruntime-node (bench/ort_compare.sh installs one with
`npm install --ignore-scripts` from bench/ort/package.json). Small variants: the family's size
and its other size, each with batch 1 and with a dynamic batch (run at batch 2). --full: the
full variants at their default size, batch 1. Each export runs in a child process, so that its
peak memory (ru_maxrss) and time are its own. Prints markdown tables; writes DIR/results.json.
"""
import argparse
import collections
import json
import os
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(os.path.dirname(HERE))
RUNNER = os.path.join(REPO, "bench", "ort", "ort_reference.js")


def child(family, variant, size, dynamic, opset, work, ort_dir):
    """One export + comparison; returns a dict (runs in the child process)."""
    import numpy as np
    import onnx
    import torch
    sys.path.insert(0, HERE)
    import export_onnx
    import vpr_architectures as va

    tag = f"{family}_{variant}_{size[0]}x{size[1]}" + ("_dyn" if dynamic else "")
    path = os.path.join(work, tag + ".onnx")
    start = time.time()
    model, meta = export_onnx.export(family, variant, size, path, opset, dynamic_batch=dynamic)
    export_s = time.time() - start
    batch = 2 if dynamic else 1
    x = va.images(batch, *size)  # seeded, normalised
    taps = {}
    with torch.no_grad():
        ref = {"descriptor": model(x, taps).numpy()}
    ref.update({n: taps[n].numpy() for n in meta["intermediates"]})
    np.save(os.path.join(work, tag + ".input.npy"), x.numpy())
    out_dir = os.path.join(work, tag)
    env = dict(os.environ, NODE_PATH=os.path.join(ort_dir, "node_modules"))
    start = time.time()
    proc = subprocess.run(["node", RUNNER, path, os.path.join(work, tag + ".input.npy"), out_dir,
                           *ref], env=env, capture_output=True, text=True)
    if proc.returncode:
        return {"tag": tag, "error": proc.stderr.strip()}
    ort_s = time.time() - start
    errors = {}
    for name, want in ref.items():
        got = np.load(os.path.join(out_dir, name + ".npy"))
        if got.shape != want.shape:
            errors[name] = float("inf")  # a shape mismatch
            continue
        errors[name] = float(np.abs(got - want).max() / max(np.abs(want).max(), 1e-30))
    d = ref["descriptor"]
    ops = collections.Counter(n.op_type for n in onnx.load(path).graph.node)
    return {
        "tag": tag, "family": family, "variant": variant, "size": list(size),
        "dynamic": dynamic, "batch": batch, "mb": os.path.getsize(path) / 1e6,
        "parameters": meta["parameters"], "dim": int(d.shape[1]), "export_s": export_s,
        "ort_s": ort_s, "rel_err": errors, "ops": dict(ops),
        # Degenerate outputs would hide errors: the two images' descriptors must differ.
        "cos01": float(d[0] @ d[1]) if batch > 1 else None,
        "desc_std": float(d.std()),
    }


def run_child(args, family, variant, size, dynamic):
    cmd = [sys.executable, __file__, "--child", json.dumps([family, variant, size, dynamic]),
           "--opset", str(args.opset), "--work", args.work, "--ort", args.ort]
    start = time.time()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True)
    out = proc.stdout.read()
    _, status, usage = os.wait4(proc.pid, 0)
    try:
        result = json.loads(out.strip().splitlines()[-1])
    except (ValueError, IndexError):
        result = {"tag": f"{family} {variant} {size}", "error": f"child exit status {status}"}
    result["wall_s"] = time.time() - start
    result["peak_gb"] = usage.ru_maxrss / 2 ** 20  # KiB -> GiB, this export's child only
    return result


def report(results):
    print("| export | MB | params | D | max rel. error (descriptor; worst intermediate) "
          "| cos(d0, d1) | export s | peak GB |")
    print("|---|---|---|---|---|---|---|---|")
    for r in results:
        if "error" in r:
            print(f"| {r['tag']} | FAILED: {r['error'][-300:]} |")
            continue
        errs = r["rel_err"]
        worst = max((e for n, e in errs.items() if n != "descriptor"), key=float)
        cos = "" if r["cos01"] is None else f"{r['cos01']:.4f}"
        print(f"| {r['tag']} | {r['mb']:.2f} | {r['parameters']} | {r['dim']} | "
              f"{errs['descriptor']:.1e}; {worst:.1e} | {cos} | {r['export_s']:.1f} | "
              f"{r['peak_gb']:.2f} |")


def op_table(results):
    """ONNX op types per family: the count in the first (native size, batch 1) export, and a
    mark for op types that only other exports of the family add (r: the other size at batch 1,
    d: a dynamic batch at the native size)."""
    fams = list(dict.fromkeys(r["family"] for r in results if "ops" in r))
    first, extra = {}, collections.defaultdict(set)
    for r in results:
        if "ops" not in r:
            continue
        base = first.setdefault(r["family"], r)
        for op in r["ops"]:
            if op not in base["ops"] and r["dynamic"] != (r["size"] != base["size"]):
                extra[(r["family"], op)].add("d" if r["dynamic"] else "r")
    ops = sorted({op for r in results if "ops" in r for op in r["ops"]})
    print("| op | " + " | ".join(fams) + " |")
    print("|---|" + "---|" * len(fams))
    for op in ops:
        cells = []
        for f in fams:
            n = first[f]["ops"].get(op)
            mark = "".join(sorted(extra.get((f, op), ())))
            cells.append(str(n) if n else (f"({mark})" if mark else ""))
        print(f"| {op} | " + " | ".join(cells) + " |")
    print("| nodes | " + " | ".join(str(sum(first[f]["ops"].values())) for f in fams) + " |")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--ort", default=os.path.join(REPO, "build", "ort"))
    ap.add_argument("--work", default=os.path.join(REPO, "build", "onnx_export"))
    ap.add_argument("--families", help="comma-separated (default: all)")
    ap.add_argument("--opset", type=int, default=17)
    ap.add_argument("--full", action="store_true", help="the full variants instead of small")
    ap.add_argument("--table", action="store_true", help="only print the tables of DIR's results")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args()
    os.makedirs(args.work, exist_ok=True)
    if args.child:
        family, variant, size, dynamic = json.loads(args.child)
        print(json.dumps(child(family, variant, size, dynamic, args.opset, args.work, args.ort)))
        return
    name = "results_full.json" if args.full else "results.json"
    if args.table:
        with open(os.path.join(args.work, name)) as f:
            results = json.load(f)
        report(results)
        print()
        op_table(results)
        return
    sys.path.insert(0, HERE)
    from vpr_architectures import FAMILIES  # only the table: the parent stays light
    families = args.families.split(",") if args.families else list(FAMILIES)
    results = []
    for family in families:
        _, _, sizes, other = FAMILIES[family]
        if args.full:
            runs = [(sizes["full"], False)]
        else:
            runs = [(s, d) for s in (sizes["small"], other) for d in (False, True)]
        for size, dynamic in runs:
            r = run_child(args, family, "full" if args.full else "small", list(size), dynamic)
            print(r.get("tag"), "error" if "error" in r else r["rel_err"]["descriptor"],
                  file=sys.stderr, flush=True)
            results.append(r)
    with open(os.path.join(args.work, name), "w") as f:
        json.dump(results, f, indent=1)
    report(results)
    print()
    op_table(results)
    bad = [r for r in results if "error" in r or max(r["rel_err"].values(), key=float) >= 1e-4]
    print(f"\n{len(results) - len(bad)} passed, {len(bad)} failed")
    sys.exit(1 if bad else 0)


if __name__ == "__main__":
    main()
