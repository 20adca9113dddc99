"""Each resource limit of the rubric bites in the kernel: memory, CPU seconds, file size, open files,
processes; and output beyond the caps is cut with a note."""
from __future__ import annotations

import dataclasses
import os

import nbformat
import pytest

from grader.engine.execute import Outcome, run_notebook
from grader.engine.kernel import prepare_kernel
from grader.model.cases import Case

pytestmark = pytest.mark.slow

PROBE = '''
import os, subprocess

def quat_norm(kind):
    """1.0 when the action succeeded, 0.0 when a limit stopped it."""
    try:
        if kind == "memory":
            block = bytearray(600 * 2**20)
        elif kind == "file":
            with open("big.bin", "wb") as f:
                f.write(b"x" * (3 * 2**20))
        elif kind == "files":
            handles = [open(os.devnull) for _ in range(200)]
        elif kind == "processes":
            children = [subprocess.Popen(["sleep", "5"]) for _ in range(40)]
            for child in children:
                child.kill()
        return 1.0
    except (MemoryError, OSError):
        return 0.0
'''


QUAT_NORM = "def quat_norm(q):\n    return 1.0"


def run(tmp_path, layout, rubrics, sandbox, source, cases, **limits):
    rubric = rubrics["02_quaternions"]
    rubric = dataclasses.replace(rubric, limits=dataclasses.replace(rubric.limits, **limits))
    (tmp_path / "student").mkdir(parents=True)
    launch, _ = prepare_kernel(sandbox, rubric, tmp_path / "student", layout.data, tmp_path / "run")
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(s) for s in source])
    return run_notebook(nb, rubric, {"quat_norm": cases}, sandbox, launch)


def test_memory_file_size_open_files_and_processes(tmp_path, layout, rubrics, sandbox):
    if os.geteuid() == 0 and sandbox.kind != "bubblewrap":
        pytest.skip("as root without bubblewrap the process limit cannot apply (root is exempt)")
    kinds = ["memory", "file", "files", "processes"]
    cases = [Case(k, (k,)) for k in kinds]
    limited = run(tmp_path / "a", layout, rubrics, sandbox, [PROBE], cases,
                  memory_mb=1024, file_size_mb=1, open_files=100, processes=30)
    assert limited.outcome is Outcome.RAN
    assert dict(zip(kinds, map(float, limited.outputs["quat_norm"]))) == dict.fromkeys(kinds, 0.0)
    roomy = run(tmp_path / "b", layout, rubrics, sandbox, [PROBE], cases,
                memory_mb=4096, file_size_mb=16, open_files=1024, processes=256)
    assert dict(zip(kinds, map(float, roomy.outputs["quat_norm"]))) == dict.fromkeys(kinds, 1.0)


def test_cpu_seconds_are_the_notebooks_budget_with_a_backstop_in_every_process(tmp_path, layout, rubrics, sandbox):
    """Three cells of 1.2 CPU seconds each, every one within its own limit: the third runs past the notebook's
    budget of 3 s, and the notebook is stopped. Each process's own rlimit is twice the budget."""
    rlimit = "import resource\nraise RuntimeError(f'rlimit {resource.getrlimit(resource.RLIMIT_CPU)}')"
    burn = "import time\nstart = time.process_time()\nwhile time.process_time() - start < 1.2:\n    pass"
    execution = run(tmp_path, layout, rubrics, sandbox, [rlimit, burn, burn, burn, QUAT_NORM], [Case("x", ("x",))],
                    cpu_seconds=3)
    assert execution.outcome is Outcome.TIMEOUT, execution.message
    assert execution.message == ("the notebook used up its CPU budget of 3 s (all the kernel's processes together) "
                                 "at code cell 4 (`import time`)")
    assert execution.cell_errors[0].evalue == "rlimit (6, 6)"
    (missing,) = execution.outputs["quat_norm"]
    assert "not tested" in missing.reason


def test_output_caps_per_cell_and_in_all(tmp_path, layout, rubrics, sandbox):
    """A notebook that floods its output is still graded: the caps cut the student's cells, never the harness."""
    source = ["print('a' * 5000)", "for i in range(50):\n    print('b' * 1000)", "print('c' * 100)",
              "def quat_norm(q):\n    return 2.0 * len(q)"]
    execution = run(tmp_path, layout, rubrics, sandbox, source, [Case("x", ("four",))],
                    output_bytes_per_cell=20_000, output_bytes=30_000)
    assert execution.truncated and execution.outcome is Outcome.RAN
    assert [float(x) for x in execution.outputs["quat_norm"]] == [8.0]
