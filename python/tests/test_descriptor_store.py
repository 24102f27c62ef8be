"""vprfilter.load_descriptors on the shards `vprfilter describe --shard` writes."""

import numpy as np
import pytest

import vprfilter
from conftest import run_cli


def test_load_descriptors_equals_the_unsharded_describe(cli, tiny_data, tmp_path):
    model = ["--model", tiny_data["prototxt"], "--weights", tiny_data["weights"], "--layer",
             "relu2", "--batch", "4", "--no-cache", "--quiet", "--images", tiny_data["reference"]]
    run_cli(cli, "describe", *model, "--out", tmp_path / "full.npy")
    manifest = tmp_path / "map.json"
    for i in range(3):
        run_cli(cli, "describe", *model, "--out", manifest, "--shard", "{}/3".format(i))
    full = np.load(tmp_path / "full.npy")
    loaded = vprfilter.load_descriptors(str(manifest), verify_checksums=True)
    assert loaded.dtype == np.float32
    assert np.array_equal(loaded, full)
    shards = vprfilter.load_descriptors(str(manifest), shards=True)
    assert [len(s) for s in shards] == [8, 4, 2]  # 4 batches of 4 (the last of 2) over 3 shards
    assert np.array_equal(np.concatenate(shards), full)
    assert not shards[0].flags.writeable
    with pytest.raises(ValueError):
        shards[0][0, 0] = 1.0
    (tmp_path / "map.shard-1-of-3.npy").unlink()
    with pytest.raises(vprfilter.Error, match="map.shard-1-of-3.npy is missing"):
        vprfilter.load_descriptors(str(manifest))
