"""One student through the pipeline: load -> policy -> run in the sandbox -> judge -> results.

``GradingContext`` is the course and the run's ``GradingOptions`` (the sandbox choice, the seed, the
options of the result key), with a ``GradingCache`` of what each process loads once (rubrics, references,
robot models); ``grade_student`` is the whole path of one submission.
"""
from __future__ import annotations

import functools
import hashlib
import platform
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from importlib import metadata
from pathlib import Path
from typing import Any

import nbformat
import numpy as np

from .boundary import Boundary, Stage
from .cache import grader_fingerprint, master_code_hash, seed_fingerprint, submission_hash
from .course.cases import CASES_VERSION, case_seed, generate_cases
from .course.protocol import CaseContext
from .course.registry import Course, CourseModule, course_oracles
from .engine.execute import CellError, Outcome
from .engine.harness import call_in_process, missing_function
from .engine.policy import check_imports, import_policy
from .engine.runner import KernelRequest, NotebookRunner, Prestarting, run_in_kernel
from .engine.sandbox import Sandbox
from .errors import SubmissionError
from .judge.blank import is_blank
from .judge.compare import comparison
from .judge.diagnose import diagnose, helper_failures
from .judge.oracle import PUBLIC_EXPECTED, LiveOracle, Oracle, StoredOracle
from .judge.pictures import picture_of_failure
from .judge.references import load_references
from .judge.score import score_function
from .kinematics.robots import RobotLibrary, missing_grading_stack
from .layout import Layout, find_notebook, stray_notebooks
from .model.cases import Case
from .model.key import KeyOptions, ResultKey
from .model.results import FunctionResult, NotebookResult, StudentResult
from .model.status import Status
from .notebooks import LoaderLimits, called_functions, cell_name, code_cells, defined_functions, read_notebook, student_frame
from .rubric import NotebookRubric

__all__ = ["GradingOptions", "GradingCache", "GradingContext", "grade_student", "grade_notebook", "notebook_outcome",
           "student_result", "DEFAULT_SEED",
           "judge_outputs", "error_notebook", "grade_in_process", "kernel_ahead"]

#: Used when neither KINEGRADE_SECRET nor --seed is given: hidden cases are then predictable.
DEFAULT_SEED = "kinegrade-public-default"


@dataclass(frozen=True)
class GradingOptions:
    """How a run grades, as given on the command line: where the kit is, the sandbox, the seed and the
    options the result key records; ``only`` restricts grading to some of the course's notebooks."""

    layout: Layout
    sandbox: Sandbox
    seed: str = DEFAULT_SEED
    public_only: bool = False
    cell_timeout: float | None = None
    only: tuple[str, ...] | None = None
    #: The submission attempt (Gradescope's submission id): re-draws the random cases on every attempt.
    attempt: str = ""
    #: Every rubric's ``hidden_feedback`` replaced by this (an autograder zip's setting); None: each rubric's own.
    hidden_feedback: str | None = None
    #: What runs a notebook (:mod:`grader.engine.runner`): a fresh sandboxed kernel; only tests hand another.
    runner: NotebookRunner = run_in_kernel
    #: Draw the pictures of failed cases that feedback.html shows; check, which prints text, draws none.
    pictures: bool = True


class GradingCache:
    """What one process computes once for a context and reuses for every student: the rubrics with the
    options' timeout applied, the oracles, the kit's fingerprint, the robot models. It never travels: a
    worker process unpickles an empty one and fills it itself."""

    def __init__(self) -> None:
        self.rubrics: dict[str, NotebookRubric] | None = None
        self.oracles: dict[str, Oracle] = {}
        self.fingerprint: str | None = None
        self.masters: dict[str, str] = {}
        self.robots: RobotLibrary | None = None

    def __reduce__(self) -> tuple[type[GradingCache], tuple[()]]:
        return GradingCache, ()


@dataclass(frozen=True)
class GradingContext:
    """The course (built once with :func:`~grader.course.registry.load_course`) and the options of a run,
    with the cache each process keeps of what they imply. A context made with other options (``with_options``,
    or ``dataclasses.replace``) starts with an empty cache; only :meth:`restricted` shares it."""

    course: Course
    options: GradingOptions
    _cache: GradingCache = field(init=False, repr=False, compare=False, default_factory=GradingCache)

    def with_options(self, **changes: Any) -> GradingContext:
        """This course graded with some options changed."""
        return GradingContext(self.course, replace(self.options, **changes))

    def restricted(self, only: tuple[str, ...] | None) -> GradingContext:
        """This context grading only the notebooks ``only`` (all of the course's when None); nothing the
        cache holds depends on ``only``, so it is shared."""
        if only is None:
            return self
        narrowed = GradingContext(self.course, replace(self.options, only=only))
        object.__setattr__(narrowed, "_cache", self._cache)
        return narrowed

    @property
    def notebooks(self) -> tuple[str, ...]:
        """The notebooks graded: ``only``, else every notebook of the course."""
        return self.options.only if self.options.only is not None else self.course.names

    @property
    def rubrics(self) -> dict[str, NotebookRubric]:
        """The course's rubrics by notebook, with ``cell_timeout`` and ``hidden_feedback`` applied when given."""
        if self._cache.rubrics is None:
            rubrics = {n.name: n.rubric for n in self.course.notebooks}
            if self.options.cell_timeout is not None:
                rubrics = {k: replace(r, cell_timeout=self.options.cell_timeout) for k, r in rubrics.items()}
            if self.options.hidden_feedback is not None:
                rubrics = {k: replace(r, hidden_feedback=self.options.hidden_feedback) for k, r in rubrics.items()}
            self._cache.rubrics = rubrics
        return self._cache.rubrics

    @property
    def robots(self) -> RobotLibrary:
        """The robot models, loaded once per process (the course data's trees where Pinocchio is missing)."""
        if self._cache.robots is None:
            self._cache.robots = RobotLibrary(shipped=self.options.layout.data)
        return self._cache.robots

    def oracle(self, notebook: str) -> Oracle:
        """The master's references with the course module's oracles; for public cases without solutions/ (or
        without the grading extra), the stored outputs."""
        if notebook not in self._cache.oracles:
            layout = self.options.layout
            live = layout.solution(notebook).exists() and not missing_grading_stack()
            if live or not self.options.public_only:
                refs = load_references(layout, self.rubrics[notebook])
                self._cache.oracles[notebook] = LiveOracle(refs, course_oracles(self.course.module(notebook),
                                                                                CaseContext(self.robots, layout.data)))
            else:
                self._cache.oracles[notebook] = StoredOracle.load(layout.data / PUBLIC_EXPECTED, notebook)
        return self._cache.oracles[notebook]

    @property
    def fingerprint(self) -> str:
        if self._cache.fingerprint is None:
            self._cache.fingerprint = grader_fingerprint(self.options.layout, self.course)
        return self._cache.fingerprint

    @property
    def seed_fingerprint(self) -> str:
        """What result files say about the seed: a fingerprint, never the secret itself."""
        attempt = f", attempt {self.options.attempt}" if self.options.attempt else ""
        return seed_fingerprint(self.options.seed, DEFAULT_SEED) + attempt

    def key_options(self) -> KeyOptions:
        """The grading options of the result key: what, besides submission, seed and kit, decides a result."""
        env = self.options.sandbox.env
        return KeyOptions(
            public_only=self.options.public_only, cell_timeout=self.options.cell_timeout,
            sandbox=self.options.sandbox.kind, cases_version=CASES_VERSION, packages=package_versions(),
            # what the kernel may import decides grades too (a package added to it answers for a student)
            kernel_modules=hashlib.sha256("\n".join(sorted(env.modules if env else ())).encode()).hexdigest()[:12],
            rubrics={n: _rubric_hash(self.rubrics[n]) for n in self.notebooks},
            masters={n: self._master_hash(n) for n in self.notebooks})

    def _master_hash(self, notebook: str) -> str:
        if notebook not in self._cache.masters:
            self._cache.masters[notebook] = master_code_hash(self.options.layout.solution(notebook))
        return self._cache.masters[notebook]

    def key(self, submission_hash: str) -> ResultKey:
        """The key of the result this context makes of a submission with that hash."""
        return ResultKey(submission_hash, self.seed_fingerprint, self.key_options(), self.fingerprint)

    def cases(self, student: str, rubric: NotebookRubric) -> dict[str, list[Case]]:
        """Every function's cases, drawn in rubric order from one generator seeded for this student."""
        rng = np.random.default_rng(case_seed(self.options.seed, student, rubric.notebook, self.options.attempt))
        ctx = CaseContext(self.robots, self.options.layout.data)
        generators = self.course.module(rubric.notebook).cases
        return {f.name: generate_cases(generators[f.name], f.hidden, rng, ctx, public_only=self.options.public_only)
                for f in rubric.functions}


#: The packages whose versions decide a grade besides the kit's own code: what the kernel computes with
#: (the kernel environment is made at the grader's versions of these) and what judges it.
JUDGING_PACKAGES = ("numpy", "matplotlib", "ipykernel", "nbclient", "jupyter_client", "scipy", "pin",
                    "example-robot-data")


@functools.cache
def package_versions() -> dict[str, str]:
    """Python's and :data:`JUDGING_PACKAGES`' versions here ("" for one not installed, as in a student's
    light install): a result made with other versions is regraded."""
    found = {"python": platform.python_version()}
    for name in JUDGING_PACKAGES:
        try:
            found[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            found[name] = ""
    return found


def _rubric_hash(rubric: NotebookRubric) -> str:
    """A notebook's effective rubric (points, comparisons, tolerances, timeouts, limits) as a short hash."""
    return hashlib.sha256(repr(rubric).encode()).hexdigest()[:12]


def error_notebook(ctx: GradingContext, notebook: str, exc: BaseException) -> NotebookResult:
    """The outcome of a notebook on which the grader itself failed: status ``error``, the traceback kept."""
    try:
        max_score = ctx.rubrics[notebook].max_score
    except Exception:  # the rubric is what failed: the gradebook check then names it
        max_score = 0.0
    tb = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))
    message = (f"the grader failed on this notebook ({type(exc).__name__}: {str(exc)[:300]}); this is not the "
               f"student's fault, and grader-error.txt holds the details")
    return NotebookResult(notebook, Status.ERROR, 0.0, max_score, message, grader_error=tb)


def _zero(rubric: NotebookRubric, status: Status, message: str, oracle: Oracle, **extra: Any) -> NotebookResult:

    functions = tuple(FunctionResult(f.name, 0.0, float(f.main_points + f.bonus_points), (), oracle.signature(f.name),
                                     bonus_max=float(f.bonus_points))
                      for f in rubric.functions)
    return NotebookResult(rubric.notebook, status, 0.0, rubric.max_score, message, functions, **extra)


#: What a blank notebook's feedback says (status ``blank``).
BLANK_MESSAGE = ("every graded function still raises NotImplementedError, as in the released notebook: nothing was "
                 "answered yet, 0 points")

#: A notebook that ran is graded (or blank); one whose run was stopped keeps the reason.
_STATUS_OF = {Outcome.RAN: Status.GRADED, Outcome.TIMEOUT: Status.TIMEOUT, Outcome.CRASHED: Status.CRASHED}


class _Stages:
    """Wall-clock seconds of each stage of grading one notebook, in order: where a worker's time goes
    (result.json keeps them as the notebook's ``stages``)."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}
        self._last = time.monotonic()

    def done(self, stage: str) -> None:
        now = time.monotonic()
        self.seconds[stage] = round(now - self._last, 3)
        self._last = now


def kernel_ahead(ctx: GradingContext, folder: Path, notebook: str) -> None:
    """Tell a runner that starts kernels ahead that the run after its next one is ``notebook`` of ``folder``
    (when it exists): it may start that kernel during its next run."""
    runner = ctx.options.runner
    if not isinstance(runner, Prestarting):
        return
    try:
        found, _ = find_notebook(folder, notebook, ctx.course.names)
    except Exception:  # a hint only: whatever is wrong with that notebook, its own grading says it
        return
    if found is not None:
        runner.ahead(KernelRequest(ctx.rubrics[notebook], ctx.options.sandbox, found.parent, ctx.options.layout.data))


def grade_notebook(ctx: GradingContext, student: str, folder: Path, notebook: str) -> NotebookResult:
    """Grade one notebook of one student; never raises for anything the student did."""
    stages = _Stages()
    rubric = ctx.rubrics[notebook]
    found, _ = find_notebook(folder, notebook, ctx.course.names)
    path = found or folder / f"{notebook}.ipynb"
    try:
        nb = read_notebook(path, folder, LoaderLimits.of(rubric.limits))
        check_imports(nb, import_policy(ctx.options.sandbox.env, rubric.forbidden_imports, path.parent,
                                        rubric.forbidden_names))
    except SubmissionError as exc:  # missing, invalid or forbidden: scored 0 with the reason
        return _zero(rubric, exc.status, str(exc), ctx.oracle(notebook))
    stages.done("read and scan")
    runner = ctx.options.runner
    if isinstance(runner, Prestarting):  # unless it started ahead, its kernel starts now, beside what follows
        runner.ahead(KernelRequest(rubric, ctx.options.sandbox, path.parent, ctx.options.layout.data), now=True)
    try:
        oracle = ctx.oracle(notebook)
        cases = ctx.cases(student, rubric)
    except BaseException:  # no run will take that kernel
        if isinstance(runner, Prestarting):
            runner.release()
        raise
    stages.done("cases")
    boundary = Boundary()  # one per notebook: the harness decodes in it, the judge judges in it
    execution, notes = ctx.options.runner(nb, rubric, cases, ctx.options.sandbox, path.parent,
                                          ctx.options.layout.data, ctx.course.module(notebook).codecs, boundary)
    stages.done("run")
    notes += execution.dropped + execution.stopped
    if execution.truncated:
        notes.append(f"output over the limit of {rubric.limits.output_bytes_per_cell // 1024} KiB per cell or "
                     f"{rubric.limits.output_bytes // 1024} KiB in all was cut off")
    functions, pictures = judge_outputs(rubric, cases, execution.outputs, oracle, ctx.course.module(notebook),
                                        pictures=ctx.options.pictures, notes=notes, boundary=boundary)
    notes += helper_failures((source for _, source in code_cells(nb)), functions)
    stages.done("judge and pictures")
    status, message = _STATUS_OF[execution.outcome], execution.message
    if status is Status.GRADED and is_blank({f.name: execution.outputs[f.name] for f in rubric.functions}):
        status, message = Status.BLANK, BLANK_MESSAGE + (f"; {message}" if message else "")
    cell_errors = tuple(_cell_error(nb, rubric, e) for e in execution.cell_errors)
    return NotebookResult(notebook, status, round(sum(f.score for f in functions), 4), rubric.max_score,
                          message, tuple(functions), cell_errors, tuple(notes), round(execution.seconds, 3),
                          tuple(pictures), stages=stages.seconds)


def _cell_error(nb: nbformat.NotebookNode, rubric: NotebookRubric, error: CellError) -> dict:
    """A cell's exception as results keep it: where, the student's line (not a line inside a helper the
    notebook provides, such as its ``check``: the call of it), and the graded functions it may be about, most
    likely first: the one the line is in, those the line calls, those the cell calls."""
    graded = [f.name for f in rubric.functions]
    cells = dict(code_cells(nb))
    helpers = {name for source in cells.values() for name in defined_functions(source)
               if not set(defined_functions(source)) & set(graded)}
    line, function = student_frame(error.traceback, helpers)
    about = ([function] if function in graded else []) + called_functions(line, graded) + called_functions(
        cells.get(error.index, ""), graded)
    about = list(dict.fromkeys(about))
    return {"cell": error.index, "where": cell_name(nb, error.index), "line": line, "functions": about,
            "ename": error.ename, "evalue": error.evalue, "traceback": error.traceback}


def judge_outputs(rubric: NotebookRubric, cases: dict[str, list[Case]], outputs: dict[str, list],
                  oracle: Oracle, module: CourseModule, *, pictures: bool = True,
                  notes: list[str] | None = None, boundary: Boundary | None = None
                  ) -> tuple[list[FunctionResult], list[tuple[str, str, str]]]:
    """Every function's result from its outputs (as the harness returns them), and pictures of failures;
    misconceptions are named by the notebook's course ``module``. Everything done with the outputs runs in
    ``boundary`` (the one the harness decoded them in): a comparison that fails there fails its case, a
    misconception check or a picture is left out, and ``notes`` gets the boundary's notes."""
    notes = [] if notes is None else notes
    boundary = boundary or Boundary()
    functions, drawn = [], []
    diagnoser = functools.partial(diagnose, module)
    for function in rubric.functions:
        function_cases = cases[function.name]
        expected = oracle.expected(function, function_cases)
        received = outputs[function.name]
        scored = score_function(function, function_cases, expected, received, oracle.signature(function.name),
                                diagnoser, rubric.hidden_feedback, module.comparators, boundary)
        functions.append(scored)
        if not pictures:
            continue
        # the course module's picture of the function, else its comparison's; a picture is an aid: one that
        # cannot be drawn is left out (pictures are of public cases unless the rubric shows hidden ones in full)
        hook = module.pictures.get(function.name) or comparison(function.compare, module.comparators).picture
        picture = boundary.guard(Stage.PICTURE, function.name, True, functools.partial(
            picture_of_failure, function, function_cases, expected, received, scored, hook,
            hidden_too=rubric.hidden_feedback == "full"), lambda: None)
        if picture:
            drawn.append((function.name, *picture))
    notes += [note for note in boundary.notes() if note not in notes]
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
        codec = ctx.course.module(notebook).codecs.get(f.name, "numbers")
        outputs[f.name] = (call_in_process(function, cases[f.name], f.timeout, codec) if callable(function) else
                           [missing_function(f.name)] * len(cases[f.name]))
    return judge_outputs(rubric, cases, outputs, ctx.oracle(notebook), ctx.course.module(notebook), pictures=False)[0]


def notebook_outcome(ctx: GradingContext, student: str, folder: Path, notebook: str) -> NotebookResult:
    """One notebook behind its own boundary: whatever fails in its stages costs that notebook only."""
    try:
        return grade_notebook(ctx, student, folder, notebook)
    except Exception as exc:  # the per-notebook boundary: any failure becomes a recorded outcome
        return error_notebook(ctx, notebook, exc)


def grade_student(ctx: GradingContext, student: str, folder: Path, notes: tuple[str, ...] = ()) -> StudentResult:
    """Grade every notebook of one student folder; a notebook the grader fails on gets status ``error``.
    ``notes``: what was done to the folder before (a zip unpacked), said first among the student's notes."""
    started = time.monotonic()
    digest = submission_hash(folder, ctx.notebooks)
    runner = ctx.options.runner
    results = []
    try:  # each notebook's kernel starts while the one before runs (the runner's next run takes it)
        for name, then in zip(ctx.notebooks, (*ctx.notebooks[1:], None)):
            if then is not None:
                kernel_ahead(ctx, folder, then)
            results.append(notebook_outcome(ctx, student, folder, name))
    finally:  # a kernel started ahead for a notebook that did not run (invalid, forbidden imports) is stopped
        if isinstance(runner, Prestarting):
            runner.release()
    return student_result(ctx, student, folder, tuple(results), time.monotonic() - started, digest, notes)


def student_result(ctx: GradingContext, student: str, folder: Path, notebooks: tuple[NotebookResult, ...],
                   seconds: float, digest: str, notes: tuple[str, ...] = ()) -> StudentResult:
    """The result of a student whose ``notebooks`` (``ctx.notebooks``, in order) are graded, wherever
    they were: ``notes`` first, then what the folder holds beside them. ``seconds`` is the time spent grading
    them (summed over the workers that did); ``digest`` the submission's hash from before its grading began,
    so that a submission changed while it was graded is graded again by the next run, not kept."""
    found = {name: find_notebook(folder, name, ctx.course.names) for name in ctx.notebooks}
    extra = notes + tuple(note for _, note in found.values() if note)
    extra += tuple(stray_notebooks(folder, {path for path, _ in found.values() if path is not None},
                                   ctx.course.names))
    return StudentResult(student, notebooks, ctx.seed_fingerprint, ctx.options.sandbox.kind,
                         digest, ctx.fingerprint, round(seconds, 3), extra, ctx.key_options().to_json())
