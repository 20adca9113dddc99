"""The course as data: a notebook is added with its master, rubric and course module alone."""
from __future__ import annotations

import csv
import textwrap
from pathlib import Path

import nbformat
import numpy as np
import pytest
from helpers import GRADED, NOTEBOOKS, run_in_process

from grader.audit import Verdict, audit
from grader.cache import grader_fingerprint
from grader.cli import main
from grader.course.registry import load_course
from grader.engine.sandbox import Sandbox
from grader.errors import RubricError, SolutionError, UsageError
from grader.grade import GradingContext, GradingOptions, grade_in_process
from grader.layout import Layout
from grader.model.status import Status
from grader.notebooks import normalized_text
from grader.reports.store import read_result

MASTER = '''import numpy as np


def double(x):
    """2 x for an array x (n,)."""
    ### BEGIN SOLUTION
    return 2.0 * np.asarray(x, dtype=float)
    ### END SOLUTION
'''

RUBRIC = '''notebook = "01_tiny"
title = "A throwaway notebook"
course_module = "tiny_course.py"
cell_timeout = 20

[functions.double]
points = 10
compare = "array"
hidden = 3
'''

MODULE = '''
import numpy as np

from grader.course.protocol import CaseGenerator, CaseRow, NotebookModule
from grader.judge.diagnose import from_variants


def _double_fixed(rng, ctx):
    yield CaseRow("[1, 2]", (np.array([1.0, 2.0]),), public=True)


def _double_random(rng, n, ctx):
    for i in range(n):
        yield CaseRow(f"random {i}", (rng.normal(size=3),))


def _wrong_double(case, expected):
    yield "unchanged", np.asarray(case.args[0], dtype=float)


CASES = {"double": CaseGenerator(_double_fixed, _double_random)}
DETECTORS = {"double": (from_variants(_wrong_double),)}
MISCONCEPTIONS = {"unchanged": "Multiply by 2: the input is returned unchanged."}
NOTEBOOK = NotebookModule(cases=CASES, detectors=DETECTORS, misconceptions=MISCONCEPTIONS)
'''


def with_hooks(module: str, hooks: str) -> str:
    """``module`` with ``hooks`` (keyword arguments of its NotebookModule) added."""
    return module.replace("misconceptions=MISCONCEPTIONS)", f"misconceptions=MISCONCEPTIONS, {hooks})")


def notebook(source: str) -> str:
    return normalized_text(nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(source)]))


def make_course(root: Path, *, rubric: str = RUBRIC, module: str = MODULE, master: str = MASTER) -> Path:
    (root / "solutions").mkdir(parents=True)
    (root / "rubrics").mkdir()
    (root / "solutions" / "01_tiny.ipynb").write_text(notebook(master))
    (root / "rubrics" / "01_tiny.toml").write_text(rubric)
    (root / "rubrics" / "tiny_course.py").write_text(textwrap.dedent(module))
    return root / "rubrics"


def test_a_new_notebook_is_graded_end_to_end_from_its_course_files(tmp_path):
    rubrics = make_course(tmp_path / "course")
    submissions = tmp_path / "submissions"
    for student, body in (("amy", "return 2 * np.asarray(x, dtype=float)"), ("bo", "return np.asarray(x)")):
        (submissions / student).mkdir(parents=True)
        source = MASTER.split("    ### BEGIN")[0] + f"    {body}\n"
        (submissions / student / "01_tiny.ipynb").write_text(notebook(source))
    out = tmp_path / "grades"
    # the course files are the subject: the notebooks run in process (the kernel is the examples' tests')
    code = main(["--root", str(tmp_path / "course"), "grade", str(submissions), "--rubrics", str(rubrics),
                 "--out", str(out), "--jobs", "1", "--seed", "tiny", "--sandbox", "none"], runner=run_in_process)
    assert code == 0
    amy, bo = read_result(out / "amy" / "result.json"), read_result(out / "bo" / "result.json")
    assert [nb.name for nb in amy.notebooks] == ["01_tiny"]
    assert amy.status is Status.GRADED and amy.score == amy.max_score == 10
    (double,) = bo.notebooks[0].functions
    assert bo.status is Status.GRADED and bo.score == 0 and len(double.cases) == 1 + 3
    assert {c.diagnosis for c in double.cases} == {"unchanged"}
    assert "Multiply by 2" in (out / "bo" / "feedback.md").read_text()
    with (out / "gradebook.csv").open() as f:
        rows = list(csv.reader(f))
    assert rows[0] == ["student", "01_tiny", "total", "max_total", "status", "01_tiny raw", "raw_total", "late"]
    assert rows[1:] == [["amy", "10.00", "10.00", "10.00", "graded", "10.00", "10.00", ""],
                        ["bo", "0.00", "0.00", "10.00", "graded", "0.00", "0.00", ""]]


def test_the_course_comes_from_the_rubrics_folder(tmp_path):
    rubrics = make_course(tmp_path)
    course = load_course(Layout(tmp_path), rubrics)
    assert course.names == ("01_tiny",)
    assert [f.name for f in course.rubric("01_tiny").functions] == ["double"]
    assert set(course.module("01_tiny").cases) == {"double"}
    assert course.module("01_tiny").path == rubrics / "tiny_course.py"


def test_the_names_tests_are_parametrized_with_are_the_courses(course):
    """helpers reads them from the rubric files at collection, without loading the course."""
    assert course.names == NOTEBOOKS
    assert [f"{n.name}:{f.name}" for n in course.notebooks for f in n.rubric.functions] == GRADED


def test_the_kits_course_names_its_modules_in_the_rubrics(course):
    assert {n.name: n.module.name for n in course.notebooks} == {
        "01_rotations": "grader.course.rotations", "02_quaternions": "grader.course.quaternions",
        "03_forward_kinematics": "grader.course.forward_kinematics",
        "04_character_animation": "grader.course.character_animation",
        "05_inverse_kinematics": "grader.course.inverse_kinematics"}
    for notebook in course.notebooks:
        assert [f.name for f in notebook.rubric.functions] == [f for f in notebook.module.cases
                                                               if f in {g.name for g in notebook.rubric.functions}]


def test_editing_a_course_module_changes_the_grader_fingerprint(tmp_path):
    rubrics = make_course(tmp_path)
    layout = Layout(tmp_path)
    before = grader_fingerprint(layout, load_course(layout, rubrics))
    (rubrics / "tiny_course.py").write_text(textwrap.dedent(MODULE) + "\n# a comment\n")
    assert grader_fingerprint(layout, load_course(layout, rubrics)) != before


@pytest.mark.parametrize("change,error,pattern", [
    ({"rubric": RUBRIC.replace('course_module = "tiny_course.py"\n', "")}, RubricError,
     r"01_tiny.toml \(top level\): `course_module` is required"),
    ({"rubric": RUBRIC.replace("tiny_course.py", "nowhere.py")}, RubricError, r"nowhere.py does not exist"),
    ({"rubric": RUBRIC.replace("tiny_course.py", "no.such.module")}, RubricError, r"cannot be imported"),
    ({"module": MODULE.replace('CASES = {"double": CaseGenerator(_double_fixed, _double_random)}', "CASES = {}")},
     RubricError, r"tiny_course.py has no case generator for double; add them to its NOTEBOOK's cases"),
    ({"module": MODULE.replace("NOTEBOOK = ", "_NOTEBOOK = ")}, RubricError, r"the module needs NOTEBOOK, a .*NotebookModule"),
    ({"module": MODULE.replace('CASES = {"double": CaseGenerator(_double_fixed, _double_random)}',
                               'CASES = {"double": _double_fixed}')},
     RubricError, r"NOTEBOOK's cases must map function name -> CaseGenerator"),
    ({"module": with_hooks(MODULE, "function_hints={('no_such_mistake', 'double'): ' more'}")}, RubricError,
     r"function_hints must map \(misconception named in its misconceptions, function name\)"),
    ({"module": MODULE + "\nraise ValueError('broken course code')\n"}, RubricError,
     r"importing .*tiny_course.py failed: ValueError: broken course code"),
    ({"master": MASTER + "\n\ndef triple(x):\n    ### BEGIN SOLUTION\n    return 3 * x\n    ### END SOLUTION\n"},
     RubricError, r"01_tiny.ipynb has graded functions with no \[functions.<name>\] table: triple"),
    ({"master": MASTER.replace("    ### BEGIN SOLUTION\n", "").replace("    ### END SOLUTION\n", "")}, SolutionError,
     r"01_tiny.ipynb has no solution region defining double, which 01_tiny.toml grades"),
    ({"rubric": RUBRIC.replace('notebook = "01_tiny"', 'notebook = "02_other"')}, RubricError,
     r"notebook = '02_other' but the file is for '01_tiny'"),
])
def test_a_broken_course_is_reported_with_the_file_to_fix(tmp_path, change, error, pattern):
    rubrics = make_course(tmp_path, **change)
    with pytest.raises(error, match=pattern):
        load_course(Layout(tmp_path), rubrics)


def test_an_empty_or_absent_rubrics_folder_is_an_error(tmp_path):
    with pytest.raises(RubricError, match="does not exist"):
        load_course(Layout(tmp_path), tmp_path / "nowhere")
    (tmp_path / "empty").mkdir()
    with pytest.raises(RubricError, match="no rubrics in"):
        load_course(Layout(tmp_path), tmp_path / "empty")


# A course module that supplies what its notebook needs: a comparator the engine does not have, a codec for
# a dict of strings, and the picture of a failed case.
LABEL_MASTER = MASTER + '''

def label(x):
    """{"name": "v<n>", "total": sum of x} for an array x (n,)."""
    ### BEGIN SOLUTION
    return {"name": f"v{len(x)}", "total": float(np.sum(x))}
    ### END SOLUTION
'''

LABEL_RUBRIC = RUBRIC + '''
[functions.label]
points = 10
compare = "same_label"
hidden = 2
'''

LABEL_MODULE = with_hooks(MODULE.replace("NOTEBOOK = ", '''
from grader.figures import figure_png, pyplot
from grader.judge.compare import Comparison, array_of
from grader.model.verdicts import Verdict


def _label_fixed(rng, ctx):
    yield CaseRow("[1, 2]", (np.array([1.0, 2.0]),), public=True)


def _label_random(rng, n, ctx):
    for i in range(n):
        yield CaseRow(f"random {i}", (rng.normal(size=4),))


def same_label(case, expected, received, rubric):
    if not isinstance(received, dict):
        return Verdict(False, f"should return a dict, got {type(received).__name__}")
    if received.get("name") != expected["name"]:
        return Verdict(False, f"the name should be {expected['name']!r}")
    total = array_of(received.get("total"), (), "the total")
    return Verdict(abs(total - expected["total"]) <= rubric.tol, "the total is wrong")


def _picture(rubric, case, expected, received):
    fig = pyplot().figure(figsize=(1, 1))
    return figure_png(fig)


CASES["label"] = CaseGenerator(_label_fixed, _label_random)
COMPARATORS = {"same_label": Comparison(same_label)}
CODECS = {"label": "data"}
PICTURES = {"label": _picture}
NOTEBOOK = '''), "comparators=COMPARATORS, codecs=CODECS, pictures=PICTURES")


def test_a_course_module_supplies_a_comparator_a_codec_and_a_picture(tmp_path):
    rubrics = make_course(tmp_path / "course", rubric=LABEL_RUBRIC, module=LABEL_MODULE, master=LABEL_MASTER)
    course = load_course(Layout(tmp_path / "course"), rubrics)
    assert set(course.module("01_tiny").comparators) == {"same_label"}
    submissions = tmp_path / "submissions"
    bodies = {"amy": ('return 2 * np.asarray(x, dtype=float)', 'return {"name": f"v{len(x)}", "total": float(np.sum(x))}'),
              "bo": ('return 2 * np.asarray(x, dtype=float)', 'return {"name": "v", "total": float(np.sum(x))}')}
    for student, (double, label) in bodies.items():
        (submissions / student).mkdir(parents=True)
        source = (MASTER.split("    ### BEGIN")[0] + f"    {double}\n\n\ndef label(x):\n    {label}\n")
        (submissions / student / "01_tiny.ipynb").write_text(notebook(source))
    out = tmp_path / "grades"
    code = main(["--root", str(tmp_path / "course"), "grade", str(submissions), "--rubrics", str(rubrics),
                 "--out", str(out), "--jobs", "1", "--seed", "tiny", "--sandbox", "none"], runner=run_in_process)
    assert code == 0
    amy, bo = read_result(out / "amy" / "result.json"), read_result(out / "bo" / "result.json")
    assert amy.score == amy.max_score == 20
    label = next(f for f in bo.notebooks[0].functions if f.name == "label")
    # the comparator's own words for the public case; a hidden case's message must not state its answer
    assert label.score == 0 and {c.message for c in label.cases if c.public} == {"the name should be 'v2'"}
    assert {c.message for c in label.cases if not c.public} == {"the answer is wrong"}
    # the course's picture of label (double passes: no built-in picture either)
    assert "data:image/png;base64," in (out / "bo" / "feedback.html").read_text()
    assert "data:image/png;base64," not in (out / "amy" / "feedback.html").read_text()


@pytest.mark.parametrize("change,pattern", [
    ({"module": with_hooks(MODULE, "comparators={'array': Comparison(lambda *a: None)}").replace(
        "import numpy as np", "import numpy as np\nfrom grader.judge.compare import Comparison")},
     r"tiny_course.py'?: NOTEBOOK's comparators redefine the built-in comparison 'array'"),
    ({"module": with_hooks(MODULE, "comparators={'mine': 3}")}, r"tiny_course.py'?: NOTEBOOK's comparators must map"),
    ({"rubric": RUBRIC.replace('compare = "array"', 'compare = "mine"')},
     r"\[functions.double\] compare: must be a built-in comparison \('array', .*\); the course module "
     r"tiny_course.py adds none"),
    ({"rubric": RUBRIC.replace('compare = "array"', 'compare = "theirs"'),
      "module": with_hooks(MODULE, "comparators={'mine': Comparison(lambda *a: None)}").replace(
          "import numpy as np", "import numpy as np\nfrom grader.judge.compare import Comparison")},
     r"compare: must be a built-in comparison .*; the course module tiny_course.py adds 'mine', got 'theirs'"),
    ({"module": with_hooks(MODULE, "codecs={'double': 'text'}")},
     r"NOTEBOOK's codecs must map function name -> one of 'numbers', 'data'"),
    ({"module": with_hooks(MODULE, "codecs={'triple': 'data'}")}, r"has codecs for triple, which the rubric does not grade"),
    ({"module": with_hooks(MODULE, "pictures={'double': 'a picture'}")},
     r"NOTEBOOK's pictures must map function name -> picture"),
    ({"module": with_hooks(MODULE, "independent={'triple': lambda case, ctx: 3}")},
     r"has independent for triple, which the rubric does not grade"),
    ({"module": with_hooks(MODULE, "oracles={'reference': 1}")}, r"NOTEBOOK's oracles must map oracle name -> CourseOracle"),
])
def test_what_a_course_module_adds_is_checked_at_load(tmp_path, change, pattern):
    rubrics = make_course(tmp_path, **change)
    with pytest.raises(RubricError, match=pattern):
        load_course(Layout(tmp_path), rubrics)


def test_a_nested_data_file_is_in_the_grader_fingerprint(tmp_path):
    rubrics = make_course(tmp_path)
    layout = Layout(tmp_path)
    (tmp_path / "assignments" / "data" / "bvh").mkdir(parents=True)
    clip = tmp_path / "assignments" / "data" / "bvh" / "walk.bvh"
    clip.write_text("HIERARCHY\n")
    before = grader_fingerprint(layout, load_course(layout, rubrics))
    clip.write_text("HIERARCHY\nROOT hips\n")
    assert grader_fingerprint(layout, load_course(layout, rubrics)) != before


# The same throwaway course graded in this process (trusted functions, no kernel): the other hooks a course
# module may supply, an oracle, independent answers and a per-joint error table, with no edit of the kit.
ORACLE_HOOKS = """oracles={"twice": CourseOracle(
    lambda case, ctx: 2 * np.asarray(case.args[0], dtype=float), "joints", "doubles its input")},
    comparators={"joints": Comparison(COMPARATORS["array"].judge,
                                      lambda case, expected, received: (("first", float(received[0]), 0.0),))}"""
INDEPENDENT_HOOK = """independent={"double": lambda case, ctx: 2 * np.asarray(case.args[0], dtype=float)}"""


def oracle_module(*hooks: str) -> str:
    return with_hooks(MODULE.replace("import numpy as np", """import numpy as np
from grader.course.protocol import CourseOracle
from grader.judge.compare import COMPARATORS, Comparison"""), ", ".join(hooks))


ORACLE_MODULE = oracle_module(ORACLE_HOOKS, INDEPENDENT_HOOK)


def tiny_context(root: Path, **change) -> GradingContext:
    rubrics = make_course(root, **change)
    return GradingContext(load_course(Layout(root), rubrics), GradingOptions(Layout(root), Sandbox("none"), seed="tiny"))


def test_a_course_module_supplies_an_oracle_a_joint_table_and_independent_answers(tmp_path):
    # the master is wrong on purpose: the expected values are the course's oracle's
    master = MASTER.replace("return 2.0 *", "return 3.0 *")
    rubric = RUBRIC.replace('compare = "array"', 'compare = "joints"\noracle = "twice"')
    ctx = tiny_context(tmp_path, master=master, rubric=rubric, module=ORACLE_MODULE)
    (right,) = grade_in_process(ctx, "amy", {"double": lambda x: 2 * np.asarray(x, dtype=float)}, "01_tiny")
    assert right.score == right.max_score == 10
    (wrong,) = grade_in_process(ctx, "amy", {"double": lambda x: 3 * np.asarray(x, dtype=float)}, "01_tiny")
    public = next(c for c in wrong.cases if c.public)
    assert wrong.score == 0 and public.joints == (("first", 3.0, 0.0),)
    # the audit of a right master with a branch no case reaches: its mutants there survive the cases and are
    # judged by the course module's independent answers (equivalent: those inputs are small too)
    branchy = MASTER.replace("    return 2.0 * np.asarray(x, dtype=float)\n", "    x = np.asarray(x, dtype=float)\n"
                             "    if x.size > 1000:\n        return x + x\n    return 2.0 * x\n")
    (audited,) = audit(tiny_context(tmp_path / "right", rubric=rubric, module=ORACLE_MODULE, master=branchy))
    assert audited.function == "double" and audited.count(Verdict.KILLED) and not audited.gaps
    assert audited.count(Verdict.EQUIVALENT), "no mutant reached the independent answers"
    with pytest.raises(UsageError, match=r"has no independent answer for double"):
        audit(tiny_context(tmp_path / "none", rubric=rubric, module=oracle_module(ORACLE_HOOKS), master=branchy))


def test_an_oracle_is_paired_with_its_comparison_at_load(tmp_path):
    rubric = RUBRIC.replace('compare = "array"', 'compare = "array"\noracle = "twice"')
    with pytest.raises(RubricError, match=r"\[functions.double\] oracle: 'twice' doubles its input; it needs compare = "
                                          r"'joints', not 'array'"):
        tiny_context(tmp_path, rubric=rubric, module=ORACLE_MODULE)
    with pytest.raises(RubricError, match=r"oracle: must be one of 'reference', got 'twice'"):
        tiny_context(tmp_path / "plain", rubric=rubric)
