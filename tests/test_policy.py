"""The import policy: an allowlist (the standard library, the kernel environment's modules, the student's own)
minus the rubric's forbidden modules, and its static half, run on the notebook before any kernel."""
from __future__ import annotations

import nbformat
import pytest

from grader.course.defaults import FORBIDDEN_IMPORTS
from grader.engine.kernel_env import find_kernel_env
from grader.engine.policy import ImportPolicy, check_imports, find_forbidden_imports, import_policy, own_modules
from grader.errors import ForbiddenImportError
from grader.model.status import Status

#: A rubric forbids a submodule of an allowed package (scipy here) or a whole package.
FORBIDDING = ImportPolicy(frozenset({"numpy", "scipy"}), FORBIDDEN_IMPORTS)
#: As in grading: numpy and matplotlib, a helper module of the student's, nothing else.
KERNEL = ImportPolicy(frozenset({"numpy", "matplotlib", "IPython", "helpers"}), FORBIDDEN_IMPORTS)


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
    violations = find_forbidden_imports(nb_of("import numpy as np", source), FORBIDDING)
    assert [(v.cell, v.module) for v in violations] == [(1, module)]
    # named as Jupyter shows it: code cells counted from 1, with the cell's first line
    first = source.splitlines()[0]
    assert module in violations[0].message() and f"code cell 2 (`{first}`), line" in violations[0].message()


@pytest.mark.parametrize("source", ["import numpy as np", "from numpy import linalg", "import math", "import os.path",
                                    "from __future__ import annotations", "import helpers", "from . import x",
                                    "quaternion_table = 1", "x = 'import pinocchio'", "def (broken",
                                    "np.linalg.norm(x)", "self.scipy.stats = 1"])
def test_allowed_code_passes(source):
    assert find_forbidden_imports(nb_of(source), KERNEL) == []


@pytest.mark.parametrize("source,module", [
    ("import eigenpy", "eigenpy"),
    ("from scipy import linalg", "scipy"),
    ("import os, sklearn.linear_model", "sklearn"),
    ("m = __import__('pandas')", "pandas"),
    ("import importlib\nm = importlib.import_module('torch.nn')", "torch"),
    ("exec('import example_robot_data')", "example_robot_data"),
    ("%time import jax", "jax"),
])
def test_anything_outside_the_allowlist_is_refused_by_name(source, module):
    violations = find_forbidden_imports(nb_of("import numpy as np", source), KERNEL)
    assert [(v.cell, v.module, v.reason) for v in violations] == [(1, module, "unavailable")]
    assert f"imports {module}, which notebooks of this course cannot use" in violations[0].message()
    assert "standard library, numpy and matplotlib" in violations[0].message()


def test_own_modules_are_the_py_files_and_packages_beside_the_notebook(tmp_path):
    (tmp_path / "helpers.py").write_text("x = 1")
    (tmp_path / "tools").mkdir()
    (tmp_path / "tools" / "__init__.py").write_text("")
    (tmp_path / "data").mkdir()  # a folder without __init__.py is not a package of the student's
    (tmp_path / "notes.txt").write_text("")
    (tmp_path / "not-a-name.py").write_text("")
    (tmp_path / "linked.py").symlink_to(tmp_path / "helpers.py")  # never copied into the kernel's folder
    assert own_modules(tmp_path) == {"helpers", "tools"}


def test_the_grading_allowlist_is_the_kernel_environments_modules(tmp_path):
    (tmp_path / "helpers.py").write_text("x = 1")
    policy = import_policy(find_kernel_env(), FORBIDDEN_IMPORTS, tmp_path)
    for allowed in ("numpy", "matplotlib", "IPython", "ipykernel", "json", "helpers"):
        assert policy.refuses(allowed) is None, allowed
    for refused in ("scipy", "pinocchio", "eigenpy", "example_robot_data", "grader", "pytest", "hypothesis"):
        assert policy.refuses(refused) == ("forbidden" if refused == "pinocchio" else "unavailable"), refused


def test_own_modules_named_like_a_library_the_kernel_lacks_or_a_forbidden_one_are_not_the_students(tmp_path):
    for name in ("eigenpy", "scipy", "example_robot_data", "pinocchio", "helpers"):
        (tmp_path / name).mkdir()
        (tmp_path / name / "__init__.py").write_text("")
    policy = import_policy(find_kernel_env(), FORBIDDEN_IMPORTS, tmp_path)
    assert policy.refuses("helpers") is None
    for library in ("eigenpy", "scipy", "example_robot_data", "pinocchio"):
        assert policy.refuses(library), library


def test_a_forbidden_notebook_raises_with_every_use_named():
    nb = nb_of("import numpy as np", "import pinocchio as pin", "from scipy.spatial.transform import Rotation")
    with pytest.raises(ForbiddenImportError) as info:
        check_imports(nb, FORBIDDING)
    assert info.value.status is Status.FORBIDDEN
    assert "code cell 2 (`import pinocchio as pin`), line 1 uses pinocchio" in str(info.value)
    assert "code cell 3 (`from scipy.spatial.transform import Rotation`), line 1 uses scipy.spatial.transform" in str(
        info.value)
    check_imports(nb_of("import numpy as np"), FORBIDDING)  # allowed code: no error
