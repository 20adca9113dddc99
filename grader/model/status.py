"""The status of a graded notebook: one closed set, written as its plain value in every file.

``Status`` is a ``str`` enum, so ``result.json``, the gradebook and the reports hold the same text
as before (``"graded"``, ``"timeout"``, ...) and a status read back from a file is a ``Status`` again.
"""
from __future__ import annotations

from enum import Enum

__all__ = ["Status"]


class Status(str, Enum):
    """What happened to one notebook of one student. Only ``graded`` notebooks were scored (``blank`` ones
    were too, and scored 0); in every other case the functions not tested score 0 and the message says why."""

    GRADED = "graded"
    BLANK = "blank"
    MISSING = "missing"
    INVALID = "invalid"
    FORBIDDEN = "forbidden"
    TIMEOUT = "timeout"
    CRASHED = "crashed"
    ERROR = "error"

    # Written as the plain value wherever a status is formatted (f-strings, csv, str()).
    def __str__(self) -> str:
        return str(self.value)

    def __format__(self, spec: str) -> str:
        return format(str(self.value), spec)

    @property
    def meaning(self) -> str:
        """One line for people (the list of statuses in docs/grading.md is made from these)."""
        return _MEANINGS[self]

    @classmethod
    def markdown_list(cls) -> str:
        """The statuses as a Markdown list, as docs/grading.md shows them."""
        return "\n".join(f"- `{s.value}`: {s.meaning}" for s in cls)


_MEANINGS = {
    Status.GRADED: "the notebook ran and its functions were scored",
    Status.BLANK: "the notebook ran, but every graded function still raises NotImplementedError as released (0 "
                  "points; a function deleted or one answered makes it graded)",
    Status.MISSING: "the notebook was not submitted",
    Status.INVALID: "the file is not a readable notebook (not JSON, not nbformat 4, too large, a link)",
    Status.FORBIDDEN: "the notebook uses a module the rubric forbids; it was not run",
    Status.TIMEOUT: "the whole notebook ran past its deadline, or a cell past its time limit did not answer the "
                    "interrupt",
    Status.CRASHED: "the kernel died or stopped responding (over the memory limit, os._exit, a crash)",
    Status.ERROR: "the grader itself failed on this notebook (not the student's doing); its traceback is in "
                  "grader-error.txt",
}
