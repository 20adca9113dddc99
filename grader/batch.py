"""A class of submissions: discover student folders, grade them (in parallel), write every file.

Every notebook is graded behind a boundary of its own (``notebook_outcome``) and every student behind
one more (``_grade_one``, or the assembling of its notebooks' results, and the writer): any exception
becomes that notebook's, or that student's, status ``error`` with the grader's traceback in
``<student>/grader-error.txt``; the batch always finishes and writes everything else. With ``jobs`` > 1
worker processes take a notebook at a time.
A kept result is reused unless ``force`` only when its result key (submission hash, seed, kit, and
grading options) matches this run; otherwise it is regraded and the reason counted.
The gradebook is rebuilt from the result files at the end, so a batch that was killed and rerun
ends with the same files as one that never stopped.
"""
from __future__ import annotations

import contextlib
import hashlib
import json
import os
import threading
from collections.abc import Callable
from collections.abc import Set as AbstractSet
from dataclasses import dataclass, field
from pathlib import Path

from .cache import submission_hash
from .engine.cgroup import sweep as sweep_cgroups
from .errors import UsageError
from .grade import GradingContext, error_notebook, grade_student, student_result
from .layout import SKIPPED_FOLDERS, closest_notebook, course_name, find_notebook, printable
from .model.results import NotebookResult, StudentResult
from .model.status import Status
from .reports.feedback import Writer, gradebook_csv, read_result
from .reports.words import count as count_words
from .scratch import sweep
from .workers import Task, grade_in_workers

__all__ = ["Submission", "BatchOutcome", "discover", "grade_batch", "write_class_report", "read_results",
           "shard_of", "parse_shard", "merge", "stale_reason", "check_same_rubrics", "ShardLabel", "SHARD_FILE"]

#: Where a shard index can come from when ``--shard auto/N`` is given, in order.
SHARD_VARIABLES = ("KINEGRADE_SHARD_INDEX", "JOB_COMPLETION_INDEX", "SLURM_ARRAY_TASK_ID")


@dataclass(frozen=True)
class Submission:
    """One student's folder; ``only`` names the notebooks to grade when not all of the course's."""

    student: str
    folder: Path
    only: tuple[str, ...] | None = None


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


#: The output folder's own files, beside the students' folders (SHARD_FILE: which shard the folder holds,
#: written even when the shard is empty).
SHARD_FILE = "shard.json"
OUTPUT_FILES = ("gradebook.csv", "class_report.md", "class_report.html", SHARD_FILE)


#: The longest student name (in UTF-8 bytes) the output folder is named by: a file name may have 255.
MAX_NAME_BYTES = 120


def student_name(folder: str) -> str:
    """The student a folder holds, as reports show it (:func:`~grader.layout.printable`) and as the output
    folder names its files: a folder named like one of :data:`OUTPUT_FILES` (in any case, for file systems
    that ignore it) is shown quoted, so that its results never take the place of the gradebook; a name
    longer than :data:`MAX_NAME_BYTES` (a repr of control characters is four times the name) is cut, with
    a hash of the whole name to keep it apart from others."""
    shown = printable(folder)
    if shown.casefold() in {name.casefold() for name in OUTPUT_FILES}:
        shown = repr(shown)
    return _name_with_hash(shown, folder) if len(shown.encode()) > MAX_NAME_BYTES else shown


def _name_with_hash(shown: str, folder: str) -> str:
    """``shown`` cut to fit :data:`MAX_NAME_BYTES` with a hash of the folder's whole name after it."""
    digest = hashlib.sha256(os.fsencode(folder)).hexdigest()[:12]
    return shown.encode()[:MAX_NAME_BYTES - 16].decode(errors="ignore") + f"...{digest}"


def discover(path: Path, notebooks: tuple[str, ...], *, exclude: tuple[Path, ...] = ()) -> list[Submission]:
    """Submissions under ``path``: a folder of student folders, one student folder, or one notebook
    (one of the course's ``notebooks``). Folders in ``exclude`` (the output folder, when it lies
    inside), hidden folders (staging) and folders holding grading results are never students.

    ``path`` is the instructor's and may be a link; below it nothing is resolved: a student "folder" that
    is a symbolic link stays one (and is refused when graded). A student is named by the folder's name as
    reports can show it (:func:`~grader.layout.printable`: a name that is not UTF-8 by the repr of its bytes).
    """
    if not path.exists():
        raise UsageError(f"{path} does not exist. Give a folder of student folders "
                         f"(SUBMISSIONS/<student>/<notebook>.ipynb), one student folder, or one notebook.")
    if path.is_file():
        name = course_name(path.name, notebooks)
        if name is None:
            raise UsageError(f"{printable(path.name)} is not one of the course notebooks "
                             f"({', '.join(n + '.ipynb' for n in notebooks)}); "
                             f"did you mean {closest_notebook(path.name, notebooks)}?")
        return [Submission(student_name(path.resolve().parent.name), path.resolve().parent, (name,))]
    root = path.resolve()
    if any(p.suffix.lower() == ".ipynb" and p.is_file() for p in root.iterdir()):  # a folder so named is a student
        return [Submission(student_name(root.name), root)]
    skip = {os.path.realpath(p) for p in exclude}
    students = sorted(p for p in root.iterdir() if (p.is_symlink() or p.is_dir()) and not p.name.startswith(".")
                      and p.name not in SKIPPED_FOLDERS and os.path.realpath(p) not in skip
                      and not (p / "gradebook.csv").is_file())
    if not students:
        raise UsageError(f"no submissions found in {path}: expected {path}/<student>/<notebook>.ipynb")
    found: dict[str, Path] = {}
    for p in students:
        shown = student_name(p.name)
        if shown in found:  # another folder is shown alike ('a\nb' and the repr typed out): keep them apart
            shown = _name_with_hash(shown, p.name)
        if shown in found:  # a folder named like another's name with its hash: made to collide
            raise UsageError(f"{path} holds two student folders shown as {shown} ({os.fsencode(found[shown].name)!r} "
                             f"and {os.fsencode(p.name)!r}); rename one of them")
        found[shown] = p
    return [Submission(student, folder) for student, folder in found.items()]


def shard_of(student: str, shards: int) -> int:
    """The shard (0 <= k < shards) a student belongs to: stable as students are added or removed."""
    return int(hashlib.sha256(student.encode()).hexdigest()[:12], 16) % shards


def parse_shard(text: str, environ: dict[str, str]) -> tuple[int, int]:
    """``K/N`` (0 <= K < N) or ``auto/N``, K then read from the environment (Kubernetes Indexed Jobs set
    JOB_COMPLETION_INDEX, SLURM job arrays SLURM_ARRAY_TASK_ID, offset by SLURM_ARRAY_TASK_MIN)."""
    index, _, count = text.partition("/")
    if not count.isdigit() or int(count) < 1:
        raise UsageError(f"--shard {text}: expected K/N with N >= 1, e.g. --shard 0/4 or --shard auto/4")
    if index == "auto":
        variable = next((v for v in SHARD_VARIABLES if environ.get(v, "").strip()), None)
        if variable is None:
            raise UsageError(f"--shard auto/{count}: none of {', '.join(SHARD_VARIABLES)} is set")
        index = environ[variable].strip()
        if variable == "SLURM_ARRAY_TASK_ID" and environ.get("SLURM_ARRAY_TASK_MIN", "").strip().isdigit():
            index = str(int(index) - int(environ["SLURM_ARRAY_TASK_MIN"]))
    if not index.isdigit() or not 0 <= int(index) < int(count):
        raise UsageError(f"--shard {text}: the index must be a whole number from 0 to {int(count) - 1}, got {index!r}")
    return int(index), int(count)


@dataclass(frozen=True)
class ShardLabel:
    """Shard ``index`` of ``count``, graded with ``seed`` (its fingerprint) and ``grader_version``."""

    index: int
    count: int
    seed: str
    grader_version: str
    students: tuple[str, ...] = ()

    def to_json(self) -> str:
        return json.dumps({"shard": f"{self.index}/{self.count}", "index": self.index, "count": self.count,
                           "seed": self.seed, "grader_version": self.grader_version,
                           "students": list(self.students)}, indent=1, sort_keys=True) + "\n"

    @classmethod
    def read(cls, folder: Path) -> ShardLabel | None:
        path = folder / SHARD_FILE
        if not path.is_file():
            return None
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
            label = cls(int(data["index"]), int(data["count"]), str(data["seed"]), str(data["grader_version"]),
                        tuple(map(str, data.get("students", ()))))
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise UsageError(f"{path} is not a kinegrade shard label ({exc}); grade that shard again") from exc
        if not 0 <= label.index < label.count:
            raise UsageError(f"{path} names shard {label.index}/{label.count}, which does not exist")
        return label


def _check_shards(sources: list[Path], labels: list[ShardLabel | None], allow_partial: bool) -> None:
    """Shard folders must be all labelled, of one N, each K once, and (unless allowed) all of 0..N-1."""
    if not any(labels):
        return
    unlabelled = [str(s) for s, label in zip(sources, labels) if label is None]
    if unlabelled:
        raise UsageError(f"{', '.join(unlabelled)} {'has' if len(unlabelled) == 1 else 'have'} no {SHARD_FILE}: "
                         f"not the output of `kinegrade grade --shard K/N`; merge shard outputs only")
    counts = {label.count for label in labels if label}
    if len(counts) > 1:
        raise UsageError(f"the folders come from different splits ({', '.join(f'N = {n}' for n in sorted(counts))}): "
                         f"merge the outputs of one `--shard K/N` run")
    count = counts.pop()
    seen: dict[int, Path] = {}
    for source, label in zip(sources, labels):
        assert label is not None  # every folder is labelled (checked above)
        if label.index in seen:
            raise UsageError(f"shard {label.index}/{count} is both {seen[label.index]} and {source}")
        seen[label.index] = source
    missing = sorted(set(range(count)) - set(seen))
    if missing and not allow_partial:
        raise UsageError(f"{count_words(len(missing), 'shard')} of {count} missing "
                         f"({', '.join(f'{k}/{count}' for k in missing)}): the gradebook would lack those students. "
                         f"Merge every shard, or pass --allow-partial")


def merge(sources: list[Path], out: Path, *, allow_partial: bool = False) -> list[StudentResult]:
    """Combine shard outputs into ``out``; refuses a student graded twice, shards graded differently,
    and (unless ``allow_partial``) a set of shards with one missing."""
    labels = [ShardLabel.read(source) if source.is_dir() else None for source in sources]
    _check_shards(sources, labels, allow_partial)
    owners: dict[str, Path] = {}
    results: list[StudentResult] = []
    for source, shard_label in zip(sources, labels):
        # A shard may be empty (more shards than students in it): labelled, or with only its empty gradebook.
        empty = (source / "gradebook.csv").is_file() and not any(source.glob("*/result.json"))
        for result in read_results(source, strict=shard_label is None and not empty):
            if result.student in owners:
                raise UsageError(f"{result.student} is in both {owners[result.student]} and {source}: the shards "
                                 f"overlap. Merge outputs of one `--shard K/N` run each.")
            owners[result.student] = source
            results.append(result)
    if not results:
        raise UsageError(f"no results in {', '.join(map(str, sources))}: every shard is empty")
    for result_field, label_field, what in (("seed_fingerprint", "seed", "seeds"),
                                            ("grader_version", "grader_version", "grader versions")):
        # an empty shard has no results but its label says how it was graded
        used = {getattr(r, result_field) for r in results} | {getattr(x, label_field) for x in labels if x}
        if len(used) > 1:
            raise UsageError(f"the shards were graded with different {what} ({', '.join(sorted(map(str, used)))}): "
                             f"their results cannot be combined; regrade every shard with the same options and kit")
    for name, label in (("seed", "seeds"), ("grader_version", "grader versions"), ("public_only", "--public-only"),
                        ("cell_timeout", "--timeout"), ("sandbox", "sandboxes"), ("rubrics", "rubrics"),
                        ("cases_version", "case generators")):
        values = {json.dumps(r.key.get(name), sort_keys=True): owners[r.student] for r in results}
        if len(values) > 1:
            raise UsageError(f"the shards were graded with different {label} ({', '.join(sorted(values))}): "
                             f"their results cannot be combined; regrade every shard with the same options and kit")
    check_same_rubrics(results)
    writer = Writer(out)
    for result in results:
        folder = owners[result.student] / result.student
        # result.json last: it marks completion; an errored student may have no feedback pages
        for name in ("grader-error.txt", "feedback.md", "feedback.html", "result.json"):
            if (folder / name).is_file():
                writer.write(f"{result.student}/{name}", (folder / name).read_text(encoding="utf-8"))
    everyone = sorted(results, key=lambda r: r.student)
    writer.write("gradebook.csv", gradebook_csv(everyone))
    write_class_report(writer, everyone)
    writer.close()
    return everyone


def stale_reason(old: StudentResult, sub: Submission, ctx: GradingContext) -> str | None:
    """Why a kept result is not the one this run would make (phrased after "made ..."), or None."""
    now = ctx.options()
    notebooks = _context_for(ctx, sub).notebooks
    if old.status is Status.ERROR:
        return "made when the grader failed"
    if tuple(n.name for n in old.notebooks) != notebooks:
        return "made for other notebooks"
    if old.submission_hash != _digest(sub, notebooks):
        return "made from an earlier submission"
    if old.seed_fingerprint != ctx.seed_fingerprint:
        return "made with another seed"
    if set(old.options) != set(now):
        return "made without a record of their grading options"
    if old.options["public_only"] != now["public_only"]:
        return "made with --public-only" if old.options["public_only"] else "made without --public-only"
    if old.options["cell_timeout"] != now["cell_timeout"]:
        was = old.options["cell_timeout"]
        return f"made with --timeout {was:g}" if isinstance(was, (int, float)) else "made without --timeout"
    if old.options["sandbox"] != now["sandbox"]:
        return f"made with --sandbox {old.options['sandbox']}"
    if old.options["cases_version"] != now["cases_version"]:
        return "made by another case generator"
    if old.options["packages"] != now["packages"]:
        changed_packages = sorted(k for k in now["packages"] if old.options["packages"].get(k) != now["packages"][k])
        return f"made with other package versions ({', '.join(changed_packages)})"
    if old.options["kernel_modules"] != now["kernel_modules"]:
        return "made with a kernel environment that could import other modules"
    changed = sorted(n for n in now["rubrics"] if old.options["rubrics"].get(n) != now["rubrics"][n])
    if changed:
        return f"made with another rubric for {', '.join(changed)}"
    if old.grader_version != ctx.fingerprint:
        return f"made by another version of the kit ({old.grader_version})"
    return None


def _kept(writer: Writer, sub: Submission, ctx: GradingContext) -> tuple[StudentResult | None, str | None]:
    """The kept result if it is current, else (None, why it is not) - no reason when there is none."""
    path = writer.out / sub.student / "result.json"
    if not path.is_file():
        return None, None
    try:
        old = read_result(path)
        reason = stale_reason(old, sub, ctx)
    except (OSError, ValueError, KeyError, TypeError, AttributeError):  # not a result file this kit wrote
        return None, "unreadable"  # phrased for "1 result was unreadable: regraded"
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


def check_same_rubrics(results: list[StudentResult]) -> None:
    """Refuse a gradebook whose rows were graded out of different maximum scores (different rubrics)."""
    seen: dict[str, dict[float, str]] = {}
    for result in results:
        for notebook, most in result.max_scores().items():
            seen.setdefault(notebook, {}).setdefault(most, result.student)
    mixed = {n: m for n, m in seen.items() if len(m) > 1}
    if mixed:
        detail = "; ".join(f"{n}: " + ", ".join(f"out of {most:g} ({student}, ...)" for most, student in sorted(m.items()))
                           for n, m in sorted(mixed.items()))
        raise UsageError(f"these results were graded with different rubrics and cannot share a gradebook ({detail}). "
                         f"Regrade every student with one rubric (`kinegrade grade ... --force`) or use another --out.")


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


def _context_for(ctx: GradingContext, sub: Submission) -> GradingContext:
    return ctx.restricted(sub.only)


def _error_result(ctx: GradingContext, sub: Submission, exc: BaseException) -> StudentResult:
    """The outcome of a student on whom the grader failed: every notebook ``error``, the traceback kept."""
    try:
        digest = _digest(sub, ctx.notebooks)
    except Exception:  # the result must exist even when the folder cannot be hashed
        digest = ""
    notebooks = tuple(error_notebook(ctx, name, exc) for name in ctx.notebooks)
    return StudentResult(sub.student, notebooks, ctx.seed_fingerprint, ctx.sandbox.kind, digest, ctx.fingerprint)


def _refused(ctx: GradingContext, sub: Submission) -> StudentResult:
    """A student "folder" that is a symbolic link: never followed (it could lead to another student's folder
    or anywhere on the grader's machine), every notebook ``invalid`` with what to do."""
    message = (f"the submission {sub.student} is a symbolic link, which the grader does not follow. "
               f"Submit the folder itself, with the notebooks in it.")
    notebooks = tuple(NotebookResult(name, Status.INVALID, 0.0, ctx.rubrics[name].max_score, message)
                      for name in ctx.notebooks)
    return StudentResult(sub.student, notebooks, ctx.seed_fingerprint, ctx.sandbox.kind,
                         _digest(sub, ctx.notebooks), ctx.fingerprint, options=ctx.options())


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
        return grade_student(_context_for(ctx, sub), sub.student, sub.folder)
    except Exception as exc:
        return _error_result(_context_for(ctx, sub), sub, exc)


def grade_batch(ctx: GradingContext, submissions: list[Submission], out: Path, *, jobs: int = 1,
                force: bool = False, progress: Callable[[str, int, int], None] | None = None,
                worker_setup: Callable[[], None] | None = None,
                shard: tuple[int, int] | None = None) -> BatchOutcome:
    """Grade ``submissions`` into ``out``; see the module docstring. ``shard`` (K, N) is recorded in
    ``out/shard.json`` so that ``merge`` can check that every shard is there.

    ``worker_setup`` (a test seam) is called once in each worker process before it grades: the chaos
    tests use it to break one stage for one student where ``--jobs N`` really grades.
    """
    sweep()  # temporary folders of workers that died in an earlier batch (only those whose owner is gone)
    if ctx.sandbox.cgroups:  # and the kernel cgroups of graders that died
        sweep_cgroups(ctx.sandbox.cgroups)
    writer = Writer(out)
    if shard is not None:
        writer.write(SHARD_FILE, ShardLabel(shard[0], shard[1], ctx.seed_fingerprint, ctx.fingerprint,
                                            tuple(s.student for s in submissions)).to_json())
    outcome = BatchOutcome()
    todo = []
    for sub in submissions:
        current, reason = (None, None) if force else _kept(writer, sub, ctx)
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


def write_class_report(writer: Writer, results: list[StudentResult]) -> None:
    from .reports.class_report import (
        class_report_html,
        class_report_markdown,
        summarize,
    )

    summary = summarize(results)
    writer.write("class_report.md", class_report_markdown(summary))
    writer.write("class_report.html", class_report_html(summary))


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
        from . import figures  # noqa: F401
        from .reports import class_report, pictures  # noqa: F401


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
                                  sum(s for _, s in got.values()), digests[sub.student])
        except Exception as exc:  # the per-student boundary, as in _grade_one
            done = _error_result(_context_for(ctx, sub), sub, exc)
        finish(sub, done)

    grade_in_workers(ctx, tasks, jobs, graded, worker_setup)
