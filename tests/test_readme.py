"""The README's Python example runs as written."""

from __future__ import annotations

import re

from conftest import ROOT


def test_readme_python_example_runs(monkeypatch):
    text = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert blocks
    monkeypatch.chdir(ROOT)  # the example loads configs/imes_3rrr.toml relative to the project
    for block in blocks:
        exec(compile(block, "README.md", "exec"), {})


def test_readme_documents_the_dataset_schema():
    from prcontact.data.schema import schema_table

    assert schema_table() in (ROOT / "README.md").read_text()
