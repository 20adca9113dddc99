"""Robots: Pinocchio models from example-robot-data as kinematic trees, and Pinocchio's forward kinematics.

This module is the only place that touches Pinocchio. Everything leaving it is numpy or a
:class:`~grader.kinematics.tree.KinematicTree` in the kit's conventions: column vectors, active
rotations, radians, quaternions ``[w, x, y, z]`` (Pinocchio stores ``[x, y, z, w]``; the joint
table in ``kinematics/tree.py`` says how each joint's configuration converts, and this module applies
it). Joint k of a tree is Pinocchio's joint k+1; its placement is ``model.jointPlacements[k+1]``.
Which robots students get and which only the grader uses is the course's choice (``course/robot_sets.py``).
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import RobotModelError
from .tree import JOINT_TYPES, Joint, KinematicTree

__all__ = [
    "RobotLibrary", "model_to_tree", "kit_to_pin_configuration", "pin_fk", "tree_from_joints",
    "SYNTHETIC_MODELS", "synthetic_model", "limit_configuration", "GRADE_EXTRA", "missing_grading_stack",
    "known_robots",
]

_AXES = {"X": [1.0, 0.0, 0.0], "Y": [0.0, 1.0, 0.0], "Z": [0.0, 0.0, 1.0]}


def _joint_kind(joint: Any) -> tuple[str, list[float] | None, bool]:
    """(kit type, axis or None, unbounded) of a Pinocchio joint model."""
    name = joint.shortname().removeprefix("JointModel")
    if name in ("RX", "RY", "RZ"):
        return "revolute", _AXES[name[1]], False
    if name in ("RUBX", "RUBY", "RUBZ"):
        return "revolute", _AXES[name[3]], True
    if name == "RevoluteUnaligned":
        return "revolute", [float(a) for a in joint.extract().axis], False
    if name in ("PX", "PY", "PZ"):
        return "prismatic", _AXES[name[1]], False
    if name == "PrismaticUnaligned":
        return "prismatic", [float(a) for a in joint.extract().axis], False
    simple = {"FreeFlyer": "free_flyer", "Spherical": "spherical", "Planar": "planar",
              "Translation": "translation"}
    if name in simple:
        return simple[name], None, False
    raise RobotModelError(f"joint type {name} is not part of the kit's tree format; "
                          f"supported: revolute, prismatic, spherical, free_flyer, planar, translation")


def model_to_tree(model: Any, name: str) -> KinematicTree:
    """The course's kinematic tree of a Pinocchio model."""
    joints, idx_q = [], 0
    for i in range(1, model.njoints):
        kind, axis, _ = _joint_kind(model.joints[i])
        M = model.jointPlacements[i]
        nq = JOINT_TYPES[kind].nq
        joints.append(Joint(str(model.names[i]), int(model.parents[i]) - 1, kind,
                            tuple(tuple(row) for row in np.asarray(M.rotation).tolist()),
                            tuple(np.asarray(M.translation).tolist()), idx_q, nq,
                            None if axis is None else (axis[0], axis[1], axis[2])))
        idx_q += nq
    return KinematicTree(name, idx_q, tuple(joints))


def kit_to_pin_configuration(model: Any, q: np.ndarray) -> np.ndarray:
    """Pinocchio's configuration vector for a configuration ``q`` (nq_kit,) in the kit's layout."""
    q = np.asarray(q, dtype=float)
    out = np.zeros(model.nq)
    k = 0
    for i in range(1, model.njoints):
        joint = model.joints[i]
        kind, _, unbounded = _joint_kind(joint)
        n, j = JOINT_TYPES[kind].nq, joint.idx_q
        values = JOINT_TYPES[kind].to_pinocchio(q[k:k + n], unbounded)
        out[j:j + len(values)] = values
        k += n
    return out


def pin_fk(model: Any, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World placement of every joint, Pinocchio's ``data.oMi[1:]``, for ``q`` in the kit's layout.

    Returns ``(rotations (n, 3, 3), translations (n, 3))``.
    """
    import pinocchio as pin

    data = model.createData()
    pin.forwardKinematics(model, data, kit_to_pin_configuration(model, q))
    rotations = np.array([data.oMi[i].rotation for i in range(1, model.njoints)])
    translations = np.array([data.oMi[i].translation for i in range(1, model.njoints)])
    return rotations, translations


def limit_configuration(tree: KinematicTree, model: Any, side: int) -> np.ndarray:
    """A configuration (nq,) of ``tree`` in the kit's layout: ``side`` 0 is q = 0 (identity quaternions);
    -1 / +1 put every bounded revolute and prismatic joint at its lower / upper limit, unbounded
    revolute joints at -+pi, other joints' coordinates at -+0.5 with identity rotations."""
    q = np.zeros(tree.nq)
    for i, joint in enumerate(tree.joints, start=1):
        limit = None
        if JOINT_TYPES[joint.type].has_axis and side != 0:
            j = model.joints[i].idx_q
            lower, upper = float(model.lowerPositionLimit[j]), float(model.upperPositionLimit[j])
            # no limits in the URDF (both 0, or huge): a continuous joint, turned half round
            if lower < upper and abs(upper if side > 0 else lower) < 1e3 and not _joint_kind(model.joints[i])[2]:
                limit = upper if side > 0 else lower
        q[joint.idx_q:joint.idx_q + joint.nq] = JOINT_TYPES[joint.type].extreme(side, limit)
    return q


def tree_from_joints(name: str, joints: list[tuple[str, int, Any, Any]]) -> Any:
    """A Pinocchio model from ``(joint name, parent index or -1, pin.JointModel, pin.SE3)`` rows.

    Used to build synthetic trees with the joint types no example-robot-data robot has.
    """
    import pinocchio as pin

    model = pin.Model()
    model.name = name
    for joint_name, parent, joint_model, placement in joints:
        model.addJoint(parent + 1, joint_model, placement, joint_name)
    return model


@dataclass
class RobotLibrary:
    """Loads example-robot-data models by name, once per library (one library per worker process).

    Models are built from the URDF alone with ``pin.buildModelFromUrdf`` (milliseconds), not with
    meshes. example-robot-data's ``ur3`` entry loads the UR5: names are used as that package defines them.
    """

    _models: dict[str, Any] = field(default_factory=dict)
    #: A folder of ``<robot>.json`` trees (the course data folder), which serve where Pinocchio is not
    #: installed (a light install checks the public cases on the robots shipped as trees).
    shipped: Path | None = None

    def model(self, name: str) -> Any:
        if name not in self._models:
            self._models[name] = synthetic_model(name) if name in SYNTHETIC_MODELS else _load_model(name)
        return self._models[name]

    def tree(self, name: str) -> KinematicTree:
        if self.shipped is not None and (self.shipped / f"{name}.json").is_file() and missing_grading_stack():
            return KinematicTree.from_json(json.loads((self.shipped / f"{name}.json").read_text(encoding="utf-8")))
        return model_to_tree(self.model(name), name)


#: What installs the Pinocchio stack that grading, releasing and exporting robots need.
GRADE_EXTRA = "pip install 'kinegrade[grade]'"


def missing_grading_stack() -> list[str]:
    """The modules of the grading extra (Pinocchio, example-robot-data) that are not installed."""
    import importlib.util

    return [name for name in ("pinocchio", "example_robot_data") if importlib.util.find_spec(name) is None]


def known_robots() -> list[str]:
    """Every robot name the kit can load: example-robot-data's and the synthetic ones."""
    import example_robot_data as erd

    return sorted([*erd.ROBOTS, *SYNTHETIC_MODELS])


def _load_model(name: str) -> Any:
    try:
        import example_robot_data as erd
        import pinocchio as pin
        from example_robot_data.robots_loader import getModelPath
    except ImportError as exc:
        raise RobotModelError(f"Pinocchio and example-robot-data are needed to load {name!r}; they are the "
                              f"grading extra: {GRADE_EXTRA} (or `make install` in the kit's checkout)") from exc
    loader = erd.ROBOTS.get(name)
    if loader is None:
        raise RobotModelError(f"unknown robot {name!r}; known robots: {', '.join(known_robots())}")
    if not loader.urdf_filename:
        raise RobotModelError(f"robot {name!r} is described by SDF only; the kit reads URDF models")
    relative = Path(loader.path, loader.urdf_subpath, loader.urdf_filename)
    try:
        path = Path(getModelPath(str(relative))) / relative
        root_joint = (pin.JointModelFreeFlyer(),) if loader.free_flyer else ()
        model = pin.buildModelFromUrdf(str(path), *root_joint)
    except (OSError, ValueError, RuntimeError) as exc:
        raise RobotModelError(f"cannot build robot {name!r} from {relative}: {exc}") from exc
    model_to_tree(model, name)  # fail here, with the joint named, if a joint type is unsupported
    return model


#: Synthetic trees for the joint types no example-robot-data robot has (spherical, planar, translation), by
#: name, with the seed of their random placements.
SYNTHETIC_MODELS = {"synthetic_mixed": 7, "mixed_joints": 3}


def synthetic_model(name: str) -> Any:
    """A fixed synthetic Pinocchio model with every joint type of the tree format.

    ``mixed_joints`` has a free-flyer right below the root; ``synthetic_mixed`` has one deeper in the tree
    and also unbounded and unaligned joints.
    """
    import pinocchio as pin

    if name not in SYNTHETIC_MODELS:
        raise RobotModelError(f"unknown synthetic robot {name!r}; known: {', '.join(SYNTHETIC_MODELS)}")
    rng = np.random.default_rng(SYNTHETIC_MODELS[name])

    def placement() -> Any:
        quat = rng.normal(size=4)
        quat /= np.linalg.norm(quat)
        return pin.SE3(pin.Quaternion(*quat).matrix(), rng.uniform(-0.3, 0.3, size=3))

    axis = np.array([1.0, 2.0, -2.0]) / 3.0
    if name == "mixed_joints":
        rows = [("planar_base", -1, pin.JointModelPlanar(), placement()),
                ("ball", 0, pin.JointModelSpherical(), placement()),
                ("slider", 1, pin.JointModelTranslation(), placement()),
                ("hinge", 2, pin.JointModelRevoluteUnaligned(axis[::-1].copy()), placement()),
                ("floating", 0, pin.JointModelFreeFlyer(), placement()),
                ("rail", 4, pin.JointModelPY(), placement())]
        return tree_from_joints(name, rows)
    rows = [("planar_base", -1, pin.JointModelPlanar(), placement()),
            ("ball", 0, pin.JointModelSpherical(), placement()),
            ("slider", 1, pin.JointModelTranslation(), placement()),
            ("tilted_hinge", 2, pin.JointModelRevoluteUnaligned(axis), placement()),
            ("tilted_rail", 3, pin.JointModelPrismaticUnaligned(axis[::-1].copy()), placement()),
            ("branch_hinge", 1, pin.JointModelRZ(), placement()),
            ("floating", 5, pin.JointModelFreeFlyer(), placement()),
            ("wheel", 6, pin.JointModelRUBY(), placement())]
    return tree_from_joints(name, rows)
