"""The same code gets the same grade: per function, the same verdict for 20 student ids (each with its
own random cases), for the master, every shipped buggy example and every test variant; real buggy
implementations lose points for every id, correct alternatives keep full marks for every id.

Judged in this process (the variants are the kit's own, trusted code): the same codec, cases and
comparison as in a kernel, which two tests check against the examples and a mistake notebook of each notebook
as graded in sandboxed kernels for the other tests (no kernel starts here).
"""
from __future__ import annotations

import pytest
from helpers import EXAMPLES_SEED, kernel_mistakes
from mistakes import MISTAKES, MISTAKES_SEED
from real_bugs import BUGGY, CORRECT, Variant

from grader.course.misconceptions import HINTS
from grader.grade import GradingContext, GradingOptions, grade_in_process
from grader.judge.references import trusted_namespace
from grader.notebooks import read_notebook
from grader.reports.store import read_result

IDS = tuple(f"student-{i:02d}" for i in range(20))
NOTEBOOKS = ("01_rotations", "02_quaternions", "03_forward_kinematics")


@pytest.fixture(scope="module")
def ctx(layout, sandbox, course):
    return GradingContext(course, GradingOptions(layout, sandbox, seed="fairness-secret"))


def functions_of(layout, student: str, notebook: str, edit=None) -> dict:
    """The functions of an example student's notebook, with an edit: a final cell, or (old, new) text."""
    nb = read_notebook(layout.examples / student / f"{notebook}.ipynb")
    if isinstance(edit, tuple):
        cell = next(c for c in nb.cells if c.cell_type == "code" and edit[0] in c.source)
        cell.source = cell.source.replace(*edit)
    namespace = trusted_namespace(nb, f"{student}/{notebook}", "kinegrade_fairness")
    if isinstance(edit, str):  # the whole cell, as a kernel runs it (it renames the right function first)
        exec(edit, namespace)
    return namespace


def full_marks(ctx, functions: dict, notebook: str, only: tuple[str, ...] = ()) -> dict[str, set[bool]]:
    """Per function: the set of 'full marks?' verdicts over the 20 ids (one element when fair)."""
    verdicts: dict[str, set[bool]] = {}
    for student in IDS:
        for result in grade_in_process(ctx, student, functions, notebook, only):
            verdicts.setdefault(result.name, set()).add(result.score == result.max_score)
    return verdicts


def loses_points_for_every_id(ctx, functions: dict, notebook: str, function: str) -> None:
    """``function`` loses points for every id of IDS, shown on one id where it can be: a fixed case (not tagged
    random) that fails for one id fails for every id, since fixed rows are the same for every student
    (test_cases' test_the_seed_decides_only_the_random_part) and the judged code is the kit's own, deterministic;
    a failed case costs points unless its diagnosis earns it the rubric's diagnosed share in full. Where only
    random cases fail (they differ per id), every id of IDS is judged."""
    (result,) = grade_in_process(ctx, IDS[0], functions, notebook, (function,))
    share = ctx.rubrics[notebook].function(function).diagnosed_share
    if any(not c.passed and "random" not in c.tags and (share < 1 or not c.diagnosis) for c in result.cases):
        assert result.score < result.max_score
        return
    assert full_marks(ctx, functions, notebook, (function,))[function] == {False}


@pytest.mark.slow  # 140 whole notebooks judged: the heaviest part of the fairness check
@pytest.mark.parametrize("student,notebook", [(s, n) for s in ("ada_complete", "carla_buggy") for n in NOTEBOOKS]
                         + [("eve_loops", "01_rotations")])
def test_shipped_examples_get_the_same_verdicts_for_every_id(ctx, layout, student, notebook):
    verdicts = full_marks(ctx, functions_of(layout, student, notebook), notebook)
    unfair = {name: v for name, v in verdicts.items() if len(v) > 1}
    assert not unfair, f"{student}/{notebook}: verdicts depend on the student id: {unfair}"
    if student == "carla_buggy":  # eve's arcsin is within tolerance everywhere: she only loops
        assert any(v == {False} for v in verdicts.values())
    else:
        assert all(v == {True} for v in verdicts.values())


@pytest.mark.slow  # one id each where a fixed case fails (05's solvers: seconds a student), else 20 ids
@pytest.mark.parametrize("mistake,notebook,function,edit", MISTAKES, ids=[m[0] for m in MISTAKES])
def test_every_misconception_notebook_loses_points_for_every_id(ctx, layout, mistake, notebook, function, edit):
    loses_points_for_every_id(ctx, functions_of(layout, "ada_complete", notebook, edit), notebook, function)


@pytest.mark.slow  # seconds of computing: make test-fast leaves it out
@pytest.mark.parametrize("variant", BUGGY, ids=[v.name for v in BUGGY])
def test_real_buggy_implementations_lose_points_for_every_id(ctx, layout, variant: Variant):
    functions = functions_of(layout, "ada_complete", variant.notebook, variant.source)
    loses_points_for_every_id(ctx, functions, variant.notebook, variant.function)


@pytest.mark.slow  # seconds of computing: make test-fast leaves it out
@pytest.mark.parametrize("variant", CORRECT, ids=[v.name for v in CORRECT])
def test_correct_alternatives_keep_full_marks_for_every_id(ctx, layout, variant: Variant):
    functions = functions_of(layout, "ada_complete", variant.notebook, variant.source)
    assert full_marks(ctx, functions, variant.notebook, (variant.function,))[variant.function] == {True}


def same_verdicts(kernel, local) -> None:
    """A notebook judged in a kernel and the same functions judged in process: the same points and cases."""
    assert [f.name for f in kernel.functions] == [f.name for f in local]
    for a, b in zip(kernel.functions, local):
        assert a.score == b.score, a.name
        assert [(c.label, c.passed, c.diagnosis) for c in a.cases] == [(c.label, c.passed, c.diagnosis) for c in b.cases]


@pytest.mark.slow  # needs the examples graded in kernels (shared with the other integration tests)
@pytest.mark.xdist_group("examples")  # beside the other readers of graded_examples (test_grade_examples)
@pytest.mark.parametrize("student", ["ada_complete", "carla_buggy"])
def test_judging_in_process_equals_the_examples_kernel_run(layout, course, sandbox, graded_examples, student):
    ctx = GradingContext(course, GradingOptions(layout, sandbox, seed=EXAMPLES_SEED))
    for kernel in read_result(graded_examples / student / "result.json").notebooks:
        same_verdicts(kernel, grade_in_process(ctx, student, functions_of(layout, student, kernel.name), kernel.name))


@pytest.mark.slow  # needs the mistake notebooks graded in kernels, one per notebook (``helpers.kernel_mistakes``)
@pytest.mark.xdist_group("mistakes")  # in test_diagnose's process: the other runs the rest while they are made
@pytest.mark.parametrize("mistake,notebook,function,edit", kernel_mistakes(), ids=[m[0] for m in kernel_mistakes()])
def test_judging_in_process_equals_the_mistakes_kernel_run(layout, course, sandbox, graded_mistakes,
                                                          graded_mistakes_in_process, mistake, notebook, function, edit):
    """Both ways of judging in process, the functions called here and the in-process runner that test_diagnose
    reads, give the kernel's verdicts: on every function of every notebook (each with one mistake put in)."""
    ctx = GradingContext(course, GradingOptions(layout, sandbox, seed=MISTAKES_SEED))
    (kernel,) = read_result(graded_mistakes / mistake / "result.json").notebooks
    same_verdicts(kernel, grade_in_process(ctx, mistake, functions_of(layout, "ada_complete", notebook, edit), notebook))
    (runner,) = read_result(graded_mistakes_in_process / mistake / "result.json").notebooks
    same_verdicts(kernel, runner.functions)


@pytest.mark.parametrize("variant", [v for v in BUGGY if v.diagnosis], ids=[v.name for v in BUGGY if v.diagnosis])
def test_mistakes_found_in_real_code_are_named(ctx, layout, variant: Variant):
    """The detector names the mistake, with its hint, on the cases it fails, and names nothing else."""
    functions = functions_of(layout, "ada_complete", variant.notebook, variant.source)
    result = grade_in_process(ctx, "student-03", functions, variant.notebook, (variant.function,))[0]
    failed = [c for c in result.cases if not c.passed]
    assert failed and any(c.diagnosis == variant.diagnosis for c in failed)
    assert {c.diagnosis for c in failed} - {"", variant.diagnosis} == set(), {c.diagnosis for c in failed}
    assert all(c.hint == HINTS[c.diagnosis] for c in failed if c.diagnosis)


def test_the_one_id_shortcut_still_fails_code_that_keeps_its_points(ctx, layout):
    """``loses_points_for_every_id`` fails the master's function (no fixed case fails, nor any random one): the
    shortcut decides only how many ids show a loss, not whether there is one."""
    with pytest.raises(AssertionError):
        loses_points_for_every_id(ctx, functions_of(layout, "ada_complete", "01_rotations"), "01_rotations", "skew")
