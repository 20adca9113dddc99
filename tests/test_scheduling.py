"""How a batch shares out its work: workers take a notebook at a time, so one student's notebooks are
graded side by side, and where a notebook is graded never changes its result (the time limits count
the kernel's CPU time)."""
from __future__ import annotations

import functools
import json
import os
import shutil
import time
from pathlib import Path

import pytest
from helpers import EXAMPLES_SEED, without_timing

from grader.batch import discover, grade_batch
from grader.cli import main
from grader.course.registry import load_course
from grader.grade import GradingContext, GradingOptions

pytestmark = pytest.mark.slow


def record_notebooks(log: str) -> None:
    """In a worker process: append ``[pid, student, notebook, start, end]`` (monotonic clock, which is
    the machine's) of every notebook it grades to the file ``log``."""
    import grader.grade

    real = grader.grade.grade_notebook

    @functools.wraps(real)
    def recorded(ctx, who, folder, notebook):
        start = time.monotonic()
        try:
            return real(ctx, who, folder, notebook)
        finally:
            with Path(log).open("a") as f:
                f.write(json.dumps([os.getpid(), who, notebook, start, time.monotonic()]) + "\n")

    grader.grade.grade_notebook = recorded


@pytest.mark.parametrize("student", ["ada_complete", "eve_loops"])
def test_one_students_notebooks_are_graded_side_by_side_with_the_results_of_one_at_a_time(
        student, tmp_path, layout, sandbox, sandbox_option, graded_examples):
    """A complete student and one whose stray loop is interrupted at its CPU limit: graded alone with two
    workers, two processes grade the notebooks at once; the result is the one of grading them one after
    the other in this process, and the one of the whole class."""
    submissions = tmp_path / "submissions"
    shutil.copytree(layout.examples / student, submissions / student)
    log = tmp_path / "notebooks.jsonl"
    course = load_course(layout)
    ctx = GradingContext(course, GradingOptions(layout, sandbox, seed=EXAMPLES_SEED))
    outcome = grade_batch(ctx, discover(submissions, course.names), tmp_path / "parallel", jobs=2,
                          worker_setup=functools.partial(record_notebooks, str(log)))
    assert outcome.graded == [student]
    runs = [json.loads(line) for line in log.read_text().splitlines()]
    assert sorted(notebook for _, _, notebook, _, _ in runs) == sorted(course.names)
    workers = {pid for pid, *_ in runs}
    assert len(workers) == 2
    first = [min((r for r in runs if r[0] == pid), key=lambda r: r[3]) for pid in workers]
    assert max(r[3] for r in first) < min(r[4] for r in first), "the workers' first notebooks did not overlap"
    # the largest notebooks go out first, so that the last to finish are short
    sizes = sorted(course.names, key=lambda n: (submissions / student / f"{n}.ipynb").stat().st_size, reverse=True)
    assert {r[2] for r in first} == set(sizes[:2])

    assert main(["grade", str(submissions / student), "--out", str(tmp_path / "serial"), "--jobs", "1",
                 "--seed", EXAMPLES_SEED, *sandbox_option]) == 0
    parallel, serial = (without_timing(tmp_path / out / student / "result.json") for out in ("parallel", "serial"))
    assert parallel == serial == without_timing(graded_examples / student / "result.json")
    for page in ("feedback.md", "feedback.html"):
        assert (tmp_path / "parallel" / student / page).read_bytes() == (graded_examples / student / page).read_bytes()
