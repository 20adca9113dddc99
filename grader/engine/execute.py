"""Stage 2b: run one notebook in a fresh kernel, then its harness cells, and collect the raw outputs.

One small core over nbclient: a kernel manager whose command is the sandbox's, a notebook client
that sanitises and caps output (:mod:`.iopub`), and a loop over the notebook's code cells (a cell that
raises does not stop the notebook) followed by one harness cell per graded function. Time limits of
cells and harness cells count the kernel's CPU seconds (:mod:`.cpu`), so a busy machine does not
change a verdict; a cell that waits without computing is stopped after ``WAIT_FACTOR`` times its
limit in wall-clock time. A cell past its limit is interrupted and recorded like a cell that raised,
and the notebook goes on; a kernel that
does not answer the interrupt, the whole notebook past its deadline, or a dead kernel ends the run:
the kernel's process tree is killed and the outcome says why. Nothing here judges outputs.
"""
from __future__ import annotations

import asyncio
import contextlib
import json
import os
import re
import time
from collections.abc import Mapping
from dataclasses import dataclass
from enum import Enum
from pathlib import Path
from typing import Any

import nbformat
from jupyter_client.manager import AsyncKernelManager
from nbclient import NotebookClient
from nbclient.exceptions import CellExecutionComplete, CellTimeoutError, DeadKernelError
from nbclient.util import ensure_async

from ..errors import KernelStartError
from ..judge.cases import Case
from ..rubric import KernelLimits, NotebookRubric
from .cpu import CpuMeter
from .harness import Missing, clean_traceback, decode_outputs, harness_source, new_token, restore_order, send_order
from .iopub import sanitize_message
from .kernel import KernelLaunch, read_log_tail
from .notebook import cell_name
from .sandbox import Sandbox

__all__ = ["CellError", "Outcome", "Execution", "run_notebook"]

_ANSI = re.compile(r"\x1b\[[0-9;]*[A-Za-z]")
_HARNESS_OUTPUT_CAP = 64 * 2**20
#: How long a kernel has to answer an interrupt before its notebook is given up.
_INTERRUPT_GRACE = 10.0
_MAX_DROPPED_NOTES = 5
#: A cell's wall-clock limit is this many times its CPU-time limit: it stops cells that wait (sleep,
#: a blocked read) and uses no CPU, with room for a machine busy enough to slow computing cells 4x.
WAIT_FACTOR = 4
#: How often the watchdog reads the kernel's CPU time, in seconds.
_CPU_POLL = 0.2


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


class _SandboxedKernelManager(AsyncKernelManager):
    """An async kernel manager whose kernel command comes from the sandbox."""

    def __init__(self, sandbox: Sandbox, launch: KernelLaunch, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self._sandbox, self._launch = sandbox, launch

    def format_kernel_cmd(self, extra_arguments: list[str] | None = None) -> list[str]:
        if self._launch.config.uid is not None:  # the kernel's own uid reads it; only the grader writes it
            Path(self.connection_file).chmod(0o644)
        return self._sandbox.kernel_command(self._launch, self.connection_file)


class _CappedClient(NotebookClient):
    """A notebook client that sanitises every iopub message and keeps at most ``cell_cap`` bytes of output
    per cell and ``total_cap`` in all."""

    def __init__(self, nb: nbformat.NotebookNode, km: AsyncKernelManager, limits: KernelLimits, **kwargs: Any) -> None:
        super().__init__(nb, km=km, **kwargs)
        self.cell_cap, self.total_cap = limits.output_bytes_per_cell, limits.output_bytes
        self.total, self.truncated = 0, False
        self._cell_bytes: dict[int, int] = {}
        self.dropped: list[str] = []
        self._reader: asyncio.Task[None] | None = None

    def _drop(self, cell_index: int, notes: list[str]) -> None:
        for note in notes:
            text = f"cell {cell_index}: output dropped: {note}"
            if len(self.dropped) < _MAX_DROPPED_NOTES and text not in self.dropped:
                self.dropped.append(text)

    # nbclient's own loop, with each message received and rebuilt inside a guard: whatever the kernel
    # sends on iopub is hostile data and must not reach nbformat (or raise) as it came.
    async def _async_poll_output_msg(self, parent_msg_id: str, cell: nbformat.NotebookNode,
                                     cell_index: int) -> None:
        assert self.kc is not None
        # nbclient leaves the reader of a timed-out cell running: only one may read iopub at a time
        if self._reader is not None and not self._reader.done():
            self._reader.cancel()
        self._reader = asyncio.current_task()
        while True:
            try:
                raw = await ensure_async(self.kc.iopub_channel.get_msg(timeout=None))
            except Exception:  # unparsable bytes (bad JSON, nesting past the recursion limit, bad UTF-8)
                self._drop(cell_index, ["a message that could not be read"])
                continue
            msg, notes = sanitize_message(raw)
            if msg is None or msg["parent_header"]["msg_id"] != parent_msg_id:
                continue
            self._drop(cell_index, notes)
            try:
                self.process_message(msg, cell, cell_index)
            except CellExecutionComplete:
                return

    def output(self, outs: list[nbformat.NotebookNode], msg: dict[str, Any], display_id: str | None,
               cell_index: int) -> nbformat.NotebookNode | None:
        size = len(json.dumps(msg.get("content", {}), default=str))
        used = self._cell_bytes.get(cell_index, 0)
        if used + size > self.cell_cap or self.total + size > self.total_cap:
            if used <= self.cell_cap:  # one note per cell
                self.truncated = True
                self._cell_bytes[cell_index] = self.cell_cap + 1
                outs.append(nbformat.v4.new_output("stream", name="stderr",
                                                   text="[kinegrade: output truncated: over the output limit]\n"))
            return None
        self._cell_bytes[cell_index] = used + size
        self.total += size
        return super().output(outs, msg, display_id, cell_index)


def _cell_error(index: int, cell: nbformat.NotebookNode) -> CellError | None:
    for output in cell.get("outputs", []):
        if output.get("output_type") == "error":
            tb = clean_traceback(_ANSI.sub("", "\n".join(output.get("traceback", []))))
            return CellError(index, str(output.get("ename")), str(output.get("evalue"))[:500], tb[-2500:])
    return None


def run_notebook(nb: nbformat.NotebookNode, rubric: NotebookRubric, cases: dict[str, list[Case]],
                 sandbox: Sandbox, launch: KernelLaunch, codecs: Mapping[str, str] | None = None) -> Execution:
    """Run ``nb`` and then the harness for ``cases`` (by function, each function's outputs brought back
    with its codec in ``codecs``, default ``"numbers"``); see the module docstring."""
    return asyncio.run(_run(nb, rubric, cases, sandbox, launch, codecs or {}))


async def _run(nb: nbformat.NotebookNode, rubric: NotebookRubric, cases: dict[str, list[Case]], sandbox: Sandbox,
               launch: KernelLaunch, codecs: Mapping[str, str]) -> Execution:
    started = time.monotonic()
    ipc = os.name == "posix"  # Unix sockets in the connection folder; Windows has only TCP (on localhost)
    km = _SandboxedKernelManager(sandbox, launch, transport="ipc" if ipc else "tcp",
                                 ip=str(launch.conn_dir / "kernel") if ipc else "127.0.0.1",
                                 connection_file=str(launch.conn_dir / "kernel.json"))
    client = _CappedClient(nbformat.from_dict(json.loads(json.dumps(nb))), km, rubric.limits,
                           timeout=int(rubric.cell_timeout), allow_errors=True, startup_timeout=60,
                           shutdown_kernel="immediate", iopub_timeout=10, record_timing=False)
    run = _Run(client, rubric, cases, started + rubric.notebook_timeout, nb, codecs)
    try:
        with launch.log_path.open("xb") as log:  # the kernel's stdout/stderr, bounded by its file-size limit
            async with client.async_setup_kernel(env=sandbox.environment(launch), cwd=str(launch.workdir),
                                                 stdout=log, stderr=log):
                launch.seal()
                await run.cells()
                await run.harness()
    except _NotebookDeadline as exc:
        run.stop(Outcome.TIMEOUT, f"the notebook ran past its time limit of {rubric.notebook_timeout:g} s "
                                  f"(at {cell_name(nb, exc.index)})")
    except (CellTimeoutError, _KernelUnresponsive):
        run.stop(Outcome.TIMEOUT, f"{cell_name(nb, run.at)} ran past the time limit of {rubric.cell_timeout:g} s and "
                                  f"the kernel did not answer the interrupt")
    except DeadKernelError:
        run.stop(Outcome.CRASHED, f"the kernel died while running {cell_name(nb, run.at)} (over the memory limit "
                                  f"of {rubric.limits.memory_mb} MB, os._exit, or a crash)")
    except (RuntimeError, OSError, TimeoutError) as exc:
        if run.current is None:
            tail = read_log_tail(launch.log_path)
            raise KernelStartError(f"the kernel did not start ({type(exc).__name__}: {exc}). "
                                   f"Its last output:\n{tail}") from exc
        run.stop(Outcome.CRASHED, f"the kernel stopped responding at {cell_name(nb, run.at)}: "
                                  f"{type(exc).__name__}: {exc}")
    finally:
        await _ensure_stopped(km)
    return Execution(run.outcome, run.message, run.outputs, tuple(run.errors), client.truncated,
                     time.monotonic() - started, tuple(client.dropped) + _invalid(client.nb))


class _Run:
    """The state of one notebook run: which cell is running, what came back, how it ended."""

    def __init__(self, client: _CappedClient, rubric: NotebookRubric, cases: dict[str, list[Case]],
                 deadline: float, submitted: nbformat.NotebookNode, codecs: Mapping[str, str]) -> None:
        self.client, self.rubric, self.cases, self.deadline, self.codecs = client, rubric, cases, deadline, codecs
        self.submitted = submitted  # as the student saved it: cells are named by their saved counts
        self.outputs: dict[str, list[Any]] = {}
        self.errors: list[CellError] = []
        self.outcome, self.message = Outcome.RAN, ""
        self.current: int | None = None

    @property
    def at(self) -> int:
        """The cell running now (-1 before the first)."""
        return -1 if self.current is None else self.current

    def stop(self, outcome: Outcome, message: str) -> None:
        """End the run: every function without outputs yet gets none, with the reason."""
        self.outcome, self.message = outcome, message
        for function, function_cases in self.cases.items():
            self.outputs.setdefault(function, [Missing(f"not tested: {message}")] * len(function_cases))

    async def cells(self) -> None:
        """Run the student's code cells in order; an exception in one does not stop the others."""
        limit = self.rubric.cell_timeout
        for index, cell in enumerate(self.client.nb.cells):
            if cell.cell_type != "code":
                continue
            self.current = index
            if self.deadline - time.monotonic() <= 0:
                raise _NotebookDeadline(index)
            try:
                used_up = await self.execute(cell, index, limit)
            except CellTimeoutError:
                if self.deadline - time.monotonic() <= 0:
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
                      store_history: bool = True) -> bool:
        """Run one cell with ``cpu_limit`` seconds of the kernel's CPU time; True when it used them up.

        A watchdog reads the CPU time of the kernel's process tree and interrupts the kernel at the
        limit. nbclient's own timeout is the wall-clock limit (``WAIT_FACTOR`` times longer, never past
        the notebook's deadline) and raises CellTimeoutError.
        """
        client = self.client
        client.timeout = int(max(1, min(cpu_limit * WAIT_FACTOR, self.deadline - time.monotonic())))
        running = asyncio.ensure_future(client.async_execute_cell(cell, index, store_history=store_history))
        pid = getattr(getattr(client.km, "provisioner", None), "pid", None)
        if not pid:  # no process to measure (a remote kernel): the wall-clock limit alone
            await running
            return False
        watchdog = asyncio.ensure_future(self._watch(pid, cpu_limit))
        await asyncio.wait({running, watchdog}, return_when=asyncio.FIRST_COMPLETED)
        if running.done():
            watchdog.cancel()
            running.result()  # CellTimeoutError, DeadKernelError, ... as nbclient raised them
            return False
        self._send_interrupt()
        # The interrupted cell ends with KeyboardInterrupt, unless the kernel ignores interrupts.
        await asyncio.wait({running}, timeout=_INTERRUPT_GRACE)
        if not running.done():
            running.cancel()
            # nbclient reports its own cancellation as DeadKernelError: the kernel is alive, only deaf
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await running
            raise _KernelUnresponsive(index)
        running.result()
        return True

    @staticmethod
    async def _watch(pid: int, cpu_limit: float) -> None:
        meter = CpuMeter(pid)
        while meter.used() <= cpu_limit:
            await asyncio.sleep(_CPU_POLL)

    def _send_interrupt(self) -> None:
        client = self.client
        assert client.kc is not None
        client.kc.control_channel.send(client.kc.session.msg("interrupt_request", content={}))

    async def interrupt(self, index: int) -> None:
        """Interrupt the kernel and wait until it runs code again; raise CellTimeoutError when it does not.

        The interrupt is a message: ipykernel then signals its own process group, which a signal from
        here could not reach inside bubblewrap's session. A tiny cell run in its place (and put back)
        proves the kernel answers again.
        """
        client = self.client
        self._send_interrupt()
        cell = client.nb.cells[index]
        client.timeout = int(max(1, min(_INTERRUPT_GRACE, self.deadline - time.monotonic())))
        try:
            await client.async_execute_cell(nbformat.v4.new_code_cell("pass"), index, store_history=False)
        finally:
            client.nb.cells[index] = cell

    async def harness(self) -> None:
        """One harness cell per function, each with the function's own time limit."""
        client = self.client
        client.cell_cap = client.total_cap = _HARNESS_OUTPUT_CAP
        token = new_token()
        for function, function_cases in self.cases.items():
            if not function_cases:
                self.outputs[function] = []
                continue
            order = send_order(len(function_cases))  # a fresh order on every run, mapped back below
            codec = self.codecs.get(function, "numbers")
            cell = nbformat.v4.new_code_cell(harness_source(function, [function_cases[i] for i in order], token, codec))
            client.nb.cells.append(cell)  # nbclient stores the executed cell back by index
            limit = self.rubric.function(function).timeout
            self.current = len(client.nb.cells) - 1
            try:
                used_up = await self.execute(cell, self.current, limit, store_history=False)
            except _KernelUnresponsive:
                self.outputs[function] = [Missing(f"{function} ran past {limit:g} s of CPU time on its "
                                                  f"test cases and was interrupted")] * len(function_cases)
                self.stop(Outcome.TIMEOUT, f"{function} ran past its time limit of {limit:g} s and the kernel "
                                           f"did not answer the interrupt")
                return
            except CellTimeoutError:
                self.outputs[function] = [Missing(f"{function} ran past {limit * WAIT_FACTOR:g} s of wall-clock "
                                                  f"time on its test cases and was interrupted")] * len(function_cases)
                try:
                    await self.interrupt(self.current)
                except CellTimeoutError:
                    self.stop(Outcome.TIMEOUT, f"{function} ran past its time limit of {limit * WAIT_FACTOR:g} s "
                                               f"and the kernel did not answer the interrupt")
                    return
                continue
            except DeadKernelError:
                self.outputs[function] = [Missing(f"the kernel died while running {function} (over the memory "
                                                  f"limit of {self.rubric.limits.memory_mb} MB, or the process "
                                                  f"exited)")] * len(function_cases)
                self.stop(Outcome.CRASHED, f"the kernel died while running {function}")
                return
            if used_up:
                self.outputs[function] = [Missing(f"{function} ran past {limit:g} s of CPU time on its "
                                                  f"test cases and was interrupted")] * len(function_cases)
                continue
            self.outputs[function] = restore_order(
                decode_outputs(cell.outputs, token, function, len(function_cases), codec), order)


def _invalid(nb: nbformat.NotebookNode) -> tuple[str, ...]:
    """A note when the executed notebook fails nbformat's validation (sanitising should make that impossible)."""
    try:
        nbformat.validate(nb)
    except Exception as exc:  # validation must never raise out of a run: it only checks the sanitiser
        return (f"the executed notebook is not valid nbformat ({type(exc).__name__}); its outputs were not kept",)
    return ()


class _KernelUnresponsive(Exception):
    """The kernel did not answer an interrupt within its grace period."""

    def __init__(self, index: int) -> None:
        super().__init__(index)
        self.index = index


class _NotebookDeadline(Exception):
    def __init__(self, index: int) -> None:
        super().__init__(index)
        self.index = index


async def _ensure_stopped(km: AsyncKernelManager) -> None:
    """Kill the kernel's process group if anything of it is left (nbclient usually did already)."""
    try:
        if km.has_kernel and await km.is_alive():
            await km.shutdown_kernel(now=True)
    except (RuntimeError, OSError):
        pass
