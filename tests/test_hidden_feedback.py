"""Hidden cases stay hidden: feedback and result.json show a failed hidden case's label, pass or fail,
error size and diagnosis, never its input or expected value (unless the rubric says otherwise); cases
not run appear as a count; cases reach the kernel in a fresh order on every run."""
from __future__ import annotations

import json
import re
from dataclasses import replace
from pathlib import Path

import nbformat
import numpy as np
import pytest
from helpers import scaled
from hypothesis import assume, given
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from grader.engine.execute import run_notebook
from grader.engine.harness import restore_order, send_order
from grader.engine.kernel import KernelConfig, KernelLaunch, prepare_workspace
from grader.engine.policy import import_policy
from grader.errors import RubricError
from grader.grade import GradingContext, GradingOptions, grade_in_process
from grader.integrations.gradescope import attempt_id
from grader.judge.references import trusted_namespace
from grader.judge.score import format_value, score_function
from grader.model.cases import Case
from grader.model.results import NotebookResult, StudentResult
from grader.model.values import Missing, Opaque, Raised
from grader.notebooks import read_notebook
from grader.reports.feedback import feedback_html, feedback_markdown
from grader.reports.gradescope import gradescope_json
from grader.rubric import FunctionRubric, load_rubric

ROTATION = FunctionRubric("rot_z", 10, "rotation")


def cases_and_outputs():
    """One public and three hidden cases of a rotation function, each answered with a wrong matrix."""
    hidden_input = np.array([0.123456, -0.654321, 0.5])
    cases = [Case("public one", (0.3,), public=True),
             Case("angle pi about a tilted axis", (hidden_input,)),
             Case("near gimbal lock, ZYX", (hidden_input * 2,)),
             Case("angle 0", (hidden_input * 3,))]
    expected = [np.diag([1.0, 1.0, 1.0]), np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0]), np.eye(3)]
    received = [np.diag([1.0, -1.0, -1.0]), np.eye(3),
                Raised("ValueError", f"got {hidden_input.tolist()}", "  File <cell>\nValueError: got [...]", True),
                Missing("not tested: the notebook ran past its time limit of 300 s")]
    return cases, expected, received


def student(function_result) -> StudentResult:
    nb = NotebookResult("01_rotations", "graded", function_result.score, 10.0, functions=(function_result,))
    return StudentResult("s", (nb,), "seed", "none", "hash", "v")


def every_output(result: StudentResult) -> str:
    return feedback_markdown(result) + feedback_html(result) + json.dumps(gradescope_json(result))


def test_by_default_hidden_cases_show_label_and_pass_but_no_input_expected_or_error():
    cases, expected, received = cases_and_outputs()
    fn = score_function(ROTATION, cases, expected, received)
    public, pi, lock, zero = fn.cases
    assert public.inputs and public.expected and public.received  # public cases keep everything
    assert not any(c.inputs or c.expected or c.received or c.traceback for c in (pi, lock, zero))
    # 180° off: far, so no error size (only a nearly right answer gets one, see below)
    assert pi.label == "angle pi about a tilted axis" and not pi.passed and pi.error is None
    assert pi.message == "the answer is wrong: off by more than 0.01 rad"
    assert lock.message == "raised an exception"  # its text, even its class, could carry the input out
    text = every_output(student(fn))
    for case in cases[1:]:
        assert format_value(case.args[0]) not in text
        assert "0.123" not in text and "0.654" not in text and "0.246" not in text
    assert format_value(expected[1]) not in text.replace(format_value(received[0]), "")
    assert "angle pi about a tilted axis" in text and "near gimbal lock, ZYX" in text


def test_a_nearly_right_hidden_answer_is_said_to_be_close_but_not_by_how_much():
    for angle in (2e-4, 3e-3):  # a right answer off by a chosen amount would carry the input out
        near = Rotation.from_rotvec([0.0, 0.0, angle]).as_matrix()
        fn = score_function(ROTATION, [Case("angle 0", (0.0,))], [np.eye(3)], [near])
        assert fn.cases[0].error is None
        assert fn.cases[0].message == "the answer is close, but not within the tolerance: off by less than 0.01 rad"


QUATERNION = st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(lambda q: np.linalg.norm(q) > 0.1)


@scaled(100)
@given(QUATERNION, QUATERNION)
def test_how_far_off_a_wrong_hidden_answer_is_never_shown(first, second):
    """The oracle a resubmitting student could read: for rotations more than CLOSE off, the record of a hidden
    case in label mode is the same whatever came back, so no number in it measures the expected value."""
    expected = Rotation.from_rotvec([0.0, 0.0, np.pi / 2]).as_matrix()
    answers = [Rotation.from_quat(first).as_matrix(), Rotation.from_quat(second).as_matrix()]
    far_off = [Rotation.from_matrix(a).inv() * Rotation.from_matrix(expected) for a in answers]
    assume(all(r.magnitude() > 0.011 for r in far_off))
    records = [score_function(ROTATION, [Case("hidden", (0.3,))], [expected], [a]).cases[0] for a in answers]
    assert records[0] == records[1], records
    assert records[0].error is None and not records[0].passed


@scaled(60)
@given(st.lists(st.floats(-0.005, 0.005), min_size=3, max_size=3), st.lists(st.floats(-0.005, 0.005), min_size=3,
                                                                             max_size=3))
def test_how_far_off_a_nearly_right_hidden_answer_is_never_shown(first, second):
    """A right answer off by a chosen small amount would spell out the case's input: two close answers give
    the same record too."""
    expected = Rotation.from_rotvec([0.0, 0.0, np.pi / 2])
    answers = [(expected * Rotation.from_rotvec(v)).as_matrix() for v in (first, second)]
    assume(all(np.linalg.norm(v) > 1e-6 for v in (first, second)))  # past the tolerance
    records = [score_function(ROTATION, [Case("hidden", (0.3,))], [expected.as_matrix()], [a]).cases[0]
               for a in answers]
    assert records[0] == records[1], records


@scaled(60)
@given(st.from_regex(r"IN_[0-9_]{2,40}", fullmatch=True), st.integers(1_000_003, 10**9))
def test_label_messages_carry_nothing_the_students_code_chose(secret, size):
    """An exception's class or text, a type name, a returned string or a shape could spell out the
    hidden input: a hidden case's message in label mode holds none of them."""
    answers = [Raised(secret, "x"), Raised("ValueError", secret), Raised("KeyError", secret), Opaque(secret),
               (Opaque(secret), np.eye(3)), {"axis": secret}, [secret], secret, np.zeros((size, 0)),
               np.zeros((3, size % 97 + 4))]
    cases = [Case(f"hidden {i}", (0.3,)) for i in range(len(answers))]
    fn = score_function(ROTATION, cases, [np.eye(3)] * len(answers), answers)
    for case in fn.cases:
        assert not case.passed and secret not in case.message and str(size) not in case.message, case.message
    assert fn.cases[2].message == "raised an exception" == fn.cases[0].message


def test_input_and_full_modes_show_more_and_gradescope_keeps_it_until_published():
    cases, expected, received = cases_and_outputs()
    shown = score_function(ROTATION, cases, expected, received, hidden_feedback="input").cases[1]
    assert shown.inputs == format_value(cases[1].args[0]) and shown.received and not shown.expected
    full = score_function(ROTATION, cases, expected, received, hidden_feedback="full")
    assert full.cases[1].expected == format_value(expected[1])
    tests = gradescope_json(student(full))["tests"]
    detail = [t for t in tests if t["visibility"] == "after_published"]
    assert len(detail) == 1 and format_value(cases[1].args[0]) in detail[0]["output"]
    assert all(format_value(cases[1].args[0]) not in t["output"] for t in tests if t["visibility"] == "visible")
    label = gradescope_json(student(score_function(ROTATION, cases, expected, received)))["tests"]
    assert {t["visibility"] for t in label} == {"visible"}  # the notebook's test and the function's


def test_cases_not_run_are_only_counted():
    cases = [Case(f"hidden family {i}", (float(i),)) for i in range(22)]
    expected = [np.eye(3)] * 22
    received = [Missing("not tested: the notebook ran past its time limit of 300 s")] * 22
    counted = score_function(ROTATION, cases, expected, received)
    assert [c.label for c in counted.cases] == [""] * 22 and not any(c.ran for c in counted.cases)
    assert "hidden family" not in json.dumps(gradescope_json(student(counted)))
    result = student(score_function(ROTATION, cases, expected, received, hidden_feedback="full"))
    md, html = feedback_markdown(result), feedback_html(result)
    for text in (md, html):
        assert "22 hidden cases not run: the notebook ran past its time limit of 300 s" in text
        assert "hidden family 3" not in text and "Expected" not in text
    assert "hidden family" not in gradescope_json(result)["tests"][0]["output"]


def test_rubric_hidden_feedback_is_validated(tmp_path):
    path = tmp_path / "r.toml"
    path.write_text('notebook = "01_rotations"\ntitle = "t"\ncourse_module = "m"\nhidden_feedback = "input"\n'
                    '[functions.rot_x]\npoints = 1\ncompare = "rotation"\n')
    assert load_rubric(path).hidden_feedback == "input"
    path.write_text(path.read_text().replace('"input"', '"everything"'))
    with pytest.raises(RubricError, match=r"hidden_feedback.*'label', 'input', 'full'"):
        load_rubric(path)


def test_the_kits_rubrics_hide_by_default(rubrics):
    assert {r.hidden_feedback for r in rubrics.values()} == {"label"}


def test_hidden_labels_and_tags_never_state_the_answer(ctx_all):
    for rubric in ctx_all.rubrics.values():
        for function, cases in ctx_all.cases("ada", rubric).items():
            for case in cases:
                if not case.public:
                    words = (case.label + " " + " ".join(case.tags)).lower()
                    assert not {"raise", "raises", "expected", "should", "true", "false"} & set(words.split()), \
                        (function, case.label, case.tags)


#: A vector written out, e.g. "[0.6, 0, -0.8]" or "(1, 2)".
_VECTOR = re.compile(r"[\[(]\s*-?\d[^\])]*,")
_NUMBER = re.compile(r"\d+(?:\.\d+)?(?:e-?\d+)?")


def _states_input(label: str) -> bool:
    """True if ``label`` writes out a vector or a number other than a count or a power of ten: region
    markers ("1e-9 below pi", "(0.001)", "#3") are kinds of case, "angle 6.58319" is an input."""
    numbers = [float(n) for n in _NUMBER.findall(label)]
    return bool(_VECTOR.search(label)) or any(n != int(n) and not float(np.log10(n)).is_integer() for n in numbers)


def test_hidden_labels_never_state_the_input(ctx_all):
    """A label says what kind of case it is ("angle pi about an axis with a zero component"), never its
    values: fixed families are the same for every student, so stated inputs could be answered offline."""
    assert _states_input("angle 6.58319") and _states_input("about [1.0, 0.0, 0.0]") and _states_input("norm 2.5")
    assert not _states_input("near gimbal lock (1e-06), ZYX") and not _states_input("angle pi - 0.001 about x #2")
    for student in ("ada", "bo"):
        for rubric in ctx_all.rubrics.values():
            for function, cases in ctx_all.cases(student, rubric).items():
                stated = [case.label for case in cases if not case.public and _states_input(case.label)]
                assert not stated, (function, stated)


@pytest.fixture(scope="module")
def ctx_all(layout, sandbox, course):
    return GradingContext(course, GradingOptions(layout, sandbox, seed="hidden-tests"))


def test_send_order_is_fresh_and_restored():
    orders = [send_order(40) for _ in range(5)]
    assert all(sorted(o) == list(range(40)) for o in orders)
    assert len({tuple(o) for o in orders}) == 5  # 40! orders: equal ones would mean a fixed order
    values = [f"case {i}" for i in range(40)]
    for order in orders:
        assert restore_order([values[i] for i in order], order) == values


def test_attempt_id_redraws_the_random_cases_only(tmp_path, layout, sandbox, course):
    assert attempt_id(tmp_path) == ""
    (tmp_path / "submission_metadata.json").write_text(json.dumps({"id": 1234567, "users": [{"sid": "s"}]}))
    assert attempt_id(tmp_path) == "1234567"
    ctx = GradingContext(course, GradingOptions(layout, sandbox, seed="k"))
    rubric = ctx.rubrics["01_rotations"]
    first = ctx.with_options(attempt="1").cases("ada", rubric)["matrix_to_euler"]
    second = ctx.with_options(attempt="2").cases("ada", rubric)["matrix_to_euler"]
    assert [c.label for c in first] == [c.label for c in second]
    differ = [not np.array_equal(a.args[0], b.args[0]) for a, b in zip(first, second)]
    assert differ == ["random" in a.tags for a in first]  # families and public cases stay the same


@pytest.mark.slow
def test_the_kernel_gets_the_cases_in_a_fresh_order_every_run(tmp_path, layout, sandbox, rubrics):
    """A function that answers with its call count: mapped back, the counts differ between two runs,
    so a table of answers by call position is worth nothing."""
    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_code_cell("calls = []\n\ndef quat_norm(q):\n    calls.append(1)\n"
                                          "    return float(len(calls))\n")]
    rubric = replace(rubrics["02_quaternions"], functions=(rubrics["02_quaternions"].function("quat_norm"),))
    cases = {"quat_norm": [Case(f"c{i}", (np.full(4, float(i)),)) for i in range(30)]}
    runs = []
    for run in range(2):
        root = tmp_path / f"run{run}"
        (root / "sub").mkdir(parents=True)
        work, conn = root / "work", root / "conn"
        conn.mkdir()
        prepare_workspace(root / "sub", layout.data, work)
        policy = import_policy(sandbox.env, rubric.forbidden_imports, root / "sub")
        config = KernelConfig(rubric.limits.rlimits(), None, policy.forbidden, tuple(policy.allowed),
                              sandbox.kind == "bubblewrap")
        launch = KernelLaunch(work, conn, config)
        execution = run_notebook(nb, rubric, cases, sandbox, launch)
        runs.append([float(v) for v in execution.outputs["quat_norm"]])
    assert sorted(runs[0]) == sorted(runs[1]) == [float(i) for i in range(1, 31)]
    assert runs[0] != runs[1]


@pytest.mark.slow  # seconds of computing: make test-fast leaves it out
def test_in_process_judging_equals_the_masters_full_marks(layout, sandbox, course):
    ctx = GradingContext(course, GradingOptions(layout, sandbox, seed="in-process"))
    for notebook in ctx.notebooks:
        functions = trusted_namespace(read_notebook(layout.solution(notebook)), notebook, "master")
        results = grade_in_process(ctx, "ada", functions, notebook)
        assert all(f.score == f.max_score for f in results), [(f.name, f.score) for f in results]


def _mode_table() -> dict[str, tuple[set[str], set[str]]]:
    """docs/integrations.md's table of what a failed hidden case shows on Gradescope in each mode:
    mode -> (items of the visible test, items of the after-publication test)."""
    page = (Path(__file__).resolve().parent.parent / "docs" / "integrations.md").read_text(encoding="utf-8")
    rows = [line for line in page.splitlines() if line.startswith(("| `label` |", "| `input` |", "| `full` |"))]
    table = {}
    for row in rows:
        mode, visible_cell, published_cell = (cell.strip() for cell in row.strip("|").split("|"))

        def items(cell: str) -> set[str]:
            return set() if cell == "none" else {item.strip() for item in cell.split(",")}
        table[mode.strip("`")] = (items(visible_cell), items(published_cell))
    return table


_HINT = "Check the order of the product."


def test_the_docs_table_of_hidden_feedback_is_what_gradescope_shows():
    table = _mode_table()
    assert set(table) == {"label", "input", "full"}
    angle = 1.4544  # off by this, in radians: 83.33 degrees, by scipy, not by the grader
    expected = Rotation.from_rotvec([0.3, 0.0, 0.0]).as_matrix()
    received = (Rotation.from_rotvec([0.3, 0.0, 0.0]) * Rotation.from_rotvec([0.0, 0.0, angle])).as_matrix()
    error = f"{np.degrees((Rotation.from_matrix(received).inv() * Rotation.from_matrix(expected)).magnitude()):.2f}°"
    cases = [Case("public", (0.3,), public=True), Case("tilted axis", (np.array([0.625, -0.375, 0.5]),))]

    def hint(rubric, case, want, got):
        return None if case.public else ("order_reversed", _HINT)

    def scored(mode: str):
        return score_function(ROTATION, cases, [expected, expected], [expected, received], diagnose=hint,
                              hidden_feedback=mode)
    reference = scored("full").cases[1]  # everything the case has, to look for
    looked_for = {"label": reference.label, "input": reference.inputs, "received": reference.received,
                  "expected": reference.expected, "hint": _HINT, "error size": error,
                  "close or wrong": "off by more than 0.01"}
    assert set().union(*(v | p for v, p in table.values())) <= set(looked_for)
    for mode, (visible_items, published_items) in table.items():
        tests = gradescope_json(student(scored(mode)))["tests"]
        visible = "\n".join(t["output"] for t in tests if t["visibility"] == "visible")
        published = "\n".join(t["output"] for t in tests if t["visibility"] == "after_published")
        assert all(t["visibility"] in ("visible", "after_published") for t in tests)
        for item, text in looked_for.items():
            assert _shows(visible, text) == (item in visible_items), (mode, "visible", item)
            assert _shows(published, text) == (item in published_items), (mode, "after publication", item)


def _shows(output: str, value: str) -> bool:
    """Every line of ``value`` is a line of ``output`` (a block's lines are indented there), or ``value``,
    one line, is in it."""
    lines = [line.strip() for line in output.splitlines()]
    return value in output if "\n" not in value else all(line.strip() in lines for line in value.splitlines())


@scaled(60)
@given(st.sampled_from(["input", "full"]), st.lists(st.floats(-3, 3), min_size=3, max_size=3),
       st.sampled_from(["answer", "raised", "missing"]), st.text(min_size=1, max_size=12))
def test_in_every_mode_the_visible_tests_show_what_label_mode_shows(mode, rotvec, kind, text):
    """Whatever came back, the always-visible tests of a mode that shows more are those of label mode: the
    rest goes only into the test shown after publication."""
    answer = {"answer": Rotation.from_rotvec(rotvec).as_matrix(), "missing": Missing(f"not tested: {text}"),
              "raised": Raised("ValueError", f"got {text}", f"ValueError: got {text}", True)}[kind]
    cases = [Case("public one", (0.3,), public=True), Case("hidden one", (np.array(rotvec),))]
    expected, received = [np.eye(3), np.eye(3)], [np.diag([1.0, -1.0, -1.0]), answer]

    def visible(hidden_feedback: str) -> list[dict]:
        fn = score_function(ROTATION, cases, expected, received, hidden_feedback=hidden_feedback)
        return [t for t in gradescope_json(student(fn))["tests"] if t["visibility"] == "visible"]
    assert visible(mode) == visible("label")
