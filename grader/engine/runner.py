"""The runner seam: what runs one notebook and its harness, and hands back what came out.

``grade_notebook`` calls ``GradingOptions.runner`` and nothing of the kernel itself. The grader's one
runner is :data:`run_in_kernel`: a fresh kernel in the sandbox, in a scratch folder and a kernel cgroup
of its own, both removed however the run ends. The command line never grades with another; the kit's
tests hand an in-process fake (``tests/helpers.py``) to the tests whose subject is not the kernel
(reports, result keys, shards, the command line, workflows), so that those start none.

A runner may also start kernels ahead (:class:`Prestarting`): told which kernel the next notebook of the
process needs (:meth:`~Prestarting.ahead`), it starts that one, in its own sandbox, folder and cgroup,
while the current notebook runs, and the next run takes it when it asks for the same kernel; a kernel
started ahead that no run takes is stopped (:meth:`~Prestarting.release`, a run that asks for another,
the process's exit), and one that failed to start is started again by its run. Told ``now``, it starts the
kernel at once, in a thread, while the caller prepares the run (``grade_notebook``, once the notebook passed
its scan, for a kernel that did not start ahead: ``check``'s, a student's or a worker's first).
"""
from __future__ import annotations

import asyncio
import atexit
import concurrent.futures
import contextlib
import functools
import threading
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol, runtime_checkable

import nbformat

from ..boundary import Boundary
from ..model.cases import Case
from ..rubric import NotebookRubric
from ..scratch import scratch_folder
from .cgroup import SANDBOX_TASKS, KernelCgroup, kernel_cgroup
from .client import SandboxedKernelManager
from .execute import Execution, run_notebook, start_kernel, stop_kernel, stop_kernel_if_live
from .kernel import KernelLaunch, prepare_kernel, workspace_digest
from .sandbox import Sandbox

__all__ = ["NotebookRunner", "Prestarting", "KernelRequest", "KernelRunner", "run_in_kernel"]


class NotebookRunner(Protocol):
    """Runs ``nb`` (read from ``folder``, with the course's ``data`` beside it) and then the harness for
    ``cases`` (by function; each function's outputs brought back with its codec in ``codecs``, default
    ``"numbers"``; what fails to decode is noted in ``boundary``); returns the execution and notes on
    what the run left out. A runner pickles: it travels to a batch's worker processes inside the grading
    options."""

    def __call__(self, nb: nbformat.NotebookNode, rubric: NotebookRubric, cases: dict[str, list[Case]],
                 sandbox: Sandbox, folder: Path, data: Path, codecs: Mapping[str, str],
                 boundary: Boundary) -> tuple[Execution, list[str]]:
        ...


@dataclass(frozen=True)
class KernelRequest:
    """What a notebook's kernel is made of: its rubric (limits, import policy), the sandbox, the submission
    folder it runs in and the course's data. Two runs that ask for equal requests get equal kernels."""

    rubric: NotebookRubric
    sandbox: Sandbox
    folder: Path
    data: Path


@runtime_checkable
class Prestarting(Protocol):
    """A runner that can start the kernel of the next notebook while the current one runs."""

    def ahead(self, request: KernelRequest, now: bool = False) -> None:
        """The next run of this process will likely ask for ``request``: its kernel may start during the
        run that comes first; with ``now`` (no run is under way, the next run is that one), at once, unless it
        started ahead already, beside what the caller does before that run (loading references, cases)."""

    def release(self) -> None:
        """Stop any kernel started ahead that no run took, and forget what :meth:`ahead` said."""


class _Ahead:
    """A kernel started ahead: its request, launch, notes, manager, and the folder and cgroup it owns."""

    def __init__(self, request: KernelRequest) -> None:
        self.request = request
        self.resources = contextlib.ExitStack()
        self.km: SandboxedKernelManager | None = None
        self.launch: KernelLaunch | None = None
        self.notes: list[str] = []
        self.cgroup: KernelCgroup | None = None
        self.slot = 0

    def stop(self) -> None:
        """Stop the kernel (when it started), then remove its folder and cgroup."""
        try:
            if self.km is not None:
                stop_kernel(self.km)
        finally:
            self.resources.close()


def _cgroup_of(rubric: NotebookRubric, sandbox: Sandbox) -> contextlib.AbstractContextManager[KernelCgroup | None]:
    return kernel_cgroup(sandbox.cgroups, rubric.limits.memory_mb * 2**20, rubric.limits.processes + SANDBOX_TASKS,
                         rubric.limits.cpus)


class KernelRunner:
    """The grader's runner (:class:`NotebookRunner`, :class:`Prestarting`): a fresh kernel in the sandbox per
    notebook, its processes bounded together by a kernel cgroup where the sandbox has them; the kernel of
    the notebook named by :meth:`ahead` is started while the current one runs. A notebook in a nested folder
    runs in that folder, as it would on the student's machine. One instance per process: it pickles as the
    module's own, and what it started never travels."""

    def __init__(self) -> None:
        self._next: KernelRequest | None = None
        self._ready: _Ahead | None = None
        self._slot = 0  # the uid slot of the kernel running now (prepare_kernel): the next one takes the other
        self._starting: concurrent.futures.Future[None] | None = None  # a start begun by ahead(now=True)

    def __reduce__(self) -> str:
        return "run_in_kernel"

    def ahead(self, request: KernelRequest, now: bool = False) -> None:
        if not now:
            self._next = request
            return
        self._started()
        if self._ready is not None and self._ready.request == request:  # started ahead during the run before
            return
        ready, self._ready = self._ready, None
        if ready is not None:
            ready.stop()
        # no other kernel of this process is alive now: slot 0
        self._starting = asyncio.run_coroutine_threadsafe(self._start_ahead(request, 0), _starter())

    def _started(self) -> None:
        """Wait for a start begun by ``ahead(now=True)``: what it started is then ``_ready``; what failed to start
        is started again by its run."""
        starting, self._starting = self._starting, None
        if starting is not None:
            with contextlib.suppress(Exception):
                starting.result()

    def release(self) -> None:
        self._started()
        self._next = None
        ready, self._ready = self._ready, None
        if ready is not None:
            ready.stop()

    def _take(self, request: KernelRequest) -> _Ahead | None:
        """The kernel started ahead for ``request``, now the caller's; one started for another request, or with
        files other than the submission's now (changed since they were copied), is stopped."""
        self._started()
        ready, self._ready = self._ready, None
        if ready is None:
            return None
        if ready.request != request or (ready.launch is not None
                                        and ready.launch.contents != workspace_digest(request.folder)):
            ready.stop()
            return None
        return ready

    @staticmethod
    def _prepare_ahead(ahead: _Ahead) -> None:
        """The blocking part of a start ahead (in a thread): its scratch folder, its cgroup, its workspace."""
        request = ahead.request
        tmp = ahead.resources.enter_context(scratch_folder())
        ahead.cgroup = ahead.resources.enter_context(_cgroup_of(request.rubric, request.sandbox))
        ahead.launch, ahead.notes = prepare_kernel(request.sandbox, request.rubric, request.folder, request.data,
                                                   tmp, ahead.cgroup, ahead.slot)

    async def _start_ahead(self, request: KernelRequest, slot: int) -> None:
        """Start the kernel of ``request`` (as the uid of ``slot``) and keep it for the run that asks for it; on
        any failure (or when cancelled) what was started is stopped and its folder and cgroup removed. What
        blocks (files, the cgroup) runs in a thread, so that the running notebook's watchdog keeps its pace."""
        ahead = _Ahead(request)
        ahead.slot = slot
        try:
            await _in_thread(self._prepare_ahead, ahead)
            assert ahead.launch is not None
            ahead.km = await start_kernel(request.sandbox, ahead.launch, request.rubric)
        except BaseException:
            await _in_thread(ahead.resources.close)
            raise
        self._ready = ahead

    def __call__(self, nb: nbformat.NotebookNode, rubric: NotebookRubric, cases: dict[str, list[Case]],
                 sandbox: Sandbox, folder: Path, data: Path, codecs: Mapping[str, str],
                 boundary: Boundary) -> tuple[Execution, list[str]]:
        request = KernelRequest(rubric, sandbox, folder, data)
        ahead = self._take(request)
        # no other kernel of this process is alive now but the one taken: a fresh one takes slot 0
        self._slot = ahead.slot if ahead is not None else 0
        upcoming, self._next = self._next, None
        if upcoming == request:  # said for a run that came later than told (the one between did not run)
            upcoming = None
        alongside = functools.partial(self._start_ahead, upcoming, 1 - self._slot) if upcoming is not None else None
        # both removed however the run ends; a dead worker's are swept by the next batch
        with contextlib.ExitStack() as stack:
            if ahead is not None and ahead.launch is not None:
                stack.enter_context(ahead.resources)
                launch, notes, cgroup, started = ahead.launch, ahead.notes, ahead.cgroup, ahead.km
                if started is not None:  # the run stops it; if it is interrupted before it begins, this does
                    stack.callback(stop_kernel_if_live, started)
            else:
                tmp = stack.enter_context(scratch_folder())
                cgroup = stack.enter_context(_cgroup_of(rubric, sandbox))
                launch, notes = prepare_kernel(sandbox, rubric, folder, data, tmp, cgroup)
                started = None
            execution = run_notebook(nb, rubric, cases, sandbox, launch, codecs, boundary, started=started,
                                     alongside=alongside)
            killed = cgroup.oom_kills() if cgroup else 0
        if killed:
            notes.append(f"the kernel's processes together went over the memory limit of {rubric.limits.memory_mb} "
                         f"MB: {killed} of them {'was' if killed == 1 else 'were'} killed")
        return execution, notes


@functools.cache
def _starter() -> asyncio.AbstractEventLoop:
    """The event loop of this process's thread that starts kernels told ``now``, running as long as the process:
    bubblewrap dies with the thread that started it (``--die-with-parent`` is the parent-death signal, which
    follows the starting thread), so that thread must outlive the kernels it starts."""
    loop = asyncio.new_event_loop()
    threading.Thread(target=loop.run_forever, name="kinegrade-kernel-starter", daemon=True).start()
    return loop


async def _in_thread(work: Callable[..., object], *args: object) -> None:
    """Run ``work(*args)`` in a thread and wait for it to end, even when cancelled meanwhile (the cancellation
    is raised once it has ended): what it made is then known, and the caller removes it."""
    done = asyncio.ensure_future(asyncio.to_thread(work, *args))
    cancelled = False
    while not done.done():
        try:
            await asyncio.shield(done)
        except asyncio.CancelledError:
            cancelled = cancelled or not done.done()
    if cancelled:
        raise asyncio.CancelledError
    done.result()


#: The grader's runner: this process's one :class:`KernelRunner`.
run_in_kernel = KernelRunner()
atexit.register(run_in_kernel.release)
