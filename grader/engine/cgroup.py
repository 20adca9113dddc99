"""A memory cgroup of its own for each kernel: one limit for its whole process tree.

``RLIMIT_AS`` bounds one process: a kernel that forks, or keeps memory in SysV shared memory, a
``memfd`` or a tmpfs (none of which a process's address space holds), could otherwise take the host's
memory. A memory cgroup charges all of it (anonymous pages of every process in it, shmem and tmpfs
pages included) to one counter with one limit, the rubric's ``memory_mb``; past it the kernel's OOM
killer ends a process of that cgroup only. A pids limit bounds its tasks the same way. Where the ``cpu``
controller is there, a CPU quota (the rubric's ``cpus``, default one CPU) bounds the CPU all its
processes together may use, however many they are, and a low weight (:data:`CPU_SHARES`,
:data:`CPU_WEIGHT`) gives the grader's own processes the larger share: kernels share the CPU
equally, one cgroup against another, whatever number of processes each runs.

Kernel cgroups are made below the grader's own cgroup (so every limit the grader itself runs under
still holds), named ``kinegrade-<pid>-<token>`` after the grader process that made them: cgroup v1
(a ``memory`` and a ``pids`` hierarchy, each its own folder, and ``cpu`` and ``cpuacct`` where mounted,
apart or together) or cgroup v2 (one folder, whose parent must delegate the ``memory`` and ``pids``
controllers, and ``cpu`` where it has it). The kernel's launch command is wrapped so that
its first process joins the cgroup and only then execs the sandbox: nothing the student wrote runs
outside it. A cgroup is removed when its kernel is done (what is left in it killed first), and
:func:`sweep` removes those whose grader is gone. Where no cgroup can be made (not root, a container
without them) :func:`detect` says why and kernels run under their rlimits alone.
"""
from __future__ import annotations

import contextlib
import errno
import math
import os
import secrets
import signal
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from ..scratch import owner_alive

__all__ = ["cpu_quota", "usable_cpus", "CgroupRoot", "KernelCgroup", "detect", "make_cgroup", "remove_cgroup",
           "kernel_cgroup", "sweep", "PREFIX", "SANDBOX_TASKS", "CPU_SHARES", "CPU_WEIGHT", "CPU_PERIOD_US"]

PREFIX = "kinegrade-"
#: Tasks of the sandbox itself in a kernel's cgroup (bubblewrap's two processes), besides the kernel's own.
SANDBOX_TASKS = 4
_MOUNT = Path("/sys/fs/cgroup")
#: The controllers a kernel's cgroup needs (v1: a hierarchy each; v2: delegated to the grader's cgroup).
_V1 = ("memory", "pids")
#: The v1 hierarchies used where mounted, each told by a file of its own: the CPU quota and weight, and the
#: CPU count (v2 counts CPU time in every cgroup; its ``cpu`` controller gives the quota and weight).
_V1_OPTIONAL = {"cpu": "cpu.cfs_quota_us", "cpuacct": "cpuacct.usage"}
#: A kernel cgroup's CPU weight: half the default (v1 ``cpu.shares`` 1024, v2 ``cpu.weight`` 100), so that a
#: process of the grader's gets twice a kernel's share when both want the CPU, and a kernel on a machine busy
#: with other work is slowed no more than its wall-clock limits (4 times its CPU limits) allow for.
CPU_SHARES = 512
CPU_WEIGHT = 50
#: The period of the CPU quota, in microseconds (the kernel's default).
CPU_PERIOD_US = 100_000
#: How long removal waits for killed tasks to leave a cgroup before leaving it to the next sweep.
_REMOVE_WAIT = 5.0
#: Joins the cgroups given as arguments (their count first), then execs the rest: the kernel's command.
_JOIN = 'n=$1; shift; while [ "$n" -gt 0 ]; do echo $$ > "$1" || exit 125; shift; n=$((n - 1)); done; exec "$@"'


@dataclass(frozen=True)
class CgroupRoot:
    """Where this grader makes kernel cgroups: ``version`` 1 (a folder per hierarchy) or 2 (one folder), and
    the controllers of each folder in ``parents`` (v1: ``("memory",), ("pids",), ("cpu", "cpuacct")`` for
    two hierarchies mounted together; v2: all in one)."""

    version: int
    parents: tuple[Path, ...]
    controllers: tuple[tuple[str, ...], ...]

    @property
    def has_cpu(self) -> bool:
        """Whether kernels get a CPU quota and weight (the ``cpu`` controller is there)."""
        return any("cpu" in names for names in self.controllers)

    def cgroup(self, name: str) -> KernelCgroup:
        """The kernel cgroup called ``name`` below this root (made or not)."""
        return KernelCgroup(self.version, tuple(parent / name for parent in self.parents), self.controllers)


@dataclass(frozen=True)
class KernelCgroup:
    """One kernel's cgroup: its folder in each hierarchy (v1) or its one folder (v2), with their controllers."""

    version: int
    folders: tuple[Path, ...]
    controllers: tuple[tuple[str, ...], ...]

    def folder(self, controller: str) -> Path | None:
        """The folder of ``controller`` (None where this cgroup does not have it)."""
        return next((f for f, names in zip(self.folders, self.controllers) if controller in names), None)

    def wrap(self, command: list[str]) -> list[str]:
        """``command`` run by a shell that first joins this cgroup (exit status 125 if it cannot)."""
        procs = [str(folder / "cgroup.procs") for folder in self.folders]
        return ["/bin/sh", "-c", _JOIN, "kinegrade-cgroup", str(len(procs)), *procs, *command]

    def tasks(self) -> list[int]:
        """The processes in this cgroup now, by pid (as this process's PID namespace numbers them)."""
        return _tasks(self.folders[0])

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
            else:
                counted = self.folder("cpuacct")
                if counted is not None:
                    return int((counted / "cpuacct.usage").read_text()) / 1e9
        return None

    def oom_kills(self) -> int:
        """Processes the OOM killer ended in this cgroup so far (0 where the kernel does not say)."""
        memory = self.folder("memory") or self.folders[0]
        events = memory / ("memory.oom_control" if self.version == 1 else "memory.events")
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
        names = [*_V1, *(name for name, told_by in _V1_OPTIONAL.items()
                         if (mount / name / told_by).is_file() and name in own)]
        folders: dict[Path, list[str]] = {}  # cpu and cpuacct mounted together are one folder
        for name in names:
            folders.setdefault((mount / name).resolve() / own[name].lstrip("/"), []).append(name)
        return CgroupRoot(1, tuple(folders), tuple(tuple(v) for v in folders.values()))
    controllers = mount / "cgroup.controllers"
    if controllers.is_file() and "" in own:
        present = set(controllers.read_text().split())
        if not set(_V1) <= present:
            return f"cgroup v2 at {mount} lacks the controllers kernels need: {', '.join(sorted(set(_V1) - present))}"
        parent = mount / own[""].lstrip("/")
        delegated = parent / "cgroup.subtree_control"
        wanted = [*_V1, *(["cpu"] if "cpu" in present else [])]
        enabled = set(delegated.read_text().split())
        if not set(wanted) <= enabled:
            try:  # refused (EBUSY) when the grader's own cgroup holds processes, as a v2 leaf does
                delegated.write_text(" ".join(f"+{name}" for name in wanted if name not in enabled))
                enabled.update(wanted)
            except OSError as exc:
                enabled = set(delegated.read_text().split())  # what was delegated before the refusal
                if not set(_V1) <= enabled:
                    return (f"the grader's cgroup {parent} does not delegate the memory and pids controllers "
                            f"({exc.strerror or exc}); run the grader in a cgroup that does (e.g. systemd-run "
                            f"--scope -p Delegate=yes)")
        return CgroupRoot(2, (parent,), (tuple(name for name in wanted if name in enabled),))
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


def usable_cpus() -> int:
    """The CPUs this process may use: those it may run on (its affinity: ``taskset``, a cpuset), no more
    than its cgroup's CPU quota allows (a container's CPU limit), at least 1."""
    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    quota = cpu_quota()
    return max(1, min(cpus, math.ceil(quota)) if quota is not None else cpus)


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
        remove_cgroup(make_cgroup(found, 64 * 2**20, SANDBOX_TASKS, 1.0))
    except OSError as exc:
        return None, f"no kernel cgroup can be made below {found.parents[0]} ({exc.strerror or exc})"
    return found, ""


def make_cgroup(root: CgroupRoot, memory_bytes: int, tasks: int, cpus: float) -> KernelCgroup:
    """A new, empty cgroup of this process below ``root``, limited to ``memory_bytes`` (no swap), ``tasks``
    and, where ``root`` has the cpu controller, ``cpus`` CPUs at a low weight."""
    made = root.cgroup(f"{PREFIX}{os.getpid()}-{secrets.token_hex(4)}")
    quota = max(1000, round(cpus * CPU_PERIOD_US))  # the kernel's least quota is 1 ms a period
    try:
        for folder in made.folders:
            folder.mkdir()
        # every root has memory and pids (see _candidate), v2's in its one folder
        memory, pids = made.folder("memory") or made.folders[0], made.folder("pids") or made.folders[0]
        cpu = made.folder("cpu")
        if root.version == 1:
            _write(memory / "memory.limit_in_bytes", memory_bytes)
            _write(memory / "memory.memsw.limit_in_bytes", memory_bytes, optional=True)  # memory + swap
            if cpu is not None:
                _write(cpu / "cpu.cfs_period_us", CPU_PERIOD_US)
                try:
                    _write(cpu / "cpu.cfs_quota_us", quota)
                except OSError as exc:  # v1 refuses a quota over its parent's, whose quota then bounds it
                    if exc.errno != errno.EINVAL:
                        raise
                _write(cpu / "cpu.shares", CPU_SHARES)
        else:
            _write(memory / "memory.max", memory_bytes)
            _write(memory / "memory.swap.max", 0, optional=True)
            _write(memory / "memory.oom.group", 1, optional=True)  # an OOM kill ends the whole kernel
            if cpu is not None:
                _write(cpu / "cpu.max", f"{quota} {CPU_PERIOD_US}")
                _write(cpu / "cpu.weight", CPU_WEIGHT)
        _write(pids / "pids.max", tasks)
    except OSError:
        remove_cgroup(made)
        raise
    return made


def _write(path: Path, value: int | str, *, optional: bool = False) -> None:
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
def kernel_cgroup(root: CgroupRoot | None, memory_bytes: int, tasks: int, cpus: float) -> Iterator[KernelCgroup | None]:
    """A kernel's cgroup for the block (None without ``root``), removed when the block ends, however."""
    if root is None:
        yield None
        return
    made = make_cgroup(root, memory_bytes, tasks, cpus)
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
        stale = root.cgroup(name)
        if not pid.isdigit() or owner_alive(int(pid), next(f for f in stale.folders if f.exists())):
            continue
        if remove_cgroup(stale):
            removed.extend(stale.folders)
    return removed
