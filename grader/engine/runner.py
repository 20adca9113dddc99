"""The runner seam: what runs one notebook and its harness, and hands back what came out.

``grade_notebook`` calls ``GradingOptions.runner`` and nothing of the kernel itself. The grader's one
runner is :func:`run_in_kernel`: a fresh kernel in the sandbox, in a scratch folder and a kernel cgroup
of its own, both removed however the run ends. The command line never grades with another; the kit's
tests hand an in-process fake (``tests/helpers.py``) to the tests whose subject is not the kernel
(reports, result keys, shards, the command line, workflows), so that those start none.
"""
from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Protocol

import nbformat

from ..boundary import Boundary
from ..model.cases import Case
from ..rubric import NotebookRubric
from ..scratch import scratch_folder
from .cgroup import SANDBOX_TASKS, kernel_cgroup
from .execute import Execution, run_notebook
from .kernel import prepare_kernel
from .sandbox import Sandbox

__all__ = ["NotebookRunner", "run_in_kernel"]


class NotebookRunner(Protocol):
    """Runs ``nb`` (read from ``folder``, with the course's ``data`` beside it) and then the harness for
    ``cases`` (by function; each function's outputs brought back with its codec in ``codecs``, default
    ``"numbers"``; what fails to decode is noted in ``boundary``); returns the execution and notes on
    what the run left out. A runner pickles: it travels to a batch's worker processes inside the grading
    options."""

    def __call__(self, nb: nbformat.NotebookNode, rubric: NotebookRubric, cases: dict[str, list[Case]],
                 sandbox: Sandbox, folder: Path, data: Path, codecs: Mapping[str, str],
                 boundary: Boundary) -> tuple[Execution, list[str]]:
        ...


def run_in_kernel(nb: nbformat.NotebookNode, rubric: NotebookRubric, cases: dict[str, list[Case]],
                  sandbox: Sandbox, folder: Path, data: Path, codecs: Mapping[str, str],
                  boundary: Boundary) -> tuple[Execution, list[str]]:
    """The grader's runner (:class:`NotebookRunner`): a fresh kernel in ``sandbox``, its processes bounded
    together by a kernel cgroup where the sandbox has them. A notebook in a nested folder runs in that
    folder, as it would on the student's machine."""
    # both removed however the run ends; a dead worker's are swept by the next batch
    with scratch_folder() as tmp, kernel_cgroup(sandbox.cgroups, rubric.limits.memory_mb * 2**20,
                                                rubric.limits.processes + SANDBOX_TASKS, rubric.limits.cpus) as cgroup:
        launch, notes = prepare_kernel(sandbox, rubric, folder, data, tmp, cgroup)
        execution = run_notebook(nb, rubric, cases, sandbox, launch, codecs, boundary)
        killed = cgroup.oom_kills() if cgroup else 0
    if killed:
        notes.append(f"the kernel's processes together went over the memory limit of {rubric.limits.memory_mb} MB: "
                     f"{killed} of them {'was' if killed == 1 else 'were'} killed")
    return execution, notes
