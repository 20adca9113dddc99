"""The tree format, the kit <-> Pinocchio configuration layouts and export-robot."""
from __future__ import annotations

import json

import numpy as np
import pinocchio as pin
import pytest

from grader.cli import main
from grader.course.robots import (
    STUDENT_ROBOTS,
    kit_to_pin_configuration,
    pin_fk,
    random_configuration,
)
from grader.errors import RobotModelError


def test_unbounded_revolute_becomes_one_angle(robots):
    model, tree = robots.model("kinova"), robots.tree("kinova")
    assert model.nq == 9 and tree["nq"] == 6
    q = np.full(6, 0.3)
    pin_q = kit_to_pin_configuration(model, q)
    unbounded = [i for i in range(1, model.njoints) if model.joints[i].nq == 2]
    for i in unbounded:
        k = model.joints[i].idx_q
        np.testing.assert_allclose(pin_q[k:k + 2], [np.cos(0.3), np.sin(0.3)])


def test_free_flyer_quaternion_order(robots):
    model, tree = robots.model("solo12"), robots.tree("solo12")
    root = tree["joints"][0]
    assert root["type"] == "free_flyer" and root["nq"] == 7
    q = np.zeros(tree["nq"])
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
        for k, joint in enumerate(tree["joints"]):
            assert joint["parent"] < k
            assert joint["parent"] == model.parents[k + 1] - 1
            np.testing.assert_allclose(joint["placement"]["rotation"], model.jointPlacements[k + 1].rotation)


def test_unknown_robot_is_a_clear_error(robots):
    with pytest.raises(RobotModelError, match=r"unknown robot 'nao'.*ur5"):
        robots.model("nao")


@pytest.mark.parametrize("robot", ["ur5", "solo12", "panda"])
def test_export_robot_round_trip(tmp_path, robots, refs, robot, capsys):
    out = tmp_path / f"{robot}.json"
    assert main(["export-robot", robot, "--out", str(out)]) == 0
    tree = json.loads(out.read_text())
    assert tree == json.loads(json.dumps(tree))
    assert tree["name"] == robot and tree["nq"] == robots.tree(robot)["nq"]
    q = random_configuration(tree, np.random.default_rng(1))
    rotations, translations = refs["forward_kinematics"](tree, q)
    pin_rotations, pin_translations = pin_fk(robots.model(robot), q)
    np.testing.assert_allclose(translations, pin_translations, atol=1e-9)
    np.testing.assert_allclose(rotations, pin_rotations, atol=1e-9)


def test_shipped_trees_are_current(layout, robots):
    for robot in STUDENT_ROBOTS:
        tree = json.loads((layout.data / f"{robot}.json").read_text())
        fresh = robots.tree(robot)
        assert [j["name"] for j in tree["joints"]] == [j["name"] for j in fresh["joints"]]
