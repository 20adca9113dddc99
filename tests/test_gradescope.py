"""The Gradescope autograder zip, run against a fake /autograder tree."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import zipfile

import pytest

from grader.cli import main
from grader.integrations.gradescope import student_id


def test_zip_holds_the_kit_and_executable_scripts(tmp_path, monkeypatch):
    monkeypatch.setenv("KINEGRADE_SECRET", "course-secret")
    out = tmp_path / "autograder.zip"
    assert main(["gradescope-zip", "--out", str(out)]) == 0
    with zipfile.ZipFile(out) as archive:
        names = set(archive.namelist())
        assert {"setup.sh", "run_autograder", "pyproject.toml", "grader/cli.py", "grader/rubrics/01_rotations.toml",
                "solutions/03_forward_kinematics.ipynb", "assignments/data/ur5.json", "secret.txt"} <= names
        assert archive.getinfo("run_autograder").external_attr >> 16 & 0o111
        assert archive.read("secret.txt") == b"course-secret"
    assert main(["gradescope-zip", "--out", str(tmp_path / "b.zip"), "--no-secret"]) == 0
    assert "secret.txt" not in zipfile.ZipFile(tmp_path / "b.zip").namelist()
    assert (tmp_path / "b.zip").read_bytes() != out.read_bytes()


def test_student_id_from_metadata(tmp_path):
    assert student_id(tmp_path) == "submission"
    (tmp_path / "submission_metadata.json").write_text(json.dumps({"id": 7, "users": [{"email": "a@b.c", "sid": "2026 01/9"}]}))
    assert student_id(tmp_path) == "2026_01_9"


@pytest.mark.slow
def test_run_autograder_writes_results_json(tmp_path, layout, sandbox_option):
    out = tmp_path / "autograder.zip"
    assert main(["gradescope-zip", "--out", str(out), "--no-secret"]) == 0
    root = tmp_path / "autograder"
    with zipfile.ZipFile(out) as archive:
        archive.extractall(root / "source")
    submission = root / "submission" / "upload"  # nested, as a drag-and-drop folder upload arrives
    shutil.copytree(layout.examples / "carla_buggy", submission)
    (submission / "02_quaternions.ipynb").rename(submission / "02_quaternions (1).ipynb")  # a browser's copy
    (root / "submission_metadata.json").write_text(json.dumps({"users": [{"sid": "s123", "email": "c@x"}]}))
    script = root / "source" / "run_autograder"
    script.chmod(0o755)
    env = {**os.environ, "AUTOGRADER_ROOT": str(root), "KINEGRADE_PYTHON": sys.executable,
           "KINEGRADE_SANDBOX": sandbox_option[1], "KINEGRADE_JOBS": "2"}  # two CPUs given: notebooks side by side
    done = subprocess.run([str(script)], env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    results = json.loads((root / "results" / "results.json").read_text())
    assert 0 < results["score"] < 400 and results["extra_data"]["student"] == "s123"
    assert results["extra_data"]["sandbox"] == sandbox_option[1]
    assert any(t["name"] == "02_quaternions:quat_mul" and t["status"] == "failed" for t in results["tests"])
    # the renamed copy in the nested folder is graded, and the student is told where it was found
    assert "upload/02_quaternions (1).ipynb was found in a subfolder and graded as 02_quaternions.ipynb" in \
        json.dumps(results)
