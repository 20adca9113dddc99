"""The kinematic tree type: JSON in and out, every field checked, and the joint table against Pinocchio."""
from __future__ import annotations

import copy
import json

import numpy as np
import pinocchio as pin
import pytest

from grader.course.robot_sets import STUDENT_ROBOTS
from grader.errors import RobotModelError
from grader.kinematics.robots import model_to_tree, pin_fk, tree_from_joints
from grader.kinematics.tree import JOINT_TYPES, KinematicTree


@pytest.mark.parametrize("robot", STUDENT_ROBOTS)
def test_shipped_tree_files_read_back_as_the_models_trees(layout, robots, robot):
    shipped = KinematicTree.from_json(json.loads((layout.data / f"{robot}.json").read_text()))
    fresh = robots.tree(robot)
    assert [(j.name, j.parent, j.type, j.idx_q, j.nq) for j in shipped.joints] == [
        (j.name, j.parent, j.type, j.idx_q, j.nq) for j in fresh.joints]
    for a, b in zip(shipped.joints, fresh.joints):
        np.testing.assert_allclose(a.placement[0], b.placement[0], atol=1e-11)
        np.testing.assert_allclose(a.placement[1], b.placement[1], atol=1e-11)
    assert KinematicTree.from_json(fresh.to_json()) == fresh


def _broken(edit):
    def make(tree: dict) -> dict:
        tree = copy.deepcopy(tree)
        edit(tree)
        return tree
    return make


@pytest.mark.parametrize("edit,pattern", [
    (lambda t: t["joints"][1].update(type="ball"), r"joint 1 \(.*\): type 'ball' is unknown"),
    (lambda t: t["joints"][0].update(parent=3), r"joint 0 .*parent must be -1 .* or the index of an earlier joint"),
    (lambda t: t["joints"][2].update(idx_q=7), r"joint 2 .*idx_q and nq should be 2 and 1"),
    (lambda t: t["joints"][0].pop("axis"), r"joint 0 \(shoulder_pan_joint\): a revolute joint needs an axis"),
    (lambda t: t["joints"][0].update(axis=[0, 1]), r"joint 0 .*: axis should be finite numbers of shape \(3,\)"),
    (lambda t: t["joints"][0]["placement"].update(rotation=[[1, 0], [0, 1]]),
     r"placement.rotation should be finite numbers of shape \(3, 3\)"),
    (lambda t: t["joints"][0]["placement"].update(translation=[0, 0, float("nan")]), r"placement.translation"),
    (lambda t: t.update(nq=99), r"nq is 99, but its joints need 6"),
    (lambda t: t.pop("joints"), r"a dict with a `name`"),
])
def test_a_malformed_tree_says_which_joint_and_field(robots, edit, pattern):
    tree = robots.tree("ur5").to_json()
    with pytest.raises(RobotModelError, match=pattern):
        KinematicTree.from_json(_broken(edit)(tree))


def test_an_axis_on_a_joint_type_without_one_is_refused(robots):
    tree = robots.tree("solo12").to_json()
    tree["joints"][0]["axis"] = [0.0, 0.0, 1.0]  # the free-flyer
    with pytest.raises(RobotModelError, match=r"a free_flyer joint has no axis"):
        KinematicTree.from_json(tree)


# One Pinocchio joint model per row of the joint table (and both kinds of revolute joint).
PIN_JOINTS = [
    ("revolute", lambda: pin.JointModelRevoluteUnaligned(np.array([1.0, 2.0, -2.0]) / 3.0)),
    ("revolute", pin.JointModelRUBY),
    ("prismatic", lambda: pin.JointModelPrismaticUnaligned(np.array([0.0, 0.6, 0.8]))),
    ("spherical", pin.JointModelSpherical),
    ("free_flyer", pin.JointModelFreeFlyer),
    ("planar", pin.JointModelPlanar),
    ("translation", pin.JointModelTranslation),
]


@pytest.mark.parametrize("kind,joint_model", PIN_JOINTS, ids=[f"{k}-{i}" for i, (k, _) in enumerate(PIN_JOINTS)])
def test_each_joint_types_motion_and_layout_agree_with_pinocchio(kind, joint_model):
    model = tree_from_joints("one", [("j", -1, joint_model(), pin.SE3.Identity())])
    (joint,) = model_to_tree(model, "one").joints
    assert joint.type == kind and joint.nq == JOINT_TYPES[kind].nq
    rng = np.random.default_rng(11)
    for _ in range(5):
        q = JOINT_TYPES[kind].sample(rng)
        assert q.shape == (joint.nq,)
        rotations, translations = pin_fk(model, q)
        R, t = joint.motion(q)
        np.testing.assert_allclose(R, rotations[0], atol=1e-12)
        np.testing.assert_allclose(t, translations[0], atol=1e-12)
