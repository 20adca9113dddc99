"""Kernel boot: the first code that runs in a student's kernel process, before ipykernel.

Run as ``python kernel_boot.py CONFIG_JSON -f CONNECTION_FILE``. It must not import the grader
package (the sandbox does not show it). In order it: sets resource limits, drops root privileges to
the given uid, installs the import block, removes what would make ipykernel exit inside a PID
namespace, and starts ipykernel. The grader never trusts anything this process says about scores;
the limits and the import block only make cheating and accidents harder.

CONFIG_JSON is one JSON object with exactly the keys of ``CONFIG_KEYS`` (the grader writes it from
``grader.engine.kernel.KernelConfig``; a test keeps the two in agreement)::

    limits         {name: value}, names from LIMITS: memory_bytes, cpu_seconds, processes,
                   file_bytes, open_files (each applied as both soft and hard limit)
    uid            the uid to drop to when started as root, or null to keep the uid
    forbidden      module names the import block refuses, with their submodules
    pid_namespace  true inside bubblewrap's PID namespace (the parent watchdog is removed)
"""
from __future__ import annotations

import json
import os
import sys
from collections.abc import Iterable, Sequence
from importlib.machinery import ModuleSpec
from typing import Any

try:
    import resource
except ImportError:  # Windows: no rlimits (a student's own machine, checking their own code)
    resource = None  # type: ignore[assignment]

CONFIG_KEYS = ("limits", "uid", "forbidden", "pid_namespace")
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


def _drop_privileges(uid: int | None) -> None:
    if uid is not None and os.getuid() == 0:
        os.setgroups([])
        os.setgid(uid)
        os.setuid(uid)


class _ImportBlock:
    """A meta path finder refusing the forbidden modules and their submodules."""

    def __init__(self, names: Iterable[str]) -> None:
        self.names = tuple(names)

    def find_spec(self, fullname: str, path: Sequence[str] | None = None, target: Any = None) -> ModuleSpec | None:
        for name in self.names:
            if fullname == name or fullname.startswith(name + "."):
                raise ModuleNotFoundError(
                    f"kinegrade: importing {fullname!r} is not allowed in this assignment; "
                    f"write the function with numpy", name=fullname)
        return None


def main(argv: list[str]) -> None:
    config = read_config(argv[1])
    _set_limits(config["limits"])
    _drop_privileges(config["uid"])
    sys.meta_path.insert(0, _ImportBlock(config["forbidden"]))
    if config["pid_namespace"]:
        # The grader's pid means nothing in a private PID namespace (ipykernel would see ppid 1 and
        # exit); the namespace itself ends the kernel with its parent. Outside one, keep the watchdog.
        os.environ.pop("JPY_PARENT_PID", None)
    from ipykernel import kernelapp

    # Plain tracebacks: IPython's default context formatting of a deep stack (a RecursionError, or a
    # MemoryError in a loop) takes seconds of the cell's time limit, and more on a busy machine.
    kernelapp.launch_new_instance(argv=[*argv[2:], "--InteractiveShell.xmode=Plain"])


if __name__ == "__main__":
    main(sys.argv)
