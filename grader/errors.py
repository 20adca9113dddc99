"""The grader's exceptions: one tree, each leaf with a message that says what to do.

    KinegradeError
    ├── UsageError              the command line or a path given to it is wrong (exit status 2)
    ├── RubricError             an instructor's rubric file is malformed
    ├── SolutionError           a master notebook in solutions/ cannot serve as the reference
    ├── RobotModelError         a robot cannot be loaded or converted (wraps Pinocchio)
    ├── SandboxUnavailableError bubblewrap was asked for (or is needed) and cannot be used here
    ├── SubmissionError         one student's notebook cannot be graded as submitted
    │   ├── NotebookMissingError
    │   ├── NotebookInvalidError    not a readable nbformat-4 notebook
    │   └── ForbiddenImportError    the notebook imports a module the rubric forbids
    └── ExecutionError          running a notebook failed (never the student's exceptions)
        ├── KernelStartError
        ├── NotebookTimeoutError
        └── KernelDiedError

Lower-level errors (nbformat, jupyter_client, Pinocchio) are translated at the boundary with
``raise X(...) from exc``; callers see only these.
"""
from __future__ import annotations

from .status import Status

__all__ = [
    "KinegradeError", "UsageError", "RubricError", "SolutionError", "RobotModelError", "SandboxUnavailableError",
    "SubmissionError", "NotebookMissingError", "NotebookInvalidError", "ForbiddenImportError",
    "ExecutionError", "KernelStartError", "NotebookTimeoutError", "KernelDiedError",
]


class KinegradeError(Exception):
    """Base of every error the grader raises on purpose."""


class UsageError(KinegradeError):
    """The command line, or a path named on it, is wrong."""


class RubricError(KinegradeError):
    """A rubric file is malformed; the message names the file and the key."""


class SolutionError(KinegradeError):
    """A master notebook is missing a function or does not run."""


class RobotModelError(KinegradeError):
    """A robot model cannot be loaded or converted to the kit's tree format."""


class SandboxUnavailableError(KinegradeError):
    """Bubblewrap cannot be used here; the message says why (not installed, user namespaces blocked)
    and how to fix it."""


class SubmissionError(KinegradeError):
    """A submitted notebook cannot be graded as it is; its status says why."""

    status = Status.INVALID


class NotebookMissingError(SubmissionError):
    status = Status.MISSING


class NotebookInvalidError(SubmissionError):
    status = Status.INVALID


class ForbiddenImportError(SubmissionError):
    status = Status.FORBIDDEN


class ExecutionError(KinegradeError):
    """Running a notebook failed for a reason other than the student's own exceptions."""

    status = Status.CRASHED


class KernelStartError(ExecutionError):
    status = Status.CRASHED


class NotebookTimeoutError(ExecutionError):
    status = Status.TIMEOUT


class KernelDiedError(ExecutionError):
    status = Status.CRASHED
