"""Today's visual place recognition architectures, written for ONNX export with seeded random
weights (issue 22). Each family has a `small` variant (tiny widths and depths, for ctest) and a
`full` variant (the published size). No pretrained weights: these files test an engine's
operators and numerics, not recognition quality. Backbones are in vpr_backbones.py.

Every model's forward(x, taps=None) returns the descriptor; when `taps` is a dict it also stores
named intermediate tensors in it (model.tap_names lists those the exporter keeps).
"""
import math

import torch
import torch.nn as nn
import torch.nn.functional as F
import torchvision

from vpr_backbones import (MEAN, STD, DinoViT, ResNet, VGG16, images, init_transformer,  # noqa
                           l2n, static, stride_out, tap)

# --- DINOv2 alone ---------------------------------------------------------------------------

class DinoV2Net(nn.Module):
    """The backbone alone; the descriptor is the L2-normalised class token."""

    def __init__(self, vit):
        super().__init__()
        self.backbone = vit
        self.tap_names = ["embed", "block1", f"block{min(4, vit.depth)}", "patch_tokens",
                          "cls_token"]

    def forward(self, x, taps=None):
        cls, patches, _ = self.backbone(x, taps)
        tap(taps, "patch_tokens", patches)
        return l2n(tap(taps, "cls_token", cls))


# --- attention with the batch first ------------------------------------------------------------

class BatchFirstAttention(nn.Module):
    """nn.MultiheadAttention(batch_first=True) in eval mode (no masks), with its own parameters,
    computed with the batch kept first. PyTorch's module transposes to (L, N, E) and merges the
    batch with the heads inside, and torch.onnx writes those transposes and reshapes, which
    vprfilter's importer refuses (it keeps the batch first); this is the same function."""

    def __init__(self, mha):
        super().__init__()
        if not (mha.batch_first and mha._qkv_same_embed_dim and mha.in_proj_bias is not None):
            raise ValueError("only batch_first attention with one in_proj and biases is rewritten")
        self.embed_dim, self.num_heads = mha.embed_dim, mha.num_heads
        # Read by nn.TransformerEncoderLayer's fast-path checks.
        self.batch_first, self._qkv_same_embed_dim = True, True
        self.in_proj_weight, self.in_proj_bias = mha.in_proj_weight, mha.in_proj_bias
        self.out_proj = mha.out_proj

    def forward(self, query, key, value, key_padding_mask=None, need_weights=False,
                attn_mask=None, average_attn_weights=True):
        if key_padding_mask is not None or attn_mask is not None:
            raise ValueError("BatchFirstAttention takes no masks")
        w, b = self.in_proj_weight.chunk(3), self.in_proj_bias.chunk(3)

        def heads(x, i):  # N x L x E -> N x heads x L x E/heads
            n, length, e = x.shape
            return F.linear(x, w[i], b[i]).reshape(n, length, self.num_heads,
                                                   e // self.num_heads).transpose(1, 2)

        q, k, v = heads(query, 0), heads(key, 1), heads(value, 2)
        scores = (q / math.sqrt(q.shape[-1])) @ k.transpose(-2, -1)
        out = (scores.softmax(-1) @ v).transpose(1, 2).reshape(query.shape)
        return self.out_proj(out), None


def batch_first_attention(module):
    """Replaces every nn.MultiheadAttention below `module` by a BatchFirstAttention of it."""
    for name, child in module.named_children():
        if isinstance(child, nn.MultiheadAttention):
            setattr(module, name, BatchFirstAttention(child))
        else:
            batch_first_attention(child)
    return module


# --- torchvision vit_b_16 -------------------------------------------------------------------

class TorchvisionViT(nn.Module):
    """torchvision's VisionTransformer run block by block (to tap blocks); the descriptor is the
    L2-normalised class token after the final LayerNorm (the classifier head is unused).
    Its position embeddings are fixed to image_size: another size is another model."""

    def __init__(self, vit):
        super().__init__()
        self.vit = vit
        vit.heads = nn.Identity()  # unused: not exported, not counted
        depth = len(vit.encoder.layers)
        self.tap_names = ["embed", "block1", f"block{min(4, depth)}", "patch_tokens", "cls_token"]

    def forward(self, x, taps=None):
        v = self.vit
        x = v._process_input(x)
        x = torch.cat([v.class_token.expand(x.shape[0], -1, -1), x], 1)
        x = tap(taps, "embed", x + v.encoder.pos_embedding)
        for i, layer in enumerate(v.encoder.layers):
            x = tap(taps, f"block{i + 1}", layer(x))
        x = v.encoder.ln(x)
        tap(taps, "patch_tokens", x[:, 1:])
        return l2n(tap(taps, "cls_token", x[:, 0]))


# --- CosPlace / EigenPlaces (Berton et al. 2022, 2023) ---------------------------------------

class GeM(nn.Module):
    """Generalised mean pooling (Radenovic et al.), p learned (here drawn near 3)."""

    def __init__(self):
        super().__init__()
        self.p = nn.Parameter(torch.empty(1).uniform_(2.5, 3.5))

    def forward(self, x):
        # avg_pool2d over the whole map, as CosPlace writes it (an AveragePool in ONNX).
        size = (static(x.shape[2]), static(x.shape[3]))
        return F.avg_pool2d(x.clamp(min=1e-6).pow(self.p), size).pow(1.0 / self.p)


class GeMNet(nn.Module):
    """CosPlace / EigenPlaces: ResNet-50 to layer4, L2 over channels, GeM, FC, L2."""

    def __init__(self, resnet, dim):
        super().__init__()
        self.backbone, self.gem = resnet, GeM()
        self.fc = nn.Linear(resnet.out_channels, dim)
        self.tap_names = ["layer1", "layer3", "layer4", "gem", "head_pre_norm"]

    def forward(self, x, taps=None):
        g = tap(taps, "gem", self.gem(l2n(self.backbone(x, taps), dim=1)).flatten(1))
        return l2n(tap(taps, "head_pre_norm", self.fc(g)))


# --- MixVPR (Ali-bey et al. 2023) ------------------------------------------------------------

class MixVPRNet(nn.Module):
    """ResNet-50 cut after layer3; feature mixers (LayerNorm, Linear, ReLU, Linear, residual)
    over each channel's flattened map, then channel and row projections, L2. The mixers' width
    is the map's size, so the input size is part of the architecture."""

    def __init__(self, resnet, hw, out_channels, out_rows, depth=4, mlp_ratio=1):
        super().__init__()
        n = hw[0] * hw[1]
        self.backbone = resnet
        self.mix = nn.ModuleList(
            nn.Sequential(nn.LayerNorm(n), nn.Linear(n, mlp_ratio * n), nn.ReLU(),
                          nn.Linear(mlp_ratio * n, n)) for _ in range(depth))
        self.channel_proj = nn.Linear(resnet.out_channels, out_channels)
        self.row_proj = nn.Linear(n, out_rows)
        self.tap_names = ["layer1", "layer3", "mixer1", f"mixer{depth}", "head_pre_norm"]
        init_transformer(self)

    def forward(self, x, taps=None):
        x = self.backbone(x, taps).flatten(2)  # B x C x HW
        for i, mixer in enumerate(self.mix):
            x = tap(taps, f"mixer{i + 1}", x + mixer(x))
        x = self.row_proj(self.channel_proj(x.transpose(1, 2)).transpose(1, 2))
        return l2n(tap(taps, "head_pre_norm", x.flatten(1)))


# --- SALAD (Izquierdo & Civera 2024) ---------------------------------------------------------

def sinkhorn_log(scores, dustbin, iters, reg=1.0):
    """Log-space Sinkhorn for the optimal transport of n features to m clusters plus a dustbin
    (mass n - m), unrolled: returns log P of shape B x (m + 1) x n. n must exceed m."""
    m, n = static(scores.shape[1]), static(scores.shape[2])
    s = torch.cat([scores, dustbin.expand(scores.shape[0], 1, n)], 1) / reg
    norm = -math.log(n + m)
    log_a = torch.tensor([norm] * m + [norm + math.log(n - m)]).reshape(1, m + 1, 1)
    u = log_a - torch.logsumexp(s, dim=2, keepdim=True)
    v = norm - torch.logsumexp(s + u, dim=1, keepdim=True)
    for _ in range(iters - 1):
        u = log_a - torch.logsumexp(s + v, dim=2, keepdim=True)
        v = norm - torch.logsumexp(s + u, dim=1, keepdim=True)
    return s + u + v - norm


class SaladNet(nn.Module):
    """DINOv2 patch tokens -> cluster features and scores (1x1 conv MLPs), Sinkhorn assignment
    with a learned dustbin score (dropped after), per-cluster aggregation and intra-L2; the class
    token through an MLP, L2; both concatenated, L2."""

    def __init__(self, vit, clusters, cluster_dim, token_dim, hidden, iters=3):
        super().__init__()
        c = vit.dim
        self.backbone, self.iters = vit, iters
        self.token_features = nn.Sequential(nn.Linear(c, hidden), nn.ReLU(),
                                            nn.Linear(hidden, token_dim))
        self.cluster_features = nn.Sequential(nn.Conv2d(c, hidden, 1), nn.ReLU(),
                                              nn.Conv2d(hidden, cluster_dim, 1))
        self.score = nn.Sequential(nn.Conv2d(c, hidden, 1), nn.ReLU(),
                                   nn.Conv2d(hidden, clusters, 1))
        self.dust_bin = nn.Parameter(torch.tensor(1.0))
        self.tap_names = ["block1", f"block{min(4, vit.depth)}", "patch_tokens", "assignment",
                          "head_pre_norm"]
        init_transformer(self)
        with torch.no_grad():  # scores of spread ~2, so that each cluster draws a few dozen
            self.score[2].weight.mul_(10.0)  # patches (~150 of 256 with the default init)

    def forward(self, x, taps=None):
        cls, patches, (h, w) = self.backbone(x, taps)
        fmap = patches.transpose(1, 2).reshape(-1, self.backbone.dim, h, w)  # B x C x h x w
        tap(taps, "patch_tokens", fmap)
        f = self.cluster_features(fmap).flatten(2)  # B x l x n
        p = sinkhorn_log(self.score(fmap).flatten(2), self.dust_bin, self.iters).exp()
        p = tap(taps, "assignment", p[:, :-1])  # B x m x n, dustbin dropped
        agg = l2n(f @ p.transpose(1, 2), dim=1).flatten(1)  # B x (l m), l-major as SALAD's
        d = torch.cat([l2n(self.token_features(cls)), agg], 1)
        return l2n(tap(taps, "head_pre_norm", d))


# --- BoQ (Ali-bey et al. 2024) ---------------------------------------------------------------

class BoQBlock(nn.Module):
    def __init__(self, dim, queries, heads):
        super().__init__()
        self.encoder = nn.TransformerEncoderLayer(dim, heads, 4 * dim, dropout=0.0,
                                                  batch_first=True)
        self.queries = nn.Parameter(torch.randn(1, queries, dim))
        self.self_attn = nn.MultiheadAttention(dim, heads, batch_first=True)
        self.norm_q = nn.LayerNorm(dim)
        self.cross_attn = nn.MultiheadAttention(dim, heads, batch_first=True)
        self.norm_out = nn.LayerNorm(dim)

    def forward(self, x):
        x = self.encoder(x)
        q = self.queries.expand(x.shape[0], -1, -1)
        q = self.norm_q(q + self.self_attn(q, q, q, need_weights=False)[0])
        return x, self.norm_out(self.cross_attn(q, x, x, need_weights=False)[0])


class BoQNet(nn.Module):
    """DINOv2 patch map -> 3x3 conv projection, LayerNorm; blocks of (transformer encoder
    layer over the tokens; learned queries: self-attention, cross-attention to the tokens);
    all blocks' query outputs concatenated, a Linear over the queries, flattened, L2.
    Needs PyTorch's unfused attention path: autograd on while exporting (export_onnx.py)."""

    def __init__(self, vit, proj, queries, layers, row_dim, heads):
        super().__init__()
        self.backbone = vit
        self.proj_c = nn.Conv2d(vit.dim, proj, 3, padding=1)
        self.norm_input = nn.LayerNorm(proj)
        self.blocks = nn.ModuleList(BoQBlock(proj, queries, heads) for _ in range(layers))
        self.fc = nn.Linear(layers * queries, row_dim)
        self.tap_names = ["block1", f"block{min(4, vit.depth)}", "patch_tokens", "queries1",
                          "head_pre_norm"]
        init_transformer(self)

    def forward(self, x, taps=None):
        _, patches, (h, w) = self.backbone(x, taps)
        fmap = patches.transpose(1, 2).reshape(-1, self.backbone.dim, h, w)  # B x C x h x w
        tap(taps, "patch_tokens", fmap)
        x = self.norm_input(self.proj_c(fmap).flatten(2).transpose(1, 2))
        outs = []
        for i, block in enumerate(self.blocks):
            x, q = block(x)
            outs.append(tap(taps, f"queries{i + 1}", q))
        d = self.fc(torch.cat(outs, 1).transpose(1, 2)).flatten(1)  # B x (dim row_dim)
        return l2n(tap(taps, "head_pre_norm", d))


# --- VGG16 + NetVLAD (Arandjelovic et al. 2016) ----------------------------------------------

class NetVLADNet(nn.Module):
    """L2 over channels; soft assignment (1x1 conv, softmax over K clusters); residuals to the
    centroids summed with the assignment weights (as a matmul); intra-L2 per cluster, flatten,
    L2; optionally PCA whitening (Linear, L2)."""

    def __init__(self, vgg, clusters, pca_dim=0):
        super().__init__()
        d = vgg.out_channels
        self.backbone = vgg
        self.conv = nn.Conv2d(d, clusters, 1)
        self.centroids = nn.Parameter(torch.empty(clusters, d))
        self._init_clusters()
        self.pca = nn.Linear(clusters * d, pca_dim) if pca_dim else None
        self.tap_names = ["conv3_3", "conv5_3", "soft_assign", "head_pre_norm"]
        if pca_dim:
            self.tap_names[3:] = ["vlad", "head_pre_norm"]
            init_transformer(self.pca)

    def _init_clusters(self):
        """NetVLAD's initialisation: centroids by k-means on normalised features of (here test)
        images; alpha such that a feature's nearest centroid outweighs its second nearest
        100:1 on average; w = 2 alpha c, b = -alpha |c|^2. Random centroids would sit far from
        every feature, and the residuals would then be nearly the same for every image."""
        k = self.centroids.shape[0]
        with torch.no_grad():
            f = l2n(self.backbone(images(4, 160, 160, seed=13)), dim=1).flatten(2)
            f = f.transpose(1, 2).reshape(-1, f.shape[1])
            c = f[torch.randperm(f.shape[0])[:k]].clone()
            for _ in range(5):  # Lloyd iterations
                nearest = torch.cdist(f, c).argmin(1)
                for j in range(k):
                    if (nearest == j).any():
                        c[j] = f[nearest == j].mean(0)
            d2 = torch.cdist(f, c).pow(2).topk(2, dim=1, largest=False).values
            alpha = -math.log(0.01) / (d2[:, 1] - d2[:, 0]).mean().item()
            self.centroids.copy_(c)
            self.conv.weight.copy_(2 * alpha * c[:, :, None, None])
            self.conv.bias.copy_(-alpha * c.pow(2).sum(1))

    def forward(self, x, taps=None):
        x = l2n(self.backbone(x, taps), dim=1)
        a = tap(taps, "soft_assign", torch.softmax(self.conv(x).flatten(2), dim=1))  # B x K x n
        vlad = a @ x.flatten(2).transpose(1, 2) - self.centroids * a.sum(-1, keepdim=True)
        vlad = l2n(vlad, dim=2).flatten(1)
        if self.pca is None:
            return l2n(tap(taps, "head_pre_norm", vlad))
        vlad = tap(taps, "vlad", l2n(vlad))
        return l2n(tap(taps, "head_pre_norm", self.pca(vlad)))


# --- Families ------------------------------------------------------------------------------

VIT_SMALL = dict(dim=64, depth=4, heads=2, pos_grid=16)  # native 224 x 224
VIT_S14 = dict(dim=384, depth=12, heads=6)
VIT_B14 = dict(dim=768, depth=12, heads=12)
RESNET_SMALL = dict(widths=(8, 16, 32, 64), depths=(1, 1, 1, 1))


def _tv_vit(variant, size):
    if size[0] != size[1]:
        raise ValueError("vit_b_16 takes square inputs only")
    if variant == "full":
        vit = torchvision.models.vit_b_16(weights=None, image_size=size[0])
    else:
        vit = torchvision.models.VisionTransformer(image_size=size[0], patch_size=16, num_layers=2,
                                                   num_heads=2, hidden_dim=64, mlp_dim=256)
    return init_transformer(TorchvisionViT(vit))


def _vit(variant, base, **extra):
    return init_transformer(DinoViT(**(VIT_SMALL if variant == "small" else base), **extra))


def _mixvpr(variant, size):
    small = variant == "small"
    resnet = ResNet(**RESNET_SMALL, stages=3) if small else ResNet(stages=3)
    hw = (stride_out(size[0], resnet.stride), stride_out(size[1], resnet.stride))
    return MixVPRNet(resnet, hw, *((32, 2, 2) if small else (1024, 4, 4)))


# name: (summary, builder(variant, (H, W)), {variant: default size}, other size for verification)
FAMILIES = {
    "dinov2_vits14": ("DINOv2 ViT-S/14 (full: 22M parameters), L2 class token",
                      lambda v, s: DinoV2Net(_vit(v, VIT_S14)),
                      {"small": (224, 224), "full": (224, 224)}, (322, 322)),
    "dinov2_vitb14_reg": ("DINOv2 ViT-B/14 with 4 register tokens (full: 86M), L2 class token",
                          lambda v, s: DinoV2Net(_vit(v, VIT_B14, registers=4)),
                          {"small": (224, 224), "full": (224, 224)}, (322, 322)),
    "vit_b_16": ("torchvision vit_b_16 (full: 86M), L2 class token", _tv_vit,
                 {"small": (224, 224), "full": (224, 224)}, (384, 384)),
    "resnet50_gem": ("CosPlace / EigenPlaces: ResNet-50, GeM, FC 2048->512, L2",
                     lambda v, s: GeMNet(ResNet(**RESNET_SMALL), 64) if v == "small"
                     else GeMNet(ResNet(), 512),
                     {"small": (224, 224), "full": (512, 512)}, (240, 320)),
    "resnet50_mixvpr": ("MixVPR: ResNet-50 to layer3, 4 mixers, 1024 x 4 rows = 4096-D",
                        _mixvpr, {"small": (160, 160), "full": (320, 320)}, (224, 224)),
    "dinov2_salad": ("SALAD: DINOv2 ViT-B/14, 64 clusters x 128 + 256 token = 8448-D",
                     lambda v, s: SaladNet(_vit(v, VIT_B14), *((8, 16, 16, 32) if v == "small"
                                                               else (64, 128, 256, 512))),
                     {"small": (224, 224), "full": (322, 322)}, (322, 322)),
    "dinov2_vits14_salad": ("SALAD on DINOv2 ViT-S/14 (the calibration and speed case of issue "
                            "22): 64 clusters x 128 + 256 token = 8448-D",
                            lambda v, s: SaladNet(_vit(v, VIT_S14), *((8, 16, 16, 32)
                                                                      if v == "small"
                                                                      else (64, 128, 256, 512))),
                            {"small": (224, 224), "full": (322, 322)}, (224, 224)),
    "dinov2_boq": ("BoQ: DINOv2 ViT-B/14, 2 blocks x 64 queries, 384 x 32 = 12288-D",
                   lambda v, s: BoQNet(_vit(v, VIT_B14), *((32, 8, 2, 4, 2) if v == "small"
                                                           else (384, 64, 2, 32, 6))),
                   {"small": (224, 224), "full": (322, 322)}, (322, 322)),
    "vgg16_netvlad": ("NetVLAD: VGG16 conv5_3, 64 clusters x 512 = 32768-D",
                      lambda v, s: NetVLADNet(VGG16((8, 16, 32, 64, 64)), 8) if v == "small"
                      else NetVLADNet(VGG16(), 64),
                      {"small": (224, 224), "full": (480, 640)}, (240, 320)),
    "vgg16_netvlad_pca": ("NetVLAD with PCA whitening to 4096-D (Linear, L2)",
                          lambda v, s: NetVLADNet(VGG16((8, 16, 32, 64, 64)), 8, 64)
                          if v == "small" else NetVLADNet(VGG16(), 64, 4096),
                          {"small": (224, 224), "full": (480, 640)}, (240, 320)),
}


def build(family, variant, size, seed=1):
    """The model in eval mode, its weights drawn from torch.manual_seed(seed) (the same for
    every input size, except where the size is part of the architecture)."""
    if family not in FAMILIES:
        raise KeyError(f"unknown family {family!r}; known: {', '.join(FAMILIES)}")
    if variant not in ("small", "full"):
        raise ValueError("variant must be small or full")
    torch.manual_seed(seed)
    return batch_first_attention(FAMILIES[family][1](variant, tuple(size))).eval()
