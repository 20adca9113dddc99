"""The worker processes of a batch: each grades one notebook of one student at a time.

A free worker takes the next notebook, so one student's notebooks run side by side and no worker idles
while another waits out a timeout. Each worker also reserves the notebook it will likely take next (the
first one the other workers will not take before it) and starts its kernel while the current one runs
(:class:`~grader.engine.runner.Prestarting`); a worker with nothing else to take takes a notebook another
reserved, whose kernel started ahead is then stopped unused. What can go wrong with processes is handled
here, not by the caller:

- **Results travel as files.** A worker writes its notebook's result to the batch's outbox folder and
  sends back only the file's name, a message far under the size a pipe writes at once: a worker killed
  at any moment cannot leave half a message in the pool's pipe, where the pool would wait for the rest
  for ever (a result with its pictures is often hundreds of KB).
- **A worker that dies** (a crash of the grader's own process) breaks its pool and every notebook in
  it. Notebooks that had not started are graded again in a new pool as if nothing happened; those that
  had started are each graded again in a worker of its own, and only a notebook that kills its own
  worker there ends with status ``error``.
- **Stopping.** Workers ignore SIGINT (Ctrl-C reaches the whole process group; the batch's process
  decides) and on SIGTERM kill their kernel and exit at once. The batch's process, interrupted (Ctrl-C,
  or SIGTERM as :class:`~grader.errors.Terminated`), ends its workers that way, waits for them, and
  sweeps what they left (temporary folders, kernel cgroups).
"""
from __future__ import annotations

import concurrent.futures as futures
import contextlib
import json
import os
import queue
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator, MutableSequence
from dataclasses import dataclass
from multiprocessing.process import BaseProcess
from pathlib import Path
from typing import Any, cast

import psutil

from .engine.cgroup import sweep as sweep_cgroups
from .engine.execute import kill_live_kernels
from .engine.runner import Prestarting
from .grade import GradingContext, error_notebook, kernel_ahead, notebook_outcome
from .model.results import NotebookResult
from .scratch import scratch_folder
from .scratch import sweep as sweep_scratch

if sys.platform.startswith("linux"):
    from multiprocessing.context import ForkServerContext as _StartMethod
else:
    from multiprocessing.context import SpawnContext as _StartMethod

__all__ = ["Task", "grade_in_workers"]

#: How long a worker told to stop may take to end before it is killed, in seconds.
_END_GRACE = 10.0


@dataclass(frozen=True)
class Task:
    """One notebook of one student, named ``key`` (unique in the batch); ``only``: the notebooks the
    student is graded on when not all of the course's (a single notebook handed to ``grade``)."""

    key: str
    student: str
    folder: Path
    notebook: str
    only: tuple[str, ...] | None = None

    def context(self, ctx: GradingContext) -> GradingContext:
        """The batch's grading context as it applies to this student."""
        return ctx.restricted(self.only)


#: Called with each task, its result and the seconds its worker spent on it.
Graded = Callable[[Task, NotebookResult, float], None]


def grade_in_workers(ctx: GradingContext, tasks: list[Task], jobs: int, graded: Graded,
                     worker_setup: Callable[[], None] | None = None) -> None:
    """Grade ``tasks`` in up to ``jobs`` worker processes, calling ``graded`` for every one of them, in
    the order they finish; see the module docstring. ``worker_setup`` (a test seam) runs once in each
    worker before it grades."""
    with scratch_folder() as outbox:
        pending = tasks
        while pending:
            broken = _run_pool(ctx, pending, jobs, graded, worker_setup, outbox)
            started = [t for t in broken if (outbox / f"{t.key}.started").exists()]
            if broken and not started:  # the workers die before they grade anything: no new pool would fare better
                for task in broken:
                    graded(task, error_notebook(task.context(ctx), task.notebook, RuntimeError(
                        "the grading workers died before they could grade (a crash of the grader's process)")), 0.0)
                return
            for task in started:  # on its own: a notebook that kills its worker there is the one at fault
                if _run_pool(ctx, [task], 1, graded, worker_setup, outbox):
                    graded(task, error_notebook(task.context(ctx), task.notebook, RuntimeError(
                        "the grading worker died on this notebook twice (a crash of the grader's process)")), 0.0)
            pending = [t for t in broken if t not in started]


#: A task's state in a pool's shared array: no worker has it, one reserved it as its next, one took it.
_FREE, _RESERVED, _TAKEN = 0, 1, 2


def claim(states: MutableSequence[int]) -> int | None:
    """The task a free worker takes now (marked taken): the first no worker has, else one reserved by another
    (which then finds it gone, :func:`take_reserved`); None when none is left. Called under the array's lock."""
    for wanted in (_FREE, _RESERVED):
        for index, state in enumerate(states):
            if state == wanted:
                states[index] = _TAKEN
                return index
    return None


def reserve(states: MutableSequence[int], others: int) -> int | None:
    """The task a worker that just took one will likely take next (marked reserved): the free one after the
    ``others`` the other workers take first, or the last free one; None when none is free."""
    free = [index for index, state in enumerate(states) if state == _FREE]
    if not free:
        return None
    index = free[min(others, len(free) - 1)]
    states[index] = _RESERVED
    return index


def take_reserved(states: MutableSequence[int], index: int) -> bool:
    """Take the task this worker reserved, unless a worker with nothing else to do took it meanwhile."""
    if states[index] != _RESERVED:
        return False
    states[index] = _TAKEN
    return True


@dataclass
class _WorkerState:
    """What a worker process keeps: the batch's context, the outbox it writes into, the pool's tasks, their
    shared states (:func:`claim`), the queue it tells finished tasks on, and how many workers the pool has."""

    ctx: GradingContext
    outbox: Path
    tasks: list[Task]
    states: Any  # multiprocessing's synchronized array of _FREE, _RESERVED, _TAKEN
    finished: Any  # multiprocessing's queue of task indexes
    workers: int


_WORKER: _WorkerState | None = None  # set once per worker process, by _init_worker
#: Seconds between a worker's checks that the batch's process still runs.
_WATCH_EVERY = 0.5
#: Seconds between the batch's checks that its workers still run while it waits for a result.
_POLL = 0.2


def _init_worker(ctx: GradingContext, setup: Callable[[], None] | None, outbox: Path, batch: int, tasks: list[Task],
                 states: Any, finished: Any, workers: int) -> None:
    global _WORKER
    _WORKER = _WorkerState(ctx, outbox, tasks, states, finished, workers)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _end_worker)
    if hasattr(signal, "pthread_sigmask"):  # blocked by the batch's process while it started the worker
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    threading.Thread(target=_watch_batch, args=(batch,), name="kinegrade-watch-batch", daemon=True).start()
    if setup is not None:
        setup()


def _watch_batch(pid: int) -> None:
    """End this worker, its kernel first, once the batch's process ``pid`` is gone. A batch killed with
    SIGKILL cannot end its workers (their parent is the fork server), which would go on grading for nobody
    and keep their kernel uids; the next batch sweeps what they leave."""
    try:
        batch = psutil.Process(pid)  # is_running() also tells a newer process with the same pid apart
        while batch.is_running() and batch.status() != psutil.STATUS_ZOMBIE:  # dead, not yet reaped
            time.sleep(_WATCH_EVERY)
    except psutil.Error:
        pass
    _end_worker(signal.SIGTERM, None)


def _end_worker(signum: int, _frame: object) -> None:
    try:
        kill_live_kernels()
    finally:
        os._exit(128 + signum)


def _work() -> None:
    """A worker's loop: take a task, reserve the next and tell the runner to start its kernel ahead, grade the
    task, go on with the reserved one if nobody took it (else stop the kernel started for it), until no task
    is left."""
    assert _WORKER is not None, "a worker's loop runs only in a worker that _init_worker set up"
    worker = _WORKER
    runner, lock = worker.ctx.options.runner, worker.states.get_lock()
    ahead = isinstance(runner, Prestarting)
    with lock:
        current = claim(worker.states)
    try:
        while current is not None:
            upcoming = None
            if ahead:
                with lock:
                    upcoming = reserve(worker.states, worker.workers - 1)
            if upcoming is not None:
                task = worker.tasks[upcoming]
                kernel_ahead(task.context(worker.ctx), task.folder, task.notebook)
            _grade_in_worker(worker.tasks[current])
            worker.finished.put(current)
            with lock:
                taken = upcoming is not None and take_reserved(worker.states, upcoming)
                current = upcoming if taken else claim(worker.states)
            if not taken and ahead:  # the kernel started for the reserved task (if any) is not used
                cast(Prestarting, runner).release()
    finally:
        if ahead:
            cast(Prestarting, runner).release()


def _grade_in_worker(task: Task) -> None:
    """Grade ``task`` into the outbox (``<key>.started`` first, then ``<key>.json``: the result and the
    seconds it took)."""
    assert _WORKER is not None, "a task runs only in a worker that _init_worker set up"
    ctx, outbox = task.context(_WORKER.ctx), _WORKER.outbox
    (outbox / f"{task.key}.started").touch()
    started = time.monotonic()
    try:
        record = notebook_outcome(ctx, task.student, task.folder, task.notebook).to_json(transport=True)
    except Exception as exc:  # the result itself would not serialise
        record = error_notebook(ctx, task.notebook, exc).to_json(transport=True)
    seconds = time.monotonic() - started
    staged = outbox / f"{task.key}.json.part"
    # a lone surrogate in a student's text must not lose the result: it travels escaped (ASCII only)
    staged.write_text(json.dumps({"seconds": seconds, "result": record}, ensure_ascii=True), encoding="utf-8")
    staged.replace(outbox / f"{task.key}.json")


def _read_result(outbox: Path, key: str) -> tuple[NotebookResult, float]:
    path = outbox / f"{key}.json"
    try:
        staged = json.loads(path.read_text(encoding="utf-8"))
        return NotebookResult.from_json(staged["result"]), float(staged["seconds"])
    finally:
        path.unlink(missing_ok=True)


class _WorkerContext(_StartMethod):
    """The start method of a batch's workers (forkserver on Linux, else spawn), keeping every process it
    makes: the pool's workers, which the executor launches through its context (``mp_context``, as its
    documentation says) and has no public way to list."""

    def __init__(self) -> None:
        super().__init__()
        self.started: list[BaseProcess] = []

    # multiprocessing's name; a method that makes the class's process, where the base has the class itself
    def Process(self, *args: Any, **kwargs: Any) -> BaseProcess:  # type: ignore[override]
        process = super().Process(*args, **kwargs)
        self.started.append(process)
        return process


def _run_pool(ctx: GradingContext, tasks: list[Task], jobs: int, graded: Graded,
              worker_setup: Callable[[], None] | None, outbox: Path) -> list[Task]:
    """Grade ``tasks`` in one pool of workers, each running :func:`_work`; returns those not finished because
    a worker died."""
    context = _WorkerContext()
    workers = min(jobs, len(tasks))
    states, finished = context.Array("b", len(tasks)), context.Queue()
    reported: set[int] = set()

    def report(index: int) -> None:
        task = tasks[index]
        reported.add(index)
        try:
            result, seconds = _read_result(outbox, task.key)
        except Exception as exc:  # the worker's answer could not be read back
            result, seconds = error_notebook(task.context(ctx), task.notebook, exc), 0.0
        graded(task, result, seconds)

    failed: BaseException | None = None
    with futures.ProcessPoolExecutor(max_workers=workers, initializer=_init_worker, mp_context=context,
                                     initargs=(ctx, worker_setup, outbox, os.getpid(), tasks, states, finished,
                                               workers)) as pool:
        try:
            loops = []
            # workers start here, and must not see a Ctrl-C before they ignore it; one may die while starting
            with _sigint_held(), contextlib.suppress(futures.process.BrokenProcessPool):
                loops += [pool.submit(_work) for _ in range(workers)]
            while loops and len(reported) < len(tasks):
                try:
                    report(finished.get(timeout=_POLL))
                except queue.Empty:
                    if all(loop.done() for loop in loops):
                        break
            for loop in loops:
                exc = loop.exception()
                if exc is not None and not isinstance(exc, futures.process.BrokenProcessPool):
                    failed = exc
        except KeyboardInterrupt:  # Ctrl-C or SIGTERM (Terminated): the workers end now, not after their notebooks
            _end_workers(pool, context.started, ctx)
            raise
        finally:
            finished.close()
    for index, task in enumerate(tasks):  # finished, but not told before the pool ended (a worker that died)
        if index not in reported and (outbox / f"{task.key}.json").exists():
            report(index)
    unfinished = [task for index, task in enumerate(tasks) if index not in reported]
    if failed is not None:  # the grader's own failure in a worker's loop: those it left are errors, not retried
        for task in unfinished:
            graded(task, error_notebook(task.context(ctx), task.notebook, failed), 0.0)
        return []
    return unfinished


@contextlib.contextmanager
def _sigint_held() -> Iterator[None]:
    """SIGINT held back (blocked, not lost) in this thread: processes started meanwhile inherit the mask
    and unblock it once they ignore SIGINT (:func:`_init_worker`); this process gets a Ctrl-C at the end."""
    if not hasattr(signal, "pthread_sigmask"):  # Windows: a worker is ended by TerminateProcess anyway
        yield
        return
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


def _end_workers(pool: futures.ProcessPoolExecutor, workers: list[BaseProcess], ctx: GradingContext) -> None:
    """End every worker of ``pool`` (``workers``) now (SIGTERM: each kills its kernel and exits; killed if it
    does not within _END_GRACE), start no further task, and sweep what the workers left."""
    processes = [process for process in workers if process.pid is not None]  # started
    for process in processes:
        process.terminate()
    pool.shutdown(wait=False, cancel_futures=True)
    deadline = time.monotonic() + _END_GRACE
    for process in processes:
        process.join(max(0.0, deadline - time.monotonic()))
        if process.is_alive():
            process.kill()
            process.join(1.0)
    sweep_scratch()
    if ctx.options.sandbox.cgroups:
        sweep_cgroups(ctx.options.sandbox.cgroups)
