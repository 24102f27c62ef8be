"""Backbones for vpr_architectures.py: a DINOv2-style ViT, ResNet-50 and VGG16, with the
weight initialisation that keeps their activations at realistic scales (issue 22)."""
import math

import torch
import torch.nn as nn
import torch.nn.functional as F
import torchvision

MEAN, STD = [0.485, 0.456, 0.406], [0.229, 0.224, 0.225]  # ImageNet, as all these models use


def l2n(x, dim=-1):
    return F.normalize(x, p=2.0, dim=dim)


def tap(taps, name, x):
    if taps is not None:
        taps[name] = x
    return x


def static(n):
    # A spatial size as a Python int: a fixed-size export then holds constants, not Shape ops.
    # The batch dimension is never made static (exports may have a dynamic batch).
    return int(n)


def images(batch, h, w, seed=7):
    """Seeded test images, normalised: smooth random colour fields plus noise. Unlike i.i.d.
    noise, two of them differ in their global statistics, as photographs do, so that even
    random-weight global descriptors of two images differ clearly."""
    g = torch.Generator().manual_seed(seed)
    low = F.interpolate(torch.rand(batch, 3, 6, 6, generator=g), size=(h, w), mode="bilinear",
                        align_corners=False)
    img = 0.7 * low + 0.3 * torch.rand(batch, 3, h, w, generator=g)
    return (img - torch.tensor(MEAN)[:, None, None]) / torch.tensor(STD)[:, None, None]


# --- DINOv2-style ViT (Oquab et al. 2023; registers: Darcet et al. 2024) ----------------------

class Attention(nn.Module):
    def __init__(self, dim, heads):
        super().__init__()
        self.heads = heads
        self.qkv = nn.Linear(dim, 3 * dim)
        self.proj = nn.Linear(dim, dim)

    def forward(self, x):
        n, d = static(x.shape[1]), static(x.shape[2])
        hd = d // self.heads
        qkv = self.qkv(x).reshape(-1, n, 3, self.heads, hd).permute(2, 0, 3, 1, 4)
        q, k, v = qkv[0], qkv[1], qkv[2]
        a = torch.softmax((q * hd ** -0.5) @ k.transpose(-2, -1), dim=-1)
        return self.proj((a @ v).transpose(1, 2).reshape(-1, n, d))


class LayerScale(nn.Module):
    def __init__(self, dim):
        super().__init__()
        self.gamma = nn.Parameter(torch.full((dim,), 1e-5))

    def forward(self, x):
        return x * self.gamma


class Block(nn.Module):
    """Pre-norm transformer block with LayerScale, as DINOv2's."""

    def __init__(self, dim, heads, mlp_ratio=4):
        super().__init__()
        self.norm1, self.norm2 = nn.LayerNorm(dim, eps=1e-6), nn.LayerNorm(dim, eps=1e-6)
        self.attn = Attention(dim, heads)
        self.mlp = nn.Sequential(nn.Linear(dim, mlp_ratio * dim), nn.GELU(),
                                 nn.Linear(mlp_ratio * dim, dim))
        self.ls1, self.ls2 = LayerScale(dim), LayerScale(dim)

    def forward(self, x):
        x = x + self.ls1(self.attn(self.norm1(x)))
        return x + self.ls2(self.mlp(self.norm2(x)))


class DinoViT(nn.Module):
    """Patch 14, class token, optional register tokens (no position embedding, after the class
    token), position embeddings for a pos_grid x pos_grid grid (37: trained at 518 px) resized
    bicubically to the input's grid. Returns (class token, patch tokens, grid), both normed."""

    def __init__(self, dim, depth, heads, pos_grid=37, registers=0, patch=14):
        super().__init__()
        self.patch, self.registers = patch, registers
        self.patch_embed = nn.Conv2d(3, dim, patch, patch)
        self.cls_token = nn.Parameter(torch.zeros(1, 1, dim))
        self.pos_embed = nn.Parameter(torch.zeros(1, 1 + pos_grid * pos_grid, dim))
        self.register_tokens = nn.Parameter(torch.zeros(1, registers, dim)) if registers else None
        self.blocks = nn.ModuleList(Block(dim, heads) for _ in range(depth))
        self.norm = nn.LayerNorm(dim, eps=1e-6)
        self.dim, self.depth = dim, depth

    def pos_embed_for(self, h, w):
        g = math.isqrt(self.pos_embed.shape[1] - 1)
        if (h, w) == (g, g):
            return self.pos_embed
        # Sizes are Python ints, so a fixed-size export holds one Resize (cubic, a=-0.75,
        # half_pixel) of a constant, which ONNX Runtime folds at load. No antialiasing (DINOv2's
        # default). DINOv2's hub models resize by scale factors (h + 0.1) / g instead of to a
        # size, which changes values slightly but not the operators.
        grid = self.pos_embed[:, 1:].reshape(1, g, g, self.dim).permute(0, 3, 1, 2)
        grid = F.interpolate(grid, size=(h, w), mode="bicubic", align_corners=False)
        grid = grid.permute(0, 2, 3, 1).reshape(1, h * w, self.dim)
        return torch.cat([self.pos_embed[:, :1], grid], 1)

    def forward(self, x, taps=None):
        h, w = static(x.shape[2]) // self.patch, static(x.shape[3]) // self.patch
        x = self.patch_embed(x).flatten(2).transpose(1, 2)
        x = torch.cat([self.cls_token.expand(x.shape[0], -1, -1), x], 1) + self.pos_embed_for(h, w)
        if self.registers:
            regs = self.register_tokens.expand(x.shape[0], -1, -1)
            x = torch.cat([x[:, :1], regs, x[:, 1:]], 1)
        tap(taps, "embed", x)
        for i, block in enumerate(self.blocks):
            x = tap(taps, f"block{i + 1}", block(x))
        x = self.norm(x)
        return x[:, 0], x[:, 1 + self.registers:], (h, w)


def init_transformer(model):
    """Realistic scales: Linear (and attention in-projection) weights N(0, 1/fan_in), so that
    attention logits spread as in trained models (PyTorch's default draws a third of that
    variance); LayerNorm weights near 1; LayerScale 0.1..0.5 (1e-5, DINOv2's training init,
    would make every block an identity); tokens and position embeddings about as large as the
    patch embeddings. Idempotent up to the random draws, so nested models may call it again."""
    with torch.no_grad():
        for m in model.modules():
            if isinstance(m, nn.Linear):
                m.weight.normal_(0.0, m.in_features ** -0.5)
                if m.bias is not None:
                    m.bias.normal_(0.0, 0.02)
            elif isinstance(m, nn.MultiheadAttention):
                m.in_proj_weight.normal_(0.0, m.embed_dim ** -0.5)
                m.in_proj_bias.normal_(0.0, 0.02)
            elif isinstance(m, nn.LayerNorm):
                m.weight.normal_(1.0, 0.05)
                m.bias.normal_(0.0, 0.02)
            elif isinstance(m, LayerScale):
                m.gamma.uniform_(0.1, 0.5)
            elif isinstance(m, DinoViT):
                for p in (m.cls_token, m.pos_embed, m.register_tokens):
                    if p is not None:
                        p.normal_(0.0, 0.5)
            elif isinstance(m, torchvision.models.VisionTransformer):
                m.class_token.normal_(0.0, 0.5)
                m.encoder.pos_embedding.normal_(0.0, 0.5)
    return model


# --- ResNet-50 (v1.5: stride in the 3x3 conv, torchvision's layout) ---------------------------

class Bottleneck(nn.Module):
    def __init__(self, cin, width, stride):
        super().__init__()
        cout = 4 * width
        self.conv1, self.bn1 = nn.Conv2d(cin, width, 1, bias=False), nn.BatchNorm2d(width)
        self.conv2 = nn.Conv2d(width, width, 3, stride, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(width)
        self.conv3, self.bn3 = nn.Conv2d(width, cout, 1, bias=False), nn.BatchNorm2d(cout)
        self.down = None
        if stride != 1 or cin != cout:
            self.down = nn.Sequential(nn.Conv2d(cin, cout, 1, stride, bias=False),
                                      nn.BatchNorm2d(cout))

    def forward(self, x):
        y = F.relu(self.bn1(self.conv1(x)))
        y = F.relu(self.bn2(self.conv2(y)))
        y = self.bn3(self.conv3(y))
        return F.relu(y + (x if self.down is None else self.down(x)))


class ResNet(nn.Module):
    def __init__(self, widths=(64, 128, 256, 512), depths=(3, 4, 6, 3), stages=4):
        super().__init__()
        stem = widths[0]
        self.stem = nn.Sequential(nn.Conv2d(3, stem, 7, 2, 3, bias=False), nn.BatchNorm2d(stem),
                                  nn.ReLU(), nn.MaxPool2d(3, 2, 1))
        layers, cin = [], stem
        for i in range(stages):
            blocks = []
            for j in range(depths[i]):
                blocks.append(Bottleneck(cin, widths[i], 2 if j == 0 and i > 0 else 1))
                cin = 4 * widths[i]
            layers.append(nn.Sequential(*blocks))
        self.layers = nn.ModuleList(layers)
        self.out_channels = cin
        self.stride = 4 * 2 ** (stages - 1)
        calibrate_batchnorm(self)

    def forward(self, x, taps=None):
        x = self.stem(x)
        for i, layer in enumerate(self.layers):
            x = tap(taps, f"layer{i + 1}", layer(x))
        return x


def calibrate_batchnorm(net):
    """Random BatchNorm affine parameters, and running statistics measured on seeded test images
    (train mode, cumulative average), so that activations keep sensible scales as trained
    networks' do. The export folds each BatchNorm into its convolution."""
    with torch.no_grad():
        for m in net.modules():
            if isinstance(m, nn.BatchNorm2d):
                m.weight.uniform_(0.5, 1.5)
                m.bias.normal_(0.0, 0.1)
                m.reset_running_stats()
                m.momentum = None
        net.train()
        net(images(4, 128, 128, seed=11))
        net.eval()


def stride_out(n, stride):
    # Every stride-2 layer in these ResNets (k7 p3, pool k3 p1, k3 p1, k1 p0) gives ceil(n / 2).
    while stride > 1:
        n, stride = (n + 1) // 2, stride // 2
    return n


# --- VGG16 -------------------------------------------------------------------------------------

class VGG16(nn.Module):
    """VGG16's conv layers cut at conv5_3 before its ReLU, as NetVLAD crops it."""

    def __init__(self, widths=(64, 128, 256, 512, 512)):
        super().__init__()
        stages, cin = [], 3
        for i, (w, n) in enumerate(zip(widths, (2, 2, 3, 3, 3))):
            layers = [nn.MaxPool2d(2, 2)] if i else []
            for j in range(n):
                layers += [nn.Conv2d(cin, w, 3, padding=1), nn.ReLU()]
                cin = w
                nn.init.kaiming_normal_(layers[-2].weight, nonlinearity="relu")  # keeps scale
                nn.init.normal_(layers[-2].bias, 0.0, 0.01)
            stages.append(nn.Sequential(*(layers[:-1] if i == 4 else layers)))
        self.stages = nn.ModuleList(stages)
        self.out_channels = cin

    def forward(self, x, taps=None):
        for i, stage in enumerate(self.stages):
            x = tap(taps, f"conv{i + 1}_{2 if i < 2 else 3}", stage(x))
        return x
