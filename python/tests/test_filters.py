"""load_filter and FeatureMapFilter."""

import json

import pytest

import vprfilter


def test_load_filter_reads_layer_channels_and_extra_keys(tmp_path):
    path = tmp_path / "f.json"
    path.write_text(json.dumps({"filter_layer": "conv1", "removed_channels": [5, 1, 3],
                                "note": {"a": [1, 2]}, "seed": 9}))
    f = vprfilter.load_filter(str(path))
    assert isinstance(f, vprfilter.FeatureMapFilter)
    assert f.filter_layer == "conv1"
    assert f.removed_channels == [5, 1, 3]  # removal order kept
    assert f.extra == {"note": {"a": [1, 2]}, "seed": 9}
    assert f.to_dict() == json.loads(path.read_text())
    assert "conv1" in repr(f)


def test_filter_round_trip(tmp_path):
    f = vprfilter.FeatureMapFilter("relu1", [2, 0], extra={"made_by": "test"})
    f.save(str(tmp_path / "g.json"))
    g = vprfilter.load_filter(str(tmp_path / "g.json"))
    assert (g.filter_layer, g.removed_channels, g.extra) == ("relu1", [2, 0], {"made_by": "test"})
    g.extra = {"x": 1}
    assert g.to_dict()["x"] == 1
    with pytest.raises(TypeError, match="extra"):
        g.extra = [1, 2]


@pytest.mark.parametrize("content,field", [
    ('{"removed_channels": [1]}', "filter_layer"),
    ('{"filter_layer": "c", "removed_channels": [1, 1]}', "1"),
    ('not json', "f.json"),
])
def test_malformed_filter_raises_error_naming_file_and_field(tmp_path, content, field):
    path = tmp_path / "f.json"
    path.write_text(content)
    with pytest.raises(vprfilter.Error) as caught:
        vprfilter.load_filter(str(path))
    assert str(path) in str(caught.value)
    assert field in str(caught.value)


def test_soft_filter_weights_describe_and_enter_the_identity(tiny_data, tmp_path):
    """A soft filter's weights scale the maps: all ones describe as no filter does, other weights
    differ and are in the describer's record; weights of the wrong count name the field."""
    import numpy as np
    images = vprfilter.list_images(tiny_data["query"])[:4]

    def describer(weights):
        f = None
        if weights is not None:
            f = vprfilter.FeatureMapFilter("relu1", [])
            f.channel_weights = weights
        return vprfilter.Describer(tiny_data["prototxt"], weights=tiny_data["weights"],
                                   layer="relu2", filter=f, cache=False)

    plain = describer(None).describe(images)
    np.testing.assert_array_equal(describer([1.0] * 16).describe(images), plain)
    half = [0.5 if c % 2 else 1.0 for c in range(16)]
    soft = describer(half)
    assert not np.array_equal(soft.describe(images), plain)
    identity = soft.to_dict()["filter"]
    assert identity["channel_weights"] == half
    path = tmp_path / "soft.json"
    f = vprfilter.FeatureMapFilter("relu1", [])
    f.channel_weights = half
    f.save(str(path))
    assert json.loads(path.read_text())["channel_weights"] == half
    assert vprfilter.load_filter(str(path)).channel_weights == half
    bad = vprfilter.FeatureMapFilter("relu1", [])
    bad.channel_weights = [0.5] * 3
    with pytest.raises(vprfilter.Error, match="channel_weights"):
        vprfilter.Describer(tiny_data["prototxt"], weights=tiny_data["weights"], layer="relu2",
                            filter=bad, cache=False)
