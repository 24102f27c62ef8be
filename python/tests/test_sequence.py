"""Sequence matching (include/vprfilter/sequence/, docs/sequence.md) from Python."""

import csv
from pathlib import Path

import numpy as np
import pytest

import vprfilter
from conftest import run_cli


def diagonal(n=30, seed=3):
    rng = np.random.default_rng(seed)
    d = rng.random((n, n), dtype=np.float32) + 0.5
    d[np.arange(n), np.arange(n)] -= 0.5
    return d


def test_match_sequences_equals_the_cli(cli, tmp_path):
    d = diagonal()
    np.save(tmp_path / "d.npy", d)
    run_cli(cli, "sequence", "--distances", tmp_path / "d.npy", "--out", tmp_path / "out",
            "--ds", "6", "--placement", "causal")
    result = vprfilter.match_sequences(d, ds=6, placement="causal")
    assert result["options"]["placement"] == "causal" and result["options"]["ds_used"] == 6
    assert result["status"][:6] == ["no_sequence"] * 6
    assert not result["matched"][:6].any() and result["matched"][6:].all()
    assert (result["reference"][:6] == -1).all()
    with open(tmp_path / "out" / "matches.csv") as f:
        rows = list(csv.DictReader(f))
    assert [int(r["query"]) for r in rows] == list(range(6, 30))
    for r in rows:
        q = int(r["query"])
        assert int(r["best_reference"]) == result["reference"][q]
        assert float(r["quality"]) == pytest.approx(result["uniqueness"][q], rel=1e-6)
        assert [int(t) for t in r["top"].split()] == result["top"][q].tolist()
    assert result["top"].shape == (30, 20) and result["top_scores"].dtype == np.float32


def test_match_sequences_keywords_are_read_by_the_library():
    d = diagonal()
    numpy_scalars = vprfilter.match_sequences(d, ds=np.int64(6), contrast_enhancement=np.bool_(True),
                                              num_threads=1)
    plain = vprfilter.match_sequences(d, ds=6)
    assert numpy_scalars["options"] == plain["options"]
    assert (numpy_scalars["reference"] == plain["reference"]).all()
    with pytest.raises(vprfilter.Error, match="key 'ds' has the wrong type"):
        vprfilter.match_sequences(d, ds="six")
    # top_n is the deprecated name of k, kept for one release.
    with pytest.warns(DeprecationWarning,
                      match="match_sequences: keyword 'top_n' is deprecated, use 'k'"):
        old = vprfilter.match_sequences(d, ds=6, top_n=5)
    with pytest.raises(TypeError, match="give k"):
        vprfilter.match_sequences(d, ds=6, k=20, top_n=5)
    assert old["top"].shape == (30, 5)
    assert np.array_equal(old["top"], vprfilter.match_sequences(d, ds=6, k=5)["top"])


def test_match_sequences_bad_input():
    d = diagonal(8)
    with pytest.raises(vprfilter.Error, match="SequenceOptions::ds = 10 is longer than the traverse"):
        vprfilter.match_sequences(d)
    with pytest.raises(vprfilter.Error, match="unknown key 'dz'"):
        vprfilter.match_sequences(d, dz=4)
    d[2, 3] = np.nan
    with pytest.raises(vprfilter.Error, match="query 2 to reference 3 is not finite"):
        vprfilter.match_sequences(d, ds=4)


def test_localizer_sequence_mode(tiny_data):
    describer = vprfilter.Describer(tiny_data["prototxt"], layer="relu2",
                                    weights=tiny_data["weights"], cache=False)
    paths = [str(Path(tiny_data["reference"]) / "img{}.png".format(i)) for i in range(14)]
    R = describer.describe(paths)
    db = vprfilter.PlaceDatabase(R, names=["ref{}".format(i) for i in range(14)],
                                 describer=describer)
    options = {"ds": 4, "contrast_window": 4, "uniqueness_window": 2}
    loc = vprfilter.Localizer(describer, db, k=3, sequence=options)
    results = [loc.localize(p) for p in paths]
    assert [r["sequence"]["status"] for r in results[:4]] == ["no_sequence"] * 4
    assert [r["sequence"]["best"] for r in results[4:]] == list(range(4, 14))
    assert results[7]["sequence"]["best_name"] == "ref7" and len(results[7]["sequence"]["top"]) == 3
    assert results[7]["sequence"]["top"][0]["name"] == "ref7"
    loc.reset_sequence()
    assert loc.localize(paths[9])["sequence"]["status"] == "no_sequence"
    assert "sequence" not in vprfilter.Localizer(describer, db).localize(paths[0])
    with pytest.raises(vprfilter.Error, match="needs placement causal"):
        vprfilter.Localizer(describer, db, sequence={"placement": "original"})
