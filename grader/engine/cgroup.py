"""A memory cgroup of its own for each kernel: one limit for its whole process tree.

``RLIMIT_AS`` bounds one process: a kernel that forks, or keeps memory in SysV shared memory, a
``memfd`` or a tmpfs (none of which a process's address space holds), could otherwise take the host's
memory. A memory cgroup charges all of it (anonymous pages of every process in it, shmem and tmpfs
pages included) to one counter with one limit, the rubric's ``memory_mb``; past it the kernel's OOM
killer ends a process of that cgroup only. A pids limit bounds its tasks the same way.

Kernel cgroups are made below the grader's own cgroup (so every limit the grader itself runs under
still holds), named ``kinegrade-<pid>-<token>`` after the grader process that made them: cgroup v1
(a ``memory`` and a ``pids`` hierarchy, each its own folder) or cgroup v2 (one folder, whose parent
must delegate the ``memory`` and ``pids`` controllers). The kernel's launch command is wrapped so that
its first process joins the cgroup and only then execs the sandbox: nothing the student wrote runs
outside it. A cgroup is removed when its kernel is done (what is left in it killed first), and
:func:`sweep` removes those whose grader is gone. Where no cgroup can be made (not root, a container
without them) :func:`detect` says why and kernels run under their rlimits alone.
"""
from __future__ import annotations

import contextlib
import errno
import os
import secrets
import signal
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from ..scratch import owner_alive

__all__ = ["cpu_quota", "CgroupRoot", "KernelCgroup", "detect", "make_cgroup", "remove_cgroup", "kernel_cgroup", "sweep",
           "PREFIX", "SANDBOX_TASKS"]

PREFIX = "kinegrade-"
#: Tasks of the sandbox itself in a kernel's cgroup (bubblewrap's two processes), besides the kernel's own.
SANDBOX_TASKS = 4
_MOUNT = Path("/sys/fs/cgroup")
_V1 = ("memory", "pids")
#: The v1 hierarchy that counts CPU time, used where it is there (v2 counts it in every cgroup).
_V1_CPU = "cpuacct"
#: How long removal waits for killed tasks to leave a cgroup before leaving it to the next sweep.
_REMOVE_WAIT = 5.0
#: Joins the cgroups given as arguments (their count first), then execs the rest: the kernel's command.
_JOIN = 'n=$1; shift; while [ "$n" -gt 0 ]; do echo $$ > "$1" || exit 125; shift; n=$((n - 1)); done; exec "$@"'


@dataclass(frozen=True)
class CgroupRoot:
    """Where this grader makes kernel cgroups: ``version`` 1 (a memory, a pids and, where mounted, a cpuacct
    folder) or 2 (one folder)."""

    version: int
    parents: tuple[Path, ...]


@dataclass(frozen=True)
class KernelCgroup:
    """One kernel's cgroup: its folder in each hierarchy (v1: memory, pids and maybe cpuacct; v2: one)."""

    version: int
    folders: tuple[Path, ...]

    def wrap(self, command: list[str]) -> list[str]:
        """``command`` run by a shell that first joins this cgroup (exit status 125 if it cannot)."""
        procs = [str(folder / "cgroup.procs") for folder in self.folders]
        return ["/bin/sh", "-c", _JOIN, "kinegrade-cgroup", str(len(procs)), *procs, *command]

    def cpu_seconds(self) -> float | None:
        """CPU seconds every task that ever ran in this cgroup used, reaped or not (None where not counted).

        Unlike the process tree's times, this misses no child: one its parent never reaps (``SIGCHLD``
        ignored, so the kernel discards its times) or that left the tree counts all the same."""
        with contextlib.suppress(OSError, ValueError):
            if self.version == 2:
                for line in (self.folders[0] / "cpu.stat").read_text().splitlines():
                    key, _, value = line.partition(" ")
                    if key == "usage_usec":
                        return int(value) / 1e6
            elif len(self.folders) == 3:
                return int((self.folders[2] / "cpuacct.usage").read_text()) / 1e9
        return None

    def oom_kills(self) -> int:
        """Processes the OOM killer ended in this cgroup so far (0 where the kernel does not say)."""
        events = self.folders[0] / ("memory.oom_control" if self.version == 1 else "memory.events")
        with contextlib.suppress(OSError, ValueError):
            for line in events.read_text().splitlines():
                key, _, value = line.partition(" ")
                if key == "oom_kill":
                    return int(value)
        return 0


def _own_paths(text: str) -> dict[str, str]:
    """The grader's cgroup in each hierarchy, from ``/proc/self/cgroup`` (v2's under the key ``""``)."""
    paths = {}
    for line in text.splitlines():
        _, controllers, path = line.split(":", 2)
        for name in controllers.split(",") if controllers else [""]:
            paths[name] = path
    return paths


def _candidate(mount: Path, own: dict[str, str]) -> CgroupRoot | str:
    if all((mount / name / "cgroup.procs").is_file() for name in _V1) and all(name in own for name in _V1):
        names = _V1 + ((_V1_CPU,) if (mount / _V1_CPU / "cpuacct.usage").is_file() and _V1_CPU in own else ())
        return CgroupRoot(1, tuple(mount / name / own[name].lstrip("/") for name in names))
    controllers = mount / "cgroup.controllers"
    if controllers.is_file() and "" in own:
        present = set(controllers.read_text().split())
        if not set(_V1) <= present:
            return f"cgroup v2 at {mount} lacks the controllers kernels need: {', '.join(sorted(set(_V1) - present))}"
        parent = mount / own[""].lstrip("/")
        delegated = parent / "cgroup.subtree_control"
        if not set(_V1) <= set(delegated.read_text().split()):
            try:  # refused (EBUSY) when the grader's own cgroup holds processes, as a v2 leaf does
                delegated.write_text(" ".join(f"+{name}" for name in _V1))
            except OSError as exc:
                return (f"the grader's cgroup {parent} does not delegate the memory and pids controllers "
                        f"({exc.strerror or exc}); run the grader in a cgroup that does (e.g. systemd-run "
                        f"--scope -p Delegate=yes)")
        return CgroupRoot(2, (parent,))
    return f"no cgroup v1 memory and pids hierarchies or cgroup v2 with those controllers at {mount}"


def cpu_quota(mount: Path = _MOUNT, proc_cgroup: Path = Path("/proc/self/cgroup")) -> float | None:
    """The CPUs the quota of this process's cgroup or any cgroup above it allows (``docker --cpus``, a
    Kubernetes CPU limit, systemd's CPUQuota): v2's ``cpu.max``, v1's ``cpu.cfs_quota_us`` over
    ``cpu.cfs_period_us``; None when there is none or it cannot be read."""
    try:
        own = _own_paths(proc_cgroup.read_text())
    except (OSError, ValueError):
        return None
    found: list[float] = []
    v1 = next((mount / name for name in ("cpu", "cpu,cpuacct", "cpuacct,cpu") if (mount / name).is_dir()), None)
    hierarchies = [(mount, own[""], _v2_quota)] if "" in own else []
    if v1 is not None and "cpu" in own:
        hierarchies.append((v1, own["cpu"], _v1_quota))
    for base, path, read in hierarchies:
        folder = base / path.lstrip("/")
        while True:
            with contextlib.suppress(OSError, ValueError, ZeroDivisionError):
                quota = read(folder)
                if quota is not None:
                    found.append(quota)
            if folder == base or base not in folder.parents:
                break
            folder = folder.parent
    return min(found) if found else None


def _v2_quota(folder: Path) -> float | None:
    limit, _, period = (folder / "cpu.max").read_text().partition(" ")
    return None if limit == "max" else int(limit) / int(period)


def _v1_quota(folder: Path) -> float | None:
    quota = int((folder / "cpu.cfs_quota_us").read_text())
    return None if quota < 0 else quota / int((folder / "cpu.cfs_period_us").read_text())


def detect(mount: Path = _MOUNT, proc_cgroup: Path = Path("/proc/self/cgroup")) -> tuple[CgroupRoot | None, str]:
    """Where kernel cgroups can be made, tried by making and removing one; else None and why not."""
    try:
        found = _candidate(mount, _own_paths(proc_cgroup.read_text()))
    except (OSError, ValueError) as exc:
        return None, f"the cgroups of this machine cannot be read ({exc})"
    if isinstance(found, str):
        return None, found
    try:
        remove_cgroup(make_cgroup(found, 64 * 2**20, SANDBOX_TASKS))
    except OSError as exc:
        return None, f"no kernel cgroup can be made below {found.parents[0]} ({exc.strerror or exc})"
    return found, ""


def make_cgroup(root: CgroupRoot, memory_bytes: int, tasks: int) -> KernelCgroup:
    """A new, empty cgroup of this process below ``root``, limited to ``memory_bytes`` (no swap) and ``tasks``."""
    name = f"{PREFIX}{os.getpid()}-{secrets.token_hex(4)}"
    made = KernelCgroup(root.version, tuple(parent / name for parent in root.parents))
    try:
        for folder in made.folders:
            folder.mkdir()
        if root.version == 1:
            memory, pids = made.folders[:2]
            _write(memory / "memory.limit_in_bytes", memory_bytes)
            _write(memory / "memory.memsw.limit_in_bytes", memory_bytes, optional=True)  # memory + swap
            _write(pids / "pids.max", tasks)
        else:
            (folder,) = made.folders
            _write(folder / "memory.max", memory_bytes)
            _write(folder / "memory.swap.max", 0, optional=True)
            _write(folder / "memory.oom.group", 1, optional=True)  # an OOM kill ends the whole kernel
            _write(folder / "pids.max", tasks)
    except OSError:
        remove_cgroup(made)
        raise
    return made


def _write(path: Path, value: int, *, optional: bool = False) -> None:
    if optional and not path.exists():  # swap accounting or oom.group not built into this kernel
        return
    path.write_text(str(value))


def _tasks(folder: Path) -> list[int]:
    with contextlib.suppress(OSError, ValueError):
        return [int(pid) for pid in (folder / "cgroup.procs").read_text().split()]
    return []


def remove_cgroup(cgroup: KernelCgroup) -> bool:
    """Kill whatever still runs in ``cgroup`` and remove its folders; False when one could not be
    removed in time (a task that will not die yet): the next :func:`sweep` takes it."""
    deadline = time.monotonic() + _REMOVE_WAIT
    left = [folder for folder in cgroup.folders if folder.exists()]
    while left:
        for folder in left:
            for pid in _tasks(folder):
                with contextlib.suppress(OSError):
                    os.kill(pid, signal.SIGKILL)
            try:
                folder.rmdir()
            except FileNotFoundError:
                pass
            except OSError as exc:
                if exc.errno != errno.EBUSY or time.monotonic() > deadline:
                    return False
        left = [folder for folder in left if folder.exists()]
        if left:
            time.sleep(0.05)
    return True


@contextlib.contextmanager
def kernel_cgroup(root: CgroupRoot | None, memory_bytes: int, tasks: int) -> Iterator[KernelCgroup | None]:
    """A kernel's cgroup for the block (None without ``root``), removed when the block ends, however."""
    if root is None:
        yield None
        return
    made = make_cgroup(root, memory_bytes, tasks)
    try:
        yield made
    finally:
        remove_cgroup(made)


def sweep(root: CgroupRoot) -> list[Path]:
    """Remove the kernel cgroups below ``root`` whose grader process is gone (their tasks killed first)."""
    removed: list[Path] = []
    names: set[str] = set()
    for parent in root.parents:
        with contextlib.suppress(OSError):
            names.update(p.name for p in parent.iterdir() if p.name.startswith(PREFIX) and p.is_dir())
    for name in sorted(names):
        pid = name[len(PREFIX):].partition("-")[0]
        folders = tuple(parent / name for parent in root.parents)
        if not pid.isdigit() or owner_alive(int(pid), next(f for f in folders if f.exists())):
            continue
        if remove_cgroup(KernelCgroup(root.version, folders)):
            removed.extend(folders)
    return removed
