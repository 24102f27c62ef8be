"""Exports a VPR architecture with seeded random weights to ONNX (issue 22).

    /usr/bin/python3 models/export/export_onnx.py --family dinov2_salad --variant small \
        --size 224x224 --opset 17 --out salad_small.onnx [--seed 1] [--dynamic-batch]
    /usr/bin/python3 models/export/export_onnx.py --list

The graph has one input, "image" (N x 3 x H x W, normalised with the recorded mean and std),
and one output, "descriptor" (N x D, L2-normalised). Intermediate tensors worth comparing keep
readable names (block1, patch_tokens, head_pre_norm, ...) and are listed in the metadata entry
"vprfilter" (JSON), so a runner can expose them as outputs (bench/ort/onnx_add_output.py).
"""
import argparse
import json
import os
import sys
import time
import warnings

import onnx
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import vpr_architectures as va  # noqa: E402

INPUT, DESCRIPTOR = "image", "descriptor"


class Tapped(torch.nn.Module):
    """Returns (descriptor, *intermediates) so that torch.onnx names each intermediate. Make it
    .eval(): torch.onnx.export restores the wrapper's training flag on the whole model after
    exporting, and a model left in training mode updates BatchNorm statistics when run."""

    def __init__(self, model):
        super().__init__()
        self.model = model

    def forward(self, x):
        taps = {}
        d = self.model(x, taps)
        return (d, *[taps[n] for n in self.model.tap_names])


def parse_size(text):
    h, _, w = text.lower().partition("x")
    return int(h), int(w or h)


def export(family, variant, size, out, opset=17, seed=1, dynamic_batch=False, model=None):
    """Writes OUT and returns (model, metadata dict). `model` reuses an already built one."""
    model = (model or va.build(family, variant, size, seed)).eval()
    names = [DESCRIPTOR] + model.tap_names
    dynamic = {n: {0: "N"} for n in [INPUT] + names} if dynamic_batch else None
    example = torch.randn(1, 3, *size)
    # Autograd on, even for a caller under no_grad: else nn.MultiheadAttention and
    # nn.TransformerEncoderLayer take fused kernels that torch.onnx 1.13 cannot export.
    with warnings.catch_warnings(), torch.enable_grad():
        # Spatial sizes are read as Python ints on purpose (vpr_backbones.static).
        warnings.simplefilter("ignore", torch.jit.TracerWarning)
        warnings.filterwarnings("ignore", category=UserWarning)
        torch.onnx.export(Tapped(model).eval(), (example,), out, input_names=[INPUT],
                          output_names=names, dynamic_axes=dynamic, opset_version=opset,
                          do_constant_folding=True)
    proto = onnx.load(out)
    # Only the descriptor stays a graph output; intermediates keep their names in the graph.
    keep = [o for o in proto.graph.output if o.name == DESCRIPTOR]
    with torch.no_grad():
        dim = int(model(example).shape[1])
    # torch.onnx leaves a symbolic descriptor width in dynamic-batch exports: state it.
    keep[0].type.tensor_type.shape.dim[1].dim_value = dim
    del proto.graph.output[:]
    proto.graph.output.extend(keep)
    meta = {
        "family": family, "variant": variant, "seed": seed, "opset": opset,
        "family_summary": va.FAMILIES[family][0], "input": INPUT, "descriptor": DESCRIPTOR,
        "descriptor_dim": dim, "intermediates": model.tap_names,
        "mean": va.MEAN, "std": va.STD, "input_size": list(size),
        "dynamic_batch": dynamic_batch,
        "parameters": sum(p.numel() for p in model.parameters()),
    }
    entry = proto.metadata_props.add()
    entry.key, entry.value = "vprfilter", json.dumps(meta)
    proto.doc_string = f"vprfilter {family} ({variant}), random weights (seed {seed})"
    onnx.save(proto, out)
    onnx.checker.check_model(out)  # by path: also fine for files near the 2 GB protobuf limit
    return model, meta


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--family")
    ap.add_argument("--variant", choices=["small", "full"], default="small")
    ap.add_argument("--size", type=parse_size, help="HxW (default: the family's for the variant)")
    ap.add_argument("--opset", type=int, default=17)
    ap.add_argument("--out")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--dynamic-batch", action="store_true", help="a free batch dimension N")
    ap.add_argument("--list", action="store_true", help="list the families and exit")
    args = ap.parse_args()
    if args.list:
        for name, (summary, _, sizes, other) in va.FAMILIES.items():
            print(f"{name:20s} {summary}; default size small {sizes['small'][0]}x"
                  f"{sizes['small'][1]}, full {sizes['full'][0]}x{sizes['full'][1]}")
        return
    if not args.family or not args.out:
        ap.error("--family and --out are required (or --list)")
    if args.family not in va.FAMILIES:
        ap.error(f"unknown family {args.family!r}: see --list")
    size = args.size or va.FAMILIES[args.family][2][args.variant]
    start = time.time()
    _, meta = export(args.family, args.variant, size, args.out, args.opset, args.seed,
                     args.dynamic_batch)
    print(f"{args.out}: {args.family} {args.variant} {size[0]}x{size[1]} opset {args.opset}, "
          f"{meta['parameters']} parameters, descriptor {meta['descriptor_dim']}-D, "
          f"{os.path.getsize(args.out) / 1e6:.2f} MB, {time.time() - start:.1f} s; "
          f"intermediates {', '.join(meta['intermediates'])}")


if __name__ == "__main__":
    main()
