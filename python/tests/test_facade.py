"""Describer, PlaceDatabase, Localizer (include/vprfilter/facade/)."""

import os
import threading
import warnings
from pathlib import Path

import numpy as np
import pytest

import vprfilter
from conftest import run_cli


def image_paths(data, folder="reference"):
    return [str(Path(data[folder]) / "img{}.png".format(i)) for i in range(14)]


@pytest.fixture(scope="module")
def describer(tiny_data):
    return vprfilter.Describer(tiny_data["prototxt"], layer="relu2", weights=tiny_data["weights"],
                               cache=False)


def test_describe_paths_equals_the_cli(cli, tiny_data, describer, tmp_path):
    paths = image_paths(tiny_data)
    X = describer.describe(paths)
    assert X.dtype == np.float32 and X.shape == (14, describer.dim)
    # The array is the C++ buffer itself, kept alive by a capsule (no copy).
    assert X.flags.c_contiguous and not X.flags.owndata
    assert type(X.base).__name__ == "PyCapsule"
    run_cli(cli, "describe", "--model", tiny_data["prototxt"], "--weights", tiny_data["weights"],
            "--layer", "relu2", "--images", tiny_data["reference"], "--out", tmp_path / "d.npy",
            "--no-cache", "--quiet")
    np.testing.assert_array_equal(X, np.load(tmp_path / "d.npy"))


def test_describer_properties(tiny_data, describer):
    assert describer.layer == "relu2" and describer.model_name == "tiny"
    assert describer.filter is None
    assert describer.dim == describer.identity["dim"] > 0
    assert describer.identity["layer"] == "relu2"
    assert "32" in describer.preprocessing  # the prototxt's 32x32 input
    assert describer.to_dict()["layer"] == "relu2"
    assert repr(describer) == "Describer(model='tiny', layer='relu2', dim={})".format(describer.dim)


def test_describe_arrays_bgr_and_rgb(tiny_data, describer):
    import cv2
    paths = image_paths(tiny_data)[:5]
    images = np.stack([cv2.imread(p) for p in paths])  # BGR, as cv2.imread decodes
    from_files = describer.describe(paths)
    np.testing.assert_array_equal(describer.describe(images), from_files)
    rgb = np.ascontiguousarray(images[..., ::-1])
    np.testing.assert_array_equal(describer.describe(rgb, rgb=True), from_files)
    np.testing.assert_array_equal(describer.describe(rgb, format="rgb"), from_files)


def test_describe_argument_errors(describer):
    images = np.zeros((2, 30, 40, 3), dtype=np.uint8)
    with pytest.raises(TypeError, match="images: expected dtype uint8"):
        describer.describe(images.astype(np.float32))
    with pytest.raises(ValueError, match=r"images: expected shape N x H x W x 3.*images\[None\]"):
        describer.describe(images[0])
    with pytest.raises(ValueError, match="images: expected shape N x H x W x 3"):
        describer.describe(np.zeros((2, 30, 40, 4), dtype=np.uint8))
    with pytest.raises(ValueError, match="C-contiguous"):
        describer.describe(images[:, :, ::2])
    with pytest.raises(TypeError, match="one str"):
        describer.describe("img0.png")
    with pytest.raises(ValueError, match="contradict"):
        describer.describe(images, rgb=True, format="bgr")
    with pytest.raises(vprfilter.Error):
        describer.describe(images, format="gbr")
    with pytest.raises(vprfilter.Error, match="missing.png"):
        describer.describe(["missing.png"])


def test_describer_errors_name_the_layer_and_filter(tiny_data, tmp_path):
    with pytest.raises(vprfilter.Error, match="nolayer"):
        vprfilter.Describer(tiny_data["prototxt"], layer="nolayer", weights=tiny_data["weights"])
    vprfilter.FeatureMapFilter("relu2", [999]).save(str(tmp_path / "f.json"))
    with pytest.raises(vprfilter.Error, match="999"):
        vprfilter.Describer(tiny_data["prototxt"], layer="relu2", weights=tiny_data["weights"],
                            filter=str(tmp_path / "f.json"))


def test_filter_from_file_or_object_matches_the_cli(cli, tiny_data, tmp_path):
    f = vprfilter.FeatureMapFilter("relu1", [0, 3, 5])
    f.save(str(tmp_path / "f.json"))
    by_path = vprfilter.Describer(tiny_data["prototxt"], layer="relu2",
                                  weights=tiny_data["weights"], filter=str(tmp_path / "f.json"),
                                  cache=False)
    by_object = vprfilter.Describer(tiny_data["prototxt"], layer="relu2",
                                    weights=tiny_data["weights"], filter=f, cache=False)
    paths = image_paths(tiny_data)
    X = by_path.describe(paths)
    np.testing.assert_array_equal(X, by_object.describe(paths))
    assert by_path.filter.removed_channels == [0, 3, 5]
    run_cli(cli, "describe", "--model", tiny_data["prototxt"], "--weights", tiny_data["weights"],
            "--layer", "relu2", "--images", tiny_data["reference"], "--filter",
            tmp_path / "f.json", "--out", tmp_path / "d.npy", "--no-cache", "--quiet")
    np.testing.assert_array_equal(X, np.load(tmp_path / "d.npy"))


def test_progress_callback_runs_in_python(tiny_data):
    d = vprfilter.Describer(tiny_data["prototxt"], layer="relu2", weights=tiny_data["weights"],
                            batch_size=4, cache=False)
    calls = []
    d.describe(image_paths(tiny_data), progress=lambda done, total: calls.append((done, total)))
    assert calls and calls[-1] == (14, 14)
    assert all(total == 14 for _, total in calls)
    assert [done for done, _ in calls] == sorted(done for done, _ in calls)

    def fail(done, total):
        raise KeyError("stop here")
    with pytest.raises(KeyError, match="stop here"):
        d.describe(image_paths(tiny_data), progress=fail)
    with pytest.raises(TypeError, match="progress"):
        d.describe(image_paths(tiny_data), progress=3)


def test_describe_from_threads(tiny_data, describer):
    paths = image_paths(tiny_data)
    expected = describer.describe(paths)
    results = [None] * 3

    def work(i):
        results[i] = describer.describe(paths)
    threads = [threading.Thread(target=work, args=(i,)) for i in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for r in results:
        np.testing.assert_array_equal(r, expected)


def test_place_database_search_equals_the_distance_matrix(tiny_data, describer, tmp_path):
    R = describer.describe(image_paths(tiny_data))
    Q = describer.describe(image_paths(tiny_data, "query"))
    db = vprfilter.PlaceDatabase(R, names=image_paths(tiny_data), describer=describer)
    assert len(db) == 14 and db.dim == describer.dim
    dist, idx = db.search(Q, k=5)
    assert dist.dtype == np.float32 and idx.dtype == np.int64
    assert dist.shape == idx.shape == (14, 5)
    full = db.distances(Q)  # the exact queries x references cosine distance matrix
    assert full.shape == (14, 14) and full.dtype == np.float32
    Rn = R / np.linalg.norm(R, axis=1, keepdims=True)
    Qn = Q / np.linalg.norm(Q, axis=1, keepdims=True)
    np.testing.assert_allclose(full, 1 - Qn @ Rn.T, atol=1e-5)
    # Rows of another kind (a bare database of seqslam-pixels rows) say which distance they need.
    sad = db.distances(Q, distance="sad")
    np.testing.assert_allclose(sad, np.abs(Q[:, None, :] - R[None, :, :]).mean(axis=2),
                               rtol=1e-5, atol=1e-6)
    with pytest.raises(vprfilter.Error, match="distance 'l2': expected cosine or sad"):
        db.distances(Q, distance="l2")
    np.testing.assert_array_equal(idx[:, 0], np.argmin(full, axis=1))
    np.testing.assert_allclose(dist, np.take_along_axis(full, idx, axis=1), atol=1e-5)
    assert np.all(np.diff(dist, axis=1) >= 0)
    dist3, idx3, quality = db.search(Q, k=3, return_quality=True)
    np.testing.assert_array_equal(idx3, idx[:, :3])
    assert quality.shape == (14,)
    # Save / load keeps everything.
    db.metadata = {"images": "reference"}
    db.save(str(tmp_path / "db.vprdb"))
    loaded = vprfilter.PlaceDatabase.load(str(tmp_path / "db.vprdb"))
    assert loaded.names == db.names and loaded.metadata == {"images": "reference"}
    np.testing.assert_array_equal(loaded.descriptors, R)
    assert not loaded.descriptors.flags.writeable
    assert loaded.identity == db.identity
    # The describer is recorded and saved with it.
    assert db.describer == describer.to_dict() and loaded.describer == db.describer
    assert vprfilter.PlaceDatabase(R).describer is None
    # Evaluation straight from the database: the same as evaluate on its distance matrix.
    gt = vprfilter.GroundTruth.from_frame_tolerance(14, 14, 1)
    assert db.evaluate(Q, gt) == vprfilter.evaluate(full, gt)
    options = vprfilter.PlaceSearchOptions(k=3)
    np.testing.assert_array_equal(db.search(Q, options)[1], idx3)
    np.testing.assert_array_equal(db.search(Q, options, k=2)[1], idx[:, :2])


def test_place_database_argument_errors(describer):
    db = vprfilter.PlaceDatabase(dim=describer.dim)
    with pytest.raises(TypeError, match="descriptors: expected dtype float32"):
        db.add(np.zeros((2, describer.dim)))
    with pytest.raises(ValueError, match="descriptors: expected {} columns".format(describer.dim)):
        db.add(np.zeros((2, describer.dim + 1), dtype=np.float32))
    with pytest.raises(ValueError, match="names: expected 2 names"):
        db.add(np.zeros((2, describer.dim), dtype=np.float32), names=["a"])
    with pytest.raises(vprfilter.Error):
        db.search(np.ones((1, describer.dim), dtype=np.float32))  # empty database
    db.add(np.ones((2, describer.dim), dtype=np.float32))
    with pytest.raises(ValueError, match="C-contiguous"):
        db.search(np.ones((describer.dim, 2), dtype=np.float32).T)
    with pytest.raises(vprfilter.Error, match="k"):
        db.search(np.ones((1, describer.dim), dtype=np.float32), k=0)


def test_place_database_index(tmp_path):
    rng = np.random.default_rng(3)
    centres = rng.normal(size=(20, 16)).astype(np.float32)
    R = (centres[rng.integers(0, 20, 2000)] + 0.3 * rng.normal(size=(2000, 16))).astype(np.float32)
    db = vprfilter.PlaceDatabase(R)
    exact_d, exact_i, exact_q = db.search(R[:50].copy(), k=3, return_quality=True)
    assert db.index is None
    db.build_index("IVF8,Flat", train_size=1000)
    assert db.index["factory"] == "IVF8,Flat" and db.index["train_size"] == 1000
    # Every list probed: the exact answer.
    d, i = db.search(R[:50].copy(), k=3, nprobe=8)
    assert (i == exact_i).all()
    # ... and every list searched for the farthest reference: the exact quality too.
    _, _, q = db.search(R[:50].copy(), k=3, nprobe=8, far_lists=8, return_quality=True)
    np.testing.assert_allclose(q, exact_q, rtol=1e-3)
    db.save(str(tmp_path / "db.vprdb"))
    loaded = vprfilter.PlaceDatabase.load(str(tmp_path / "db.vprdb"))
    assert loaded.index["factory"] == "IVF8,Flat"
    assert (loaded.search(R[:50].copy(), k=3, nprobe=8)[1] == exact_i).all()
    with pytest.raises(vprfilter.Error, match='PlaceIndexOptions::factory "Bogus9"'):
        db.build_index("Bogus9")
    with pytest.raises(vprfilter.Error, match="IndexSearchOptions::nprobe"):
        db.search(R[:1].copy(), nprobe=0)
    with pytest.raises(vprfilter.Error, match="IndexSearchOptions::far_lists"):
        db.search(R[:1].copy(), far_lists=0)


def test_localizer(tiny_data, describer):
    import cv2
    R = describer.describe(image_paths(tiny_data))
    names = ["ref{}".format(i) for i in range(14)]
    db = vprfilter.PlaceDatabase(R, names=names, describer=describer)
    loc = vprfilter.Localizer(describer, db, k=3)
    assert loc.options.k == 3 and loc.options.window == vprfilter.LocalizerOptions().window
    loc.options.k = 9  # a copy: the localizer keeps its options
    assert loc.options.k == 3
    path = image_paths(tiny_data)[4]
    result = loc.localize(path)
    assert result["best"] == 4 and result["best_name"] == "ref4"
    assert result["distance"] == pytest.approx(0, abs=1e-5)
    # One shape with the CLI's JSON lines: top is a list of {index, name, distance}.
    assert [t["index"] for t in result["top"]][0] == 4 and len(result["top"]) == 3
    assert result["top"][0] == {"index": 4, "name": "ref4", "distance": result["distance"]}
    frame = cv2.imread(path)
    assert loc.localize(frame)["best"] == 4
    assert loc.localize(np.ascontiguousarray(frame[..., ::-1]), rgb=True)["best"] == 4
    batch = loc.localize_batch(np.stack([cv2.imread(p) for p in image_paths(tiny_data)[:3]]))
    assert [r["best"] for r in batch] == [0, 1, 2]
    # Paths, as localize and describe take them.
    assert loc.localize_batch(image_paths(tiny_data)[:3]) == batch
    assert [r["best"] for r in loc.localize_descriptors(R[5:7].copy())] == [5, 6]
    # Options as objects, their fields as keywords; the old keyword still works, with a warning.
    options = vprfilter.LocalizerOptions(k=2, min_quality=0.5)
    assert len(vprfilter.Localizer(describer, db, options).localize(path)["top"]) == 2
    assert len(vprfilter.Localizer(describer, db, options, k=4).localize(path)["top"]) == 4
    with pytest.warns(DeprecationWarning, match="'top_k' is deprecated, use 'k'"):
        old = vprfilter.Localizer(describer, db, top_k=2)
    assert old.options.k == 2
    with warnings.catch_warnings():  # warnings as errors (-W error): raised, not a SystemError
        warnings.simplefilter("error", DeprecationWarning)
        with pytest.raises(DeprecationWarning, match="'top_k' is deprecated"):
            vprfilter.Localizer(describer, db, top_k=2)
    with pytest.raises(TypeError, match=r"keyword 'block_size' cannot be None \(a value like its "
                                        r"default, 4096, expected\)"):
        vprfilter.Localizer(describer, db, block_size=None)
    with pytest.raises(TypeError, match="unexpected keyword 'kk'"):
        vprfilter.Localizer(describer, db, kk=2)
    with pytest.raises(ValueError, match="frame: expected shape H x W x 3"):
        loc.localize(np.zeros((1, 30, 40, 3), dtype=np.uint8))
    other = vprfilter.Describer(tiny_data["prototxt"], layer="relu1",
                                weights=tiny_data["weights"], cache=False)
    with pytest.raises(vprfilter.Error, match="built with another describer.*layer"):
        vprfilter.Localizer(other, db)


def test_database_built_in_python_opens_alone_in_python_and_in_the_cli(tiny_data, describer,
                                                                       tmp_path, cli):
    import json
    import subprocess
    paths = image_paths(tiny_data)
    db = vprfilter.PlaceDatabase(describer.describe(paths), names=[os.path.basename(p) for p in paths],
                                 describer=describer)
    db.save(str(tmp_path / "db.vpr"))
    opened = vprfilter.Localizer.open(str(tmp_path / "db.vpr"), k=3)
    direct = vprfilter.Localizer(describer, db, k=3)
    queries = image_paths(tiny_data, "query")
    assert opened.localize_batch(queries) == direct.localize_batch(queries)
    lines = subprocess.run([str(cli), "localize", "--database", str(tmp_path / "db.vpr"),
                            "--images", tiny_data["query"], "--top", "3", "--out", "-", "--quiet"],
                           capture_output=True, text=True, check=True).stdout.splitlines()
    from_cli = [json.loads(line) for line in lines]
    assert len(from_cli) == len(queries)
    # The CLI localizes frame by frame (one image per forward pass), as localize does.
    for line, query in zip(from_cli, queries):
        assert {k: v for k, v in line.items() if k not in ("frame", "file")} == \
            direct.localize(query)
    # Without a describer the file cannot open alone.
    vprfilter.PlaceDatabase(describer.describe(paths)).save(str(tmp_path / "bare.vpr"))
    with pytest.raises(vprfilter.Error, match="records no describer"):
        vprfilter.Localizer.open(str(tmp_path / "bare.vpr"))


def test_fast_decode_equals_the_cli(cli, tiny_data, tmp_path):
    import cv2
    folder = tmp_path / "jpeg"
    folder.mkdir()
    rng = np.random.default_rng(3)
    for i in range(3):  # smooth pictures 4x the network input: decoded at 1/4 with fast_decode
        small = rng.integers(0, 256, size=(6, 8, 3), dtype=np.uint8)
        picture = cv2.resize(small, (96, 96), interpolation=cv2.INTER_CUBIC)
        assert cv2.imwrite(str(folder / "img{}.jpg".format(i)), picture)
    paths = [str(folder / "img{}.jpg".format(i)) for i in range(3)]
    common = dict(layer="relu2", weights=tiny_data["weights"], cache=False, size="24x24")
    full = vprfilter.Describer(tiny_data["prototxt"], **common).describe(paths)
    fast = vprfilter.Describer(tiny_data["prototxt"], fast_decode=True, **common).describe(paths)
    assert not np.array_equal(full, fast)
    run_cli(cli, "describe", "--model", tiny_data["prototxt"], "--weights", tiny_data["weights"],
            "--layer", "relu2", "--size", "24x24", "--fast-decode", "--images", folder,
            "--out", tmp_path / "d.npy", "--no-cache", "--quiet")
    np.testing.assert_array_equal(fast, np.load(tmp_path / "d.npy"))
