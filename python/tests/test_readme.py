"""The README's Python examples run as written."""

import os
import re

import pytest

import vprfilter

from conftest import ROOT


def readme_examples():
    text = (ROOT / "README.md").read_text()
    section = text[text.index("## Python"):]
    section = section[:section.index("\n## ", 1)] if "\n## " in section[1:] else section
    blocks = re.findall(r"```python\n(.*?)```", section, flags=re.S)
    assert len(blocks) == 2, "expected two python examples in README.md's Python section"
    return blocks


def run_in(tmp_path, monkeypatch, block):
    # Relative paths as from the repository root; the examples write into temporary folders of
    # their own, never into the working directory (the repository root, for a reader).
    (tmp_path / "models").symlink_to(ROOT / "models")
    monkeypatch.chdir(tmp_path)
    namespace = {"__name__": "readme"}
    exec(compile(block, "README.md", "exec"), namespace)
    assert sorted(os.listdir(tmp_path)) == ["models"]
    assert os.path.exists(os.path.join(namespace["work"], "f.json"))
    return namespace


def test_readme_first_example(tmp_path, monkeypatch):
    run_in(tmp_path, monkeypatch, readme_examples()[0])


def test_readme_facade_example(tmp_path, monkeypatch, capsys):
    shared = os.environ.get("VPRFILTER_SHARED", str(ROOT.parent / "shared"))
    needed = ["data/GardensPointWalking/day_left", "data/GardensPointWalking/night_right",
              "models/squeezenet_v1.0"]
    missing = [n for n in needed if not os.path.isdir(os.path.join(shared, n))]
    if missing:
        pytest.skip("shared data not found ({} under $VPRFILTER_SHARED or ../shared): README "
                    "facade example skipped".format(", ".join(missing)))
    monkeypatch.setenv("VPRFILTER_SHARED", shared)
    example = run_in(tmp_path, monkeypatch, readme_examples()[1])
    printed = capsys.readouterr().out.split()
    assert "30/30" in printed
    assert example["same"] == example["where"]  # the file alone localizes as the objects do
    assert example["summary"] == vprfilter.evaluate(
        example["D"], vprfilter.GroundTruth.from_frame_tolerance(30, 30, 3))


def readme_shell_blocks():
    text = (ROOT / "README.md").read_text()
    section = text[text.index("## Using it"):]
    section = section[:section.index("\n## ", 1)]
    return [b.replace("\\\n", " ") for b in re.findall(r"```sh\n(.*?)```", section, flags=re.S)]


def test_readme_commands_work_with_the_variable_unset(tmp_path):
    """The shell commands name the shared data with a default and write nothing into the tree."""
    import shlex
    import subprocess
    blocks = readme_shell_blocks()
    assert len(blocks) == 4
    words = [w for block in blocks for line in block.splitlines() for w in shlex.split(line)]
    assert not re.search(r"\$VPRFILTER_SHARED\b|\$\{VPRFILTER_SHARED\}", "\n".join(blocks)), \
        "a README command uses $VPRFILTER_SHARED without its default"
    outputs = [words[i + 1] for i, w in enumerate(words) if w in ("--out", "--plots")]
    assert outputs and all(o == "-" or o.startswith("/tmp/vprfilter-quickstart/")
                           for o in outputs), outputs
    env = {k: v for k, v in os.environ.items() if k != "VPRFILTER_SHARED"}
    shared_paths = [w for w in words if w.startswith("${VPRFILTER_SHARED:-../shared}/")]
    assert shared_paths
    # As the shell expands them from the repository root with the variable unset.
    expanded = subprocess.run(["bash", "-c", "printf '%s\\n' " + " ".join(shared_paths)],
                              cwd=ROOT, env=env, capture_output=True, text=True,
                              check=True).stdout.split()
    default = (ROOT.parent / "shared").resolve()
    for path in expanded:
        assert (ROOT / path).resolve().is_relative_to(default), path
    if not (default / "models" / "squeezenet_v1.0").is_dir():
        pytest.skip("shared data not found at ../shared: the commands' data paths not checked")
    for path in expanded:
        assert (ROOT / path).is_dir(), path
    # `info` as written, from the repository root, with the variable unset: the card resolves.
    cli = os.path.abspath(os.environ.get("VPRFILTER_CLI", ROOT / "build" / "tools" / "vprfilter"))
    first = blocks[0].splitlines()[1]
    assert first.startswith("build/tools/vprfilter info ")
    result = subprocess.run([cli] + shlex.split(first)[1:], cwd=ROOT, env=env,
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    # ... and with the documented relative value ../shared, against the working directory.
    env["VPRFILTER_SHARED"] = "../shared"
    result = subprocess.run([cli] + shlex.split(first)[1:], cwd=ROOT, env=env,
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
