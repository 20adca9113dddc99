"""Student ids that a spreadsheet would read as a formula (``+1``, ``-x``, ``=y``, ``@z``) survive every CSV
the kit writes and reads: the roster of ``collect``, the gradebook (of ``grade`` and ``merge``), and the LMS
exports, whose id column an LMS import matches character for character."""
from __future__ import annotations

import csv
import io
import zipfile

import pytest
from helpers import scaled
from hypothesis import example, given
from hypothesis import strategies as st

from grader.integrations.lms import Matching, canvas_csv, collect, match_roster, moodle_csv
from grader.model.results import NotebookResult, StudentResult
from grader.model.status import Status
from grader.reports.document import FORMULA_START, Exact, csv_records, csv_rows, csv_text
from grader.reports.gradebook import gradebook_csv
from grader.reports.roster import read_roster

#: Ids a spreadsheet would evaluate, or whose leading quote it would hide, that ``collect`` can place.
IDS = ["+4915", "-dash", "=1234", "@home", "jane+cs1@uni.example", "plain"]


def _result(student: str) -> StudentResult:
    notebook = NotebookResult("01_rotations", Status.GRADED, 12.5, 100.0)
    return StudentResult(student, (notebook,), "seed", "none", "hash", "kit")


@scaled(100)
@given(st.lists(st.lists(st.text(max_size=12), min_size=1, max_size=4), min_size=1, max_size=5))
@example([["+"], ["-1", "=x", "@y"], ["'", "'=", "\r"]])
def test_every_cell_reads_back_as_written(rows):
    assert csv_rows(csv_text(rows)) == rows


@pytest.mark.parametrize("student", [*IDS, "=SUM(A1)", "\tx", "'quoted", "''+two"])
def test_a_formula_never_reaches_a_spreadsheet(student):
    cell = next(csv.reader(io.StringIO(csv_text([[student]]))))[0]
    assert cell[:1] not in FORMULA_START
    assert next(csv.reader(io.StringIO(csv_text([[Exact(student)]]))))[0] == student


def test_ids_round_trip_from_collect_to_the_lms_exports(tmp_path, layout):
    notebook = (layout.examples / "ada_complete" / "01_rotations.ipynb").read_bytes()
    archive = tmp_path / "bulk.zip"
    with zipfile.ZipFile(archive, "w") as zf:
        for student in IDS:
            zf.writestr(f"{student}/01_rotations.ipynb", notebook)
    out = tmp_path / "submissions"
    placed, _ = collect(archive, out, ("01_rotations",))
    students = sorted(p.student for p in placed)
    assert students == sorted(IDS)
    roster = read_roster(out / "roster.csv")
    assert sorted(roster.students) == students  # the roster guards its cells and reads them back exactly
    results = [_result(s) for s in students]
    assert [r["student"] for r in csv_records(gradebook_csv(results))] == students
    matching, columns = match_roster(results, roster), {"01_rotations": "A"}
    canvas = list(csv.reader(io.StringIO(canvas_csv(results, columns, matching, roster.names()))))
    assert [row[1] for row in canvas[2:]] == students  # the LMS's ids, exactly: its import matches them
    moodle = list(csv.reader(io.StringIO(moodle_csv(results, columns, matching, roster.names()))))
    assert [row[0] for row in moodle[1:]] == students
    # without a roster the id is a folder name, no LMS id: guarded like any other cell
    unknown = [_result("=evil")]
    assert list(csv.reader(io.StringIO(canvas_csv(unknown, columns, match_roster(unknown, read_roster(None)), {}))))[
        2][1] == "'=evil"
    # with one, a student it does not know is left out (an import would match nobody, or the wrong one)
    assert match_roster(unknown, roster) == Matching({}, ("=evil",), tuple(students))
