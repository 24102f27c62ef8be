"""compare: the paired comparison of two distance matrices (docs/metrics.md, "Paired comparison")."""

import numpy as np
import pytest
from scipy.stats import binomtest

import vprfilter


def two_reference_case(b, c, both=0, neither=0):
    """Distances to 2 references where every query's true reference is 0: A gets b + both
    queries right, B gets c + both; b queries only A, c only B."""
    n = b + c + both + neither
    right, wrong = [0.1, 0.5], [0.5, 0.1]
    a = np.array([right] * b + [wrong] * c + [right] * both + [wrong] * neither, np.float32)
    bb = np.array([wrong] * b + [right] * c + [right] * both + [wrong] * neither, np.float32)
    gt = vprfilter.GroundTruth(2, [[0]] * n)
    return a, bb, gt


@pytest.mark.parametrize("b,c", [(0, 0), (1, 8), (0, 4), (3, 3), (5, 17), (40, 60),
                                 (0, 50), (450, 551), (3000, 3300), (10000, 10500)])
def test_mcnemar_p_equals_scipy_binomtest(b, c):
    a, bb, gt = two_reference_case(b, c, both=7, neither=2)
    got = vprfilter.compare(a, bb, gt, resamples=20)
    assert got["mcnemar"]["b"] == b and got["mcnemar"]["c"] == c
    expected = 1.0 if b + c == 0 else binomtest(min(b, c), b + c, 0.5).pvalue
    assert got["mcnemar"]["p_value"] == pytest.approx(expected, rel=1e-9, abs=0)
    # Swapping the methods swaps b and c and negates the change.
    swapped = vprfilter.compare(bb, a, gt, resamples=20)
    assert (swapped["mcnemar"]["b"], swapped["mcnemar"]["c"]) == (c, b)
    assert swapped["mcnemar"]["p_value"] == got["mcnemar"]["p_value"]
    assert swapped["delta_recall_at_1"]["delta"] == pytest.approx(
        -got["delta_recall_at_1"]["delta"])


def random_distances(queries, references, seed):
    rng = np.random.default_rng(seed)
    d = rng.uniform(0.3, 1.0, size=(queries, references)).astype(np.float32)
    for q in range(queries):
        if rng.random() < 0.6:
            d[q, q] = rng.uniform(0.0, 0.3)
    return d


def test_compare_agrees_with_evaluate():
    gt = vprfilter.GroundTruth.from_frame_tolerance(60, 50, 1)
    d1, d2 = random_distances(50, 60, 1), random_distances(50, 60, 2)
    e1, e2 = vprfilter.evaluate(d1, gt, queries="0:44"), vprfilter.evaluate(d2, gt, queries="0:44")
    got = vprfilter.compare(d1, d2, gt, queries="0:44", resamples=2000, seed=5)
    assert got["queries"] == 45
    for side, e in (("a", e1), ("b", e2)):
        assert got[side]["recall_at_1"] == e["recall_at_1"]
        assert got[side]["max_f1_paper"] == e["max_f1_paper"]
        assert got[side]["f1_floor"] == e["f1_floor"]
        assert got[side]["max_f1_at_floor"] is True
    delta = got["delta_recall_at_1"]
    assert delta["delta"] == pytest.approx(e2["recall_at_1"] - e1["recall_at_1"])
    assert delta["lower"] <= delta["delta"] <= delta["upper"]
    f1 = got["delta_max_f1_paper"]
    assert f1["delta"] == pytest.approx(e2["max_f1_paper"] - e1["max_f1_paper"])
    assert f1["lower"] <= f1["delta"] <= f1["upper"]
    # b and c from evaluate's per-query correctness.
    c1, c2 = e1["per_query"]["correct"], e2["per_query"]["correct"]
    assert got["mcnemar"]["b"] == sum(x and not y for x, y in zip(c1, c2))
    assert got["mcnemar"]["c"] == sum(y and not x for x, y in zip(c1, c2))
    assert got["bootstrap"] == {"resamples": 2000, "confidence": 0.95, "seed": 5}
    assert got["protocol"]["window"] == 1
    # Seeded: the same call gives the same interval.
    assert vprfilter.compare(d1, d2, gt, queries="0:44", resamples=2000, seed=5) == got


def test_defaults_are_the_library_options():
    gt = vprfilter.GroundTruth.from_frame_tolerance(12, 10, 0)
    d = random_distances(10, 12, 3)
    got = vprfilter.compare(d, d, gt)
    assert got["bootstrap"] == {"resamples": 10000, "confidence": 0.95, "seed": 1}
    assert got["delta_recall_at_1"] == {"delta": 0.0, "lower": 0.0, "upper": 0.0,
                                        "undefined_resamples": 0}
    assert got["mcnemar"] == {"b": 0, "c": 0, "p_value": 1.0}


def test_argument_errors():
    gt = vprfilter.GroundTruth.from_frame_tolerance(4, 3, 0)
    d = np.zeros((3, 4), dtype=np.float32)
    with pytest.raises(ValueError, match="the same queries x references"):
        vprfilter.compare(d, np.zeros((3, 5), dtype=np.float32), gt)
    with pytest.raises(TypeError, match="distances_b: expected dtype float32"):
        vprfilter.compare(d, d.astype(np.float64), gt)
    with pytest.raises(vprfilter.Error, match="PairedBootstrapOptions::resamples must be >= 1"):
        vprfilter.compare(d, d, gt, resamples=0)
    with pytest.raises(vprfilter.Error, match="PairedBootstrapOptions::confidence"):
        vprfilter.compare(d, d, gt, confidence=1.5)
