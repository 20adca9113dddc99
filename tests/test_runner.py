"""The runner seam: the grader runs each notebook in a kernel; the tests' in-process runner, which stands in
for it where the kernel is not the subject, gives the examples the kernels' grades."""
from __future__ import annotations

import pytest

from grader.engine.runner import run_in_kernel
from grader.engine.sandbox import Sandbox
from grader.grade import GradingOptions
from grader.reports.store import read_result


def verdicts(out, student: str) -> list:
    """Every notebook's status and score, and every case's verdict and diagnosis, of one student."""
    result = read_result(out / student / "result.json")
    return [(nb.name, nb.status, nb.score, [(f.name, f.score, [(c.label, c.passed, c.diagnosis) for c in f.cases])
                                            for f in nb.functions]) for nb in result.notebooks]


def test_the_grader_runs_notebooks_in_kernels(layout):
    assert GradingOptions(layout, Sandbox("none")).runner is run_in_kernel


@pytest.mark.slow
@pytest.mark.xdist_group("examples")  # beside the other readers of graded_examples (test_grade_examples)
def test_the_in_process_runner_gives_the_examples_the_kernels_grades(graded_examples, graded_examples_in_process, layout):
    students = sorted(p.name for p in layout.examples.iterdir() if p.is_dir())
    assert students == sorted(p.name for p in graded_examples_in_process.iterdir() if p.is_dir())
    for student in students:
        assert verdicts(graded_examples_in_process, student) == verdicts(graded_examples, student), student
    # the same cell errors, where the kernel reported one (the in-process runner's tracebacks are Python's)
    for student in students:
        kernel, local = (read_result(out / student / "result.json") for out in (graded_examples, graded_examples_in_process))
        for a, b in zip(kernel.notebooks, local.notebooks):
            assert [(e["cell"], e["ename"]) for e in a.cell_errors] == [(e["cell"], e["ename"]) for e in b.cell_errors]
