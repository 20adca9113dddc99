"""One boundary around judging, as a property: every graded function of every course module (from the course
registry, so a new notebook is covered without a line here) is handed hostile answers shaped like its expected
one - mixed nested lists, strings where numbers belong and the reverse, empty and ragged arrays, dicts with odd
keys, NaN, +-inf, 1e308, nesting to the codec's limits - through the harness's own codec, then judged, diagnosed,
drawn and formatted exactly as ``grade`` does it (``judge_outputs``). Every time the outcome is one clean case
result; never an exception. The grader's own faults stay faults: a comparator that raises on the expected value
too, a reference that raises something other than ValueError."""
from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np
import pytest
from helpers import GRADED
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from grader.boundary import COULD_NOT_COMPARE, Boundary
from grader.course.registry import load_course
from grader.engine.harness import MAX_DATA_DEPTH, call_in_process
from grader.engine.sandbox import Sandbox
from grader.errors import SolutionError
from grader.grade import GradingContext, GradingOptions, judge_outputs
from grader.judge import compare
from grader.judge.compare import comparison, judge
from grader.model.cases import Case
from grader.model.results import NotebookResult, StudentResult
from grader.model.status import Status
from grader.model.values import Missing, Opaque, Raised
from grader.model.verdicts import Verdict
from grader.reports.feedback import feedback_html, feedback_markdown

SETTINGS = settings(max_examples=50, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow,
                                                                          HealthCheck.data_too_large])


@dataclass(frozen=True)
class Row:
    """One graded function with one of its cases and the reference's answer to it."""

    notebook: str
    rubric: Any          # the notebook's rubric
    function: Any        # the function's rubric
    case: Case
    expected: Any
    module: Any          # the notebook's course module
    signature: str


@dataclass(frozen=True)
class FixedOracle:
    """The expected values already computed (the oracle of ``judge_outputs``)."""

    expected_values: list[Any]
    signatures: str

    def expected(self, rubric: Any, cases: list[Case]) -> list[Any]:
        return self.expected_values

    def signature(self, name: str) -> str:
        return self.signatures


@pytest.fixture(scope="module")
def context(layout, robots):
    return GradingContext(load_course(layout), GradingOptions(layout, Sandbox("none"), seed="boundary"))


class Table(dict):
    """``notebook:function`` -> rows; shown by its names only (hypothesis shows a failing test's arguments)."""

    def __repr__(self) -> str:
        return f"<rows of {len(self)} functions>"


@pytest.fixture(scope="module")
def rows(context) -> Table:
    """Per ``notebook:function``: its public cases, a few hidden ones and its invalid inputs, with expected values."""
    table = Table()
    for notebook in context.course.notebooks:
        rubric, module = notebook.rubric, notebook.module
        cases = context.cases("boundary", rubric)
        oracle = context.oracle(rubric.notebook)
        for function in rubric.functions:
            every = cases[function.name]
            chosen = [c for c in every if c.public][:2] + [c for c in every if not c.public][:2] + \
                [c for c in every if "invalid" in c.tags][:1]
            table[f"{rubric.notebook}:{function.name}"] = [
                Row(rubric.notebook, rubric, function, case, exp, module, oracle.signature(function.name))
                for case, exp in zip(chosen, oracle.expected(function, chosen))]
    return table


# --- hostile answers --------------------------------------------------------------------------------

texts = st.text(st.characters(min_codepoint=1, max_codepoint=0x2FFF), max_size=12) | st.sampled_from(
    ["", "Hips", "Xrotation", "Zposition", "nan", "inf", "1.0", "-1", "names", "__ndarray__", "\x00", "ÿ" * 3])
odd_numbers = st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324, -0.0, 2**63, -(2**70), True])
numbers = st.floats() | st.integers(-10**6, 10**6) | odd_numbers
odd_keys = st.sampled_from(["", " ", "names", "parents", "offsets", "channels", "__ndarray__", "t", "ok", "0",
                            "\u202e", "a" * 200]) | texts
leaves = (st.none() | numbers | texts
          | st.lists(numbers, max_size=5) | st.lists(texts, max_size=3) | st.just([]) | st.just({}) | st.just(())
          | st.lists(st.lists(numbers, max_size=3), max_size=3)  # ragged
          | st.dictionaries(odd_keys, numbers | texts, max_size=3)
          | st.sampled_from([np.zeros((0, 3)), np.zeros((3, 0)), np.zeros(0), np.full((3, 3), np.nan),
                             np.full(4, np.inf), np.full((2, 3), 1e308), np.array(["a", "b"]), np.array([1 + 2j]),
                             np.float32("nan"), np.int64(2**62), {1, 2}, b"bytes", 3 + 4j, range(3), object()]))
json_like = st.recursive(st.none() | numbers | texts, lambda inner: st.lists(inner, max_size=3)
                         | st.dictionaries(odd_keys, inner, max_size=3), max_leaves=12)


def hostile(data: st.DataObject, value: Any) -> Any:
    """An answer shaped like ``value`` (the expected one) with one to three of its parts made hostile (any part:
    the whole, an item of a tuple, list or dict, a row of an array). One part at a time matters: a comparison
    reaches a hostile part only when everything it checks before is right."""
    for _ in range(data.draw(st.sampled_from([1, 1, 1, 2, 3]), label="parts")):
        path = data.draw(st.sampled_from(list(paths(value))), label="part")
        value = replaced(value, path, variant(data, part_at(value, path)))
    return value


def paths(value: Any, prefix: tuple = ()) -> Any:
    """Where ``value`` has parts: () for the whole, then an index or key per level."""
    yield prefix
    if isinstance(value, (tuple, list)) or (isinstance(value, np.ndarray) and value.ndim):
        for i in range(min(len(value), 12)):
            yield from paths(value[i], (*prefix, i))
    elif isinstance(value, dict):
        for key in value:
            yield from paths(value[key], (*prefix, key))


def part_at(value: Any, path: tuple) -> Any:
    for step in path:
        value = value[step]
    return value


def replaced(value: Any, path: tuple, new: Any) -> Any:
    """``value`` with the part at ``path`` replaced by ``new`` (an array with a row replaced becomes a list)."""
    if not path:
        return new
    head, rest = path[0], path[1:]
    if isinstance(value, dict):
        return {**value, head: replaced(value[head], rest, new)}
    items = list(value)
    items[head] = replaced(items[head], rest, new)
    return tuple(items) if isinstance(value, tuple) else items


def variant(data: st.DataObject, value: Any) -> Any:
    """A hostile stand-in for one part: its type swapped, its container made shorter or longer or given odd
    keys, any hostile leaf, a nest past the codec's depth, any JSON."""
    how = data.draw(st.sampled_from(["swap", "swap", "swap", "resize", "leaf", "nest", "json"]), label="how")
    if how == "resize" and isinstance(value, (tuple, list)):
        items = list(value)[:data.draw(st.integers(0, len(value)))] + data.draw(st.lists(leaves, max_size=2))
        return tuple(items) if isinstance(value, tuple) else items
    if how == "resize" and isinstance(value, dict):
        items = {k: v for k, v in value.items() if data.draw(st.booleans())}
        return {**items, **data.draw(st.dictionaries(odd_keys, leaves, max_size=2))}
    if how in ("swap", "resize"):
        return swapped(data, value)
    if how == "leaf":
        return data.draw(leaves)
    if how == "nest":  # nested to the codec's limit and past it
        for _ in range(data.draw(st.integers(1, MAX_DATA_DEPTH + 2))):
            value = data.draw(st.sampled_from([lambda v: [v], lambda v: (v,), lambda v: {"x": v}]))(value)
        return value
    return data.draw(json_like)


def swapped(data: st.DataObject, value: Any) -> Any:
    """``value`` with its type swapped: numbers where text belongs and the reverse, odd numbers, arrays of
    other shapes or with text among their numbers."""
    if isinstance(value, str):
        return data.draw(st.sampled_from([[1.0, 2.0], np.array([1.0, 2.0]), 0.0, [value], value + "x", ""])
                         | st.lists(numbers, min_size=2, max_size=2) | numbers | texts)
    if isinstance(value, np.ndarray) and value.size and value.dtype.kind in "biuf":
        array = np.array(value, dtype=float)
        how = data.draw(st.integers(0, 4))
        if how == 0:  # odd numbers in the right shape
            flat = array.reshape(-1)
            flat[data.draw(st.integers(0, flat.size - 1))] = data.draw(odd_numbers.filter(lambda x: x is not True))
            return flat.reshape(array.shape)
        if how == 1:  # text among the numbers
            items = array.tolist()
            items[data.draw(st.integers(0, len(items) - 1))] = data.draw(texts)
            return items
        if how == 2:  # another shape of the same numbers, or none of them
            return array.reshape(-1)[:data.draw(st.integers(0, array.size))]
        return array.T if how == 3 else [*array.tolist()[:1], [1.0, 2.0]]  # ragged
    if isinstance(value, (bool, int, float, np.floating, np.integer)) or value is None:
        return data.draw(texts | odd_numbers | st.lists(numbers, max_size=3) | st.none())
    return data.draw(leaves)


def received_value(data: st.DataObject, row: Row) -> Any:
    """A hostile answer as it comes back from a kernel: through the harness's codec (the function's own), or
    an exception with hostile text, or a value that never came."""
    kind = data.draw(st.integers(0, 9), label="kind")
    if kind == 8:
        return Raised(data.draw(texts), data.draw(texts), data.draw(texts), data.draw(st.booleans()))
    if kind == 9:
        return data.draw(st.just(Missing("the kernel stopped")) | st.builds(Opaque, texts))
    base = row.expected if not isinstance(row.expected, Raised) else data.draw(leaves)
    answer = hostile(data, base)
    codec = row.module.codecs.get(row.function.name, "numbers")
    return call_in_process(lambda *args, **kwargs: answer, [row.case], 30.0, codec)[0]


def judged(row: Row, received: Any, hidden_feedback: str) -> tuple[Any, list[str], list]:
    """``received`` judged as ``grade`` judges it: scored (compared, diagnosed, formatted) and drawn."""
    rubric = replace(row.rubric, functions=(row.function,), hidden_feedback=hidden_feedback)
    notes: list[str] = []
    functions, pictures = judge_outputs(rubric, {row.function.name: [row.case]}, {row.function.name: [received]},
                                        FixedOracle([row.expected], row.signature), row.module, notes=notes)
    return functions[0], notes, pictures


@pytest.mark.slow  # seconds of computing: make test-fast leaves it out
@pytest.mark.parametrize("name", GRADED)
@SETTINGS
@given(data=st.data())
def test_any_answer_gives_a_clean_case_result(rows, name, data):
    row = data.draw(st.sampled_from(rows[name]), label="case")
    received = received_value(data, row)
    shown = data.draw(st.sampled_from(["label", "input", "full"]), label="hidden_feedback")
    fn, notes, pictures = judged(row, received, shown)
    assert len(fn.cases) == 1
    case = fn.cases[0]
    assert isinstance(case.passed, bool) and isinstance(case.message, str) and (case.passed or case.message)
    assert 0.0 <= fn.score <= row.function.points
    json.dumps(asdict(case), allow_nan=True).encode("utf-8")  # what result.json will hold
    assert all(isinstance(n, str) for n in notes)
    assert all(label == row.case.label for _, label, _ in pictures)
    if not row.case.public and shown == "label" and not case.passed:  # a phrase of the grader's, no number
        assert case.message == COULD_NOT_COMPARE or not any(
            text and len(text) > 1 and text in case.message for text in _strings(received))
    # and it can be written: the feedback pages take the record as it is
    result = StudentResult("s", (NotebookResult(row.notebook, Status.GRADED, fn.score, fn.max_score, "", (fn,),
                                                notes=tuple(notes)),), "x", "none", "h", "v", 0.0)
    assert feedback_markdown(result) and feedback_html(result)


def _strings(value: Any) -> list[str]:
    if isinstance(value, str):
        return [value]
    if isinstance(value, (list, tuple)):
        return [s for v in value for s in _strings(v)]
    if isinstance(value, dict):
        return [s for k, v in value.items() for s in (k, *_strings(v))]
    return []


def test_every_comparator_passes_the_expected_answer_on_itself(rows):
    """The check the boundary leans on (the expected value judged against itself) holds for every case drawn:
    without a fault, and passed; through the codec too, as a student returning the right answer would send it.
    A comparison of properties (IK: what the returned pose does) has no expected answer, only its shape: it is
    judged without a fault (test_inverse_kinematics shows that the master's answers pass)."""
    for name, table in rows.items():
        for row in table:
            if isinstance(row.expected, Raised):
                continue
            answer = comparison(row.function.compare, row.module.comparators).shows_expected
            codec = row.module.codecs.get(row.function.name, "numbers")
            sent = call_in_process(lambda *a, _e=row.expected, **k: _e, [row.case], 30.0, codec)[0]
            for value in (row.expected, sent):
                boundary = Boundary()
                verdict = judge(row.case, row.expected, value, row.function, row.module.comparators, boundary)
                assert (verdict.passed or not answer) and not boundary.faults, (name, row.case.label, verdict)


def test_the_parsed_skeleton_with_numbers_for_a_joint_name_fails_its_case(rows):
    """Issue 21's case: a list of two numbers where the contract has a joint name made the comparison raise
    (``ndarray == str`` inside ``all()``), and the notebook was the grader's error."""
    row = next(r for r in rows["04_character_animation:parse_bvh"] if r.case.public and not isinstance(r.expected, Raised))
    skeleton, motion, frame_time = row.expected
    names = list(skeleton["names"])
    names[1] = [1.0, 2.0]
    answer = ({**skeleton, "names": names}, motion, frame_time)
    received = call_in_process(lambda text: answer, [row.case], 30.0, "data")[0]
    with pytest.raises(ValueError):  # what the comparator itself does with it
        row.module.comparators["bvh_parse"].judge(row.case, row.expected, received, row.function)
    fn, notes, _ = judged(row, received, "label")
    assert not fn.cases[0].passed and fn.cases[0].message == COULD_NOT_COMPARE
    assert notes == ["parse_bvh: the answer of 1 case could not be compared with the expected one (ValueError); it fails"]


def test_a_comparator_that_fails_on_the_expected_value_too_is_the_graders_fault(rows, monkeypatch):
    row = next(r for r in rows["01_rotations:rot_x"] if not isinstance(r.expected, Raised))

    def broken(case, expected, received, rubric):
        raise ZeroDivisionError("a bug in the comparator")

    monkeypatch.setitem(compare.COMPARATORS, row.function.compare,
                       replace(compare.COMPARATORS[row.function.compare], judge=broken))
    with pytest.raises(ZeroDivisionError, match="a bug in the comparator"):
        judged(row, np.eye(3), "label")

    def student_only(case, expected, received, rubric):
        if received is not expected:
            raise ZeroDivisionError("only on the student's value")
        return Verdict(True)

    monkeypatch.setitem(compare.COMPARATORS, row.function.compare,
                       replace(compare.COMPARATORS[row.function.compare], judge=student_only))
    fn, notes, _ = judged(row, np.eye(3), "label")
    assert fn.cases[0].message == COULD_NOT_COMPARE and fn.score == 0
    public = "(ZeroDivisionError)" if row.case.public else ""
    assert notes == [f"rot_x: the answer of 1 case could not be compared with the expected one{' ' * bool(public)}"
                     f"{public}; it fails"]


def test_a_reference_that_raises_anything_but_value_error_is_the_graders_fault(context, monkeypatch):
    oracle = context.oracle("01_rotations")
    rubric = context.rubrics["01_rotations"]
    function = rubric.function("rot_x")
    monkeypatch.setitem(oracle.refs.functions, "rot_x", lambda angle: [][1])
    with pytest.raises(SolutionError, match=r"the reference rot_x raised IndexError on the case"):
        oracle.expected(function, context.cases("s", rubric)["rot_x"])
    monkeypatch.setitem(oracle.refs.functions, "rot_x", lambda angle: int("x"))  # its own validation: a case
    assert all(isinstance(e, Raised) and e.value_error for e in oracle.expected(function, context.cases("s", rubric)["rot_x"]))
