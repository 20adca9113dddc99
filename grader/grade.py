"""One student through the pipeline: load -> policy -> run in the sandbox -> judge -> results.

``GradingContext`` carries everything a worker loads once (rubrics, references, robot models, the
sandbox choice, the seed); ``grade_student`` is the whole path of one submission.
"""
from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from . import __version__
from .course.robots import RobotLibrary
from .engine.execute import Outcome, prepare_workspace, run_notebook
from .engine.harness import Missing, call_in_process
from .engine.notebook import Limits as LoaderLimits
from .engine.notebook import read_notebook
from .engine.policy import find_forbidden_imports
from .engine.sandbox import KernelLaunch, Sandbox
from .errors import SubmissionError
from .judge.cases import Case, CaseContext, case_seed, generate_cases
from .judge.diagnose import diagnose
from .judge.oracle import PUBLIC_EXPECTED, LiveOracle, Oracle, StoredOracle
from .judge.references import load_references
from .judge.score import score_function
from .layout import NOTEBOOKS, Layout
from .reports.results import FunctionResult, NotebookResult, StudentResult
from .rubric import DEFAULT_RUBRICS, FunctionRubric, NotebookRubric, load_rubrics
from .status import Status

__all__ = ["GradingContext", "grade_student", "grade_notebook", "prepare_kernel", "kernel_rlimits", "submission_hash",
           "grader_fingerprint", "DEFAULT_SEED", "judge_outputs",
           "grade_in_process"]

#: Used when neither KINEGRADE_SECRET nor --seed is given: hidden cases are then predictable.
DEFAULT_SEED = "kinegrade-public-default"


def submission_hash(folder: Path, notebooks: tuple[str, ...] = NOTEBOOKS) -> str:
    """sha256 over the submitted notebooks' bytes (a missing one counts as missing)."""
    digest = hashlib.sha256()
    for name in notebooks:
        path = folder / f"{name}.ipynb"
        digest.update(name.encode() + b"\x00")
        if path.is_symlink():
            digest.update(b"link:" + str(path.readlink()).encode())
        elif path.is_file():
            try:
                with path.open("rb") as f:
                    for block in iter(lambda: f.read(1 << 20), b""):
                        digest.update(block)
            except OSError:
                digest.update(b"unreadable")
        else:
            digest.update(b"missing")
    return digest.hexdigest()


def grader_fingerprint(layout: Layout, rubrics_dir: Path) -> str:
    """The kit's version plus a hash of everything that decides a grade: code, rubrics, masters, data."""
    digest = hashlib.sha256()
    package = Path(__file__).parent
    # The whole package, subpackages included, named by relative path so that a moved module counts.
    named = [(p.relative_to(package).as_posix(), p) for p in sorted(package.rglob("*.py"))]
    named += [(f"rubrics/{p.name}", p) for p in sorted(rubrics_dir.glob("*.toml"))]
    named += [(f"solutions/{n}.ipynb", layout.solution(n)) for n in NOTEBOOKS]
    named += [(f"data/{p.name}", p) for p in sorted(layout.data.glob("*.json"))]
    for name, path in named:
        if path.is_file():
            digest.update(name.encode() + b"\x00" + path.read_bytes())
    return f"{__version__}+{digest.hexdigest()[:12]}"


@dataclass
class GradingContext:
    """What one worker loads once and reuses for every student."""

    layout: Layout
    sandbox: Sandbox
    seed: str = DEFAULT_SEED
    public_only: bool = False
    rubrics_dir: Path = DEFAULT_RUBRICS
    cell_timeout: float | None = None
    notebooks: tuple[str, ...] = NOTEBOOKS
    loader_limits: LoaderLimits = field(default_factory=LoaderLimits)
    robots: RobotLibrary = field(default_factory=RobotLibrary)
    #: The submission attempt (Gradescope's submission id): re-draws the random cases on every attempt.
    attempt: str = ""
    _rubrics: dict[str, NotebookRubric] | None = None
    _oracles: dict[str, Oracle] = field(default_factory=dict)
    _fingerprint: str | None = None

    @property
    def rubrics(self) -> dict[str, NotebookRubric]:
        if self._rubrics is None:
            rubrics = load_rubrics(self.rubrics_dir)
            if self.cell_timeout is not None:
                rubrics = {k: replace(r, cell_timeout=self.cell_timeout) for k, r in rubrics.items()}
            self._rubrics = rubrics
        return self._rubrics

    def oracle(self, notebook: str) -> Oracle:
        """The masters' references with Pinocchio; for public cases without solutions/, the stored outputs."""
        if notebook not in self._oracles:
            if self.layout.solution(notebook).exists() or not self.public_only:
                refs = load_references(self.layout, self.rubrics[notebook])
                self._oracles[notebook] = LiveOracle(refs, self.robots)
            else:
                self._oracles[notebook] = StoredOracle.load(self.layout.data / PUBLIC_EXPECTED, notebook)
        return self._oracles[notebook]

    @property
    def fingerprint(self) -> str:
        if self._fingerprint is None:
            self._fingerprint = grader_fingerprint(self.layout, self.rubrics_dir)
        return self._fingerprint

    @property
    def seed_label(self) -> str:
        """What result files say about the seed: a fingerprint, never the secret itself."""
        attempt = f", attempt {self.attempt}" if self.attempt else ""
        if self.seed == DEFAULT_SEED:
            return "default (hidden cases are predictable from the kit's source)" + attempt
        return "sha256:" + hashlib.sha256(self.seed.encode()).hexdigest()[:12] + attempt

    def cases(self, student: str, rubric: NotebookRubric) -> dict[str, list[Case]]:
        rng = np.random.default_rng(case_seed(self.seed, student, rubric.notebook, self.attempt))
        ctx = CaseContext(self.robots)
        return {f.name: generate_cases(f.name, f.hidden, rng, ctx, public_only=self.public_only)
                for f in rubric.functions}


def _zero(rubric: NotebookRubric, status: Status, message: str, oracle: Oracle, **extra: Any) -> NotebookResult:
    functions = tuple(FunctionResult(f.name, 0.0, float(f.points), (), oracle.signature(f.name))
                      for f in rubric.functions)
    return NotebookResult(rubric.notebook, status, 0.0, rubric.max_score, message, functions, **extra)


def _kernel_uid(sandbox: Sandbox) -> int | None:
    """As root under bubblewrap, kernels run as an unprivileged uid of their own (one per worker)."""
    if sandbox.kind == "bubblewrap" and os.geteuid() == 0:
        return 60000 + os.getpid() % 5000
    return None


def _tasks_of(uid: int) -> int:
    """Threads and processes whose real uid is ``uid``: what RLIMIT_NPROC counts."""
    count = 0
    for status in Path("/proc").glob("[0-9]*/status"):
        try:
            fields = dict(line.split(":", 1) for line in status.read_text().splitlines() if ":" in line)
        except OSError:
            continue
        if int(fields.get("Uid", "-1").split()[0]) == uid:
            count += int(fields.get("Threads", "1"))
    return count


def kernel_rlimits(rubric: NotebookRubric, uid: int | None) -> dict[str, int]:
    """The kernel's rlimits. RLIMIT_NPROC counts every task of the kernel's real uid, so a kernel that
    keeps the grader's uid gets the budget on top of what that user already runs."""
    limits = rubric.limits.rlimits()
    if uid is None and os.geteuid() != 0:
        limits["processes"] += _tasks_of(os.getuid())
    return limits


def _chown_tree(root: Path, uid: int) -> None:
    for folder, _, files in os.walk(root):
        os.chown(folder, uid, uid)
        for name in files:
            os.lchown(Path(folder, name), uid, uid)


def prepare_kernel(sandbox: Sandbox, rubric: NotebookRubric, submission: Path, data: Path,
                   root: Path) -> tuple[KernelLaunch, list[str]]:
    """The folders of one kernel under ``root``: a private copy of ``submission`` with the course ``data``
    and a connection folder, owned by the kernel's uid; returns the launch and notes on what was left out."""
    work, conn = root / "work", root / "conn"
    conn.mkdir(parents=True)
    notes = [f"{n.path}: {n.reason}" for n in prepare_workspace(submission, data, work)]
    uid = _kernel_uid(sandbox)
    if uid is not None:
        _chown_tree(work, uid)
        _chown_tree(conn, uid)
    return KernelLaunch(work, conn, rubric.forbidden_imports, kernel_rlimits(rubric, uid), uid), notes


#: A notebook that ran is graded; one whose run was stopped keeps the reason.
_STATUS_OF = {Outcome.RAN: Status.GRADED, Outcome.TIMEOUT: Status.TIMEOUT, Outcome.CRASHED: Status.CRASHED}


def grade_notebook(ctx: GradingContext, student: str, folder: Path, notebook: str) -> NotebookResult:
    """Grade one notebook of one student; never raises for anything the student did."""
    rubric = ctx.rubrics[notebook]
    oracle = ctx.oracle(notebook)
    path = folder / f"{notebook}.ipynb"
    try:
        nb = read_notebook(path, folder, ctx.loader_limits)
    except SubmissionError as exc:
        return _zero(rubric, exc.status, str(exc), oracle)
    violations = find_forbidden_imports(nb, rubric.forbidden_imports)
    if violations:
        return _zero(rubric, Status.FORBIDDEN, " ".join(v.message() for v in violations), oracle)
    cases = ctx.cases(student, rubric)
    tmp = Path(tempfile.mkdtemp(prefix="kinegrade-"))
    try:
        launch, notes = prepare_kernel(ctx.sandbox, rubric, folder, ctx.layout.data, tmp)
        execution = run_notebook(nb, rubric, cases, ctx.sandbox, launch)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    if execution.truncated:
        notes.append(f"output over the limit of {rubric.limits.output_bytes_per_cell // 1024} KiB per cell or "
                     f"{rubric.limits.output_bytes // 1024} KiB in all was cut off")
    functions, pictures = judge_outputs(rubric, cases, execution.outputs, oracle)
    status = _STATUS_OF[execution.outcome]
    cell_errors = tuple({"cell": e.index, "ename": e.ename, "evalue": e.evalue, "traceback": e.traceback}
                        for e in execution.cell_errors)
    return NotebookResult(notebook, status, round(sum(f.score for f in functions), 4), rubric.max_score,
                          execution.message, tuple(functions), cell_errors, tuple(notes), round(execution.seconds, 3),
                          tuple(pictures))


def judge_outputs(rubric: NotebookRubric, cases: dict[str, list[Case]], outputs: dict[str, list],
                  oracle: Oracle, *, pictures: bool = True) -> tuple[list[FunctionResult], list[tuple[str, str]]]:
    """Every function's result from its outputs (as the harness returns them), and pictures of failures."""
    functions, drawn = [], []
    for function in rubric.functions:
        function_cases = cases[function.name]
        expected = oracle.expected(function, function_cases)
        received = outputs[function.name]
        scored = score_function(function, function_cases, expected, received, oracle.signature(function.name), diagnose,
                                rubric.hidden_feedback)
        functions.append(scored)
        picture = picture_of_failure(function, function_cases, expected, received, scored) if pictures else None
        if picture:
            drawn.append((function.name, picture))
    return functions, drawn


def grade_in_process(ctx: GradingContext, student: str, functions: dict[str, Callable[..., Any]],
                     notebook: str, only: tuple[str, ...] = ()) -> list[FunctionResult]:
    """Judge trusted functions (a master's, a mutant's, the kit's test functions) on ``student``'s cases,
    called in this process instead of a sandboxed kernel; a missing function fails like a student's.
    ``only`` names the graded functions to judge (default: all)."""
    rubric = ctx.rubrics[notebook]
    cases = ctx.cases(student, rubric)  # all of them: the random draws of one function follow the others'
    if only:
        rubric = replace(rubric, functions=tuple(f for f in rubric.functions if f.name in only))
    outputs = {}
    for f in rubric.functions:
        function = functions.get(f.name)
        outputs[f.name] = (call_in_process(function, cases[f.name], f.timeout) if callable(function) else
                           [Missing(f"the notebook does not define a function named {f.name}")] * len(cases[f.name]))
    return judge_outputs(rubric, cases, outputs, ctx.oracle(notebook), pictures=False)[0]


def picture_of_failure(rubric: FunctionRubric, cases: list[Case], expected: list, received: list,
                       scored: FunctionResult) -> str | None:
    """A picture of the first failed case that has a well-formed answer: frames or a skeleton."""
    from .reports import pictures

    for case, exp, got, result in zip(cases, expected, received, scored.cases):
        if result.passed:
            continue
        title = f"{rubric.name}: {case.label}"
        try:
            if rubric.compare == "rotation" and np.shape(got) == (3, 3) and np.all(np.isfinite(got)):
                return pictures.frames_png(np.asarray(exp), np.asarray(got), title)
            if rubric.compare == "fk_tree" and isinstance(got, tuple) and len(got) == 2:
                positions = np.asarray(got[1], dtype=float)
                if positions.shape == np.shape(exp[1]) and np.all(np.isfinite(positions)):
                    parents = [j["parent"] for j in case.args[0]["joints"]]
                    return pictures.skeleton_png(parents, np.asarray(exp[1]), positions, title)
            if rubric.compare == "fk_chain" and isinstance(got, tuple) and len(got) == 2:
                positions = np.asarray(got[0], dtype=float)
                if positions.shape == np.shape(exp[0]) and np.all(np.isfinite(positions)):
                    parents = list(range(-1, len(positions) - 1))
                    return pictures.skeleton_png(parents, np.asarray(exp[0]), positions, title)
        except (TypeError, ValueError):
            continue
    return None


def grade_student(ctx: GradingContext, student: str, folder: Path) -> StudentResult:
    """Grade every notebook of one student folder."""
    started = time.monotonic()
    notebooks = tuple(grade_notebook(ctx, student, folder, name) for name in ctx.notebooks)
    expected = {f"{n}.ipynb" for n in NOTEBOOKS}
    extra = tuple(f"{p.name} is not part of the course and was not graded (expected "
                  f"{', '.join(sorted(expected))})" for p in sorted(folder.glob("*.ipynb")) if p.name not in expected)
    return StudentResult(student, notebooks, ctx.seed_label, ctx.sandbox.kind, submission_hash(folder, ctx.notebooks),
                         ctx.fingerprint, round(time.monotonic() - started, 3), extra)
