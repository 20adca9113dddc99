"""Faults: a grader killed with SIGKILL in the middle of a batch leaves no partial file, and a rerun
ends with exactly the files of a run that never stopped."""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time

import pytest
from helpers import without_timing

pytestmark = pytest.mark.slow
STUDENTS = ("ada_complete", "ben_untouched", "carla_buggy", "eve_loops")


def grade(submissions, out, layout, **popen):
    cmd = [sys.executable, "-m", "grader", "grade", str(submissions), "--out", str(out), "--jobs", "2",
           "--timeout", "3", "--seed", "faults"]
    return subprocess.Popen(cmd, cwd=layout.root, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, **popen)


def test_sigkill_mid_batch_then_rerun_equals_an_uninterrupted_run(tmp_path, layout):
    submissions = tmp_path / "submissions"
    for student in STUDENTS:
        shutil.copytree(layout.examples / student, submissions / student)
    reference, killed = tmp_path / "reference", tmp_path / "killed"
    assert grade(submissions, reference, layout).wait(timeout=600) == 0

    process = grade(submissions, killed, layout, start_new_session=True)
    deadline = time.monotonic() + 300
    while not list(killed.glob("*/result.json")) and time.monotonic() < deadline:
        time.sleep(0.05)
    os.killpg(process.pid, signal.SIGKILL)
    process.wait()
    finished = sorted(p.parent.name for p in killed.glob("*/result.json"))
    assert 0 < len(finished) < len(STUDENTS), "the kill should land mid-batch"
    # nothing partly written: every file there is complete, and no staging file is inside
    for path in killed.rglob("*"):
        assert path.is_dir() or not path.name.endswith(".tmp"), path
        if path.name == "result.json":
            json.loads(path.read_text())
    assert not (killed / "gradebook.csv").exists()

    assert grade(submissions, killed, layout).wait(timeout=600) == 0
    files = sorted(p.relative_to(reference) for p in reference.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(killed) for p in killed.rglob("*") if p.is_file())
    for relative in files:
        a, b = (reference / relative).read_text(), (killed / relative).read_text()
        if relative.name == "result.json":
            assert without_timing(a) == without_timing(b), relative
        else:
            assert a == b, relative
