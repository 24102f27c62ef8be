"""Export a published VPR model, with its authors' code and trained weights, to the ONNX file
its card in models/ names (docs/models.md).

    python3 models/export/export_published.py --list
    python3 models/export/export_published.py --model megaloc \
        --out "$VPRFILTER_SHARED/models/megaloc/megaloc.onnx"
    python3 models/export/export_published.py --model mixvpr_resnet50_320 \
        --repo MixVPR --checkpoint "resnet50_MixVPR_4096_channels(1024)_rows(4).ckpt" --out ...

Every export has one input `image` (1 x 3 x H x W at the card's H x W; N x 3 x H x W with
--dynamic-batch) and the output `descriptor` (1 x D or N x D, L2-normalised); opset 17. The
models come from torch.hub (network access; `trust_repo=True`) or from a clone of the authors'
repository and their checkpoint (--repo, --checkpoint). Before exporting, `prepare` rewrites
the few pieces of the authors' forward passes that export badly, each into the same computation
(docs/models.md, "Export pitfalls"): DINOv2 position embeddings are interpolated once for the
fixed size, SALAD's Sinkhorn iterations lose their in-place writes and squeezes and its
repeat-and-sum becomes a matrix product, BoQ's image-independent queries are computed once and
its attention keeps the batch first, NetVLAD's per-cluster loop becomes one product,
CosPlace's `x[:, :, 0, 0]` becomes a Flatten. `--check` compares the prepared model with the
original on a random image.

Written against the authors' code at the commits named in docs/models.md; only the `prepare`
rewrites and the export were run here, on the authors' module code with random weights (the
machine this was written on cannot download the weights).
"""
import argparse
import math
import os
import sys
import types

import torch
import torch.nn as nn
import torch.nn.functional as F

INPUT, DESCRIPTOR = "image", "descriptor"


# --- rewrites (each the same function as the code it replaces) -------------------------------

def fold_position_embeddings(vit, height, width):
    """A DINOv2-style ViT (facebookresearch/dinov2, or MegaLoc's copy of it) interpolates its
    37 x 37 position grid to the input's grid on every call; at any size but 518x518 that is a
    bicubic Resize in the graph. Interpolate once here, for the fixed size: the graph then holds
    the result as a constant. Both call interpolate_pos_encoding(x, image rows, image cols)."""
    patch = vit.patch_size if isinstance(vit.patch_size, int) else vit.patch_embed.patch_size[0]
    rows, cols = height // patch, width // patch
    with torch.no_grad():
        tokens = torch.zeros(1, 1 + rows * cols, vit.pos_embed.shape[-1])
        fixed = vit.interpolate_pos_encoding(tokens, height, width).detach().clone()

    def interpolate_pos_encoding(self, x, w, h):
        assert (w // patch, h // patch) == (rows, cols), "exported for %dx%d" % (height, width)
        return fixed.to(x.dtype)
    vit.interpolate_pos_encoding = types.MethodType(interpolate_pos_encoding, vit)


def sinkhorn_log_probs(scores, dustbin, num_iters=3, reg=1.0):
    """SALAD's get_matching_probs (log-space Sinkhorn with a dustbin row, OpenGlue's solver):
    the same iterations and result, without torch.empty + slice writes (ScatterND), the in-place
    `log_a[-1] +=` and the argument-less squeeze() (which removes the batch at batch 1)."""
    b, m, n = scores.shape
    s_aug = torch.cat([scores, dustbin.reshape(1, 1, 1).expand(b, 1, n)], dim=1) / reg
    norm = -math.log(n + m)
    log_a = torch.tensor([norm] * m + [norm + math.log(n - m)], dtype=scores.dtype,
                         device=scores.device).reshape(1, m + 1)
    log_b = torch.full((1, n), norm, dtype=scores.dtype, device=scores.device)
    u = torch.zeros(b, m + 1, dtype=scores.dtype, device=scores.device)
    v = torch.zeros(b, n, dtype=scores.dtype, device=scores.device)
    for _ in range(num_iters):
        u = log_a - torch.logsumexp(s_aug + v.unsqueeze(1), dim=2)
        v = log_b - torch.logsumexp(s_aug + u.unsqueeze(2), dim=1)
    return s_aug + u.unsqueeze(2) + v.unsqueeze(1) - norm


def salad_forward(self, x):
    """SALAD's aggregator forward (serizba/salad models/aggregators/salad.py; MegaLoc's
    FeatureAggregator is the same), with sinkhorn_log_probs and sum_n f[c, n] p[k, n] as a
    matrix product instead of two repeat() (Tile) and a broadcast product."""
    x, t = x
    f = self.cluster_features(x).flatten(2)  # B x cluster_dim x n
    p = self.score(x).flatten(2)  # B x clusters x n
    t = self.token_features(t)
    p = torch.exp(sinkhorn_log_probs(p, self.dust_bin, 3))[:, :-1, :]
    agg = torch.matmul(f, p.transpose(1, 2))  # B x cluster_dim x clusters
    f = torch.cat([F.normalize(t, p=2, dim=-1),
                   F.normalize(agg, p=2, dim=1).flatten(1)], dim=-1)
    return F.normalize(f, p=2, dim=-1)


def netvlad_forward(self, x):
    """NetVLAD's forward (Nanne/pytorch-NetVlad and QVPR/Patch-NetVLAD netvlad.py, vladv2 off):
    the per-cluster loop writing vlad[:, k] (64 ScatterND) as one product,
    sum_i a[k, i] (x_i - c_k) = (a x^T)[k] - c_k sum_i a[k, i]."""
    n, c = x.shape[:2]
    if self.normalize_input:
        x = F.normalize(x, p=2, dim=1)
    soft_assign = F.softmax(self.conv(x).view(n, self.num_clusters, -1), dim=1)
    x_flatten = x.view(n, c, -1)
    vlad = torch.matmul(soft_assign, x_flatten.transpose(1, 2)) - \
        self.centroids.unsqueeze(0) * soft_assign.sum(dim=-1, keepdim=True)
    vlad = F.normalize(vlad, p=2, dim=2).view(n, -1)
    return F.normalize(vlad, p=2, dim=1)


def _heads(mha, x, which):
    """Projection `which` (0: query, 1: key, 2: value) of nn.MultiheadAttention, split into heads:
    B x L x C -> B x heads x L x d."""
    w = mha.in_proj_weight.chunk(3)[which]
    b = mha.in_proj_bias.chunk(3)[which] if mha.in_proj_bias is not None else None
    return F.linear(x, w, b).reshape(x.shape[0], x.shape[1], mha.num_heads,
                                     mha.head_dim).transpose(1, 2)


def _merge(mha, heads):
    """B x heads x L x d -> the output projection of B x L x C."""
    b, _, length, _ = heads.shape
    return mha.out_proj(heads.transpose(1, 2).reshape(b, length, mha.embed_dim))


def attention(mha, query, key, value):
    """nn.MultiheadAttention(batch_first=True)(query, key, value)[0] in eval mode (no masks, no
    dropout), computed with the batch kept first: PyTorch's own implementation transposes to
    sequence-first, a Transpose of the batch dimension that vprfilter's importer refuses."""
    q, k, v = _heads(mha, query, 0), _heads(mha, key, 1), _heads(mha, value, 2)
    a = torch.softmax(torch.matmul(q, k.transpose(-2, -1)) / math.sqrt(mha.head_dim), dim=-1)
    return _merge(mha, torch.matmul(a, v))


def encoder_layer(layer, x):
    """nn.TransformerEncoderLayer(batch_first=True)(x) in eval mode, through `attention`."""
    def ff(y):
        return layer.linear2(layer.activation(layer.linear1(y)))
    if layer.norm_first:
        y = layer.norm1(x)
        x = x + attention(layer.self_attn, y, y, y)
        return x + ff(layer.norm2(x))
    x = layer.norm1(x + attention(layer.self_attn, x, x, x))
    return layer.norm2(x + ff(x))


def cache_boq_queries(block):
    """BoQ's queries do not depend on the image: norm_q(Q + self_attn(Q, Q, Q)) (the authors'
    comment: 'you can cache their output in eval'), and so their cross-attention projection.
    Computed once here, scaled by 1/sqrt(d): 1 x heads x queries x d."""
    with torch.no_grad():
        q = block.norm_q(block.queries + attention(block.self_attn, block.queries,
                                                   block.queries, block.queries))
        block.register_buffer("query_heads", _heads(block.cross_attn, q, 0) /
                              math.sqrt(block.cross_attn.head_dim))


def boq_block_forward(self, x):
    """BoQBlock.forward (amaralibey/Bag-of-Queries src/boq.py) with the cached queries
    (cache_boq_queries), the encoder layer and the cross-attention computed with the batch kept
    first; the same values. The scores are (K Q^T)^T, so that each product has an input computed
    from the image first. (The attention maps it also returned are not part of the descriptor.)"""
    x = encoder_layer(self.encoder, x)
    k, v = _heads(self.cross_attn, x, 1), _heads(self.cross_attn, x, 2)
    scores = torch.matmul(k, self.query_heads.transpose(-2, -1)).transpose(-2, -1)
    out = _merge(self.cross_attn, torch.matmul(torch.softmax(scores, dim=-1), v))
    return x, self.norm_out(out), None


class First(nn.Module):
    """BoQ returns (descriptor, attention maps): keep the descriptor."""

    def __init__(self, model):
        super().__init__()
        self.model = model

    def forward(self, x):
        return self.model(x)[0]


class NetVLADNet(nn.Module):
    """encoder -> pool (-> WPCA): what Patch-NetVLAD's feature_extract computes."""

    def __init__(self, model, pca):
        super().__init__()
        self.model, self.pca = model, pca

    def forward(self, x):
        v = self.model.pool(self.model.encoder(x))
        if self.pca:  # get_pca_encoding: a 1x1 convolution, Flatten, L2
            v = self.model.WPCA(v.unsqueeze(-1).unsqueeze(-1))
        return v


class DinoLayers(nn.Module):
    """AnyLoc-style layer features of a facebookresearch/dinov2 ViT: every block's tokens
    (N x (prefix + rows * cols) x C, before the final norm) as outputs block0..blockL-1, and the
    L2-normalised class token after the final norm as the descriptor."""

    def __init__(self, vit):
        super().__init__()
        self.vit = vit

    def forward(self, x):
        t = self.vit.prepare_tokens_with_masks(x)
        blocks = []
        for blk in self.vit.blocks:
            t = blk(t)
            blocks.append(t)
        cls = F.normalize(self.vit.norm(t)[:, 0], p=2, dim=-1)
        return (cls, *blocks)


# --- the published models ---------------------------------------------------------------------

def hub(repo, entry, **kwargs):
    return torch.hub.load(repo, entry, trust_repo=True, **kwargs)


def from_repo(repo_dir):
    if not repo_dir:
        raise SystemExit("this model needs --repo (a clone of the authors' repository)")
    sys.path.insert(0, os.path.abspath(repo_dir))


def load_megaloc(a):
    return hub("gmberton/MegaLoc", "get_trained_model")


def load_salad(a):
    return hub("serizba/salad", "dinov2_salad")  # needs pytorch_lightning (their VPRModel)


def load_boq_dinov2(a):
    return hub("amaralibey/bag-of-queries", "get_trained_boq", backbone_name="dinov2",
               output_dim=12288)


def load_boq_resnet50(a):
    return hub("amaralibey/bag-of-queries", "get_trained_boq", backbone_name="resnet50",
               output_dim=16384)


def load_mixvpr(a):
    from_repo(a.repo)
    from main import VPRModel  # the README's loading code (their requirements.txt)
    model = VPRModel(backbone_arch="resnet50", layers_to_crop=[4], agg_arch="MixVPR",
                     agg_config={"in_channels": 1024, "in_h": 20, "in_w": 20,
                                 "out_channels": 1024, "mix_depth": 4, "mlp_ratio": 1,
                                 "out_rows": 4})
    model.load_state_dict(torch.load(a.checkpoint, map_location="cpu"))
    return model


def load_cosplace(a):
    return hub("gmberton/cosplace", "get_trained_model", backbone="ResNet50", fc_output_dim=2048)


def load_eigenplaces(a):
    # Its constructor loads gmberton/cosplace through torch.hub too (without trust_repo).
    hub("gmberton/cosplace", "get_trained_model", backbone="ResNet50", fc_output_dim=512)
    return hub("gmberton/eigenplaces", "get_trained_model", backbone="ResNet50",
               fc_output_dim=2048)


def load_netvlad(a):
    from_repo(a.repo)  # Nanne/pytorch-NetVlad
    import torchvision
    import netvlad
    vgg = torchvision.models.vgg16()
    model = nn.Module()
    model.add_module("encoder", nn.Sequential(*list(vgg.features.children())[:-2]))
    model.add_module("pool", netvlad.NetVLAD(num_clusters=64, dim=512, vladv2=False))
    state = torch.load(a.checkpoint, map_location="cpu")  # .../checkpoints/checkpoint.pth.tar
    model.load_state_dict(state["state_dict"])
    return NetVLADNet(model, pca=False)


def load_netvlad_pca(a):
    from_repo(a.repo)  # QVPR/Patch-NetVLAD (or pip install patchnetvlad)
    import configparser
    from patchnetvlad.models.models_generic import get_backend, get_model
    dim, encoder = get_backend()
    config = configparser.ConfigParser()
    config["global_params"] = {"pooling": "netvlad", "num_clusters": "64", "vladv2": "False",
                               "num_pcs": "4096"}
    model = get_model(encoder, dim, config["global_params"], append_pca_layer=True)
    state = torch.load(a.checkpoint, map_location="cpu")  # pittsburgh_WPCA4096.pth.tar
    model.load_state_dict(state["state_dict"])
    return NetVLADNet(model, pca=True)


def load_anyloc(a):
    return hub("facebookresearch/dinov2", "dinov2_vitb14")


# card stem -> (loader, (height, width), descriptor dim)
MODELS = {
    "megaloc": (load_megaloc, (322, 322), 8448),
    "salad_dinov2_322": (load_salad, (322, 322), 8448),
    "boq_dinov2_322": (load_boq_dinov2, (322, 322), 12288),
    "boq_resnet50_384": (load_boq_resnet50, (384, 384), 16384),
    "mixvpr_resnet50_320": (load_mixvpr, (320, 320), 4096),
    "cosplace_resnet50_512": (load_cosplace, (512, 512), 2048),
    "eigenplaces_resnet50_512": (load_eigenplaces, (512, 512), 2048),
    "netvlad_vgg16_pitts": (load_netvlad, (480, 640), 32768),
    "netvlad_vgg16_pitts_pca4096": (load_netvlad_pca, (480, 640), 4096),
    "anyloc_dinov2_vitb14_322": (load_anyloc, (322, 322), 768),
}


def prepare(name, model, height, width):
    """The export-ready model: the rewrites above applied to the authors' model."""
    model.eval()
    if name == "megaloc":
        fold_position_embeddings(model.backbone, height, width)
        model.aggregator.agg.forward = types.MethodType(salad_forward, model.aggregator.agg)
    elif name == "salad_dinov2_322":
        fold_position_embeddings(model.backbone.model, height, width)
        model.aggregator.forward = types.MethodType(salad_forward, model.aggregator)
    elif name.startswith("boq_"):
        if name == "boq_dinov2_322":
            fold_position_embeddings(model.backbone.dino, height, width)
        for block in model.aggregator.boqs:
            cache_boq_queries(block)
            block.forward = types.MethodType(boq_block_forward, block)
        model = First(model)
    elif name in ("cosplace_resnet50_512", "eigenplaces_resnet50_512"):
        model.aggregation[2] = nn.Flatten()  # their Flatten: x[:, :, 0, 0] of N x C x 1 x 1
    elif name.startswith("netvlad"):
        pool = model.model.pool
        pool.forward = types.MethodType(netvlad_forward, pool)
    elif name == "anyloc_dinov2_vitb14_322":
        fold_position_embeddings(model, height, width)
        model = DinoLayers(model)
    return model.eval()


def output_names(name, model):
    if name == "anyloc_dinov2_vitb14_322":
        return [DESCRIPTOR] + ["block%d" % i for i in range(len(model.vit.blocks))]
    return [DESCRIPTOR]


def export(model, names, height, width, out, dynamic_batch=False):
    example = torch.rand(1, 3, height, width)
    # Batch 1 by default: CosPlace's and EigenPlaces' GeM takes its kernel from x.size(), which a
    # symbolic batch turns into a graph value that avg_pool2d cannot take (torch.onnx fails).
    dynamic = {n: {0: "N"} for n in [INPUT] + names} if dynamic_batch else None
    os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
    # Autograd on (not under no_grad): otherwise nn.TransformerEncoderLayer and
    # nn.MultiheadAttention (BoQ) take fused inference kernels that torch.onnx cannot export.
    fastpath = getattr(getattr(torch.backends, "mha", None), "set_fastpath_enabled", None)
    if fastpath:  # newer PyTorch can also switch them off
        fastpath(False)
    with torch.enable_grad():
        torch.onnx.export(model, (example,), out, input_names=[INPUT], output_names=names,
                          dynamic_axes=dynamic, opset_version=17, do_constant_folding=True)


def first_output(y):
    return y[0] if isinstance(y, (tuple, list)) else y


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--model", choices=sorted(MODELS))
    p.add_argument("--out", help="the .onnx file (the card's \"model\" path)")
    p.add_argument("--repo", help="clone of the authors' repository (MixVPR, NetVLAD ones)")
    p.add_argument("--checkpoint", help="the authors' checkpoint (MixVPR, NetVLAD ones)")
    p.add_argument("--check", action="store_true",
                   help="compare the prepared model with the authors' forward on a random image")
    p.add_argument("--dynamic-batch", action="store_true",
                   help="a symbolic batch dimension N (not for CosPlace / EigenPlaces)")
    p.add_argument("--list", action="store_true")
    a = p.parse_args()
    if a.list or not a.model:
        for name, (_, (h, w), dim) in sorted(MODELS.items()):
            print("%-30s %dx%d (W x H)  D = %d  card models/%s.json" % (name, w, h, dim, name))
        return
    if not a.out:
        p.error("--out is required")
    os.environ.setdefault("XFORMERS_DISABLED", "1")  # DINOv2's xFormers attention: no export
    load, (h, w), dim = MODELS[a.model]
    model = load(a).eval()
    x = torch.rand(1, 3, h, w)
    with torch.no_grad():
        reference = first_output(model(x)).clone() if a.check else None
    model = prepare(a.model, model, h, w)
    with torch.no_grad():
        y = first_output(model(x))
    assert y.shape == (1, dim), "descriptor %s, expected (1, %d)" % (tuple(y.shape), dim)
    if reference is not None:
        err = (y - reference).abs().max().item()
        print("prepared vs original: max |difference| %.3g" % err)
    export(model, output_names(a.model, model), h, w, a.out, a.dynamic_batch)
    n = "N" if a.dynamic_batch else "1"
    print("wrote %s: input %s %sx3x%dx%d, output %s %sx%d" % (a.out, INPUT, n, h, w, DESCRIPTOR, n,
                                                              dim))


if __name__ == "__main__":
    main()
