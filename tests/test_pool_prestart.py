"""Kernels started ahead in a batch's workers (grader/workers.py): each worker reserves the task it will likely
take next and starts its kernel while the current one runs; a kernel started for a task that another worker took,
or that does not run, is stopped; no worker idles while a reserved task waits."""
from __future__ import annotations

import functools
import json
import os
import shutil
import time
from pathlib import Path

import nbformat
import psutil
import pytest
from helpers import ada_copy
from hypothesis import given, settings
from hypothesis import strategies as st

from grader import workers
from grader.course.registry import load_course
from grader.grade import GradingContext, GradingOptions
from grader.model.status import Status
from grader.workers import Task, claim, grade_in_workers, reserve, take_reserved

NOTEBOOKS = ("01_rotations", "02_quaternions", "03_forward_kinematics")


@settings(max_examples=200, deadline=None)
@given(st.integers(1, 12), st.integers(1, 4), st.lists(st.integers(0, 3), max_size=80))
def test_every_task_is_taken_once_and_a_reserved_one_by_its_worker_or_a_worker_with_nothing_else(tasks, pool, steps):
    """Workers (``pool`` of them) step in any order: each takes a task, reserves its next, and goes on with it
    unless another took it. Every task is taken exactly once, none is left while a worker is free, and a
    reserved task is taken by another worker only when no free one is left."""
    states = [workers._FREE] * tasks
    current: list[int | None] = [None] * pool
    reserved: list[int | None] = [None] * pool
    taken: list[int] = []
    started = [False] * pool

    def step(w: int) -> None:
        if not started[w]:
            started[w], current[w] = True, claim(states)
        elif current[w] is not None:  # its task is done: the reserved one next, or any other
            mine = reserved[w]
            if mine is not None and take_reserved(states, mine):
                current[w] = mine
            else:
                free_before = [i for i, s in enumerate(states) if s == workers._FREE]
                current[w] = claim(states)
                if current[w] is not None and current[w] not in free_before:  # stolen: nothing else was free
                    assert not free_before
        else:
            return
        reserved[w] = None
        if current[w] is not None:
            taken.append(current[w])
            reserved[w] = reserve(states, pool - 1)

    for w in steps:
        step(w % pool)
    for _ in range(2 * tasks + 2):  # every worker runs to the end
        for w in range(pool):
            step(w)
    assert sorted(taken) == list(range(tasks))
    assert all(s == workers._TAKEN for s in states)


def record_kernels(log: str, wait_for: str | None = None) -> None:
    """In a worker: append to ``log`` every kernel started ahead (its pid) and every run (the notebook, the
    pid of the kernel it was handed, if any); with ``wait_for`` (a notebook), its grading ends only once
    another notebook's grading has begun after it (a stand-in for a long notebook)."""
    import grader.grade
    from grader.engine import execute, runner

    start, run, grade = runner.start_kernel, runner.run_notebook, grader.grade.grade_notebook
    grading = [""]  # the notebook being graded in this worker

    def write(**record) -> None:
        with Path(log).open("a") as f:
            f.write(json.dumps({"worker": os.getpid(), **record}) + "\n")

    async def start_kernel(sandbox, launch, rubric):
        km = await start(sandbox, launch, rubric)
        write(ahead=execute.kernel_pid(km), notebook=rubric.notebook, workdir=str(launch.workdir))
        return km

    def run_notebook(nb, rubric, cases, sandbox, launch, codecs, boundary, *, started=None, alongside=None):
        write(run=grading[0], handed=execute.kernel_pid(started) if started is not None else None)
        return run(nb, rubric, cases, sandbox, launch, codecs, boundary, started=started, alongside=alongside)

    def grade_notebook(ctx, student, folder, notebook):
        write(begins=notebook)
        grading[0] = notebook
        result = grade(ctx, student, folder, notebook)
        if notebook == wait_for:
            for _ in range(1200):  # bounded: a failure shows as the assertions below, not as a hang
                if sum(1 for r in _records(log) if "begins" in r) >= 3:
                    break
                time.sleep(0.1)
        return result

    runner.start_kernel, runner.run_notebook, grader.grade.grade_notebook = start_kernel, run_notebook, grade_notebook


def _records(log: str | Path) -> list[dict]:
    path = Path(log)
    return [json.loads(line) for line in path.read_text().splitlines()] if path.exists() else []


def _running(pid: int) -> bool:
    try:
        return psutil.Process(pid).status() != psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return False


@pytest.fixture
def boxed(sandbox):
    if sandbox.kind != "bubblewrap" or sandbox.cgroups is None:
        if os.environ.get("KINEGRADE_REQUIRE_SANDBOX"):
            pytest.fail(f"KINEGRADE_REQUIRE_SANDBOX is set but the sandbox is unusable: {sandbox.reason}")
        pytest.skip(f"bubblewrap with cgroups is unusable here: {sandbox.reason or sandbox.cgroup_reason}")
    return sandbox


def _batch(layout, boxed, folder: Path, notebooks: tuple[str, ...], jobs: int, setup) -> dict[str, object]:
    ctx = GradingContext(load_course(layout), GradingOptions(layout, boxed, seed="pool-ahead")).restricted(notebooks)
    tasks = [Task(str(i), "ada", folder, name) for i, name in enumerate(notebooks)]
    results: dict[str, object] = {}
    grade_in_workers(ctx, tasks, jobs, lambda task, result, _: results.__setitem__(task.notebook, result), setup)
    return results


def _all_gone(records: list[dict]) -> None:
    for record in records:
        if "ahead" in record:
            assert not _running(record["ahead"]), record
            assert not Path(record["workdir"]).exists(), record


@pytest.fixture
def student(tmp_path, layout):
    return ada_copy(tmp_path, layout, NOTEBOOKS)


@pytest.mark.slow
@pytest.mark.sandbox
def test_a_worker_runs_its_next_notebook_in_the_kernel_it_started_ahead(layout, boxed, student, tmp_path):
    log = tmp_path / "kernels.jsonl"
    results = _batch(layout, boxed, student, NOTEBOOKS, 1, functools.partial(record_kernels, str(log)))
    assert all(r.status is Status.GRADED and r.score >= r.max_score for r in results.values())  # bonus on top
    records = _records(log)
    runs = [r for r in records if "run" in r]
    ahead = [r["ahead"] for r in records if "ahead" in r]
    assert [r["run"] for r in runs] == list(NOTEBOOKS)
    # the first notebook's kernel started once its scan passed, each next one during the run before: the very kernels
    assert [r["handed"] for r in runs] == ahead and None not in ahead
    _all_gone(records)


@pytest.mark.slow
@pytest.mark.sandbox
def test_a_kernel_started_for_a_notebook_that_does_not_run_is_stopped_in_a_worker(layout, boxed, student, tmp_path):
    nb = nbformat.read(student / "02_quaternions.ipynb", 4)
    nb.cells.append(nbformat.v4.new_code_cell("import scipy.spatial.transform"))  # refused before any kernel
    nbformat.write(nb, student / "02_quaternions.ipynb")
    log = tmp_path / "kernels.jsonl"
    results = _batch(layout, boxed, student, NOTEBOOKS, 1, functools.partial(record_kernels, str(log)))
    assert results["02_quaternions"].status is not Status.GRADED
    assert results["03_forward_kinematics"].status is Status.GRADED
    records = _records(log)
    runs = {r["run"]: r["handed"] for r in records if "run" in r}
    ahead = {r["notebook"]: r["ahead"] for r in records if "ahead" in r}
    # the first's once its scan passed, the refused one's beside the first run (stopped), the third's after its scan
    assert set(ahead) == set(NOTEBOOKS)
    assert runs == {"01_rotations": ahead["01_rotations"], "03_forward_kinematics": ahead["03_forward_kinematics"]}
    _all_gone(records)


@pytest.mark.slow
@pytest.mark.sandbox
def test_a_reserved_notebook_another_worker_took_has_its_kernel_started_ahead_stopped(layout, boxed, student,
                                                                                     tmp_path):
    """Two workers, three notebooks: the worker of the first reserves the third and starts its kernel; the first
    lasts until the other worker, with nothing else left, took the third. That kernel is stopped unused."""
    log = tmp_path / "kernels.jsonl"
    setup = functools.partial(record_kernels, str(log), wait_for=NOTEBOOKS[0])
    results = _batch(layout, boxed, student, NOTEBOOKS, 2, setup)
    assert all(r.status is Status.GRADED and r.score >= r.max_score for r in results.values())
    records = _records(log)
    first = next(r["worker"] for r in records if r.get("begins") == NOTEBOOKS[0])
    third = next(r for r in records if r.get("run") == NOTEBOOKS[2])
    started = [(r["worker"], r["ahead"]) for r in records if r.get("notebook") == NOTEBOOKS[2]]
    assert third["worker"] != first  # taken by the other worker, in a kernel it started itself
    by_worker = dict(started)
    assert len(started) == 2 and set(by_worker) == {first, third["worker"]}  # one reserved, one taken over
    assert third["handed"] == by_worker[third["worker"]] != by_worker[first]  # the first worker's is not used
    _all_gone(records)



@pytest.mark.slow
@pytest.mark.sandbox
def test_check_starts_the_kernel_before_the_references_and_none_for_a_refused_notebook(layout, boxed, tmp_path,
                                                                                  monkeypatch, capsys):
    """``check`` starts its kernel once the notebook passed its scan, beside loading the references and the cases:
    the run uses that very kernel; a notebook refused by its scan (a forbidden import) starts none."""
    from grader.cli import main
    from grader.engine import execute, runner

    folder = tmp_path / "mine"
    folder.mkdir()
    shutil.copy(layout.examples / "ada_complete" / "01_rotations.ipynb", folder)
    shutil.copytree(layout.data, folder / "data")
    started, handed = [], []
    start, run = runner.start_kernel, runner.run_notebook

    async def start_kernel(sandbox, launch, rubric):
        km = await start(sandbox, launch, rubric)
        started.append((km, execute.kernel_pid(km), launch.workdir))
        return km

    def run_notebook(*args, started=None, **kwargs):
        handed.append(started)
        return run(*args, started=started, **kwargs)

    monkeypatch.setattr(runner, "start_kernel", start_kernel)
    monkeypatch.setattr(runner, "run_notebook", run_notebook)
    assert main(["check", str(folder / "01_rotations.ipynb")]) == 0
    assert len(started) == 1 and handed == [started[0][0]]
    nb = nbformat.read(folder / "01_rotations.ipynb", 4)
    nb.cells.append(nbformat.v4.new_code_cell("import scipy.spatial.transform"))
    nbformat.write(nb, folder / "01_rotations.ipynb")
    main(["check", str(folder / "01_rotations.ipynb")])
    assert "scipy" in capsys.readouterr().out
    assert len(started) == 1 and len(handed) == 1
    for _, pid, workdir in started:
        assert not _running(pid) and not workdir.exists()
    assert not execute._LIVE and runner.run_in_kernel._ready is None
