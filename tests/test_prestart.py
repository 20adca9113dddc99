"""Kernels started ahead (grader/engine/runner.py): while a student's notebook runs, the kernel of the next one
starts in its own sandbox and cgroup; the next run uses that very kernel, and a kernel started ahead is stopped,
its folder and cgroup removed, on every path: taken and run, not taken (the next notebook does not run), failed
to start, and the grader stopped."""
from __future__ import annotations

import asyncio
import dataclasses
import os
import shutil
import threading
from pathlib import Path

import nbformat
import psutil
import pytest
from helpers import ada_copy, cgroups_unusable

from grader.course.registry import load_course
from grader.engine import execute, runner
from grader.engine.runner import run_in_kernel
from grader.grade import GradingContext, GradingOptions, grade_student
from grader.model.status import Status

pytestmark = [pytest.mark.slow, pytest.mark.sandbox]

TWO = ("01_rotations", "02_quaternions")
THIRD = "03_forward_kinematics"


@pytest.fixture
def boxed(sandbox):
    if sandbox.kind != "bubblewrap":
        if os.environ.get("KINEGRADE_REQUIRE_SANDBOX"):
            pytest.fail(f"KINEGRADE_REQUIRE_SANDBOX is set but bubblewrap is unusable: {sandbox.reason}")
        pytest.skip(f"bubblewrap is unusable here: {sandbox.reason}")
    if sandbox.cgroups is None:
        cgroups_unusable(sandbox.cgroup_reason)
    return sandbox


@pytest.fixture
def ctx(layout, boxed):
    return GradingContext(load_course(layout), GradingOptions(layout, boxed, seed="ahead")).restricted(TWO)


@pytest.fixture
def student(tmp_path, layout):
    return ada_copy(tmp_path, layout, TWO)


class Watch:
    """What the runner did: every kernel started ahead, and what each run was handed, seen while it was alive."""

    def __init__(self, monkeypatch) -> None:
        self.ahead: list[tuple[execute.SandboxedKernelManager, int]] = []
        self.runs: list[dict] = []
        self.fail_start = False
        start, run = runner.start_kernel, runner.run_notebook

        async def start_kernel(sandbox, launch, rubric):
            if self.fail_start:
                raise RuntimeError("injected: the kernel started ahead did not start")
            km = await start(sandbox, launch, rubric)
            self.ahead.append((km, execute.kernel_pid(km)))
            return km

        def run_notebook(nb, rubric, cases, sandbox, launch, codecs, boundary, *, started=None, alongside=None):
            seen = {"started": started, "launch": launch}
            if started is not None:
                pid = execute.kernel_pid(started)
                # the kernel's interpreter, below bubblewrap (which stays outside the sandbox's PID namespace)
                (kernel,) = [p for p in psutil.Process(pid).children(recursive=True)
                             if Path(p.cmdline()[0]).name.startswith("python")]
                seen.update(pid=pid, alive=_running(kernel.pid), own_launch=started.launch is launch,
                            pid_namespace=_pid_namespace(kernel.pid) != _pid_namespace("self"),
                            in_cgroup={pid, kernel.pid} <= set(launch.cgroup.tasks()))
            seen["files"] = {path.name for path in launch.workdir.iterdir()}
            self.runs.append(seen)
            return run(nb, rubric, cases, sandbox, launch, codecs, boundary, started=started, alongside=alongside)

        monkeypatch.setattr(runner, "start_kernel", start_kernel)
        monkeypatch.setattr(runner, "run_notebook", run_notebook)

    def all_gone(self) -> None:
        """Every kernel started ahead is dead, its folders and cgroup removed, and nothing is kept for later."""
        for km, pid in self.ahead:
            assert not _running(pid), pid
            assert not km.launch.workdir.exists()
            assert all(not folder.exists() for folder in km.launch.cgroup.folders)
        assert not execute._LIVE
        assert run_in_kernel._ready is None and run_in_kernel._next is None


def _pid_namespace(pid: int | str) -> Path:
    return Path(f"/proc/{pid}/ns/pid").readlink()


def _running(pid: int) -> bool:
    try:
        return psutil.Process(pid).status() != psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return False


def test_the_next_notebook_runs_in_the_kernel_started_ahead_inside_its_sandbox_and_cgroup(ctx, student, monkeypatch):
    watch = Watch(monkeypatch)
    result = grade_student(ctx, "ada", student)
    assert all(nb.status is Status.GRADED and nb.score >= nb.max_score for nb in result.notebooks)  # bonus on top
    first, second = watch.runs
    # the first notebook's kernel started once its scan passed, the second's during the first run: the very kernels
    assert len(watch.ahead) == 2 and [run["started"] for run in watch.runs] == [km for km, _ in watch.ahead]
    for run in watch.runs:
        assert run["alive"] and run["own_launch"]
        assert run["pid_namespace"] and run["in_cgroup"]
    assert second["launch"].workdir.parent != first["launch"].workdir.parent  # a folder of its own
    if os.geteuid() == 0:  # the two kernels were alive together: never as the same uid (one process limit)
        assert None is not first["launch"].config.uid != second["launch"].config.uid is not None
    watch.all_gone()


def test_a_kernel_started_for_a_notebook_that_does_not_run_is_stopped(ctx, student, monkeypatch, layout):
    nb = nbformat.read(student / "02_quaternions.ipynb", 4)
    nb.cells.append(nbformat.v4.new_code_cell("import scipy.spatial.transform"))  # refused before any kernel
    nbformat.write(nb, student / "02_quaternions.ipynb")
    shutil.copy(layout.examples / "ada_complete" / f"{THIRD}.ipynb", student)
    watch = Watch(monkeypatch)
    result = grade_student(ctx.restricted((*TWO, THIRD)), "ada", student)
    first, refused, third = result.notebooks
    assert first.status is third.status is Status.GRADED and third.score >= third.max_score
    assert refused.status is not Status.GRADED and "scipy" in refused.message
    # the kernel started for the refused notebook was not the third one's: that one started once its scan passed
    assert len(watch.runs) == 2 and len(watch.ahead) == 3 and watch.runs[1]["started"] is watch.ahead[2][0]
    watch.all_gone()


def test_a_kernel_that_fails_to_start_ahead_is_started_again_by_its_run(ctx, student, monkeypatch):
    watch = Watch(monkeypatch)
    watch.fail_start = True
    result = grade_student(ctx, "ada", student)
    assert all(nb.status is Status.GRADED and nb.score >= nb.max_score for nb in result.notebooks)  # bonus on top
    assert [run["started"] for run in watch.runs] == [None, None]
    watch.all_gone()


def test_a_stopped_grader_stops_the_kernel_started_ahead(ctx, student, monkeypatch):
    watch = Watch(monkeypatch)
    harness = execute._Run.harness

    async def stopped_once_the_next_kernel_is_up(self):
        while len(watch.ahead) < 2:  # the next kernel's start runs beside this notebook
            await asyncio.sleep(0.05)
        raise KeyboardInterrupt  # as Ctrl-C (or SIGTERM, Terminated) arrives while the notebook runs

    monkeypatch.setattr(execute._Run, "harness", stopped_once_the_next_kernel_is_up)
    with pytest.raises(KeyboardInterrupt):
        grade_student(ctx, "ada", student)
    monkeypatch.setattr(execute._Run, "harness", harness)
    assert len(watch.runs) == 1 and len(watch.ahead) == 2
    watch.all_gone()


def test_a_run_stopped_before_it_begins_stops_the_kernel_it_was_handed(ctx, student, monkeypatch):
    """Ctrl-C (or SIGTERM) arriving as the second notebook's run is handed the kernel started ahead, before
    the run takes its first step (so its own ``finally`` never runs): that kernel is stopped all the same."""
    watch = Watch(monkeypatch)
    watched = runner.run_notebook
    calls = []

    def interrupted_before_it_begins(nb, rubric, cases, sandbox, launch, codecs, boundary, *, started=None,
                                     alongside=None):
        calls.append(started)
        if len(calls) == 1:
            return watched(nb, rubric, cases, sandbox, launch, codecs, boundary, started=started, alongside=alongside)
        assert started is not None and started in execute._LIVE  # alive, and the run's to stop
        raise KeyboardInterrupt

    monkeypatch.setattr(runner, "run_notebook", interrupted_before_it_begins)
    with pytest.raises(KeyboardInterrupt):
        grade_student(ctx, "ada", student)
    assert len(watch.runs) == 1 and len(watch.ahead) == 2
    watch.all_gone()


def test_a_kernel_started_ahead_is_not_used_when_the_submission_changed_after_its_copy(ctx, student, monkeypatch):
    """The files a kernel started ahead got are the submission's as they were then: a file changed (here one
    added) before the next notebook runs means that kernel is stopped and the run starts one with the files now."""
    watch = Watch(monkeypatch)
    harness = execute._Run.harness

    async def changed_once_the_next_kernel_is_up(self):
        while len(watch.ahead) < 2:  # the next kernel is up: its workspace was copied
            await asyncio.sleep(0.05)
        if not (student / "notes.txt").exists():
            (student / "notes.txt").write_text("written after the copy")
        await harness(self)

    monkeypatch.setattr(execute._Run, "harness", changed_once_the_next_kernel_is_up)
    result = grade_student(ctx, "ada", student)
    assert all(nb.status is Status.GRADED and nb.score >= nb.max_score for nb in result.notebooks)  # bonus on top
    first, second = watch.runs
    assert len(watch.ahead) == 2 and second["started"] is None  # not the stale kernel: a fresh one
    assert "notes.txt" not in first["files"] and "notes.txt" in second["files"]
    watch.all_gone()


def test_the_running_notebooks_watchdog_fires_while_the_next_kernel_is_prepared(layout, boxed, student, monkeypatch):
    """The start ahead's blocking preparation (files, cgroup) does not hold up the running notebook: here it
    waits until the running notebook's CPU watchdog has interrupted an endless cell, which it could never do
    if it ran on the run's event loop."""
    ctx = GradingContext(load_course(layout), GradingOptions(layout, boxed, seed="ahead", cell_timeout=3)
                         ).restricted(TWO)
    nb = nbformat.read(student / "01_rotations.ipynb", 4)
    nb.cells.append(nbformat.v4.new_code_cell("while True:\n    pass"))
    nbformat.write(nb, student / "01_rotations.ipynb")
    watch = Watch(monkeypatch)
    fired, waited = threading.Event(), []
    prepare, interrupt = runner.prepare_kernel, execute._Run._send_interrupt

    def prepared_once_the_watchdog_fired(*args):
        if args[6:] == (1,):  # the start ahead beside the first run (the other uid slot); the first's own has 0
            waited.append(fired.wait(120))  # a bound on the failure only: the old code waits it out, then fails
        return prepare(*args)

    def interrupted(self):
        fired.set()
        interrupt(self)

    monkeypatch.setattr(runner, "prepare_kernel", prepared_once_the_watchdog_fired)
    monkeypatch.setattr(execute._Run, "_send_interrupt", interrupted)
    result = grade_student(ctx, "ada", student)
    assert waited == [True]
    first, second = result.notebooks
    assert first.status is Status.GRADED and second.status is Status.GRADED and second.score >= second.max_score
    assert watch.runs[1]["started"] is watch.ahead[1][0]
    watch.all_gone()


def test_a_kernel_started_for_a_notebook_whose_grading_fails_before_its_run_is_stopped(ctx, student, monkeypatch):
    """The kernel starts once the notebook passed its scan; when making its cases then fails (the grader's
    fault), no run takes it: it is stopped, and the next notebook is graded as usual."""
    watch = Watch(monkeypatch)
    cases = GradingContext.cases

    def broken_for_the_first(self, who, rubric):
        if rubric.notebook == TWO[0]:
            raise RuntimeError("injected: the cases could not be made")
        return cases(self, who, rubric)

    monkeypatch.setattr(GradingContext, "cases", broken_for_the_first)
    first, second = grade_student(ctx, "ada", student).notebooks
    assert first.status is Status.ERROR and second.status is Status.GRADED
    assert len(watch.runs) == 1 and len(watch.ahead) == 2 and watch.runs[0]["started"] is watch.ahead[1][0]
    watch.all_gone()


def test_the_runner_pickles_as_this_processs_own_and_carries_no_kernel(ctx):
    import pickle

    assert pickle.loads(pickle.dumps(run_in_kernel)) is run_in_kernel
    assert pickle.loads(pickle.dumps(dataclasses.replace(ctx.options))).runner is run_in_kernel
