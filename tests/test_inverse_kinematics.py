"""05_inverse_kinematics: the course module's property comparisons and Pinocchio oracle, checked against
Pinocchio and finite differences (not against the master); the master passes every case over several seeds;
the classic IK mistakes (master notebooks with one mistake put in) lose points.
"""
from __future__ import annotations

from typing import Any

import nbformat
import numpy as np
import pinocchio as pin
import pytest
from helpers import scaled
from hypothesis import given
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from grader.course import inverse_kinematics as ik
from grader.course.cases import generate_cases
from grader.course.character_animation import random_skeleton
from grader.course.protocol import CaseContext
from grader.course.registry import CourseNotebook
from grader.judge.compare import judge
from grader.kinematics.robots import RobotLibrary
from grader.layout import Layout
from grader.model.cases import Case
from grader.model.values import Raised
from grader.rubric import FunctionRubric

NOTEBOOK = "05_inverse_kinematics"
SEEDS = (1, 2, 3)


@pytest.fixture(scope="module")
def notebook(course) -> CourseNotebook:
    return course.notebook(NOTEBOOK)


@pytest.fixture(scope="module")
def ctx() -> CaseContext:
    return CaseContext(RobotLibrary())


@pytest.fixture(scope="module")
def cases(notebook, ctx) -> dict[str, list[Case]]:
    """Every function's cases for seed 0: its fixed rows (the same for every seed) and its random ones."""
    return {f.name: generate_cases(notebook.module.cases[f.name], f.hidden, np.random.default_rng(0), ctx)
            for f in notebook.rubric.functions}


def master_namespace(layout: Layout, edits: tuple[tuple[str, str], ...] = ()) -> dict[str, Any]:
    """The master's definitions (its cells that define functions), with each (old, new) edit made once."""
    nb = nbformat.read(layout.solution(NOTEBOOK), as_version=4)
    source = "\n\n".join(c.source for c in nb.cells if c.cell_type == "code" and ("def " in c.source or "import" in c.source))
    for old, new in edits:
        assert source.count(old) == 1, f"the edit's text is not once in the master: {old!r}"
        source = source.replace(old, new)
    namespace: dict[str, Any] = {}
    exec(compile(source, NOTEBOOK, "exec"), namespace)  # the master is trusted code
    return namespace


def _answer(function: Any, case: Case) -> Any:
    try:
        with np.errstate(all="ignore"):
            return function(*case.args, **case.kwargs)
    except Exception as exc:  # a mutant's crash is a failed case, as in the kernel
        return Raised(type(exc).__name__, str(exc), value_error=isinstance(exc, ValueError))


def failed_cases(notebook: CourseNotebook, ctx: CaseContext, namespace: dict[str, Any], function: str,
                 cases: list[Case], first: bool = False) -> list[str]:
    """The labels of the cases of ``function`` that ``namespace``'s version fails (only the first one when
    ``first``), judged by the rubric's comparison with the expected values of the rubric's oracle or, for the
    master's, the course module's independent answers: never the master's own."""
    rubric = next(f for f in notebook.rubric.functions if f.name == function)
    expected_of = notebook.module.oracles[rubric.oracle].expected if rubric.oracle != "reference" \
        else notebook.module.independent[function]
    failed = []
    for case in cases:
        if not judge(case, expected_of(case, ctx), _answer(namespace[function], case), rubric,
                     notebook.module.comparators).passed:
            failed.append(case.label)
            if first:
                break
    return failed


# --- the oracle and the comparisons' FK, against Pinocchio and finite differences ------------------------

def _pinocchio_positions(skeleton: dict, pose: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """Joint positions (M, 3) of a local pose by Pinocchio: a spherical joint per joint, scipy's quaternions."""
    model = pin.Model()
    for j, (parent, t) in enumerate(zip(skeleton["parents"], pose[0])):
        model.addJoint(parent + 1, pin.JointModelSpherical(), pin.SE3(np.eye(3), np.asarray(t, dtype=float)), f"j{j}")
    data = model.createData()
    q = Rotation.from_quat(np.roll(pose[1], -1, axis=-1)).as_quat().ravel()   # scipy normalises, [x, y, z, w]
    pin.forwardKinematics(model, data, q)
    return np.array([data.oMi[j + 1].translation for j in range(len(skeleton["parents"]))])


@given(seed=st.integers(0, 2**32 - 1), joints=st.integers(2, 14))
@scaled(40)
def test_the_comparisons_fk_agrees_with_pinocchio(seed, joints):
    rng = np.random.default_rng(seed)
    skeleton = random_skeleton(rng, joints, end_sites=int(rng.integers(1, 3)))
    pose = ik.random_pose(rng, skeleton)
    assert np.allclose(ik.fk_local(skeleton["parents"], *pose)[0], _pinocchio_positions(skeleton, pose), atol=1e-12)


@given(seed=st.integers(0, 2**32 - 1), joints=st.integers(3, 14), straight=st.booleans())
@scaled(40)
def test_the_pinocchio_jacobian_is_the_finite_difference_one(seed, joints, straight):
    """The oracle of end_jacobian (Pinocchio's joint Jacobian, turned to world-frame columns) equals central
    differences of turning each joint's subtree about the world's axes, on unseen skeletons and straight chains."""
    rng = np.random.default_rng(seed)
    skeleton = random_skeleton(rng, joints, chain=True)
    chain = ik.chain_of(skeleton, len(skeleton["names"]) - 1, int(rng.integers(2, joints + 1)))
    pose = ik.random_pose(rng, skeleton)
    if straight:
        pose = ik.straight_chain(pose, chain, ik.geo.random_unit(rng))
    J = ik.pinocchio_jacobian(skeleton, pose, chain)
    assert J.shape == (3, 3 * (len(chain) - 1))
    assert np.allclose(J, ik.finite_difference_jacobian(skeleton, pose, chain), atol=1e-8)


def test_the_pinocchio_jacobian_is_not_the_local_frame_one():
    """The oracle tells the world-frame columns from the local-axis ones (the classic mistake) on the arm."""
    pose = ik.arm_pose()
    J = ik.pinocchio_jacobian(ik.ARM, pose, ik.ARM_CHAIN)
    positions, orientations = ik.fk_local(ik.ARM["parents"], *pose)
    r = positions[4] - positions[1]
    assert np.allclose(J[:, :3], -np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]]), atol=1e-12)
    local = J[:, :3] @ ik.geo.quat_to_matrix(orientations[1])
    assert not np.allclose(local, J[:, :3], atol=1e-3)


@given(seed=st.integers(0, 2**32 - 1), bones=st.integers(1, 5), distance=st.floats(0.0, 3.0))
@scaled(60)
def test_no_pose_comes_nearer_than_the_reach_bound_and_the_bound_is_attained(seed, bones, distance):
    """reach_bound is the distance from a target to the annulus a chain of ball joints reaches: random
    configurations never beat it, and the nearest point of the annulus on the ray to the target is reached
    by a configuration (found by the two-bone construction for each pair, here checked by sampling)."""
    rng = np.random.default_rng(seed)
    lengths = rng.uniform(0.05, 1.0, size=bones)
    if rng.random() < 0.3:
        lengths[0] = lengths.sum() * 1.5   # one bone longer than the others together: a hole in the middle
    bound = ik.reach_bound(distance, lengths)
    target = np.array([distance, 0.0, 0.0])
    directions = Rotation.random(400 * bones, random_state=seed % 2**32).apply([1.0, 0.0, 0.0]).reshape(400, bones, 3)
    ends = np.einsum("b,nbi->ni", lengths, directions)
    assert np.linalg.norm(ends - target, axis=1).min() >= bound - 1e-12
    total, nearest = lengths.sum(), max(0.0, 2 * lengths.max() - lengths.sum())
    reachable = min(max(distance, nearest), total)
    assert bound == pytest.approx(abs(distance - reachable), abs=1e-12)


# --- the properties judge what a pose does ---------------------------------------------------------

def _rubric(compare: str, tol: float = 0.01) -> FunctionRubric:
    return FunctionRubric("ccd_ik", 1.0, compare, tol=tol)


def _ik_case(target: Any, pose: tuple[np.ndarray, np.ndarray] | None = None) -> Case:
    return Case("the arm", (ik.ARM, pose or ik.arm_pose(), ik.ARM_CHAIN, np.asarray(target, dtype=float)))


def test_an_ik_pose_is_judged_by_where_fk_puts_the_end_not_by_one_pose():
    """Two different right answers (elbow up, elbow down by the two-bone construction) both pass; the pose
    given back unchanged fails with the distance; a NaN fails with what is wrong."""
    pose = ik.arm_pose()
    case = _ik_case([0.55, 1.45, 0.2])
    parents = ik.ARM["parents"]
    positions, orientations = ik.fk_local(parents, *pose)
    answers = []
    for pole in ([0.0, 0.0, 1.0], [0.0, 0.0, -1.0]):   # the elbow above or below: two IK answers
        a, b, c = positions[1], positions[2], positions[4]
        d = case.args[3] - a
        l1, l2 = np.linalg.norm(b - a), np.linalg.norm(c - b)
        u = d / np.linalg.norm(d)
        side = np.cross(u, np.cross(np.asarray(pole), u))
        side /= np.linalg.norm(side)
        cos_a = (l1**2 + np.linalg.norm(d)**2 - l2**2) / (2 * l1 * np.linalg.norm(d))
        b_new = a + l1 * (cos_a * u + np.sqrt(1 - cos_a**2) * side)
        rotations = pose[1].copy()
        rotations = ik.turn_world(parents, rotations, orientations, 1,
                                  _shortest(b - a, b_new - a))
        positions2, orientations2 = ik.fk_local(parents, pose[0], rotations)
        rotations = ik.turn_world(parents, rotations, orientations2, 2,
                                  _shortest(positions2[4] - positions2[2], case.args[3] - positions2[2]))
        answers.append(rotations)
    assert not np.allclose(answers[0], answers[1], atol=1e-3)
    for rotations in answers:
        assert judge(case, rotations, rotations, _rubric("ik_pose", 1e-9), ik.NOTEBOOK.comparators).passed
    stay = judge(case, pose[1], pose[1], _rubric("ik_pose"), ik.NOTEBOOK.comparators)
    assert not stay.passed and "m from the target" in stay.message
    nan = pose[1].copy()
    nan[2] = np.nan
    assert "NaN" in judge(case, pose[1], nan, _rubric("ik_pose"), ik.NOTEBOOK.comparators).message


def _shortest(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The shortest rotation (w, x, y, z) taking direction u to v, by scipy."""
    axis = np.cross(u, v)
    angle = np.arctan2(np.linalg.norm(axis), u @ v)
    xyzw = Rotation.from_rotvec(axis / np.linalg.norm(axis) * angle).as_quat()
    return np.roll(xyzw, 1)


def test_a_turned_joint_off_the_chain_and_a_non_unit_quaternion_fail():
    pose = ik.arm_pose()
    case = _ik_case(ik.fk_local(ik.ARM["parents"], *pose)[0][4])   # the target where the end already is
    comparators = ik.NOTEBOOK.comparators
    assert judge(case, pose[1], pose[1], _rubric("ik_pose"), comparators).passed
    off = pose[1].copy()
    off[5] = [np.cos(0.1), np.sin(0.1), 0.0, 0.0]
    verdict = judge(case, pose[1], off, _rubric("ik_pose"), comparators)
    assert not verdict.passed and "joint 5 (hip) is off the chain" in verdict.message
    assert judge(case, pose[1], -pose[1], _rubric("ik_pose"), comparators).passed   # q and -q: the same pose
    scaled_q = pose[1] * 1.01
    assert "unit quaternions" in judge(case, pose[1], scaled_q, _rubric("ik_pose"), comparators).message


def test_unreachable_targets_are_judged_against_the_nearest_reachable_point():
    pose = ik.arm_pose()
    positions = ik.fk_local(ik.ARM["parents"], *pose)[0]
    total = ik.bone_lengths(pose[0], ik.ARM_CHAIN).sum()
    direction = np.array([0.0, 0.0, 1.0])
    far = positions[1] + 2 * total * direction
    straight = ik.straight_chain(pose, ik.ARM_CHAIN, np.array([1.0, 0.0, 0.0]))
    # the straight chain pointed at the target by turning the shoulder: as near as the chain comes
    _, orientations = ik.fk_local(ik.ARM["parents"], *straight)
    axis = ik.fk_local(ik.ARM["parents"], *straight)[0][4] - positions[1]
    pointed = ik.turn_world(ik.ARM["parents"], straight[1], orientations, 1, _shortest(axis, direction))
    case = Case("far", (ik.ARM, straight, ik.ARM_CHAIN, far))
    assert judge(case, pointed, pointed, _rubric("ik_pose", 1e-9), ik.NOTEBOOK.comparators).passed
    verdict = judge(case, pointed, straight[1], _rubric("ik_pose"), ik.NOTEBOOK.comparators)
    assert not verdict.passed and "further from the target than the chain can come" in verdict.message


# --- the master passes; the classic mistakes lose points --------------------------------------------

@pytest.mark.slow
def test_the_master_passes_every_case(layout, notebook, ctx, cases):
    master = master_namespace(layout)
    for function in (f.name for f in notebook.rubric.functions):
        assert failed_cases(notebook, ctx, master, function, cases[function]) == [], function


@pytest.mark.slow
@pytest.mark.parametrize("seed", SEEDS)
def test_the_master_passes_the_random_rows_of_other_seeds(layout, notebook, ctx, seed):
    master = master_namespace(layout)
    for f in notebook.rubric.functions:
        generator = notebook.module.cases[f.name]
        assert generator.random is not None
        rows = generator.random(np.random.default_rng(100 + seed), f.hidden, ctx)
        drawn = [Case(row.label, row.args, dict(row.kwargs), row.public, row.tags) for row in rows]
        assert drawn and failed_cases(notebook, ctx, master, f.name, drawn) == [], f.name


#: (mistake, function, edits of the master): each is a classic IK mistake.
MISTAKES = [
    ("CCD turning about the chain's first joint instead of each joint's own position", "ccd_ik",
     (("q = _rotation_between(positions[chain[-1]] - positions[j], target - positions[j])",
       "q = _rotation_between(positions[chain[-1]] - positions[chain[0]], target - positions[chain[0]])"),)),
    ("CCD with the cross product's sense reversed (acos without the sign)", "ccd_ik",
     (("return quat_from_rotvec(axis / s * np.arctan2(s, c))", "return quat_from_rotvec(-axis / s * np.arccos(c))"),)),
    ("CCD turning the end joint too (a joint off the path)", "ccd_ik",
     (("        for j in reversed(chain[:-1]):\n            # only joints below j",
       "        for j in reversed(chain):\n            # only joints below j"),
      ("            q = _rotation_between(positions[chain[-1]] - positions[j], target - positions[j])\n",
       "            q = _rotation_between(positions[chain[-1]] - positions[j], target - positions[j])\n"
       "            if j == chain[-1]:\n                q = quat_from_rotvec([0.0, 0.3, 0.0])\n"))),
    ("quaternions not renormalised after composing", "ccd_ik",
     (("    rotations[j] = turned / np.linalg.norm(turned)", "    rotations[j] = turned"),)),
    ("the Jacobian's columns about the joint's local axes", "end_jacobian",
     (("        blocks.append(-np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]]))",
       "        blocks.append(-np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])"
       " @ quat_to_matrix(fk_local(skeleton['parents'], *pose)[1][j]))"),)),
    ("damping omitted (a plain pseudo-inverse step)", "jacobian_ik",
     (("        step = J.T @ np.linalg.solve(J @ J.T + lam ** 2 * np.eye(3), error)",
       "        step = J.T @ np.linalg.solve(J @ J.T, error)\n        lam = 0.0"),)),
    ("two bones bent away from the pole", "two_bone_ik",
     (("    side = side / np.linalg.norm(side)", "    side = -side / np.linalg.norm(side)"),)),
    ("local translations not turned into the parent's frame", "global_to_local",
     (("translations[j] = quat_to_matrix(orientations[p]).T @ (positions[j] - positions[p])",
       "translations[j] = positions[j] - positions[p]"),)),
    ("the path through the root even below a common ancestor", "joint_path",
     (("    while len(up) > 1 and len(down) > 1 and up[-2] == down[-2]:",
       "    while False:"),)),
    ("the foot pinned where it is at each frame, not where it was at the first", "pin_foot",
     (("        pinned[f] = ccd_ik(skeleton, (translations[f], rotations[f]), chain, target)",
       "        target = fk_local(skeleton['parents'], translations[f], rotations[f])[0][chain[-1]]\n"
       "        pinned[f] = ccd_ik(skeleton, (translations[f], rotations[f]), chain, target)"),)),
    ("each pinned frame started from the answer of the frame before (CCD drifts, then jumps)", "pin_foot",
     (("        pinned[f] = ccd_ik(skeleton, (translations[f], rotations[f]), chain, target)",
       "        start = rotations[f].copy()\n"
       "        if f > frames[0]:\n"
       "            start[chain[:-1]] = pinned[f - 1][chain[:-1]]\n"
       "        pinned[f] = ccd_ik(skeleton, (translations[f], start), chain, target)"),)),
    ("each pinned frame solved from the rest pose (the leg jumps into the first)", "pin_foot",
     (("        pinned[f] = ccd_ik(skeleton, (translations[f], rotations[f]), chain, target)",
       "        start = rotations[f].copy()\n"
       "        start[chain[:-1]] = [1.0, 0.0, 0.0, 0.0]\n"
       "        pinned[f] = ccd_ik(skeleton, (translations[f], start), chain, target)"),)),
]


@pytest.mark.parametrize("mistake,function,edits", MISTAKES, ids=[m[0] for m in MISTAKES])
def test_a_classic_mistake_loses_points(layout, notebook, ctx, cases, mistake, function, edits):
    wrong = master_namespace(layout, edits)
    failed = failed_cases(notebook, ctx, wrong, function, cases[function], first=True)
    assert failed, f"{mistake}: no case of {function} fails"


def test_a_failed_ik_case_has_a_picture_of_the_chain_and_none_for_a_malformed_answer():
    import base64

    pose = ik.arm_pose()
    case = _ik_case([0.55, 1.45, 0.2])
    rubric = _rubric("ik_pose")
    png = ik.chain_picture(rubric, case, pose[1], pose[1])
    assert png is not None and base64.b64decode(png).startswith(b"\x89PNG")
    assert png == ik.chain_picture(rubric, case, pose[1], pose[1])   # deterministic
    assert ik.chain_picture(rubric, case, pose[1], np.zeros((3, 4))) is None
    assert ik.chain_picture(rubric, case, pose[1], Raised("ValueError", "no")) is None
    assert ik.chain_picture(rubric, case, pose[1], np.zeros_like(pose[1])) is None


#: Mistakes put into one notebook, each in another function, for the graded-in-a-kernel test.
KERNEL_MISTAKES = (MISTAKES[0][2] + MISTAKES[4][2] + MISTAKES[6][2])


def _notebook_with(layout: Layout, edits: tuple[tuple[str, str], ...]) -> str:
    nb = nbformat.read(layout.solution(NOTEBOOK), as_version=4)
    for old, new in edits:
        (cell,) = [c for c in nb.cells if c.cell_type == "code" and old in c.source]
        cell.source = cell.source.replace(old, new)
    return nbformat.writes(nb)


@pytest.mark.slow
@pytest.mark.sandbox
def test_the_master_and_a_notebook_of_mistakes_graded_in_sandboxed_kernels(tmp_path, layout, sandbox, course):
    """End to end through the kernel (the data codec of joint_path, the oracle, the comparisons on decoded
    values): the master gets full marks; CCD about the wrong pivot, the Jacobian in local axes and the two
    bones bent away from the pole lose points in exactly those functions, and in jacobian_ik, which calls
    end_jacobian, and pin_foot, which calls ccd_ik (a picture of the foot's path)."""
    from grader.batch import Submission, grade_batch
    from grader.grade import GradingContext, GradingOptions
    from grader.reports.store import read_result

    submissions = []
    notebooks = (("master", layout.solution(NOTEBOOK).read_text()), ("mistakes", _notebook_with(layout, KERNEL_MISTAKES)))
    for student, text in notebooks:
        (tmp_path / student).mkdir()
        (tmp_path / student / f"{NOTEBOOK}.ipynb").write_text(text)
        submissions.append(Submission(student, tmp_path / student, only=(NOTEBOOK,)))
    ctx = GradingContext(course, GradingOptions(layout, sandbox, seed="nb05-kernel"))
    grade_batch(ctx, submissions, tmp_path / "out", jobs=2)
    master, mistakes = (read_result(tmp_path / "out" / s / "result.json") for s in ("master", "mistakes"))
    assert master.score == master.max_score == 100
    lost = {f.name for f in mistakes.notebooks[0].functions if f.score < f.max_score}
    assert lost == {"ccd_ik", "end_jacobian", "jacobian_ik", "two_bone_ik", "pin_foot"}
    # the feedback shows a failed solver case as a picture: the chain before and after, the target
    page = (tmp_path / "out" / "mistakes" / "feedback.html").read_text()
    assert "<img alt='ccd_ik, " in page and "<img alt='jacobian_ik, " in page and "<img alt='pin_foot, " in page
    assert "<img" not in (tmp_path / "out" / "master" / "feedback.html").read_text()


#: The mistakes of MISTAKES a detector names, and the name.
DETECTED = {"CCD turning the end joint too (a joint off the path)": "ik_moved_off_chain",
            "quaternions not renormalised after composing": "ik_not_unit",
            "the Jacobian's columns about the joint's local axes": "ik_jacobian_local_axes",
            "two bones bent away from the pole": "ik_pole_side",
            "local translations not turned into the parent's frame": "ik_translation_world_frame",
            "the foot pinned where it is at each frame, not where it was at the first": "ik_pin_moving_target"}


def _expected(notebook: CourseNotebook, ctx: CaseContext, rubric: FunctionRubric, case: Case) -> Any:
    oracle = notebook.module.oracles[rubric.oracle].expected if rubric.oracle != "reference" \
        else notebook.module.independent[rubric.name]
    return oracle(case, ctx)


@pytest.mark.slow
@pytest.mark.parametrize("mistake", sorted(DETECTED))
def test_a_detector_names_its_mistake_and_nothing_on_the_right_answer(layout, notebook, ctx, cases, mistake):
    from grader.judge.diagnose import diagnose

    (function, edits), = [(m[1], m[2]) for m in MISTAKES if m[0] == mistake]
    rubric = next(f for f in notebook.rubric.functions if f.name == function)
    wrong, master = master_namespace(layout, edits), master_namespace(layout)
    named = set()
    for case in cases[function]:
        expected = _expected(notebook, ctx, rubric, case)
        right = diagnose(notebook.module, rubric, case, expected, _answer(master[function], case))
        assert right is None, f"{case.label}: {right} on the master's answer"
        answer = _answer(wrong[function], case)
        if not judge(case, expected, answer, rubric, notebook.module.comparators).passed:
            found = diagnose(notebook.module, rubric, case, expected, answer)
            named.add(found[0] if found else None)
    assert DETECTED[mistake] in named
    assert named <= {DETECTED[mistake], None}


@pytest.mark.slow
def test_the_audit_finds_no_gap_in_the_cases_of_the_closed_form_functions(layout, course):
    """``kinegrade audit``'s mutants of the master (a sample of 40 per function) that survive the hidden cases
    are all equivalent by the independent answers (scipy, a path by ancestor sets, Pinocchio's Jacobian)."""
    from grader.audit import audit
    from grader.engine.sandbox import Sandbox
    from grader.grade import DEFAULT_SEED, GradingContext, GradingOptions

    ctx = GradingContext(course, GradingOptions(layout, Sandbox.detect("none"), seed=DEFAULT_SEED, only=(NOTEBOOK,)))
    results = audit(ctx, only=("global_to_local", "local_to_channels", "joint_path", "two_bone_ik", "end_jacobian"),
                    sample=40)
    assert len(results) == 5 and all(r.outcomes for r in results)
    assert [(r.function, o.mutant.change) for r in results for o in r.gaps] == []


def test_a_failed_ik_case_shows_the_received_pose_and_no_expected_one():
    """The ik_* comparisons judge properties: their expected value is only a shape (ik_shape), never shown as
    if it were the answer; the built-in comparisons still show theirs."""
    from grader.judge.score import judge_cases
    from grader.reports.feedback import _case_blocks

    pose = ik.arm_pose()
    case = _ik_case([0.55, 1.45, 0.2])
    (judged,) = judge_cases(_rubric("ik_pose"), [case], [np.zeros((7, 4))], [pose[1]],
                            comparators=ik.NOTEBOOK.comparators)
    assert not judged.full.passed and judged.full.expected == "" and judged.full.received
    text = repr(_case_blocks(judged.full))
    assert "CodeBlock(caption='Received (yours)'" in text and "Compare(" not in text
    (array,) = judge_cases(FunctionRubric("f", 1.0, "array"), [Case("c", (1.0,))], [np.ones(2)], [np.zeros(2)])
    assert array.full.expected and "Compare(" in repr(_case_blocks(array.full))


# --- pin_foot: a foot pinned over frames of a clip ---------------------------------------------------

def _pinocchio_clip_positions(skeleton: dict, clip: tuple[np.ndarray, np.ndarray], joint: int) -> np.ndarray:
    """The positions (F, 3) of one joint over a clip's frames, by Pinocchio."""
    return np.array([_pinocchio_positions(skeleton, (t, r))[joint] for t, r in zip(*clip)])


def test_the_clips_legs_are_scipys_local_poses_and_pinocchio_puts_them_where_the_whole_skeleton_has_them(layout):
    """legs_clip (numpy, the course's reading for every case) gives the local poses of scipy's reading of
    notebook 04's answers, cut to the root and the legs; cutting moves no joint (Pinocchio FK of the legs and of
    the whole skeleton agree on every kept joint); quaternions keep to the side of the frame before's."""
    from grader.course.bvh_independent import _local_pose, read_bvh
    from grader.course.character_animation import rotation_angles

    for clip in ik.PIN_CLIPS:
        legs, translations, rotations = ik.legs_clip(layout.data, clip, 10, 30)
        whole, motion, _ = read_bvh((layout.data / "bvh" / f"{clip}.bvh").read_text())
        keep = [whole["names"].index(n) for n in legs["names"]]
        assert len(keep) == 11 and all(n == "RootJoint" or "Hip" in n or n[1:].startswith(("Knee", "Ankle", "Toe"))
                                       for n in legs["names"])
        T, R = _local_pose(whole, motion[10:40])
        assert np.allclose(translations, T[:, keep], atol=1e-12)
        assert rotation_angles(rotations, R[:, keep]).max() < 1e-7
        assert np.all(np.sum(rotations[1:] * rotations[:-1], axis=-1) >= 0)
        for f in (0, 29):
            want = _pinocchio_positions(whole, (T[f], R[f]))[keep]
            assert np.allclose(_pinocchio_positions(legs, (translations[f], rotations[f])), want, atol=1e-12)
            assert np.allclose(ik.fk_local(legs["parents"], translations[f], rotations[f])[0], want, atol=1e-12)


def test_the_stances_are_the_runs_of_frames_where_pinocchio_has_the_toe_slow(layout):
    """STANCES (the frames pin_foot's cases pin) are the runs where the toe moves slower than 0.5 m/s at 60 fps."""
    for (clip, side), stances in ik.STANCES.items():
        legs, translations, rotations = ik.legs_clip(layout.data, clip, 0, 10**6)
        path = _pinocchio_clip_positions(legs, (translations, rotations), legs["names"].index(f"{side}ToeJoint"))
        slow = np.linalg.norm(np.diff(path, axis=0), axis=-1) * 60 < 0.5
        for first, count in stances:
            last = first + count - 1
            assert slow[first:last].all() and (first == 0 or not slow[first - 1]), (clip, side, first)
            assert last == len(slow) or not slow[last], (clip, side, first)


def _pin_case(cases: dict[str, list[Case]], start: str) -> Case:
    return next(c for c in cases["pin_foot"] if c.label.startswith(start))


def _swivelled(case: Case, answer: np.ndarray, frame: int, angle: float) -> np.ndarray:
    """The answer with the chain turned on one frame about the line from its first joint to its end: the end stays."""
    skeleton, (translations, _), chain, _ = case.args
    out = answer.copy()
    positions, orientations = ik.fk_local(skeleton["parents"], translations[frame], out[frame])
    axis = positions[chain[-1]] - positions[chain[0]]
    out[frame] = ik.turn_world(skeleton["parents"], out[frame], orientations, chain[0],
                               ik._rotvec_quat(angle * axis / np.linalg.norm(axis)))
    return out


def test_a_pinned_clip_is_judged_by_contact_the_clip_kept_and_no_jump(layout, notebook, ctx, cases):
    """The master's answer passes, and so does another right one (the leg swivelled about the hip-foot line by
    0.2 rad); the clip given back fails by as far as Pinocchio has its foot slide; a frame not pinned or a joint
    off the chain turned, a quaternion off unit norm and a swivel of 0.6 rad in one frame (a jump) fail."""
    master = master_namespace(layout)
    rubric = next(f for f in notebook.rubric.functions if f.name == "pin_foot")
    case = _pin_case(cases, "walk60's legs, the left toe")
    skeleton, clip, chain, frames = case.args
    expected = _expected(notebook, ctx, rubric, case)

    def verdict(answer: np.ndarray):
        return judge(case, expected, answer, rubric, notebook.module.comparators)

    right = master["pin_foot"](*case.args)
    assert verdict(right).passed
    feet = _pinocchio_clip_positions(skeleton, (clip[0], right), chain[-1])[frames]
    assert np.linalg.norm(feet - _pinocchio_clip_positions(skeleton, clip, chain[-1])[frames[0]], axis=-1).max() < 0.01
    swivelled = _swivelled(case, right, frames[3], 0.2)
    assert not np.allclose(swivelled, right) and verdict(swivelled).passed
    slide = np.linalg.norm(_pinocchio_clip_positions(skeleton, clip, chain[-1])[frames]
                           - _pinocchio_clip_positions(skeleton, clip, chain[-1])[frames[0]], axis=-1).max()
    given_back = verdict(np.array(clip[1]))
    assert slide > 0.01 and not given_back.passed and given_back.error == pytest.approx(slide, abs=1e-9)
    assert "from where it is at the first pinned frame" in given_back.message
    for f, j, says in ((frames[0] - 1, chain[0], "is not pinned"), (frames[2], 0, "is off the chain"),
                       (frames[2], chain[-1], "is off the chain")):
        turned = right.copy()
        turned[f, j] = ik._mul(turned[f, j], ik._rotvec_quat(np.array([0.0, 0.01, 0.0])))
        assert says in verdict(turned).message
    scaled_up = right.copy()
    scaled_up[frames[1], chain[1]] *= 1.01
    assert "unit quaternions" in verdict(scaled_up).message
    jump = verdict(_swivelled(case, right, frames[3], 0.6))
    assert not jump.passed and jump.message.startswith("a jump: from frame") and jump.error > 0.25


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(20))
def test_the_master_and_a_pin_foot_on_jacobian_ik_pass_the_random_stances_of_any_seed(layout, notebook, ctx, seed):
    """Fairness: the master (CCD from each frame's own pose) and another right pin_foot (damped least squares)
    pass every stance drawn for 20 seeds, and the fixed rows (the Jacobian one on the first seed)."""
    master = master_namespace(layout)
    solved = "        pinned[f] = ccd_ik(skeleton, (translations[f], rotations[f]), chain, target)"
    other = master_namespace(layout, ((solved, solved.replace("ccd_ik", "jacobian_ik")),))
    drawn = generate_cases(notebook.module.cases["pin_foot"], 4, np.random.default_rng(1000 + seed), ctx)
    drawn = [c for c in drawn if "random" in c.tags or seed == 0]
    assert failed_cases(notebook, ctx, master, "pin_foot", drawn) == []
    assert failed_cases(notebook, ctx, other, "pin_foot", drawn) == []


def test_a_failed_pin_case_has_a_picture_of_the_foots_path_and_none_for_a_malformed_answer(cases):
    import base64

    case = _pin_case(cases, "walk60's legs, the left toe")
    rubric = FunctionRubric("pin_foot", 1.0, "ik_pinned", tol=0.01)
    clip = np.array(case.args[1][1])
    png = ik.pin_picture(rubric, case, clip, clip)
    assert png is not None and base64.b64decode(png).startswith(b"\x89PNG")
    assert png == ik.pin_picture(rubric, case, clip, clip)   # deterministic
    assert ik.pin_picture(rubric, case, clip, clip[:-1]) is None
    assert ik.pin_picture(rubric, case, clip, Raised("ValueError", "no")) is None
    assert ik.pin_picture(rubric, case, clip, np.zeros_like(clip)) is None


def test_pin_foots_cases_come_from_the_case_contexts_data_folder(tmp_path, notebook):
    """The generators read the clips from CaseContext.data (a student's copy has them beside the notebooks): a
    folder without them is a clear error naming it, and a copy of the clips gives the same cases."""
    import shutil

    from grader.errors import UsageError

    generator = notebook.module.cases["pin_foot"]
    with pytest.raises(UsageError, match=f"walk60.bvh.*{tmp_path}"):
        list(generator.fixed(np.random.default_rng(0), CaseContext(RobotLibrary(), tmp_path)))
    shutil.copytree(Layout.discover().data / "bvh", tmp_path / "bvh")
    copied = list(generator.fixed(np.random.default_rng(0), CaseContext(RobotLibrary(), tmp_path)))
    kit = list(generator.fixed(np.random.default_rng(0), CaseContext(RobotLibrary())))
    assert [r.label for r in copied] == [r.label for r in kit] and len(kit) >= 6
    assert all(np.array_equal(a.args[1][1], b.args[1][1]) for a, b in zip(copied, kit))


def _textbook_ccd(skeleton: dict, pose: tuple, chain: list[int], target: Any, iterations: int = 100) -> np.ndarray:
    """CCD as textbooks write it (no bend off a straight line, no early stop): each joint from the end's parent
    up turns the end toward the target by acos of the dot product about the cross product's axis."""
    parents = skeleton["parents"]
    translations, rotations = (np.array(x, dtype=float) for x in pose)
    for _ in range(iterations):
        for j in reversed(chain[:-1]):
            positions, orientations = ik.fk_local(parents, translations, rotations)
            u, v = positions[chain[-1]] - positions[j], np.asarray(target, dtype=float) - positions[j]
            axis = np.cross(u, v)
            if np.linalg.norm(axis) < 1e-12 or np.linalg.norm(u) < 1e-12 or np.linalg.norm(v) < 1e-12:
                continue
            angle = np.arccos(np.clip(u @ v / np.linalg.norm(u) / np.linalg.norm(v), -1.0, 1.0))
            rotations = ik.turn_world(parents, rotations, orientations, j, ik._rotvec_quat(angle * axis / np.linalg.norm(axis)))
            rotations[j] /= np.linalg.norm(rotations[j])
    return rotations


def _reach(case: Case) -> tuple[float, float]:
    """(the target's distance from the chain's first joint over the chain's length, :func:`ik.reach_bound` of it)."""
    skeleton, (translations, rotations), chain, target = case.args
    start = ik.fk_local(skeleton["parents"], translations, rotations)[0][chain[0]]
    distance, lengths = float(np.linalg.norm(np.asarray(target) - start)), ik.bone_lengths(translations, chain)
    return distance / float(np.sum(lengths)), ik.reach_bound(distance, lengths)


@pytest.mark.parametrize("function", ["ccd_ik", "jacobian_ik"])
def test_the_hidden_ik_rows_ask_every_kind_of_target_on_unseen_skeletons(cases, function):
    """Each kind of target, once at least, on skeletons that are not the notebook's arm: within reach, near the
    edge of reach (1% inside it, where DLS that never lowers its damping misses), beyond it, nearer than the inner
    bound, on a joint of the chain, on a straight chain's axis within and beyond reach and just off it."""
    hidden = [c for c in cases[function] if not c.public and "random" not in c.tags]
    assert hidden and all(c.args[0]["names"] != ik.ARM["names"] for c in hidden)
    kinds: dict[str, list[tuple[float, float]]] = {}
    for case in hidden:
        for tag in case.tags or ("reachable",):
            kinds.setdefault(tag, []).append(_reach(case))
    assert {"reachable", "boundary", "unreachable", "inner", "on_joint", "axis", "singular"} <= set(kinds)
    assert all(bound == 0 for _, bound in kinds["reachable"] + kinds["boundary"] + kinds["on_joint"])
    assert all(0.98 <= share <= 1.0 for share, _ in kinds["boundary"])
    assert all(bound > 0 for _, bound in kinds["unreachable"] + kinds["inner"])
    assert any(share > 1 for share, _ in kinds["unreachable"]) and all(share < 1 for share, _ in kinds["inner"])


def test_the_hidden_edge_row_fails_a_dls_that_never_lowers_its_damping(layout, notebook, ctx, cases):
    """1% inside full reach (not at it, where every solver spends its whole budget) a DLS whose damping is raised
    but never lowered again still misses by more than 1 cm, and the master does not: the row keeps the kill of the
    audit's damping mutants, which no other case fails."""
    edge = [c for c in cases["jacobian_ik"] if "boundary" in c.tags]
    never_lowered = master_namespace(layout, (("rotations, lam = trial, max(damping, lam / 2)",
                                               "rotations, lam = trial, max(damping, lam)"),))
    assert edge and failed_cases(notebook, ctx, never_lowered, "jacobian_ik", edge) == [c.label for c in edge]
    assert failed_cases(notebook, ctx, master_namespace(layout), "jacobian_ik", edge) == []


def test_a_textbook_ccd_passes_the_out_of_reach_two_bone_row():
    """The hidden row that kills a CCD that keeps bending a straight chain is fair: plain CCD keeps the end as near
    as the chain comes."""
    rubric = _rubric("ik_pose", tol=0.01)
    row = ik._straightened_row()
    case = Case(row.label, row.args, tags=row.tags)
    verdict = judge(case, np.zeros(np.shape(row.args[1][1])), _textbook_ccd(*row.args), rubric, ik.NOTEBOOK.comparators)
    assert verdict.passed, (row.label, verdict.message)
