"""The course module of 04_character_animation: its hidden skeletons, and its wrong variants of BVH FK.

The right variant must agree with the notebook's reference on every generated case (so a detector can
only name a mistake that really differs from the right answer), and each mistake must change the answer.
"""
from __future__ import annotations

import base64

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from grader.course import character_animation as bvh_course
from grader.course.cases import generate_cases
from grader.course.protocol import CaseContext
from grader.judge.compare import judge
from grader.model.values import Opaque

BUGS = ("bvh_channel_order", "bvh_degrees", "bvh_extrinsic", "bvh_own_rotation", "bvh_compose_order")


def cases(function, robots, seed=3, hidden=6):
    return generate_cases(bvh_course.NOTEBOOK.cases[function], hidden, np.random.default_rng(seed), CaseContext(robots))


def test_hidden_skeletons_cover_what_students_have_not_seen(robots):
    generated = cases("fk_clip", robots)
    tags = {t for c in generated for t in c.tags}
    assert {"ZXY", "ZYX", "YXZ", "positions", "deep", "branching", "near_180"} <= tags
    for case in generated:
        skeleton, motion = case.args
        parents, channels = skeleton["parents"], skeleton["channels"]
        assert parents[0] == -1 and all(0 <= p < j for j, p in enumerate(parents) if j)
        assert motion.shape[1] == sum(len(c) for c in channels)
        for j, name in enumerate(skeleton["names"]):
            if name.endswith("_end"):
                assert channels[j] == [] and skeleton["names"][parents[j]] + "_end" == name
        if "positions" in case.tags:
            assert any("Xposition" in c for c in channels[1:])
        if "deep" in case.tags:
            depth, j = 0, len(parents) - 1
            while parents[j] >= 0:
                depth, j = depth + 1, parents[j]
            assert depth >= 19
        if "branching" in case.tags:
            assert parents.count(0) >= 5
        if "near_180" in case.tags:
            angles = motion[:, [k for k, c in enumerate(c for cs in channels for c in cs) if c.endswith("rotation")]]
            assert np.all(np.abs(np.abs(angles) - 180.0) <= 0.01)


def test_public_cases_do_not_depend_on_the_seed(robots):
    for function in bvh_course.NOTEBOOK.cases:
        a = [c for c in cases(function, robots, seed=1) if c.public]
        b = [c for c in cases(function, robots, seed=2) if c.public]
        assert a and [c.label for c in a] == [c.label for c in b]
        for x, y in zip(a, b):
            for u, v in zip(x.args, y.args):
                if isinstance(u, np.ndarray):
                    np.testing.assert_array_equal(u, v)


def test_the_right_variant_is_the_reference_on_every_case(bvh, robots):
    for case in cases("fk_frame", robots):
        positions, orientations = bvh["fk_frame"](*case.args)
        right_positions, right_rotations = bvh_course.bvh_fk_variant(*case.args)
        np.testing.assert_allclose(right_positions, positions, atol=1e-9)
        reference = Rotation.from_quat(orientations[:, [1, 2, 3, 0]]).as_matrix()
        np.testing.assert_allclose(right_rotations, reference, atol=1e-9)
    for case in cases("channel_rotation", robots):
        np.testing.assert_allclose(bvh_course.channel_rotation_variant(*case.args), bvh["channel_rotation"](*case.args),
                                   atol=1e-12)


@pytest.mark.parametrize("bug", BUGS)
def test_every_mistake_changes_the_answer_on_hidden_skeletons(robots, bug):
    changed = 0
    for case in cases("fk_frame", robots):
        if "rest" in case.tags:
            continue
        right = bvh_course.bvh_fk_variant(*case.args)
        wrong = bvh_course.bvh_fk_variant(*case.args, bug)
        changed += not (np.allclose(right[0], wrong[0], atol=1e-6) and np.allclose(right[1], wrong[1], atol=1e-6))
    assert changed >= 5


@pytest.fixture(scope="module")
def bvh(refs):
    """The master's functions of notebook 04 (checked against Pinocchio in test_references_bvh)."""
    return refs


def rubric_for(compare, tol=1e-6):
    from grader.rubric import FunctionRubric
    return FunctionRubric("f", 1.0, compare, tol=tol, angle_tol=tol)


def test_poses_are_judged_in_metres_and_by_rotation_up_to_sign(bvh, robots):
    case = next(c for c in cases("fk_frame", robots) if "branching" in c.tags)
    expected = bvh["fk_frame"](*case.args)
    rubric = rubric_for("bvh_pose")
    assert bvh_course.compare_pose(case, expected, expected, rubric).passed
    assert bvh_course.compare_pose(case, expected, (expected[0], -expected[1]), rubric).passed
    assert not bvh_course.compare_pose(case, expected, (expected[0], -expected[1]), rubric, signed=True).passed
    moved = expected[0].copy()
    moved[3] += [0.0, 1e-3, 0.0]
    verdict = bvh_course.compare_pose(case, expected, (moved, expected[1]), rubric)
    assert not verdict.passed and case.args[0]["names"][3] in verdict.message and verdict.unit == "m"
    def judged(received):
        return judge(case, expected, received, rubric, bvh_course.NOTEBOOK.comparators)
    assert "should have shape" in judged((expected[0][:-1], expected[1])).message
    assert "unit" in judged((expected[0], 2 * expected[1])).message
    assert "should return a tuple (positions, quaternions)" in judged(expected[0]).message


def test_retargeting_is_judged_by_where_the_joints_go_not_by_the_angles(bvh, robots):
    case = next(c for c in cases("retarget", robots) if c.public)
    expected = bvh["retarget"](*case.args)
    rubric = rubric_for("bvh_retarget")
    assert bvh_course.compare_retarget(case, expected, expected, rubric).passed
    target = case.args[2]
    other = expected.copy()   # another Euler triple of the same rotations: (a + 180, 180 - b, c + 180)
    start = 0
    for channels in target["channels"]:
        k = [start + i for i, c in enumerate(channels) if c.endswith("rotation")]
        if len(k) == 3:
            other[:, k] = other[:, k] + [180.0, 0.0, 180.0]
            other[:, k[1]] = 180.0 - other[:, k[1]]
        start += len(channels)
    assert not np.allclose(other, expected)
    assert bvh_course.compare_retarget(case, expected, other, rubric).passed
    wrong = expected.copy()
    wrong[:, 7] += 5.0
    assert not bvh_course.compare_retarget(case, expected, wrong, rubric).passed


@pytest.mark.parametrize("bug", (*BUGS, "bvh_xyzw"))
def test_each_fk_mistake_is_named_by_the_detectors(robots, bug):
    rubric = rubric_for("bvh_pose")
    case = next(c for c in cases("fk_frame", robots) if "positions" in c.tags)
    positions, rotations = bvh_course.bvh_fk_variant(*case.args, "" if bug == "bvh_xyzw" else bug)
    quats = Rotation.from_matrix(rotations).as_quat()       # [x, y, z, w]
    received = (positions, quats if bug == "bvh_xyzw" else -quats[:, [3, 0, 1, 2]])   # either sign
    (detect,) = bvh_course.NOTEBOOK.detectors["fk_frame"]
    assert detect(rubric, case, None, received) == bug
    right = bvh_course.bvh_fk_variant(*case.args)
    assert detect(rubric, case, None, (right[0], Rotation.from_matrix(right[1]).as_quat()[:, [3, 0, 1, 2]])) is None


@pytest.mark.parametrize("bug", ("bvh_channel_order", "bvh_degrees", "bvh_extrinsic"))
def test_each_channel_mistake_is_named_by_the_detectors(robots, bug):
    rubric = rubric_for("rotation")
    (detect,) = bvh_course.NOTEBOOK.detectors["channel_rotation"]
    for case in cases("channel_rotation", robots):
        others = [bvh_course.channel_rotation_variant(*case.args, b) for b in ("bvh_channel_order", "bvh_extrinsic")]
        if "order" in case.tags and len(case.args[0]) == 3 and not np.allclose(*others):  # ZYX: both are XYZ
            received = bvh_course.channel_rotation_variant(*case.args, bug)
            assert detect(rubric, case, bvh_course.channel_rotation_variant(*case.args), received) == bug


def test_a_parsed_file_is_judged_by_its_structure_and_numbers(bvh, robots):
    rubric = rubric_for("bvh_parse")
    for case in cases("parse_bvh", robots):
        if "invalid" in case.tags:
            with pytest.raises(ValueError):
                bvh["parse_bvh"](*case.args)
            continue
        expected = bvh["parse_bvh"](*case.args)
        assert bvh_course.compare_parsed(case, expected, expected, rubric).passed, case.label
        renamed = ({**expected[0], "names": [n.upper() for n in expected[0]["names"]]}, *expected[1:])
        assert "names" in bvh_course.compare_parsed(case, expected, renamed, rubric).message
    verdict = judge(case, expected, (Opaque("dict"), *expected[1:]), rubric, bvh_course.NOTEBOOK.comparators)
    assert not verdict.passed and "dict" in verdict.message


def test_a_failed_fk_case_is_drawn_as_skeletons_at_its_worst_frame(bvh, robots):
    from grader.judge.pictures import picture_of_failure
    from grader.model.results import CaseResult, FunctionResult

    case = next(c for c in cases("fk_clip", robots) if "branching" in c.tags)
    expected = bvh["fk_clip"](*case.args)
    moved = expected[0].copy()
    moved[3, 2] += [0.0, 0.2, 0.0]
    scored = FunctionResult("fk_clip", 0.0, 1.0, (CaseResult(case.label, False, False, "off"),))
    (picture,) = [bvh_course.NOTEBOOK.pictures["fk_clip"]]
    png = picture(rubric_for("bvh_pose"), case, expected, (moved, expected[1]))
    assert base64.b64decode(png).startswith(b"\x89PNG")
    assert picture_of_failure(rubric_for("bvh_pose"), [case], [expected], [(moved, expected[1])], scored,
                              picture, hidden_too=True) == (case.label, png)
    # a picture shows the expected answer: of a hidden case, only where the rubric shows expected values
    assert not case.public
    assert picture_of_failure(rubric_for("bvh_pose"), [case], [expected], [(moved, expected[1])], scored,
                              picture) is None
    # nothing to draw: a wrong shape, or no tuple at all
    assert picture(rubric_for("bvh_pose"), case, expected, (moved[:, :-1], expected[1])) is None
    assert picture(rubric_for("bvh_pose"), case, expected, Opaque("dict")) is None


def test_an_orientation_is_off_by_the_angle_of_the_rotation_between_them(robots):
    """The angle a pose's orientation is judged by is scipy's magnitude of the rotation between the two
    quaternions, either sign, from 1e-9 rad to pi (it was half of it)."""
    rng = np.random.default_rng(7)
    for angle in (1e-9, 1e-7, 1.01e-6, 1e-3, 0.5, 2.0, np.pi - 1e-6):
        q = Rotation.random(5, random_state=rng)
        turn = Rotation.from_rotvec(angle * rng.normal(size=(5, 3)) / np.linalg.norm(rng.normal(size=(5, 3)), axis=1,
                                                                                     keepdims=True))
        got, want = (np.roll(r.as_quat(), 1, axis=-1) for r in (q * turn, q))
        got *= rng.choice([-1.0, 1.0], size=(5, 1))
        assert np.allclose(bvh_course.rotation_angles(got, want), turn.magnitude(), rtol=1e-6, atol=1e-15)
    case = next(c for c in cases("blend_poses", robots) if c.public)
    rubric = rubric_for("bvh_pose")
    want = (np.zeros((1, 3)), np.array([[1.0, 0.0, 0.0, 0.0]]))
    tilted = np.array([[np.cos(0.6e-6), np.sin(0.6e-6), 0.0, 0.0]])     # a rotation of 1.2e-6 rad
    verdict = bvh_course.compare_pose(case, want, (want[0], tilted), rubric)
    assert not verdict.passed and verdict.error == pytest.approx(1.2e-6, rel=1e-6)


def test_a_local_pose_with_the_wrong_sign_is_told_so(bvh, robots):
    case = next(c for c in cases("local_pose", robots) if c.public)
    expected = bvh["local_pose"](*case.args)
    rubric = rubric_for("bvh_pose_signed")
    flipped = expected[1].copy()
    flipped[1, 2] *= -1
    verdict = bvh_course.compare_pose(case, expected, (expected[0], flipped), rubric, signed=True)
    assert not verdict.passed and "wrong sign" in verdict.message and "contract" in verdict.message


def test_blend_poses_the_long_way_is_named_and_hinted(bvh, robots):
    """blend_poses without the flip to the shorter arc is named `long_arc`, with the hint blend_poses adds;
    the right answer and other mistakes are not named so."""
    module = bvh_course.NOTEBOOK
    detect = module.detectors["blend_poses"][0]
    rubric = rubric_for("bvh_pose")
    flips = [c for c in cases("blend_poses", robots) if "flip" in c.tags]
    assert flips
    for case in flips:
        (_, qa), (_, qb), t = case.args
        expected = bvh["blend_poses"](*case.args)
        qa, qb = np.asarray(qa, dtype=float), np.asarray(qb, dtype=float)
        omega = np.arccos(np.clip(np.sum(qa * qb, axis=-1, keepdims=True), -1, 1))
        if np.any(np.sin(omega) < 1e-6):
            continue   # antipodal: no long way to take
        long_way = (np.sin((1 - t) * omega) * qa + np.sin(t * omega) * qb) / np.sin(omega)   # no flip
        if np.allclose(bvh_course.rotation_angles(long_way, expected[1]), 0, atol=1e-6):
            continue   # the long way happens to be right (t = 0)
        assert detect(rubric, case, expected, (expected[0], long_way)) == "long_arc", case.label
        assert detect(rubric, case, expected, expected) is None
        assert detect(rubric, case, expected, (expected[0], np.roll(expected[1], 1, axis=-1))) is None
    assert "shorter arc" in module.misconceptions["long_arc"]
    assert "-q_b" in module.function_hints["long_arc", "blend_poses"]
