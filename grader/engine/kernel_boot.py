"""Kernel boot: the first code that runs in a student's kernel process, before ipykernel.

Run as ``python -I -B kernel_boot.py CONFIG_JSON -f CONNECTION_FILE``. It must not import the grader
package (the sandbox does not show it). In order it: copies the submission into the working folder
(under bubblewrap, a size-limited tmpfs), sets resource limits, drops root privileges to the given uid,
installs the import block, removes what would make ipykernel exit inside a PID namespace, and starts
ipykernel. ``-I`` keeps the working folder (and this script's folder) off ``sys.path`` while the
kernel starts, so a submission file named like a module ipykernel, IPython or this script imports
(``storemagic.py``, ``numpy.py``, ``sitecustomize.py``) cannot run then; the working folder joins
``sys.path`` just before the first cell runs, where IPython would put it, so a student's own helper
modules import as in Jupyter. The grader never trusts anything this process says about scores;
the limits and the import block only make cheating and accidents harder.

CONFIG_JSON is one JSON object with exactly the keys of ``CONFIG_KEYS`` (the grader writes it from
``grader.engine.kernel.KernelConfig``; a test keeps the two in agreement)::

    limits         {name: value}, names from LIMITS: memory_bytes, cpu_seconds, processes,
                   file_bytes, open_files (each applied as both soft and hard limit)
    uid            the uid to drop to when started as root, or null to keep the uid
    forbidden      module names the import block refuses, with their submodules
    allowed        top-level module names the import block lets through besides the standard
                   library (the kernel environment's and the student's own); every other is refused
    pid_namespace  true inside bubblewrap's PID namespace (the parent watchdog is removed)
    workspace      a folder whose contents are copied into the working folder first, or null
"""
from __future__ import annotations

import json
import os
import pkgutil
import shutil
import sys
import sysconfig
from collections.abc import Iterable, Sequence
from importlib.machinery import ModuleSpec
from pathlib import Path
from typing import Any

try:
    import resource
except ImportError:  # Windows: no rlimits (a student's own machine, checking their own code)
    resource = None  # type: ignore[assignment]

CONFIG_KEYS = ("limits", "uid", "forbidden", "allowed", "pid_namespace", "workspace")
LIMIT_NAMES = ("memory_bytes", "cpu_seconds", "processes", "file_bytes", "open_files")
LIMITS = {} if resource is None else dict(zip(LIMIT_NAMES, (
    resource.RLIMIT_AS, resource.RLIMIT_CPU, resource.RLIMIT_NPROC, resource.RLIMIT_FSIZE, resource.RLIMIT_NOFILE)))


def read_config(text: str) -> dict[str, Any]:
    """The configuration object, checked against the schema above; anything else stops the kernel."""
    config = json.loads(text)
    if not isinstance(config, dict) or sorted(config) != sorted(CONFIG_KEYS):
        raise SystemExit(f"kinegrade kernel_boot: the configuration needs exactly {', '.join(CONFIG_KEYS)}")
    unknown = set(config["limits"]) - set(LIMIT_NAMES)
    if unknown:
        raise SystemExit(f"kinegrade kernel_boot: unknown limits {', '.join(sorted(unknown))}")
    return config


def _set_limits(limits: dict[str, Any]) -> None:
    if resource is None:
        return
    for key, value in limits.items():
        if value:
            resource.setrlimit(LIMITS[key], (int(value), int(value)))


def _fill_workspace(source: str | None, uid: int | None) -> None:
    """Copy the submission into the working folder, owned by the kernel's uid (the copy counts against
    the folder's size limit, like everything the kernel writes there)."""
    if source is None:
        return
    shutil.copytree(source, ".", dirs_exist_ok=True)
    if uid is not None and os.getuid() == 0:
        for path in [Path(), *Path().rglob("*")]:
            os.lchown(path, uid, uid)


def _drop_privileges(uid: int | None) -> None:
    if uid is not None and os.getuid() == 0:
        os.setgroups([])
        os.setgid(uid)
        os.setuid(uid)


def stdlib_modules() -> frozenset[str]:
    """The standard library's top-level modules: the names Python lists, and what its folders hold
    (such as the platform's ``_sysconfigdata_*``, which the list leaves out)."""
    folders = {sysconfig.get_path("stdlib"), sysconfig.get_path("platstdlib")}
    folders |= {str(Path(f, "lib-dynload")) for f in set(folders)}
    found = {m.name for m in pkgutil.iter_modules(sorted(folders))}
    return frozenset(sys.stdlib_module_names) | frozenset(sys.builtin_module_names) | found


class _Refusal:
    """The loader of a module the policy refuses: importing it raises, with the policy's message."""

    def __init__(self, message: str) -> None:
        self.message = message

    def create_module(self, spec: ModuleSpec) -> None:
        raise ModuleNotFoundError(self.message, name=spec.name)

    def exec_module(self, module: Any) -> None:  # never reached: create_module raised
        raise ModuleNotFoundError(self.message, name=module.__name__)


class _ImportBlock:
    """A meta path finder refusing every module outside the allowlist (the standard library and
    ``allowed``, by top-level name) and the forbidden modules with their submodules.

    A refused module that exists gets a spec whose loader raises the policy's message; one that does
    not exist stays not found, so ``importlib.util.find_spec`` probes (IPython's, matplotlib's) still
    answer None instead of raising.
    """

    def __init__(self, forbidden: Iterable[str], allowed: Iterable[str]) -> None:
        self.forbidden = tuple(forbidden)
        self.allowed = frozenset(allowed) | stdlib_modules()

    def _refuses(self, fullname: str) -> str | None:
        for name in self.forbidden:
            if fullname == name or fullname.startswith(name + "."):
                return f"kinegrade: importing {fullname!r} is not allowed in this assignment; write the function with numpy"
        if fullname.partition(".")[0] not in self.allowed:
            return (f"kinegrade: {fullname!r} is not available to notebooks of this course (the kernel has "
                    f"Python's standard library, numpy and matplotlib, and your own .py files)")
        return None

    def find_spec(self, fullname: str, path: Sequence[str] | None = None, target: Any = None) -> ModuleSpec | None:
        message = self._refuses(fullname)
        if message is None:
            return None
        for finder in sys.meta_path:
            if finder is not self and hasattr(finder, "find_spec") and finder.find_spec(fullname, path, target):
                return ModuleSpec(fullname, _Refusal(message))  # type: ignore[arg-type]  # a loader by protocol
        return None


def _working_folder_importable_from_the_first_cell(shell: Any) -> None:
    """Put the working folder on ``sys.path`` (before site-packages, as IPython does without ``-I``)
    when the first cell is about to run."""
    def add(*_: Any) -> None:
        shell.events.unregister("pre_run_cell", add)
        if "" not in sys.path:
            site = [i for i, p in enumerate(sys.path) if Path(p).name in ("site-packages", "dist-packages")]
            sys.path.insert(site[0] if site else 0, "")
    shell.events.register("pre_run_cell", add)


def main(argv: list[str]) -> None:
    config = read_config(argv[1])
    _fill_workspace(config["workspace"], config["uid"])
    _set_limits(config["limits"])
    _drop_privileges(config["uid"])
    sys.meta_path.insert(0, _ImportBlock(config["forbidden"], config["allowed"]))
    if config["pid_namespace"]:
        # The grader's pid means nothing in a private PID namespace (ipykernel would see ppid 1 and
        # exit); the namespace itself ends the kernel with its parent. Outside one, keep the watchdog.
        os.environ.pop("JPY_PARENT_PID", None)
    from ipykernel import kernelapp

    # Plain tracebacks: IPython's default context formatting of a deep stack (a RecursionError, or a
    # MemoryError in a loop) takes seconds of the cell's time limit, and more on a busy machine.
    app = kernelapp.IPKernelApp.instance()
    # ignore_cwd: the same for IPython on Python 3.10, where -I does not set sys.flags.safe_path
    app.initialize([*argv[2:], "--InteractiveShell.xmode=Plain", "--IPKernelApp.ignore_cwd=True"])  # type: ignore[no-untyped-call]
    _working_folder_importable_from_the_first_cell(app.shell)
    app.start()  # type: ignore[no-untyped-call]


if __name__ == "__main__":
    main(sys.argv)
