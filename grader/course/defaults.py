"""The course's defaults: what every rubric of the course gets unless it says otherwise.

``course/registry.py`` loads each rubric with these filled in (``rubric.load_rubric``'s ``defaults``); a
rubric's own ``forbidden_imports`` replaces the list.
"""
from __future__ import annotations

__all__ = ["FORBIDDEN_IMPORTS", "RUBRIC_DEFAULTS"]

#: Modules that would do the assignment's work for the student.
FORBIDDEN_IMPORTS = ("scipy.spatial.transform", "pinocchio", "transforms3d", "pytransform3d", "quaternion",
                     "pyquaternion", "roma", "kornia", "pytorch3d", "spatialmath")

#: The top-level rubric keys the course fills in.
RUBRIC_DEFAULTS = {"forbidden_imports": FORBIDDEN_IMPORTS}
