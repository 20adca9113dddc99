"""A kernel's whole process tree, seen by the grader from outside the sandbox: its CPU time, the processes a
cell left behind, and its end.

Cell time limits count CPU seconds, not wall-clock seconds: on a busy machine (a class graded with
``--jobs N``, a shared CI runner) a cell's wall time grows with the load but its CPU time does not,
so the same notebook gets the same verdict however busy the machine is. The kernel cannot lie about
it: the numbers come from the operating system, not from the student's process. The wall-clock limits
that stop a cell that waits do not count the time the kernel waited for a CPU either (:class:`StallMeter`).
"""
from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterable
from pathlib import Path

import psutil

__all__ = ["CpuMeter", "CpuAccount", "StallMeter", "thread_waits", "Leftovers", "tree_cpu_seconds", "process_tree",
           "kill_all", "REQUEST", "NOTEBOOK"]

#: How many times :meth:`Leftovers.stop` lists and kills at most: a process forking while it is killed
#: leaves a child for the next round, and a killed process forks no more.
_KILL_ROUNDS = 20


def tree_cpu_seconds(pid: int) -> float:
    """User + system CPU seconds of process ``pid`` and its descendants, with the children they reaped.

    0.0 when ``pid`` is gone. A child that exited but was not yet reaped is missing until its parent
    reaps it (then it counts in the parent's ``children_*`` times), so readings can dip: see CpuMeter.
    """
    try:
        root = psutil.Process(pid)
        processes = [root, *root.children(recursive=True)]
    except psutil.Error:
        return 0.0
    total = 0.0
    for process in processes:
        try:
            times = process.cpu_times()
        except psutil.Error:  # exited between the listing and the read
            continue
        total += times.user + times.system + times.children_user + times.children_system
    return total


class CpuMeter:
    """CPU seconds used by one process tree since the meter was started; never decreases.

    ``cgroup_seconds``, where the kernel has a cgroup that counts CPU time, reads that count: it includes
    children the tree's times miss (one never reaped, because the kernel ignores ``SIGCHLD``, takes its
    times with it), and every process of the tree is in the cgroup from its start (none can leave it), so
    the count alone is read. The tree, whose listing reads every process of the machine, is walked only
    where there is no count (no cgroup, or a reading that failed), and the largest reading so far counts."""

    def __init__(self, pid: int, cgroup_seconds: Callable[[], float | None] | None = None) -> None:
        self.pid, self._cgroup = pid, cgroup_seconds
        self._start = self._peak = self._read()

    def _read(self) -> float:
        counted = self._cgroup() if self._cgroup is not None else None
        return counted if counted is not None else tree_cpu_seconds(self.pid)

    def used(self) -> float:
        self._peak = max(self._peak, self._read())
        return self._peak - self._start


def thread_waits(pids: Iterable[int], proc: Path = Path("/proc")) -> dict[int, int]:
    """Nanoseconds each thread of processes ``pids`` has waited to run, by thread id: runnable but not
    running, because other work had the CPUs or its cgroup's CPU quota was used up (the second field of
    ``/proc/<pid>/task/<tid>/schedstat``). Empty where the system does not say (not Linux)."""
    waits: dict[int, int] = {}
    for pid in pids:
        with contextlib.suppress(OSError):
            for task in (proc / str(pid) / "task").iterdir():
                with contextlib.suppress(OSError, ValueError, IndexError):
                    waits[int(task.name)] = int((task / "schedstat").read_text().split()[1])
    return waits


class StallMeter:
    """Seconds one kernel's processes spent waiting for a CPU since the meter was started; never decreases.

    The longest wait of any one thread: a cell runs on one thread, and threads waiting at the same time
    count once, so the reading is never more than the wall-clock time that passed. Time a thread waited
    is time it wanted to compute, which its CPU-time limit bounds: a cell that only waits (a sleep, a
    blocked read) waits for no CPU, and its wall-clock limit is not stretched."""

    def __init__(self, waits: Callable[[], dict[int, int]]) -> None:
        self._waits = waits
        self._start = waits()
        self._peak = 0.0

    def seconds(self) -> float:
        now = self._waits()
        longest = max((ns - self._start.get(tid, 0) for tid, ns in now.items()), default=0) / 1e9
        self._peak = max(self._peak, longest)
        return self._peak


#: Which bound :meth:`CpuAccount.left` is nearer: the running request's limit, or the notebook's budget.
REQUEST, NOTEBOOK = "request", "notebook"


class CpuAccount:
    """Every CPU second a kernel's processes use, from its first reading of ``used`` (a :meth:`CpuMeter.used`),
    charged to someone: each request is charged from the end of the request before it, so what ran between
    two requests (a thread or a process of the kernel's working while no cell runs) counts against the
    second; and everything together counts against the notebook's ``budget``."""

    def __init__(self, used: Callable[[], float], budget: float) -> None:
        self._used, self.budget = used, budget
        self._charged = used()

    def left(self, limit: float) -> tuple[float, str]:
        """The CPU seconds the running request may still use under its ``limit`` and the notebook's budget
        (negative once one is used up), and which of the two bounds it: REQUEST or NOTEBOOK."""
        used = self._used()
        request, notebook = limit - (used - self._charged), self.budget - used
        return (notebook, NOTEBOOK) if notebook <= request else (request, REQUEST)

    def settle(self) -> None:
        """A request ended: the next one is charged from now."""
        self._charged = self._used()


def process_tree(root: int | psutil.Process) -> list[psutil.Process]:
    """Process ``root`` (a pid, or a process seen earlier: then [] if its pid now names another) and its
    descendants now ([] when it is gone). List them before killing the root: once it is dead its orphans
    leave the tree."""
    try:
        process = psutil.Process(root) if isinstance(root, int) else root
        if not process.is_running():
            return []
        return [process, *process.children(recursive=True)]
    except psutil.Error:
        return []


def kill_all(processes: list[psutil.Process]) -> None:
    """SIGKILL each of ``processes`` that still runs (psutil checks it is the same process, not a new
    one with a reused pid)."""
    for process in processes:
        with contextlib.suppress(psutil.Error):
            process.kill()


def _processes(pids: list[int]) -> list[psutil.Process]:
    found = []
    for pid in pids:
        with contextlib.suppress(psutil.Error):
            found.append(psutil.Process(pid))
    return found


class Leftovers:
    """The processes of one kernel that are not the kernel's own: any that was not there when the kernel
    became ready (its sandbox's and the kernel process itself, before any student code ran). Listed from
    the kernel's cgroup where it has one (every process started in it, in a session of its own or not,
    reparented or not), else from its process tree. ipykernel's helpers are threads, not processes."""

    def __init__(self, pid: int, cgroup_tasks: Callable[[], list[int]] | None = None) -> None:
        self._pid, self._tasks = pid, cgroup_tasks
        self._own = set(self._list())

    def _list(self) -> list[psutil.Process]:
        return _processes(self._tasks()) if self._tasks is not None else process_tree(self._pid)

    def stop(self) -> int:
        """Kill every process that is not the kernel's own until none is left; how many were (an exited
        child nobody reaped yet is not running, and not counted)."""
        killed: set[psutil.Process] = set()
        for _ in range(_KILL_ROUNDS):
            new = [p for p in self._list() if p not in self._own and p not in killed and _running(p)]
            if not new:
                break
            kill_all(new)
            killed.update(new)
        return len(killed)


def _running(process: psutil.Process) -> bool:
    try:
        return process.status() != psutil.STATUS_ZOMBIE
    except psutil.Error:
        return False
