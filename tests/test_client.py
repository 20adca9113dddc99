"""The grader's end of the kernel's channels, in-process against a fake kernel that sends whatever a
hostile one can: messages for requests never sent, replayed signatures, malformed replies, and a
socket that always has a message ready; and against real sockets, for what happens below the message
loops: a connection dropped for a frame over the limit or closed by the kernel, a message of too many
frames, memory held by libzmq. Each request still ends on the grader's clock, and what the kernel did
becomes that notebook's outcome (a fault), never an exception of the grader."""
from __future__ import annotations

import asyncio
import contextlib
import json
import threading
import time

import nbformat
import numpy as np
import pytest
import zmq
from helpers import scaled
from hypothesis import HealthCheck, given
from hypothesis import strategies as st
from jupyter_client.session import Session
from test_hostile_outputs import messages
from zmq.utils.monitor import recv_monitor_message

from grader.engine import channels
from grader.engine.channels import MAX_FRAMES, RECONNECT_GRACE, BoundedChannel, ChannelWatch
from grader.engine.client import (
    MAX_FOREIGN_MESSAGES,
    MAX_FRAME_BYTES,
    MAX_LATE_MESSAGES,
    GuardedClient,
    KernelFault,
    SandboxedKernelManager,
    bounded_unpack,
)
from grader.engine.execute import _PastWallClock, _Run
from grader.engine.iopub import parent_id, sanitize_reply
from grader.engine.kernel import KernelLaunch
from grader.engine.sandbox import Sandbox
from grader.rubric import KernelLimits


def message(kind: str, parent: str, **content) -> dict:
    return {"msg_type": kind, "header": {"msg_type": kind, "msg_id": f"{kind}-{parent}"},
            "parent_header": {"msg_id": parent}, "metadata": {}, "content": content}


def stream(parent: str, text: str) -> dict:
    return message("stream", parent, name="stdout", text=text)


def idle(parent: str) -> dict:
    return message("status", parent, execution_state="idle")


def reply(parent: str, **content) -> dict:
    return message("execute_reply", parent, **({"status": "ok", "execution_count": 1} | content))


class Channel:
    """A channel of the fake kernel: hands out its messages in order (raising those that are
    exceptions), then has nothing more (waits forever, as a quiet socket does)."""

    def __init__(self, *items) -> None:
        self.items = list(items)

    async def get_msg(self, timeout=None):
        if not self.items:
            await asyncio.Event().wait()
        item = self.items.pop(0)
        if isinstance(item, Exception):
            raise item
        return item


class AlwaysReady:
    """A channel that always has a message ready and answers without yielding to the event loop, as
    pyzmq does for a socket with data waiting: the kernel floods it with output for the request."""

    def __init__(self, parent: str) -> None:
        self.parent, self.sent = parent, 0

    async def get_msg(self, timeout=None):
        self.sent += 1
        return stream(self.parent, "x")


class FakeKernel:
    """What nbclient asks of a kernel client: execute (request ids req-1, req-2, ...), the shell and
    iopub channels, and whether the kernel is alive."""

    def __init__(self, shell, iopub) -> None:
        self.shell_channel, self.iopub_channel, self.requests = shell, iopub, 0

    def execute(self, code, **kwargs) -> str:
        self.requests += 1
        return f"req-{self.requests}"

    async def is_alive(self) -> bool:
        return True


def runner(shell, iopub, cells: int = 1) -> _Run:
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(f"x = {i}") for i in range(cells)])
    # the wait for a cell's output ends at its idle status; the wall-clock bound is for a kernel that never
    # sends one, which no test here is: 1 s failed on a loaded machine (10,000 late messages to drain first)
    client = GuardedClient(nb, None, KernelLimits(), allow_errors=True, record_timing=False, iopub_timeout=120)
    client.kc = FakeKernel(shell, iopub)
    return _Run(client, None, {}, time.monotonic() + 3600, nb, {})


def run_all(run: _Run, cpu_limit: float = 60.0) -> None:
    async def cells() -> None:
        for index, cell in enumerate(run.client.nb.cells):
            await run.execute(cell, index, cpu_limit)
    asyncio.run(cells())


def test_late_messages_of_earlier_requests_are_dropped_and_a_flood_of_them_is_a_fault():
    late = [stream("req-1", "late")] * (MAX_LATE_MESSAGES - 1)  # with a late reply: the most a request takes
    run = runner(Channel(reply("req-1"), reply("req-1"), reply("req-2")),
                 Channel(stream("req-1", "a"), idle("req-1"), *late, stream("req-2", "b"), idle("req-2")), cells=2)
    run_all(run)
    assert [[o.text for o in c.outputs] for c in run.client.nb.cells] == [["a"], ["b"]]
    assert run.client.fault is None
    run = runner(Channel(reply("req-1")), Channel(stream("req-1", "a"), idle("req-1"), *late, *late[:2]), cells=2)
    with pytest.raises(KernelFault, match=f"over {MAX_LATE_MESSAGES} messages for requests that had ended"):
        run_all(run)


def test_a_flood_of_messages_for_requests_never_sent_is_the_kernels_fault_on_either_channel():
    foreign = [stream("never-sent", "x")] * (MAX_FOREIGN_MESSAGES + 1)
    with pytest.raises(KernelFault, match=f"over {MAX_FOREIGN_MESSAGES} messages that answer no request"):
        run_all(runner(Channel(), Channel(*foreign)))  # the shell never replies: the watchdog ends the request
    foreign_replies = [reply("never-sent")] * (MAX_FOREIGN_MESSAGES + 1)
    with pytest.raises(KernelFault, match="answer no request"):
        run_all(runner(Channel(*foreign_replies, reply("req-1")), Channel(idle("req-1"))))


def test_a_few_strays_are_dropped_and_the_cell_completes():
    strays = [stream("never-sent", "x"), reply("never-sent"), {"parent_header": ["not", "a", "dict"]}]
    run = runner(Channel(*strays, reply("req-1")), Channel(*strays, stream("req-1", "mine"), idle("req-1")))
    run_all(run)
    assert [o.text for o in run.client.nb.cells[0].outputs] == ["mine"]
    assert run.client.fault is None and run.client.foreign == 6


def test_a_replayed_signature_on_shell_is_the_kernels_fault_and_on_iopub_a_dropped_message():
    duplicate = ValueError("Duplicate Signature: b'0f0f'")
    run = runner(Channel(reply("req-1")), Channel(duplicate, stream("req-1", "a"), idle("req-1")))
    run_all(run)
    assert run.client.dropped == ["cell 0: output dropped: a message that could not be read"]
    with pytest.raises(KernelFault, match=r"shell message the grader cannot read \(ValueError: Duplicate Signature"):
        run_all(runner(Channel(duplicate, reply("req-1")), Channel(idle("req-1"))))


def test_a_malformed_reply_is_read_as_an_error_reply():
    run = runner(Channel(reply("req-1", status={"no": 1}, execution_count="seven")), Channel(idle("req-1")))
    run_all(run)  # nbclient reads its status and count: neither may raise
    assert run.client.nb.cells[0].outputs == []


def test_the_graders_clock_ends_a_request_whose_socket_never_runs_dry():
    """nbclient's own deadline is checked only when no message comes (and polls so that a ready
    socket never yields): here output for the request never stops, and no reply comes."""
    flood = AlwaysReady("req-1")
    run = runner(Channel(), flood)
    outcome: list[object] = []

    def target() -> None:
        try:
            run_all(run, cpu_limit=0.05)  # 0.2 s of wall-clock time
        except Exception as exc:
            outcome.append(exc)

    worker = threading.Thread(target=target, daemon=True)
    worker.start()
    worker.join(120)  # a guard against a hang, not a speed limit: the flood starved the clock if it fires
    assert not worker.is_alive(), f"the request was never stopped ({flood.sent} messages read)"
    assert len(outcome) == 1 and isinstance(outcome[0], _PastWallClock)


anything = st.recursive(st.none() | st.booleans() | st.integers() | st.floats() | st.text(),
                        lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(), inner, max_size=3),
                        max_leaves=10)


@pytest.mark.slow  # seconds of computing: make test-fast leaves it out
@scaled(200)
@given(st.dictionaries(st.sampled_from(["content", "parent_header", "header", "msg_type"]), anything) | anything,
       st.text())
def test_any_reply_is_read_as_a_status_and_a_count(raw, msg_id):
    assert parent_id(raw) is None or isinstance(parent_id(raw), str)
    clean = sanitize_reply(raw, msg_id)
    assert clean["parent_header"] == {"msg_id": msg_id}
    assert clean["content"]["status"] in ("ok", "error", "aborted")
    count = clean["content"]["execution_count"]
    assert count is None or (type(count) is int and count >= 0)


def for_the_request(raw: dict) -> dict:
    """``raw`` as an answer to the request in flight, where the strategy made it answer "parent"."""
    return raw | {"parent_header": {"msg_id": "req-1"}} if raw.get("parent_header") == {"msg_id": "parent"} else raw


@pytest.mark.slow  # seconds of computing: make test-fast leaves it out
@scaled(50, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(messages.map(for_the_request), max_size=8), st.lists(messages.map(for_the_request), max_size=3))
def test_any_messages_on_either_channel_end_the_cell_or_fault_the_kernel_and_leave_a_valid_notebook(iopub, shell):
    run = runner(Channel(*shell, reply("req-1")), Channel(*iopub, idle("req-1")))
    with contextlib.suppress(KernelFault):  # the kernel's fault: its notebook's outcome
        run_all(run)
    nbformat.validate(run.client.nb)
    json.dumps(run.client.nb).encode("utf-8")  # writable: no lone surrogate survived
    json.dumps(run.client.dropped).encode("utf-8")


def test_a_dense_message_is_refused_before_it_is_parsed(tmp_path):
    """30 MB of "[]," would parse into 10^7 lists (over 500 MB in the grader); an FK answer for a clip
    is parsed as before."""
    unpack = bounded_unpack(json.loads)
    dense = b'{"name": "stdout", "text": "", "pad": [' + b"[]," * 10_000_000 + b"[]]}"
    with pytest.raises(ValueError, match="over 1,000,000 JSON values"):
        unpack(dense)
    answer = json.dumps({"text": json.dumps(np.zeros((400, 31, 3)).tolist())}).encode()
    assert len(json.loads(unpack(answer)["text"])) == 400
    km = SandboxedKernelManager(Sandbox("none"), KernelLaunch(tmp_path / "work", tmp_path / "conn"))
    assert km.client().session.unpack(b'{"a": [1, 2]}') == {"a": [1, 2]}


def test_a_frame_over_the_limit_never_reaches_the_grader(tmp_path):
    """The kernel binds, the grader's sockets connect (as jupyter_client does): a peer that sends a
    frame over MAX_FRAME_BYTES is disconnected before the frame is queued, so it never takes memory
    in the grader (the kernel loses that channel, which the channels' watch makes its fault: below)."""
    km = SandboxedKernelManager(Sandbox("none"), KernelLaunch(tmp_path / "work", tmp_path / "conn"))
    kernel_context = zmq.Context()
    kernel = kernel_context.socket(zmq.PUSH)
    kernel.bind(f"ipc://{tmp_path}/channel")

    async def disconnected_with_nothing_queued() -> bool:
        grader = km.client_context.socket(zmq.PULL)
        monitor = grader.get_monitor_socket(zmq.EVENT_DISCONNECTED)
        grader.connect(f"ipc://{tmp_path}/channel")
        kernel.send(bytes(MAX_FRAME_BYTES + 1))
        event = await asyncio.wait_for(recv_monitor_message(monitor), 60)  # a guard against a hang
        return event["event"] == zmq.EVENT_DISCONNECTED and await grader.poll(0) == 0

    try:
        assert asyncio.run(disconnected_with_nothing_queued())
    finally:
        kernel.close(linger=0)
        kernel_context.term()
        km.close_client_context()


def test_a_message_past_the_channels_bounds_ends_the_request_as_the_kernels_fault_on_either_channel():
    cut = KernelFault("it sent one message of 107 frames")
    with pytest.raises(KernelFault, match="107 frames"):
        run_all(runner(Channel(reply("req-1")), Channel(cut, idle("req-1"))))
    with pytest.raises(KernelFault, match=r"^it sent one message of 107 frames$"):  # not "cannot read"
        run_all(runner(Channel(cut), Channel(idle("req-1"))))


class KernelEnd:
    """The kernel's end of one channel, bound as ipykernel binds it, and the grader's end connected to
    it with the grader's socket options; ``pids`` is what the watch is told of the kernel process."""

    def __init__(self, tmp_path, pids) -> None:
        self.url, self.pids, self.asked = f"ipc://{tmp_path}/channel", list(pids), 0
        self.km = SandboxedKernelManager(Sandbox("none"), KernelLaunch(tmp_path / "work", tmp_path / "conn"))
        self.context = zmq.Context()
        self.socket = self.bind()
        self.grader = self.km.client_context.socket(zmq.PULL)
        self.grader.connect(self.url)
        self.faults: list[str] = []

    def bind(self) -> zmq.Socket:
        socket = self.context.socket(zmq.PUSH)
        socket.bind(self.url)
        return socket

    async def kernel(self) -> int | None:
        self.asked += 1
        return self.pids[min(self.asked, len(self.pids)) - 1]

    async def connected(self) -> None:
        self.socket.send(b"hello")
        assert await asyncio.wait_for(self.grader.recv(), 60) == b"hello"  # a guard against a hang

    async def asked_twice(self) -> None:
        """Until the watch has seen a drop and decided on it (it asks for the kernel at both)."""
        while self.asked < 2:
            await asyncio.sleep(0.01)

    def close(self) -> None:
        self.socket.close(linger=0)
        self.context.term()
        self.km.close_client_context()


def watched(tmp_path, act, pids=(7,), until=KernelEnd.asked_twice) -> list[str]:
    """The faults a watch of one channel (named iopub) reports when the kernel's end does ``act``."""
    end = KernelEnd(tmp_path, pids)

    async def run() -> list[str]:
        watch = ChannelWatch({"iopub": end.grader}, end.kernel, end.faults.append)
        watch.start()
        await end.connected()
        await act(end)
        await asyncio.wait_for(until(end), 60)  # a guard against a hang
        await watch.stop()
        return end.faults

    try:
        return asyncio.run(run())
    finally:
        end.close()


async def oversized(end: KernelEnd) -> None:
    end.socket.send(bytes(MAX_FRAME_BYTES + 1))


async def closed(end: KernelEnd) -> None:
    end.socket.close(linger=0)


async def rebound(end: KernelEnd) -> None:
    end.socket.close(linger=0)
    end.socket = end.bind()
    await end.connected()


def test_a_frame_over_the_limit_is_the_fault_of_the_kernel_whose_channel_it_dropped(tmp_path):
    assert watched(tmp_path, oversized) == [
        f"it sent a message over the size limit on its iopub channel (a frame over {MAX_FRAME_BYTES // 2**20} "
        f"MiB: output printed faster than the kernel sends it, or bytes that break ZeroMQ's framing), which "
        f"dropped the connection"]


def test_a_channel_the_kernel_closed_is_its_fault_while_its_process_runs_on(tmp_path):
    assert watched(tmp_path, closed) == [
        f"it dropped its iopub connection and did not come back within {RECONNECT_GRACE:g} s while its process ran on"]


def test_a_kernel_that_died_or_was_replaced_is_no_fault_of_the_watch(tmp_path):
    assert watched(tmp_path, closed, pids=(7, None)) == []  # its death is reported where it is found
    assert watched(tmp_path, closed, pids=(7, 8)) == []  # a restarted kernel: another process


def test_a_channel_that_comes_back_is_no_fault(tmp_path):
    async def past_the_grace(end: KernelEnd) -> None:
        await asyncio.sleep(2 * RECONNECT_GRACE)

    assert watched(tmp_path, rebound, until=past_the_grace) == []


def test_messages_held_by_libzmq_past_the_limit_cut_the_channels(tmp_path, monkeypatch):
    """One message of 40 frames of 8 MiB, sent from one buffer: libzmq holds all of it before the first
    frame can be read. Past the watch's limit on the grader's memory the channel is cut (libzmq frees
    what it held) and the kernel is at fault; nothing of the message can be read."""
    monkeypatch.setattr(channels, "MAX_HELD_BYTES", 64 * 2**20)
    block = memoryview(bytes(8 * 2**20))

    async def many_frames(end: KernelEnd) -> None:
        end.socket.send_multipart([block] * 40, copy=False)

    async def faulted(end: KernelEnd) -> None:
        while not end.faults:
            await asyncio.sleep(0.01)
        assert await end.grader.poll(500) == 0  # dropped, not queued: a guard, not a speed limit

    end_faults = watched(tmp_path, many_frames, until=faulted)
    assert end_faults == ["it sent more than the grader may hold: messages not yet read took over 64 MiB of its memory"]


def test_a_message_of_more_frames_or_bytes_than_an_honest_one_is_refused_before_it_is_copied(tmp_path):
    end = KernelEnd(tmp_path, (7,))
    session = Session(key=b"k")
    channel = BoundedChannel(end.grader, session)

    async def read() -> None:
        session.send(end.socket, "stream", {"name": "stdout", "text": "honest"})
        assert (await channel.get_msg())["content"] == {"name": "stdout", "text": "honest"}
        session.send(end.socket, "stream", {"name": "stdout", "text": "x"}, buffers=[b"b"] * 11)
        with pytest.raises(KernelFault, match=f"one message of 17 frames and 0 MiB, over the limit of {MAX_FRAMES} "
                                              f"frames and {MAX_FRAME_BYTES // 2**20 + 1} MiB"):
            await channel.get_msg()
        session.send(end.socket, "stream", {"name": "stdout", "text": "after"})
        assert await end.grader.poll(500) == 0  # the channel is cut: a guard, not a speed limit

    try:
        asyncio.run(read())
    finally:
        end.close()
