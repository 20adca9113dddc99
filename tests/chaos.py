"""Fault injection for the chaos tests: break one stage of the pipeline for one notebook of one student.

``install(stage, student)`` replaces the stage's function by one that raises an exception of the
stage's (arbitrary) type while that student's notebook ``NOTEBOOK`` is graded, and behaves normally
otherwise. It runs in the test process (through ``monkeypatch``) and, for ``--jobs N``, in every worker
process through ``grade_batch(worker_setup=...)``, the batch's documented test seam.
"""
from __future__ import annotations

import functools
import importlib
from collections.abc import Callable
from typing import Any

#: The notebook of the student whose stage breaks; the student's other notebooks must not notice.
NOTEBOOK = "01_rotations"


class ChaosError(Exception):
    """An exception type the grader has never heard of."""


def _unicode_error(*_: Any) -> Exception:
    return UnicodeEncodeError("utf-8", "\ud800", 0, 1, "chaos")


def _on_students_value(args: tuple) -> bool:
    """For ``compare._compared(comparator, case, expected, received, rubric)``: the value judged is the student's,
    not the expected one judged against itself (the check that tells a broken comparator)."""
    return args[3] is not args[2]


#: stage -> (module, attribute path, exception factory[, which calls raise]). Types differ on purpose: nothing
#: may rely on one.
STAGES: dict[str, tuple] = {
    "loader": ("grader.grade", "read_notebook", KeyError),
    "policy": ("grader.grade", "check_imports", AttributeError),
    "kernel start": ("grader.engine.client", "SandboxedKernelManager.format_kernel_cmd", ZeroDivisionError),
    "reference": ("grader.judge.references", "References.__getitem__", TypeError),
    "broken comparator": ("grader.judge.compare", "_compared", LookupError),
    "harness decode": ("grader.engine.harness", "_decode_result", IndexError),
    "compare": ("grader.judge.compare", "_compared", RecursionError, _on_students_value),
    "format": ("grader.judge.score", "_answer", OverflowError),
    "diagnose": ("grader.grade", "diagnose", ChaosError),
    "pictures": ("grader.figures", "frames_png", MemoryError),
    "feedback writer": ("grader.reports.store", "feedback_markdown", _unicode_error),
}
#: Stages that work on a student's value, inside the judging boundary: their failure costs the case (its
#: answer could not be read, compared or shown) and never the notebook.
CASES = ("harness decode", "compare", "format")
#: Stages whose failure costs only an aid (a hint, a picture): the score stays, a note says so.
AIDS = ("diagnose", "pictures")

_current: dict[str, tuple[str, str] | None] = {"grading": None}


def _target(module: str, path: str) -> tuple[Any, str]:
    owner: Any = importlib.import_module(module)
    *parents, name = path.split(".")
    for parent in parents:
        owner = getattr(owner, parent)
    return owner, name


def install(stage: str, student: str, setattr: Callable[[Any, str, Any], None] = setattr) -> None:
    """Break ``stage`` for ``student``'s notebook ``NOTEBOOK``; ``setattr`` may be monkeypatch's."""
    import grader.grade

    real_grade_notebook = grader.grade.grade_notebook

    @functools.wraps(real_grade_notebook)
    def tracked(ctx, who, folder, notebook):
        _current["grading"] = (who, notebook)
        try:
            return real_grade_notebook(ctx, who, folder, notebook)
        finally:
            _current["grading"] = None

    module, path, error, *which = STAGES[stage]
    owner, name = _target(module, path)
    real = getattr(owner, name)

    @functools.wraps(real)
    def broken(*args, **kwargs):
        victim = (_current["grading"] == (student, NOTEBOOK)
                  or any(getattr(a, "student", None) == student for a in args))  # the writer gets the result
        if victim and all(applies(args) for applies in which):
            raise error("chaos")
        return real(*args, **kwargs)

    setattr(grader.grade, "grade_notebook", tracked)
    setattr(owner, name, broken)


def kill_worker(student: str) -> None:
    """In a worker process: die (as a segfault in a C extension would) whenever ``student``'s notebook
    ``NOTEBOOK`` is graded."""
    import os

    import grader.grade

    real = grader.grade.grade_notebook

    @functools.wraps(real)
    def deadly(ctx, who, folder, notebook):
        if (who, notebook) == (student, NOTEBOOK):
            os._exit(70)
        return real(ctx, who, folder, notebook)

    grader.grade.grade_notebook = deadly


def die_at_start() -> None:
    """In a worker process: die before grading anything (as a broken installation would)."""
    import os

    os._exit(71)
