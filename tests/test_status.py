"""The status model: one enum, written as plain text in every file, listed in the grading guide."""
from __future__ import annotations

import csv
import io
import json
import re
from pathlib import Path

from grader import errors
from grader.model.results import NotebookResult, StudentResult
from grader.model.status import Status
from grader.reports.gradebook import gradebook_csv
from grader.reports.gradescope import gradescope_json

GUIDE = Path(__file__).resolve().parent.parent / "docs" / "grading.md"


def test_the_grading_guide_lists_exactly_the_statuses():
    text = GUIDE.read_text(encoding="utf-8")
    block = re.search(r"<!-- statuses: generated from grader.model.status.Status -->\n(.*?)\n<!-- end of statuses -->",
                      text, flags=re.S)
    assert block is not None
    assert block.group(1) == Status.markdown_list()
    assert re.findall(r"^- `(\w+)`", block.group(1), flags=re.M) == [
        "graded", "blank", "missing", "invalid", "forbidden", "timeout", "crashed", "error"]


def _student(*statuses: Status) -> StudentResult:
    notebooks = tuple(NotebookResult(f"0{i}_nb", s, 0.0, 10.0, "why") for i, s in enumerate(statuses, 1))
    return StudentResult("s1", notebooks, "seed", "none", "hash", "v")


def test_files_hold_the_plain_value_and_read_back_as_status():
    result = _student(Status.GRADED, Status.TIMEOUT)
    text = json.dumps(gradescope_json(result), sort_keys=True)
    data = json.loads(text)
    assert data["extra_data"]["notebooks"]["02_nb"]["status"] == "timeout"
    assert "02_nb: 0.00 / 10.00 (timeout): why" in data["output"]  # points as shown everywhere
    again = StudentResult.from_json(data["extra_data"]["kinegrade"])
    assert [nb.status for nb in again.notebooks] == [Status.GRADED, Status.TIMEOUT]
    assert all(type(nb.status) is Status for nb in again.notebooks)
    assert again == result


def test_a_student_is_graded_only_when_every_notebook_is():
    assert _student(Status.GRADED, Status.GRADED).status is Status.GRADED
    assert _student(Status.GRADED, Status.MISSING, Status.CRASHED).status is Status.MISSING
    row = next(csv.DictReader(io.StringIO(gradebook_csv([_student(Status.ERROR)]))))
    assert row["status"] == "error"


def test_each_submission_error_carries_its_status():
    assert errors.NotebookMissingError.status is Status.MISSING
    assert errors.NotebookInvalidError.status is Status.INVALID
