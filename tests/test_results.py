"""Results survive their file: a StudentResult written as result.json (Writer.write_student) reads back
equal, every field of every level, except the pictures that result.json leaves out by design."""
from __future__ import annotations

import dataclasses
import json

from grader.model.results import CaseResult, FunctionResult, NotebookResult, StudentResult
from grader.model.status import Status
from grader.reports.store import Writer, read_result

FAILED = CaseResult(label="gimbal lock ZYX", public=False, passed=False, message="the rotation is off by 90°",
                    tags=("gimbal", "hidden"), inputs="R = [[0, 0, 1], ...]", expected="[0.3, 1.5708, 0.5]",
                    received="[nan, 1.5708, nan]", error=1.5707963267948966, unit="rad", diagnosis="gimbal_lock",
                    hint="Gimbal lock is not handled", traceback="ZeroDivisionError: float division by zero",
                    joints=(("shoulder", 0.0, 0.0), ("elbow", 0.25, 90.0)))
PASSED = CaseResult(label="angle 0.3000", public=True, passed=True)
RESULT = StudentResult(
    student="ada", seed_fingerprint="sha256:0123456789ab", sandbox="bubblewrap", submission_hash="f" * 64,
    grader_version="0.1.0+abcdef012345", execution_time=12.5, extra_notes=("notes.txt is not part of the course",),
    notebooks=(
        NotebookResult(name="01_rotations", status="graded", score=7.5, max_score=10.0, seconds=3.25,
                       functions=(FunctionResult("matrix_to_euler", 7.5, 10.0, (PASSED, FAILED),
                                                 "matrix_to_euler(R, order)"),),
                       cell_errors=({"cell": 4, "ename": "AssertionError", "evalue": "", "traceback": "tb"},),
                       notes=("output truncated",), pictures=(("matrix_to_euler", "gimbal lock ZYX", "iVBORw0KGgo="),),
                       stages={"read and scan": 0.02, "run": 3.1}),
        NotebookResult(name="02_quaternions", status="timeout", score=0.0, max_score=100.0,
                       message="cell 3 ran past the time limit of 5 s"),
    ))


def test_result_json_reads_back_equal(tmp_path):
    Writer(tmp_path).write_student(RESULT)
    back = read_result(tmp_path / "ada" / "result.json")
    without_pictures = dataclasses.replace(RESULT, notebooks=tuple(
        dataclasses.replace(nb, pictures=()) for nb in RESULT.notebooks))
    assert back == without_pictures
    assert back.score == 7.5 and back.max_score == 110.0 and back.status == "timeout"


def test_passed_cases_keep_only_label_and_verdict():
    """Most cases pass: their record must not repeat every default (result files stay small)."""
    data = RESULT.to_json()
    cases = data["notebooks"][0]["functions"][0]["cases"]
    assert cases[0] == {"label": "angle 0.3000", "passed": True, "public": True}
    assert cases[1]["diagnosis"] == "gimbal_lock" and cases[1]["tags"] == ("gimbal", "hidden")
    assert "pictures" not in data["notebooks"][0]


def test_pictures_and_grader_errors_travel_between_processes():
    failed = dataclasses.replace(RESULT, notebooks=(*RESULT.notebooks, NotebookResult(
        "02_quaternions", Status.ERROR, 0.0, 100.0, "the grader failed", grader_error="Traceback ...")))
    data = json.loads(json.dumps(failed.to_json(transport=True)))  # as a worker process hands it over
    assert StudentResult.from_json(data) == failed
    assert "grader_error" not in failed.to_json()["notebooks"][-1]  # result.json never holds the traceback
