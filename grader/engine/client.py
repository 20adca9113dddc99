"""The grader's end of a kernel's channels: every message the kernel sends is hostile data.

The kernel knows its connection file's HMAC key, so it can sign anything: messages for requests the
grader never sent, replayed messages, malformed content, a flood. :class:`GuardedClient` is nbclient's
notebook client with nbclient's message loops replaced where they trust the kernel:

- iopub messages are rebuilt by :func:`.iopub.sanitize_message` and output is capped per cell and in all;
- the shell reply is read without nbclient's own deadline (past it nbclient polls with a zero timeout,
  which pyzmq answers without yielding to the event loop, so a kernel that keeps a message ready starves
  every other task, the grader's clock included); the caller bounds each request with its own clock;
- messages for no request in flight are dropped and counted: past :data:`MAX_FOREIGN_MESSAGES` in one
  request for requests the grader never sent (or unreadable), or past :data:`MAX_LATE_MESSAGES` for
  requests that had ended, the kernel is at fault; a message that cannot be read on the shell channel
  (a bad or replayed signature) is a fault too. A fault ends that notebook as ``crashed`` and nothing else;
- both loops yield to the event loop after every message, so a socket that always has one ready
  cannot starve the grader's clock;
- each zmq socket holds at most :data:`QUEUE_MESSAGES` unread messages of at most
  :data:`MAX_FRAME_BYTES` per frame, and a frame of more than :data:`MAX_JSON_VALUES` values is refused
  before it is parsed, so a flood or one dense message cannot grow the grader's memory beyond that;
- a message of more frames or bytes than an honest one has is refused before it is copied, a channel
  whose connection drops (a frame over the limit) is a fault, and so is memory held by messages not
  yet read past a limit: :mod:`.channels` watches the sockets from the moment the kernel is ready
  until :meth:`GuardedClient.stop_watch`.
"""
from __future__ import annotations

import asyncio
import contextlib
import json
import os
import stat
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from queue import Empty
from types import MappingProxyType
from typing import Any

import nbformat
import zmq
import zmq.asyncio
from jupyter_client.asynchronous.client import AsyncKernelClient
from jupyter_client.client import KernelClient
from jupyter_client.manager import AsyncKernelManager, KernelManager
from nbclient import NotebookClient
from nbclient.exceptions import CellExecutionComplete
from nbclient.util import ensure_async

from ..private_parts import overrides_private, uses_private
from ..rubric import KernelLimits
from .channels import BoundedChannel, ChannelWatch, KernelFault
from .harness import MAX_MESSAGE_BYTES
from .iopub import parent_id, sanitize_message, sanitize_reply
from .kernel import KernelLaunch
from .sandbox import Sandbox

__all__ = ["GuardedClient", "SandboxedKernelManager", "PinnedKernelClient", "KernelFault", "HARNESS_OUTPUT_CAP",
           "MAX_FOREIGN_MESSAGES", "MAX_LATE_MESSAGES", "MAX_FRAME_BYTES", "QUEUE_MESSAGES", "MAX_JSON_VALUES",
           "SOCKETS_WAIT", "bounded_unpack", "kernel_pid"]

#: Output bytes a harness cell may return (its JSON-encoded function outputs).
HARNESS_OUTPUT_CAP = 64 * 2**20
#: Messages for a request the grader never sent (or unreadable) that one request tolerates; an honest
#: kernel sends none after start-up, so a kernel past this floods on purpose.
MAX_FOREIGN_MESSAGES = 1000
#: Messages for requests that had ended that one request tolerates: an interrupted cell's queued
#: output and reply, a background thread's prints (both a few hundred at most).
MAX_LATE_MESSAGES = 10_000
#: The largest frame a grader socket accepts (one harness message of at most MAX_MESSAGE_BYTES, escaped
#: as a JSON string, fits); a larger one makes libzmq drop the connection, which :mod:`.channels`
#: finds and makes the kernel's fault.
MAX_FRAME_BYTES = 2 * MAX_MESSAGE_BYTES + 2**20
#: Unread messages a grader socket queues; past it the kernel's side drops what it sends.
QUEUE_MESSAGES = 4
#: JSON values (counted by their separators) one message may hold before it is parsed: a harness output
#: of a whole clip's FK has some 10^5, while 30 MB of "[]," would be 10^7 lists of 56 bytes each.
MAX_JSON_VALUES = 1_000_000
_MAX_DROPPED_NOTES = 5
#: The channels whose messages are bounded and whose connections are watched (:mod:`.channels`); the
#: heartbeat is not read (the kernel's process is watched instead).
_WATCHED = ("shell", "iopub", "control", "stdin")
#: The kernel's channels, in the order of the fixed ipc "ports" (1 to 5) they get under bubblewrap.
_CHANNELS = ("shell", "iopub", "stdin", "control", "hb")
#: How long a sandboxed kernel may take to make its sockets (the notebook client's start-up limit).
SOCKETS_WAIT = 60.0
_POLL = 0.05
#: jupyter_client's wait for a kernel's first iopub message, and its quiet time after the start (seconds).
_START_QUIET = 0.2
#: How long reading what the start left queued on iopub waits for the next message (they come together).
_QUEUED = 0.01


class _PinnedUrls:
    """A connection whose channels may each have a URL of their own (``pinned_urls``), in place of the
    ``ip-port`` one jupyter_client makes: the manager's and its clients'."""

    pinned_urls: Mapping[str, str] = MappingProxyType({})

    @overrides_private("jupyter_client.connect.ConnectionFileMixin._make_url", why="a channel's pinned socket",
                       called_from=("jupyter_client.connect.ConnectionFileMixin._create_connected_socket",
                                    *(f"jupyter_client.client.KernelClient.{name}_channel" for name in _CHANNELS)))
    def _make_url(self, channel: str) -> str:
        return self.pinned_urls.get(channel) or super()._make_url(channel)  # type: ignore[misc]  # a mixin


class PinnedKernelClient(_PinnedUrls, AsyncKernelClient):
    """jupyter_client's async client, connecting to the sockets its manager pinned."""

    @uses_private("jupyter_client.client.KernelClient._handle_kernel_info_reply", how="calls",
                  why="the reply's protocol version adopted, as jupyter_client's own wait does", params=("msg",))
    async def wait_for_ready(self, timeout: float | None = None) -> None:
        """jupyter_client's wait for the kernel's reply to ``kernel_info`` (and its first iopub message, which
        shows that channel connected), but for its end: there it reads iopub until :data:`_START_QUIET`
        passes without a message, at every kernel start, where here what is queued is read. A start-up
        message that comes later is one for no request of the run, which the notebook client drops."""
        deadline = time.monotonic() + (timeout if timeout is not None else float("inf"))
        while True:
            self.kernel_info()
            with contextlib.suppress(Empty):
                msg = await self.shell_channel.get_msg(timeout=1)
                if msg["msg_type"] == "kernel_info_reply":
                    await self.iopub_channel.get_msg(timeout=_START_QUIET)  # Empty: not connected yet, again
                    self._handle_kernel_info_reply(msg)
                    break
            if not await self.is_alive():
                raise RuntimeError("Kernel died before replying to kernel_info")
            if time.monotonic() > deadline:
                raise RuntimeError(f"Kernel didn't respond in {timeout:g} seconds")
        with contextlib.suppress(Empty):
            while True:
                await self.iopub_channel.get_msg(timeout=_QUEUED)


class SandboxedKernelManager(_PinnedUrls, AsyncKernelManager):
    """An async kernel manager whose kernel command comes from the sandbox and whose client's sockets
    are bounded (see the module docstring).

    Under bubblewrap the kernel makes its ipc sockets in a tmpfs of its own, which the grader sees only
    through the sandbox's root, ``/proc/<pid>/root`` of the sandbox's pid 1 (bubblewrap's ``child-pid``:
    the process bubblewrap itself runs as stays outside). Once the kernel has made them (before any
    student code runs), each is held by an ``O_PATH`` descriptor of the grader's, and every connection
    and reconnection goes through ``/proc/self/fd/N``, that very socket: a kernel that renames its sockets,
    or puts in their place a link to a socket of the host, never redirects the grader. Nothing of that
    folder is on the host, so nothing there is probed for free ports or removed afterwards.
    """

    def __init__(self, sandbox: Sandbox, launch: KernelLaunch, **kwargs: Any) -> None:
        ipc = os.name == "posix"  # Unix sockets; Windows has only TCP (on localhost)
        self._boxed = ipc and sandbox.kind == "bubblewrap"
        ports = {f"{channel}_port": port for port, channel in enumerate(_CHANNELS, 1)} if self._boxed else {}
        super().__init__(transport="ipc" if ipc else "tcp", ip=sandbox.socket_prefix(launch) if ipc else "127.0.0.1",
                         connection_file=str(launch.connection_file), **ports, **kwargs)
        self._sandbox, self._launch = sandbox, launch
        self.client_factory = PinnedKernelClient
        self.client_context = zmq.asyncio.Context()
        self.client_context.setsockopt(zmq.MAXMSGSIZE, MAX_FRAME_BYTES)
        self.client_context.setsockopt(zmq.RCVHWM, QUEUE_MESSAGES)
        self._info: tuple[int, int] | None = None  # bubblewrap's --info-fd pipe (read, write)
        self._pins: list[int] = []

    @property
    def launch(self) -> KernelLaunch:
        """What this kernel was prepared with (its folders, configuration and cgroup)."""
        return self._launch

    def format_kernel_cmd(self, extra_arguments: list[str] | None = None) -> list[str]:
        if self._launch.config.uid is not None:  # the kernel's own uid reads it; only the grader writes it
            Path(self.connection_file).chmod(0o644)
        if not self._boxed:
            return self._sandbox.kernel_command(self._launch)
        self._info = os.pipe()
        return self._sandbox.kernel_command(self._launch, self._info[1])

    @overrides_private("jupyter_client.manager.KernelManager._async_launch_kernel", why="bubblewrap's --info-fd pipe",
                       called_from=("jupyter_client.manager.AsyncKernelManager.start_kernel",))
    async def _async_launch_kernel(self, kernel_cmd: list[str], **kw: Any) -> None:
        if self._info is None:
            await super()._async_launch_kernel(kernel_cmd, **kw)
            return
        read, write = self._info
        try:
            await super()._async_launch_kernel(kernel_cmd, pass_fds=(write,), **kw)
        except BaseException:
            self._info = None
            os.close(read)
            raise
        finally:
            os.close(write)  # bubblewrap has its own copy, which it closes once it has written

    @overrides_private("jupyter_client.manager.KernelManager._async_post_start_kernel",
                       why="the sockets pinned before the manager's control socket connects",
                       called_from=("jupyter_client.manager.AsyncKernelManager.start_kernel",))
    async def _async_post_start_kernel(self, **kw: Any) -> None:
        if self._info is not None:  # before the manager's own control socket connects
            read, self._info = self._info[0], None
            try:
                await self._pin_sockets(read)
            finally:
                os.close(read)
        await super()._async_post_start_kernel(**kw)

    async def _pin_sockets(self, info: int) -> None:
        """Wait (at most :data:`SOCKETS_WAIT`) for bubblewrap's JSON on ``info``, then for the kernel's sockets
        in its tmpfs, and pin each (see the class docstring)."""
        deadline = time.monotonic() + SOCKETS_WAIT
        said = b""
        os.set_blocking(info, False)
        while True:
            try:
                chunk = os.read(info, 4096)
            except BlockingIOError:
                await self._wait(deadline, "bubblewrap to start the sandbox")
                continue
            if not chunk:  # bubblewrap closes it once written
                break
            said += chunk
        try:
            root = f"/proc/{int(json.loads(said)['child-pid'])}/root"
        except (ValueError, KeyError, TypeError):
            raise RuntimeError(f"bubblewrap did not say its sandbox's pid (it said {said[:200]!r})") from None
        for channel in _CHANNELS:
            path = f"{root}{self.ip}-{getattr(self, f'{channel}_port')}"
            while (fd := _open_socket(path)) is None:
                await self._wait(deadline, f"the kernel's {channel} socket")
            self._pins.append(fd)
        self.pinned_urls = {channel: f"ipc:///proc/self/fd/{fd}" for channel, fd in zip(_CHANNELS, self._pins)}

    async def _wait(self, deadline: float, what: str) -> None:
        if not await self.is_alive():
            raise RuntimeError(f"the kernel exited while the grader waited for {what}")
        if time.monotonic() > deadline:
            raise TimeoutError(f"the grader waited {SOCKETS_WAIT:g} s for {what}")
        await asyncio.sleep(_POLL)

    def client(self, **kwargs: Any) -> AsyncKernelClient:  # type: ignore[override]  # as AsyncKernelManager says
        client = super().client(context=self.client_context, **{f"{name}_channel_class": BoundedChannel
                                                                 for name in _WATCHED}, **kwargs)
        assert isinstance(client, PinnedKernelClient)
        client.pinned_urls = self.pinned_urls
        client.session.unpack = bounded_unpack(client.session.unpack)  # every channel unpacks with it
        return client

    def cleanup_ipc_files(self) -> None:
        if not self._boxed:  # under bubblewrap the sockets are not on the host; they go with the sandbox
            super().cleanup_ipc_files()

    @uses_private("jupyter_client.manager.KernelManager._close_control_socket", how="calls",
                  why="the manager's own socket closed before the pinned descriptors it connects through")
    def close_client_context(self) -> None:
        """Close the client's sockets and the manager's own (once the kernel is stopped and the client's
        channels too), then the pinned descriptors: no socket is left that could reconnect through a
        descriptor number the process reuses."""
        self._close_control_socket()
        self.client_context.destroy(linger=0)
        for fd in self._pins:
            os.close(fd)
        self._pins.clear()
        self.pinned_urls = {}


@uses_private("jupyter_client.provisioning.local_provisioner.LocalProvisioner.pid", how="reads",
              why="the kernel's process, whose CPU time the limits count", value_types=(int, type(None)))
def kernel_pid(km: KernelManager | None) -> int | None:
    """The pid of ``km``'s kernel process (its local provisioner's: jupyter_client has no public way to
    it), None when there is none."""
    pid = getattr(getattr(km, "provisioner", None), "pid", None)
    return pid if isinstance(pid, int) else None


def _open_socket(path: str) -> int | None:
    """An ``O_PATH`` descriptor of the socket at ``path`` (never a link); None while there is none."""
    try:
        fd = os.open(path, os.O_PATH | os.O_NOFOLLOW | os.O_CLOEXEC)
    except FileNotFoundError:
        return None
    if not stat.S_ISSOCK(os.fstat(fd).st_mode):
        os.close(fd)
        raise RuntimeError(f"{path} is not the kernel's socket")
    return fd


def bounded_unpack(unpack: Callable[[bytes], Any]) -> Callable[[bytes], Any]:
    """``unpack`` refusing a frame of more than :data:`MAX_JSON_VALUES` values before it parses it (the
    bytes are bounded by MAX_FRAME_BYTES, but parsed they may grow twentyfold)."""
    def guarded(data: bytes) -> Any:
        raw = data if isinstance(data, bytes) else memoryview(data).tobytes()
        if sum(raw.count(sep) for sep in (b",", b":", b"[", b"{")) > MAX_JSON_VALUES:
            raise ValueError(f"a message of over {MAX_JSON_VALUES:,} JSON values")
        return unpack(data)
    return guarded


def _reason(exc: Exception) -> str:
    return f"{type(exc).__name__}: {str(exc)[:120]}"


class GuardedClient(NotebookClient):
    """nbclient's notebook client over a hostile kernel (see the module docstring); keeps at most
    ``cell_cap`` bytes of output per cell and ``total_cap`` in all.

    ``fault`` is set when the kernel broke the protocol; the caller's watchdog reads it.
    """

    def __init__(self, nb: nbformat.NotebookNode, km: AsyncKernelManager | None, limits: KernelLimits,
                 **kwargs: Any) -> None:
        super().__init__(nb, km=km, **kwargs)
        self.cell_cap, self.total_cap = limits.output_bytes_per_cell, limits.output_bytes
        self.total, self.truncated = 0, False
        self._cell_bytes: dict[int, int] = {}
        self.dropped: list[str] = []
        self.fault: str | None = None
        self.foreign = self.late = 0
        self._sent: set[str] = set()  # every request this client sent
        self._reader: asyncio.Task[None] | None = None
        self._watch: ChannelWatch | None = None

    def _fault(self, reason: str) -> None:
        """The kernel is at fault (the first reason is kept); the caller's watchdog ends the request."""
        if self.fault is None:
            self.fault = reason

    async def async_start_new_kernel_client(self) -> KernelClient:
        kc = await super().async_start_new_kernel_client()
        self._watch = ChannelWatch({name: getattr(kc, f"{name}_channel").socket for name in _WATCHED},
                                   self._kernel_pid, self._fault)
        self._watch.start()
        return kc

    async def _kernel_pid(self) -> int | None:
        km = self.km
        if km is None or not await ensure_async(km.is_alive()):
            return None
        return kernel_pid(km)

    async def stop_watch(self) -> None:
        """Stop watching the channels: call it before the kernel is shut down (its end is no fault)."""
        if self._watch is not None:
            await self._watch.stop()
            self._watch = None

    def _drop(self, cell_index: int, notes: list[str]) -> None:
        for note in notes:
            text = f"cell {cell_index}: output dropped: {note}"
            if len(self.dropped) < _MAX_DROPPED_NOTES and text not in self.dropped:
                self.dropped.append(text)

    def _stray(self, parent: str | None) -> bool:
        """Count a message for ``parent``, not the request in flight; True (and ``fault`` set) past a limit."""
        if parent in self._sent:
            self.late += 1
            if self.late > MAX_LATE_MESSAGES:
                self._fault(f"it sent over {MAX_LATE_MESSAGES} messages for requests that had ended")
        else:
            self.foreign += 1
            if self.foreign > MAX_FOREIGN_MESSAGES:
                self._fault(f"it sent over {MAX_FOREIGN_MESSAGES} messages that answer no request of the grader")
        return self.fault is not None

    async def async_execute_cell(self, cell: nbformat.NotebookNode, cell_index: int,
                                 execution_count: int | None = None, store_history: bool = True
                                 ) -> nbformat.NotebookNode:
        self.foreign = self.late = 0  # each request has its own allowance
        return await super().async_execute_cell(cell, cell_index, execution_count, store_history)

    # nbclient's iopub loop, with each message received and rebuilt inside a guard: whatever the kernel
    # sends on iopub is hostile data and must not reach nbformat (or raise) as it came.
    @overrides_private("nbclient.client.NotebookClient._async_poll_output_msg", why="iopub read as hostile data",
                       called_from=("nbclient.client.NotebookClient.async_execute_cell",))
    async def _async_poll_output_msg(self, parent_msg_id: str, cell: nbformat.NotebookNode,
                                     cell_index: int) -> None:
        assert self.kc is not None
        # a reader left by a request that was stopped: only one may read iopub at a time
        if self._reader is not None and not self._reader.done():
            self._reader.cancel()
        self._reader = asyncio.current_task()
        self._sent.add(parent_msg_id)
        while True:
            await asyncio.sleep(0)
            try:
                raw = await ensure_async(self.kc.iopub_channel.get_msg(timeout=None))
            except KernelFault as exc:  # a message past the channel's bounds: the channel is cut
                self._fault(exc.reason)
                return
            except Exception:  # a bad or replayed signature, bad JSON, nesting past the recursion limit
                self._drop(cell_index, ["a message that could not be read"])
                if self._stray(None):
                    return
                continue
            parent = parent_id(raw)
            if parent != parent_msg_id:
                if self._stray(parent):
                    return
                continue
            msg, notes = sanitize_message(raw)
            self._drop(cell_index, notes)
            if msg is None:
                continue
            try:
                self.process_message(msg, cell, cell_index)
            except CellExecutionComplete:
                return
            except Exception as exc:  # the sanitiser should make this impossible; the run must survive it
                self._drop(cell_index, [f"a message the grader could not process ({_reason(exc)})"])

    # nbclient's shell loop without its clock (see the module docstring): the caller bounds the request.
    @overrides_private("nbclient.client.NotebookClient._async_poll_for_reply", why="the shell reply without nbclient's clock",
                       called_from=("nbclient.client.NotebookClient.async_execute_cell",))
    async def _async_poll_for_reply(self, msg_id: str, cell: nbformat.NotebookNode, timeout: int | None,
                                    task_poll_output_msg: asyncio.Future[Any],
                                    task_poll_kernel_alive: asyncio.Future[Any]) -> dict[str, Any]:
        assert self.kc is not None
        try:
            while True:
                await asyncio.sleep(0)
                try:
                    raw = await ensure_async(self.kc.shell_channel.get_msg(timeout=None))
                except KernelFault as exc:  # a message past the channel's bounds: the channel is cut
                    self._fault(exc.reason)
                    raise
                except Exception as exc:  # the reply itself may be the message that was spoiled
                    raise KernelFault(f"it sent a shell message the grader cannot read ({_reason(exc)})") from None
                if parent_id(raw) != msg_id:
                    if self._stray(parent_id(raw)):
                        raise KernelFault(self.fault or "")
                    continue
                with contextlib.suppress(asyncio.TimeoutError):  # the output of the cell, up to its idle status
                    await asyncio.wait_for(task_poll_output_msg, self.iopub_timeout)
                return sanitize_reply(raw, msg_id)
        finally:
            task_poll_kernel_alive.cancel()  # it would cancel a later request's reply when the kernel dies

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
