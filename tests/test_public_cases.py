"""Public cases with teeth: what a student's `kinegrade check` runs catches every bug the kit knows that the grade
takes points for (the named misconceptions of every notebook, the real bugs of tests/real_bugs.py and the real BVH
bugs of tests/bvh_real_bugs.py: test_fairness and test_bvh_families show the grade fails each), so that check
predicts the grade; the
notebooks' own self-checks catch the wrong-way chain; and the quaternion cases stay where the libraries
students read agree (no norm below their zero tests but zero itself).

Judged in this process on the public cases only, as `kinegrade check` judges them (the edits are the kit's
own, trusted code); one test runs `kinegrade check` itself on the wrong-way chain.
"""
from __future__ import annotations

import numpy as np
import pytest
from bvh_real_bugs import BUGS
from real_bugs import BUGGY, CORRECT, Variant
from test_diagnose import MISTAKES
from test_fairness import functions_of

from grader.cli import main
from grader.course import families
from grader.course.cases import generate_cases
from grader.course.protocol import CaseContext
from grader.grade import GradingContext, GradingOptions, grade_in_process
from grader.judge.compare import judge
from grader.notebooks import read_notebook

NOTEBOOKS = ("01_rotations", "02_quaternions", "03_forward_kinematics")
#: Mistakes only hidden cases may catch, with the reason none of the public ones can show it.
HIDDEN_ONLY: dict[str, str] = {}

def _later_slow(name: str, notebook: str, *values: object) -> object:
    """A case of notebook 04 or 05 is slow (05's solvers run on their public targets): the fast tier keeps 01-03's."""
    return pytest.param(*values, id=name, marks=() if notebook in NOTEBOOKS else pytest.mark.slow)


PLANTED = [_later_slow(m[0], m[1], *m) for m in MISTAKES]
REAL = [_later_slow(v.name, v.notebook, v) for v in BUGGY]
BVH_REAL = [_later_slow(f"{family}: {what} ({function})", "04_character_animation", function, what, cell)
            for family, rows in BUGS.items() for function, what, cell in rows]


@pytest.fixture(scope="module")
def public(layout, sandbox, course) -> GradingContext:
    return GradingContext(course, GradingOptions(layout, sandbox, seed="public-cases", public_only=True))


def _public_score(ctx: GradingContext, functions: dict, notebook: str, function: str) -> tuple[float, float]:
    (result,) = grade_in_process(ctx, "public", functions, notebook, (function,))
    assert all(c.public for c in result.cases)
    return result.score, result.max_score


@pytest.mark.parametrize("mistake,notebook,function,edit", PLANTED)
def test_every_named_mistake_fails_a_public_case(public, layout, mistake, notebook, function, edit):
    score, top = _public_score(public, functions_of(layout, "ada_complete", notebook, edit), notebook, function)
    assert score < top or mistake in HIDDEN_ONLY, f"{mistake}: {function} passes every public case"


@pytest.mark.parametrize("variant", REAL)
def test_every_real_bug_fails_a_public_case(public, layout, variant: Variant):
    functions = functions_of(layout, "ada_complete", variant.notebook, variant.source)
    score, top = _public_score(public, functions, variant.notebook, variant.function)
    assert score < top, f"{variant.name}: passes every public case of {variant.function}"


@pytest.mark.parametrize("function,what,cell", BVH_REAL)
def test_every_real_bvh_bug_fails_a_public_case(public, layout, function, what, cell):
    notebook = "04_character_animation"
    score, top = _public_score(public, functions_of(layout, "ada_complete", notebook, cell), notebook, function)
    assert score < top, f"{what}: passes every public case of {function}: add a public case of the kind it fails"


@pytest.mark.parametrize("notebook", [_later_slow(n, n, n) for n in (*NOTEBOOKS, "04_character_animation",
                                                                      "05_inverse_kinematics")])
def test_the_master_passes_every_public_case(public, layout, notebook):
    functions = functions_of(layout, "ada_complete", notebook)
    for result in grade_in_process(public, "public", functions, notebook):
        assert result.score == result.max_score and len(result.cases) >= 2, result.name


def _self_check(layout, notebook: str, cell_id: str, namespace: dict) -> None:
    source = next(c.source for c in read_notebook(layout.solution(notebook)).cells if c.get("id") == cell_id)
    exec(compile(source, f"{notebook} {cell_id}", "exec"), namespace)


def test_the_notebooks_self_check_fails_the_wrong_way_chain(layout):
    right = functions_of(layout, "ada_complete", "03_forward_kinematics")
    _self_check(layout, "03_forward_kinematics", "chain-check", right)
    wrong = next(v for v in BUGGY if v.name == "fk_chain composed the wrong way")
    namespace = functions_of(layout, "ada_complete", "03_forward_kinematics", wrong.source)
    with pytest.raises(AssertionError, match="fk_chain"):
        _self_check(layout, "03_forward_kinematics", "chain-check", namespace)


@pytest.mark.slow  # a kernel runs the notebook
def test_kinegrade_check_fails_the_wrong_way_chain(tmp_path, layout, capsys):
    nb = read_notebook(layout.examples / "ada_complete" / "03_forward_kinematics.ipynb")
    cell = next(c for c in nb.cells if c.cell_type == "code" and "Q = Q @ rotations[i]" in c.source)
    cell.source = cell.source.replace("Q = Q @ rotations[i]", "Q = rotations[i] @ Q")
    path = tmp_path / "03_forward_kinematics.ipynb"
    path.write_text(__import__("nbformat").writes(nb))
    (tmp_path / "data").symlink_to(layout.data)
    assert main(["check", str(path), "--strict"]) == 1
    out = capsys.readouterr().out
    assert "fk_chain" in out and "FAIL" in out


def _quaternions(value) -> list[np.ndarray]:
    a = np.asarray(value, dtype=float) if not isinstance(value, (str, dict)) else np.zeros(0)
    return [a] if a.shape == (4,) else []


def test_no_quaternion_case_sits_below_the_libraries_zero_tests(robots, generators):
    """Every quaternion a notebook 02 case passes is zero or has a norm of at least 1e-7 (transforms3d's and
    transformations' zero tests end near 1.5e-8 and 3e-8): correct library code cannot lose points there."""
    ctx = CaseContext(robots)
    seen = set()
    for function in ("quat_mul", "quat_left_matrix", "quat_right_matrix", "quat_conj", "quat_norm", "quat_inv",
                     "quat_normalize", "quat_to_axis_angle", "quat_rotate", "quat_to_matrix", "quat_slerp"):
        for seed in range(3):
            for case in generate_cases(generators[function], 30, np.random.default_rng(seed), ctx):
                for q in (q for a in case.args for q in _quaternions(a)):
                    norm = float(np.linalg.norm(q))
                    assert norm == 0.0 or norm >= families.ZERO_NORM, (function, case.label, norm)
                    seen.add(round(norm, 12))
    assert min(n for n in seen if n > 0) == pytest.approx(min(families.QUATERNION_SCALES))


# --- what the new and moved families are for -------------------------------------------------------------

def _variant(layout, name: str) -> dict:
    variant = next(v for v in BUGGY + CORRECT if v.name == name)
    return functions_of(layout, "ada_complete", variant.notebook, variant.source)


@pytest.fixture(scope="module")
def quaternions(layout, course, rubrics, robots):
    """fails(functions, function, rows): labels of the hidden fixed cases of a notebook 02 function that
    ``functions`` fails, among those ``rows`` selects; the master's answers are expected."""
    module, master = course.module("02_quaternions"), functions_of(layout, "ada_complete", "02_quaternions")

    def fails(functions: dict, function: str, rows) -> list[str]:
        rubric = next(f for f in rubrics["02_quaternions"].functions if f.name == function)
        cases = [c for c in generate_cases(module.cases[function], 0, np.random.default_rng(0), CaseContext(robots))
                 if not c.public and rows(c)]
        return [c.label for c in cases if not judge(c, master[function](*c.args), functions[function](*c.args),
                                                    rubric, module.comparators).passed]
    return fails


def _near(case) -> bool:
    return case.label.startswith("nearly the same rotation")


def test_the_near_equal_slerp_family_kills_a_lerp_no_other_fixed_hidden_case_kills(layout, quaternions):
    holden = _variant(layout, "slerp as a lerp not normalized above 0.99")
    assert quaternions(holden, "quat_slerp", _near)
    assert not quaternions(holden, "quat_slerp", lambda c: not _near(c)), "another fixed hidden case kills it"
    # an nlerp above 0.9995, normalized (pyquaternion's), stays within the per-entry tolerance everywhere
    assert not quaternions(_variant(layout, "nlerp above 0.9995"), "quat_slerp", lambda c: True)


def test_the_tiny_norm_family_kills_a_coarse_zero_test_and_spares_the_libraries_zero_tests(layout, quaternions):
    def tiny(case) -> bool:
        return "tiny norm" in case.label
    coarse = _variant(layout, "zero test at |q| < 1e-3")
    assert quaternions(coarse, "quat_to_matrix", tiny)
    assert not quaternions(coarse, "quat_to_matrix", lambda c: not tiny(c)), "another fixed hidden case kills it"
    for name in ("tf quaternion_matrix (zero test 4 eps)", "transforms3d quat2mat (zero test eps)"):
        assert not quaternions(_variant(layout, name), "quat_to_matrix", lambda c: True), name
