"""The grader's exceptions: one tree, each leaf with a message that says what to do.

    KinegradeError                  every error the grader raises on purpose
    ├── UsageError                  the command line or a path on it is wrong (exit 2): fix the command
    ├── RubricError                 a rubric or course module is malformed: fix the file, table and key named
    ├── SolutionError               a master in solutions/ cannot be the reference: fix or release the master
    ├── RobotModelError             a robot cannot be loaded or is not a valid tree: fix the robot or its name
    ├── SandboxUnavailableError     bubblewrap was asked for (or is needed) and cannot be used: the message says how
    ├── KernelEnvError              the students' kernel environment is missing or stale: the message says how to make it
    ├── ReleaseError                the students' wheel could not be built, or holds what students must not get
    ├── SubmissionError             a student's notebook cannot be graded as submitted (it scores 0, with why)
    │   ├── NotebookMissingError        not submitted: submit it            (status ``missing``)
    │   ├── NotebookInvalidError        not a readable notebook: re-save it (status ``invalid``)
    │   └── ForbiddenImportError        uses a forbidden module: remove it  (status ``forbidden``)
    └── ExecutionError              the grader could not run a notebook
        └── KernelStartError            the kernel did not start: the message has its last output

Outside the tree, :class:`Terminated` (a ``KeyboardInterrupt``) is how SIGTERM stops a grading process
as Ctrl-C does: no boundary of the grader catches it, so the notebook being graded gets no result.

A notebook that runs past its time limit or whose kernel dies is not an error of the grader: the
run ends with an :class:`~grader.engine.execute.Outcome` and the notebook gets status ``timeout``
or ``crashed``. Lower-level errors (nbformat, jupyter_client, Pinocchio) are translated at the
boundary with ``raise X(...) from exc``; callers see only these.
"""
from __future__ import annotations

from .model.status import Status

__all__ = [
    "KinegradeError", "UsageError", "RubricError", "SolutionError", "RobotModelError", "SandboxUnavailableError",
    "KernelEnvError", "ReleaseError", "SubmissionError", "NotebookMissingError", "NotebookInvalidError", "ForbiddenImportError",
    "ExecutionError", "KernelStartError", "Terminated",
]


class KinegradeError(Exception):
    """Base of every error the grader raises on purpose."""


class UsageError(KinegradeError):
    """The command line, or a path named on it, is wrong; the message says what was expected."""


class RubricError(KinegradeError):
    """A rubric file or the course module it names is malformed; the message names the file, table and key."""


class SolutionError(KinegradeError):
    """A master notebook is missing a function or does not run; the message names the notebook and cell."""


class RobotModelError(KinegradeError):
    """A robot model cannot be loaded, or a tree is not in the course's format; the message names the joint."""


class SandboxUnavailableError(KinegradeError):
    """Bubblewrap cannot be used here; the message says why (not installed, user namespaces blocked)
    and how to fix it."""


class KernelEnvError(KinegradeError):
    """The environment students' kernels run from is missing, stale or cannot be made; the message says
    exactly how to make it."""


class ReleaseError(KinegradeError):
    """``kinegrade release`` could not build the students' wheel, or the wheel holds more than the package
    (a notebook, a folder of the checkout); the message has pip's words or the files."""


class SubmissionError(KinegradeError):
    """A submitted notebook cannot be graded as it is; ``status`` is the notebook's status, the message
    tells the student what to do."""

    status = Status.INVALID


class NotebookMissingError(SubmissionError):
    """The notebook was not submitted."""

    status = Status.MISSING


class NotebookInvalidError(SubmissionError):
    """The file is not a readable nbformat-4 notebook (or is too large, or a link out of the submission)."""

    status = Status.INVALID


class ForbiddenImportError(SubmissionError):
    """The notebook uses a module the rubric forbids (found by the static scan; it is not run)."""

    status = Status.FORBIDDEN


class ExecutionError(KinegradeError):
    """The grader could not run a notebook (never the student's own exceptions, time limits or crashes)."""

    status = Status.ERROR


class KernelStartError(ExecutionError):
    """The kernel did not start; the message carries the kernel's last output."""


class Terminated(KeyboardInterrupt):
    """The process was sent SIGTERM (a cluster cancelling the job, a container stopping): it stops as
    on Ctrl-C, kernels shut down on the way out, and what was being graded is not recorded."""
