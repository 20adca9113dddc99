"""kinegrade: an autograding kit for 3D transforms, rotation representations and forward kinematics.

Conventions, stated once for the whole kit: right-handed frames, column vectors (``p' = R p``),
active rotations, radians, float64 numpy arrays, quaternions ``[w, x, y, z]`` (scipy and Pinocchio
store ``[x, y, z, w]``; conversions happen only at the Pinocchio boundary, ``grader.kinematics.robots``,
with the joint table of ``grader.kinematics.tree``).

The pipeline, one folder per stage: ``engine`` (load and validate, import scan, kernel, sandbox,
execute, harness) -> ``judge`` (cases, compare, score, diagnose against the references and
Pinocchio) -> ``reports`` (files). ``course`` is the course as data: the rubrics, the masters and a
course module per notebook (``course/registry.py``). ``grade`` drives one student through it,
``batch`` a class, ``cli`` is the command line.
"""
__version__ = "0.2.0"

__all__ = ["__version__"]
