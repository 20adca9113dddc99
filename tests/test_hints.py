"""The classic single mistakes of notebooks 01-03 get their hint on the public cases, so that `kinegrade check`
names them: each wrong answer below is diagnosed with its mistake on some public case it fails, and with
no other mistake on any. Judged in this process with the course modules' detectors and the masters' answers."""
from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from grader.course.cases import generate_cases
from grader.course.misconceptions import HINTS, quat_reversed
from grader.course.protocol import CaseContext
from grader.judge.compare import judge
from grader.judge.diagnose import diagnose
from grader.judge.mutants import mutants_of
from grader.judge.references import trusted_namespace
from grader.model.cases import Case
from grader.notebooks import read_notebook
from grader.rubric import FunctionRubric


def _transposed_points(T, points):
    T = np.asarray(T, dtype=float)
    return np.asarray(points, dtype=float) @ T[:3, :3] + T[:3, 3]


def _inverse_keeping_t(T):
    T = np.asarray(T, dtype=float)
    out = np.eye(4)
    out[:3, :3], out[:3, 3] = T[:3, :3].T, -T[:3, 3]
    return out


def _left_as_right(q):
    w, x, y, z = np.asarray(q, dtype=float)
    return np.array([[w, -x, -y, -z], [x, w, z, -y], [y, -z, w, x], [z, y, -x, w]])


def _rows_of(R):
    R = np.asarray(R, dtype=float)
    return np.concatenate([R[0], R[1]])


def _rotate_back(p, alpha):
    z = complex(p[0], p[1]) * np.exp(-1j * alpha)
    return np.array([z.real, z.imag])


#: (notebook, function, the mistake, a wrong implementation making it)
WRONG: list[tuple[str, str, str, Callable[..., Any]]] = [
    ("01_rotations", "skew", "transposed", lambda v: -np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])),
    ("01_rotations", "matrix_to_sixd", "transposed", _rows_of),
    ("01_rotations", "shear_matrix", "transposed",
     lambda hxy=0.0, hxz=0.0, hyx=0.0, hyz=0.0, hzx=0.0, hzy=0.0: np.array([[1, hxy, hxz], [hyx, 1, hyz], [hzx, hzy, 1.0]])),
    ("02_quaternions", "complex_rotate", "negative_angle", _rotate_back),
    ("02_quaternions", "quat_left_matrix", "left_right_swapped", _left_as_right),
    ("03_forward_kinematics", "invert_transform", "inverse_translation", _inverse_keeping_t),
    ("03_forward_kinematics", "transform_points", "transposed", _transposed_points),
    ("03_forward_kinematics", "local_to_global", "transposed",
     lambda R, t, p: np.asarray(p, dtype=float) @ np.asarray(R) + np.asarray(t)),
    ("03_forward_kinematics", "global_to_local", "inverse_translation",
     lambda R, t, p: np.asarray(p, dtype=float) @ np.asarray(R) - np.asarray(t)),
]


@pytest.fixture(scope="module")
def masters(layout) -> dict[str, dict]:
    return {n: trusted_namespace(read_notebook(layout.solution(n)), n, f"kinegrade_hints_{n}")
            for n in ("01_rotations", "02_quaternions", "03_forward_kinematics")}


def _call(function: Callable[..., Any], case: Case) -> Any:
    return function(*case.args, **case.kwargs)


@pytest.mark.parametrize("notebook,function,mistake,wrong", WRONG, ids=[f"{w[1]}-{w[2]}" for w in WRONG])
def test_the_classic_mistake_is_named_on_a_public_case(course, rubrics, robots, masters, notebook, function, mistake,
                                                       wrong):
    module = course.module(notebook)
    rubric = next(f for f in rubrics[notebook].functions if f.name == function)
    cases = generate_cases(module.cases[function], 0, np.random.default_rng(0), CaseContext(robots), public_only=True)
    right = masters[notebook][function]
    named = []
    for case in cases:
        expected = _call(right, case)
        received = _call(wrong, case)
        if judge(case, expected, received, rubric, module.comparators).passed:
            continue  # right by chance here (the identity is its own transpose): only failed cases are diagnosed
        found = diagnose(module, rubric, case, expected, received)
        named.append(found[0] if found else None)
    assert mistake in named, named
    assert set(named) <= {mistake, None}, named
    assert module.hints[mistake] == HINTS[mistake]


def test_a_reversed_quaternion_is_named_and_the_right_order_is_not():
    rubric = FunctionRubric("wxyz_to_xyzw", 4, "array")
    q = np.array([[0.9, 0.1, -0.3, 0.2], [0.5, 0.5, -0.5, 0.5]])
    case, right = Case("two quaternions", (q,)), np.roll(q, -1, axis=-1)
    assert quat_reversed(rubric, case, right, q[..., ::-1]) == "quat_reversed"
    assert quat_reversed(rubric, case, right, right) is None
    assert quat_reversed(rubric, Case("a list", (q[0].tolist(),)), right[0], q[0][::-1]) == "quat_reversed"
    # where reversing gives the right answer by chance, it explains nothing
    palindrome = np.array([0.5, 0.5, 0.5, 0.5])
    assert quat_reversed(rubric, Case("symmetric", (palindrome,)), palindrome, palindrome) is None
    assert quat_reversed(rubric, Case("not a quaternion", ("text",)), right, right) is None


#: The mutation audit's mutants that are a named classic mistake: (notebook, function, the mutant's change, the
#: mistakes it may be named; a change made at two places may be either).
NAMED_MUTANTS = [
    ("02_quaternions", "quat_mul", "np.cross(v1, v2) -> np.cross(v2, v1)", {"order_reversed"}),
    ("03_forward_kinematics", "fk_chain", "Q @ rotations[i] -> rotations[i] @ Q", {"fk_order"}),
    ("03_forward_kinematics", "invert_transform", "R.T -> R", {"transposed", "inverse_translation"}),
    ("03_forward_kinematics", "transform_points", "T[:3, :3].T -> T[:3, :3]", {"transposed"}),
    ("03_forward_kinematics", "local_to_global", "np.asarray(R, dtype=float).T -> np.asarray(R, dtype=float)",
     {"transposed"}),
]


@pytest.mark.parametrize("notebook,function,change,mistakes", NAMED_MUTANTS, ids=[m[1] for m in NAMED_MUTANTS])
def test_the_audits_named_mutants_get_their_hint_on_the_public_cases(course, rubrics, robots, masters, layout, notebook,
                                                                     function, change, mistakes):
    source = next(c.source for c in read_notebook(layout.solution(notebook)).cells
                  if c.cell_type == "code" and f"def {function}(" in c.source)
    mutants = [m for m in mutants_of(source, function) if m.change == change]
    assert mutants, f"the audit no longer makes {change!r}"
    module = course.module(notebook)
    rubric = next(f for f in rubrics[notebook].functions if f.name == function)
    cases = generate_cases(module.cases[function], 0, np.random.default_rng(0), CaseContext(robots), public_only=True)
    for mutant in mutants:
        space = dict(masters[notebook])
        exec(compile(mutant.source, f"<mutant {mutant.index}>", "exec"), space)
        named = set()
        for case in cases:
            expected, received = _call(masters[notebook][function], case), _call(space[function], case)
            if not judge(case, expected, received, rubric, module.comparators).passed:
                found = diagnose(module, rubric, case, expected, received)
                named.add(found[0] if found else None)
        assert named & mistakes, (mutant.change, named)
