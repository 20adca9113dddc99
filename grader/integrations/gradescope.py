"""Gradescope: build the autograder zip, and grade one submission inside Gradescope's container.

Gradescope unpacks the zip into ``/autograder/source``, runs ``setup.sh`` once, then for each
submission runs ``run_autograder``, which grades ``/autograder/submission`` and must write
``/autograder/results/results.json``. The student id (for the hidden-case seed) comes from
``/autograder/submission_metadata.json``. ``root`` replaces ``/autograder`` in tests.
"""
from __future__ import annotations

import json
import shutil
import stat
import tempfile
import zipfile
from collections.abc import Callable
from pathlib import Path

from ..course.registry import Course
from ..errors import KinegradeError, UsageError
from ..layout import Layout, find_notebook

__all__ = ["build_zip", "student_id", "attempt_id", "SETUP_SH", "RUN_AUTOGRADER"]

SETUP_SH = """#!/usr/bin/env bash
# Gradescope runs this once, as root, when the autograder image is built.
set -euo pipefail
apt-get update -qq
DEBIAN_FRONTEND=noninteractive apt-get install -y -qq python3 python3-venv bubblewrap >/dev/null
# Ubuntu 23.10+: AppArmor blocks the user namespaces bubblewrap needs (a container may refuse the change)
if [ -e /proc/sys/kernel/apparmor_restrict_unprivileged_userns ]; then
  sysctl -w kernel.apparmor_restrict_unprivileged_userns=0 || echo "could not lift the AppArmor user-namespace restriction" >&2
fi
python3 -m venv /autograder/venv
/autograder/venv/bin/pip install --quiet '/autograder/source[grade]'
# the students' kernels run from an environment of their own (numpy, matplotlib, ipykernel), not this one
/autograder/venv/bin/python -m grader kernel-env
"""

RUN_AUTOGRADER = """#!/usr/bin/env bash
# Gradescope runs this for every submission. AUTOGRADER_ROOT and KINEGRADE_PYTHON exist for tests.
# Students' code is graded in bubblewrap only: without it the run fails rather than grade unsandboxed.
set -uo pipefail
ROOT="${AUTOGRADER_ROOT:-/autograder}"
PY="${KINEGRADE_PYTHON:-$ROOT/venv/bin/python}"
if [ -f "$ROOT/source/secret.txt" ]; then export KINEGRADE_SECRET="$(cat "$ROOT/source/secret.txt")"; fi
cd "$ROOT/source" && exec "$PY" -m grader --root "$ROOT/source" gradescope-run --autograder "$ROOT" \
  --sandbox "${KINEGRADE_SANDBOX:-bubblewrap}" --jobs "${KINEGRADE_JOBS:-1}"
"""

_KIT = ("pyproject.toml", "README.md")


def build_zip(layout: Layout, course: Course, out: Path, secret: str | None = None) -> list[str]:
    """Write the autograder zip for ``course``; returns its member names. The secret, if any, goes in
    ``secret.txt``."""
    members: dict[str, bytes] = {name: (layout.root / name).read_bytes() for name in _KIT}
    for path in sorted((layout.root / "grader").rglob("*")):
        if path.is_file() and "__pycache__" not in path.parts:
            members[path.relative_to(layout.root).as_posix()] = path.read_bytes()
    for name in course.names:
        members[f"solutions/{name}.ipynb"] = layout.solution(name).read_bytes()
    for path in sorted(layout.data.glob("*.json")):
        members[f"assignments/data/{path.name}"] = path.read_bytes()
    members["setup.sh"], members["run_autograder"] = SETUP_SH.encode(), RUN_AUTOGRADER.encode()
    if secret:
        members["secret.txt"] = secret.encode()
    out.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(out, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        for name, data in members.items():
            info = zipfile.ZipInfo(name, date_time=(2026, 1, 1, 0, 0, 0))
            executable = name in ("setup.sh", "run_autograder")
            info.external_attr = ((0o755 if executable else 0o644) | stat.S_IFREG) << 16
            info.compress_type = zipfile.ZIP_DEFLATED
            archive.writestr(info, data)
    return list(members)


def student_id(autograder: Path) -> str:
    """The submitter's id from submission_metadata.json (sid, else email, else the submission id)."""
    path = autograder / "submission_metadata.json"
    try:
        metadata = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return "submission"
    users = metadata.get("users") or [{}]
    raw = str(users[0].get("sid") or users[0].get("email") or metadata.get("id") or "submission")
    return "".join(c if c.isalnum() or c in "-_.@" else "_" for c in raw)[:100] or "submission"


def attempt_id(autograder: Path) -> str:
    """This submission's id from submission_metadata.json ("" when there is none): each attempt gets
    random hidden cases of its own, so cases collected from one attempt are worth nothing in the next."""
    try:
        metadata = json.loads((autograder / "submission_metadata.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return ""
    raw = str(metadata.get("id") or "") if isinstance(metadata, dict) else ""
    return "".join(c for c in raw if c.isalnum() or c in "-_")[:100]


def run(autograder: Path, notebooks: tuple[str, ...], grade_folder: Callable[[Path, Path], object]) -> Path:
    """Grade the course's ``notebooks`` in ``autograder/submission``; ``grade_folder(folder, out)`` is the
    grading call. Returns results.json."""
    submission = autograder / "submission"
    if not submission.is_dir():
        raise UsageError(f"{submission} does not exist: is this Gradescope's /autograder tree?")
    student = student_id(autograder)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "submissions" / student
        # Gradescope may nest uploads in a folder or rename a copy ("02_quaternions (1).ipynb"): each course
        # notebook is found as `grade` finds it and copied to the same place, so that grading notes it alike
        folder.mkdir(parents=True)
        for name in notebooks:
            found, _ = find_notebook(submission, name, notebooks)
            if found is not None and stat.S_ISREG(found.lstat().st_mode):
                target = folder / found.relative_to(submission)
                target.parent.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(found, target)
        out = Path(tmp) / "out"
        grade_folder(folder, out)
        results = autograder / "results" / "results.json"
        results.parent.mkdir(parents=True, exist_ok=True)
        graded = out / student / "result.json"
        if not graded.is_file():  # grade_batch writes one for every student, status error included
            raise KinegradeError(f"grading wrote no {graded.name} for {student}: see the messages above")
        shutil.copyfile(graded, results)
    return results
