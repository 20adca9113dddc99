"""Cell time limits count the kernel's CPU seconds, so a busy machine changes no verdict: a cell that
computes within its limit passes however slow the machine is, an endless loop is interrupted at its
CPU limit and the notebook goes on, and a cell that waits is stopped by the wall-clock limit."""
from __future__ import annotations

import dataclasses
import multiprocessing
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import nbformat
import psutil
import pytest
from helpers import cgroups_unusable
from hypothesis import given, settings
from hypothesis import strategies as st

from grader.engine.cpu import (
    NOTEBOOK,
    REQUEST,
    CpuAccount,
    CpuMeter,
    Leftovers,
    StallMeter,
    kill_all,
    process_tree,
    thread_waits,
    tree_cpu_seconds,
)
from grader.engine.execute import WAIT_FACTOR, Outcome, run_notebook
from grader.engine.kernel import prepare_kernel
from grader.model.cases import Case

# A child that burns CPU in a grandchild and in itself, then reports the CPU time each measured of
# itself (the operating system's own figures, independent of psutil), then waits to be killed.
FAMILY = r'''
import subprocess, sys, time
burn = "import time\nwhile time.process_time() < {each}: pass\nprint(time.process_time())"
grandchild = subprocess.run([sys.executable, "-c", burn], capture_output=True, text=True)
while time.process_time() < {each}:
    pass
print(float(grandchild.stdout) + time.process_time(), flush=True)
time.sleep(60)
'''


def test_tree_cpu_seconds_counts_the_process_and_the_children_it_reaped():
    child = subprocess.Popen([sys.executable, "-c", FAMILY.format(each=0.4)], stdout=subprocess.PIPE, text=True)
    try:
        own_figures = float(child.stdout.readline())
        measured = tree_cpu_seconds(child.pid)
        assert own_figures >= 0.8
        # the interpreters' start-up CPU comes on top of what each measured of itself
        assert own_figures - 0.05 <= measured <= own_figures + 1.0  # the kernel counts in 10 ms ticks
    finally:
        child.kill()
        child.wait()
    assert tree_cpu_seconds(child.pid) == 0.0  # gone


def test_the_meter_starts_at_zero_and_never_decreases():
    child = subprocess.Popen([sys.executable, "-c", FAMILY.format(each=0.2)], stdout=subprocess.PIPE, text=True)
    try:
        meter = CpuMeter(child.pid)
        readings = [meter.used()]
        child.stdout.readline()
        readings += [meter.used() for _ in range(5)]
        assert readings[0] < 0.2 and readings == sorted(readings) and readings[-1] >= 0.3
    finally:
        child.kill()
        child.wait()


# A child that starts a grandchild in a session of its own (out of its process group), says its pid, waits.
DETACHING = ("import subprocess, sys, time\n"
             "child = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(600)'], start_new_session=True)\n"
             "print(child.pid, flush=True)\n"
             "time.sleep(600)")


def _dead(process: psutil.Process) -> bool:
    try:
        return process.status() == psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return True


def test_the_tree_listed_before_its_root_dies_is_killed_with_a_child_in_a_session_of_its_own():
    parent = subprocess.Popen([sys.executable, "-c", DETACHING], stdout=subprocess.PIPE, text=True)
    grandchild = int(parent.stdout.readline())
    tree = process_tree(parent.pid)
    try:
        assert [p.pid for p in tree] == [parent.pid, grandchild]
        parent.kill()
        parent.wait()
        assert process_tree(parent.pid) == []  # the orphan is out of the tree once its parent is dead
        assert not _dead(tree[1])
        kill_all(tree)
        psutil.wait_procs(tree[1:], timeout=30)
        assert _dead(tree[1])
    finally:
        kill_all(tree)  # whatever an assertion left running


def _burn(seconds: float) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        pass


def run(tmp_path, layout, rubrics, sandbox, source, *, cell_timeout, function_timeout=30.0):
    rubric = rubrics["02_quaternions"]
    functions = tuple(dataclasses.replace(f, timeout=function_timeout) if f.name == "quat_norm" else f
                      for f in rubric.functions)
    rubric = dataclasses.replace(rubric, cell_timeout=cell_timeout, functions=functions)
    (tmp_path / "student").mkdir(parents=True)
    launch, _ = prepare_kernel(sandbox, rubric, tmp_path / "student", layout.data, tmp_path / "run")
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(s) for s in source])
    return run_notebook(nb, rubric, {"quat_norm": [Case("x", ([3.0, 4.0, 0.0, 0.0],))]},
                        sandbox, launch)


INTERRUPTED = r"code cell 1 \(`while True:`\) ran past 2 s of CPU time and was interrupted \(an endless loop\?\)"
QUAT_NORM = "import numpy as np\ndef quat_norm(q):\n    return float(np.linalg.norm(q))"
# One CPU-second of work, measured by the kernel process itself.
ONE_CPU_SECOND = "import time\nstart = time.process_time()\nwhile time.process_time() - start < 1.0:\n    pass"


@pytest.mark.slow
def test_an_endless_loop_is_interrupted_at_its_cpu_limit_and_the_notebook_goes_on(tmp_path, layout, rubrics,
                                                                                   sandbox):
    execution = run(tmp_path, layout, rubrics, sandbox, ["while True:\n    pass", QUAT_NORM], cell_timeout=2)
    assert execution.outcome is Outcome.RAN
    assert [float(v) for v in execution.outputs["quat_norm"]] == [5.0]
    (error,) = execution.cell_errors
    assert error.index == 0 and re.fullmatch(INTERRUPTED, error.evalue), error.evalue


@pytest.mark.slow
def test_a_waiting_cell_is_stopped_by_the_wall_clock_limit(tmp_path, layout, rubrics, sandbox):
    execution = run(tmp_path, layout, rubrics, sandbox, ["import time\ntime.sleep(10**6)", QUAT_NORM],
                    cell_timeout=1)
    assert execution.outcome is Outcome.RAN
    assert [float(v) for v in execution.outputs["quat_norm"]] == [5.0]
    (error,) = execution.cell_errors
    assert error.evalue.startswith(f"code cell 1 (`import time`) ran past {WAIT_FACTOR:g} s of wall-clock time and "
                                   f"was interrupted")


@pytest.mark.slow
def test_a_loaded_machine_changes_no_verdict(tmp_path, layout, rubrics, sandbox):
    """One CPU-second of work under a 2 s CPU limit, while twice as many busy processes as
    cores compete for the CPU: its wall time is several times its CPU time, and it still passes."""
    burners = [multiprocessing.Process(target=_burn, args=(120.0,), daemon=True)
               for _ in range(2 * (multiprocessing.cpu_count() or 1))]
    for burner in burners:
        burner.start()
    try:
        execution = run(tmp_path, layout, rubrics, sandbox, [ONE_CPU_SECOND, QUAT_NORM], cell_timeout=2)
    finally:
        for burner in burners:
            burner.terminate()
    assert execution.outcome is Outcome.RAN and execution.cell_errors == ()
    assert [float(v) for v in execution.outputs["quat_norm"]] == [5.0]


@pytest.mark.slow
def test_a_function_that_loops_on_its_cases_is_interrupted_and_the_kernel_goes_on(tmp_path, layout, rubrics,
                                                                                  sandbox):
    looping = "def quat_norm(q):\n    while True:\n        pass"
    execution = run(tmp_path, layout, rubrics, sandbox, [looping], cell_timeout=5, function_timeout=1.5)
    assert execution.outcome is Outcome.RAN
    (missing,) = execution.outputs["quat_norm"]
    assert re.fullmatch(r"quat_norm ran past (1.5 s of CPU|6 s of wall-clock) time on its test cases and was "
                        r"interrupted", missing.reason), missing.reason


@pytest.mark.slow
def test_a_kernel_that_ignores_the_interrupt_ends_its_notebook_after_the_grace(tmp_path, layout, rubrics, sandbox):
    stubborn = "import signal\nsignal.signal(signal.SIGINT, signal.SIG_IGN)\nwhile True:\n    pass"
    execution = run(tmp_path, layout, rubrics, sandbox, [stubborn, QUAT_NORM], cell_timeout=1)
    assert execution.outcome is Outcome.TIMEOUT and "did not answer the interrupt" in execution.message
    (missing,) = execution.outputs["quat_norm"]
    assert "not tested" in missing.reason


# --- every CPU second is charged: to the request it ran in or before, and to the notebook -----------------


class Readings:
    """A meter read from a list: each call returns the next reading."""

    def __init__(self, *values: float) -> None:
        self.values = list(values)

    def __call__(self) -> float:
        return self.values.pop(0)


def test_cpu_used_between_two_requests_counts_against_the_second():
    # started at 10 s; a request settles at 11 s; 1.5 s run between requests, then 0.4 s in the next one
    account = CpuAccount(Readings(10.0, 11.0, 12.5, 12.9), budget=100)
    account.settle()
    assert account.left(2.0) == pytest.approx((0.5, REQUEST))  # 2 - (12.5 - 11)
    assert account.left(2.0) == pytest.approx((0.1, REQUEST))


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.floats(0, 5), st.booleans()), min_size=1, max_size=30), st.floats(0.1, 10),
       st.floats(1, 50))
def test_every_cpu_second_is_charged_to_a_request_and_to_the_notebook(steps, limit, budget):
    """Whatever the kernel uses, in requests or between them: a request's time left is its limit less what was
    used since the request before it ended, the notebook's its budget less everything, and the nearer bound is
    the one named."""
    used, readings, settled = 0.0, [0.0], 0.0
    for spent, _ in steps:
        used += spent
        readings.append(used)
    account = CpuAccount(Readings(*readings), budget)
    for k, (_, settles) in enumerate(steps):
        now = readings[k + 1]
        if settles:
            account.settle()
            settled = now
            continue
        left, bound = account.left(limit)
        assert left == pytest.approx(min(limit - (now - settled), budget - now))
        assert bound == (NOTEBOOK if budget - now <= limit - (now - settled) else REQUEST)


SESSIONS = ("import os, subprocess, sys, time\n"
            "kids = [subprocess.Popen([sys.executable, '-c', 'while True: pass'], start_new_session=True) for _ in range(3)]\n"
            "print(' '.join(str(k.pid) for k in kids), flush=True)\n"
            "time.sleep(600)")


def _alive(pid: int) -> bool:
    try:
        return psutil.Process(pid).status() != psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return False


def test_leftovers_are_the_processes_a_tree_started_after_it_was_noted():
    parent = subprocess.Popen([sys.executable, "-c", "import sys\nsys.stdin.readline()\n" + SESSIONS],
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        leftovers = Leftovers(parent.pid)  # the parent alone: its own
        parent.stdin.write("go\n")
        parent.stdin.flush()
        kids = [int(pid) for pid in parent.stdout.readline().split()]
        assert leftovers.stop() == 3
        psutil.wait_procs([psutil.Process(pid) for pid in kids if _alive(pid)], timeout=30)
        assert not any(map(_alive, kids)) and _alive(parent.pid)
        assert leftovers.stop() == 0  # killed, not yet reaped: not running, not counted again
    finally:
        kill_all(process_tree(parent.pid))
        parent.wait()


def _grading_run(tmp_path, layout, rubrics, sandbox, source, *, cgroups, cell_timeout=5, cpus=None):
    """``source`` run as a notebook the way grading runs it: in a kernel cgroup where ``cgroups`` says so (with
    a CPU quota of ``cpus``, the rubric's by default)."""
    from grader.engine.cgroup import SANDBOX_TASKS, kernel_cgroup

    rubric = dataclasses.replace(rubrics["02_quaternions"], cell_timeout=cell_timeout)
    if cpus is not None:
        rubric = dataclasses.replace(rubric, limits=dataclasses.replace(rubric.limits, cpus=cpus))
    if cgroups and sandbox.cgroups is None:
        cgroups_unusable(sandbox.cgroup_reason)
    (tmp_path / "student").mkdir(parents=True)
    limits = rubric.limits
    with kernel_cgroup(sandbox.cgroups if cgroups else None, limits.memory_mb * 2**20, limits.processes + SANDBOX_TASKS,
                       limits.cpus) as cgroup:
        launch, _ = prepare_kernel(sandbox, rubric, tmp_path / "student", layout.data, tmp_path / "run", cgroup)
        nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(s) for s in source])
        return run_notebook(nb, rubric, {"quat_norm": [Case("x", ([3.0, 4.0, 0.0, 0.0],))]}, sandbox, launch)


# A cell that starts busy processes every way a kernel can (a child, a child in a session of its own, a
# grandchild whose parent exited, so that it is nobody's child in the kernel), then ends.
LEAVE_BUSY = '''
import os, subprocess, sys
busy = [sys.executable, "-c", "while True: pass"]
child = subprocess.Popen(busy)
session = subprocess.Popen(busy, start_new_session=True)
r, w = os.pipe()
if os.fork() == 0:
    os.setsid()
    if os.fork() == 0:
        os.execv(sys.executable, busy)
    os._exit(0)
os.wait()
'''
# The next cell: what still runs of them (the kernel's children by their Popen; every busy process in the
# sandbox's PID namespace by its command line, the orphan included)
STILL_RUNNING = """
import time
time.sleep(0.5)
def busy():
    found = 0
    for d in os.listdir("/proc"):
        try:
            found += d.isdigit() and open(f"/proc/{d}/cmdline").read().endswith("while True: pass\\x00")
        except OSError:
            pass
    return found
raise RuntimeError(f"running: {[p.poll() for p in (child, session)]} {busy()}")
"""
# Work done inside a cell, in processes that end with it: no note.
WITHIN_THE_CELL = ("import os, subprocess, sys\nsubprocess.run([sys.executable, '-c', 'print(1)'], check=True)\n"
                   "pid = os.fork()\nif pid == 0:\n    os._exit(0)\nos.waitpid(pid, 0)")


@pytest.mark.slow
@pytest.mark.parametrize("cgroups", [True, False], ids=["cgroup", "process tree"])
def test_processes_a_cell_leaves_running_are_stopped_when_it_ends_with_a_note(tmp_path, layout, rubrics, sandbox,
                                                                              cgroups):
    if sandbox.kind != "bubblewrap":  # outside a PID namespace an orphan leaves the kernel's tree for good
        pytest.skip(f"needs bubblewrap: {sandbox.reason}")
    execution = _grading_run(tmp_path, layout, rubrics, sandbox,
                             [WITHIN_THE_CELL, LEAVE_BUSY, STILL_RUNNING, QUAT_NORM], cgroups=cgroups)
    assert execution.outcome is Outcome.RAN
    assert [float(v) for v in execution.outputs["quat_norm"]] == [5.0]
    (error,) = execution.cell_errors
    assert error.index == 2 and error.evalue == "running: [-9, -9] 0", error.evalue
    assert execution.stopped == ("code cell 2 (`import os, subprocess, sys`) left 3 processes running when it ended; "
                                 "they were stopped (a cell's processes end with the cell)",)


@pytest.mark.slow
def test_a_cell_that_leaves_busy_processes_is_charged_for_them_until_they_are_stopped(tmp_path, layout, rubrics,
                                                                                   sandbox):
    """Busy processes started by a cell that then sleeps count against that cell's CPU limit (the cgroup counts
    them however they left the kernel's tree): it is interrupted, they are stopped, and the next cells run
    at their own cost."""
    burn_and_sleep = ("import os\nfor _ in range(4):\n    if os.fork() == 0:\n        os.setsid()\n"
                      "        while True:\n            pass\nimport time\ntime.sleep(600)")
    execution = _grading_run(tmp_path, layout, rubrics, sandbox, [burn_and_sleep, ONE_CPU_SECOND, QUAT_NORM],
                             cgroups=True, cell_timeout=3)
    assert execution.outcome is Outcome.RAN
    assert [float(v) for v in execution.outputs["quat_norm"]] == [5.0]
    (error,) = execution.cell_errors  # the cell of one CPU second is within its 3 s: nothing left burns beside it
    assert error.index == 0 and error.evalue == ("code cell 1 (`import os`) ran past 3 s of CPU time and was "
                                                 "interrupted (an endless loop?)"), error.evalue
    assert execution.stopped and execution.stopped[0].startswith("code cell 1 (`import os`) left 4 processes running")


@pytest.mark.slow
def test_a_kernel_starved_of_cpu_reaches_its_cpu_limit_not_the_wall_clock(tmp_path, layout, rubrics, sandbox):
    """A tenth of a CPU (its cgroup's quota: a machine ten times busier than the kernel has room for): an endless
    loop needs ten times its 1 s CPU limit in wall-clock time, past its 4 s wall-clock limit, and is still
    stopped by the CPU limit, as on an idle machine; a cell that sleeps is still stopped by the wall clock."""
    if sandbox.cgroups is None or not sandbox.cgroups.has_cpu:
        cgroups_unusable(sandbox.cgroup_reason or "no cpu controller")
    execution = _grading_run(tmp_path, layout, rubrics, sandbox, ["while True:\n    pass", "import time\ntime.sleep(60)",
                             QUAT_NORM], cgroups=True, cell_timeout=1, cpus=0.1)
    assert execution.outcome is Outcome.RAN
    assert [float(v) for v in execution.outputs["quat_norm"]] == [5.0]
    assert [e.evalue for e in execution.cell_errors] == [
        "code cell 1 (`while True:`) ran past 1 s of CPU time and was interrupted (an endless loop?)",
        f"code cell 2 (`import time`) ran past {WAIT_FACTOR:g} s of wall-clock time and was interrupted (waiting for "
        "something?)"]


def _pinned_burner() -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", "import os\nos.sched_setaffinity(0, {0})\nwhile True: pass"])


@pytest.mark.skipif(not hasattr(os, "sched_setaffinity") or not Path("/proc/self/schedstat").exists(),
                    reason="thread waits are read from Linux's /proc")
def test_thread_waits_are_the_time_a_process_waited_for_a_cpu():
    """Two busy processes on one CPU: each waits for it about half the time, never more than the time that passed;
    a process that sleeps waits for none."""
    sleeper = subprocess.Popen([sys.executable, "-c", "import time\ntime.sleep(60)"])
    burners = [_pinned_burner(), _pinned_burner()]
    try:
        time.sleep(0.5)
        began, before = time.monotonic(), thread_waits([b.pid for b in burners] + [sleeper.pid])
        meter = StallMeter(lambda: thread_waits([burners[0].pid]))
        time.sleep(2.0)
        after, passed = thread_waits([b.pid for b in burners] + [sleeper.pid]), time.monotonic() - began
        assert 0.5 < meter.seconds() <= passed
        for burner in burners:
            assert 0.5e9 < after[burner.pid] - before[burner.pid] <= passed * 1e9
        assert after[sleeper.pid] - before[sleeper.pid] < 0.1e9
    finally:
        for p in [sleeper, *burners]:
            p.kill()
            p.wait()


def test_the_stall_meter_is_the_longest_wait_of_one_thread_and_never_decreases():
    readings = iter([{1: 5_000_000_000, 2: 0}, {1: 6_000_000_000, 2: 2_500_000_000}, {1: 6_500_000_000},
                     {1: 6_500_000_000, 3: 4_000_000_000}, {}])
    meter = StallMeter(lambda: next(readings))
    assert meter.seconds() == 2.5  # thread 2's wait, not the sum of both, not thread 1's wait before the start
    assert meter.seconds() == 2.5  # thread 2 ended: the longest wait so far stays
    assert meter.seconds() == 4.0  # a thread started after the meter counts from zero
    assert meter.seconds() == 4.0  # nothing readable (not Linux): still never less
    assert thread_waits([-1]) == {} and thread_waits([1], proc=Path("/nonexistent")) == {}


def test_the_notebooks_deadline_gives_back_the_time_its_kernel_waited_for_a_cpu(rubrics):
    """Past the deadline on the wall clock, a notebook whose kernel waited 5 s for a CPU has them left."""
    from grader.engine.execute import _Run

    run = _Run(None, rubrics["02_quaternions"], {}, time.monotonic() - 3.0, nbformat.v4.new_notebook(), {})
    assert run.stalled() == 0.0 and run.time_left() < -2.9  # not measured (no kernel yet): the wall clock alone
    waits = iter([{7: 0}, {7: 5_000_000_000}])
    run.stall = StallMeter(lambda: next(waits))
    assert 1.9 < run.time_left() <= 2.0


def test_a_kernel_cgroups_count_is_never_below_its_trees_times(sandbox):
    """The meter reads a kernel cgroup's count alone: it holds every process of the tree (and the children
    the tree's times miss), so it is never below what the tree's times say, reaped children included."""
    from grader.engine.cgroup import kernel_cgroup

    if sandbox.cgroups is None:
        cgroups_unusable(sandbox.cgroup_reason)
    with kernel_cgroup(sandbox.cgroups, 256 * 2**20, 64, 1.0) as cgroup:
        assert cgroup is not None
        child = subprocess.Popen(cgroup.wrap([sys.executable, "-c", FAMILY.format(each=0.2)]), stdout=subprocess.PIPE,
                                 text=True)
        try:
            meter = CpuMeter(child.pid, cgroup.cpu_seconds)
            child.stdout.readline()  # the family burned its CPU seconds, the children reaped
            tree = tree_cpu_seconds(child.pid)
            counted = cgroup.cpu_seconds()
            assert counted is not None and counted >= tree >= 0.3
            assert meter.used() >= 0.3
        finally:
            child.kill()
            child.wait()
