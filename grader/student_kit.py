"""What a student installs the checker from, written by ``kinegrade release`` into the released assignments.

The released folder (``assignments/``, the root of the course's template repository) gets:

- ``kit/kinegrade-<version>-py3-none-any.whl``: the kit's wheel, built at release time from the package
  alone (``grader/``, its rubrics and metadata): no master notebook, no example or test; :func:`wheel_problems`
  checks it before it is written;
- ``kit/requirements.txt``: what a student installs, the checker with Jupyter (the ``student`` extra), as
  ``pip install -r kit/requirements.txt`` reads it from the repository's root;
- ``.github/workflows/check.yml``: the student workflow, installing the checker from the same place;
- ``.gitignore``: the virtual environment, caches and the checker's feedback file stay out of commits.

The place is the wheel in the repository itself (the default: nothing to publish, nothing to edit), or a URL the
instructor publishes it at (``--package-url``), pinned by the wheel's SHA-256. There is no placeholder to edit.
"""
from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import zipfile
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import urlsplit

from . import __version__
from .errors import ReleaseError, UsageError
from .layout import RELEASED_KIT_MARKER, Layout
from .scratch import scratch_folder

__all__ = ["KIT_FOLDER", "WORKFLOW", "REQUIREMENTS", "PackageSource", "wheel_name", "build_wheel", "wheel_problems",
           "workflow_text", "requirements_text", "kit_files"]

#: Inside the released folder: the wheel and the requirements file.
KIT_FOLDER = Path("kit")
WORKFLOW = Path(".github/workflows/check.yml")
REQUIREMENTS = KIT_FOLDER / "requirements.txt"
#: What of the kit's checkout goes into the wheel's build: the package and what its metadata names.
_BUILD_INPUTS = ("pyproject.toml", "README.md", "LICENSE")
_PACKAGE = "grader"
#: The wheel's file times (1980-01-01, the earliest a zip holds): the same source gives the same bytes.
_EPOCH = "315532800"


def wheel_name(version: str = __version__) -> str:
    """The file name pip requires of the kit's wheel (pure Python, any platform)."""
    return f"kinegrade-{version}-py3-none-any.whl"


@dataclass(frozen=True)
class PackageSource:
    """Where students install the checker from: ``url``, the wheel's published address, or the released
    folder's own ``kit/`` when None."""

    url: str | None = None

    @classmethod
    def parse(cls, given: str | None, version: str = __version__) -> PackageSource:
        """``--package-url``: an ``https://`` (or ``file://``) address of the wheel, or of the folder it is
        published in (ending with ``/``); a :class:`UsageError` says what is wrong."""
        if given is None:
            return cls()
        name = wheel_name(version)
        parts = urlsplit(given)
        if parts.scheme not in ("https", "file") or (parts.scheme == "https" and not parts.netloc):
            raise UsageError(f"--package-url {given}: give the https:// address the wheel is published at "
                             f"(…/{name}), or of its folder ending with /")
        if "COURSE" in given:
            raise UsageError(f"--package-url {given}: the address still holds the placeholder COURSE; give the "
                             f"address your course publishes the wheel at")
        if parts.path.endswith("/"):
            return cls(given + name)
        if Path(parts.path).name != name:
            raise UsageError(f"--package-url {given}: pip takes a wheel only under its own name, {name}; give "
                             f"the address of that file, or of its folder ending with /")
        return cls(given)

    def requirement(self, digest: str, extra: str = "") -> str:
        """The requirement pip reads: the released wheel's path from the repository's root, or the pinned URL."""
        extras = f"[{extra}]" if extra else ""
        if self.url is None:
            return f"./{(KIT_FOLDER / wheel_name()).as_posix()}{extras}"
        return f"kinegrade{extras} @ {self.url}#sha256={digest}"

    def where(self) -> str:
        return f"{self.url} (pinned by its SHA-256)" if self.url else f"the wheel in this repository's {KIT_FOLDER}/"


def build_wheel(layout: Layout, out: Path) -> Path:
    """Build the kit's wheel into the folder ``out`` from a copy of the package alone, and check it.

    pip builds it without build isolation (setuptools is in the ``grade`` extra), so a release needs no index."""
    out.mkdir(parents=True, exist_ok=True)
    with scratch_folder() as tmp:
        source = tmp / "source"
        source.mkdir()
        for name in _BUILD_INPUTS:
            shutil.copyfile(layout.root / name, source / name)
        shutil.copytree(layout.root / _PACKAGE, source / _PACKAGE,
                        ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        built = tmp / "dist"
        done = subprocess.run([sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "--no-build-isolation",
                               "--disable-pip-version-check", "--wheel-dir", str(built), str(source)],
                              capture_output=True, text=True, check=False,
                              env={**os.environ, "SOURCE_DATE_EPOCH": _EPOCH})
        wheels = sorted(built.glob("*.whl")) if built.is_dir() else []
        if done.returncode != 0 or [w.name for w in wheels] != [wheel_name()]:
            said = (done.stderr.strip() or done.stdout.strip())[-1500:]
            raise ReleaseError(f"could not build the kit's wheel ({wheel_name()}) for the students: {said}")
        problems = wheel_problems(wheels[0])
        if problems:
            raise ReleaseError(f"the kit's wheel holds what students must not get: {'; '.join(problems)}")
        target = out / wheel_name()
        shutil.copyfile(wheels[0], target)
    for stale in out.glob("kinegrade-*.whl"):  # an older release's wheel would be installed by a glob
        if stale != target:
            stale.unlink()
    return target


def wheel_problems(wheel: Path) -> list[str]:
    """What in ``wheel`` is not the package and its metadata: a notebook (a master), a folder of the
    checkout (solutions/, examples/, tests/, assignments/), any other file."""
    info = f"kinegrade-{__version__}.dist-info/"
    problems = []
    with zipfile.ZipFile(wheel) as archive:
        for name in archive.namelist():
            if name.endswith(".ipynb"):
                problems.append(f"a notebook, {name}")
            elif not (name.startswith((f"{_PACKAGE}/", info))):
                problems.append(f"{name}, outside the package")
    return problems


def file_digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


_WORKFLOW = """\
# Student workflow (GitHub Classroom), written by `kinegrade release`: on every push, run the public cases
# of the course notebooks and write points and per-function results to the job summary. Hidden cases are
# graded later by the instructor. It installs the checker (numpy, matplotlib, Jupyter's kernel, no
# Pinocchio) from {where}. Students never edit this file.
name: check
on: [push, workflow_dispatch]

env:
  KINEGRADE_PACKAGE: "{package}"

jobs:
  check:
    runs-on: ubuntu-latest
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
      - name: install the checker (what `kinegrade check` needs)
        run: python -m pip install --quiet "$KINEGRADE_PACKAGE"
      # exit 0 whatever the results (a push is never red for a failing case); add --strict to make
      # the job fail while a public case fails
      - name: public cases
        run: kinegrade check {notebooks} --summary "$GITHUB_STEP_SUMMARY"
"""


#: What a student's repository never commits: the virtual environment the README makes in it, Jupyter's and
#: Python's caches, the feedback file of ``kinegrade check``.
_GITIGNORE = """\
# written by `kinegrade release`
.venv/
.ipynb_checkpoints/
__pycache__/
kinegrade-check.md
"""


def workflow_text(source: PackageSource, notebooks: tuple[str, ...], digest: str) -> str:
    """``check.yml``: install the checker from ``source``, then check ``notebooks`` (course names)."""
    return _WORKFLOW.format(where=source.where(), package=source.requirement(digest),
                            notebooks=" ".join(f"{n}.ipynb" for n in notebooks))


def requirements_text(source: PackageSource, digest: str) -> str:
    """``kit/requirements.txt``: the checker and Jupyter, for ``pip install -r kit/requirements.txt`` run in
    the repository's root."""
    return (f"{RELEASED_KIT_MARKER}\n"
            "# The checker and JupyterLab: in the folder of your notebooks, run\n"
            "#     python -m pip install -r kit/requirements.txt\n"
            f"{source.requirement(digest, 'student')}\n")


def kit_files(released: Path, source: PackageSource, notebooks: tuple[str, ...], wheel: Path | None) -> dict[Path, str]:
    """The text files of the released folder ``released`` that name where the checker comes from. With a URL
    the wheel's digest pins it (``wheel`` is the one built); in the repository no digest is needed."""
    digest = ""
    if source.url is not None:
        if wheel is None:
            raise UsageError("--package-url pins the wheel built at release time: run `kinegrade release` "
                             "without --check to build it")
        digest = file_digest(wheel)
    return {released / WORKFLOW: workflow_text(source, notebooks, digest),
            released / REQUIREMENTS: requirements_text(source, digest),
            released / ".gitignore": _GITIGNORE}
