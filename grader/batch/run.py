"""A class of submissions graded: kept results reused when current, the others graded (in parallel), every
file written.

Every notebook is graded behind a boundary of its own (``notebook_outcome``) and every student behind
one more (``_grade_one``, or the assembling of its notebooks' results, and the writer): any exception
becomes that notebook's, or that student's, status ``error`` with the grader's traceback in
``<student>/grader-error.txt``; the batch always finishes and writes everything else. With ``jobs`` > 1
worker processes take a notebook at a time.
A kept result is reused unless ``force`` only when its result key (submission hash, seed, kit, and
grading options: ``model/key.py``) is the one this run makes; otherwise it is regraded and the reason counted.
The gradebook is rebuilt from the result files at the end, so a batch that was killed and rerun
ends with the same files as one that never stopped.
"""
from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import os
import threading
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

from .. import figures
from ..cache import submission_hash
from ..engine.cgroup import sweep as sweep_cgroups
from ..errors import UsageError
from ..grade import GradingContext, error_notebook, grade_student, student_result
from ..layout import find_notebook
from ..model.late import LateInputs
from ..model.results import NotebookResult, StudentResult
from ..model.status import Status
from ..reports.class_report import write_class_report
from ..reports.gradebook import check_same_rubrics, gradebook_csv
from ..reports.store import Writer, read_result, read_results
from ..scratch import sweep
from ..workers import Task, grade_in_workers
from .discover import Submission
from .shards import SHARD_FILE, ShardLabel
from .unpack import staged

__all__ = ["BatchOutcome", "grade_batch", "stale_reason", "with_late", "LATE_CHANGED"]


@dataclass
class BatchOutcome:
    results: list[StudentResult] = field(default_factory=list)
    graded: list[str] = field(default_factory=list)
    reused: list[str] = field(default_factory=list)
    #: Why kept results were regraded: reason -> students.
    regraded: dict[str, list[str]] = field(default_factory=dict)

    @property
    def errored(self) -> list[StudentResult]:
        """Students on whom the grader failed (status ``error``)."""
        return [r for r in self.results if r.status is Status.ERROR]


def stale_reason(old: StudentResult, sub: Submission, ctx: GradingContext) -> str | None:
    """Why a kept result is not the one this run would make (phrased after "made ..."), or None."""
    graded = _context_for(ctx, sub)
    if old.status is Status.ERROR:
        return "made when the grader failed"
    if tuple(n.name for n in old.notebooks) != graded.notebooks:
        return "made for other notebooks"
    reasons = old.key.diff(graded.key(_digest(sub, graded.notebooks)))
    return reasons[0] if reasons else None


#: Why a kept result is regraded when only what the late policy does to it changed (its feedback says it).
LATE_CHANGED = "made with another late policy, submission time or extension"


def with_late(result: StudentResult, late: LateInputs | None) -> StudentResult:
    """``result`` with the late policy's marks of now (none without a policy); the scores stay raw."""
    marks = late.marks(result.student, {nb.name: nb.score for nb in result.notebooks}) if late else ()
    return result if marks == result.late else replace(result, late=marks)


def _kept(writer: Writer, sub: Submission, ctx: GradingContext,
          late: LateInputs | None = None) -> tuple[StudentResult | None, str | None]:
    """The kept result if it is current, else (None, why it is not) - no reason when there is none. A result
    whose late marks would change is regraded too: its feedback must say what was deducted (and a kept
    result has lost its pictures, so its pages are not rewritten from it)."""
    path = writer.out / sub.student / "result.json"
    if not path.is_file():
        return None, None
    try:
        old = read_result(path)
        reason = stale_reason(old, sub, ctx)
    except (OSError, ValueError, KeyError, TypeError, AttributeError):  # not a result file this kit wrote
        return None, "unreadable"  # phrased for "1 result was unreadable: regraded"
    if not reason and with_late(old, late) is not old:
        reason = LATE_CHANGED
    return (None, reason) if reason else (old, None)


def _check_earlier(earlier: list[StudentResult], ctx: GradingContext, out: Path) -> None:
    """Students graded into ``out`` before, and not in this run, must share this run's rubrics."""
    stale = sorted({(r.student, n, most) for r in earlier for n, most in r.max_scores().items()
                    if n in ctx.rubrics and most != ctx.rubrics[n].max_score})
    if stale:
        names = ", ".join(sorted({s for s, _, _ in stale})[:10])
        student, notebook, most = stale[0]
        raise UsageError(f"{out} holds results graded with another rubric ({names}; e.g. {student}'s {notebook} "
                         f"out of {most:g}, the rubric now gives {ctx.rubrics[notebook].max_score:g}), and their "
                         f"submissions are not in this run, so one gradebook would mix rubrics. Grade them again "
                         f"together with these students, or use another --out.")


def _context_for(ctx: GradingContext, sub: Submission) -> GradingContext:
    return ctx.restricted(sub.only)


def _error_result(ctx: GradingContext, sub: Submission, exc: BaseException) -> StudentResult:
    """The outcome of a student on whom the grader failed: every notebook ``error``, the traceback kept."""
    try:
        digest = _digest(sub, ctx.notebooks)
    except Exception:  # the result must exist even when the folder cannot be hashed
        digest = ""
    notebooks = tuple(error_notebook(ctx, name, exc) for name in ctx.notebooks)
    return StudentResult(sub.student, notebooks, ctx.seed_fingerprint, ctx.options.sandbox.kind, digest, ctx.fingerprint)


def _refused(ctx: GradingContext, sub: Submission) -> StudentResult:
    """A student "folder" that is a symbolic link: never followed (it could lead to another student's folder
    or anywhere on the grader's machine), every notebook ``invalid`` with what to do."""
    message = (f"the submission {sub.student} is a symbolic link, which the grader does not follow. "
               f"Submit the folder itself, with the notebooks in it.")
    notebooks = tuple(NotebookResult(name, Status.INVALID, 0.0, ctx.rubrics[name].max_score, message)
                      for name in ctx.notebooks)
    return StudentResult(sub.student, notebooks, ctx.seed_fingerprint, ctx.options.sandbox.kind,
                         _digest(sub, ctx.notebooks), ctx.fingerprint, options=ctx.key_options().to_json())


def _digest(sub: Submission, notebooks: tuple[str, ...]) -> str:
    """The submission hash; of a link, the hash of where it points (it is never followed)."""
    if sub.folder.is_symlink():
        return hashlib.sha256(b"link:" + os.fsencode(str(sub.folder.readlink()))).hexdigest()
    return submission_hash(sub.folder, notebooks)


def _grade_one(ctx: GradingContext, sub: Submission) -> StudentResult:
    """The per-student boundary: whatever fails while grading becomes this student's ``error`` result."""
    try:
        if sub.folder.is_symlink():
            return _refused(_context_for(ctx, sub), sub)
        return grade_student(_context_for(ctx, sub), sub.student, sub.folder, sub.notes)
    except Exception as exc:
        return _error_result(_context_for(ctx, sub), sub, exc)


def grade_batch(ctx: GradingContext, submissions: list[Submission], out: Path, *, jobs: int = 1,
                force: bool = False, progress: Callable[[str, int, int], None] | None = None,
                worker_setup: Callable[[], None] | None = None,
                shard: tuple[int, int] | None = None, late: LateInputs | None = None) -> BatchOutcome:
    """Grade ``submissions`` into ``out``; see the module docstring. ``shard`` (K, N) is recorded in
    ``out/shard.json`` so that ``merge`` can check that every shard is there. ``late``: the late policy's
    inputs, applied to each result before it is written (kept results whose marks would change are regraded).

    ``worker_setup`` (a test seam) is called once in each worker process before it grades: the chaos
    tests use it to break one stage for one student where ``--jobs N`` really grades.
    """
    sweep()  # temporary folders of workers that died in an earlier batch (only those whose owner is gone)
    if ctx.options.sandbox.cgroups:  # and the kernel cgroups of graders that died
        sweep_cgroups(ctx.options.sandbox.cgroups)
    writer = Writer(out)
    if shard is not None:
        writer.write(SHARD_FILE, ShardLabel(shard[0], shard[1], ctx.seed_fingerprint, ctx.fingerprint,
                                            tuple(s.student for s in submissions)).to_json())
    with contextlib.ExitStack() as stack:
        # a zip left packed in a folder is unpacked into a staged copy first: kept-result checks hash that copy
        staged_subs = [_staged(stack, ctx, sub) for sub in submissions]
        return _grade_staged(ctx, staged_subs, writer, out, jobs, force, progress, worker_setup, late)


def _staged(stack: contextlib.ExitStack, ctx: GradingContext, sub: Submission) -> Submission:
    """``sub`` staged (``unpack.staged``) until ``stack`` closes; as it is, with a note, when staging fails
    (the per-student boundary of staging: the rest of the class is graded)."""
    try:
        return stack.enter_context(staged(sub, _context_for(ctx, sub).notebooks))
    except Exception as exc:
        note = f"a zip in this folder could not be unpacked ({type(exc).__name__}); its contents were not graded"
        return dataclasses.replace(sub, notes=(*sub.notes, note))


def _grade_staged(ctx: GradingContext, submissions: list[Submission], writer: Writer, out: Path, jobs: int,
                  force: bool, progress: Callable[[str, int, int], None] | None,
                  worker_setup: Callable[[], None] | None, late: LateInputs | None) -> BatchOutcome:
    outcome = BatchOutcome()
    todo = []
    for sub in submissions:
        current, reason = (None, None) if force else _kept(writer, sub, ctx, late)
        if current is not None:
            outcome.results.append(current)
            outcome.reused.append(sub.student)
        else:
            todo.append(sub)
            if reason:
                outcome.regraded.setdefault(reason, []).append(sub.student)
    # Students of earlier runs stay in the gradebook, which must not mix rubrics: checked before grading.
    earlier = read_results(out, skip={s.student for s in submissions}, strict=False)
    _check_earlier(earlier, ctx, out)
    done = 0

    def finish(sub: Submission, result: StudentResult) -> None:
        nonlocal done
        result = with_late(result, late)
        try:
            writer.write_student(result)
        except Exception as exc:  # its files cannot be written: record that, without the feedback that failed
            result = _error_result(_context_for(ctx, sub), sub, exc)
            writer.write_student(result, feedback=False)
        outcome.results.append(result)
        outcome.graded.append(sub.student)
        done += 1
        if progress:
            progress(sub.student, done, len(todo))

    if jobs <= 1 or sum(len(_context_for(ctx, sub).notebooks) for sub in todo) <= 1:
        for sub in todo:
            finish(sub, _grade_one(ctx, sub))
    else:
        _grade_parallel(ctx, todo, jobs, finish, worker_setup)
    outcome.results = sorted(outcome.results, key=lambda r: r.student)
    everyone = sorted(outcome.results + earlier, key=lambda r: r.student)
    check_same_rubrics(everyone)
    writer.write("gradebook.csv", gradebook_csv(everyone))
    write_class_report(writer, everyone)
    writer.close()
    return outcome


def _longest_first(ctx: GradingContext, sub: Submission) -> list[str]:
    """The student's notebooks, the largest file first: the longest runs go out first, so that the last
    to finish are short and the workers end together."""
    def size(name: str) -> int:
        try:
            path, _ = find_notebook(sub.folder, name, ctx.course.names)
            return path.lstat().st_size if path is not None else 0
        except Exception:  # found again, and judged, when it is graded
            return 0
    return sorted(ctx.notebooks, key=size, reverse=True)


def _import_reports() -> None:
    with contextlib.suppress(Exception):  # an import that fails here fails again where it is needed, and says so
        figures.pyplot()


def _grade_parallel(ctx: GradingContext, todo: list[Submission], jobs: int,
                    finish: Callable[[Submission, StudentResult], None],
                    worker_setup: Callable[[], None] | None) -> None:
    """Grade in worker processes a notebook at a time (see :mod:`grader.workers`); a student is finished
    once all of its notebooks are."""
    tasks: list[Task] = []
    subs: dict[str, Submission] = {}
    parts: dict[str, dict[str, tuple[NotebookResult, float]]] = {}
    digests: dict[str, str] = {}  # each taken before the student's grading begins (see student_result)
    for sub in todo:
        try:
            if sub.folder.is_symlink():
                finish(sub, _refused(_context_for(ctx, sub), sub))
                continue
            digests[sub.student] = _digest(sub, _context_for(ctx, sub).notebooks)
        except Exception as exc:  # the per-student boundary, as in _grade_one
            finish(sub, _error_result(_context_for(ctx, sub), sub, exc))
            continue
        subs[sub.student], parts[sub.student] = sub, {}
        tasks += [Task(str(len(tasks) + i), sub.student, sub.folder, name, sub.only)
                  for i, name in enumerate(_longest_first(_context_for(ctx, sub), sub))]
    # this process only waits while the workers grade: it imports meanwhile what the reports at the end need
    threading.Thread(target=_import_reports, name="kinegrade-import-reports", daemon=True).start()

    def graded(task: Task, result: NotebookResult, seconds: float) -> None:
        sub, got = subs[task.student], parts[task.student]
        got[task.notebook] = (result, seconds)
        names = _context_for(ctx, sub).notebooks
        if len(got) < len(names):
            return
        try:
            done = student_result(_context_for(ctx, sub), sub.student, sub.folder, tuple(got[n][0] for n in names),
                                  sum(s for _, s in got.values()), digests[sub.student], sub.notes)
        except Exception as exc:  # the per-student boundary, as in _grade_one
            done = _error_result(_context_for(ctx, sub), sub, exc)
        finish(sub, done)

    grade_in_workers(ctx, tasks, jobs, graded, worker_setup)
