"""Bonus points: a rubric makes a function (``bonus = true``) or part of its cases (``[functions.f.bonus]``) optional;
their points come above the notebook's maximum, and scoring, the gradebook, feedback, the class report and check
say so. Notebook 01 suggests one: extracting the angles of proper Euler and extrinsic sequences."""
from __future__ import annotations

import re
import shutil

import numpy as np
import pytest
from helpers import rendered_text

from grader.course.registry import load_course
from grader.engine.sandbox import Sandbox
from grader.errors import RubricError
from grader.grade import GradingContext, GradingOptions, grade_in_process
from grader.judge.score import score_function
from grader.model.cases import Case
from grader.model.results import CaseResult, FunctionResult, NotebookResult, StudentResult
from grader.model.status import Status
from grader.reports.check import check_lines, summary_markdown
from grader.reports.class_report import class_report_markdown, summarize
from grader.reports.document import csv_records
from grader.reports.feedback import feedback_markdown
from grader.reports.gradebook import gradebook_csv, summary_table
from grader.rubric import BonusPart, FunctionRubric, load_rubric

HEAD = 'notebook = "n"\ntitle = "t"\ncourse_module = "m"\n'
PROPER_OR_EXTRINSIC = r"^(?:[xyz]{3}|([XYZ])[XYZ]\1)$"


def rubric_file(tmp_path, text: str):
    path = tmp_path / "n.toml"
    path.write_text(HEAD + text)
    return path


def test_a_bonus_function_counts_above_the_notebooks_maximum(tmp_path):
    rubric = load_rubric(rubric_file(tmp_path, '[functions.f]\npoints = 10\ncompare = "array"\n'
                                               '[functions.g]\npoints = 5\ncompare = "array"\nbonus = true\n'))
    assert rubric.max_score == 10 and rubric.bonus_max == 5
    assert rubric.function("g").bonus and rubric.function("g").main_points == 0


def test_a_bonus_part_is_read_with_its_cases_selector(tmp_path):
    rubric = load_rubric(rubric_file(tmp_path, '[functions.f]\npoints = 14\ncompare = "euler"\n'
                                               '[functions.f.bonus]\npoints = 4\nargument = 1\n'
                                               f"matches = '{PROPER_OR_EXTRINSIC}'\ntitle = \"proper\"\n"))
    f = rubric.function("f")
    assert f.bonus_part == BonusPart(4, 1, PROPER_OR_EXTRINSIC, "proper")
    assert rubric.max_score == 14 and rubric.bonus_max == 4
    is_bonus = {order: f.is_bonus(Case("c", (np.eye(3), order))) for order in ("ZYX", "XYZ", "ZXZ", "YXY", "xyz", "zxz")}
    assert is_bonus == {"ZYX": False, "XYZ": False, "ZXZ": True, "YXY": True, "xyz": True, "zxz": True}
    assert not f.is_bonus(Case("no such argument", (np.eye(3),)))


@pytest.mark.parametrize("table,says", [
    ('bonus = "yes"', "bonus: must be true or false, or a table"),
    ("[functions.f.bonus]\npoints = 4\nargument = 1", "[functions.f.bonus]: `matches` is required"),
    ("[functions.f.bonus]\npoints = 0\nargument = 1\nmatches = 'x'", "points: must be a number > 0"),
    ("[functions.f.bonus]\npoints = 4\nargument = -1\nmatches = 'x'", "argument: must be a whole number >= 0"),
    ("[functions.f.bonus]\npoints = 4\nargument = 1\nmatches = '('", "matches: not a regular expression"),
    ("[functions.f.bonus]\npoints = 4\nargument = 1\nmatches = 'x'\nshare = 1", "unknown key 'share'"),
])
def test_a_wrong_bonus_names_its_file_table_and_key(tmp_path, table, says):
    with pytest.raises(RubricError, match=re.escape(says)) as raised:
        load_rubric(rubric_file(tmp_path, f'[functions.f]\npoints = 14\ncompare = "array"\n{table}\n'))
    assert "n.toml" in str(raised.value)


def test_scoring_splits_the_cases_between_the_functions_points_and_the_bonus():
    rubric = FunctionRubric("f", 12, "array", bonus_part=BonusPart(4, 1, "^[a-z]+$"))
    cases = [Case(f"c{k}", (float(k), kind)) for k, kind in enumerate(["A", "B", "C", "x", "y"])]
    expected = [np.array([1.0])] * 5
    right, wrong = np.array([1.0]), np.array([2.0])
    # two of three main cases right, one of two bonus cases right
    fn = score_function(rubric, cases, expected, [right, right, wrong, right, wrong])
    assert fn.max_score == 16 and fn.bonus_max == 4
    assert fn.bonus_score == pytest.approx(2.0) and fn.score == pytest.approx(8.0 + 2.0)
    # every main case right and no bonus case: full marks without the bonus
    fn = score_function(rubric, cases, expected, [right, right, right, wrong, wrong])
    assert fn.score == pytest.approx(12.0) and fn.bonus_score == 0.0
    whole = score_function(FunctionRubric("g", 5, "array", bonus=True), cases[:2], expected[:2], [right, wrong])
    assert whole.max_score == whole.bonus_max == 5 and whole.score == whole.bonus_score == pytest.approx(2.5)


@pytest.fixture(scope="module")
def ctx(layout):
    return GradingContext(load_course(layout), GradingOptions(layout, Sandbox("none"), seed="bonus"))


def test_notebook_01_suggests_proper_euler_and_extrinsic_extraction_as_its_bonus(ctx, refs):
    """The master earns 14 + 4; one that extracts only the intrinsic Tait-Bryan sequences (the lecture's) keeps
    all 14 and earns no bonus; the notebook's maximum stays 100."""
    rubric = ctx.rubrics["01_rotations"]
    assert rubric.max_score == 100 and rubric.bonus_max == 4

    def tait_bryan_only(R, order):
        if order.islower() or order[0] == order[2]:
            raise NotImplementedError("proper Euler and extrinsic sequences are the bonus")
        return refs["matrix_to_euler"](R, order)

    (master,) = grade_in_process(ctx, "ada", {"matrix_to_euler": refs["matrix_to_euler"]}, "01_rotations",
                                 only=("matrix_to_euler",))
    (partial,) = grade_in_process(ctx, "ada", {"matrix_to_euler": tait_bryan_only}, "01_rotations",
                                  only=("matrix_to_euler",))
    assert (master.score, master.max_score, master.bonus_score) == (18.0, 18.0, 4.0)
    assert partial.score == pytest.approx(14.0) and partial.bonus_score == 0.0
    bonus_cases = [c for c in partial.cases if not c.passed]
    assert bonus_cases and len(bonus_cases) < len(partial.cases)


def _results() -> list[StudentResult]:
    """Two students of a notebook worth 20 with a 4-point bonus function: one earned it, one did not."""
    def notebook(bonus: float) -> NotebookResult:
        main = FunctionResult("f", 20.0, 20.0, (CaseResult("a", True, True),))
        extra = FunctionResult("g", bonus, 4.0, (CaseResult("b", True, bool(bonus)),), bonus_max=4.0, bonus_score=bonus)
        return NotebookResult("01_rotations", Status.GRADED, 20.0 + bonus, 20.0, functions=(main, extra))
    return [StudentResult(name, (notebook(b),), "sha256:x", "none", "h", "v") for name, b in (("ada", 4.0), ("ben", 0.0))]


def test_the_gradebook_has_a_bonus_column_and_totals_above_the_maximum():
    rows = csv_records(gradebook_csv(_results()))
    assert [(r["student"], r["total"], r["max_total"], r["bonus"]) for r in rows] == [
        ("ada", "24.00", "20.00", "4.00"), ("ben", "20.00", "20.00", "0.00")]
    assert list(rows[0])[:6] == ["student", "01_rotations", "total", "max_total", "bonus", "status"]
    table = summary_table(_results())
    assert "bonus" in table.splitlines()[0] and "24.00/20.00" in table
    plain = [StudentResult("c", (NotebookResult("01_rotations", Status.GRADED, 1.0, 2.0),), "s", "none", "h", "v")]
    assert "bonus" not in gradebook_csv(plain)  # a course without bonus points keeps its columns


def test_feedback_says_which_points_are_bonus():
    text = rendered_text(feedback_markdown(_results()[0]))
    assert "Total: 24.00 / 20.00, with 4.00 of 4.00 bonus points" in text
    assert "`g` 4.00 / 4.00 (bonus)" in text


def test_the_class_report_shows_the_bonus_offered_and_earned():
    text = rendered_text(class_report_markdown(summarize(_results())))
    assert re.search(r"01_rotations\s+4\.00\s+2\.00\s+1", text), text  # offered, mean earned, students with some
    assert "`g` (with 4.00 bonus)" in text


def test_check_says_which_points_are_bonus():
    nb = _results()[0].notebooks[0]
    lines, _ = check_lines("01_rotations.ipynb", nb)
    assert lines[0] == "01_rotations.ipynb: 24.00 / 20.00 points on the public cases, with 4.00 of 4.00 bonus points"
    assert any(line.startswith("  ok   g ") and line.endswith("(bonus)") for line in lines)
    assert "4.00 / 4.00 (bonus)" in summary_markdown([nb], "24.00", "20.00")


def test_the_shipped_rubric_keeps_its_bonus_table_valid(layout, tmp_path):
    """Deleting the table grades all 24 sequences for the 14 points, as its comment says."""
    folder = tmp_path / "rubrics"
    shutil.copytree(layout.root / "grader" / "rubrics", folder)
    path = folder / "01_rotations.toml"
    text = path.read_text()
    start = text.index("[functions.matrix_to_euler.bonus]")
    end = text.index("[functions.", start + 1)
    path.write_text(text[:start] + text[end:])
    without = load_course(layout, folder).notebooks[0].rubric
    assert without.bonus_max == 0 and without.function("matrix_to_euler").points == 14 and without.max_score == 100
