"""The pages' view model: one document, two renderers that say the same; one rounding policy; the
terminal summary. Results are built by hand here, so every expected string is written out."""
from __future__ import annotations

import csv
import io
import re

import pytest

from grader.integrations.lms import canvas_csv, match_roster, moodle_csv
from grader.model.results import CaseResult, FunctionResult, NotebookResult, StudentResult, points, shown
from grader.model.status import Status
from grader.reports.check import check_lines
from grader.reports.class_report import class_report_html, class_report_markdown, summarize
from grader.reports.document import Bullets, Code, CodeBlock, Document, Heading, Link, Para, Table, html_page, markdown
from grader.reports.feedback import diff_spans, feedback_html, feedback_markdown
from grader.reports.gradebook import gradebook_csv, summary_table
from grader.reports.roster import Roster


def student(name: str, notebooks: tuple[NotebookResult, ...], notes: tuple[str, ...] = ()) -> StudentResult:
    return StudentResult(name, notebooks, "sha256:x", "none", "h", "v", 0.0, notes)


def third() -> NotebookResult:
    """A notebook worth 100 with 100/3 points earned: its shown score is 33.33."""
    fn = FunctionResult("rot_y", 100 / 3, 100.0, (CaseResult("a", True, True), CaseResult("b", True, True),
                                                 CaseResult("c", False, False, "off by 90°", error=1.5707963, unit="rad")))
    return NotebookResult("01_rotations", Status.GRADED, 100 / 3, 100.0, functions=(fn,))


def test_points_are_shown_with_two_decimals():
    assert [points(v) for v in (0, 1 / 3, 2.005, 100, 12.5)] == ["0.00", "0.33", "2.00", "100.00", "12.50"]
    assert shown(2 / 3) == 0.67


def test_totals_are_the_sum_of_the_shown_notebook_scores():
    names = ("01_rotations", "02_quaternions", "03_forward_kinematics")
    nbs = tuple(NotebookResult(n, Status.GRADED, 100 / 3, 100.0) for n in names)
    r = student("s", nbs)
    assert r.score == pytest.approx(100.0)  # JSON keeps the unrounded sum
    assert r.shown_score == 99.99  # people read 33.33 three times
    row = next(iter(csv.DictReader(io.StringIO(gradebook_csv([r])))))
    assert row["total"] == "99.99" and row["01_rotations"] == "33.33"
    assert "99.99/300.00" in summary_table([r])
    assert "Total: 99.99 / 300.00" in feedback_markdown(r)
    # an LMS gets each notebook's score as shown, in its own column
    columns, matching = {n: n for n in names}, match_roster([r], Roster())
    assert list(csv.reader(io.StringIO(canvas_csv([r], columns, matching, {}))))[2][5:] == ["33.33"] * 3
    assert list(csv.reader(io.StringIO(moodle_csv([r], columns, matching, {}))))[1][2::2] == ["33.33"] * 3


def test_summary_table_shows_every_status_and_the_notes():
    r = student("dan", (NotebookResult("01_rotations", Status.INVALID, 0, 100),
                        NotebookResult("02_quaternions", Status.GRADED, 5, 100),
                        NotebookResult("03_forward_kinematics", Status.MISSING, 0, 100)),
                ("02_Quaternions (1).ipynb was graded as 02_quaternions.ipynb",))
    text = summary_table([r])
    assert re.search(r"^dan .* invalid, missing$", text, re.M)
    assert "notes:\n  dan: 02_Quaternions (1).ipynb was graded as 02_quaternions.ipynb" in text


def test_differing_entries_are_marked_on_both_sides():
    left, right = diff_spans("[[ 1.  0.]\n [ 0.  1.]]", "[[ 1.  0.]\n [ 0. -1.]]")
    assert [s.text for s in left if s.marked] == ["1."] and [s.text for s in right if s.marked] == ["-1."]
    assert "".join(s.text for s in left) == "[[ 1.  0.]\n [ 0.  1.]]"  # nothing lost
    left, right = diff_spans("[1. 2.]", "raised ValueError: no")  # not comparable: nothing marked
    assert not any(s.marked for s in left + right)


def test_both_renderers_say_the_same_words():
    doc = Document("T", (Heading(2, ("Part ", Code("a")), "part-a"), Para(("see ", Link(Code("f"), "part-a"), " now")),
                         Bullets((("one",), ("two",))), Table(("x", "y"), (("1", "2"),), numeric=(1,)),
                         CodeBlock("Input", "[1, 2]")))
    md, page = markdown(doc), html_page(doc)
    assert "## Part `a`" in md and "see `f` now" in md and "- one" in md and "| 1 | 2 |" in md and "[1, 2]" in md
    assert "<h2 id='part-a'>Part <code>a</code></h2>" in page and "<a href='#part-a'><code>f</code></a>" in page
    assert "<td class=num>2</td>" in page and "<pre>[1, 2]</pre>" in page


def test_a_timed_out_notebook_gives_its_reason_once_and_not_tested_per_function():
    reason = "code cell 2 (`while True:`) ran past the time limit of 5 s"
    fns = tuple(FunctionResult(f"f{i}", 0.0, 5.0, (CaseResult("c", True, False, f"not tested: {reason}", ran=False),) * 3)
                for i in range(6))
    r = student("eve", (NotebookResult("01_rotations", Status.TIMEOUT, 0, 30, reason, fns),))
    for text in (feedback_markdown(r), feedback_html(r)):
        assert text.count("ran past the time limit") == 1
        assert text.count("not tested") == 6
    assert check_lines("01_rotations.ipynb", r.notebooks[0]) == ([f"01_rotations.ipynb: timeout: {reason}"], False)


def test_labels_say_public_once_and_pictures_sit_beside_their_case():
    case = CaseResult("ur5 (public)", True, False, "joint 3 is 0.6 m from where it should be",
                      joints=(("shoulder", 0.0, 0.0), ("elbow", 0.6, 90.0)))
    fn = FunctionResult("forward_kinematics", 0, 36, (case,))
    nb = NotebookResult("03_forward_kinematics", Status.GRADED, 0, 36, functions=(fn,),
                        pictures=(("forward_kinematics", "ur5 (public)", "UE5H"),))
    r = student("carla", (nb,))
    md, page = feedback_markdown(r), feedback_html(r)
    assert "ur5 (public) (public)" not in md + page and "ur5 (public)" in md
    assert "| elbow | 0.6 | 90 |" in md  # per joint: name, position error (m), rotation error (°)
    beside = re.search(r"<div class='beside'>(.*?)</div><figure>(.*?)</figure>", page, re.S)
    assert beside and "ur5 (public)" in beside.group(1) and "data:image/png;base64,UE5H" in beside.group(2)
    assert "<nav>" in page and "href='#03_forward_kinematics-forward_kinematics'" in page


def test_an_unimplemented_function_is_one_line_in_check():
    message = "not implemented yet: replace `raise NotImplementedError()` with your code"
    fn = FunctionResult("quat_mul", 0, 10, (CaseResult("a", True, False, message), CaseResult("b", True, False, message)))
    lines, _ = check_lines("02.ipynb", NotebookResult("02_quaternions", Status.GRADED, 0, 10, functions=(fn,)))
    assert lines[1:] == ["  not implemented yet: quat_mul"]


def test_class_report_for_one_student_and_for_none():
    one = summarize([student("s", (third(),))])
    text = class_report_markdown(one)
    assert "1 student." in text and "| 01_rotations | `rot_y` | 33% | 0% | 67% |" in text
    page = class_report_html(one)
    assert page.count("data:image/png;base64,") == 2  # the histogram and the pass-rate bars
    empty = class_report_markdown(summarize([]))
    assert "0 students." in empty and "Every notebook of every student was graded." in empty


def test_a_student_name_is_text_in_every_report_never_markup_or_a_formula():
    # folder names are the students' to choose: HTML in Markdown and a formula in a spreadsheet would run
    markup, formula = "<img src=x onerror=alert(1)>", '=HYPERLINK("http://evil.example","open me")'
    missing = NotebookResult("01_rotations", Status.MISSING, 0.0, 100.0, "no 01_rotations.ipynb")
    results = [student(markup, (missing,)), student(formula, (missing,))]
    summary = summarize(results)
    for text in (class_report_markdown(summary), class_report_html(summary), feedback_markdown(results[0]),
                 feedback_html(results[0])):
        assert "<img src=x" not in text, text
    cells = [row[0] for row in csv.reader(io.StringIO(gradebook_csv(results)))]
    assert f"'{formula}" in cells and formula not in cells
