"""The grader's end of the kernel's channels, in-process against a fake kernel that sends whatever a
hostile one can: messages for requests never sent, replayed signatures, malformed replies, and a
socket that always has a message ready. Each request still ends on the grader's clock, and what the
kernel did becomes that notebook's outcome (a fault), never an exception of the grader."""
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
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_hostile_outputs import messages
from zmq.utils.monitor import recv_monitor_message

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
    client = GuardedClient(nb, None, KernelLimits(), allow_errors=True, record_timing=False, iopub_timeout=1)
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


@settings(max_examples=200, deadline=None)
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


@settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(messages.map(for_the_request), max_size=8), st.lists(messages.map(for_the_request), max_size=3))
def test_any_messages_on_either_channel_end_the_cell_or_fault_the_kernel_and_leave_a_valid_notebook(iopub, shell):
    run = runner(Channel(*shell, reply("req-1")), Channel(*iopub, idle("req-1")))
    with contextlib.suppress(KernelFault):  # the kernel's fault: its notebook's outcome
        run_all(run)
    nbformat.validate(run.client.nb)
    json.dumps(run.client.nb).encode("utf-8")  # writable: no lone surrogate survived
    json.dumps(run.client.dropped).encode("utf-8")


def test_a_dense_message_is_refused_before_it_is_parsed():
    """30 MB of "[]," would parse into 10^7 lists (over 500 MB in the grader); an FK answer for a clip
    is parsed as before."""
    unpack = bounded_unpack(json.loads)
    dense = b'{"name": "stdout", "text": "", "pad": [' + b"[]," * 10_000_000 + b"[]]}"
    with pytest.raises(ValueError, match="over 1,000,000 JSON values"):
        unpack(dense)
    answer = json.dumps({"text": json.dumps(np.zeros((400, 31, 3)).tolist())}).encode()
    assert len(json.loads(unpack(answer)["text"])) == 400
    assert SandboxedKernelManager(None, None).client().session.unpack(b'{"a": [1, 2]}') == {"a": [1, 2]}


def test_a_frame_over_the_limit_never_reaches_the_grader(tmp_path):
    """The kernel binds, the grader's sockets connect (as jupyter_client does): a peer that sends a
    frame over MAX_FRAME_BYTES is disconnected before the frame is queued, so it never takes memory
    in the grader (the kernel loses that channel, and its requests end on the grader's clock)."""
    km = SandboxedKernelManager(None, None)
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
