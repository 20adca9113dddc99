"""The course's robots: which ship to students as trees, which only the grader uses for hidden cases.

The models themselves come from ``kinematics/robots.py`` (example-robot-data and the synthetic trees).
"""
from __future__ import annotations

__all__ = ["STUDENT_ROBOTS", "ORACLE_ROBOTS", "SYNTHETIC_ROBOTS"]

#: Robots whose trees ship to students in ``assignments/data/``; ``mixed_joints`` is synthetic.
STUDENT_ROBOTS = ("double_pendulum", "ur5", "panda", "solo12", "kinova", "finger_edu", "mixed_joints")
#: Robots only the grader uses for hidden cases.
ORACLE_ROBOTS = ("pr2", "tiago", "talos", "anymal_c", "baxter", "icub", "double_pendulum_continuous",
                 "hyq", "romeo", "z1")
#: The synthetic tree only the grader uses (spherical, planar and translation joints, a free-flyer deep in
#: the tree, unbounded and unaligned joints); ``mixed_joints`` is the public one students get.
SYNTHETIC_ROBOTS = ("synthetic_mixed",)
