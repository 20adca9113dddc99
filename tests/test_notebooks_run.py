"""Every master runs top to bottom with its public checks passing; every released notebook fails only
with NotImplementedError."""
from __future__ import annotations

import os
import shutil
from pathlib import Path

import nbformat
import pytest
from helpers import NOTEBOOKS
from nbclient import NotebookClient

from grader.course.release import release_notebook
from grader.engine.notebook import normalized_text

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


#: Masters that no rubric grades yet (notebook 04: the judge cannot yet take its comparisons from a
#: course module), so `release` does not write them; they are checked here the same way.
UNGRADED = sorted({p.stem for p in (Path(__file__).resolve().parent.parent / "solutions").glob("*.ipynb")}
                  - set(NOTEBOOKS))


@pytest.mark.parametrize("name", UNGRADED)
def test_ungraded_master_runs_clean_and_its_release_fails_only_with_not_implemented(layout, name, tmp_path):
    (tmp_path / "master").mkdir()
    errors = run(layout.solution(name), tmp_path / "master", layout.data)
    assert errors == [], [(i, o.ename, o.evalue) for i, o in errors]
    released = tmp_path / f"{name}.ipynb"
    released.write_text(normalized_text(release_notebook(nbformat.read(layout.solution(name), 4))))
    (tmp_path / "released").mkdir()
    errors = run(released, tmp_path / "released", layout.data)
    assert errors and {o.ename for _, o in errors} == {"NotImplementedError"}
