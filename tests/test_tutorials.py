"""The documentation's tutorials run as written, and its Python examples too."""

from __future__ import annotations

import re
import runpy

import matplotlib
import pytest

from conftest import ROOT

matplotlib.use("Agg")
import matplotlib.pyplot as plt

TUTORIALS = sorted((ROOT / "docs" / "tutorials").glob("tutorial_*.py"))
PAGES = sorted((ROOT / "docs").glob("*.md"))


def test_the_tutorials_are_found():
    assert len(TUTORIALS) >= 3


@pytest.mark.parametrize("path", TUTORIALS, ids=lambda p: p.stem)
def test_a_tutorial_runs_and_draws(path, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)  # the tutorials need no file of the repository
    plt.close("all")
    runpy.run_path(str(path), run_name="__main__")
    assert plt.get_fignums(), "a tutorial ends with a figure"
    assert capsys.readouterr().out.strip(), "and prints what it found"
    plt.close("all")


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.stem)
def test_a_pages_python_examples_run(page, monkeypatch):
    blocks = re.findall(r"```python\n(.*?)```", page.read_text(), flags=re.S)
    monkeypatch.chdir(ROOT)  # the examples load configs/ relative to the project
    for block in blocks:
        exec(compile(block, str(page), "exec"), {})


def test_the_dataset_page_documents_the_schema():
    from prcontact.data.schema import schema_table

    assert schema_table() in (ROOT / "docs" / "campaigns.md").read_text()
