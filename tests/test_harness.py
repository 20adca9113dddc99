"""The data channel: only the harness's own, token-tagged output is read, and decoded with bounds."""
from __future__ import annotations

import json

import numpy as np

from grader.engine.harness import (
    MAX_ELEMENTS,
    Missing,
    Opaque,
    Raised,
    decode_outputs,
    harness_source,
    mime_type,
)
from grader.judge.cases import Case


def display(token: str, payload) -> dict:
    return {"output_type": "display_data", "data": {mime_type(token): json.dumps(payload)}, "metadata": {}}


def test_reads_only_the_token_it_made():
    forged = display("0" * 32, {"function": "f", "results": [{"ok": {"t": "bool", "v": True}}]})
    real = display("a" * 32, {"function": "f", "results": [{"ok": {"t": "bool", "v": False}}]})
    assert decode_outputs([forged, real], "a" * 32, "f", 1) == [False]
    assert isinstance(decode_outputs([forged], "a" * 32, "f", 1)[0], Missing)


def test_decodes_arrays_tuples_errors_and_special_floats():
    token = "b" * 32
    results = [{"ok": {"t": "array", "shape": [2], "data": [1.0, "nan"], "type": "ndarray"}},
               {"ok": {"t": "tuple", "n": 2, "items": [{"t": "array", "shape": [1], "data": [2.0]},
                                                       {"t": "array", "shape": [], "data": [0.5], "type": "float"}]}},
               {"raised": {"ename": "ValueError", "evalue": "zero", "traceback": "tb", "value_error": True}},
               {"ok": {"t": "opaque", "d": "str"}}]
    out = decode_outputs([display(token, {"function": "f", "results": results})], token, "f", 4)
    assert np.isnan(out[0][1]) and out[0][0] == 1.0
    assert out[1][1] == 0.5 and out[1][0].shape == (1,)
    assert out[2] == Raised("ValueError", "zero", "tb", True)
    assert out[3] == Opaque("str")


def test_malformed_payloads_never_raise():
    token = "c" * 32
    bad = [{"ok": {"t": "array", "shape": [3], "data": [1.0]}},  # shape and data disagree
           {"ok": {"t": "array", "shape": [MAX_ELEMENTS + 1], "data": []}},
           {"ok": {"t": "array", "shape": [1], "data": [[1]]}},
           {"ok": "x"}, 5]
    out = decode_outputs([display(token, {"function": "f", "results": bad})], token, "f", 5)
    assert all(isinstance(o, Opaque) for o in out)
    garbage = {"output_type": "display_data", "data": {mime_type(token): "{not json"}}
    assert all(isinstance(o, Missing) for o in decode_outputs([garbage], token, "f", 2))
    short = display(token, {"function": "f", "results": []})
    assert all(isinstance(o, Missing) for o in decode_outputs([short], token, "f", 2))


def test_harness_cell_holds_only_data_and_a_tokened_name():
    cases = [Case("rot_x", "c", (np.array([1.0, 2.0]),), {"tol": 0.1})]
    source = harness_source("rot_x", cases, "d" * 32)
    compile(source, "harness", "exec")
    assert "__kinegrade_harness_" + "d" * 32 in source
    assert "__ndarray__" in source and "'rot_x'" in source
