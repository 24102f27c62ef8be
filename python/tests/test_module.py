"""The package itself: version, exception type, C++ errors carried over with their message."""

import re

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
    assert "the distance matrix: 4 references x 3 queries" in cli_message


def test_a_transposed_distance_matrix_is_named_as_such():
    gt = vprfilter.GroundTruth.from_frame_tolerance(5, 3, 1)  # 5 references x 3 queries
    with pytest.raises(vprfilter.Error, match=r"the distance matrix: 3 references x 5 "
                                              r"queries \(transposed\?"):
        vprfilter.evaluate(np.zeros((5, 3), dtype=np.float32), gt)  # references x queries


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


def _import_in_fresh_interpreter(prelude, env_update):
    """__version_info__, the child's OMP_WAIT_POLICY and its warnings after `prelude; import
    vprfilter`, and what libgomp itself says it runs with (OMP_DISPLAY_ENV, printed on stderr when
    it loads: GOMP_SPINCOUNT is 0 when the threads wait passively)."""
    import json
    import os
    import subprocess
    import sys
    env = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
    env["OMP_DISPLAY_ENV"] = "VERBOSE"
    env.update(env_update)
    code = (prelude + "\nimport json, os, warnings\nwarnings.simplefilter('always')\n"
            "with warnings.catch_warnings(record=True) as caught:\n"
            "    import vprfilter\n"
            "print(json.dumps([vprfilter.__version_info__, os.environ.get('OMP_WAIT_POLICY'),\n"
            "                  [str(w.message) for w in caught]]))")
    child = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                           check=True)
    spincount = re.search(r"GOMP_SPINCOUNT = '(\d+)'", child.stderr)
    assert spincount, "libgomp did not display its environment:\n" + child.stderr
    return (*json.loads(child.stdout.splitlines()[-1]), int(spincount.group(1)))


def test_openmp_waits_passively_by_default_without_changing_the_environment():
    info, env_after, warned, spincount = _import_in_fresh_interpreter("", {})
    assert spincount == 0  # the runtime itself waits passively, not only the record
    assert info["omp_wait_policy"] == "PASSIVE"
    assert info["omp_wait_policy_origin"] == "set by vprfilter"
    assert env_after is None  # children see the user's environment
    assert warned == []
    assert info["version"] == vprfilter.__version__


def test_openmp_wait_policy_of_the_user_is_kept():
    info, env_after, warned, spincount = _import_in_fresh_interpreter(
        "", {"OMP_WAIT_POLICY": "ACTIVE"})
    assert spincount > 0
    assert (info["omp_wait_policy"], info["omp_wait_policy_origin"]) == ("ACTIVE", "environment")
    assert env_after == "ACTIVE"
    assert warned == []


def test_openmp_loaded_before_vprfilter_is_reported():
    # cv2 (Debian's OpenCV) loads libgomp, which then has read its policy already.
    info, env_after, warned, spincount = _import_in_fresh_interpreter("import cv2", {})
    assert spincount > 0  # cv2's libgomp spins: what the warning is about
    assert info["omp_wait_policy"] == "default"
    assert info["omp_wait_policy_origin"] == "OpenMP runtime loaded before vprfilter"
    assert env_after is None
    assert any("import vprfilter first" in w for w in warned)
