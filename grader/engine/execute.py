"""Stage 2b: run one notebook in a fresh kernel, then its harness cells, and collect the raw outputs.

One small core over nbclient: a kernel manager whose command is the sandbox's and a notebook client that
treats every message as hostile (:mod:`.client`), and a loop over the notebook's code cells (a cell that
raises does not stop the notebook) followed by one harness cell per graded function. Time limits of cells
and harness cells count the kernel's CPU seconds (:mod:`.cpu`), so a busy machine does not change a
verdict; a cell that waits without computing is stopped after ``WAIT_FACTOR`` times its limit in
wall-clock time, and so is a notebook past its ``notebook_timeout``: wall-clock time the kernel spent
waiting for a CPU (a busy machine, its CPU quota) does not count there either. Both are measured by the
grader's own clock around each request, never by waiting for a message, so a kernel that keeps sending
cannot hold a request open. Every CPU second of the kernel's processes from the moment it is ready is
charged: a request's from the end of the request before it (what ran between the two counts against it),
and all of them against the notebook's CPU budget (the rubric's ``cpu_seconds``), past which the notebook
is stopped. The processes a request leaves running when it ends (any beyond the kernel's own) are killed
then, with a note naming the cell. A cell past its limit is interrupted and recorded like a cell that
raised, and the notebook goes on; a kernel that does not answer the interrupt within ``_INTERRUPT_GRACE``,
the whole notebook past its deadline or CPU budget, a kernel that broke the message protocol, or a dead
kernel ends the run: the kernel's process tree is killed and the outcome says why. Nothing here judges
outputs.
"""
from __future__ import annotations

import asyncio
import contextlib
import json
import re
import time
from collections.abc import Awaitable, Callable, Coroutine, Mapping
from dataclasses import dataclass
from enum import Enum
from typing import Any, TypeVar

import nbformat
import psutil
from nbclient.exceptions import DeadKernelError

from ..boundary import Boundary
from ..errors import KernelStartError
from ..model.cases import Case
from ..model.values import Missing
from ..notebooks import cell_name
from ..rubric import NotebookRubric
from .client import HARNESS_OUTPUT_CAP, GuardedClient, KernelFault, SandboxedKernelManager, kernel_pid
from .cpu import NOTEBOOK, CpuAccount, CpuMeter, Leftovers, StallMeter, kill_all, process_tree, thread_waits
from .harness import clean_traceback, decode_outputs, harness_source, new_token, restore_order, send_order
from .iopub import clean_text
from .kernel import KernelLaunch, read_log_tail
from .sandbox import Sandbox

__all__ = ["CellError", "Outcome", "Execution", "run_notebook", "start_kernel", "stop_kernel", "stop_kernel_if_live",
           "kill_live_kernels"]

_T = TypeVar("_T")
_ANSI = re.compile(r"\x1b\[[0-9;]*[A-Za-z]")
#: How long a kernel has to answer an interrupt before its notebook is given up.
_INTERRUPT_GRACE = 10.0
#: A cell's wall-clock limit is this many times its CPU-time limit: it stops cells that wait (sleep,
#: a blocked read) and use no CPU. Time the kernel waited for a CPU is not counted, so a computing cell
#: reaches its CPU limit first however busy the machine is.
WAIT_FACTOR = 4
#: The kernels this process runs now (the running one, the next one started ahead, or none): what
#: :func:`kill_live_kernels` ends.
_LIVE: dict[SandboxedKernelManager, psutil.Process] = {}
#: How often the watchdog reads the kernel's CPU time, in seconds, at most and at least: near the limit it
#: wakes as the time left would run out at twice the rate the kernel used CPU since the last reading, so
#: that the interrupt comes within about _CPU_POLL_MIN of the limit, not on average half a poll after it.
_CPU_POLL = 0.2
_CPU_POLL_MIN = 0.01


@dataclass(frozen=True)
class CellError:
    """An exception raised by one of the student's cells (the notebook went on)."""

    index: int
    ename: str
    evalue: str
    traceback: str


class Outcome(str, Enum):
    """How a notebook run ended: every cell and harness cell ran, or the run was stopped."""

    RAN = "ran"
    TIMEOUT = "timeout"
    CRASHED = "crashed"


@dataclass(frozen=True)
class Execution:
    """What running one notebook produced, and how the run ended (``outcome``)."""

    outcome: Outcome
    message: str
    outputs: dict[str, list[Any]]
    cell_errors: tuple[CellError, ...] = ()
    truncated: bool = False
    seconds: float = 0.0
    #: Notes on kernel output that was dropped as malformed (at most a few).
    dropped: tuple[str, ...] = ()
    #: Notes on processes a cell left running when it ended, which were stopped (one per cell).
    stopped: tuple[str, ...] = ()


def _cell_error(index: int, cell: nbformat.NotebookNode) -> CellError | None:
    for output in cell.get("outputs", []):
        if output.get("output_type") == "error":
            tb = clean_traceback(_ANSI.sub("", "\n".join(output.get("traceback", []))))
            return CellError(index, str(output.get("ename")), str(output.get("evalue"))[:500], tb[-2500:])
    return None


def kill_live_kernels() -> None:
    """Kill the process tree of every kernel this process runs: for a process about to end at once (a
    worker told to stop), whose ``finally`` clauses will not run. Safe in a signal handler."""
    for process in list(_LIVE.values()):
        kill_all(process_tree(process))


def _register(km: SandboxedKernelManager) -> None:
    """Note the kernel ``km`` just started as live, by its process (a pid alone could name another one
    by the time it is killed)."""
    pid = kernel_pid(km)
    with contextlib.suppress(psutil.Error):
        if pid is not None:
            _LIVE[km] = psutil.Process(pid)


def run_notebook(nb: nbformat.NotebookNode, rubric: NotebookRubric, cases: dict[str, list[Case]],
                 sandbox: Sandbox, launch: KernelLaunch, codecs: Mapping[str, str] | None = None,
                 boundary: Boundary | None = None, *, started: SandboxedKernelManager | None = None,
                 alongside: Callable[[], Awaitable[None]] | None = None) -> Execution:
    """Run ``nb`` and then the harness for ``cases`` (by function, each function's outputs brought back
    with its codec in ``codecs``, default ``"numbers"``; what fails to decode is noted in ``boundary``);
    see the module docstring. ``started``: the kernel of ``launch``, started ahead by :func:`start_kernel`
    (the run then owns it and stops it); ``alongside``: work (the next notebook's kernel start) run while this
    notebook runs, awaited before the run returns and cancelled with it."""
    return _run_to_end(_run(nb, rubric, cases, sandbox, launch, codecs or {}, boundary or Boundary(), started,
                            alongside))


def stop_kernel(km: SandboxedKernelManager) -> None:
    """Stop a kernel started by :func:`start_kernel` that no run took: its process tree killed, its sockets
    closed (the caller removes its folders and cgroup afterwards)."""
    _run_to_end(_stop(km, None))


def stop_kernel_if_live(km: SandboxedKernelManager) -> None:
    """:func:`stop_kernel` for a kernel handed to a run, unless the run stopped it: a run interrupted
    before its first step never reaches its own ``finally``."""
    if km in _LIVE:
        stop_kernel(km)


def _run_to_end(run: Coroutine[Any, Any, _T]) -> _T:
    """``asyncio.run`` that ends the run first when the process is stopped: a KeyboardInterrupt (Ctrl-C,
    or SIGTERM as :class:`~grader.errors.Terminated`) raised while the loop waits cancels the run, whose
    clean-up (the kernel stopped, its requests settled) runs to its end before the interrupt goes on."""
    loop = asyncio.new_event_loop()
    loop.set_exception_handler(_unless_interrupt)
    task = loop.create_task(run)
    try:
        try:
            return loop.run_until_complete(task)
        except KeyboardInterrupt:
            if not task.done():
                task.cancel()
                with contextlib.suppress(asyncio.CancelledError):
                    loop.run_until_complete(task)
            raise
    finally:
        try:
            loop.run_until_complete(loop.shutdown_asyncgens())
            loop.run_until_complete(loop.shutdown_default_executor())
        finally:
            loop.close()


def _unless_interrupt(loop: asyncio.AbstractEventLoop, context: dict[str, Any]) -> None:
    """The loop's handler of errors nobody awaited, but for an interrupt: raised in a task's step, it is
    raised to the caller of the run as well, so the task that kept it is not worth a report."""
    if not isinstance(context.get("exception"), KeyboardInterrupt):
        loop.default_exception_handler(context)


def _encodable_copy(nb: nbformat.NotebookNode) -> nbformat.NotebookNode:
    """A copy of ``nb`` whose cell sources UTF-8 can encode (lone surrogates replaced): the kernel is
    sent them, and messages quote them."""
    copy = nbformat.from_dict(json.loads(json.dumps(nb)))
    for cell in copy.cells:
        if isinstance(cell.get("source"), str):
            cell.source = clean_text(cell.source)
    return copy


def _client(nb: nbformat.NotebookNode, km: SandboxedKernelManager, rubric: NotebookRubric) -> GuardedClient:
    # timeout=None: nbclient keeps no clock of its own (see .client); _Run.execute bounds every request
    return GuardedClient(nb, km, rubric.limits, timeout=None, allow_errors=True, startup_timeout=60,
                         shutdown_kernel="immediate", iopub_timeout=10, record_timing=False)


async def _start(client: GuardedClient, sandbox: Sandbox, launch: KernelLaunch) -> None:
    """Start the kernel of ``launch`` for ``client`` and note it as live (it is not ready yet)."""
    with launch.log_path.open("xb") as log:  # the kernel's stdout/stderr, bounded by its file-size limit
        # Not nbclient's async_setup_kernel: its SIGINT and SIGTERM handlers shut the kernel down and let
        # the grading go on, so a grader being stopped recorded the notebook it was running as crashed.
        await client.async_start_new_kernel(env=sandbox.environment(launch), cwd=str(launch.workdir),
                                            stdout=log, stderr=log)
    assert isinstance(client.km, SandboxedKernelManager)
    _register(client.km)


async def start_kernel(sandbox: Sandbox, launch: KernelLaunch, rubric: NotebookRubric) -> SandboxedKernelManager:
    """Start the kernel of ``launch`` ahead of its run, as :func:`run_notebook` would, and note it as live: its
    process up and its sockets pinned, no code of the notebook's run yet (its CPU time and processes are
    counted from the moment its run finds it ready). Hand it to ``run_notebook(started=...)``, or stop it with
    :func:`stop_kernel`; when its start fails, what it started is stopped and the error raised."""
    km = SandboxedKernelManager(sandbox, launch)
    try:
        await _start(_client(nbformat.v4.new_notebook(), km, rubric), sandbox, launch)
    except BaseException:
        await _stop(km, None)
        raise
    return km


async def _run(nb: nbformat.NotebookNode, rubric: NotebookRubric, cases: dict[str, list[Case]], sandbox: Sandbox,
               launch: KernelLaunch, codecs: Mapping[str, str], boundary: Boundary,
               started: SandboxedKernelManager | None = None,
               alongside: Callable[[], Awaitable[None]] | None = None) -> Execution:
    began = time.monotonic()
    km = started or SandboxedKernelManager(sandbox, launch)
    client = _client(_encodable_copy(nb), km, rubric)
    submitted = _encodable_copy(nb)
    run = _Run(client, rubric, cases, began + rubric.notebook_timeout, submitted, codecs, boundary)
    beside = asyncio.ensure_future(alongside()) if alongside else None
    try:
        if started is None:
            await _start(client, sandbox, launch)
        await client.async_start_new_kernel_client()
        run.kernel_ready()
        await run.cells()
        await run.harness()
    except _NotebookDeadline as exc:
        run.stop(Outcome.TIMEOUT, f"the notebook ran past its time limit of {rubric.notebook_timeout:g} s "
                                  f"(at {cell_name(submitted, exc.index)})")
    except _OverBudget as exc:
        run.stop(Outcome.TIMEOUT, f"the notebook used up its CPU budget of {rubric.limits.cpu_seconds:g} s (all "
                                  f"the kernel's processes together) at {cell_name(submitted, exc.index)}")
    except (_PastWallClock, _KernelUnresponsive):
        run.stop(Outcome.TIMEOUT, f"{cell_name(submitted, run.at)} ran past the time limit of {rubric.cell_timeout:g} s "
                                  f"and the kernel did not answer the interrupt")
    except KernelFault as exc:
        run.stop(Outcome.CRASHED, f"the kernel broke the grader's message protocol while running "
                                  f"{cell_name(submitted, run.at)}: {exc.reason}")
    except DeadKernelError:
        run.stop(Outcome.CRASHED, f"the kernel died while running {cell_name(submitted, run.at)} (over the memory "
                                  f"limit of {rubric.limits.memory_mb} MB, os._exit, or a crash)")
    except (RuntimeError, OSError, TimeoutError) as exc:
        if run.current is None:
            tail = read_log_tail(launch.log_path)
            raise KernelStartError(f"the kernel did not start ({type(exc).__name__}: {exc}). "
                                   f"Its last output:\n{tail}") from exc
        run.stop(Outcome.CRASHED, f"the kernel stopped responding at {cell_name(submitted, run.at)}: "
                                  f"{type(exc).__name__}: {exc}")
    except BaseException as exc:
        if beside is not None and not isinstance(exc, Exception):  # the grader is stopped: no next kernel
            beside.cancel()
        raise
    finally:
        await _ensure_stopped(client, km)
        ended = time.monotonic()
        if beside is not None:  # the next kernel's start: it ends by itself (its own limits), or is cancelled
            await asyncio.wait({beside})
            if not beside.cancelled():
                beside.exception()  # retrieved: what failed to start ahead is started again in its own run
        await _settle_others()
    return Execution(run.outcome, run.message, run.outputs, tuple(run.errors), client.truncated,
                     ended - began, tuple(client.dropped) + _invalid(client.nb), tuple(run.stopped))


class _Run:
    """The state of one notebook run: which cell is running, what came back, how it ended."""

    def __init__(self, client: GuardedClient, rubric: NotebookRubric, cases: dict[str, list[Case]],
                 deadline: float, submitted: nbformat.NotebookNode, codecs: Mapping[str, str],
                 boundary: Boundary | None = None) -> None:
        self.client, self.rubric, self.cases, self.deadline, self.codecs = client, rubric, cases, deadline, codecs
        self.boundary = boundary or Boundary()  # where what fails to decode is noted
        self.submitted = submitted  # as the student saved it: cells are named by their saved counts
        self.outputs: dict[str, list[Any]] = {}
        #: Whether a harness cell of this run has defined the token-named harness function (the first does).
        self._harness_defined = False
        self.errors: list[CellError] = []
        self.outcome, self.message = Outcome.RAN, ""
        self.current: int | None = None
        self.stopped: list[str] = []
        #: The kernel's CPU seconds and its processes beyond its own, from kernel_ready on (None: not
        #: measurable, a remote kernel: the clock alone).
        self.cpu: CpuAccount | None = None
        self.leftovers: Leftovers | None = None
        self.stall: StallMeter | None = None

    def kernel_ready(self) -> None:
        """Start counting: the kernel answers, and no student code has run yet. Its CPU time from now on
        and every process beyond those it has now are the student's."""
        km = self.client.km
        pid = kernel_pid(km)
        if not pid:  # no process to measure (a remote kernel): the clock alone
            return
        cgroup = km.launch.cgroup if isinstance(km, SandboxedKernelManager) else None
        self.cpu = CpuAccount(CpuMeter(pid, cgroup.cpu_seconds if cgroup else None).used, self.rubric.limits.cpu_seconds)
        self.leftovers = Leftovers(pid, cgroup.tasks if cgroup else None)
        processes = cgroup.tasks if cgroup else (lambda: [p.pid for p in process_tree(pid)])
        self.stall = StallMeter(lambda: thread_waits(processes()))

    def stalled(self) -> float:
        """Seconds the kernel waited for a CPU since it was ready (0 where not measured)."""
        return self.stall.seconds() if self.stall is not None else 0.0

    def time_left(self) -> float:
        """Seconds left before the notebook's deadline, not counting the time the kernel waited for a CPU."""
        left = self.deadline - time.monotonic()
        return left + self.stalled() if left <= 0 else left

    @property
    def at(self) -> int:
        """The cell running now (-1 before the first)."""
        return -1 if self.current is None else self.current

    def stop(self, outcome: Outcome, message: str) -> None:
        """End the run: every case without an output yet gets none, with the reason."""
        self.outcome, self.message = outcome, message
        missing = Missing(f"not tested: {message}")
        for function, function_cases in self.cases.items():
            got = self.outputs.get(function) or [_PENDING] * len(function_cases)
            self.outputs[function] = [missing if value is _PENDING else value for value in got]

    async def cells(self) -> None:
        """Run the student's code cells in order; an exception in one does not stop the others."""
        limit = self.rubric.cell_timeout
        for index, cell in enumerate(self.client.nb.cells):
            if cell.cell_type != "code":
                continue
            self.current = index
            if self.time_left() <= 0:
                raise _NotebookDeadline(index)
            try:
                used_up = await self.execute(cell, index, limit)
            except _PastWallClock:
                if self.time_left() <= 0:
                    raise _NotebookDeadline(index) from None
                await self.interrupt(index)
                name = cell_name(self.submitted, index)
                self.errors.append(CellError(index, "TimeoutError", f"{name} ran past {limit * WAIT_FACTOR:g} s of "
                                             f"wall-clock time and was interrupted (waiting for something?)", ""))
                continue
            if used_up:
                name = cell_name(self.submitted, index)
                self.errors.append(CellError(index, "TimeoutError", f"{name} ran past {limit:g} s of CPU "
                                             f"time and was interrupted (an endless loop?)", ""))
                continue
            error = _cell_error(index, cell)
            if error:
                self.errors.append(error)

    async def execute(self, cell: nbformat.NotebookNode, index: int, cpu_limit: float, *,
                      store_history: bool = True, label: str = "") -> bool:
        """Run one cell with ``cpu_limit`` seconds of the kernel's CPU time; True when it used them up.

        The grader's own clock bounds the request, whatever the kernel sends meanwhile: past its wall-clock
        limit (``WAIT_FACTOR`` times ``cpu_limit``, never past the notebook's deadline; time the kernel waited
        for a CPU not counted) the request is abandoned and _PastWallClock raised. A watchdog reads the CPU
        time of the kernel's processes, counted from the end of the request before, and interrupts the kernel
        at ``cpu_limit``; past the notebook's CPU budget it ends the request (_OverBudget), and it also ends
        it when the client found the kernel at fault (KernelFault). A request that ended is settled (see
        _settle); ``label`` names the cell in its note (default: the student's cell ``index``).
        """
        client = self.client
        if client.fault:  # found between requests (a channel cut): the kernel gets no more
            raise KernelFault(client.fault)
        limit, began, stalled = cpu_limit * WAIT_FACTOR, time.monotonic(), self.stalled()
        running = asyncio.ensure_future(client.async_execute_cell(cell, index, store_history=store_history))
        watchdog = asyncio.ensure_future(self._watch(cpu_limit))
        wall = min(limit, self.time_left())
        while wall > 0:
            await asyncio.wait({running, watchdog}, timeout=max(wall, _CPU_POLL), return_when=asyncio.FIRST_COMPLETED)
            if running.done() or watchdog.done():
                break
            # the clock ran out: what of it the kernel spent waiting for a CPU is given back (a kernel that
            # waits for a CPU wants to compute, which its CPU limit bounds)
            waited = time.monotonic() - began - (self.stalled() - stalled)
            wall = min(limit - waited, self.time_left())
        if running.done():
            watchdog.cancel()
            running.result()  # DeadKernelError, KernelFault, ... as the client raised them
            if client.fault:  # found by the iopub reader while the cell ran on
                raise KernelFault(client.fault)
            self._settle(label or cell_name(self.submitted, index))
            return False
        if not watchdog.done():
            watchdog.cancel()
            await _abandon(running)
            raise _PastWallClock(index)
        if client.fault:
            await _abandon(running)
            raise KernelFault(client.fault)
        if watchdog.result() == NOTEBOOK:
            await _abandon(running)
            raise _OverBudget(index)
        self._send_interrupt()
        # The interrupted cell ends with KeyboardInterrupt, unless the kernel ignores interrupts.
        await asyncio.wait({running}, timeout=_INTERRUPT_GRACE)
        if not running.done():
            await _abandon(running)
            raise _KernelUnresponsive(index)
        running.result()
        self._settle(label or cell_name(self.submitted, index))
        return True

    def _settle(self, where: str) -> None:
        """A request ended: the next one's CPU time counts from now, and what it left running is stopped."""
        if self.cpu is not None:
            self.cpu.settle()
        stopped = self.leftovers.stop() if self.leftovers is not None else 0
        if stopped:
            self.stopped.append(f"{where} left {stopped} {'process' if stopped == 1 else 'processes'} running when "
                                f"it ended; {'it was' if stopped == 1 else 'they were'} stopped (a cell's processes "
                                f"end with the cell)")

    async def _watch(self, cpu_limit: float) -> str:
        """Return REQUEST when the kernel's processes used ``cpu_limit`` CPU seconds since the last request
        ended, NOTEBOOK when all of them together used the notebook's budget, "" when the client found a
        fault."""
        client, cpu = self.client, self.cpu
        last, at = cpu.left(cpu_limit)[0] if cpu else 0.0, time.monotonic()
        while client.fault is None:
            if cpu is None:
                await asyncio.sleep(_CPU_POLL)
                continue
            (left, bound), now = cpu.left(cpu_limit), time.monotonic()
            if left < 0:
                return bound
            # the CPUs the kernel used since the last reading: the next one comes before the time left could
            # be used up at twice that rate
            rate = max(last - left, 0.0) / max(now - at, 1e-3)
            last, at = left, now
            await asyncio.sleep(min(_CPU_POLL, max(_CPU_POLL_MIN, left / max(2 * rate, 1e-6))))
        return ""

    def _send_interrupt(self) -> None:
        client = self.client
        assert client.kc is not None
        client.kc.control_channel.send(client.kc.session.msg("interrupt_request", content={}))

    async def interrupt(self, index: int, label: str = "") -> None:
        """Interrupt the kernel and wait until it runs code again; raise _PastWallClock when it does not.

        The interrupt is a message: ipykernel then signals its own process group, which a signal from
        here could not reach inside bubblewrap's session. A tiny cell run in its place (and put back)
        proves the kernel answers again.
        """
        client = self.client
        self._send_interrupt()
        cell = client.nb.cells[index]
        probe = asyncio.ensure_future(client.async_execute_cell(nbformat.v4.new_code_cell("pass"), index,
                                                                store_history=False))
        try:
            await asyncio.wait({probe}, timeout=_INTERRUPT_GRACE)
            if not probe.done():
                await _abandon(probe)
                raise _PastWallClock(index)
            probe.result()
        finally:
            client.nb.cells[index] = cell
        self._settle(label or cell_name(self.submitted, index))

    async def harness(self) -> None:
        """Every function's public cases, then every function's hidden ones: one harness cell per function
        and phase, each with the function's own time limit.

        No hidden input is in the kernel while a public case runs. A public case's feedback shows what the
        student's code said (an exception's text, what it returned), so a function that read the harness's
        other cases from its caller's frame could otherwise spell every hidden input into it; what a
        hidden case says is the grader's own (``judge.score``)."""
        self.client.cell_cap = self.client.total_cap = HARNESS_OUTPUT_CAP
        token = new_token()
        for function, function_cases in self.cases.items():
            self.outputs[function] = [_PENDING] * len(function_cases)
        timed_out: dict[str, Missing] = {}
        for public in (True, False):
            for function, function_cases in self.cases.items():
                picked = [i for i, case in enumerate(function_cases) if case.public == public]
                if not picked:
                    continue
                if function in timed_out:  # its time limit ran out on its public cases: not again
                    values: list[Any] | None = [timed_out[function]] * len(picked)
                else:
                    values = await self._harness_cell(function, [function_cases[i] for i in picked], token)
                if values is None:  # the run stopped: every case without an output was given the reason
                    return
                if values and isinstance(values[0], _TimedOut):
                    timed_out[function] = values[0] = Missing(values[0].reason)
                    values = [values[0]] * len(picked)
                for i, value in zip(picked, values):
                    self.outputs[function][i] = value

    async def _harness_cell(self, function: str, cases: list[Case], token: str) -> list[Any] | None:
        """The outputs of ``function`` on ``cases`` (one harness cell), or None when the run had to stop."""
        client = self.client
        order = send_order(len(cases))  # a fresh order on every run, mapped back below
        codec = self.codecs.get(function, "numbers")
        cell = nbformat.v4.new_code_cell(harness_source(function, [cases[i] for i in order], token, codec,
                                                        define=not self._harness_defined))
        self._harness_defined = True  # its definition runs first, before any student code the cell calls
        client.nb.cells.append(cell)  # nbclient stores the executed cell back by index
        limit = self.rubric.function(function).timeout
        self.current = len(client.nb.cells) - 1
        label = f"the grader's test cell of {function}"
        try:
            used_up = await self.execute(cell, self.current, limit, store_history=False, label=label)
        except _KernelUnresponsive:
            self.stop(Outcome.TIMEOUT, f"{function} ran past its time limit of {limit:g} s and the kernel "
                                       f"did not answer the interrupt")
            return None
        except _PastWallClock:
            if self.time_left() <= 0:
                raise _NotebookDeadline(self.current) from None
            try:
                await self.interrupt(self.current, label)
            except _PastWallClock:
                self.stop(Outcome.TIMEOUT, f"{function} ran past its time limit of {limit * WAIT_FACTOR:g} s "
                                           f"and the kernel did not answer the interrupt")
                return None
            return [_TimedOut(f"{function} ran past {limit * WAIT_FACTOR:g} s of wall-clock time on its test "
                              f"cases and was interrupted")] * len(cases)
        except DeadKernelError:
            self.stop(Outcome.CRASHED, f"the kernel died while running {function} (over the memory limit of "
                                       f"{self.rubric.limits.memory_mb} MB, or the process exited)")
            return None
        if used_up:
            return [_TimedOut(f"{function} ran past {limit:g} s of CPU time on its test cases and was "
                              f"interrupted")] * len(cases)
        return restore_order(decode_outputs(cell.outputs, token, function, len(cases), codec, self.boundary), order)


def _invalid(nb: nbformat.NotebookNode) -> tuple[str, ...]:
    """A note when the executed notebook fails nbformat's validation (sanitising should make that impossible)."""
    try:
        nbformat.validate(nb)
    except Exception as exc:  # validation must never raise out of a run: it only checks the sanitiser
        return (f"the executed notebook is not valid nbformat ({type(exc).__name__}); its outputs were not kept",)
    return ()


async def _abandon(request: asyncio.Future[Any]) -> None:
    """Stop waiting for a request: nbclient reports its own cancellation as DeadKernelError, and the
    kernel may still be alive (the caller interrupts or kills it)."""
    request.cancel()
    # asyncio.wait raises CancelledError only when this task itself is cancelled (the grader stopped), on
    # every Python: awaiting the request would raise its own cancellation too
    await asyncio.wait({request})
    if not request.cancelled():
        request.exception()  # the request's own end, whatever it was, is of no interest: only retrieved


async def _settle_others() -> None:
    """Cancel and await every other task of this loop (a request or watchdog left pending when the run was
    cancelled, as when the grader is stopped): none ends after the run with an error nobody reads."""
    others = [t for t in asyncio.all_tasks() if t is not asyncio.current_task()]
    for task in others:
        task.cancel()
    await asyncio.gather(*others, return_exceptions=True)


#: A case the harness has not run yet (None is an answer: what an unfinished function returns).
_PENDING: Any = object()


class _TimedOut(Missing):
    """No output: the function's time limit ran out on these cases."""


class _AtCell(Exception):
    """The run cannot go on as it was at cell ``index`` (the student's, or a harness cell)."""

    def __init__(self, index: int) -> None:
        super().__init__(index)
        self.index = index


class _PastWallClock(_AtCell):
    """A request ran past its wall-clock limit on the grader's clock."""


class _KernelUnresponsive(_AtCell):
    """The kernel did not answer an interrupt within its grace period."""


class _NotebookDeadline(_AtCell):
    """The notebook ran past its wall-clock deadline."""


class _OverBudget(_AtCell):
    """The kernel's processes together used the notebook's CPU budget."""



async def _ensure_stopped(client: GuardedClient, km: SandboxedKernelManager) -> None:
    """Kill the kernel's process group and whatever else of its process tree is left (a child in a
    session of its own), then stop the client's channels (nbclient leaves both to the owner of the
    kernel manager: a heartbeat thread would live on) and close its sockets. The channels' watch stops
    first (the kernel's end is no fault); should it have failed, the kernel is still stopped."""
    try:
        await client.stop_watch()
    finally:
        await _stop(km, client.kc)


async def _stop(km: SandboxedKernelManager, kc: Any) -> None:
    """Kill the kernel's process tree, then stop the channels of its client ``kc`` (or None) and close the sockets."""
    pid = kernel_pid(km)
    tree = process_tree(pid) if pid else []
    try:
        if km.has_kernel and await km.is_alive():
            await km.shutdown_kernel(now=True)
    except (RuntimeError, OSError):
        pass
    finally:  # even when a second interrupt cuts the shutdown short
        kill_all(tree)
        _LIVE.pop(km, None)
        if kc is not None:
            kc.stop_channels()
        km.close_client_context()
