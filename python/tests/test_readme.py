"""The README's Python examples run as written."""

import os
import re

import pytest

from conftest import ROOT


def readme_examples():
    text = (ROOT / "README.md").read_text()
    section = text[text.index("## Python"):]
    section = section[:section.index("\n## ", 1)] if "\n## " in section[1:] else section
    blocks = re.findall(r"```python\n(.*?)```", section, flags=re.S)
    assert len(blocks) == 2, "expected two python examples in README.md's Python section"
    return blocks


def run_in(tmp_path, monkeypatch, block):
    # Relative paths as from the repository root, without writing into it.
    (tmp_path / "models").symlink_to(ROOT / "models")
    monkeypatch.chdir(tmp_path)
    exec(compile(block, "README.md", "exec"), {"__name__": "readme"})
    assert os.path.exists("f.json")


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
    run_in(tmp_path, monkeypatch, readme_examples()[1])
    printed = capsys.readouterr().out.split()
    assert "30/30" in printed
