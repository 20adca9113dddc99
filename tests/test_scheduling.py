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
from helpers import EXAMPLES_SEED, EXAMPLES_TIMEOUT, without_timing

from grader.batch import discover, grade_batch
from grader.cli import main
from grader.course.registry import load_course
from grader.grade import GradingContext, GradingOptions

# the tests reading `graded_examples` run in one process: the other, instead of waiting while it is made, runs the rest
pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("examples")]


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


#: What each student submits: ada every notebook but 05 (four, more than two workers take at once, so that which
#: go out first shows; 05's IK solvers took 26 s of her 59 s in kernels, in each of the two runs, and its run is
#: no other's); eve the notebook with her stray loop and the smallest, which is all her case needs (two notebooks
#: for two workers to grade at once, one of them stopped at its CPU limit); her other notebooks are plain answers,
#: graded as ada's are.
SUBMITS = {"ada_complete": ("01_rotations", "02_quaternions", "03_forward_kinematics", "04_character_animation"),
           "eve_loops": ("01_rotations", "03_forward_kinematics")}


@pytest.mark.parametrize("student", list(SUBMITS))
def test_one_students_notebooks_are_graded_side_by_side_with_the_results_of_one_at_a_time(
        student, tmp_path, layout, sandbox, sandbox_option, graded_examples):
    """A complete student and one whose stray loop is interrupted at its CPU limit (``SUBMITS``): graded alone
    with two workers, two processes grade the notebooks at once; the result is the one of grading them one
    after the other in this process, and each notebook's the one of the whole class (``graded_examples``). All
    three runs stop cells at ``EXAMPLES_TIMEOUT``: the loop runs to the limit in each, whichever it is."""
    submissions = tmp_path / "submissions"
    (submissions / student).mkdir(parents=True)
    course = load_course(layout)
    submitted = SUBMITS[student]
    for notebook in submitted:
        shutil.copyfile(layout.examples / student / f"{notebook}.ipynb", submissions / student / f"{notebook}.ipynb")
    log = tmp_path / "notebooks.jsonl"
    ctx = GradingContext(course, GradingOptions(layout, sandbox, seed=EXAMPLES_SEED, cell_timeout=EXAMPLES_TIMEOUT))
    outcome = grade_batch(ctx, discover(submissions, course.names), tmp_path / "parallel", jobs=2,
                          worker_setup=functools.partial(record_notebooks, str(log)))
    assert outcome.graded == [student]
    runs = [json.loads(line) for line in log.read_text().splitlines() if json.loads(line)[2] in submitted]
    assert sorted(notebook for _, _, notebook, _, _ in runs) == sorted(submitted)
    workers = {pid for pid, *_ in runs}
    assert len(workers) == 2
    first = [min((r for r in runs if r[0] == pid), key=lambda r: r[3]) for pid in workers]
    assert max(r[3] for r in first) < min(r[4] for r in first), "the workers' first notebooks did not overlap"
    # the largest notebooks go out first, so that the last to finish are short
    sizes = sorted(submitted, key=lambda n: (submissions / student / f"{n}.ipynb").stat().st_size, reverse=True)
    assert {r[2] for r in first} == set(sizes[:2])

    assert main(["grade", str(submissions / student), "--out", str(tmp_path / "serial"), "--jobs", "1",
                 "--seed", EXAMPLES_SEED, "--timeout", f"{EXAMPLES_TIMEOUT:g}", *sandbox_option]) == 0
    parallel, serial = (without_timing(tmp_path / out / student / "result.json") for out in ("parallel", "serial"))
    assert parallel == serial
    whole_class = without_timing(graded_examples / student / "result.json")
    for notebook in submitted:
        assert notebook_of(parallel, notebook) == notebook_of(whole_class, notebook)
    for page in ("feedback.md", "feedback.html"):
        serial_page = tmp_path / "serial" / student / page
        assert (tmp_path / "parallel" / student / page).read_bytes() == serial_page.read_bytes()


def notebook_of(result: dict, name: str) -> dict:
    """The record of notebook ``name`` in ``result`` (a result.json without its timing)."""
    return next(nb for nb in result["extra_data"]["kinegrade"]["notebooks"] if nb["name"] == name)
