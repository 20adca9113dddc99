"""The grader's zmq channels to a kernel: what libzmq does below the message loops, watched.

:mod:`.client` reads messages; two things happen out of its sight, where no message comes to tell it:

- **A dropped connection.** A frame over a socket's ``MAXMSGSIZE`` makes libzmq drop that connection
  for good (a protocol error: it does not reconnect), and a kernel may close its end of a channel
  itself. Either way the grader would wait out every time limit for messages that can no longer come.
  :class:`ChannelWatch` reads each socket's monitor (``get_monitor_socket``): a connection that
  dropped and is not back within :data:`RECONNECT_GRACE` seconds, while the kernel process that held
  it still runs, is the kernel's fault. libzmq retries a connection whose peer closed it and never
  one it dropped for a protocol error, so the reason tells the two apart. A kernel that died is not
  at fault here (the caller reports its death), nor one that is back in time (a restarted kernel binds
  the same addresses); the caller stops the watch before it shuts the kernel down.
- **A message of many frames.** libzmq bounds each frame (``MAXMSGSIZE``) and the number of queued
  messages (``RCVHWM``), not the frames of one message, and it delivers a multipart message whole: a
  kernel can send one message of a hundred 30 MiB frames from a single buffer (costing it 30 MiB), and
  libzmq's I/O thread holds all of it in the grader before its first frame can be read. So reading
  frame by frame bounds nothing; :class:`BoundedChannel` only keeps such a message from being copied
  (more than :data:`MAX_FRAMES` frames, or more bytes than one frame's limit and :data:`FRAMING_BYTES`,
  is refused and its channel disconnected, which makes libzmq free what it queued). What bounds the
  memory is :class:`ChannelWatch`'s sample of the grader's resident memory every
  :data:`MEMORY_POLL` seconds: past :data:`MAX_HELD_BYTES` over what it was when the watch began,
  every channel is disconnected. Not bounded: what libzmq takes between two samples (what the kernel
  can push through a Unix socket in :data:`MEMORY_POLL` seconds), which still counts in the grader's peak.

No honest kernel message of this course carries binary buffers (ipykernel's output, matplotlib's
inline figures and the harness's answers are all JSON): a message has 6 frames on shell, 7 on iopub.
Each fault reaches the caller as a reason (``on_fault``) or a :class:`KernelFault`; the notebook ends
as crashed.
"""
from __future__ import annotations

import asyncio
import contextlib
import time
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from typing import Any

import psutil
import zmq
import zmq.asyncio
from jupyter_client.channels import AsyncZMQSocketChannel
from zmq.utils.monitor import parse_monitor_message

from ..private_parts import overrides_private

__all__ = ["KernelFault", "BoundedChannel", "ChannelWatch", "MAX_FRAMES", "FRAMING_BYTES", "MAX_HELD_BYTES",
           "MEMORY_POLL", "RECONNECT_GRACE"]

#: Frames one message may have: an honest one has at most 7 (iopub's topic, delimiter, signature,
#: header, parent header, metadata, content); the rest leaves room for a few buffers.
MAX_FRAMES = 16
#: Bytes one message may have beyond its largest frame's limit (headers, signature, metadata).
FRAMING_BYTES = 2**20
#: Growth of the grader's resident memory while a kernel runs past which its channels are cut: far over
#: what an honest run adds (its outputs are capped at a few MiB, the harness's at 64 MiB).
MAX_HELD_BYTES = 512 * 2**20
#: How often the watch samples the grader's memory and the sockets' events, in seconds.
MEMORY_POLL = 0.02
#: How long a dropped connection may take to come back before it is the kernel's fault, in seconds
#: (libzmq retries a closed one within 0.1 s).
RECONNECT_GRACE = 1.0
_WATCHED_EVENTS = zmq.EVENT_DISCONNECTED | zmq.EVENT_CONNECT_RETRIED | zmq.EVENT_HANDSHAKE_SUCCEEDED


class KernelFault(Exception):
    """The kernel broke the message protocol (only a tampered kernel does): an outcome of the run, not an
    error of the grader; :mod:`.execute` ends the notebook as crashed."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


def disconnect(socket: zmq.Socket[Any]) -> None:
    """Cut ``socket``'s connection: libzmq drops what it queued for it, and the socket stays usable
    (a send waits, a read never ends), so nothing in flight raises."""
    endpoint = socket.getsockopt(zmq.LAST_ENDPOINT)
    assert isinstance(endpoint, bytes)
    with contextlib.suppress(zmq.ZMQError):  # already cut
        socket.disconnect(endpoint)


def frame_limit(socket: zmq.Socket[Any]) -> int:
    """The largest frame ``socket`` takes (its ``MAXMSGSIZE``), in bytes."""
    limit = socket.getsockopt(zmq.MAXMSGSIZE)
    assert isinstance(limit, int)
    return limit


class BoundedChannel(AsyncZMQSocketChannel):
    """jupyter_client's channel that copies a message out of libzmq only when it has at most
    :data:`MAX_FRAMES` frames and at most one frame's limit plus :data:`FRAMING_BYTES` bytes; past
    either the channel is disconnected and :class:`KernelFault` raised."""

    @overrides_private("jupyter_client.channels.AsyncZMQSocketChannel._recv", why="a message's frames bounded before the copy",
                       called_from=("jupyter_client.channels.AsyncZMQSocketChannel.get_msg",))
    async def _recv(self, **kwargs: Any) -> dict[str, Any]:  # type: ignore[override]  # as its base says
        assert self.socket is not None
        frames = await self.socket.recv_multipart(copy=False, **kwargs)
        size = sum(frame.buffer.nbytes for frame in frames)  # no copy: the bytes are libzmq's
        limit = frame_limit(self.socket) + FRAMING_BYTES
        if len(frames) > MAX_FRAMES or size > limit:
            disconnect(self.socket)
            raise KernelFault(f"it sent one message of {len(frames):,} frames and {size / 2**20:,.0f} MiB, over "
                              f"the limit of {MAX_FRAMES} frames and {limit / 2**20:.0f} MiB")
        _, message = self.session.feed_identities([frame.bytes for frame in frames])
        return self.session.deserialize(message)


@dataclass
class _Connection:
    """What the watch knows of one channel's connection: since when it is down, and the kernel then."""

    name: str
    socket: zmq.asyncio.Socket
    monitor: zmq.asyncio.Socket
    down_since: float | None = None
    retried: bool = False
    kernel: int | None = None


class ChannelWatch:
    """Watches ``sockets`` (by channel name) and the grader's memory until stopped (see the module
    docstring); calls ``on_fault`` with the reason once, when the kernel is at fault.

    ``kernel`` returns the id (pid) of the kernel process while it runs, None once it is gone.
    """

    def __init__(self, sockets: dict[str, zmq.asyncio.Socket], kernel: Callable[[], Awaitable[int | None]],
                 on_fault: Callable[[str], None]) -> None:
        self._kernel, self._on_fault = kernel, on_fault
        self._connections = [_Connection(name, socket, socket.get_monitor_socket(_WATCHED_EVENTS))
                             for name, socket in sockets.items()]
        self._process = psutil.Process()
        self._task: asyncio.Task[None] | None = None

    def start(self) -> None:
        self._task = asyncio.ensure_future(self._run())

    async def stop(self) -> None:
        """Stop watching (before the kernel is shut down: its end would look like a drop)."""
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
            self._task = None
        for connection in self._connections:
            with contextlib.suppress(zmq.ZMQError):
                connection.socket.disable_monitor()
            connection.monitor.close(linger=0)
        self._connections = []

    def _fault(self, reason: str) -> None:
        for connection in self._connections:
            disconnect(connection.socket)
        self._on_fault(reason)

    async def _run(self) -> None:
        poller = zmq.asyncio.Poller()
        for connection in self._connections:
            poller.register(connection.monitor, zmq.POLLIN)
        base = self._process.memory_info().rss
        while True:
            ready = dict(await poller.poll(MEMORY_POLL * 1000))
            for connection in self._connections:
                if connection.monitor in ready:
                    await self._events(connection)
            held = self._process.memory_info().rss - base
            if held > MAX_HELD_BYTES:
                self._fault(f"it sent more than the grader may hold: messages not yet read took over "
                            f"{MAX_HELD_BYTES / 2**20:.0f} MiB of its memory")
                return
            for connection in self._connections:
                reason = await self._dropped(connection)
                if reason:
                    self._fault(reason)
                    return

    async def _events(self, connection: _Connection) -> None:
        """Read every event the monitor of ``connection`` has queued."""
        while True:
            try:
                event = parse_monitor_message(await connection.monitor.recv_multipart(zmq.NOBLOCK))["event"]
            except zmq.Again:
                return
            if event == zmq.EVENT_DISCONNECTED and connection.down_since is None:
                connection.down_since, connection.retried = time.monotonic(), False
                connection.kernel = await self._kernel()
            elif event == zmq.EVENT_CONNECT_RETRIED:
                connection.retried = True
            elif event == zmq.EVENT_HANDSHAKE_SUCCEEDED:
                connection.down_since = None

    async def _dropped(self, connection: _Connection) -> str | None:
        """The kernel's fault when ``connection`` has been down for the grace period while the kernel
        process that held it still runs; None otherwise."""
        if connection.down_since is None or time.monotonic() - connection.down_since < RECONNECT_GRACE:
            return None
        connection.down_since = None
        now = await self._kernel()
        if connection.kernel is None or now != connection.kernel:
            return None  # the kernel died (or was replaced): its death is reported where it is found
        if connection.retried:
            return (f"it dropped its {connection.name} connection and did not come back within "
                    f"{RECONNECT_GRACE:g} s while its process ran on")
        return (f"it sent a message over the size limit on its {connection.name} channel (a frame over "
                f"{frame_limit(connection.socket) / 2**20:.0f} MiB: output printed faster than the kernel sends "
                f"it, or bytes that break ZeroMQ's framing), which dropped the connection")
