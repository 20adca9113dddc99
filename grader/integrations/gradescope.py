"""Gradescope: build the autograder zip, and grade one submission inside Gradescope's container.

Gradescope unpacks the zip into ``/autograder/source``, runs ``setup.sh`` once, then for each
submission runs ``run_autograder``, which grades ``/autograder/submission`` as ``kinegrade grade`` grades
one student's folder and must write ``/autograder/results/results.json``. The student id (for the
hidden-case seed) comes from ``/autograder/submission_metadata.json``. What an instructor chooses (the
sandbox, the workers, what hidden cases show) is fixed when the zip is built, in :data:`SETTINGS_FILE`:
Gradescope lets nobody set the autograder's environment. ``root`` replaces ``/autograder`` in tests.
"""
from __future__ import annotations

import json
import shutil
import stat
import zipfile
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from ..course.registry import Course
from ..engine.sandbox import SANDBOX_MODES
from ..errors import KinegradeError, UsageError
from ..layout import Layout
from ..rubric import HIDDEN_FEEDBACK

__all__ = ["build_zip", "student_id", "attempt_id", "SETUP_SH", "RUN_AUTOGRADER", "SETTINGS_FILE",
           "AutograderSettings", "publish", "write_not_started", "NOT_STARTED"]

#: The zip's settings, read by ``gradescope-run`` from the kit's root (``/autograder/source``).
SETTINGS_FILE = "kinegrade-autograder.json"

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

#: What a student reads when the autograder could not grade at all (no sandbox, no Python).
NOT_STARTED = "the autograder could not start its sandbox; your instructor has been told"

RUN_AUTOGRADER = """#!/usr/bin/env bash
# Gradescope runs this for every submission; its settings were fixed when the zip was built
# (kinegrade-autograder.json). AUTOGRADER_ROOT and KINEGRADE_PYTHON exist for tests.
set -uo pipefail
ROOT="${AUTOGRADER_ROOT:-/autograder}"
PY="${KINEGRADE_PYTHON:-$ROOT/venv/bin/python}"
RESULTS="$ROOT/results/results.json"
rm -f "$RESULTS"
if [ -f "$ROOT/source/secret.txt" ]; then export KINEGRADE_SECRET="$(cat "$ROOT/source/secret.txt")"; fi
cd "$ROOT/source" && "$PY" -m grader --root "$ROOT/source" gradescope-run --autograder "$ROOT"
status=$?
if [ ! -s "$RESULTS" ]; then
  # the grader itself did not run (no Python, a broken install): the student still gets a result
  echo "kinegrade: the grader wrote no results.json (exit status $status); see the lines above" >&2
  mkdir -p "$ROOT/results"
  printf '%s\\n' '@FALLBACK@' > "$RESULTS"
fi
exit $status
""".replace("@FALLBACK@", json.dumps({
    "score": 0.0, "output": "The autograder could not grade this submission; your instructor has been told.",
    "output_format": "text", "tests": [], "extra_data": {"kinegrade_error": "the grader did not run"}}))

_KIT = ("pyproject.toml", "README.md")


@dataclass(frozen=True)
class AutograderSettings:
    """What ``gradescope-zip`` fixes for every run of its autograder (written to :data:`SETTINGS_FILE`)."""

    #: One of ``SANDBOX_MODES``; ``auto`` and ``bubblewrap`` refuse to grade where bubblewrap cannot start.
    sandbox: str = "bubblewrap"
    #: Worker processes, each grading one notebook (give the autograder as many CPUs).
    jobs: int = 1
    #: Every rubric's ``hidden_feedback`` replaced by this one; None keeps each rubric's own.
    hidden_feedback: str | None = None

    def __post_init__(self) -> None:
        if self.sandbox not in SANDBOX_MODES:
            raise UsageError(f"sandbox {self.sandbox!r}: expected one of {', '.join(SANDBOX_MODES)}")
        if not isinstance(self.jobs, int) or isinstance(self.jobs, bool) or self.jobs < 1:
            raise UsageError(f"jobs {self.jobs!r}: expected a whole number, at least 1")
        if self.hidden_feedback is not None and self.hidden_feedback not in HIDDEN_FEEDBACK:
            raise UsageError(f"hidden_feedback {self.hidden_feedback!r}: expected one of {', '.join(HIDDEN_FEEDBACK)}")

    def to_json(self) -> str:
        return json.dumps(asdict(self), indent=2, sort_keys=True) + "\n"

    @classmethod
    def read(cls, path: Path) -> AutograderSettings:
        """The settings in ``path``; the defaults when there is no such file (a zip built before settings)."""
        if not path.is_file():
            return cls()
        try:
            data: Any = json.loads(path.read_text(encoding="utf-8"))
            if not isinstance(data, dict):
                raise ValueError("not a JSON object")
            unknown = sorted(set(data) - {"sandbox", "jobs", "hidden_feedback"})
            if unknown:
                raise ValueError(f"unknown settings {', '.join(unknown)}")
            return cls(**data)
        except (OSError, ValueError, UsageError) as exc:
            raise UsageError(f"{path}: {exc}; build the zip again with `kinegrade gradescope-zip`") from exc


def build_zip(layout: Layout, course: Course, out: Path, secret: str | None = None,
              settings: AutograderSettings | None = None) -> list[str]:
    """Write the autograder zip for ``course``; returns its member names. It holds the kit, the masters and
    the whole course data folder at any depth (what the fingerprint hashes: notebooks and course modules
    read from it, BVH clips too), ``settings`` as :data:`SETTINGS_FILE`, and the secret, if any, as
    ``secret.txt``."""
    members: dict[str, bytes] = {name: (layout.root / name).read_bytes() for name in _KIT}
    for path in sorted((layout.root / "grader").rglob("*")):
        if path.is_file() and "__pycache__" not in path.parts:
            members[path.relative_to(layout.root).as_posix()] = path.read_bytes()
    for name in course.names:
        members[f"solutions/{name}.ipynb"] = layout.solution(name).read_bytes()
    for path in sorted(layout.data.rglob("*")):
        if path.is_file() and "__pycache__" not in path.parts:
            members[f"assignments/data/{path.relative_to(layout.data).as_posix()}"] = path.read_bytes()
    members["setup.sh"], members["run_autograder"] = SETUP_SH.encode(), RUN_AUTOGRADER.encode()
    members[SETTINGS_FILE] = (settings or AutograderSettings()).to_json().encode()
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


def _metadata(autograder: Path) -> dict[str, Any]:
    """submission_metadata.json as an object ({} when it is missing or not one)."""
    try:
        data = json.loads((autograder / "submission_metadata.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def student_id(autograder: Path) -> str:
    """The submitter's id from submission_metadata.json (sid, else email, else the submission id), as a
    safe folder name (never one starting with a dot, such as ``..``)."""
    metadata = _metadata(autograder)
    users = metadata.get("users")
    first = users[0] if isinstance(users, list) and users and isinstance(users[0], dict) else {}
    raw = str(first.get("sid") or first.get("email") or metadata.get("id") or "submission")
    safe = "".join(c if c.isalnum() or c in "-_.@" else "_" for c in raw)[:100] or "submission"
    return f"_{safe}" if safe.startswith(".") else safe


def attempt_id(autograder: Path) -> str:
    """This submission's id from submission_metadata.json ("" when there is none): each attempt gets
    random hidden cases of its own, so cases collected from one attempt are worth nothing in the next."""
    raw = str(_metadata(autograder).get("id") or "")
    return "".join(c for c in raw if c.isalnum() or c in "-_")[:100]


def _results_path(autograder: Path) -> Path:
    path = autograder / "results" / "results.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    return path


def publish(graded: Path, autograder: Path) -> Path:
    """Copy the student's ``result.json`` (written by ``grade_batch``, which writes one for every student,
    status error included) to Gradescope's results.json; returns that path."""
    if not graded.is_file():
        raise KinegradeError(f"grading wrote no {graded.name} for {graded.parent.name}: see the messages above")
    results = _results_path(autograder)
    shutil.copyfile(graded, results)
    return results


def write_not_started(autograder: Path, reason: str) -> Path:
    """A results.json for a submission that could not be graded at all (the sandbox did not start): score 0,
    :data:`NOT_STARTED` for the student, ``reason`` for the instructor in ``extra_data`` only."""
    results = _results_path(autograder)
    results.write_text(json.dumps({"score": 0.0, "output": f"{NOT_STARTED[0].upper()}{NOT_STARTED[1:]}.",
                                   "output_format": "text", "tests": [],
                                   "extra_data": {"kinegrade_error": reason}}, indent=1) + "\n", encoding="utf-8")
    return results
