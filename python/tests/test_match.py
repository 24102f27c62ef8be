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
    result = py_match(tiny_data, tmp_path / "top", top_only=True, k=3)
    assert result["distances"] is None
    assert not (tmp_path / "top" / "distances.npy").exists()
    # `top` is the deprecated name of k, kept for one release.
    with pytest.warns(DeprecationWarning, match="match: keyword 'top' is deprecated, use 'k'"):
        old = py_match(tiny_data, tmp_path / "old", top_only=True, top=3)
    assert np.array_equal(old["top"], result["top"])
    with pytest.raises(TypeError, match="give k"):
        py_match(tiny_data, tmp_path / "x", k=4, top=3)
    with pytest.raises(TypeError, match="give k"):  # k at its default is still given
        py_match(tiny_data, tmp_path / "x", k=20, top=3)
    with pytest.raises(vprfilter.Error, match="give one ground truth source: GroundTruthSpec::"):
        py_match(tiny_data, tmp_path / "x", gt_npy="gt.npy")
    with pytest.raises(vprfilter.Error, match="GroundTruthSpec::gps needs GroundTruthSpec::radius_m"):
        py_match(tiny_data, tmp_path / "x", gt_tolerance=None, gt_gps=("a.csv", "b.csv"))
    with pytest.raises(vprfilter.Error, match="MatchPipelineOptions::k must be >= 1"):
        py_match(tiny_data, tmp_path / "x", k=0)
    with pytest.raises(vprfilter.Error, match="nolayer"):
        vprfilter.match(tiny_data["prototxt"], "nolayer", tiny_data["reference"],
                        tiny_data["query"], str(tmp_path / "x"), weights=tiny_data["weights"])
    assert not (tmp_path / "x").exists()  # nothing written by a failed run


def test_sequence_equals_the_cli_and_match_sequences(cli, tiny_data, tmp_path):
    common = ["match", "--model", tiny_data["prototxt"], "--weights", tiny_data["weights"],
              "--layer", "relu2", "--reference", tiny_data["reference"], "--query",
              tiny_data["query"], "--gt-tolerance", "1", "--no-cache", "--quiet"]
    run_cli(cli, *common, "--sequence", "--ds", "4", "--contrast-window", "4",
            "--uniqueness-window", "2", "--placement", "causal", "--out", tmp_path / "cli")
    options = {"ds": 4, "contrast_window": 4, "uniqueness_window": 2, "placement": "causal"}
    result = vprfilter.match(tiny_data["prototxt"], "relu2", tiny_data["reference"],
                             tiny_data["query"], str(tmp_path / "py"), weights=tiny_data["weights"],
                             gt_tolerance=1, cache=False, sequence=options)
    for name in ("matches.csv", "summary.json", "pr_paper.csv"):
        assert ((tmp_path / "py" / "sequence" / name).read_text() ==
                (tmp_path / "cli" / "sequence" / name).read_text()), name
    sequence = result["sequence"]
    cli_summary = json.loads((tmp_path / "cli" / "sequence" / "summary.json").read_text())
    assert sequence["summary"] == json.loads(json.dumps(cli_summary))
    # The same matches as match_sequences on the returned matrix; the causal placement matches
    # every query from index ds on: the first ds have no ds + 1 frames of past (docs/sequence.md).
    direct = vprfilter.match_sequences(result["distances"], k=14, **options)
    assert np.array_equal(sequence["reference"], direct["reference"])
    assert np.array_equal(sequence["matched"], direct["matched"])
    assert sequence["unmatched"] == [0, 1, 2, 3]
    assert sequence["evaluated"] == list(range(4, 14))
    assert sequence["status"][:5] == ["no_sequence"] * 4 + ["matched"]
    assert sequence["top"].shape == (14, 14)  # top 20 asked, 14 references
    assert vprfilter.match(tiny_data["prototxt"], "relu2", tiny_data["reference"],
                           tiny_data["query"], str(tmp_path / "plain"),
                           weights=tiny_data["weights"], cache=False)["sequence"] is None
    with pytest.raises(vprfilter.Error, match="consecutive query frames"):
        py_match(tiny_data, tmp_path / "x", sequence={})
    with pytest.raises(vprfilter.Error, match="sequence: unknown key 'length'"):
        py_match(tiny_data, tmp_path / "x", sequence={"length": 3})
    assert not (tmp_path / "x").exists()


def test_seqslam_pixels_equals_the_cli(cli, tiny_data, tmp_path):
    run_cli(cli, "match", "--descriptor", "seqslam-pixels", "--pixel-size", "16x12",
            "--patch-size", "4", "--reference", tiny_data["reference"], "--query",
            tiny_data["query"], "--gt-tolerance", "1", "--no-cache", "--quiet",
            "--out", tmp_path / "cli")
    result = vprfilter.match(None, None, tiny_data["reference"], tiny_data["query"],
                             str(tmp_path / "py"), descriptor="seqslam-pixels",
                             pixel_size=(16, 12), patch_size=4, gt_tolerance=1, cache=False)
    for name in ("matches.csv", "summary.json"):
        assert (tmp_path / "py" / name).read_text() == (tmp_path / "cli" / name).read_text(), name
    assert result["summary"]["protocol"]["descriptor"] == "seqslam-pixels"
    assert result["distances"].shape == (14, 14)
    with pytest.raises(ValueError, match="takes no model"):
        vprfilter.match(tiny_data["prototxt"], None, tiny_data["reference"], tiny_data["query"],
                        str(tmp_path / "x"), descriptor="seqslam-pixels")
    with pytest.raises(ValueError, match="need descriptor='seqslam-pixels'"):
        py_match(tiny_data, tmp_path / "x", patch_size=4)
    with pytest.raises(vprfilter.Error, match="patch_size"):
        vprfilter.match(None, None, tiny_data["reference"], tiny_data["query"],
                        str(tmp_path / "x"), descriptor="seqslam-pixels", patch_size=1)
    with pytest.raises(vprfilter.Error, match="seqslam"):
        vprfilter.match(None, None, tiny_data["reference"], tiny_data["query"],
                        str(tmp_path / "x"), descriptor="sift")
    assert not (tmp_path / "x").exists()
