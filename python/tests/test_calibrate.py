"""calibrate: the same filter file as `vprfilter calibrate` for the same options."""

import json
import os
import signal
import threading

import pytest

import vprfilter
from conftest import cli_error, read_json, run_cli


def without_timings(doc):
    """Everything but the measured wall times."""
    doc = json.loads(json.dumps(doc))
    doc.pop("timings", None)
    for s in doc["sets"]:
        s.pop("seconds", None)
    return doc


def cli_args(data, out, *extra, hard_offset=3):
    return ["calibrate", "--model", data["prototxt"], "--weights", data["weights"],
            "--filter-layer", "relu1", "--extract-layer", "relu2", "--query", data["query"],
            "--reference", data["reference"], "--calib", "1:3:10", "--hard-offset", str(hard_offset),
            "--negatives", "2", "--batch-size", "2", "--quiet", "--out", out, *extra]


def py_calibrate(data, **kwargs):
    options = dict(weights=data["weights"], calib="1:3:10", hard_offset=3, negatives=2,
                   batch_size=2)
    options.update(kwargs)
    return vprfilter.calibrate(data["prototxt"], "relu1", "relu2", data["query"],
                               data["reference"], **options)


def test_file_equals_the_cli_file(cli, tiny_data, tmp_path):
    run_cli(cli, *cli_args(tiny_data, tmp_path / "cli.json"))
    record = py_calibrate(tiny_data, out=str(tmp_path / "py.json"))
    expected = read_json(tmp_path / "cli.json")
    written = read_json(tmp_path / "py.json")
    assert without_timings(written) == without_timings(expected)
    assert record == written
    assert set(written["timings"]) == set(expected["timings"])
    assert not (tmp_path / "py.json.checkpoint").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cli.json", "py.json"]
    # The filter reads back as a FeatureMapFilter.
    f = vprfilter.load_filter(str(tmp_path / "py.json"))
    assert f.filter_layer == "relu1" and f.removed_channels == written["removed_channels"]


def test_without_out_returns_the_same_record(cli, tiny_data, tmp_path):
    import glob
    import tempfile
    run_cli(cli, *cli_args(tiny_data, tmp_path / "cli.json"))
    before = set(glob.glob(tempfile.gettempdir() + "/vprfilter-calibrate.*"))
    record = py_calibrate(tiny_data)
    assert without_timings(record) == without_timings(read_json(tmp_path / "cli.json"))
    # The scratch folder the library wrote the file into is gone.
    assert set(glob.glob(tempfile.gettempdir() + "/vprfilter-calibrate.*")) == before


def test_other_options_equal_the_cli(cli, tiny_data, tmp_path):
    extra = ["--seed", "4", "--vote", "0.5", "--cap", "0.25", "--score", "reference",
             "--neg-range", "2:13", "--gt-tolerance", "1", "--size", "24x24", "--mean",
             "10,20,30", "--scale", "0.5", "--resize", "linear"]
    run_cli(cli, *cli_args(tiny_data, tmp_path / "cli.json", *extra))
    record = py_calibrate(tiny_data, seed=4, vote=0.5, cap=0.25, score="reference",
                          neg_range="2:13", gt_tolerance=1, size=(24, 24), mean=(10, 20, 30),
                          scale=0.5, resize="linear")
    assert without_timings(record) == without_timings(read_json(tmp_path / "cli.json"))
    assert record["options"]["seed"] == 4 and record["options"]["gt_tolerance"] == 1


@pytest.mark.parametrize("variant", [{"objective": "cosine"}, {"aggregate": "joint"},
                                     {"cut": "validated"}, {"search": "screened", "screen": 4},
                                     {"search": "screened", "screen": 4, "aggregate": "joint"}])
def test_variants_equal_the_cli(cli, tiny_data, tmp_path, variant):
    extra = [arg for key, value in variant.items() for arg in ("--" + key, str(value))]
    run_cli(cli, *cli_args(tiny_data, tmp_path / "cli.json", *extra))
    record = py_calibrate(tiny_data, **variant)
    expected = read_json(tmp_path / "cli.json")
    for doc in (record, expected):
        doc.get("joint", {}).pop("seconds", None)
        for s in doc["sets"]:
            s.pop("validation_seconds", None)
    assert without_timings(record) == without_timings(expected)
    for key, value in variant.items():
        assert record["options"][key] == value
    if "screen" in variant:  # every iteration says where the estimate ranked its maps
        searches = [record["joint"]] if "aggregate" in variant else record["sets"]
        for s in searches:
            for it in s["curve"]:
                assert len(it["screen_ranks"]) == record["options"]["batch_size"]
                assert all(0 <= r < variant["screen"] for r in it["screen_ranks"])


def soft_without_times(doc):
    doc = without_timings(doc)
    doc["soft"].pop("validation_seconds")
    doc["soft"].pop("training_seconds")
    return doc


def test_soft_method_equals_the_cli(cli, tiny_data, tmp_path):
    soft = dict(method="soft", step_sizes=[0.2, 0.5], penalties=[0.0, 0.1], max_steps=4,
                validation_interval=2, cap=0.25)
    flags = ["--method", "soft", "--step-sizes", "0.2", "0.5", "--penalties", "0", "0.1",
             "--max-steps", "4", "--validation-interval", "2", "--cap", "0.25", "--hard-out",
             str(tmp_path / "cli_hard.json")]
    run_cli(cli, *cli_args(tiny_data, tmp_path / "cli.json", *flags))
    events = []
    record = py_calibrate(tiny_data, out=str(tmp_path / "py.json"),
                          hard_out=str(tmp_path / "py_hard.json"), progress=events.append, **soft)
    expected = read_json(tmp_path / "cli.json")
    assert soft_without_times(read_json(tmp_path / "py.json")) == soft_without_times(expected)
    assert soft_without_times(record) == soft_without_times(expected)
    assert read_json(tmp_path / "py_hard.json")["removed_channels"] == \
        read_json(tmp_path / "cli_hard.json")["removed_channels"]
    f = vprfilter.load_filter(str(tmp_path / "py.json"))
    assert len(f.channel_weights) == 16 and f.removed_channels == []
    assert all(0 < w < 1 for w in f.channel_weights)
    assert events and all(e["event"] == "soft_step" and e["phase"] for e in events)
    assert events[-1]["iteration"] == events[-1]["iterations"]
    with pytest.raises(vprfilter.Error, match="method 'soft'"):
        py_calibrate(tiny_data, method="soft", aggregate="joint")
    with pytest.raises(vprfilter.Error, match="SoftFilterOptions::penalties"):
        py_calibrate(tiny_data, method="soft", penalties=[])


def test_variant_errors_name_the_fields(tiny_data):
    with pytest.raises(vprfilter.Error, match="FilterSearchOptions::objective 'cos'"):
        py_calibrate(tiny_data, objective="cos")
    with pytest.raises(vprfilter.Error, match="CalibrationRunOptions::aggregate 'sum'"):
        py_calibrate(tiny_data, aggregate="sum")
    with pytest.raises(vprfilter.Error, match="CalibrateOptions::cut 'validated' cuts"):
        py_calibrate(tiny_data, aggregate="joint", cut="validated")
    with pytest.raises(vprfilter.Error, match="FilterSearchOptions::search 'taylor'"):
        py_calibrate(tiny_data, search="taylor")
    with pytest.raises(vprfilter.Error, match="FilterSearchOptions::screen must be at least"):
        py_calibrate(tiny_data, search="screened", screen=1)


def test_sets_csv_and_plots(cli, tiny_data, tmp_path):
    (tmp_path / "sets.csv").write_text("2,2,9,12\n6,6,0,11\n")
    args = cli_args(tiny_data, tmp_path / "cli.json")
    i = args.index("--calib")
    del args[i:i + 2]
    run_cli(cli, *args, "--sets", tmp_path / "sets.csv")
    record = py_calibrate(tiny_data, calib=None, sets=str(tmp_path / "sets.csv"),
                          plots=str(tmp_path / "plots"))
    assert without_timings(record) == without_timings(read_json(tmp_path / "cli.json"))
    assert sorted(p.name for p in (tmp_path / "plots").iterdir()) == [
        "set_000.png", "set_001.png", "votes.png"]


def test_errors(cli, tiny_data, tmp_path):
    # Library messages come through unchanged (here: the hard negative past the folder's end):
    # they name the option field where the CLI, which maps fields to its flags, names the flag.
    with pytest.raises(vprfilter.Error) as caught:
        py_calibrate(tiny_data, calib="1:3:10", hard_offset=30)
    cli_message = cli_error(cli, *cli_args(tiny_data, tmp_path / "x.json", hard_offset=30))
    assert "CalibrationSetOptions::hard_offset" in str(caught.value)
    assert str(caught.value).replace("CalibrationSetOptions::hard_offset",
                                     "--hard-offset") == cli_message
    with pytest.raises(vprfilter.Error, match="calib"):
        py_calibrate(tiny_data, calib=None)
    with pytest.raises(vprfilter.Error, match="exclude each other"):
        py_calibrate(tiny_data, sets=str(tmp_path / "sets.csv"))
    with pytest.raises(vprfilter.Error, match="nolayer"):
        vprfilter.calibrate(tiny_data["prototxt"], "nolayer", "relu2", tiny_data["query"],
                            tiny_data["reference"], weights=tiny_data["weights"], calib="1",
                            hard_offset=3, negatives=2)
    with pytest.raises(vprfilter.Error, match="channel_order 'gbr': expected bgr or rgb"):
        py_calibrate(tiny_data, channel_order="gbr")
    with pytest.raises(vprfilter.Error, match='size "24by24": expected WxH'):
        py_calibrate(tiny_data, size="24by24")
    with pytest.raises(ValueError, match="mean: expected 3 numbers"):
        py_calibrate(tiny_data, mean=(1, 2))
    with pytest.raises(TypeError):
        vprfilter.calibrate(tiny_data["prototxt"], "relu1", "relu2", tiny_data["query"],
                            tiny_data["reference"], "1:3:10")  # options are keyword-only


def test_calibrate_releases_the_gil(tiny_data, assert_releases_the_gil):
    assert_releases_the_gil(lambda: py_calibrate(tiny_data, batch_size=1))


def test_progress_callback(tiny_data, tmp_path):
    events = []
    py_calibrate(tiny_data, calib="1:3:4", out=str(tmp_path / "f.json"), progress=events.append)
    kinds = [e["event"] for e in events]
    assert kinds.count("set_done") == 2
    assert "iteration" in kinds
    first = next(e for e in events if e["event"] == "iteration")
    assert first["set"] == 1 and first["sets"] == 2 and first["iteration"] == 1
    assert first["iterations"] >= 1 and first["seconds"] >= 0
    with pytest.raises(TypeError, match="progress"):
        py_calibrate(tiny_data, calib="1:3:4", progress=3)



def test_should_stop_keeps_a_checkpoint_and_resume_finishes(tiny_data, tmp_path):
    expected = py_calibrate(tiny_data, calib="1:3:4", out=str(tmp_path / "whole.json"))
    out = tmp_path / "f.json"
    sets_done = []
    with pytest.raises(vprfilter.Stopped, match="holds 1 of 2 sets") as caught:
        py_calibrate(tiny_data, calib="1:3:4", out=str(out),
                     progress=lambda e: e["event"] == "set_done" and sets_done.append(e["set"]),
                     should_stop=lambda: len(sets_done) >= 1)
    assert isinstance(caught.value, vprfilter.Error) and sets_done == [1]
    assert not out.exists() and (tmp_path / "f.json.checkpoint.json").exists()
    record = py_calibrate(tiny_data, calib="1:3:4", out=str(out), resume=True)
    assert without_timings(record) == without_timings(expected)
    with pytest.raises(TypeError, match="should_stop"):
        py_calibrate(tiny_data, calib="1:3:4", should_stop=True)


def test_should_stop_errors_propagate(tiny_data):
    def broken():
        raise ValueError("broken should_stop")
    with pytest.raises(ValueError, match="broken should_stop"):
        py_calibrate(tiny_data, calib="1:3:4", should_stop=broken)


def press_ctrl_c_after_set_one(event):
    if event["event"] == "set_done" and event["set"] == 1:
        signal.raise_signal(signal.SIGINT)  # Python's handler: KeyboardInterrupt in this callback


def test_ctrl_c_stops_after_a_checkpoint_with_keyboard_interrupt(tiny_data, tmp_path):
    expected = py_calibrate(tiny_data, calib="1:3:4", out=str(tmp_path / "whole.json"))
    out = tmp_path / "f.json"
    with pytest.raises(KeyboardInterrupt, match="holds 1 of 2 sets: the same call with "
                                                "resume=True continues"):
        py_calibrate(tiny_data, calib="1:3:4", out=str(out), progress=press_ctrl_c_after_set_one)
    assert not out.exists()
    record = py_calibrate(tiny_data, calib="1:3:4", out=str(out), resume=True)
    assert without_timings(record) == without_timings(expected)
    # Without out= nothing is kept, and the message says so.
    with pytest.raises(KeyboardInterrupt, match="nothing was kept"):
        py_calibrate(tiny_data, calib="1:3:4", progress=press_ctrl_c_after_set_one)


def test_ctrl_c_from_outside_stops_the_search(tiny_data, tmp_path):
    # SIGINT sent by another thread while the search runs (as the terminal sends it). The first
    # progress event waits until it was sent, so the run cannot finish first, however fast it is:
    # Python's handler runs in that callback, or when the binding next checks for signals (before
    # set 2 at the latest); either way the run stops after a checkpoint with KeyboardInterrupt.
    started, sent, cancelled = threading.Event(), threading.Event(), threading.Event()

    def send():
        started.wait()
        if not cancelled.is_set():
            os.kill(os.getpid(), signal.SIGINT)
        sent.set()

    def progress(event):
        if not started.is_set():
            started.set()
            sent.wait()

    sender = threading.Thread(target=send)
    sender.start()
    try:
        with pytest.raises(KeyboardInterrupt, match="calibration stopped on KeyboardInterrupt"):
            py_calibrate(tiny_data, calib="1:3:4", out=str(tmp_path / "f.json"), batch_size=1,
                         progress=progress)
    finally:
        cancelled.set()  # a run that failed before its first event: no signal
        started.set()
        sender.join()
    assert not (tmp_path / "f.json").exists()
