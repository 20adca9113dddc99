"""The course's defaults: what every rubric of the course gets unless it says otherwise.

``course/registry.py`` loads each rubric with these filled in (``rubric.load_rubric``'s ``defaults``); a
rubric's own ``forbidden_imports`` or ``forbidden_names`` replaces the list.

``FORBIDDEN_NAMES`` comes from a survey of numpy and matplotlib (the decisions, with their reasons, are in
docs/threat-model.md): numpy has no rotation, quaternion, Euler or axis-angle code (``numpy.linalg`` is
linear algebra, which every notebook is meant to use). matplotlib has two private helpers that compute
graded functions in one call and that plotting does not need, and both are forbidden; its public
transforms (``matplotlib.transforms.Affine2D`` and its ``rotate`` methods, ``mpl_toolkits.mplot3d.proj3d``'s
projection helpers) rotate 2D points or multiply by a 4x4 matrix, no more than ``np.cos``, ``np.sin`` and
``@``, and every figure with text or 3D axes calls them, so they stay allowed.
"""
from __future__ import annotations

__all__ = ["FORBIDDEN_IMPORTS", "FORBIDDEN_NAMES", "RUBRIC_DEFAULTS"]

#: Modules that would do the assignment's work for the student.
FORBIDDEN_IMPORTS = ("scipy.spatial.transform", "pinocchio", "transforms3d", "pytransform3d", "quaternion",
                     "pyquaternion", "roma", "kornia", "pytorch3d", "spatialmath")

#: Names inside the libraries notebooks may use (numpy, matplotlib) that would do a graded function's work.
FORBIDDEN_NAMES = (
    # Quaternion algebra (product, conjugate, norm, inverse, normalisation, rotating a vector) and Tait-Bryan
    # angles: used only by the interactive mouse rotation of 3D axes, never in a notebook's kernel.
    "mpl_toolkits.mplot3d.axes3d._Quaternion",
    # Rodrigues' formula (the rotation matrix of an axis and angle): used only for a 3D view with a roll angle.
    "mpl_toolkits.mplot3d.proj3d._rotation_about_vector",
)

#: The top-level rubric keys the course fills in.
RUBRIC_DEFAULTS = {"forbidden_imports": FORBIDDEN_IMPORTS, "forbidden_names": FORBIDDEN_NAMES}
