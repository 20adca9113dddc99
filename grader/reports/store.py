"""The result store: every file of an output folder written atomically, and result files read back.

Every file is written atomically: its text goes to a staging folder beside the output folder
(never inside it), then is renamed into place, so the output folder never holds a partly written file.
A student's ``result.json`` (Gradescope's schema, the kit's own record under ``extra_data``) is written
last: its presence marks the student's files as complete.
"""
from __future__ import annotations

import contextlib
import json
import os
import tempfile
from collections.abc import Set as AbstractSet
from pathlib import Path

from ..errors import UsageError
from ..model.results import StudentResult
from .feedback import feedback_html, feedback_markdown
from .gradescope import gradescope_json

__all__ = ["Writer", "grader_error_text", "read_result", "read_results"]


class Writer:
    """Atomic writes below one output folder."""

    def __init__(self, out: Path) -> None:
        self.out = out
        out.mkdir(parents=True, exist_ok=True)
        self.staging = out.parent / f".{out.name}.staging"
        try:
            self.staging.mkdir(exist_ok=True)
        except OSError:  # parent not writable: fall back to a hidden folder inside
            self.staging = out / ".staging"
            self.staging.mkdir(exist_ok=True)
        for leftover in self.staging.glob("*.tmp"):  # from a run that was killed mid-write
            leftover.unlink(missing_ok=True)

    def close(self) -> None:
        """Remove the staging folder if nothing is left in it (a killed run may leave files; they are
        cleared the next time)."""
        with contextlib.suppress(OSError):
            self.staging.rmdir()

    def write(self, relative: str, text: str) -> Path:
        target = self.out / relative
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=self.staging, suffix=".tmp")
        try:
            os.fchmod(fd, 0o644)
            # a lone surrogate that slipped through must not lose the file: it is written escaped
            with os.fdopen(fd, "w", encoding="utf-8", errors="backslashreplace", newline="") as f:
                f.write(text)
                f.flush()
                os.fsync(f.fileno())
            Path(tmp).replace(target)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        return target

    def write_student(self, result: StudentResult, *, feedback: bool = True) -> None:
        """result.json last: its presence marks the student's files as complete. grader-error.txt holds
        the grader's tracebacks when it failed on the student, and is removed when it no longer did.
        Without ``feedback`` (the feedback pages themselves failed) older pages are removed, not kept."""
        errors = grader_error_text(result)
        if errors:
            self.write(f"{result.student}/grader-error.txt", errors)
        else:
            (self.out / result.student / "grader-error.txt").unlink(missing_ok=True)
        if feedback:
            self.write(f"{result.student}/feedback.md", feedback_markdown(result))
            self.write(f"{result.student}/feedback.html", feedback_html(result))
        else:
            for name in ("feedback.md", "feedback.html"):
                (self.out / result.student / name).unlink(missing_ok=True)
        self.write(f"{result.student}/result.json", json.dumps(gradescope_json(result), indent=1, sort_keys=True) + "\n")


def grader_error_text(result: StudentResult) -> str:
    """The grader's tracebacks for the notebooks it failed on (empty when it failed on none)."""
    parts = [f"== {nb.name}: the grader failed ==\n{nb.grader_error}" for nb in result.notebooks if nb.grader_error]
    return "\n".join(parts)


def read_result(path: Path) -> StudentResult:
    """A StudentResult back from a result.json written by :func:`gradescope_json`."""
    data = json.loads(path.read_text(encoding="utf-8"))
    return StudentResult.from_json(data["extra_data"]["kinegrade"])


def read_results(out: Path, *, skip: AbstractSet[str] = frozenset(), strict: bool = True) -> list[StudentResult]:
    """Every student's result in an output folder but those in ``skip``. Strict: an unreadable file or
    an empty folder is an error; otherwise such files are passed over (not part of this gradebook)."""
    if not out.is_dir():
        raise UsageError(f"{out} is not a folder of grading results")
    results = []
    for path in sorted(out.glob("*/result.json")):
        if path.parent.name in skip:
            continue
        try:
            results.append(read_result(path))
        except (OSError, ValueError, KeyError, TypeError) as exc:
            if strict:
                raise UsageError(f"{path} is not a kinegrade result file: {exc}") from exc
    if strict and not results:
        raise UsageError(f"no results in {out}: expected {out}/<student>/result.json (run `kinegrade grade` first)")
    return results
