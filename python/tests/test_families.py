"""Today's VPR families through the Python API (issue 22, item 7): for each architecture of
models/export/ (small variant, seeded random weights, exported at test time), a model card that
the Describer and calibrate take unchanged.

Per family: the Describer's descriptor at the model's own output is the network's forward pass of
the same pixels (vprfilter.Network) and unit length; the paper's 5-region descriptor of an
intermediate layer (a ViT block's patch tokens reshaped to the patch grid, the card's token
layout saying how many prefix tokens to leave out) has 5 x C values; calibrate filters an early
layer against the model's descriptor and the Describer applies the filter file it writes.
Skipped without python3-torch, python3-torchvision and python3-onnx.
"""

import json
import sys

import numpy as np
import pytest

import vprfilter
from conftest import ROOT

# family: (filter layer, 5-region layer, prefix tokens of its token tensors or None for a CNN,
# patch size)
FAMILIES = {
    "dinov2_vits14": ("block1", "block4", 1, 14),
    "dinov2_vitb14_reg": ("block1", "block4", 5, 14),
    "vit_b_16": ("block1", "embed", 1, 16),
    "resnet50_gem": ("layer1", "layer3", None, None),
    "resnet50_mixvpr": ("layer1", "layer3", None, None),
    "dinov2_salad": ("block1", "block4", 1, 14),
    "dinov2_vits14_salad": ("block1", "block4", 1, 14),
    "dinov2_boq": ("block1", "block4", 1, 14),
    "vgg16_netvlad": ("conv3_3", "conv5_3", None, None),
    "vgg16_netvlad_pca": ("conv3_3", "conv5_3", None, None),
}
MEAN = np.array([0.485, 0.456, 0.406]) * 255
STD = np.array([0.229, 0.224, 0.225]) * 255


@pytest.fixture(scope="module")
def export_onnx():
    for module in ("torch", "torchvision", "onnx"):
        pytest.importorskip(module, reason=f"python3-{module} exports the families")
    sys.path.insert(0, str(ROOT / "models" / "export"))
    import export_onnx as exporter
    return exporter


@pytest.fixture(scope="module")
def cards(export_onnx, tmp_path_factory):
    """family -> (card path, export metadata), exported once per module on first use."""
    root = tmp_path_factory.mktemp("families")
    made = {}

    def card(family):
        if family not in made:
            size = export_onnx.va.FAMILIES[family][2]["small"]
            model = root / f"{family}.onnx"
            _, meta = export_onnx.export(family, "small", size, str(model), dynamic_batch=True)
            doc = {"name": f"{family}_small", "format": "onnx", "model": str(model),
                   "preprocessing": {"width": size[1], "height": size[0], "channel_order": "RGB",
                                     "mean": MEAN.tolist(), "std": STD.tolist(), "scale": 1.0,
                                     "resize": "linear"}}
            prefix, patch = FAMILIES[family][2:]
            if prefix is not None:
                doc["token_layout"] = {"prefix_tokens": prefix, "patch_size": patch}
            path = root / f"{family}.json"
            path.write_text(json.dumps(doc))
            made[family] = (str(path), meta)
        return made[family]

    return card


@pytest.mark.parametrize("family", list(FAMILIES))
def test_describer_takes_the_card(family, cards):
    card, meta = cards(family)
    height, width = meta["input_size"]
    pixels = np.random.default_rng(5).integers(0, 256, size=(3, height, width, 3), dtype=np.uint8)
    describer = vprfilter.Describer(card, layer="descriptor", cache=False, batch_size=2)
    got = describer.describe(pixels, rgb=True)
    assert got.shape == (3, meta["descriptor_dim"])
    np.testing.assert_allclose(np.linalg.norm(got, axis=1), 1.0, atol=1e-4)
    # The same pixels through the raw forward pass (already at the card's size: no resize).
    x = ((pixels - MEAN) / STD).astype(np.float32).transpose(0, 3, 1, 2)
    net = vprfilter.Network(card)
    want = net.forward({"image": np.ascontiguousarray(x)}, outputs=["descriptor"])["descriptor"]
    want = want / np.linalg.norm(want, axis=1, keepdims=True)
    np.testing.assert_allclose(got, want, atol=1e-4 * np.abs(want).max())

    # The paper's descriptor of an intermediate layer: 5 regions x its channels.
    layer = FAMILIES[family][1]
    shape = next(l.shape for l in net.layers if l.name == layer)
    channels = shape[-1] if len(shape) == 3 else shape[1]  # tokens N x T x C, maps N x C x H x W
    regions = vprfilter.Describer(card, layer=layer, cache=False).describe(pixels, rgb=True)
    assert regions.shape == (3, 5 * channels)


@pytest.mark.parametrize("family", list(FAMILIES))
def test_calibrate_takes_the_card(family, cards, tiny_data, tmp_path):
    card, meta = cards(family)
    filter_layer, _, prefix, _ = FAMILIES[family]
    out = tmp_path / "filter.json"
    extra = {"keep_prefix_tokens": True} if prefix is not None else {}
    record = vprfilter.calibrate(card, filter_layer, "descriptor", tiny_data["query"],
                                 tiny_data["reference"], calib="1:3:10", hard_offset=3,
                                 negatives=2, batch_size=4, cap=0.25, out=str(out), **extra)
    assert record["filter_layer"] == filter_layer
    assert record == json.loads(out.read_text())
    if prefix is not None:
        assert record["filter_prefix_tokens"] is False
    removed = record["removed_channels"]
    assert len(removed) == len(set(removed))
    images = vprfilter.list_images(tiny_data["query"])[:4]
    plain = vprfilter.Describer(card, layer="descriptor", cache=False).describe(images)
    filtered = vprfilter.Describer(card, layer="descriptor", filter=str(out),
                                   cache=False).describe(images)
    assert filtered.shape == (4, meta["descriptor_dim"])
    np.testing.assert_allclose(np.linalg.norm(filtered, axis=1), 1.0, atol=1e-4)
    assert (np.abs(filtered - plain).max() > 0) == (len(removed) > 0)
