"""evaluate: the summary.json of `vprfilter evaluate`, argument checks."""


import numpy as np
import pytest

import vprfilter
from conftest import read_json, run_cli


def distances(queries, references, seed=3):
    rng = np.random.default_rng(seed)
    d = rng.uniform(0.3, 1.0, size=(queries, references)).astype(np.float32)
    for q in range(min(queries, references)):
        if q % 4 != 3:  # most queries nearest to their own frame
            d[q, q] = rng.uniform(0.0, 0.2)
    return d


def key_tree(value):
    """The nested keys of a JSON value (lists by their first element)."""
    if isinstance(value, dict):
        return {k: key_tree(v) for k, v in value.items()}
    if isinstance(value, list) and value and isinstance(value[0], dict):
        return [key_tree(value[0])]
    return None


def cli_summary(cli, tmp_path, d, *flags):
    np.save(tmp_path / "d.npy", d)
    run_cli(cli, "evaluate", "--distances", tmp_path / "d.npy", "--out", tmp_path / "out", *flags)
    return read_json(tmp_path / "out" / "summary.json")


def without_sources(summary):
    """The summary without the recorded sources and the Python-only per-query lists."""
    summary = {k: v for k, v in summary.items() if k != "per_query"}
    summary["protocol"] = {k: v for k, v in summary["protocol"].items() if k != "sources"}
    return summary


def test_keys_and_values_equal_the_cli_summary(cli, tmp_path):
    d = distances(30, 32)
    expected = cli_summary(cli, tmp_path, d, "--gt-tolerance", "2")
    got = vprfilter.evaluate(d, vprfilter.GroundTruth.from_frame_tolerance(32, 30, 2))
    assert set(got) == set(expected) | {"per_query"}
    got = {k: v for k, v in got.items() if k != "per_query"}
    assert key_tree(got) == key_tree(expected)
    assert without_sources(got) == without_sources(expected)
    assert got["protocol"]["window"] == 2  # the tolerance, as in the CLI


def test_window_queries_and_npy_ground_truth_equal_the_cli(cli, tmp_path):
    d = distances(20, 25)
    dense = np.zeros((25, 20), dtype=bool)
    dense[np.arange(20), np.arange(20)] = True
    dense[5, 19] = True
    np.save(tmp_path / "gt.npy", dense)
    expected = cli_summary(cli, tmp_path, d, "--gt-npy", tmp_path / "gt.npy", "--window", "4",
                           "--queries", "1:2:17")
    got = vprfilter.evaluate(d, vprfilter.read_npy_ground_truth(str(tmp_path / "gt.npy")),
                             window=4, queries="1:2:17")
    assert without_sources(got) == without_sources(expected)
    # A dense array as the ground truth gives the same metrics (only the recorded source differs).
    from_array = vprfilter.evaluate(d, dense, window=4, queries="1:2:17")
    assert from_array["protocol"]["ground_truth"] == {"source": "array"}
    for key in expected:
        if key != "protocol":
            assert from_array[key] == expected[key], key


def test_per_query_lists_every_evaluated_query():
    d = distances(20, 25)
    dense = np.zeros((25, 20), dtype=bool)
    dense[np.arange(20), np.arange(20)] = True
    dense[:, 8] = False  # query 8 has no true match
    summary = vprfilter.evaluate(d, dense, queries="2:3:17")
    got = summary["per_query"]
    assert set(got) == {"query", "correct", "has_match", "quality"}
    assert got["query"] == [2, 5, 8, 11, 14, 17]
    best = d.argmin(axis=1)
    assert got["correct"] == [bool(dense[best[q], q]) for q in got["query"]]
    assert got["has_match"] == [q != 8 for q in got["query"]]
    assert all(0 <= v <= 1 for v in got["quality"])
    assert sum(got["correct"]) == summary["correct_best_matches"]


def test_default_window_is_10_without_a_tolerance(cli, tmp_path):
    d = distances(12, 12)
    dense = np.eye(12, dtype=np.int32)
    np.save(tmp_path / "gt.npy", dense)
    expected = cli_summary(cli, tmp_path, d, "--gt-npy", tmp_path / "gt.npy")
    got = vprfilter.evaluate(d, vprfilter.read_npy_ground_truth(str(tmp_path / "gt.npy")))
    assert got["protocol"]["window"] == 10 == expected["protocol"]["window"]
    assert without_sources(got) == without_sources(expected)


def test_distance_argument_errors():
    gt = vprfilter.GroundTruth.from_frame_tolerance(4, 3, 0)
    good = np.zeros((3, 4), dtype=np.float32)
    with pytest.raises(TypeError, match=r"distances: expected dtype float32, got float64"):
        vprfilter.evaluate(good.astype(np.float64), gt)
    with pytest.raises(TypeError, match=r"distances: expected a numpy.ndarray.*got list"):
        vprfilter.evaluate(good.tolist(), gt)
    with pytest.raises(ValueError, match=r"distances: expected a 2-D array.*got 1-D"):
        vprfilter.evaluate(good.ravel(), gt)
    wide = np.zeros((3, 8), dtype=np.float32)
    with pytest.raises(ValueError, match=r"distances: expected a C-contiguous array"):
        vprfilter.evaluate(wide[:, ::2], gt)
    with pytest.raises(ValueError, match=r"C-contiguous"):
        vprfilter.evaluate(np.zeros((4, 3), dtype=np.float32).T, gt)
    with pytest.raises(TypeError, match=r"ground_truth: expected a vprfilter.GroundTruth"):
        vprfilter.evaluate(good, "gt.npy")
    with pytest.raises(TypeError, match=r"ground_truth: .*float32"):
        vprfilter.evaluate(good, np.zeros((4, 3), dtype=np.float32))
    with pytest.raises(vprfilter.Error, match="EvaluationOptions::window must be >= 0, got -1"):
        vprfilter.evaluate(good, gt, window=-1)
    with pytest.raises(vprfilter.Error,
                       match="EvaluationOptions::queries 0:5: index 5 is outside the 3 queries"):
        vprfilter.evaluate(good, gt, queries="0:5")
    with pytest.raises(vprfilter.Error, match="4 references x 3 queries"):
        vprfilter.evaluate(np.zeros((3, 5), dtype=np.float32), gt)


def test_nan_metrics_become_none():
    # No query has a true match: precision and recall are 0/0 (null in summary.json).
    gt = vprfilter.GroundTruth(4, [[], [], []])
    got = vprfilter.evaluate(distances(3, 4), gt)
    assert got["recall_at_1"] is None
    assert got["queries_without_match"] == [0, 1, 2]


def test_evaluate_releases_the_gil(assert_releases_the_gil):
    d = distances(300, 300)
    gt = vprfilter.GroundTruth.from_frame_tolerance(300, 300, 2)
    assert_releases_the_gil(lambda: vprfilter.evaluate(d, gt))