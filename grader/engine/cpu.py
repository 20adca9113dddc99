"""CPU time of a kernel's whole process tree, read by the grader from outside the sandbox.

Cell time limits count CPU seconds, not wall-clock seconds: on a busy machine (a class graded with
``--jobs N``, a shared CI runner) a cell's wall time grows with the load but its CPU time does not,
so the same notebook gets the same verdict however busy the machine is. The kernel cannot lie about
it: the numbers come from the operating system, not from the student's process.
"""
from __future__ import annotations

import psutil

__all__ = ["CpuMeter", "tree_cpu_seconds"]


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
    """CPU seconds used by one process tree since the meter was started; never decreases."""

    def __init__(self, pid: int) -> None:
        self.pid = pid
        self._start = self._peak = tree_cpu_seconds(pid)

    def used(self) -> float:
        self._peak = max(self._peak, tree_cpu_seconds(self.pid))
        return self._peak - self._start
