"""A class of submissions: discover student folders, grade them (in parallel), write every file.

Results of students whose submission, seed and grader are unchanged are reused unless ``force``.
The gradebook is rebuilt from the result files at the end, so a batch that was killed and rerun
ends with the same files as one that never stopped.
"""
from __future__ import annotations

import concurrent.futures as futures
import hashlib
import multiprocessing
import sys
from collections.abc import Callable
from collections.abc import Set as AbstractSet
from dataclasses import dataclass, field, replace
from pathlib import Path

from .errors import KinegradeError, UsageError
from .grade import GradingContext, grade_student, submission_hash
from .layout import NOTEBOOKS
from .reports.feedback import Writer, gradebook_csv, read_result
from .reports.results import StudentResult

__all__ = ["Submission", "BatchOutcome", "discover", "grade_batch", "write_class_report", "read_results",
           "shard_of", "parse_shard", "merge"]

#: Where a shard index can come from when ``--shard auto/N`` is given, in order.
SHARD_VARIABLES = ("KINEGRADE_SHARD_INDEX", "JOB_COMPLETION_INDEX", "SLURM_ARRAY_TASK_ID")


@dataclass(frozen=True)
class Submission:
    student: str
    folder: Path
    notebooks: tuple[str, ...] = NOTEBOOKS


@dataclass
class BatchOutcome:
    results: list[StudentResult] = field(default_factory=list)
    graded: list[str] = field(default_factory=list)
    reused: list[str] = field(default_factory=list)
    failures: list[tuple[str, str]] = field(default_factory=list)


def discover(path: Path) -> list[Submission]:
    """Submissions under ``path``: a folder of student folders, one student folder, or one notebook."""
    if not path.exists():
        raise UsageError(f"{path} does not exist. Give a folder of student folders "
                         f"(SUBMISSIONS/<student>/<notebook>.ipynb), one student folder, or one notebook.")
    if path.is_file():
        if path.suffix != ".ipynb" or path.stem not in NOTEBOOKS:
            raise UsageError(f"{path.name} is not one of the course notebooks ({', '.join(n + '.ipynb' for n in NOTEBOOKS)})")
        return [Submission(path.resolve().parent.name, path.resolve().parent, (path.stem,))]
    if any(p.suffix == ".ipynb" for p in path.iterdir()):
        return [Submission(path.resolve().name, path.resolve())]
    students = sorted(p for p in path.iterdir() if p.is_dir() and not p.name.startswith("."))
    if not students:
        raise UsageError(f"no submissions found in {path}: expected {path}/<student>/<notebook>.ipynb")
    return [Submission(p.name, p.resolve()) for p in students]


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


def merge(sources: list[Path], out: Path) -> list[StudentResult]:
    """Combine shard outputs into ``out``; refuses a student graded twice or shards graded differently."""
    owners: dict[str, Path] = {}
    results: list[StudentResult] = []
    for source in sources:
        # A shard that got no students (more shards than students in it) wrote only its empty gradebook.
        empty = (source / "gradebook.csv").is_file() and not any(source.glob("*/result.json"))
        for result in [] if empty else read_results(source):
            if result.student in owners:
                raise UsageError(f"{result.student} is in both {owners[result.student]} and {source}: the shards "
                                 f"overlap. Merge outputs of one `--shard K/N` run each.")
            owners[result.student] = source
            results.append(result)
    if not results:
        raise UsageError(f"no results in {', '.join(map(str, sources))}: every shard is empty")
    for field_name, label in (("seed", "seeds"), ("grader_version", "grader versions")):
        values = {getattr(r, field_name): owners[r.student] for r in results}
        if len(values) > 1:
            raise UsageError(f"the shards were graded with different {label} ({', '.join(sorted(map(str, values)))}): "
                             f"their results cannot be combined; regrade with one seed and one kit")
    writer = Writer(out)
    for result in results:
        folder = owners[result.student] / result.student
        for name in ("feedback.md", "feedback.html", "result.json"):  # result.json last: it marks completion
            writer.write(f"{result.student}/{name}", (folder / name).read_text(encoding="utf-8"))
    everyone = sorted(results, key=lambda r: r.student)
    writer.write("gradebook.csv", gradebook_csv(everyone))
    write_class_report(writer, everyone)
    return everyone


def _is_current(writer: Writer, sub: Submission, ctx: GradingContext) -> StudentResult | None:
    path = writer.out / sub.student / "result.json"
    if not path.is_file():
        return None
    try:
        old = read_result(path)
    except (OSError, ValueError, KeyError, TypeError):
        return None
    same = (old.submission_hash == submission_hash(sub.folder, sub.notebooks) and old.seed == ctx.seed_label
            and old.grader_version == ctx.fingerprint and tuple(n.name for n in old.notebooks) == sub.notebooks)
    return old if same else None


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


# One grading context per worker process, made once by the pool's initializer.
_WORKER: dict[str, GradingContext] = {}


def _init_worker(ctx: GradingContext) -> None:
    _WORKER["ctx"] = ctx


def _grade_in_worker(sub: Submission) -> dict:
    ctx = replace(_WORKER["ctx"], notebooks=sub.notebooks) if sub.notebooks != NOTEBOOKS else _WORKER["ctx"]
    return grade_student(ctx, sub.student, sub.folder).to_json(pictures=True)


def grade_batch(ctx: GradingContext, submissions: list[Submission], out: Path, *, jobs: int = 1,
                force: bool = False, progress: Callable[[str, int, int], None] | None = None) -> BatchOutcome:
    """Grade ``submissions`` into ``out``; see the module docstring."""
    writer = Writer(out)
    outcome = BatchOutcome()
    todo = []
    for sub in submissions:
        current = None if force else _is_current(writer, sub, ctx)
        if current is not None:
            outcome.results.append(current)
            outcome.reused.append(sub.student)
        else:
            todo.append(sub)
    done = 0

    def finish(sub: Submission, result: StudentResult) -> None:
        nonlocal done
        writer.write_student(result)
        outcome.results.append(result)
        outcome.graded.append(sub.student)
        done += 1
        if progress:
            progress(sub.student, done, len(todo))

    if jobs <= 1 or len(todo) <= 1:
        for sub in todo:
            sub_ctx = replace(ctx, notebooks=sub.notebooks) if sub.notebooks != NOTEBOOKS else ctx
            try:
                finish(sub, grade_student(sub_ctx, sub.student, sub.folder))
            except KinegradeError as exc:  # the grader's own failure: record it, grade the others
                outcome.failures.append((sub.student, str(exc)))
    else:
        _grade_parallel(ctx, todo, jobs, finish, outcome)
    outcome.results = sorted(outcome.results, key=lambda r: r.student)
    # The output folder is the class's store: students graded in earlier runs stay in the gradebook.
    earlier = read_results(out, skip={r.student for r in outcome.results}, strict=False)
    everyone = sorted(outcome.results + earlier, key=lambda r: r.student)
    writer.write("gradebook.csv", gradebook_csv(everyone))
    write_class_report(writer, everyone)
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


def _grade_parallel(ctx: GradingContext, todo: list[Submission], jobs: int,
                    finish: Callable[[Submission, StudentResult], None], outcome: BatchOutcome) -> None:
    """Grade in worker processes; a worker that dies is replaced and its student retried once."""
    pending, attempts = list(todo), {s.student: 0 for s in todo}
    method = "forkserver" if sys.platform.startswith("linux") else "spawn"
    while pending:
        retry = []
        with futures.ProcessPoolExecutor(max_workers=min(jobs, len(pending)), initializer=_init_worker,
                                         initargs=(ctx,), mp_context=multiprocessing.get_context(method)) as pool:
            running = {pool.submit(_grade_in_worker, sub): sub for sub in pending}
            for future in futures.as_completed(running):
                sub = running[future]
                try:
                    finish(sub, StudentResult.from_json(future.result()))
                except futures.process.BrokenProcessPool:
                    attempts[sub.student] += 1
                    if attempts[sub.student] < 2:
                        retry.append(sub)
                    else:
                        outcome.failures.append((sub.student, "the grading worker died twice on this submission"))
                except KinegradeError as exc:
                    outcome.failures.append((sub.student, str(exc)))
        pending = retry
