"""Kinematics below the judge: rotation helpers (``geometry``), the kinematic tree (``tree``) and robot models
from Pinocchio and example-robot-data (``robots``). Pure math and models in the kit's conventions (column
vectors, active rotations, radians, quaternions ``[w, x, y, z]``); nothing here knows about grading.
"""
