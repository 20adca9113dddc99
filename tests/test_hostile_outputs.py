"""Whatever comes back from a kernel cannot break the grader. Hypothesis feeds (a) random iopub messages
(random MIME bundles, types, nesting, lone surrogates, metadata of any shape) through the client's own
output handling, nbformat's validation and the decoder, and (b) random received values (any decoded JSON,
wrong shapes, raised records, None) through compare, diagnose and the pictures: the outcome is always a
valid notebook and a clean verdict, hint and picture (or none), never an exception."""
from __future__ import annotations

import functools
import json

import nbformat
import numpy as np
import pytest
from helpers import scaled
from hypothesis import HealthCheck, given
from hypothesis import strategies as st

from grader.course.registry import load_course
from grader.engine.client import GuardedClient
from grader.engine.harness import _decode_value, decode_outputs, mime_type
from grader.engine.iopub import MAX_JSON_DEPTH, sanitize_message
from grader.engine.sandbox import Sandbox
from grader.grade import GradingContext, GradingOptions
from grader.judge.compare import comparison, judge
from grader.judge.diagnose import diagnose
from grader.judge.pictures import picture_of_failure
from grader.judge.score import score_function
from grader.model.values import Missing, Opaque, Raised
from grader.model.verdicts import Verdict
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


@SETTINGS
@given(st.lists(json_values | st.sampled_from([{"t": "array", "shape": [3, 3], "data": [0.0] * 9}]), max_size=4),
       json_values)
def test_random_harness_payloads_decode_to_values_or_clean_failures(results, message):
    for payload in ({"function": "f", "results": results}, message):
        output = {"output_type": "display_data", "data": {mime_type(TOKEN): json.dumps(payload)}, "metadata": {}}
        decoded = decode_outputs([output], TOKEN, "f", len(results))
        assert len(decoded) == len(results)


@pytest.fixture(scope="module")
def judged(layout, robots):
    """Per graded function: its rubric, a few real cases (valid and invalid inputs) and their expected outputs."""
    ctx = GradingContext(load_course(layout), GradingOptions(layout, Sandbox("none"), seed="hostile"))
    table = []
    for notebook, rubric in ctx.rubrics.items():
        cases = ctx.cases("hostile", rubric)
        oracle = ctx.oracle(notebook)
        for function in rubric.functions:
            chosen = cases[function.name][:2] + [c for c in cases[function.name] if set(c.tags) & {"invalid", "zero"}][:2]
            module = ctx.course.module(notebook)
            table += [(function, case, exp, module) for case, exp in zip(chosen, oracle.expected(function, chosen))]
    return table


arrays = st.builds(lambda shape, fill, values: np.resize(np.array(values or [fill], dtype=float), shape),
                   st.lists(st.integers(0, 5), max_size=3).map(tuple) | st.sampled_from([(3, 3), (4,), (3,), (7, 3)]),
                   st.floats(allow_nan=True, allow_infinity=True), st.lists(st.floats(width=64), max_size=12))
leaf_values = (st.none() | st.booleans() | st.floats() | arrays
               | st.builds(Raised, texts, texts, texts, st.booleans()) | st.builds(Opaque, texts)
               | st.builds(Missing, texts) | json_values.map(_decode_value))
received_values = st.recursive(leaf_values, lambda inner: st.tuples(inner, inner) | st.tuples(inner, inner, inner),
                               max_leaves=4)


@scaled(200, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_any_received_value_is_judged_hinted_and_drawn_cleanly(judged, data):
    # half of the draws are invalid inputs (the reference raised); half of the answers are well-formed
    # outputs of some function (the right shape, but for another case or another function)
    raised = [row for row in judged if isinstance(row[2], Raised)]
    function, case, expected, module = data.draw(st.sampled_from(judged) | st.sampled_from(raised))
    diagnoser = functools.partial(diagnose, module)
    received = data.draw(received_values | st.sampled_from([row[2] for row in judged]))
    verdict = judge(case, expected, received, function, module.comparators)
    assert isinstance(verdict, Verdict) and isinstance(verdict.message, str)
    hint = diagnoser(function, case, expected, received)
    assert hint is None or (isinstance(hint, tuple) and all(isinstance(h, str) for h in hint))
    scored = score_function(function, [case], [expected], [received], "", diagnoser, comparators=module.comparators)
    assert 0 <= scored.score <= function.points
    hook = module.pictures.get(function.name) or comparison(function.compare, module.comparators).picture
    picture = picture_of_failure(function, [case], [expected], [received], scored, hook)
    # a picture comes with the label of the case it shows
    assert picture is None or (picture[0] == case.label and isinstance(picture[1], str) and not verdict.passed)
