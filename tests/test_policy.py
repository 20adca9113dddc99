"""The static half of the import policy."""
from __future__ import annotations

import nbformat
import pytest

from grader.engine.policy import check_imports, find_forbidden_imports
from grader.errors import ForbiddenImportError
from grader.rubric import DEFAULT_FORBIDDEN
from grader.status import Status


def nb_of(*sources):
    return nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(s) for s in sources])


@pytest.mark.parametrize("source,module", [
    ("from scipy.spatial.transform import Rotation", "scipy.spatial.transform"),
    ("from scipy.spatial import transform", "scipy.spatial.transform"),
    ("import scipy.spatial.transform as t", "scipy.spatial.transform"),
    ("import scipy\nR = scipy.spatial.transform.Rotation", "scipy.spatial.transform"),
    ("import pinocchio as pin", "pinocchio"),
    ("def f():\n    import pyquaternion\n", "pyquaternion"),
    ("m = __import__('transforms3d')", "transforms3d"),
    ("import importlib\nm = importlib.import_module('pytransform3d.rotations')", "pytransform3d"),
    ("exec('import roma')", "roma"),
    ("%time import kornia", "kornia"),
])
def test_forbidden_uses_are_found_with_their_cell(source, module):
    violations = find_forbidden_imports(nb_of("import numpy as np", source), DEFAULT_FORBIDDEN)
    assert [(v.cell, v.module) for v in violations] == [(1, module)]
    # named as Jupyter shows it: code cells counted from 1, with the cell's first line
    first = source.splitlines()[0]
    assert module in violations[0].message() and f"code cell 2 (`{first}`), line" in violations[0].message()


@pytest.mark.parametrize("source", ["import numpy as np", "from scipy import linalg", "import math",
                                    "quaternion_table = 1", "x = 'import pinocchio'", "def (broken"])
def test_allowed_code_passes(source):
    assert find_forbidden_imports(nb_of(source), DEFAULT_FORBIDDEN) == []


def test_a_forbidden_notebook_raises_with_every_use_named():
    nb = nb_of("import numpy as np", "import pinocchio as pin", "from scipy.spatial.transform import Rotation")
    with pytest.raises(ForbiddenImportError) as info:
        check_imports(nb, DEFAULT_FORBIDDEN)
    assert info.value.status is Status.FORBIDDEN
    assert "code cell 2 (`import pinocchio as pin`), line 1 uses pinocchio" in str(info.value)
    assert "code cell 3 (`from scipy.spatial.transform import Rotation`), line 1 uses scipy.spatial.transform" in str(
        info.value)
    check_imports(nb_of("import numpy as np"), DEFAULT_FORBIDDEN)  # allowed code: no error
