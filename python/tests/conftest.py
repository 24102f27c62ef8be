"""Shared fixtures of the vprfilter pytest suite.

Run by ctest (`python_pytest`) as `/usr/bin/python3 -m pytest python/tests` with PYTHONPATH at the
build folder's python/ and VPRFILTER_CLI at the built CLI. Run by hand the same way, e.g.
  PYTHONPATH=build/python VPRFILTER_CLI=build/tools/vprfilter /usr/bin/python3 -m pytest python/tests
"""

import json
import os
import struct
import subprocess
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]

# Two convolutions on 32x32 input, as tests/calibration/calibrate_command_test.cc uses.
TINY_PROTOTXT = """name: "tiny"
input: "data"
input_dim: 1
input_dim: 3
input_dim: 32
input_dim: 32
layer { name: "conv1" type: "Convolution" bottom: "data" top: "conv1"
        convolution_param { num_output: 16 kernel_size: 3 } }
layer { name: "relu1" type: "ReLU" bottom: "conv1" top: "conv1" }
layer { name: "pool1" type: "Pooling" bottom: "conv1" top: "pool1"
        pooling_param { pool: MAX kernel_size: 3 stride: 2 } }
layer { name: "conv2" type: "Convolution" bottom: "pool1" top: "conv2"
        convolution_param { num_output: 12 kernel_size: 3 pad: 1 } }
layer { name: "relu2" type: "ReLU" bottom: "conv2" top: "conv2" }
"""


@pytest.fixture(scope="session")
def cli():
    """Path of the built `vprfilter` CLI (VPRFILTER_CLI, else build/tools/vprfilter)."""
    path = Path(os.environ.get("VPRFILTER_CLI", ROOT / "build" / "tools" / "vprfilter"))
    if not path.exists():
        pytest.fail("the vprfilter CLI was not found at {} (set VPRFILTER_CLI)".format(path))
    return path


def run_cli(cli, *args, check=True):
    """Runs the CLI; returns the CompletedProcess (text)."""
    result = subprocess.run([str(cli)] + [str(a) for a in args], capture_output=True, text=True)
    if check and result.returncode != 0:
        raise AssertionError("vprfilter {} failed:\n{}{}".format(" ".join(map(str, args)),
                                                                 result.stdout, result.stderr))
    return result


def cli_error(cli, *args):
    """The message of a failing CLI run: its last stderr line starting with 'error: ', without
    the prefix (a malformed command line is followed by a "run 'vprfilter CMD --help'" line)."""
    result = run_cli(cli, *args, check=False)
    assert result.returncode != 0, result.stdout
    errors = [line for line in result.stderr.splitlines() if line.startswith("error: ")]
    assert errors, result.stderr
    return errors[-1][len("error: "):]


@pytest.fixture(scope="session")
def tiny_data(tmp_path_factory):
    """A tiny random-weight Caffe model and query/reference folders of 14 random 40x30 images."""
    import cv2
    import vprfilter

    root = tmp_path_factory.mktemp("tiny")
    prototxt = root / "tiny.prototxt"
    prototxt.write_text(TINY_PROTOTXT)
    weights = root / "tiny.caffemodel"
    vprfilter.write_random_caffe_model(str(prototxt), str(weights), seed=5)
    rng = np.random.default_rng(7)
    for folder in ("query", "reference"):
        (root / folder).mkdir()
        for i in range(14):
            image = rng.integers(0, 256, size=(30, 40, 3), dtype=np.uint8)
            assert cv2.imwrite(str(root / folder / "img{}.png".format(i)), image)
    return {"root": root, "prototxt": str(prototxt), "weights": str(weights),
            "query": str(root / "query"), "reference": str(root / "reference")}


def write_mat_v5(path, name, matrix):
    """A MATLAB v5 .mat file holding one dense double matrix (no scipy needed)."""
    matrix = np.asarray(matrix, dtype=np.float64)
    rows, cols = matrix.shape

    def element(data_type, payload):
        padding = (-len(payload)) % 8
        return struct.pack("<II", data_type, len(payload)) + payload + b"\0" * padding

    mx_double_class = 6
    body = element(6, struct.pack("<II", mx_double_class, 0))  # miUINT32 array flags
    body += element(5, struct.pack("<ii", rows, cols))  # miINT32 dimensions
    body += element(1, name.encode())  # miINT8 name
    body += element(9, matrix.tobytes(order="F"))  # miDOUBLE real part, column major
    header = b"MATLAB 5.0 MAT-file, written by the vprfilter tests".ljust(116, b" ")
    header += b"\0" * 8 + struct.pack("<H", 0x0100) + b"IM"
    Path(path).write_bytes(header + element(14, body))  # miMATRIX


def read_json(path):
    return json.loads(Path(path).read_text())


@pytest.fixture
def assert_releases_the_gil(capsys):
    """gil_check.assert_releases_the_gil with pytest's capture lifted, so that a failure (the
    watchdog ending the process) shows the threads' stacks instead of ending silently."""
    import gil_check

    def check(call, **kwargs):
        with capsys.disabled():
            gil_check.assert_releases_the_gil(call, **kwargs)

    return check

