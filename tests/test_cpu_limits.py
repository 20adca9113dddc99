"""Cell time limits count the kernel's CPU seconds, so a busy machine changes no verdict: a cell that
computes within its limit passes however slow the machine is, an endless loop is interrupted at its
CPU limit and the notebook goes on, and a cell that waits is stopped by the wall-clock limit."""
from __future__ import annotations

import dataclasses
import multiprocessing
import re
import subprocess
import sys
import time

import nbformat
import psutil
import pytest

from grader.engine.cpu import CpuMeter, kill_all, process_tree, tree_cpu_seconds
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


INTERRUPTED = r"code cell 1 \(`while True:`\) ran past (2 s of CPU|8 s of wall-clock) time and was interrupted \(.*\)"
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
    # on a very busy machine the wall-clock limit may come first: interrupted either way, the same verdict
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
