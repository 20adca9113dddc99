"""Shared fixtures: the kit's layout, the references loaded from the masters, robots, the sandbox."""
from __future__ import annotations

import compileall
import dataclasses
import os
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest
from fast_tier import pytest_runtest_makereport, pytest_runtest_protocol  # noqa: F401 (hooks: the fast tier's check)
from helpers import (
    EXAMPLES_ARGS,
    IN_PROCESS_ARGS,
    PROFILE,
    SMALL_CLASS_ARGS,
    made_once,
    run_in_process,
    shared_folder,
    small_class,
)
from hypothesis import settings
from mistakes import MISTAKES, MISTAKES_SEED, mistake_notebook

from grader.batch import Submission, grade_batch
from grader.cli import main
from grader.course.registry import Course, load_course
from grader.engine.kernel_env import find_kernel_env
from grader.engine.sandbox import Sandbox
from grader.grade import GradingContext, GradingOptions
from grader.judge.references import load_references
from grader.kinematics.robots import RobotLibrary
from grader.layout import Layout

ROOT = Path(__file__).resolve().parent.parent

# ci: the same examples on every run, no example database (a failure is reproduced by its test alone), no
# deadline (a shared runner's pauses are not failures). deep: random examples, kept in .hypothesis/.
settings.register_profile("ci", derandomize=True, database=None, deadline=None, print_blob=True)
settings.register_profile("deep", derandomize=False, deadline=None, print_blob=True)
settings.load_profile(PROFILE)


@pytest.hookimpl(trylast=True)  # after pytest-randomly's shuffle (make test-deep): its order within each part
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Under pytest-xdist, the tests marked ``slow`` first, each part in its order: ``--dist loadgroup`` hands
    out its groups (the largest first), then single tests in this order, so the thousand tests of a second or
    less fill the last minutes of every core instead of a kernel test that came last running alone."""
    if os.environ.get("PYTEST_XDIST_WORKER"):
        items.sort(key=lambda item: item.get_closest_marker("slow") is None)


def pytest_sessionstart(session: pytest.Session) -> None:
    """Where this run's processes write bytecode (``make test`` keeps it), the grader's is written now, before any
    test: the attack suite hashes the checkout's ``grader/`` (its ``__pycache__/`` too: a student's .pyc there
    would run in every later grade) before and after its batch, and a ``python -m grader`` of a test on the other
    core would otherwise write ``__main__``'s bytecode in the meantime."""
    if not sys.dont_write_bytecode and not hasattr(session.config, "workerinput"):
        compileall.compile_dir(ROOT / "grader", quiet=1)


#: Why each test's ``xdist_group`` mark was lost (filled under ``--dist loadgroup`` only).
_LOST_GROUP: dict[str, str] = {}


def pytest_collection_finish(session: pytest.Session) -> None:
    """Under ``--dist loadgroup``, note the tests whose ``xdist_group`` mark was lost, for
    :func:`pytest_runtest_setup` to fail: pytest-xdist 3.8 groups a test by appending ``@<group>`` to its node
    id, which pytest 9.2 ignores (pytest-xdist#1386). Lost, each group's tests are spread over the cores: a
    module fixture is made in every process, and tests that watch the machine's processes run side by side."""
    if not (os.environ.get("PYTEST_XDIST_WORKER") and session.config.getoption("loadgroup", False)):
        return
    for item in session.items:
        mark = item.get_closest_marker("xdist_group")
        if mark and "@" not in item.nodeid.rpartition("]")[2]:
            _LOST_GROUP[item.nodeid] = (
                f"pytest-xdist's --dist loadgroup lost this test's xdist_group({mark.args[0]!r}): this pytest "
                f"and pytest-xdist do not group tests (pytest-xdist#1386); install the versions pyproject.toml's "
                f"test extra names (make install)")


def pytest_runtest_setup(item: pytest.Item) -> None:
    if item.nodeid in _LOST_GROUP:
        pytest.fail(_LOST_GROUP[item.nodeid], pytrace=False)


@pytest.fixture(scope="session")
def layout() -> Layout:
    return Layout.discover(ROOT)


@pytest.fixture(scope="session")
def course(layout) -> Course:
    return load_course(layout)


@pytest.fixture(scope="session")
def generators(course):
    """Every graded function's case generator, from the course modules."""
    return {name: generator for n in course.notebooks for name, generator in n.module.cases.items()}


@pytest.fixture(scope="session")
def rubrics(course):
    """The course's rubrics by notebook name."""
    return {n.name: n.rubric for n in course.notebooks}


@pytest.fixture(scope="session")
def refs(layout, rubrics):
    """Every notebook's reference functions in one dict, by name; a name that two notebooks define (03's and
    05's ``global_to_local``) only as ``"<notebook>:<name>"``, for each of them."""
    merged: dict = {}
    seen: dict[str, int] = {}
    for notebook, rubric in rubrics.items():
        for name, function in load_references(layout, rubric).functions.items():
            merged[f"{notebook}:{name}"] = function
            seen[name] = seen.get(name, 0) + 1
            merged[name] = function
    return {name: f for name, f in merged.items() if seen.get(name, 1) == 1}


@pytest.fixture(scope="session")
def robots() -> RobotLibrary:
    return RobotLibrary()


@pytest.fixture(scope="session")
def sandbox() -> Sandbox:
    """Bubblewrap where it works, else plain kernels with the reason (tests that need it skip or fail); kernels
    run from the kernel environment (`make install` makes it), as in grading."""
    return dataclasses.replace(Sandbox.detect("auto", fallback=True), env=find_kernel_env())


@pytest.fixture(scope="session")
def no_sandbox() -> Sandbox:
    """What ``--sandbox none`` gives the command line: plain kernels from the kernel environment. With the
    in-process runner (``helpers.run_in_process``) nothing runs in a kernel; the key records it."""
    return dataclasses.replace(Sandbox.detect("none"), env=find_kernel_env())


@pytest.fixture(scope="session")
def sandbox_option(sandbox) -> list[str]:
    """`--sandbox` for tests that grade through the command line (which refuses to grade unsandboxed
    unless asked): bubblewrap where it works, else explicitly none, unless KINEGRADE_REQUIRE_SANDBOX."""
    if sandbox.kind == "bubblewrap":
        return ["--sandbox", "bubblewrap"]
    if os.environ.get("KINEGRADE_REQUIRE_SANDBOX"):
        pytest.fail(f"KINEGRADE_REQUIRE_SANDBOX is set but bubblewrap is unusable: {sandbox.reason}")
    return ["--sandbox", "none"]


@pytest.fixture(scope="session")
def graded_examples(tmp_path_factory, layout, sandbox_option) -> Path:
    """examples/submissions graded once per run (``kinegrade grade`` with ``EXAMPLES_ARGS``) in real kernels,
    shared by the integration tests, and by pytest-xdist's processes (``made_once``). Read it only: a test
    that writes there copies it first (``copy_of``)."""
    def grade(out: Path) -> Path:
        assert main(["grade", str(layout.examples), "--out", str(out), *EXAMPLES_ARGS, *sandbox_option]) == 0
        return out
    return made_once(shared_folder(tmp_path_factory, "graded-examples"), grade)


@pytest.fixture(scope="session")
def graded_small_class(tmp_path_factory, layout, sandbox_option) -> Path:
    """``helpers.small_class`` graded once per run like ``graded_examples`` (``SMALL_CLASS_ARGS``, real kernels):
    the undisturbed run that tests stopping or killing a batch of that class compare with (read it only)."""
    def grade(root: Path) -> Path:
        submissions = small_class(layout.examples, root / "submissions")
        assert main(["grade", str(submissions), "--out", str(root / "grades"), *SMALL_CLASS_ARGS, *sandbox_option]) == 0
        return root / "grades"
    return made_once(shared_folder(tmp_path_factory, "graded-small-class"), grade)


@pytest.fixture(scope="session")
def graded_examples_in_process(tmp_path_factory, layout) -> Path:
    """examples/submissions graded once per run like ``graded_examples`` but through the in-process runner
    (``run_in_process``, with ``IN_PROCESS_ARGS``), starting no kernel
    and no process: for the fast tier's tests of reports, keys and the command line. tests/test_runner.py
    checks that it gives the kernels' grades."""
    def grade(out: Path) -> Path:
        assert main(["grade", str(layout.examples), "--out", str(out), *IN_PROCESS_ARGS], runner=run_in_process) == 0
        return out
    return made_once(shared_folder(tmp_path_factory, "graded-examples-in-process"), grade)


@pytest.fixture(scope="session")
def graded_mistakes(tmp_path_factory, layout, sandbox, course) -> Path:
    """The mistake notebooks of ``helpers.kernel_mistakes()`` (one per notebook) graded once per run in sandboxed
    kernels, each student named after its mistake, with ``MISTAKES_SEED``: the grades folder (read it only)."""
    from helpers import kernel_mistakes

    def grade(root: Path) -> Path:
        submissions = mistake_submissions(layout, kernel_mistakes(), root / "submissions")
        ctx = GradingContext(course, GradingOptions(layout, sandbox, seed=MISTAKES_SEED))
        grade_batch(ctx, submissions, root / "grades", jobs=2)
        return root / "grades"
    return made_once(shared_folder(tmp_path_factory, "graded-mistakes"), grade)


@pytest.fixture
def copy_of(tmp_path):
    """A private copy of a folder (e.g. ``graded_examples``) that a test may change."""
    def copy(folder: Path) -> Path:
        return Path(shutil.copytree(folder, tmp_path / f"copy-of-{folder.name}", symlinks=True))
    return copy


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


@pytest.fixture
def make_student(tmp_path, layout):
    """Make SUBMISSIONS/<student>/ with notebooks copied from an example student, then edited."""
    def make(student: str, source: str = "ada_complete", notebooks=None, root: Path | None = None) -> Path:
        folder = (root or tmp_path / "submissions") / student
        folder.mkdir(parents=True, exist_ok=True)
        for path in sorted((layout.examples / source).glob("*.ipynb")):
            if notebooks is None or path.stem in notebooks:
                shutil.copyfile(path, folder / path.name)
        return folder
    return make


@pytest.fixture(scope="session")
def graded_mistakes_in_process(tmp_path_factory, layout, course) -> Path:
    """Every mistake notebook of tests/mistakes.py graded once per run like ``graded_mistakes``, but through the
    in-process runner (``run_in_process``, one process, no kernel): for test_diagnose, whose subject is the
    judging. test_fairness checks it against ``graded_mistakes`` (in kernels) on the mistakes graded in both."""
    def grade(root: Path) -> Path:
        submissions = mistake_submissions(layout, MISTAKES, root / "submissions")
        ctx = GradingContext(course, GradingOptions(layout, Sandbox.detect("none"), seed=MISTAKES_SEED,
                                                    runner=run_in_process))
        grade_batch(ctx, submissions, root / "grades", jobs=1)
        return root / "grades"
    return made_once(shared_folder(tmp_path_factory, "graded-mistakes-in-process"), grade)


def mistake_submissions(layout: Layout, mistakes: list, folder: Path) -> list[Submission]:
    """``folder/<mistake>/<notebook>.ipynb`` for each of ``mistakes`` (rows of tests/mistakes.py), as submissions
    of that notebook only."""
    submissions = []
    for mistake, notebook, _function, edit in mistakes:
        (folder / mistake).mkdir(parents=True)
        (folder / mistake / f"{notebook}.ipynb").write_text(mistake_notebook(layout.examples, notebook, edit))
        submissions.append(Submission(mistake, folder / mistake, only=(notebook,)))
    return submissions
