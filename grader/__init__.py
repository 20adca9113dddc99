"""kinegrade: an autograding kit for 3D transforms, rotation representations and forward kinematics.

Conventions, stated once for the whole kit: right-handed frames, column vectors (``p' = R p``),
active rotations, radians, float64 numpy arrays, quaternions ``[w, x, y, z]`` (scipy and Pinocchio
store ``[x, y, z, w]``; conversions happen only in ``grader.robots``).

The pipeline, one module per stage: ``notebook`` (load and validate) -> ``policy`` (import scan) ->
``sandbox`` + ``execute`` (run in a kernel) -> ``harness`` (call the functions, bring outputs back as
data) -> ``compare`` + ``score`` (judge against ``references`` and Pinocchio) -> ``report`` (files).
``grade`` drives one student through it, ``batch`` a class, ``cli`` is the command line.
"""
__version__ = "0.1.0"

__all__ = ["__version__"]
