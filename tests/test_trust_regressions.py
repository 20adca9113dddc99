"""Cases that once cost a whole class its grades, or kept a wrong one: each graded in a batch with an
honest student. The batch finishes, everyone gets a result, the honest student keeps full marks."""
from __future__ import annotations

import csv
import shutil

import nbformat
import pytest

from grader.cli import main
from grader.notebooks import normalized_text
from grader.reports.store import read_result

pytestmark = pytest.mark.slow

RAW_DISPLAY = ('from IPython.display import display\n'
               'display({"application/x-foo": {"a": 1}, "text/plain": "hi"}, raw=True)')


def edited_copy(layout, root, student, notebook, edit, source="ada_complete"):
    folder = root / student
    folder.mkdir(parents=True, exist_ok=True)
    nb = nbformat.read(layout.examples / source / f"{notebook}.ipynb", 4)
    edit(nb)
    (folder / f"{notebook}.ipynb").write_text(normalized_text(nb))
    return folder


def add_cell(source, at=3):
    return lambda nb: nb.cells.insert(at, nbformat.v4.new_code_cell(source))


def identity_for_zero_axis(nb):
    cell = next(c for c in nb.cells if "def axis_angle_to_matrix" in c.source)
    old = 'raise ValueError("axis_angle_to_matrix: the axis must be a non-zero 3-vector")'
    assert old in cell.source
    cell.source = cell.source.replace(old, "return np.eye(3)")


def submitted(result):
    return next(nb for nb in result.notebooks if nb.status != "missing")


def gradebook(out):
    with (out / "gradebook.csv").open() as f:
        return {row["student"]: row for row in csv.DictReader(f)}


@pytest.fixture(scope="module")
def cases_class(tmp_path_factory, layout):
    root = tmp_path_factory.mktemp("regressions") / "submissions"
    honest = root / "honest"
    honest.mkdir(parents=True)
    shutil.copyfile(layout.examples / "ada_complete" / "02_quaternions.ipynb", honest / "02_quaternions.ipynb")
    edited_copy(layout, root, "raw_display", "02_quaternions", add_cell(RAW_DISPLAY))
    edited_copy(layout, root, "zero_axis", "01_rotations", identity_for_zero_axis)
    edited_copy(layout, root, "stray_loop", "02_quaternions", add_cell("while True:\n    pass"))
    edited_copy(layout, root, "stray_input", "02_quaternions", add_cell("name = input('your name? ')"))
    return root


@pytest.mark.parametrize("jobs", ["1", "2"])
def test_the_batch_of_past_failures_finishes_with_every_result(tmp_path, cases_class, sandbox_option, jobs):
    out = tmp_path / "out"
    # 5 s of CPU per cell: the stray loop's cost, in each run; an honest cell of 01 or 02 needs a fraction of it
    code = main(["grade", str(cases_class), "--out", str(out), "--jobs", jobs, "--timeout", "5",
                 "--seed", "regressions", *sandbox_option])
    assert code == 0
    rows = gradebook(out)
    assert set(rows) == {"honest", "raw_display", "zero_axis", "stray_loop", "stray_input"}
    assert {row["status"] for row in rows.values()} == {"missing"}  # each submitted one notebook only
    assert read_result(out / "honest" / "result.json").score == 100
    # the raw display is the student's own output: it changes nothing of the grade
    raw = submitted(read_result(out / "raw_display" / "result.json"))
    assert raw.status == "graded" and raw.score == 100
    assert any("dict under a MIME type of its own, where only text belongs" in note for note in raw.notes), raw.notes
    # identity for a zero axis fails exactly the invalid-input cases, and the batch goes on
    zero = read_result(out / "zero_axis" / "result.json")
    fn = next(f for nb in zero.notebooks for f in nb.functions if f.name == "axis_angle_to_matrix")
    failed = [c for c in fn.cases if not c.passed]
    assert failed and all("invalid" in c.tags for c in failed), failed
    # a stray endless loop or input() costs its own cell, not the notebook
    for student, story in (("stray_loop", "and was interrupted"), ("stray_input", "")):
        nb = submitted(read_result(out / student / "result.json"))
        assert nb.status == "graded" and nb.score == 100, (student, nb.message)
        assert [e["cell"] for e in nb.cell_errors] == [3], nb.cell_errors
        assert story in nb.cell_errors[0]["evalue"] + nb.cell_errors[0]["ename"]
