"""kinegrade: an autograding kit for 3D transforms, rotation representations and forward kinematics.

Conventions, stated once for the whole kit: right-handed frames, column vectors (``p' = R p``),
active rotations, radians, float64 numpy arrays, quaternions ``[w, x, y, z]`` (scipy and Pinocchio
store ``[x, y, z, w]``; conversions happen only at the Pinocchio boundary, ``grader.kinematics.robots``,
with the joint table of ``grader.kinematics.tree``).

The pipeline, one folder per stage: ``engine`` (import scan, kernel, sandbox, execute, harness) ->
``judge`` (compare, score, disclose, diagnose against the references and the course's oracles) ->
``reports`` (files), over the value types of ``model``. ``course`` is the course as data: the rubrics,
the masters and a course module per notebook (``course/protocol.py``, ``course/registry.py``). ``grade``
drives one student through it, ``batch`` a class, ``cli`` is the command line. The layers only point
down (docs/architecture.md; ``make lint`` checks it).
"""
__version__ = "0.2.0"

__all__ = ["__version__"]
