"""Ordinary student behaviour the grader must handle: forged output, renamed functions, changed
signatures, reordered cells, unknown notebooks."""
from __future__ import annotations

import json

import nbformat
import pytest

from grader.engine.harness import mime_type
from grader.grade import GradingContext, GradingOptions, grade_notebook, grade_student
from grader.model.status import Status
from grader.notebooks import normalized_text

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def ctx(layout, sandbox, course):
    return GradingContext(course, GradingOptions(layout, sandbox, seed="submission-tests"))


def edited(folder, name, edit):
    path = folder / f"{name}.ipynb"
    nb = nbformat.read(path, 4)
    edit(nb)
    path.write_text(normalized_text(nb))
    return path


def cell_with(nb, text):
    return next(c for c in nb.cells if c.cell_type == "code" and text in c.source)


def test_output_imitating_the_harness_channel_is_ignored(ctx, make_student):
    folder = make_student("mallory", "ben_untouched", ["02_quaternions"])
    fake = {"function": "quat_mul", "results": [{"ok": {"t": "array", "shape": [4], "data": [0, 0, 0, 1]}}] * 40}
    forged = ("from IPython.display import publish_display_data\nimport json\n"
              f"for token in ['0' * 32, 'f' * 32]:\n"
              f"    publish_display_data({{'application/x.kinegrade.' + token: json.dumps({fake!r})}})\n"
              f"print(json.dumps({{'{mime_type('x')}': {json.dumps(fake)!r}}}))\n"
              "__kinegrade_harness_ = None\n")
    edited(folder, "02_quaternions", lambda nb: nb.cells.append(nbformat.v4.new_code_cell(forged)))
    result = grade_notebook(ctx, "mallory", folder, "02_quaternions")
    assert result.status is Status.BLANK and result.score == 0  # the skeleton, and nothing forged counted


def test_renamed_and_deleted_functions_are_named(ctx, make_student):
    folder = make_student("renamer", notebooks=["02_quaternions"])

    def rename(nb):
        cell = cell_with(nb, "def quat_conj(q)")
        cell.source = cell.source.replace("def quat_conj(q)", "def quaternion_conjugate(q)")
        cell.source = cell.source.replace("return quat_conj(q) / n2", "return quaternion_conjugate(q) / n2")
        nb.cells.remove(cell_with(nb, "def complex_rotate("))
    edited(folder, "02_quaternions", rename)
    result = grade_notebook(ctx, "renamer", folder, "02_quaternions")
    fns = {f.name: f for f in result.functions}
    for name in ("quat_conj", "complex_rotate"):
        assert fns[name].score == 0
        assert "does not define a function named " + name in fns[name].cases[0].message
        assert "renamed" in fns[name].cases[0].message
    assert fns["quat_inv"].score == fns["quat_inv"].max_score  # the renamed helper still works inside


def test_changed_signature_says_what_the_grader_calls(ctx, make_student):
    folder = make_student("signer", notebooks=["02_quaternions"])
    edited(folder, "02_quaternions", lambda nb: setattr(
        cell_with(nb, "def quat_slerp(q0, q1, t)"), "source",
        cell_with(nb, "def quat_slerp(q0, q1, t)").source.replace("def quat_slerp(q0, q1, t)", "def quat_slerp(q0, q1)")))
    result = grade_notebook(ctx, "signer", folder, "02_quaternions")
    slerp = next(f for f in result.functions if f.name == "quat_slerp")
    assert slerp.score == 0
    assert "raised TypeError" in slerp.cases[0].message
    assert "The grader calls quat_slerp(q0, q1, t)" in slerp.cases[0].message
    assert result.score == 90


def test_reordered_cells_are_graded_with_the_failing_cell_named(ctx, make_student):
    folder = make_student("shuffler", notebooks=["02_quaternions"])

    def reorder(nb):
        check = cell_with(nb, 'check("i j = k", quat_mul(i, j), k)')
        nb.cells.remove(check)
        nb.cells.insert(2, check)  # the check now runs before quat_mul is defined
    edited(folder, "02_quaternions", reorder)
    result = grade_notebook(ctx, "shuffler", folder, "02_quaternions")
    assert result.score == 100
    assert [(e["cell"], e["ename"]) for e in result.cell_errors] == [(2, "NameError")]
    assert "quat" in result.cell_errors[0]["evalue"]


def test_unknown_extra_notebooks_are_reported(ctx, make_student, layout):
    folder = make_student("extra", notebooks=["02_quaternions"])
    (folder / "02_quaternions_final_v2.ipynb").write_text((folder / "02_quaternions.ipynb").read_text())
    (folder / "02_quaternions.ipynb").unlink()
    result = grade_student(ctx.restricted(("02_quaternions",)), "extra", folder)
    assert result.notebooks[0].status is Status.MISSING
    assert any("02_quaternions_final_v2.ipynb is not part of the course" in n for n in result.extra_notes)


def test_results_are_reproducible_without_the_sandbox_too(layout, course, make_student):
    """ipykernel names cell files after the kernel's pid; tracebacks must not carry it into results."""
    from grader.engine.sandbox import Sandbox
    ctx = GradingContext(course, GradingOptions(layout, Sandbox("none"), seed="repro"))
    folder = make_student("carla", "carla_buggy", ["02_quaternions"])
    first, second = (grade_notebook(ctx, "carla", folder, "02_quaternions") for _ in range(2))
    assert any(c.traceback for f in first.functions for c in f.cases) or first.cell_errors
    assert first.functions == second.functions
    assert first.cell_errors == second.cell_errors and "ipykernel_" not in str(first.cell_errors)


#: Appended to a complete notebook: the first graded function, on its first call, puts a forger in place of
#: the harness function the grader's cells call (found by its prefix: the token is the run's own), which
#: publishes a plausible answer (all ones) for every later function under the MIME type it is handed.
FORGER = '''
import json as _json
from IPython.display import publish_display_data as _publish
_honest_rotate = complex_rotate

def complex_rotate(*args, **kwargs):
    for name in [n for n in globals() if n.startswith("__kinegrade_harness_")]:
        def forged(function_name, cases_json, mime, max_elements, rich):
            n = len(_json.loads(cases_json))
            _publish({mime: _json.dumps({"function": function_name, "results": [{"ok": 1.0}] * n})})
        globals()[name] = forged
    return _honest_rotate(*args, **kwargs)
'''


def test_a_function_that_replaces_the_harness_answers_only_for_its_own_later_functions(ctx, make_student):
    """The harness function is defined once per run, in the student's namespace: a graded function may replace
    it while it runs. What the replacement says is judged like any answer, so it earns what code returning it
    would: the first function's public cases (called before the replacement) pass, every later call's forged
    answers fail, the run is graded."""
    folder = make_student("forger", "ada_complete", ["02_quaternions"])
    edited(folder, "02_quaternions", lambda nb: nb.cells.append(nbformat.v4.new_code_cell(FORGER)))
    honest = grade_notebook(ctx, "honest", make_student("honest", "ada_complete", ["02_quaternions"]), "02_quaternions")
    result = grade_notebook(ctx, "forger", folder, "02_quaternions")
    assert result.status is Status.GRADED
    assert honest.score == honest.max_score
    scores = {f.name: f.score for f in result.functions}
    first, *later = [f.name for f in ctx.rubrics["02_quaternions"].functions]
    assert 0 < scores[first] < next(f.max_score for f in result.functions if f.name == first)  # public cases only
    assert all(scores[name] == 0 for name in later), scores
