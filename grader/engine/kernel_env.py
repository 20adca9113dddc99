"""The student kernel's own Python environment: exactly the packages a notebook may use, nothing of the grader's.

The grader's environment holds Pinocchio, eigenpy, scipy, example-robot-data and the grader itself; a
kernel started from it could use any of them. So kernels run from a virtual environment of their own,
made by ``kinegrade kernel-env`` (``make install`` runs it) from the grader's base interpreter, with
the packages of the ``kernel`` extra in ``pyproject.toml`` (the one list) and what they need, each at
the version the grader has (the grader's installed versions are pip's constraints), so that the
kernel computes with the numpy the grader judges with. A marker file in the environment records those
versions; ``grade`` refuses an environment whose versions no longer match the grader's.

Its top-level modules, with Python's standard library, are the import policy's allowlist
(:mod:`.policy`), and the sandbox binds only it and the standard library (:mod:`.sandbox`).

Where it is: ``$KINEGRADE_KERNEL_ENV``, else ``kinegrade-kernel`` inside the grader's virtual
environment (removed with it), else (no virtual environment) the user's cache folder.

``kinegrade check`` on a student's light install (``pip install kinegrade``, no Makefile, maybe
Windows) may have no kernel environment: it then runs kernels with its own interpreter and says so
(:func:`current_interpreter`); its allowlist is still the ``kernel`` extra's packages.
"""
from __future__ import annotations

import csv
import functools
import importlib.metadata as metadata
import json
import os
import subprocess
import sys
import venv
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

from ..errors import KernelEnvError

__all__ = ["KernelEnv", "KERNEL_EXTRA", "MARKER", "kernel_requirements", "pinned_versions", "default_location",
           "create_kernel_env", "find_kernel_env", "current_interpreter", "top_modules", "grader_libraries",
           "HOW_TO_MAKE"]

KERNEL_EXTRA = "kernel"
#: The file in a kernel environment recording the versions it was made with.
MARKER = "kinegrade-kernel.json"
HOW_TO_MAKE = "make it with `kinegrade kernel-env` (in a checkout of the kit: `make install`)"


@dataclass(frozen=True)
class KernelEnv:
    """A Python environment kernels run from: its folder, its interpreter, its importable top-level modules."""

    prefix: Path
    python: Path
    #: Top-level module names its installed distributions provide (the standard library not included).
    modules: frozenset[str]
    #: False for :func:`current_interpreter` (check's fallback): the grader's own environment.
    own: bool = True

    def describe(self) -> str:
        return f"the kernel environment {self.prefix}" if self.own else f"this Python ({sys.executable})"


def kernel_requirements() -> list[Requirement]:
    """The ``kernel`` extra of the installed kinegrade: the packages student code may import."""
    try:
        listed = metadata.requires("kinegrade") or []
    except metadata.PackageNotFoundError as exc:
        raise KernelEnvError("kinegrade is not installed (no package metadata): install it with "
                             "`pip install -e .` in the kit, or `pip install kinegrade`") from exc
    wanted = []
    for text in listed:
        requirement = Requirement(text)
        if requirement.marker is not None and requirement.marker.evaluate({"extra": KERNEL_EXTRA}) \
                and not requirement.marker.evaluate({"extra": ""}):
            requirement.marker = None
            wanted.append(requirement)
    if not wanted:
        raise KernelEnvError(f"kinegrade's metadata has no `{KERNEL_EXTRA}` extra: reinstall the kit")
    return wanted


def _closure(requirements: Iterable[Requirement]) -> list[metadata.Distribution]:
    """The distributions installed here that ``requirements`` need, transitively (markers evaluated here)."""
    seen: dict[str, metadata.Distribution] = {}
    todo = list(requirements)
    while todo:
        requirement = todo.pop()
        if requirement.marker is not None and not requirement.marker.evaluate({"extra": ""}):
            continue
        name = canonicalize_name(requirement.name)
        if name in seen:
            continue
        try:
            seen[name] = metadata.distribution(name)
        except metadata.PackageNotFoundError:
            continue  # pip installs it unpinned; the kernel environment's marker records what it got
        todo += [Requirement(r) for r in seen[name].requires or ()]
    return list(seen.values())


def pinned_versions() -> dict[str, str]:
    """The versions this environment has of the kernel's packages and what they need (by canonical name)."""
    return {canonicalize_name(d.metadata["Name"]): d.version for d in _closure(kernel_requirements())}


def _installed_paths(dist: metadata.Distribution) -> Iterator[list[str]]:
    """The parts of each path ``dist`` installed, from its RECORD read as text (``dist.files`` makes a path
    object of every line, seconds for a grader's environment), else from ``dist.files``."""
    record = dist.read_text("RECORD")
    lines = (row[0] for row in csv.reader(record.splitlines()) if row) if record else (str(f) for f in dist.files or ())
    for line in lines:
        yield [part for part in line.split("/") if part and part != "."]


def top_modules(distributions: Iterable[metadata.Distribution]) -> frozenset[str]:
    """The top-level importable names that ``distributions`` install (packages, modules, extensions); a file
    below a ``site-packages`` folder of the distribution's own (cmeel's, for Pinocchio) counts from there."""
    names = set()
    for dist in distributions:
        for parts in _installed_paths(dist):
            if "site-packages" in parts[:-1]:
                parts = parts[len(parts) - parts[::-1].index("site-packages"):]
            if not parts:
                continue
            name = parts[-1]
            dot = name.rfind(".")
            suffix = name[dot:] if 0 < dot < len(name) - 1 else ""
            top = parts[0] if len(parts) > 1 else name.split(".")[0]
            if top.isidentifier() and top != "__pycache__" and (len(parts) > 1 or suffix in (".py", ".so", ".pyd")):
                names.add(top)
    return frozenset(names)


def grader_libraries() -> frozenset[str]:
    """The top-level modules of what the grader itself is installed with: its dependencies and those of its
    ``grade`` and ``audit`` extras, transitively (scipy, Pinocchio, eigenpy, example-robot-data, ...)."""
    try:
        listed = metadata.requires("kinegrade") or []
    except metadata.PackageNotFoundError:
        return frozenset()
    wanted = []
    for text in listed:
        requirement = Requirement(text)
        if requirement.marker is None or any(requirement.marker.evaluate({"extra": extra}) for extra in ("", "grade", "audit")):
            requirement.marker = None
            wanted.append(requirement)
    return top_modules(_closure(wanted))


def default_location() -> Path:
    chosen = os.environ.get("KINEGRADE_KERNEL_ENV", "").strip()
    if chosen:
        return Path(chosen).expanduser().absolute()
    if sys.prefix != sys.base_prefix:
        return Path(sys.prefix) / "kinegrade-kernel"
    cache = os.environ.get("LOCALAPPDATA") if os.name == "nt" else os.environ.get("XDG_CACHE_HOME")
    return Path(cache or Path.home() / ".cache") / "kinegrade" / f"kernel-py{sys.version_info[0]}.{sys.version_info[1]}"


def _interpreter(prefix: Path) -> Path:
    return prefix / ("Scripts/python.exe" if os.name == "nt" else "bin/python")


def _site_packages(prefix: Path) -> list[Path]:
    """The site-packages folders of the environment at ``prefix``."""
    if os.name == "nt":
        return [prefix / "Lib" / "site-packages"]
    return sorted(prefix.glob("lib*/python*/site-packages"))


def _read(prefix: Path) -> KernelEnv:
    marker = prefix / MARKER
    return _read_made(prefix.absolute(), marker.stat().st_mtime_ns if marker.is_file() else None)


@functools.cache
def _read_made(prefix: Path, made: int | None) -> KernelEnv:
    """The environment at ``prefix`` as made at ``made`` (its marker's time, written last when it is made):
    read once per process and making, as listing every installed file takes seconds."""
    dists = metadata.distributions(path=[str(p) for p in _site_packages(prefix)])
    return KernelEnv(prefix, _interpreter(prefix).absolute(), top_modules(dists))


def create_kernel_env(prefix: Path | None = None, *, quiet: bool = True) -> KernelEnv:
    """Make (or remake) the kernel environment at ``prefix``: a fresh virtual environment of the base
    interpreter, then pip (this environment's own) installs the ``kernel`` extra, constrained to the
    versions installed here."""
    prefix = prefix or default_location()
    pins = pinned_versions()
    venv.EnvBuilder(clear=True, symlinks=os.name != "nt", with_pip=False).create(prefix)
    constraints = prefix / "constraints.txt"
    constraints.write_text("".join(f"{name}=={version}\n" for name, version in sorted(pins.items())))
    command = [sys.executable, "-m", "pip", "--python", str(_interpreter(prefix)), "install",
               "--disable-pip-version-check", "--no-input", *(["--quiet"] if quiet else []),
               "--constraint", str(constraints), *(str(r) for r in kernel_requirements())]
    try:
        done = subprocess.run(command, capture_output=quiet, text=True)
    except OSError as exc:
        raise KernelEnvError(f"cannot run pip to make the kernel environment: {exc}") from exc
    if done.returncode != 0:
        said = (done.stderr or "").strip()[-2000:]
        raise KernelEnvError(f"pip could not install the kernel environment at {prefix} (exit status "
                             f"{done.returncode}); it needs pip 22.3 or later and access to a package index:\n{said}")
    (prefix / MARKER).write_text(json.dumps({"versions": pins, "python": sys.version.split()[0]}, indent=1,
                                            sort_keys=True) + "\n")
    return _read(prefix)


def find_kernel_env(prefix: Path | None = None) -> KernelEnv:
    """The kernel environment, checked: it exists and was made with the versions the grader has now.
    A :class:`KernelEnvError` says what is wrong and exactly how to make it."""
    prefix = prefix or default_location()
    marker = prefix / MARKER
    if not marker.is_file() or not _interpreter(prefix).exists():
        raise KernelEnvError(f"there is no kernel environment at {prefix}: {HOW_TO_MAKE} (students' code runs "
                             f"from an environment of its own, never from the grader's)")
    try:
        made = json.loads(marker.read_text())["versions"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise KernelEnvError(f"the kernel environment's {marker} is unreadable: remake it; {HOW_TO_MAKE}") from exc
    now = pinned_versions()
    changed = sorted(f"{name} {made.get(name, 'missing')} there, {version} here" for name, version in now.items()
                     if made.get(name) != version)
    if changed:
        raise KernelEnvError(f"the kernel environment at {prefix} was made for other versions than the grader "
                             f"has ({'; '.join(changed[:5])}): remake it; {HOW_TO_MAKE}")
    return _read(prefix)


@functools.cache  # walking the installed files takes some 0.4 s, and the interpreter does not change
def current_interpreter() -> KernelEnv:
    """This interpreter as a kernel environment (``check`` without one): its modules allowed are the
    ``kernel`` extra's, as in grading."""
    return KernelEnv(Path(sys.prefix), Path(sys.executable), top_modules(_closure(kernel_requirements())), own=False)
