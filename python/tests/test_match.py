"""vprfilter.match: the `vprfilter match` pipeline as a function writes the CLI's files and returns
what it computed."""

import json

import numpy as np
import pytest

import vprfilter
from conftest import run_cli


def match_args(data, out):
    return ["match", "--model", data["prototxt"], "--weights", data["weights"], "--layer", "relu2",
            "--reference", data["reference"], "--query", data["query"], "--gt-tolerance", "1",
            "--queries", "2:2:12", "--no-cache", "--quiet", "--out", out]


def py_match(data, out, **kwargs):
    options = dict(weights=data["weights"], gt_tolerance=1, queries="2:2:12", cache=False)
    options.update(kwargs)
    return vprfilter.match(data["prototxt"], "relu2", data["reference"], data["query"], str(out),
                           **options)


def test_files_equal_the_cli(cli, tiny_data, tmp_path):
    run_cli(cli, *match_args(tiny_data, tmp_path / "cli"))
    result = py_match(tiny_data, tmp_path / "py")
    for name in ("matches.csv", "pr_paper.csv", "pr_standard.csv"):
        assert (tmp_path / "py" / name).read_text() == (tmp_path / "cli" / name).read_text(), name
    assert np.array_equal(np.load(tmp_path / "py" / "distances.npy"),
                          np.load(tmp_path / "cli" / "distances.npy"))
    cli_summary = json.loads((tmp_path / "cli" / "summary.json").read_text())
    py_summary = json.loads((tmp_path / "py" / "summary.json").read_text())
    assert py_summary == cli_summary
    assert result["summary"] == json.loads(json.dumps(cli_summary))
    assert result["query_indices"] == [2, 4, 6, 8, 10, 12]
    assert result["best"].shape == (6,) and result["top"].shape == (6, 14)
    assert result["distances"].shape == (6, 14) and result["distances"].dtype == np.float32
    assert np.array_equal(result["distances"], np.load(tmp_path / "cli" / "distances.npy"))
    assert np.array_equal(result["best"], result["distances"].argmin(axis=1))


def test_top_only_and_errors(tiny_data, tmp_path):
    result = py_match(tiny_data, tmp_path / "top", top_only=True, top=3)
    assert result["distances"] is None
    assert not (tmp_path / "top" / "distances.npy").exists()
    with pytest.raises(ValueError, match="one ground truth"):
        py_match(tiny_data, tmp_path / "x", gt_npy="gt.npy")
    with pytest.raises(ValueError, match="radius"):
        py_match(tiny_data, tmp_path / "x", gt_tolerance=None, gt_gps=("a.csv", "b.csv"))
    with pytest.raises(vprfilter.Error, match="MatchPipelineOptions::top must be >= 1"):
        py_match(tiny_data, tmp_path / "x", top=0)
    with pytest.raises(vprfilter.Error, match="nolayer"):
        vprfilter.match(tiny_data["prototxt"], "nolayer", tiny_data["reference"],
                        tiny_data["query"], str(tmp_path / "x"), weights=tiny_data["weights"])
    assert not (tmp_path / "x").exists()  # nothing written by a failed run
