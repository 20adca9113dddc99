"""The data channel: only the harness's own, token-tagged output is read, and decoded with bounds."""
from __future__ import annotations

import ast
import inspect
import json
import textwrap
import types
from pathlib import Path

import numpy as np
import pytest
from helpers import scaled
from hypothesis import HealthCheck, given
from hypothesis import strategies as st

from grader.engine import kernel_side
from grader.engine.harness import (
    MAX_DATA_DEPTH,
    MAX_DIGITS,
    MAX_DIMENSIONS,
    MAX_ELEMENTS,
    MAX_ITEMS,
    MAX_MESSAGE_BYTES,
    MAX_TEXT,
    call_in_process,
    decode_outputs,
    harness_source,
    mime_type,
)
from grader.engine.kernel_side import codec as kernel_codec
from grader.engine.kernel_side import harness_cell as kernel_cell
from grader.model.cases import Case
from grader.model.values import Missing, Opaque, Raised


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


def _tokened_call(node: ast.stmt) -> bool:
    """Whether ``node`` is one call of the tokened harness function with constants only."""
    return (isinstance(node, ast.Expr) and isinstance(node.value, ast.Call)
            and isinstance(node.value.func, ast.Name) and node.value.func.id == "__kinegrade_harness_" + "d" * 32
            and all(isinstance(a, ast.Constant) for a in node.value.args) and not node.value.keywords)


def test_harness_cell_holds_only_data_and_a_tokened_name():
    cases = [Case("c", (np.array([1.0, 2.0]),), {"tol": 0.1})]
    source = harness_source("rot_x", cases, "d" * 32)
    assert "__ndarray__" in source and "'rot_x'" in source
    # at the top level of a run's first harness cell: the tokened function and one call of it
    (function, call) = ast.parse(source).body
    assert isinstance(function, ast.FunctionDef) and function.name == "__kinegrade_harness_" + "d" * 32
    assert _tokened_call(call)
    # every name the kernel-side modules bind is a local of the tokened function
    assert {type(node) for node in function.body} <= {ast.Expr, ast.Import, ast.ImportFrom, ast.Assign, ast.FunctionDef}
    # every later cell of the run: the call alone, none of the kernel-side code again
    later = harness_source("rot_x", cases, "d" * 32, define=False)
    (only,) = ast.parse(later).body
    assert _tokened_call(only) and "def " not in later and len(later) < len(source) - 5000


def test_a_later_harness_cell_calls_the_function_the_first_defined(monkeypatch):
    """Two cells in one namespace, as in one kernel: the second, without the definition, gets the same
    answers; a namespace where the first never ran gets no answer (a NameError, never another's)."""
    published = []
    monkeypatch.setattr("IPython.display.publish_display_data", lambda data, *a, **k: published.append(data))
    monkeypatch.setattr("IPython.get_ipython", lambda: types.SimpleNamespace(user_ns={"double": lambda x: 2 * x}))
    cases = [Case("one", (1.5,)), Case("two", (np.array([1.0, -2.0]),))]
    namespace: dict = {}
    exec(harness_source("double", cases, TOKEN), namespace)
    exec(harness_source("double", cases[::-1], TOKEN, define=False), namespace)
    outputs = [[{"output_type": "display_data", "data": data, "metadata": {}}] for data in published]
    first, second = (decode_outputs(o, TOKEN, "double", 2) for o in outputs)
    assert first[0] == 3.0 and second[1] == 3.0
    np.testing.assert_array_equal(first[1], [2.0, -4.0])
    np.testing.assert_array_equal(second[0], [2.0, -4.0])
    with pytest.raises(NameError):
        exec(harness_source("double", cases, TOKEN, define=False), {})


KERNEL_SIDE = sorted(Path(kernel_side.__file__).parent.glob("*.py"))


@pytest.mark.parametrize("module", KERNEL_SIDE, ids=lambda p: p.name)
def test_the_kernel_side_imports_only_what_the_kernel_has(module):
    """Pasted into a function in the student's kernel: no grader, no relative import, no __future__ line."""
    tree = ast.parse(module.read_text(encoding="utf-8"))
    imports = [node for node in ast.walk(tree) if isinstance(node, (ast.Import, ast.ImportFrom))]
    assert not any(isinstance(node, ast.ImportFrom) and node.level for node in imports)
    top = {alias.name.split(".")[0] for node in imports if isinstance(node, ast.Import) for alias in node.names}
    top |= {node.module.split(".")[0] for node in imports if isinstance(node, ast.ImportFrom) and node.module}
    assert top <= {"json", "math", "traceback", "collections", "typing", "numpy", "IPython"}


def test_the_kernel_gets_the_codec_the_grader_imports():
    source = harness_source("f", [Case("c", (1.0,))], "d" * 32)
    for module in (kernel_codec, kernel_cell):
        assert textwrap.indent(inspect.getsource(module), "    ") in source


# --- the in-kernel half, run here: the harness cell's source executed in a namespace that plays the
# kernel (the student's functions in user_ns, IPython's publish_display_data captured), then decoded by
# the grader's half. Expected values are written out by hand.

TOKEN = "e" * 32


@pytest.fixture
def kernel(monkeypatch):
    """``run(function, cases)``: execute the harness for ``function`` (or for a name that is not defined,
    when ``function`` is a string) and decode what it published."""
    published = []
    monkeypatch.setattr("IPython.display.publish_display_data", lambda data, *a, **k: published.append(data))

    def run(function, cases, codec="numbers"):
        name = function if isinstance(function, str) else "student_function"
        user_ns = {} if isinstance(function, str) else {name: function}
        monkeypatch.setattr("IPython.get_ipython", lambda: types.SimpleNamespace(user_ns=user_ns))
        namespace = {}
        published.clear()
        exec(harness_source(name, [Case(f"case {i}", *c) for i, c in enumerate(cases)], TOKEN, codec), namespace)
        outputs = [{"output_type": "display_data", "data": data, "metadata": {}} for data in published]
        return decode_outputs(outputs, TOKEN, name, len(cases), codec)
    return run


def test_arguments_arrive_as_float_arrays_lists_dicts_and_strings(kernel):
    seen = []

    def f(*args, **kwargs):
        seen.append((args, kwargs))
        return 1.0
    tree = {"name": "t", "joints": [{"axis": np.array([0, 0, 1])}]}
    kernel(f, [((np.array([[1, 2], [3, 4]]), [np.array([0.5])], "ZYX", tree, 3, None), {"tol": np.float64(0.25)})])
    (args, kwargs), = seen
    assert args[0].dtype == np.float64 and args[0].tolist() == [[1.0, 2.0], [3.0, 4.0]]
    assert isinstance(args[1], list) and args[1][0].tolist() == [0.5]
    axis = args[3]["joints"][0]["axis"]
    assert args[2] == "ZYX" and args[3]["name"] == "t" and axis.dtype == np.float64 and axis.tolist() == [0.0, 0.0, 1.0]
    assert args[4] == 3 and args[5] is None and kwargs == {"tol": 0.25}


@pytest.mark.parametrize("value,expected", [
    (np.array([[1.0, 2.0], [3.0, 4.0]]), [[1.0, 2.0], [3.0, 4.0]]),
    ([1, 2, 3], [1.0, 2.0, 3.0]),
    (np.array([np.nan, np.inf, -np.inf]), [np.nan, np.inf, -np.inf]),
    (np.zeros((0, 3)), np.zeros((0, 3))),
])
def test_arrays_come_back_as_float_arrays(kernel, value, expected):
    out, = kernel(lambda: value, [((), {})])
    assert isinstance(out, np.ndarray) and out.dtype == np.float64
    np.testing.assert_array_equal(out, np.asarray(expected, dtype=float))


@pytest.mark.parametrize("value,expected", [(np.float64(0.5), 0.5), (2.5, 2.5), (7, 7.0), (-0.0, 0.0)])
def test_scalars_come_back_as_floats(kernel, value, expected):
    out, = kernel(lambda: value, [((), {})])
    assert isinstance(out, float) and out == expected


@pytest.mark.parametrize("value,expected", [(True, True), (np.bool_(False), False), (None, None)])
def test_booleans_and_none_come_back_as_themselves(kernel, value, expected):
    out, = kernel(lambda: value, [((), {})])
    assert out is expected


def test_tuples_come_back_as_tuples(kernel):
    (axis, angle), = kernel(lambda: (np.array([0.0, 0.0, 1.0]), np.float64(np.pi)), [((), {})])
    assert axis.tolist() == [0.0, 0.0, 1.0] and angle == np.pi


@pytest.mark.parametrize("value,description", [
    ("a string", "str"),
    ({"a": 1}, "dict"),
    ({1, 2}, "set"),
    (b"bytes", "bytes"),
    ([(1, 2), (3, 4)], "list of tuples"),
    (np.zeros(MAX_ELEMENTS + 1), f"an array of {MAX_ELEMENTS + 1} numbers, far more than expected"),
    (object(), "object (not convertible to numbers: TypeError)"),
    ([[1.0, 2.0], [3.0]], "list (not convertible to numbers: ValueError)"),
])
def test_values_that_are_not_numbers_come_back_described(kernel, value, description):
    out, = kernel(lambda: value, [((), {})])
    assert out == Opaque(description)


def test_nesting_is_cut_below_four_tuples(kernel):
    out, = kernel(lambda: ((((1.0,),),),), [((), {})])
    assert out == ((((Opaque("nested too deeply"),),),),)


def test_a_long_tuple_is_refused_not_cut():
    assert decode_outputs([display(TOKEN, {"function": "f", "results": [
        {"ok": {"t": "tuple", "n": 9, "items": [{"t": "none"}] * 8}}]})], TOKEN, "f", 1) == [Opaque("a tuple of 9 items")]


def test_each_case_raises_on_its_own(kernel):
    def f(x):
        if x == 0:
            raise ValueError("zero axis")
        if x == 1:
            return 1 / 0
        return float(x)
    zero, division, fine = kernel(f, [((0,), {}), ((1,), {}), ((2,), {})])
    assert (zero.ename, zero.evalue, zero.value_error) == ("ValueError", "zero axis", True)
    assert "raise ValueError" in zero.traceback and "__kinegrade_harness" not in zero.traceback
    assert (division.ename, division.value_error) == ("ZeroDivisionError", False)
    assert "return 1 / 0" in division.traceback
    assert fine == 2.0


def test_keyboard_interrupt_is_not_swallowed(kernel):
    def f():
        raise KeyboardInterrupt
    with pytest.raises(KeyboardInterrupt):
        kernel(f, [((), {})])


def test_an_undefined_function_is_reported_as_missing(kernel):
    out = kernel("quat_mul", [((), {}), ((), {})])
    assert len(out) == 2 and all(isinstance(o, Missing) and "does not define a function named quat_mul" in o.reason
                                 for o in out)


#: What a BVH parser returns: a dict of a list of names, parents, an array and lists of channel names.
PARSED = ({"names": ["hips", "hips_end"], "parents": [-1, 0], "offsets": np.array([[0.0, 1.0, 0.0], [0.0, 0.5, 0.0]]),
           "channels": [["Xposition", "Zrotation"], []]}, np.array([[0.5, 90.0]]), 0.0333)


def assert_parsed(out):
    skeleton, motion, frame_time = out
    assert skeleton["names"] == ["hips", "hips_end"] and skeleton["channels"] == [["Xposition", "Zrotation"], []]
    assert skeleton["parents"].tolist() == [-1.0, 0.0] and skeleton["offsets"].tolist() == [[0.0, 1.0, 0.0], [0.0, 0.5, 0.0]]
    assert motion.tolist() == [[0.5, 90.0]] and frame_time == 0.0333


def test_the_data_codec_brings_back_strings_dicts_and_lists(kernel):
    assert_parsed(kernel(lambda: PARSED, [((), {})], "data")[0])
    out, = kernel(lambda: ["a", ["b", {"c": None}], True], [((), {})], "data")
    assert out == ["a", ["b", {"c": None}], True]
    # numbers come back as arrays whatever the codec: a list of rows as much as an array
    listed = ({**PARSED[0], "offsets": PARSED[0]["offsets"].tolist()}, PARSED[1].tolist(), PARSED[2])
    assert_parsed(kernel(lambda: listed, [((), {})], "data")[0])


def test_the_data_codec_is_the_same_in_the_grader_process():
    assert_parsed(call_in_process(lambda: PARSED, [Case("c", ())], 5.0, "data")[0])
    assert call_in_process(lambda: PARSED, [Case("c", ())], 5.0)[0][0] == Opaque("dict")


@pytest.mark.parametrize("value,description", [
    ("x" * (MAX_TEXT + 1), f"a str of {MAX_TEXT + 1} items, far more than expected"),
    (["x"] * (MAX_ITEMS + 1), f"a list of {MAX_ITEMS + 1} items, far more than expected"),
    ({1: "a"}, "a dict with keys that are not strings"),
    ({"a", "b"}, "set"),
])
def test_the_data_codec_is_bounded(kernel, value, description):
    out, = kernel(lambda: value, [((), {})], "data")
    assert out == Opaque(description)


def test_the_data_codec_cuts_deep_nesting(kernel):
    value = "leaf"
    for _ in range(MAX_DATA_DEPTH + 2):
        value = [value]
    out, = kernel(lambda: value, [((), {})], "data")
    for _ in range(MAX_DATA_DEPTH):
        out = out[0]
    assert out == [Opaque("nested too deeply")]


def test_strings_arrive_only_for_a_function_whose_codec_carries_them():
    forged = display(TOKEN, {"function": "f", "results": [{"ok": {"t": "str", "v": "hello"}},
                                                           {"ok": {"t": "dict", "items": {"a": {"t": "none"}}}}]})
    assert decode_outputs([forged], TOKEN, "f", 2) == [Opaque("malformed output")] * 2
    assert decode_outputs([forged], TOKEN, "f", 2, "data") == ["hello", {"a": None}]
    with pytest.raises(ValueError, match="unknown harness codec 'text'"):
        decode_outputs([forged], TOKEN, "f", 2, "text")
def _one_result(token: str, item) -> list:
    return decode_outputs([display(token, {"function": "f", "results": [{"ok": item}]})], token, "f", 1)


def test_a_whole_number_too_long_for_a_float_is_that_case_failure():
    token = "d" * 32
    # 10**400 has no float: float() of it raises OverflowError; more than MAX_DIGITS digits is out of range
    text = json.dumps({"function": "f", "results": [{"ok": {"t": "array", "shape": [1], "data": [0]}}]})
    text = text.replace("[0]}", "[" + "1" + "0" * 400 + "]}")
    output = {"output_type": "display_data", "data": {mime_type(token): text}, "metadata": {}}
    (value,) = decode_outputs([output], token, "f", 1)
    assert value == Opaque(f"an array holding a whole number of more than {MAX_DIGITS} digits")
    # a shape entry that long is a malformed array; an ordinary whole number still reads as a float
    assert _one_result(token, {"t": "array", "shape": [10**30], "data": [1]}) == [Opaque("malformed array")]
    assert _one_result(token, {"t": "array", "shape": [1], "data": [7]})[0].tolist() == [7.0]


def test_seventy_dimensions_and_deep_tuples_are_malformed_not_fatal():
    token = "d" * 32
    (value,) = _one_result(token, {"t": "array", "shape": [1] * 70, "data": [1.0]})
    assert value == Opaque("malformed array")
    assert _one_result(token, {"t": "array", "shape": [1] * MAX_DIMENSIONS, "data": [1.0]})[0].shape == (1,) * 8
    deep = {"t": "none"}
    for _ in range(200):
        deep = {"t": "tuple", "n": 1, "items": [deep]}
    (value,) = _one_result(token, deep)
    inner = value
    for _ in range(MAX_DATA_DEPTH + 1):
        inner = inner[0]
    assert inner == Opaque("tuples nested too deeply")


def test_a_message_over_the_size_limit_is_not_parsed():
    token = "d" * 32
    text = json.dumps({"function": "f", "results": [{"ok": {"t": "opaque", "d": "x" * MAX_MESSAGE_BYTES}}]})
    output = {"output_type": "display_data", "data": {mime_type(token): text}, "metadata": {}}
    (value,) = decode_outputs([output], token, "f", 1)
    assert isinstance(value, Missing) and "corrupted (over 16 MiB)" in value.reason


_KEYS = st.sampled_from(["t", "shape", "data", "items", "n", "v", "d", "type", "ok", "raised", "ename", "evalue"])
_LEAVES = (st.none() | st.booleans() | st.integers() | st.integers(min_value=10**300, max_value=10**4000)
           | st.floats() | st.text(max_size=8) | st.sampled_from(["array", "tuple", "none", "bool", "opaque", "nan"]))
_HOSTILE = st.recursive(_LEAVES, lambda inner: st.lists(inner, max_size=5) | st.dictionaries(_KEYS, inner, max_size=5)
                        | st.builds(lambda shape, data: {"t": "array", "shape": shape, "data": data},
                                    st.lists(st.integers(-2, 3) | st.integers(), max_size=80), st.lists(inner, max_size=4))
                        | st.builds(lambda n, items: {"t": "tuple", "n": n, "items": items}, st.integers(0, 4),
                                    st.lists(inner, max_size=3)), max_leaves=30)


@pytest.mark.slow  # seconds of computing: make test-fast leaves it out
@scaled(300, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(_HOSTILE, max_size=4), st.integers(0, 3000), st.sampled_from(["[", "{\"a\": "]))
def test_hostile_nested_and_huge_values_never_raise_out_of_the_decoder(results, depth, opener):
    """Whatever JSON the kernel sends (huge whole numbers, any shape, nesting to any depth): each case
    decodes to a value or a clean failure of its own; nothing raises."""
    token = "f" * 32
    wrapped = [r if isinstance(r, dict) and "ok" in r else {"ok": r} for r in results]
    texts = [json.dumps({"function": "f", "results": wrapped}),
             json.dumps({"function": "f", "results": [*wrapped[:1], "@"]}).replace('"@"', opener * depth)]
    for text in texts:
        output = {"output_type": "display_data", "data": {mime_type(token): text}, "metadata": {}}
        decoded = decode_outputs([output], token, "f", len(wrapped))
        assert len(decoded) == len(wrapped)


@pytest.mark.parametrize("shape", [(0,), (0, 10), (3, 0), (2, 0, 4), (1, 3)])
def test_arrays_keep_their_shape_through_the_json_forms_even_with_a_zero_dimension(shape):
    """A clip of `Frames: 0` has motion of shape (0, channels): as nested lists alone it would come back (0,),
    and `check` (which reads public expected values from the released JSON) would fail a right parse_bvh."""
    from grader.engine.kernel_side.codec import decode
    from grader.judge.oracle import decode_expected, encode_expected
    from grader.model.values import encode_value

    value = np.arange(int(np.prod(shape)), dtype=float).reshape(shape)
    stored = json.loads(json.dumps(encode_expected((value, 1.0))))
    assert decode_expected(stored)[0].shape == shape
    assert decode(json.loads(json.dumps(encode_value(value)))).shape == shape
