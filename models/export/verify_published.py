"""Checks export_published.py without the published weights: each model is built from its
authors' module code with seeded random weights, put through prepare(), compared with the
authors' unmodified forward pass, exported with export(); or an image folder is described by
the same model for a comparison with `vprfilter describe` (docs/models.md, "What was verified").

    VPR_AUTHORS_SRC=SRC python3 models/export/verify_published.py export NAME OUT.onnx
    VPR_AUTHORS_SRC=SRC python3 models/export/verify_published.py describe NAME IMGS OUT.npy

SRC holds the authors' repositories at the commits of docs/models.md, each in a folder named
owner+name (gmberton+MegaLoc, serizba+salad, amaralibey+Bag-of-Queries, amaralibey+MixVPR,
gmberton+CosPlace, gmberton+EigenPlaces, Nanne+pytorch-NetVlad, QVPR+Patch-NetVLAD) and
facebookresearch/dinov2 as `dinov2`. Nothing is downloaded: torchvision's pretrained weights and
nested torch.hub loads become untrained models, scikit-learn and faiss (imported, unused, by the
NetVLAD code) are stubs, and PyTorch 1.13's missing F.scaled_dot_product_attention is given by
its formula.
"""
import collections
import importlib.util
import math
import os
import sys
import types

os.environ["XFORMERS_DISABLED"] = "1"
import torch
import torch.nn as nn
import torch.nn.functional as F
import torchvision

SRC = os.environ.get("VPR_AUTHORS_SRC", "")
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import export_published as ep  # noqa: E402

# Offline: torchvision weights -> None; torch.hub 'facebookresearch/dinov2' -> the local copy,
# untrained; torch 1.13 has no scaled_dot_product_attention (the current DINOv2 code calls it).
for _name in ("resnet50", "vgg16"):
    _orig = getattr(torchvision.models, _name)
    setattr(torchvision.models, _name,
            lambda *a, _orig=_orig, **k: _orig(weights=None))


def sdpa(q, k, v, attn_mask=None, dropout_p=0.0, is_causal=False):
    return torch.softmax(q @ k.transpose(-2, -1) / math.sqrt(q.shape[-1]), -1) @ v


F.scaled_dot_product_attention = sdpa
_hub_load = torch.hub.load


def local_hub(repo, name, *a, **k):
    if repo == "facebookresearch/dinov2":
        return _hub_load(os.path.join(SRC, "dinov2"), name, source="local", pretrained=False)
    if repo == "gmberton/cosplace":
        return torchvision.models.resnet50()
    raise RuntimeError("no hub here: " + repo)


torch.hub.load = local_hub
for stub in ("sklearn", "sklearn.neighbors", "faiss"):
    mod = types.ModuleType(stub)
    mod.NearestNeighbors = None
    sys.modules[stub] = mod


def load_file(rel, name):
    spec = importlib.util.spec_from_file_location(name, os.path.join(SRC, rel))
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


def build(name):
    if name == "megaloc":
        sys.path.insert(0, os.path.join(SRC, "gmberton+MegaLoc"))
        from megaloc_model import MegaLoc
        return MegaLoc()
    if name == "salad_dinov2_322":  # their VPRModel is a LightningModule: the same two parts
        dino = load_file("serizba+salad/models/backbones/dinov2.py", "salad_dinov2")
        salad = load_file("serizba+salad/models/aggregators/salad.py", "salad_agg")

        class VPRModel(nn.Module):
            def __init__(self):
                super().__init__()
                self.backbone = dino.DINOv2("dinov2_vitb14", num_trainable_blocks=4,
                                            norm_layer=True, return_token=True)
                self.aggregator = salad.SALAD(num_channels=768, num_clusters=64,
                                              cluster_dim=128, token_dim=256)

            def forward(self, x):
                return self.aggregator(self.backbone(x))
        return VPRModel()
    if name.startswith("boq_"):
        sys.path.insert(0, os.path.join(SRC, "amaralibey+Bag-of-Queries"))
        sys.path.insert(0, os.path.join(SRC, "amaralibey+Bag-of-Queries", "src"))
        import hubconf
        from backbones import DinoV2, ResNet
        from boq import BoQ
        if name == "boq_dinov2_322":
            bb = DinoV2()
            agg = BoQ(in_channels=bb.out_channels, proj_channels=384, num_queries=64,
                      num_layers=2, row_dim=12288 // 384)
        else:
            bb = ResNet(backbone_name="resnet50", pretrained=False, crop_last_block=True)
            agg = BoQ(in_channels=bb.out_channels, proj_channels=512, num_queries=64,
                      num_layers=2, row_dim=16384 // 512)
        return hubconf.VPRModel(backbone=bb, aggregator=agg)
    if name == "mixvpr_resnet50_320":  # main.VPRModel needs pytorch_lightning: its two parts
        sys.modules.setdefault("models", types.ModuleType("models"))
        bb = load_file("amaralibey+MixVPR/models/backbones/resnet.py", "mixvpr_resnet").ResNet(
            "resnet50", pretrained=False, layers_to_freeze=-1, layers_to_crop=[4])
        agg = load_file("amaralibey+MixVPR/models/aggregators/mixvpr.py", "mixvpr_agg").MixVPR(
            in_channels=1024, in_h=20, in_w=20, out_channels=1024, mix_depth=4, mlp_ratio=1,
            out_rows=4)
        return nn.Sequential(bb, agg)
    if name == "cosplace_resnet50_512":
        sys.path.insert(0, os.path.join(SRC, "gmberton+CosPlace"))
        from cosplace_model import cosplace_network
        return cosplace_network.GeoLocalizationNet("ResNet50", 2048)
    if name == "eigenplaces_resnet50_512":
        sys.path.insert(0, os.path.join(SRC, "gmberton+EigenPlaces"))
        from eigenplaces_model import eigenplaces_network
        return eigenplaces_network.GeoLocalizationNet_("ResNet50", 2048)
    if name == "netvlad_vgg16_pitts":
        netvlad = load_file("Nanne+pytorch-NetVlad/netvlad.py", "netvlad")
        vgg = torchvision.models.vgg16()
        model = nn.Module()
        model.add_module("encoder", nn.Sequential(*list(vgg.features.children())[:-2]))
        model.add_module("pool", netvlad.NetVLAD(num_clusters=64, dim=512, vladv2=False))
        return ep.NetVLADNet(model, pca=False)
    if name == "netvlad_vgg16_pitts_pca4096":
        sys.path.insert(0, os.path.join(SRC, "QVPR+Patch-NetVLAD"))
        import configparser
        from patchnetvlad.models.models_generic import get_backend, get_model
        dim, encoder = get_backend()
        config = configparser.ConfigParser()
        config["global_params"] = {"pooling": "netvlad", "num_clusters": "64",
                                   "vladv2": "False", "num_pcs": "4096"}
        model = get_model(encoder, dim, config["global_params"], append_pca_layer=True)
        return ep.NetVLADNet(model, pca=True)
    if name == "anyloc_dinov2_vitb14_322":
        return torch.hub.load("facebookresearch/dinov2", "dinov2_vitb14")
    raise SystemExit("unknown " + name)


def randomise(model):
    """Untrained NetVLAD centroids are 0 and LayerScale 1e-5: spread them like trained ones."""
    with torch.no_grad():
        for n, p in model.named_parameters():
            if n.endswith("centroids") or "ls1" in n or "ls2" in n:
                p.normal_(0, 0.1)


def random_model(name):
    torch.manual_seed(0)
    model = build(name).eval()
    randomise(model)
    return model


def export_check(name, out):
    _, (h, w), dim = ep.MODELS[name]
    model = random_model(name)
    x = torch.rand(2, 3, h, w)
    with torch.no_grad():
        ref = ep.first_output(model(x)).clone()
    if name == "anyloc_dinov2_vitb14_322":  # the hub ViT's forward: the class token, not L2'd
        ref = F.normalize(ref, p=2, dim=-1)
    model = ep.prepare(name, model, h, w)
    with torch.no_grad():
        y = ep.first_output(model(x))
    assert y.shape == (2, dim), y.shape
    err = ((y - ref).abs().max() / ref.abs().max()).item()
    ep.export(model, ep.output_names(name, model), h, w, out)
    import onnx
    ops = collections.Counter(n.op_type for n in onnx.load(out).graph.node)
    print(name, "%dx%d" % (w, h), "D", dim,
          "prepared vs authors' forward (batch 2): max rel. diff %.2e" % err)
    print("ops:", " ".join(f"{k}:{v}" for k, v in sorted(ops.items())))


def describe(name, images, out):
    """The card's preprocessing with OpenCV: INTER_AREA to W x H, RGB, ImageNet mean and std."""
    import glob
    import cv2
    import numpy as np
    _, (h, w), _ = ep.MODELS[name]
    model = ep.prepare(name, random_model(name), h, w)
    mean = np.array([123.675, 116.28, 103.53], np.float32)
    std = np.array([58.395, 57.12, 57.375], np.float32)
    xs = []
    for f in sorted(glob.glob(os.path.join(images, "*.jpg"))):
        img = cv2.resize(cv2.imread(f, cv2.IMREAD_COLOR), (w, h), interpolation=cv2.INTER_AREA)
        xs.append(((img[:, :, ::-1].astype(np.float32) - mean) / std).transpose(2, 0, 1))
    with torch.no_grad():
        y = ep.first_output(model(torch.from_numpy(np.stack(xs))))
    np.save(out, y.numpy())
    print(name, tuple(y.shape), "->", out)


def main():
    if not SRC:
        raise SystemExit("set VPR_AUTHORS_SRC (see the docstring)")
    if len(sys.argv) == 4 and sys.argv[1] == "export":
        export_check(sys.argv[2], sys.argv[3])
    elif len(sys.argv) == 5 and sys.argv[1] == "describe":
        describe(sys.argv[2], sys.argv[3], sys.argv[4])
    else:
        raise SystemExit(__doc__)


if __name__ == "__main__":
    main()
