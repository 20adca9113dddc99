"""The tree format, the kit <-> Pinocchio configuration layouts and export-robot."""
from __future__ import annotations

import json

import numpy as np
import pinocchio as pin
import pytest

from grader.cli import main
from grader.course.robot_sets import STUDENT_ROBOTS
from grader.errors import RobotModelError
from grader.kinematics.robots import kit_to_pin_configuration, pin_fk
from grader.kinematics.tree import KinematicTree, random_configuration


def test_unbounded_revolute_becomes_one_angle(robots):
    model, tree = robots.model("kinova"), robots.tree("kinova")
    assert model.nq == 9 and tree.nq == 6
    q = np.full(6, 0.3)
    pin_q = kit_to_pin_configuration(model, q)
    unbounded = [i for i in range(1, model.njoints) if model.joints[i].nq == 2]
    for i in unbounded:
        k = model.joints[i].idx_q
        np.testing.assert_allclose(pin_q[k:k + 2], [np.cos(0.3), np.sin(0.3)])


def test_free_flyer_quaternion_order(robots):
    model, tree = robots.model("solo12"), robots.tree("solo12")
    root = tree.joints[0]
    assert root.type == "free_flyer" and root.nq == 7
    q = np.zeros(tree.nq)
    q[:3] = [1.0, 2.0, 3.0]
    q[3:7] = [np.cos(0.4), 0.0, 0.0, np.sin(0.4)]  # kit: [w, x, y, z] after the position
    pin_q = kit_to_pin_configuration(model, q)
    np.testing.assert_allclose(pin_q[3:7], [0.0, 0.0, np.sin(0.4), np.cos(0.4)])  # Pinocchio: [x, y, z, w]
    rotations, translations = pin_fk(model, q)
    np.testing.assert_allclose(translations[0], [1, 2, 3])
    np.testing.assert_allclose(rotations[0], pin.utils.rotate("z", 0.8), atol=1e-12)


def test_parents_come_first_and_placements_are_pinocchios(robots):
    for name in STUDENT_ROBOTS:
        model, tree = robots.model(name), robots.tree(name)
        for k, joint in enumerate(tree.joints):
            assert joint.parent < k
            assert joint.parent == model.parents[k + 1] - 1
            np.testing.assert_allclose(joint.placement[0], model.jointPlacements[k + 1].rotation)


def test_unknown_robot_is_a_clear_error(robots):
    with pytest.raises(RobotModelError, match=r"unknown robot 'nao'.*ur5"):
        robots.model("nao")


# Pinocchio's joint models, as the kit's tree format names them (type, axis, the kit's nq); written out
# here rather than taken from the code under test.
KIT_JOINT = {"JointModelRX": ("revolute", [1, 0, 0], 1), "JointModelRY": ("revolute", [0, 1, 0], 1),
             "JointModelRZ": ("revolute", [0, 0, 1], 1), "JointModelRUBZ": ("revolute", [0, 0, 1], 1),
             "JointModelPY": ("prismatic", [0, 1, 0], 1), "JointModelFreeFlyer": ("free_flyer", None, 7),
             "JointModelSpherical": ("spherical", None, 4), "JointModelPlanar": ("planar", None, 3),
             "JointModelTranslation": ("translation", None, 3)}
UNALIGNED = {"JointModelRevoluteUnaligned": "revolute", "JointModelPrismaticUnaligned": "prismatic"}


def assert_tree_is_the_model(tree: dict, model) -> None:
    """Every joint of ``tree`` is Pinocchio's joint k + 1: name, parent, type, axis, placement, q slot."""
    assert len(tree["joints"]) == model.njoints - 1
    idx_q = 0
    for k, joint in enumerate(tree["joints"]):
        pin_joint = model.joints[k + 1]
        assert joint["name"] == model.names[k + 1] and joint["parent"] == model.parents[k + 1] - 1
        kind = pin_joint.shortname()
        if kind in UNALIGNED:
            expected_type, axis, nq = UNALIGNED[kind], pin_joint.extract().axis, 1
        else:
            expected_type, axis, nq = KIT_JOINT[kind]
        assert (joint["type"], joint["nq"], joint["idx_q"]) == (expected_type, nq, idx_q), joint["name"]
        if axis is None:
            assert "axis" not in joint
        else:
            np.testing.assert_allclose(joint["axis"], axis, atol=1e-12)
        placement = model.jointPlacements[k + 1]
        np.testing.assert_allclose(joint["placement"]["rotation"], placement.rotation, atol=1e-12)
        np.testing.assert_allclose(joint["placement"]["translation"], placement.translation, atol=1e-12)
        idx_q += nq
    assert tree["nq"] == idx_q


@pytest.mark.parametrize("robot", ["ur5", "solo12", "panda", "kinova", "mixed_joints"])
def test_export_robot_writes_pinocchios_model(tmp_path, robots, refs, robot):
    out = tmp_path / f"{robot}.json"
    assert main(["export-robot", robot, "--out", str(out)]) == 0
    tree = json.loads(out.read_text())
    assert tree["name"] == robot
    assert_tree_is_the_model(tree, robots.model(robot))
    q = random_configuration(KinematicTree.from_json(tree), np.random.default_rng(1))
    rotations, translations = refs["forward_kinematics"](tree, q)
    pin_rotations, pin_translations = pin_fk(robots.model(robot), q)
    np.testing.assert_allclose(translations, pin_translations, atol=1e-9)
    np.testing.assert_allclose(rotations, pin_rotations, atol=1e-9)


@pytest.mark.parametrize("robot", STUDENT_ROBOTS)
def test_shipped_trees_are_pinocchios_models(layout, robots, robot):
    """The trees students get in assignments/data/ describe the robots the grader checks them against."""
    tree = json.loads((layout.data / f"{robot}.json").read_text())
    assert tree["name"] == robot
    assert_tree_is_the_model(tree, robots.model(robot))
