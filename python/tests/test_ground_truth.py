"""Ground-truth readers and the dense conversions."""

import numpy as np
import pytest

import vprfilter
from conftest import write_mat_v5


def band(references, queries, tolerance):
    r = np.arange(references)[:, None]
    q = np.arange(queries)[None, :]
    return np.abs(r - q) <= tolerance


def test_from_frame_tolerance():
    gt = vprfilter.GroundTruth.from_frame_tolerance(6, 5, 1)
    assert gt.shape == (6, 5)
    assert (gt.num_references, gt.num_queries) == (6, 5)
    dense = gt.to_dense()
    assert dense.dtype == np.bool_ and dense.shape == (6, 5)
    np.testing.assert_array_equal(dense, band(6, 5, 1))
    np.testing.assert_array_equal(np.asarray(gt), dense)
    assert gt.num_true == int(dense.sum())
    assert gt.matches(0) == [0, 1]
    assert gt.is_match(2, 3) and not gt.is_match(0, 3)
    assert gt.source == {"source": "frame_tolerance", "tolerance_frames": 1}
    same = vprfilter.ground_truth_from_frame_tolerance(6, 5, 1)
    np.testing.assert_array_equal(same.to_dense(), dense)
    with pytest.raises(IndexError):
        gt.matches(5)


@pytest.mark.parametrize("dtype", [np.bool_, np.int8, np.uint8, np.int32, np.int64, np.uint16])
def test_dense_array_round_trip(dtype):
    dense = np.zeros((4, 3), dtype=dtype)
    dense[0, 0] = dense[3, 1] = dense[2, 2] = 1
    gt = vprfilter.GroundTruth(dense)
    np.testing.assert_array_equal(gt.to_dense(), dense.astype(bool))
    assert gt.queries_without_match() == []
    # Any strides: a transposed view is read as given (it is a 3 x 4 relation).
    np.testing.assert_array_equal(vprfilter.GroundTruth(dense.T).to_dense(), dense.T.astype(bool))


def test_dense_array_errors():
    with pytest.raises(TypeError, match="float64"):
        vprfilter.GroundTruth(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="2-D"):
        vprfilter.GroundTruth(np.zeros((3, 3, 1), dtype=bool))


def test_from_lists_and_select():
    gt = vprfilter.GroundTruth(5, [[0, 1], [], [4]])
    assert gt.queries_without_match() == [1]
    sub = gt.select([2, 0])
    assert sub.shape == (5, 2)
    assert sub.matches(0) == [4] and sub.matches(1) == [0, 1]
    with pytest.raises(vprfilter.Error):
        vprfilter.GroundTruth(2, [[3]])


def test_read_npy(tmp_path):
    dense = band(7, 5, 2)
    np.save(tmp_path / "gt.npy", dense.astype(np.uint8))
    gt = vprfilter.read_npy_ground_truth(str(tmp_path / "gt.npy"))
    np.testing.assert_array_equal(gt.to_dense(), dense)
    assert gt.source == {"source": "npy", "file": str(tmp_path / "gt.npy")}


def test_read_csv_pairs_and_ranges(tmp_path):
    (tmp_path / "pairs.csv").write_text("query,reference\n0,1\n2,3\n2,4\n")
    gt = vprfilter.read_csv_ground_truth(str(tmp_path / "pairs.csv"), 6, 4)
    assert gt.shape == (6, 4)
    assert gt.matches(0) == [1] and gt.matches(2) == [3, 4] and gt.queries_without_match() == [1, 3]
    (tmp_path / "ranges.csv").write_text("query,first,last\n0,0,2\n1,3,3\n")
    gt = vprfilter.read_csv_ground_truth(str(tmp_path / "ranges.csv"))
    assert gt.shape == (4, 2) and gt.matches(0) == [0, 1, 2]


def test_read_mat(tmp_path):
    dense = band(5, 4, 1)
    write_mat_v5(tmp_path / "gt.mat", "GPSMatrix", dense)
    write_mat_v5(tmp_path / "other.mat", "truth", dense.T)
    gt = vprfilter.read_mat_ground_truth(str(tmp_path / "gt.mat"))
    np.testing.assert_array_equal(gt.to_dense(), dense)
    assert gt.source["source"] == "mat" and gt.source["variable"] == "GPSMatrix"
    gt = vprfilter.read_mat_ground_truth(str(tmp_path / "other.mat"), variable="truth")
    np.testing.assert_array_equal(gt.to_dense(), dense.T)
    with pytest.raises(vprfilter.Error, match="GPSMatrix"):
        vprfilter.read_mat_ground_truth(str(tmp_path / "other.mat"))


def test_from_gps(tmp_path):
    (tmp_path / "ref.csv").write_text("easting,northing\n0,0\n10,0\n20,0\n")
    (tmp_path / "query.csv").write_text("easting,northing\n1,0\n19,0\n")
    gt = vprfilter.GroundTruth.from_gps(str(tmp_path / "ref.csv"), str(tmp_path / "query.csv"),
                                        5.0)
    assert gt.shape == (3, 2)
    assert gt.matches(0) == [0] and gt.matches(1) == [2]
    same = vprfilter.ground_truth_from_gps(str(tmp_path / "ref.csv"),
                                           str(tmp_path / "query.csv"), 9.5)
    assert same.matches(0) == [0, 1] and same.source["radius_m"] == 9.5
