"""Faults: a grader killed with SIGKILL in the middle of a batch leaves no partial file, and a rerun
ends with exactly the files of a run that never stopped (the shared ``graded_small_class``)."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest
from helpers import SMALL_CLASS, SMALL_CLASS_ARGS, small_class, without_timing

pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("leftovers")]


def grade(layout, submissions, out, sandbox_option, **popen):
    cmd = [sys.executable, "-m", "grader", "grade", str(submissions), "--out", str(out), *SMALL_CLASS_ARGS,
           *sandbox_option]
    return subprocess.Popen(cmd, cwd=layout.root, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, **popen)


def test_sigkill_mid_batch_then_rerun_equals_an_uninterrupted_run(tmp_path, layout, graded_small_class, sandbox_option):
    """The batch is the small example class (``helpers.SMALL_CLASS``, 6 notebooks at --jobs 2): killed after
    its first result it is killed mid-batch, which is all the property needs of the class; the run that never
    stopped is ``graded_small_class``, every file of it compared."""
    students = SMALL_CLASS
    submissions = small_class(layout.examples, tmp_path / "submissions")
    killed = tmp_path / "killed"
    process = grade(layout, submissions, killed, sandbox_option, start_new_session=True)
    deadline = time.monotonic() + 300
    while not list(killed.glob("*/result.json")) and time.monotonic() < deadline:
        time.sleep(0.05)
    os.killpg(process.pid, signal.SIGKILL)
    process.wait()
    finished = sorted(p.parent.name for p in killed.glob("*/result.json"))
    assert 0 < len(finished) < len(students), "the kill should land mid-batch"
    # nothing partly written: every file there is complete, and no staging file is inside
    for path in killed.rglob("*"):
        assert path.is_dir() or not path.name.endswith(".tmp"), path
        if path.name == "result.json":
            json.loads(path.read_text())
    assert not (killed / "gradebook.csv").exists()

    assert grade(layout, submissions, killed, sandbox_option).wait(timeout=600) == 0
    reference = graded_small_class
    files = sorted(p.relative_to(reference) for p in reference.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(killed) for p in killed.rglob("*") if p.is_file())
    for relative in files:
        a, b = (reference / relative).read_text(), (killed / relative).read_text()
        if relative.name == "result.json":
            assert without_timing(a) == without_timing(b), relative
        else:
            assert a == b, relative
