"""The package itself: version, exception type, C++ errors carried over with their message."""

import numpy as np
import pytest

import vprfilter
from conftest import cli_error


def test_version_matches_cli(cli):
    from conftest import run_cli
    # The first line; the second names the OpenMP wait policy (docs/cli.md).
    assert run_cli(cli, "--version").stdout.splitlines()[0] == "vprfilter " + vprfilter.__version__


def test_error_is_runtime_error():
    assert issubclass(vprfilter.Error, RuntimeError)
    with pytest.raises(RuntimeError):
        vprfilter.load_filter("/nonexistent/filter.json")


def test_error_message_equals_the_cli_one(cli, tmp_path):
    missing = tmp_path / "missing.npy"
    distances = tmp_path / "d.npy"
    np.save(distances, np.zeros((3, 3), dtype=np.float32))
    expected = cli_error(cli, "evaluate", "--distances", distances, "--gt-npy", missing)
    with pytest.raises(vprfilter.Error) as caught:
        vprfilter.read_npy_ground_truth(str(missing))
    assert str(caught.value) == expected


def test_shape_error_message_equals_the_cli_one(cli, tmp_path):
    gt = tmp_path / "gt.npy"
    np.save(gt, np.eye(4, dtype=bool))
    distances = tmp_path / "d.npy"
    np.save(distances, np.zeros((3, 4), dtype=np.float32))  # 3 queries, 4 references
    cli_message = cli_error(cli, "evaluate", "--distances", distances, "--gt-npy", gt)
    with pytest.raises(vprfilter.Error) as caught:
        vprfilter.evaluate(np.zeros((3, 4), dtype=np.float32),
                           vprfilter.read_npy_ground_truth(str(gt)))
    assert str(caught.value) == cli_message


def test_list_images_natural_order(tmp_path):
    for name in ("Image10.jpg", "image2.png", "Image1.bmp", "notes.txt"):
        (tmp_path / name).write_bytes(b"")
    assert [p.split("/")[-1] for p in vprfilter.list_images(str(tmp_path))] == [
        "Image1.bmp", "image2.png", "Image10.jpg"]
    with pytest.raises(vprfilter.Error, match="does not exist"):
        vprfilter.list_images(str(tmp_path / "missing"))
    (tmp_path / "empty").mkdir()
    with pytest.raises(vprfilter.Error, match="no image"):
        vprfilter.list_images(str(tmp_path / "empty"))
