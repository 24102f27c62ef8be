"""vprfilter.Network: the raw forward pass, like ONNX Runtime's InferenceSession.run
(python/src/bind_network.cc).

A tiny ONNX model with known weights (built with the onnx package; skipped without it) is
checked against numpy; the tiny random-weight Caffe model of conftest.py checks the rest.
"""

import json

import numpy as np
import pytest

import vprfilter


def conv2d(x, w, b):
    """Valid 3x3 convolution, stride 1, NCHW, in float64."""
    n, _, h, wd = x.shape
    out = np.zeros((n, w.shape[0], h - 2, wd - 2))
    for i in range(3):
        for j in range(3):
            out += np.einsum("nchw,oc->nohw", x[:, :, i:i + h - 2, j:j + wd - 2], w[:, :, i, j])
    return out + b[None, :, None, None]


@pytest.fixture(scope="module")
def tiny_onnx(tmp_path_factory):
    """image (N x 3 x 12 x 10) -> Conv 3x3 (4 ch) -> Relu 'features' -> GlobalAveragePool ->
    Flatten -> Gemm (4 -> 5) 'descriptor', with its weights for the numpy reference."""
    onnx = pytest.importorskip("onnx", reason="python3-onnx is needed to build the tiny model")
    from onnx import TensorProto, helper, numpy_helper

    rng = np.random.default_rng(3)
    weights = {"w": rng.standard_normal((4, 3, 3, 3)).astype(np.float32),
               "b": rng.standard_normal(4).astype(np.float32),
               "fc_w": rng.standard_normal((5, 4)).astype(np.float32),
               "fc_b": rng.standard_normal(5).astype(np.float32)}
    nodes = [helper.make_node("Conv", ["image", "w", "b"], ["conv"], kernel_shape=[3, 3]),
             helper.make_node("Relu", ["conv"], ["features"]),
             helper.make_node("GlobalAveragePool", ["features"], ["pooled"]),
             helper.make_node("Flatten", ["pooled"], ["flat"]),
             helper.make_node("Gemm", ["flat", "fc_w", "fc_b"], ["descriptor"], transB=1)]
    graph = helper.make_graph(
        nodes, "tiny_onnx",
        [helper.make_tensor_value_info("image", TensorProto.FLOAT, ["N", 3, 12, 10])],
        [helper.make_tensor_value_info("descriptor", TensorProto.FLOAT, ["N", 5])],
        [numpy_helper.from_array(v, k) for k, v in weights.items()])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)])
    path = tmp_path_factory.mktemp("tiny_onnx") / "tiny.onnx"
    onnx.save(model, str(path))
    return str(path), weights


def reference(x, weights):
    features = np.maximum(conv2d(x.astype(np.float64), weights["w"], weights["b"]), 0)
    pooled = features.mean(axis=(2, 3))
    return features, pooled @ weights["fc_w"].T + weights["fc_b"]


@pytest.fixture(scope="module")
def caffe_net(tiny_data):
    return vprfilter.Network(tiny_data["prototxt"], weights=tiny_data["weights"])


def batch(n, shape=(3, 32, 32), seed=0):
    return np.random.default_rng(seed).standard_normal((n, *shape)).astype(np.float32)


def test_onnx_forward_matches_numpy(tiny_onnx):
    path, weights = tiny_onnx
    net = vprfilter.Network(path, num_threads=1)
    assert net.input_name == "image" and net.input_shape == (3, 12, 10)
    assert net.output_names == ["descriptor"]
    assert [(l.name, l.type) for l in net.layers] == [
        ("image", "Input"), ("conv", "Conv"), ("features", "Relu"), ("pooled", "GlobalAveragePool"),
        ("flat", "Flatten"), ("descriptor", "Gemm")]
    assert net.layers[2].shape == (1, 4, 10, 8) and net.layers[2].folded_into is None
    x = batch(3, (3, 12, 10))
    out = net.forward({"image": x}, outputs=["features", "descriptor"])
    assert list(out) == ["features", "descriptor"]
    features, descriptor = reference(x, weights)
    assert out["features"].dtype == np.float32 and out["features"].shape == (3, 4, 10, 8)
    np.testing.assert_allclose(out["features"], features, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(out["descriptor"], descriptor, rtol=1e-5, atol=1e-5)
    # outputs=None: the layers nothing reads, here the graph output.
    np.testing.assert_array_equal(net.forward({"image": x})["descriptor"], out["descriptor"])


def test_batches_are_independent(caffe_net):
    x = batch(4)
    whole = caffe_net.forward({"data": x}, outputs=["conv1", "relu2"])
    for i in range(4):
        one = caffe_net.forward({"data": x[i:i + 1]}, outputs=["relu2"])["relu2"]
        np.testing.assert_allclose(one[0], whole["relu2"][i], rtol=1e-5, atol=1e-6)
    assert whole["conv1"].shape == (4, 16, 30, 30)
    # The arrays are the C++ buffers, kept alive by a capsule (no copy).
    assert type(whole["relu2"].base).__name__ == "PyCapsule"


def test_properties(caffe_net, tiny_data):
    assert caffe_net.input_name == "data" and caffe_net.input_shape == (3, 32, 32)
    names = [l.name for l in caffe_net.layers]
    assert names[0] == "data" and "conv2" in names and names[-1] == "relu2"
    assert caffe_net.output_names == ["relu2"]
    assert caffe_net.name == "tiny" and caffe_net.num_threads == 0
    assert "N x 3 x 32 x 32" in repr(caffe_net)
    assert "LayerInfo(name='data', type='Input', shape=(1, 3, 32, 32))" == repr(caffe_net.layers[0])


def test_model_card(tiny_data, tmp_path):
    card = tmp_path / "tiny.json"
    card.write_text(json.dumps({
        "name": "tiny_card", "format": "caffe", "model": tiny_data["prototxt"],
        "weights": tiny_data["weights"],
        "preprocessing": {"width": 40, "height": 36, "mean": [0, 0, 0]}}))
    net = vprfilter.Network(str(card))
    assert net.input_shape == (3, 36, 40)  # the card's size, as the Describer builds it
    assert net.forward({"data": batch(2, (3, 36, 40))}, outputs=["conv2"])["conv2"].shape == \
        (2, 12, 17, 19)  # Caffe pools with ceil


def test_feed_errors(caffe_net):
    x = batch(2)
    with pytest.raises(ValueError,
                       match=r"feeds: unknown input 'image'.*'data' \(N x 3 x 32 x 32\)"):
        caffe_net.forward({"image": x})
    with pytest.raises(ValueError, match="feeds: no array for the network's input 'data'"):
        caffe_net.forward({})
    with pytest.raises(TypeError, match=r"feeds: expected a dict \{'data'"):
        caffe_net.forward(x)
    with pytest.raises(TypeError, match=r"feeds\['data'\]: expected dtype float32, got float64"):
        caffe_net.forward({"data": x.astype(np.float64)})
    with pytest.raises(ValueError, match=r"feeds\['data'\]: expected a 4-D array "
                                         r"\(N x 3 x 32 x 32\), got 3-D"):
        caffe_net.forward({"data": x[0]})
    with pytest.raises(ValueError, match=r"feeds\['data'\]: expected shape N x 3 x 32 x 32 with "
                                         r"N >= 1, got \(2, 3, 30, 32\)"):
        caffe_net.forward({"data": batch(2, (3, 30, 32))})
    with pytest.raises(ValueError, match=r"got \(0, 3, 32, 32\)"):
        caffe_net.forward({"data": batch(0)})
    with pytest.raises(ValueError, match="C-contiguous"):
        caffe_net.forward({"data": np.asfortranarray(x)})


def test_output_errors(caffe_net):
    feeds = {"data": batch(1)}
    with pytest.raises(vprfilter.Error, match="outputs: layer 'nolayer' is not in network 'tiny'"):
        caffe_net.forward(feeds, outputs=["conv1", "nolayer"])
    with pytest.raises(TypeError, match=r"one str \(pass \['relu2'\]\)"):
        caffe_net.forward(feeds, outputs="relu2")
    with pytest.raises(ValueError, match="at least one layer name"):
        caffe_net.forward(feeds, outputs=[])
    with pytest.raises(TypeError, match="outputs: expected a list of layer names"):
        caffe_net.forward(feeds, outputs=[1, 2])
    # A repeated name is computed once.
    assert list(caffe_net.forward(feeds, outputs=["relu2", "relu2"])) == ["relu2"]


def test_constructor_errors(tiny_data, tmp_path):
    with pytest.raises(vprfilter.Error, match="weights"):
        vprfilter.Network(tiny_data["prototxt"])
    with pytest.raises(vprfilter.Error, match="missing.onnx"):
        vprfilter.Network(str(tmp_path / "missing.onnx"))
    with pytest.raises(ValueError, match="num_threads"):
        vprfilter.Network(tiny_data["prototxt"], weights=tiny_data["weights"], num_threads=-1)
    with pytest.raises(TypeError, match="model: expected a path"):
        vprfilter.Network(3)


def test_filter_zeroes_the_channels(caffe_net, tmp_path):
    feeds = {"data": batch(2)}
    plain = caffe_net.forward(feeds, outputs=["conv1", "relu2"])
    f = vprfilter.FeatureMapFilter("conv1", [0, 3])
    filtered = caffe_net.forward(feeds, outputs=["conv1", "relu2"], filter=f)
    assert not filtered["conv1"][:, [0, 3]].any()
    np.testing.assert_array_equal(filtered["conv1"][:, 1], plain["conv1"][:, 1])
    assert not np.array_equal(filtered["relu2"], plain["relu2"])
    f.save(str(tmp_path / "f.json"))
    from_file = caffe_net.forward(feeds, outputs=["relu2"], filter=str(tmp_path / "f.json"))
    np.testing.assert_array_equal(from_file["relu2"], filtered["relu2"])
    with pytest.raises(TypeError, match="filter: expected a path or a vprfilter.FeatureMapFilter"):
        caffe_net.forward(feeds, filter=3)
    with pytest.raises(vprfilter.Error, match="out of range"):
        caffe_net.forward(feeds, filter=vprfilter.FeatureMapFilter("conv1", [16]))


def test_forward_releases_the_gil(caffe_net, assert_releases_the_gil):
    feeds = {"data": batch(8)}
    assert_releases_the_gil(lambda: caffe_net.forward(feeds, outputs=["relu2"]))


def test_bf16_precision_is_close_to_f32(caffe_net, tiny_data):
    """precision='bf16' (NetworkOptions::precision): within 2e-2 of f32 relative to the largest
    magnitude, and not identical (bf16 products ran). Skipped on a CPU without AVX512_BF16."""
    try:
        net = vprfilter.Network(tiny_data["prototxt"], weights=tiny_data["weights"],
                                precision="bf16")
    except vprfilter.Error as e:
        assert "NetworkOptions::precision bf16" in str(e)
        pytest.skip("this CPU has no native bf16 products")
    assert net.precision == "bf16" and caffe_net.precision == "f32"
    x = batch(2)
    want = caffe_net.forward({"data": x}, outputs=["relu2"])["relu2"]
    got = net.forward({"data": x}, outputs=["relu2"])["relu2"]
    assert np.abs(got - want).max() <= 2e-2 * np.abs(want).max()
    assert not np.array_equal(got, want)
    # A Describer in bf16 has another identity than the f32 one (databases keep them apart).
    kwargs = dict(layer="relu2", weights=tiny_data["weights"], cache=False)
    d16 = vprfilter.Describer(tiny_data["prototxt"], precision="bf16", **kwargs)
    assert d16.identity["precision"] == "bf16" and d16.to_dict()["precision"] == "bf16"
    assert "precision" not in vprfilter.Describer(tiny_data["prototxt"], **kwargs).identity
    with pytest.raises(vprfilter.Error,
                       match="precision 'fp16': expected f32, bf16 or f32-winograd"):
        vprfilter.Network(tiny_data["prototxt"], weights=tiny_data["weights"], precision="fp16")
