"""Helpers shared by the tests."""
from __future__ import annotations

import contextlib
import fcntl
import io
import json
import os
import pickle
import shutil
import signal
import site
import sys
import time
import traceback
from collections.abc import Callable, Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any

import nbformat
from hypothesis import settings

from grader.boundary import Boundary
from grader.engine.execute import WAIT_FACTOR, CellError, Execution, Outcome
from grader.engine.harness import call_in_process, clean_traceback, missing_function
from grader.engine.kernel import prepare_workspace
from grader.engine.sandbox import Sandbox
from grader.model.cases import Case
from grader.notebooks import cell_name, code_cells
from grader.rubric import DEFAULT_RUBRICS, NotebookRubric, load_rubric
from grader.scratch import scratch_folder

#: How the shared ``graded_small_class`` fixture grades its class, as the shipped scripts do (the rubrics' own cell
#: time limit, no --timeout); a test that grades that class again with these arguments must get the same files.
EXAMPLES_SEED = "examples-test"
SMALL_CLASS_ARGS = ("--jobs", "2", "--seed", EXAMPLES_SEED)
#: The cell time limit (CPU seconds) ``graded_examples`` grades examples/submissions with: eve's endless loop runs to
#: it in every run, and no honest cell of the examples comes near it (the in-process runs stop cells at 5 s too).
#: Which limit stops the loop is no property of those tests; the rubrics' own limit is graded by ``make grade``
#: (tests/test_make_grade.py) and the limit's enforcement by tests/test_cpu_limits.py.
EXAMPLES_TIMEOUT = 5.0
#: How ``graded_examples`` grades examples/submissions; a test that grades the examples again with these arguments
#: must get the same files.
EXAMPLES_ARGS = (*SMALL_CLASS_ARGS, "--timeout", f"{EXAMPLES_TIMEOUT:g}")
#: The small example class (``small_class``, graded once as ``graded_small_class``): complete, untouched and
#: buggy, each with :data:`SMALL_CLASS_NOTEBOOKS` only (6 notebooks, the others not submitted), for the tests that
#: stop, kill or shard a batch. Their properties are the batch's (a stop or a kill lands while notebooks are in
#: flight; the rerun, the merge, the gradebook are whole), not any notebook's: three students so that a batch
#: stopped after its first result is stopped mid-batch at --jobs 2 too, two notebooks each so that a student's
#: result joins notebooks graded apart. Not the whole class (eve's endless loop alone costs 30 s of CPU a run),
#: nor 05 (its solvers take some 30 s of a complete student's 50 s in kernels). A student's result does not
#: depend on the class it is graded in (test_scheduling).
SMALL_CLASS = ("ada_complete", "ben_untouched", "carla_buggy")
SMALL_CLASS_NOTEBOOKS = ("01_rotations", "02_quaternions")


def small_class(examples: Path, folder: Path) -> Path:
    """``folder``: :data:`SMALL_CLASS` copied from the example class ``examples`` (their notebooks of
    :data:`SMALL_CLASS_NOTEBOOKS`), with their lines of its roster."""
    return class_copy(examples, folder, SMALL_CLASS)


def class_copy(examples: Path, folder: Path, students: Iterable[str] | None = None,
               notebooks: Iterable[str] = SMALL_CLASS_NOTEBOOKS) -> Path:
    """``folder``: the ``students`` of the class ``examples`` (default: all of them), each with those of
    ``notebooks`` they submitted, and their lines of its roster: a class whose batch (shards, merge, folders,
    gradebook) is the subject, without the notebooks that cost most to grade."""
    chosen, notebooks = sorted(students or (p.name for p in examples.iterdir() if p.is_dir())), tuple(notebooks)
    for student in chosen:
        (folder / student).mkdir(parents=True)
        for notebook in notebooks:
            if (examples / student / f"{notebook}.ipynb").is_file():
                shutil.copyfile(examples / student / f"{notebook}.ipynb", folder / student / f"{notebook}.ipynb")
    roster = (examples / "roster.csv").read_text().splitlines(keepends=True)
    (folder / "roster.csv").write_text("".join(roster[:1] + [row for row in roster[1:] if row.split(",")[0] in chosen
                                                              and row.split(",")[2] in notebooks]))
    return folder


#: How ``graded_examples_in_process`` grades them, with ``runner=run_in_process``: in this process (no
#: kernel, no worker), eve's endless loop stopped after 5 s of CPU time instead of the rubric's 30.
IN_PROCESS_ARGS = ("--seed", EXAMPLES_SEED, "--jobs", "1", "--timeout", "5", "--sandbox", "none")
#: The kit's course notebooks and graded functions (``notebook:function``), for parametrizing tests at
#: collection time: read from its rubric files without loading the course (that takes seconds; the
#: ``course`` fixture loads it once, when a test needs it, and tests/test_course.py checks these against it).
NOTEBOOKS = tuple(path.stem for path in sorted(DEFAULT_RUBRICS.glob("*.toml")))
GRADED = [f"{name}:{f.name}" for name in NOTEBOOKS for f in load_rubric(DEFAULT_RUBRICS / f"{name}.toml").functions]
#: What a complete submission scores: every notebook's maximum and every bonus point the rubrics offer.
FULL_MARKS = sum(r.max_score + r.bonus_max for r in (load_rubric(DEFAULT_RUBRICS / f"{name}.toml") for name in NOTEBOOKS))
#: The course's maximum without bonus points (a total's denominator), and its bonus points.
MAX_TOTAL = sum(load_rubric(DEFAULT_RUBRICS / f"{name}.toml").max_score for name in NOTEBOOKS)
BONUS = FULL_MARKS - MAX_TOTAL


#: Hypothesis profiles (registered in conftest.py, chosen by $HYPOTHESIS_PROFILE): ``ci``, the default of
#: ``make test`` and ``.ci/run``, draws the same examples on every run (the same commit gives the same
#: answer); ``deep`` (``make test-deep``) draws ten times as many, at random, and keeps what failed in
#: .hypothesis/ to replay. A failing example found there is pinned with ``@example`` on its test.
PROFILE = os.environ.get("HYPOTHESIS_PROFILE", "ci")
_EXAMPLES_FACTOR = {"ci": 1, "deep": 10}


def scaled(examples: int, **kwargs) -> settings:
    """A test's hypothesis settings: ``examples`` examples under the ``ci`` profile, more under ``deep``;
    ``kwargs`` are further settings (``suppress_health_check``, ...)."""
    return settings(max_examples=examples * _EXAMPLES_FACTOR.get(PROFILE, 1), **kwargs)


def rendered_text(markdown: str | Path) -> str:
    """What a reader sees of a Markdown page (a file or its text): rendered by a CommonMark renderer
    (markdown-it-py), its text with whitespace collapsed. Student text in the kit's Markdown is escaped;
    tests look for words the way people read them."""
    import html
    import re

    from markdown_it import MarkdownIt

    source = markdown.read_text() if isinstance(markdown, Path) else markdown
    page = MarkdownIt("commonmark").enable("table").render(source)
    code = re.sub(r"</?code>", "`", page)  # code keeps its backticks, as in the source
    return " ".join(html.unescape(re.sub(r"<[^>]+>", " ", code)).split())


def without_timing(result: str | Path | dict) -> dict:
    """A result.json (text, path or data) minus its wall-clock fields, the only ones that differ
    between two runs of the same grading."""
    if isinstance(result, Path):
        result = result.read_text()
    data = json.loads(result) if isinstance(result, str) else json.loads(json.dumps(result))
    data.pop("execution_time")
    data["extra_data"]["kinegrade"].pop("execution_time")
    for nb in data["extra_data"]["kinegrade"]["notebooks"]:
        nb.pop("seconds")
        nb.pop("stages", None)
    return data


def grader_site_packages() -> list[str]:
    """Every folder the grader's machine imports Python packages from: the grader's own ``sys.path`` (its
    environment, with what .pth files add, such as Pinocchio's cmeel prefix), the base interpreter's and the
    system's site-packages (where other copies of scipy and eigenpy are). The checkout itself is left out."""
    root = Path(__file__).resolve().parent.parent
    found = {*sys.path, *site.getsitepackages(), *site.getsitepackages([sys.base_prefix])}
    for prefix in ("/usr", "/usr/local", sys.base_prefix):
        found.update(str(p) for p in Path(prefix).glob("lib*/python3*/*-packages"))
    stdlib = Path(sys.base_prefix, "lib", f"python{sys.version_info[0]}.{sys.version_info[1]}").resolve()
    return sorted(p for p in found if p and Path(p).is_dir() and Path(p).resolve() not in (root, root / "tests", stdlib))


def cgroups_unusable(reason: str) -> None:
    """Skip a test that needs kernel cgroups, with ``reason``; fail it instead where they must work:
    KINEGRADE_REQUIRE_CGROUPS set, or CI as root on Linux (`.ci/run` runs where they do)."""
    import os

    import pytest

    required = os.environ.get("KINEGRADE_REQUIRE_CGROUPS") or (
        os.environ.get("CI") == "true" and sys.platform.startswith("linux") and os.geteuid() == 0)
    if required:
        pytest.fail(f"kernel cgroups are required here but unusable: {reason}")
    pytest.skip(f"kernel cgroups are unusable here: {reason}")


def nest(folder: Path, depth: int) -> Path:
    """``depth`` folders named ``d`` below ``folder`` (made relative to each other: no long paths)."""
    here = Path.cwd()
    os.chdir(folder)
    try:
        for _ in range(depth):
            Path("d").mkdir()
            os.chdir("d")
        Path("deep.txt").write_text("bottom")
    finally:
        os.chdir(here)
    return folder


#: Gradescope's results.json format (its autograder specification): the keys each level may have, and
#: the values an enumerated key takes.
GRADESCOPE_TOP = {"score": (int, float), "execution_time": (int, float), "output": str, "output_format": str,
                  "test_output_format": str, "test_name_format": str, "visibility": str, "stdout_visibility": str,
                  "extra_data": dict, "tests": list, "leaderboard": list}
GRADESCOPE_TEST = {"score": (int, float), "max_score": (int, float), "status": str, "name": str, "name_format": str,
                   "number": str, "output": str, "output_format": str, "tags": list, "visibility": str,
                   "extra_data": dict}
GRADESCOPE_FORMATS = {"text", "html", "simple_format", "md", "ansi"}
GRADESCOPE_VISIBILITY = {"visible", "hidden", "after_due_date", "after_published"}


def assert_gradescope_schema(data: dict) -> None:
    """``data`` is a results.json Gradescope accepts: strict JSON (no NaN), only its keys with their types,
    enumerated values from their lists, a score at the top, and tests that each have a name."""
    json.dumps(data, allow_nan=False)
    assert isinstance(data.get("score"), (int, float)) and not isinstance(data["score"], bool), data.get("score")
    for key, value in data.items():
        assert key in GRADESCOPE_TOP and isinstance(value, GRADESCOPE_TOP[key]), (key, value)
    for key in ("output_format", "test_output_format", "test_name_format"):
        assert data.get(key, "text") in GRADESCOPE_FORMATS, key
    assert data.get("visibility", "visible") in GRADESCOPE_VISIBILITY
    assert data.get("stdout_visibility", "visible") in GRADESCOPE_VISIBILITY
    for test in data.get("tests", []):
        assert isinstance(test, dict) and isinstance(test.get("name"), str) and test["name"], test
        for key, value in test.items():
            assert key in GRADESCOPE_TEST and isinstance(value, GRADESCOPE_TEST[key]), (key, value)
            assert not isinstance(value, bool), (key, value)
        assert test.get("status", "passed") in ("passed", "failed"), test
        assert test.get("visibility", "visible") in GRADESCOPE_VISIBILITY, test
        assert test.get("output_format", "text") in GRADESCOPE_FORMATS, test
        assert all(isinstance(tag, str) for tag in test.get("tags", [])), test
        assert ("max_score" in test) <= ("score" in test), test
class _CellTimeout(BaseException):
    """A cell of the in-process runner past its time limit (not an Exception: the cell cannot catch it)."""

    def __init__(self, clock: str) -> None:
        super().__init__(clock)
        self.clock = clock


@contextlib.contextmanager
def _time_limit(cpu_seconds: float) -> Iterator[None]:
    """A kernel's limits of one cell, in this process: ``cpu_seconds`` of its CPU time (ITIMER_PROF, so a busy
    machine changes nothing), and ``WAIT_FACTOR`` times as much wall-clock time for a cell that waits."""
    def expired(signum: int, _frame: object) -> None:
        raise _CellTimeout("wall" if signum == signal.SIGALRM else "cpu")
    previous = {sig: signal.signal(sig, expired) for sig in (signal.SIGPROF, signal.SIGALRM)}
    signal.setitimer(signal.ITIMER_PROF, cpu_seconds)
    signal.setitimer(signal.ITIMER_REAL, cpu_seconds * WAIT_FACTOR)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_PROF, 0)
        signal.setitimer(signal.ITIMER_REAL, 0)
        for sig, handler in previous.items():
            signal.signal(sig, handler)


@contextlib.contextmanager
def _inside(work: Path) -> Iterator[None]:
    """This process in ``work`` as a kernel would be: there as its working folder and first on the path, its
    prints kept from the test's output, and whatever it imported forgotten afterwards."""
    here, path, modules = Path.cwd(), list(sys.path), set(sys.modules)
    os.chdir(work)
    sys.path.insert(0, str(work))
    try:
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
            yield
    finally:
        os.chdir(here)
        sys.path[:] = path
        for name in set(sys.modules) - modules:
            del sys.modules[name]


def run_in_process(nb: nbformat.NotebookNode, rubric: NotebookRubric, cases: dict[str, list[Case]],
                   sandbox: Sandbox, folder: Path, data: Path, codecs: Mapping[str, str],
                   boundary: Boundary) -> tuple[Execution, list[str]]:
    """The runner seam's fake (``grader/engine/runner.py``; ``main(argv, runner=run_in_process)``,
    ``GradingOptions(runner=...)``): the notebook's code cells and then each graded function on its cases,
    run in this process, in a private copy of the submission with the course data, as a kernel would.

    Only for the kit's own notebooks (the examples, the masters, a test's edits of them) in tests whose
    subject is not the kernel: reports, result keys, shards, the command line, workflows. It starts no
    kernel and no process; a cell that raises is a cell error and the notebook goes on; a cell past the
    rubric's ``cell_timeout`` of CPU time (or ``WAIT_FACTOR`` times as much wall-clock time) is interrupted
    as a kernel's is. Outputs go through the same codec as a kernel's (``call_in_process``), so they are judged alike:
    tests/test_runner.py checks that the examples get the kernel's grades with it."""
    started = time.monotonic()
    namespace: dict[str, Any] = {"__name__": "__main__"}
    errors: list[CellError] = []
    with scratch_folder() as tmp:
        work = tmp / "work"
        notes = [f"{n.path}: {n.reason}" for n in prepare_workspace(folder, data, work)]
        with _inside(work):
            for index, source in code_cells(nb):
                try:
                    with _time_limit(rubric.cell_timeout):
                        exec(compile(source, f"<cell {index}>", "exec"), namespace)
                except _CellTimeout as stopped:  # worded as the kernel's run words it
                    limit = rubric.cell_timeout
                    past = (f"{limit:g} s of CPU time and was interrupted (an endless loop?)" if stopped.clock == "cpu" else
                            f"{limit * WAIT_FACTOR:g} s of wall-clock time and was interrupted (waiting for something?)")
                    errors.append(CellError(index, "TimeoutError", f"{cell_name(nb, index)} ran past {past}", ""))
                except Exception as exc:  # the cell's error, as a kernel reports it; the notebook goes on
                    errors.append(CellError(index, type(exc).__name__, str(exc)[:500],
                                            clean_traceback("".join(traceback.format_exception(exc)))[-2500:]))
            timeouts = {f.name: f.timeout for f in rubric.functions}
            outputs = {name: call_in_process(namespace[name], function_cases, timeouts[name], codecs.get(name, "numbers"))
                       if callable(namespace.get(name)) else [missing_function(name)] * len(function_cases)
                       for name, function_cases in cases.items()}
    return Execution(Outcome.RAN, "", outputs, tuple(errors), seconds=time.monotonic() - started), notes


def shared_folder(tmp_path_factory: Any, name: str) -> Path:
    """``name`` in the folder this run's test processes share (pytest-xdist's workers each have their own
    base temporary folder below it; a run without xdist has one process)."""
    base = tmp_path_factory.getbasetemp()
    return (base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base) / "shared" / name


def made_once(folder: Path, make: Callable[[Path], Any]) -> Any:
    """``make(folder)``'s value, made by the first of the test processes that asks (pytest-xdist runs
    several) and read back by the others: ``folder`` (below ``tmp_path_factory.getbasetemp().parent``, which
    they share) is made under a lock, and its value kept beside it. For what a session fixture grades:
    ``make`` must be a function of the code alone, the same in every process."""
    folder.parent.mkdir(parents=True, exist_ok=True)
    done = folder.with_name(folder.name + ".pickle")
    with folder.with_name(folder.name + ".lock").open("w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not done.exists():  # the first to ask, or the one after a process whose make failed
            if folder.exists():
                shutil.rmtree(folder)
            folder.mkdir()
            value = make(folder)
            done.write_bytes(pickle.dumps(value))
        return pickle.loads(done.read_bytes())


def ada_copy(tmp_path: Path, layout: Any, notebooks: Iterable[str]) -> Path:
    """``tmp_path/ada``: the complete example student's ``notebooks``, copied."""
    folder = tmp_path / "ada"
    folder.mkdir()
    for name in notebooks:
        shutil.copy(layout.examples / "ada_complete" / f"{name}.ipynb", folder)
    return folder


def kernel_mistakes() -> list[tuple[str, str, str, Any]]:
    """The mistakes of tests/mistakes.py graded in sandboxed kernels too (``graded_mistakes``): the first of each
    notebook. A notebook's grading judges every function of it, so that these show for every graded function
    that judging in process gives the kernel's verdicts; the other mistakes are graded in process only."""
    from mistakes import MISTAKES

    seen: set[str] = set()
    return [m for m in MISTAKES if m[1] not in seen and not seen.add(m[1])]  # type: ignore[func-returns-value]
