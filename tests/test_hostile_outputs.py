"""Whatever comes back from a kernel cannot break the grader. Hypothesis feeds random iopub messages (random
MIME bundles, types, nesting, lone surrogates, metadata of any shape) through the client's own output handling,
nbformat's validation and the decoder: the outcome is always a valid notebook and one value per case, never an
exception. What is done with the decoded values (compare, diagnose, draw, format) is test_judging_boundary's."""
from __future__ import annotations

import json

import nbformat
import pytest
from helpers import scaled
from hypothesis import HealthCheck, given
from hypothesis import strategies as st

from grader.engine.client import GuardedClient
from grader.engine.harness import decode_outputs, mime_type
from grader.engine.iopub import MAX_JSON_DEPTH, sanitize_message
from grader.rubric import KernelLimits

TOKEN = "e" * 32
SETTINGS = scaled(100, suppress_health_check=[HealthCheck.too_slow])

texts = st.text(alphabet=st.characters(min_codepoint=0, max_codepoint=0x10FFFF, blacklist_categories=()),
                max_size=30)  # surrogates included: JSON can carry them, UTF-8 cannot
scalars = st.none() | st.booleans() | st.integers() | st.floats() | texts
json_values = st.recursive(scalars, lambda inner: st.lists(inner, max_size=4)
                           | st.dictionaries(texts, inner, max_size=4), max_leaves=25)


def nested(depth: int):
    value: object = 1
    for _ in range(depth):
        value = {"a": [value]}
    return value


mimes = st.sampled_from(["text/plain", "text/html", "image/png", "application/json", "application/x-foo",
                         "application/vnd.x+json", "image/svg+json", mime_type(TOKEN), "not a mime", "",
                         "text/plain\x00"]) | texts
bundles = st.dictionaries(mimes, json_values | st.just(nested(MAX_JSON_DEPTH + 5)), max_size=4) | json_values
contents = st.fixed_dictionaries({}, optional={
    "data": bundles, "metadata": json_values, "text": json_values, "name": json_values,
    "ename": json_values, "evalue": json_values, "traceback": json_values, "execution_count": json_values,
    "transient": st.fixed_dictionaries({"display_id": json_values}) | json_values,
    "execution_state": st.sampled_from(["busy", "idle"]) | json_values, "wait": json_values})
messages = st.fixed_dictionaries({
    "msg_type": st.sampled_from(["stream", "display_data", "execute_result", "error", "update_display_data",
                                 "clear_output", "status", "execute_input", "comm_open", "comm_msg"]) | texts,
    "content": contents | json_values,
    "parent_header": st.just({"msg_id": "parent"}) | json_values,
    "header": json_values, "metadata": json_values})


@pytest.fixture(scope="module")
def client():
    return GuardedClient(nbformat.v4.new_notebook(), None, KernelLimits(), record_timing=False)  # as run_notebook makes it


@pytest.mark.slow  # seconds of computing: make test-fast leaves it out
@SETTINGS
@given(st.lists(messages, max_size=8))
def test_random_iopub_messages_leave_a_valid_notebook_and_a_clean_decode(client, sequence):
    cell = nbformat.v4.new_code_cell("x")
    client.nb = nbformat.v4.new_notebook(cells=[cell])
    client._display_id_map, client.clear_before_next_output = {}, False
    client._cell_bytes, client.total = {}, 0
    for raw in sequence:
        msg, notes = sanitize_message(raw)
        assert all(isinstance(n, str) and n.encode("utf-8") for n in notes)  # notes reach result.json
        if msg is None:
            continue
        try:
            client.process_message(msg, cell, 0)
        except Exception as exc:  # only nbclient's own "the cell is done" signal may come out
            assert type(exc).__name__ == "CellExecutionComplete"
    nbformat.validate(client.nb)
    json.dumps(client.nb).encode("utf-8")  # writable: no lone surrogate survived
    decoded = decode_outputs(cell.outputs, TOKEN, "f", 3)
    assert len(decoded) == 3


@pytest.mark.slow  # seconds of computing: make test-fast leaves it out
@SETTINGS
@given(st.lists(json_values | st.sampled_from([{"t": "array", "shape": [3, 3], "data": [0.0] * 9}]), max_size=4),
       json_values)
def test_random_harness_payloads_decode_to_values_or_clean_failures(results, message):
    for payload in ({"function": "f", "results": results}, message):
        output = {"output_type": "display_data", "data": {mime_type(TOKEN): json.dumps(payload)}, "metadata": {}}
        decoded = decode_outputs([output], TOKEN, "f", len(results))
        assert len(decoded) == len(results)
