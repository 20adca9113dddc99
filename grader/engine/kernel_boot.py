"""Kernel boot: the first code that runs in a student's kernel process, before ipykernel.

Run as ``python kernel_boot.py CONFIG_JSON -f CONNECTION_FILE``. It must not import the grader
package (the sandbox does not show it). In order it: sets resource limits, drops root privileges to
the given uid, installs the import block, removes what would make ipykernel exit inside a PID
namespace, and starts ipykernel. The grader never trusts anything this process says about scores;
the limits and the import block only make cheating and accidents harder.
"""
from __future__ import annotations

import json
import os
import resource
import sys
from collections.abc import Iterable, Sequence
from importlib.machinery import ModuleSpec
from typing import Any


def _set_limits(limits: dict[str, Any]) -> None:
    names = {"memory_bytes": resource.RLIMIT_AS, "cpu_seconds": resource.RLIMIT_CPU,
             "processes": resource.RLIMIT_NPROC, "file_bytes": resource.RLIMIT_FSIZE,
             "open_files": resource.RLIMIT_NOFILE}
    for key, which in names.items():
        value = limits.get(key)
        if value:
            resource.setrlimit(which, (int(value), int(value)))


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
    config = json.loads(argv[1])
    _set_limits(config.get("limits", {}))
    _drop_privileges(config.get("uid"))
    sys.meta_path.insert(0, _ImportBlock(config.get("forbidden", [])))
    if config.get("pid_namespace"):
        # The grader's pid means nothing in a private PID namespace (ipykernel would see ppid 1 and
        # exit); the namespace itself ends the kernel with its parent. Outside one, keep the watchdog.
        os.environ.pop("JPY_PARENT_PID", None)
    from ipykernel import kernelapp

    # Plain tracebacks: IPython's default context formatting of a deep stack (a RecursionError, or a
    # MemoryError in a loop) takes seconds of the cell's time limit, and more on a busy machine.
    kernelapp.launch_new_instance(argv=[*argv[2:], "--InteractiveShell.xmode=Plain"])


if __name__ == "__main__":
    main(sys.argv)
