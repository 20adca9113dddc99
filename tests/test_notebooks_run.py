"""Every master runs top to bottom with its public checks passing; every released notebook fails only
with NotImplementedError."""
from __future__ import annotations

import os
import shutil

import nbformat
import pytest
from helpers import NOTEBOOKS
from nbclient import NotebookClient

pytestmark = pytest.mark.slow


def run(path, tmp_path, data):
    work = tmp_path / "work"
    work.mkdir()
    shutil.copytree(data, work / "data")
    nb = nbformat.read(path, 4)
    client = NotebookClient(nb, timeout=120, allow_errors=True, resources={"metadata": {"path": str(work)}})
    client.execute(env={**os.environ, "MPLBACKEND": "Agg"})  # no window, whatever the caller's backend
    return [(i, o) for i, c in enumerate(nb.cells) for o in c.get("outputs", []) if o.output_type == "error"]


@pytest.mark.parametrize("name", NOTEBOOKS)
def test_master_runs_clean(layout, name, tmp_path):
    errors = run(layout.solution(name), tmp_path, layout.data)
    assert errors == [], [(i, o.ename, o.evalue) for i, o in errors]


@pytest.mark.parametrize("name", NOTEBOOKS)
def test_released_notebook_fails_only_with_not_implemented(layout, name, tmp_path):
    errors = run(layout.assignment(name), tmp_path, layout.data)
    assert errors, "a skeleton should not pass its checks"
    assert {o.ename for _, o in errors} == {"NotImplementedError"}
