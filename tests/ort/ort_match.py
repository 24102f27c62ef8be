"""Our forward pass against ONNX Runtime's on today's VPR architectures (issue 22, item 3).

    PYTHONPATH=build/python /usr/bin/python3 tests/ort/ort_match.py --family resnet50_gem \
        [--variant small|full] [--ort build/ort] [--work DIR] [--json FILE] [--markdown FILE]
        [--sizes default,other] [--batches 1,8] [--threads 0]

For each family (a comma-separated list, or `all`): models/export/export_onnx.py exports it with
seeded random weights and a free batch (--dynamic-batch) at the family's default size and, for
small variants, at its other size (models/export/README.md); seeded test images of batch 8 and
their first image (batch 1) go through ONNX Runtime (bench/ort/ort_reference.js, CPU) and
through vprfilter.Network(...).forward, for the descriptor and every intermediate the export's
metadata lists. The criterion: max |ours - ORT| / max |ORT| <= 1e-4 for every output. Prints a
table per output; --json writes every record, --markdown the table.

Exit status: 0 every output passes, 1 any fails (an import or run error included), 77 skipped:
python3-torch, python3-torchvision, python3-onnx, node or onnxruntime-node (in ORT/node_modules,
scripts/install_ort.sh) is missing. The exports run in a child process, so this process never
loads torch beside the engine.
"""
import argparse
import importlib.util
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(os.path.dirname(HERE))
EXPORT = os.path.join(REPO, "models", "export")
ORT_RUNNER = os.path.join(REPO, "bench", "ort", "ort_reference.js")
ADD_OUTPUT = os.path.join(REPO, "bench", "ort", "onnx_add_output.py")
FAMILIES = ["dinov2_vits14", "dinov2_vitb14_reg", "vit_b_16", "resnet50_gem", "resnet50_mixvpr",
            "dinov2_salad", "dinov2_boq", "vgg16_netvlad", "vgg16_netvlad_pca"]
TOLERANCE = 1e-4
SKIP = 77


def export_child(request):
    """In the child: exports each (size) of one family and writes its seeded input batch; prints
    one JSON line with the paths and metadata."""
    sys.path.insert(0, EXPORT)
    import export_onnx
    import vpr_architectures as va
    import vpr_backbones

    family, variant, which, work, batch = (request[k] for k in
                                           ("family", "variant", "sizes", "work", "batch"))
    # The family table: (summary, builder, {variant: default size}, other size).
    entry = va.FAMILIES[family]
    chosen = {"default": entry[2][variant], "other": entry[3]}
    done = []
    for size in (chosen[w] for w in which):
        tag = f"{family}_{variant}_{size[0]}x{size[1]}"
        path = os.path.join(work, tag + ".onnx")
        start = time.time()
        _, meta = export_onnx.export(family, variant, tuple(size), path, dynamic_batch=True)
        x = vpr_backbones.images(batch, *size).numpy().astype(np.float32)
        np.save(os.path.join(work, tag + ".input.npy"), np.ascontiguousarray(x))
        done.append({"tag": tag, "size": list(size), "path": path, "meta": meta,
                     "export_s": time.time() - start})
    print(json.dumps(done))


def missing_prerequisites(ort_dir):
    missing = [f"Python module {m} (Debian {p})" for m, p in
               [("torch", "python3-torch"), ("torchvision", "python3-torchvision"),
                ("onnx", "python3-onnx")] if importlib.util.find_spec(m) is None]
    if shutil.which("node") is None:
        missing.append("node (Debian nodejs)")
    if not os.path.isdir(os.path.join(ort_dir, "node_modules", "onnxruntime-node")):
        missing.append(f"ONNX Runtime in {ort_dir}/node_modules (scripts/install_ort.sh {ort_dir})")
    return missing


def run(cmd, env=None):
    # A sanitizer runtime preloaded for our module (ctest under scripts/check_sanitizers.sh) is
    # not for node or torch.
    env = dict(env or os.environ)
    env.pop("LD_PRELOAD", None)
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env)
    if proc.returncode:
        raise RuntimeError(f"{os.path.basename(cmd[1])} failed ({proc.returncode}): "
                           f"{proc.stderr.strip()[-2000:]}")
    return proc.stdout


def ort_outputs(model, names, x, out_dir, ort_dir):
    """ONNX Runtime's tensors `names` for input x, as a dict of arrays."""
    os.makedirs(out_dir, exist_ok=True)
    np.save(os.path.join(out_dir, "input.npy"), x)
    env = dict(os.environ, NODE_PATH=os.path.join(ort_dir, "node_modules"))
    run(["node", ORT_RUNNER, model, os.path.join(out_dir, "input.npy"), out_dir, *names], env)
    # ort_reference.js writes names with characters outside [A-Za-z0-9._-] replaced by _.
    safe = {n: "".join(c if c.isalnum() or c in "._-" else "_" for c in n) for n in names}
    return {n: np.load(os.path.join(out_dir, safe[n] + ".npy")) for n in names}


def our_outputs(net, names, x):
    """vprfilter's tensors: a dict name -> array, or name -> error message for a name that
    cannot be computed (asked alone, so that one bad name does not hide the others)."""
    import vprfilter
    try:
        return net.forward({net.input_name: x}, outputs=names)
    except vprfilter.Error:
        pass
    result = {}
    for name in names:
        try:
            result[name] = net.forward({net.input_name: x}, outputs=[name])[name]
        except vprfilter.Error as error:
            result[name] = str(error)
    return result


def compare(ours, ort):
    """A record's error fields: max abs error, max |ORT|, relative error, status."""
    if isinstance(ours, str):
        return {"status": "error", "error": ours}
    if ours.shape != ort.shape:
        return {"status": "fail", "error": f"shape {list(ours.shape)}, ORT {list(ort.shape)}"}
    if not np.isfinite(ours).all():
        return {"status": "fail", "error": "non-finite values in ours"}
    abs_err = float(np.abs(ours.astype(np.float64) - ort).max())
    scale = float(np.abs(ort).max())
    rel = abs_err / scale if scale > 0 else (0.0 if abs_err == 0 else float("inf"))
    return {"max_abs_err": abs_err, "max_abs_ort": scale, "rel_err": rel,
            "status": "pass" if rel <= TOLERANCE else "fail"}


def match_family(family, args, work):
    """Every record (one per export, batch and output) of one family."""
    import vprfilter
    request = {"family": family, "variant": args.variant, "sizes": args.sizes, "work": work,
               "batch": max(args.batches)}
    exports = json.loads(run([sys.executable, os.path.abspath(__file__), "--export-child",
                              json.dumps(request)]).strip().splitlines()[-1])
    records = []
    for e in exports:
        base = {"family": family, "variant": args.variant, "size": "x".join(map(str, e["size"]))}
        meta = e["meta"]
        names = [meta["descriptor"]] + meta["intermediates"]
        try:
            net = vprfilter.Network(e["path"], num_threads=args.threads)
        except vprfilter.Error as error:
            # Not worth running ORT: nothing of ours to compare with.
            records.append(dict(base, batch=None, output="(import)", status="error",
                                error=str(error).replace(work + os.sep, "")))
            continue
        exposed = os.path.join(work, e["tag"] + ".exposed.onnx")
        run([sys.executable, ADD_OUTPUT, "--keep", e["path"], *names, exposed])
        x_all = np.load(os.path.join(work, e["tag"] + ".input.npy"))
        for batch in args.batches:
            x = np.ascontiguousarray(x_all[:batch])
            ort = ort_outputs(exposed, names, x, os.path.join(work, f"{e['tag']}_b{batch}"),
                              args.ort)
            ours = our_outputs(net, names, x)
            for name in names:
                records.append(dict(base, batch=batch, output=name,
                                    shape=list(ort[name].shape), **compare(ours[name], ort[name])))
        del net
    return records


def one_line(text, limit=400):
    """An error message as one table cell: whitespace collapsed, at most `limit` characters."""
    text = " ".join(text.split()).replace("|", "/")
    return text if len(text) <= limit else text[:limit - 3] + "..."


def table(records):
    """The per-output table, markdown."""
    lines = ["| family | size | batch | output | shape | max abs err | rel err | result |",
             "|---|---|---|---|---|---|---|---|"]
    for r in records:
        shape = "x".join(map(str, r["shape"])) if "shape" in r else ""
        if "rel_err" in r:
            errs = f"{r['max_abs_err']:.2e} | {r['rel_err']:.2e}"
        else:
            errs = " | "
        result = r["status"] if "error" not in r else f"{r['status']}: {one_line(r['error'])}"
        batch = "" if r["batch"] is None else r["batch"]
        lines.append(f"| {r['family']} | {r['size']} | {batch} | {r['output']} | {shape} | "
                     f"{errs} | {result} |")
    return "\n".join(lines)


def summary(records):
    """One row per family and size: outputs within the tolerance, the worst one, or the error."""
    lines = ["| family | size | batches | outputs within 1e-4 | worst rel err (output) | result |",
             "|---|---|---|---|---|---|"]
    groups = {}
    for r in records:
        groups.setdefault((r["family"], r["size"]), []).append(r)
    for (family, size), rs in groups.items():
        batches = ",".join(str(b) for b in dict.fromkeys(r["batch"] for r in rs) if b is not None)
        outputs = [r for r in rs if not r["output"].startswith("(")]
        passed = sum(r["status"] == "pass" for r in outputs)
        measured = [r for r in outputs if "rel_err" in r]
        worst = max(measured, key=lambda r: r["rel_err"], default=None)
        worst_text = (f"{worst['rel_err']:.1e} ({worst['output']}, batch {worst['batch']})"
                      if worst else "")
        errors = [r for r in rs if "error" in r]
        result = ("pass" if passed == len(rs) else
                  "fail" + (f": {errors[0]['output']}: {one_line(errors[0]['error'])}"
                            if errors else ""))
        lines.append(f"| {family} | {size} | {batches} | {passed} of {len(outputs)} | "
                     f"{worst_text} | {result} |")
    return "\n".join(lines)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--family", help="a family, a comma-separated list, or all")
    ap.add_argument("--variant", choices=["small", "full"], default="small")
    ap.add_argument("--sizes", help="default,other for small (default), default for full")
    ap.add_argument("--batches", default="1,8")
    ap.add_argument("--ort", default=os.environ.get("VPRFILTER_ORT_DIR",
                                                    os.path.join(REPO, "build", "ort")),
                    help="a folder with node_modules/onnxruntime-node (scripts/install_ort.sh)")
    ap.add_argument("--work", help="keep the exports and outputs here (default: a temporary "
                                   "folder, removed)")
    ap.add_argument("--threads", type=int, default=0, help="our Network's num_threads")
    ap.add_argument("--json", help="write every record and the verdict here")
    ap.add_argument("--markdown", help="write the table here")
    ap.add_argument("--export-child", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.export_child:
        export_child(json.loads(args.export_child))
        return 0
    if not args.family:
        ap.error("--family is required (one of " + ", ".join(FAMILIES) + ", or all)")
    families = FAMILIES if args.family == "all" else args.family.split(",")
    unknown = [f for f in families if f not in FAMILIES]
    if unknown:
        ap.error(f"unknown family {unknown[0]!r}: one of {', '.join(FAMILIES)}")
    args.sizes = (args.sizes or ("default,other" if args.variant == "small" else "default"))
    args.sizes = args.sizes.split(",")
    if any(s not in ("default", "other") for s in args.sizes):
        ap.error("--sizes: a comma-separated list of default and other")
    args.batches = [int(b) for b in args.batches.split(",")]
    args.ort = os.path.abspath(args.ort)
    missing = missing_prerequisites(args.ort)
    if missing:
        print("ort_match: skipped, missing " + "; ".join(missing) +
              " (scripts/setup.sh installs the Debian packages)")
        return SKIP
    import vprfilter  # noqa: F401  (PYTHONPATH=BUILD/python; a failure is an error, not a skip)

    work = args.work or tempfile.mkdtemp(prefix="ort_match-")
    os.makedirs(work, exist_ok=True)
    records = []
    start = time.time()
    try:
        for family in families:
            folder = os.path.join(os.path.abspath(work), family)
            os.makedirs(folder, exist_ok=True)
            try:
                records += match_family(family, args, folder)
            except RuntimeError as error:  # an export or ONNX Runtime failed: the next family
                records.append({"family": family, "variant": args.variant, "size": "",
                                "batch": None, "output": "(run)", "status": "error",
                                "error": str(error)})
            if not args.work:  # full exports take up to 1.2 GB with their exposed copy
                shutil.rmtree(folder, ignore_errors=True)
    finally:
        if not args.work:
            shutil.rmtree(work, ignore_errors=True)
    text = table(records) + "\n\n" + summary(records)
    print(text)
    outputs = [r for r in records if not r["output"].startswith("(")]
    imports = len(records) - len(outputs)
    passed = sum(r["status"] == "pass" for r in outputs)
    verdict = "pass" if records and passed == len(records) else "fail"
    print(f"ort_match: {verdict}: {passed} of {len(outputs)} outputs within {TOLERANCE:g} "
          f"(max |ours - ORT| / max |ORT|)" +
          (f", {imports} exports failed to import or run" if imports else "") +
          f"; {time.time() - start:.1f} s")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"verdict": verdict, "tolerance": TOLERANCE, "variant": args.variant,
                       "families": families, "records": records}, f, indent=1)
    if args.markdown:
        with open(args.markdown, "w") as f:
            f.write(text + "\n")
    return 0 if verdict == "pass" else 1


if __name__ == "__main__":
    sys.exit(main())
