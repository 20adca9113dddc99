"""The import policy: an allowlist (the standard library, the kernel environment's modules, the student's own)
minus the rubric's forbidden modules, and its static half, run on the notebook before any kernel."""
from __future__ import annotations

import keyword
import sys

import nbformat
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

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


@pytest.mark.slow  # seconds of computing: make test-fast leaves it out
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


# --- names inside allowed modules --------------------------------------------------------------------------

QUATERNION = "mpl_toolkits.mplot3d.axes3d._Quaternion"
#: The kernel's allowlist and the course's forbidden names (course/defaults.py), with a public name as well.
NAMING = ImportPolicy(KERNEL.allowed | {"mpl_toolkits"}, FORBIDDEN_IMPORTS,
                      (QUATERNION, "mpl_toolkits.mplot3d.proj3d._rotation_about_vector", "matplotlib.transforms.Affine2D"))


@pytest.mark.parametrize("source,name", [
    ("from mpl_toolkits.mplot3d.axes3d import _Quaternion", QUATERNION),
    ("from mpl_toolkits.mplot3d.axes3d import _Quaternion as Q", QUATERNION),
    ("import mpl_toolkits.mplot3d.axes3d\nq = mpl_toolkits.mplot3d.axes3d._Quaternion(1, [0, 0, 0])", QUATERNION),
    ("from mpl_toolkits.mplot3d import axes3d\nq = axes3d._Quaternion(1, [0, 0, 0])", QUATERNION),
    ("from mpl_toolkits.mplot3d import axes3d as a3\nq = a3._Quaternion.from_cardan_angles(0, 0, 0)", QUATERNION),
    ("import mpl_toolkits.mplot3d.axes3d as a3\nQ = getattr(a3, '_Quaternion')", QUATERNION),
    ("from mpl_toolkits import mplot3d\nmplot3d.axes3d._Quaternion", QUATERNION),
    ("import importlib\nm = importlib.import_module('mpl_toolkits.mplot3d.axes3d')\nm._Quaternion", QUATERNION),
    ("m = __import__('mpl_toolkits.mplot3d.axes3d', fromlist=['x'])\nm._Quaternion", QUATERNION),
    ("from mpl_toolkits.mplot3d import axes3d\nx = axes3d\ny = x\ny._Quaternion", QUATERNION),
    ("from mpl_toolkits.mplot3d import axes3d\nvars(axes3d)['_Quaternion']", QUATERNION),
    ("from mpl_toolkits.mplot3d import axes3d\naxes3d.__dict__['_Quaternion']", QUATERNION),
    ("exec('from mpl_toolkits.mplot3d.axes3d import _Quaternion')", QUATERNION),
    ("from mpl_toolkits.mplot3d import proj3d as p\nR = p._rotation_about_vector([0, 0, 1], 1.0)",
     "mpl_toolkits.mplot3d.proj3d._rotation_about_vector"),
    ("from matplotlib.transforms import *\nT = Affine2D().rotate(1.0)", "matplotlib.transforms.Affine2D"),
    ("import matplotlib.transforms as mt\nrotate = mt.Affine2D.rotate", "matplotlib.transforms.Affine2D"),
])
def test_forbidden_names_are_found_however_they_are_reached(source, name):
    violations = find_forbidden_imports(nb_of("import numpy as np", source), NAMING)
    assert [(v.cell, v.module, v.reason) for v in violations] == [(1, name, "forbidden")]
    assert f"uses {name}, which this assignment does not allow" in violations[0].message()


@pytest.mark.parametrize("source", [
    "from mpl_toolkits.mplot3d import axes3d\nax = axes3d.Axes3D",
    "from mpl_toolkits.mplot3d import Axes3D",
    "_Quaternion = 1\nq = _Quaternion",
    "q = self._Quaternion",
    "q = getattr(thing, '_Quaternion')",
    "axes3d = {}\nq = axes3d['_Quaternion']",
    "from matplotlib import transforms\nt = transforms.Bbox",
    "from mpl_toolkits.mplot3d.axes3d import *\n_Quaternion = 1\nq = _Quaternion",  # a star import binds no _name
])
def test_other_names_of_the_same_modules_pass(source):
    assert find_forbidden_imports(nb_of("import numpy as np", source), NAMING) == []


#: Names a route below uses for itself: an alias named like one would change what the route means.
_TAKEN = {"q", "vars", "getattr", "importlib"}
_NAME = st.from_regex(r"[A-Za-z_][A-Za-z0-9_]{0,8}", fullmatch=True).filter(
    lambda n: not keyword.iskeyword(n) and n not in _TAKEN)


@pytest.mark.slow  # seconds of computing: make test-fast leaves it out
@settings(max_examples=100, deadline=None)
@given(alias=_NAME, other=_NAME, route=st.sampled_from([
    "from mpl_toolkits.mplot3d import axes3d as {a}\nq = {a}._Quaternion",
    "import mpl_toolkits.mplot3d.axes3d as {a}\nq = getattr({a}, '_Quaternion', None)",
    "from mpl_toolkits import mplot3d as {a}\n{b} = {a}.axes3d\nq = {b}._Quaternion",
    "import importlib\n{a} = importlib.import_module('mpl_toolkits.mplot3d.axes3d')\nq = vars({a})['_Quaternion']",
    "from mpl_toolkits.mplot3d.axes3d import _Quaternion as {a}",
    "from mpl_toolkits.mplot3d import axes3d as {a}\n{b} = {a}\nq = {b}._Quaternion.from_cardan_angles(0, 0, 0)",
]))
def test_every_alias_of_a_forbidden_name_is_resolved(alias, other, route):
    """Whatever the notebook calls the module (and a second name it gives it), the use is found; the cell
    order does not matter."""
    assume(alias != other)
    source = route.format(a=alias, b=other)
    for cells in ([source], source.split("\n")[::-1]):
        violations = find_forbidden_imports(nb_of(*cells), NAMING)
        assert {(v.module, v.reason) for v in violations} == {(QUATERNION, "forbidden")}, source


# --- imports the code guards itself --------------------------------------------------------------------------

GUARDED = [
    "try:\n    import sympy\nexcept ImportError:\n    sympy = None",
    "try:\n    import sympy\nexcept ModuleNotFoundError:\n    pass",
    "try:\n    from scipy.spatial.transform import Rotation\nexcept Exception:\n    Rotation = None",
    "try:\n    import scipy\nexcept BaseException:\n    scipy = None",
    "try:\n    import scipy.linalg\nexcept:\n    scipy = None",
    "try:\n    import sympy\nexcept (ValueError, ImportError):\n    sympy = None",
    "import builtins\ntry:\n    import sympy\nexcept builtins.ImportError:\n    sympy = None",
    "try:\n    import sympy\nexcept ValueError:\n    pass\nexcept ImportError:\n    pass",
    "try:\n    try:\n        import sympy\n    except ValueError:\n        pass\nexcept ImportError:\n    pass",
    "def f():\n    try:\n        import sympy\n    except ImportError:\n        return None\n    return sympy",
    "try:\n    if True:\n        for _ in range(1):\n            import pinocchio as pin\nexcept ImportError:\n    pin = None",
    "try:\n    class Fast:\n        import scipy.linalg as la\nexcept ImportError:\n    Fast = None",
    "try:\n    m = __import__('sympy')\nexcept ImportError:\n    m = None",
    "import importlib\ntry:\n    m = importlib.import_module('scipy.spatial.transform')\nexcept ImportError:\n    m = None",
    "try:\n    exec('import sympy')\nexcept ImportError:\n    pass",
    # names only a guarded import binds are the code's business too, wherever they are used
    "try:\n    import scipy\nexcept ImportError:\n    scipy = None\nif scipy:\n    R = scipy.spatial.transform.Rotation",
    "try:\n    import scipy.spatial.transform as sst\nexcept ImportError:\n    sst = None\nR = sst and sst.Rotation",
    "try:\n    from mpl_toolkits.mplot3d.axes3d import _Quaternion\nexcept ImportError:\n    _Quaternion = None",
]


@pytest.mark.parametrize("source", GUARDED)
def test_an_import_the_code_guards_itself_is_not_refused(source):
    """The kernel refuses it at run time and the fallback runs (test_forbidden_names.py grades that)."""
    assert find_forbidden_imports(nb_of("import numpy as np", source), NAMING) == []


@pytest.mark.parametrize("source,module", [
    ("try:\n    import sympy\nexcept ValueError:\n    pass", "sympy"),
    ("try:\n    import sympy\nexcept (TypeError, KeyError):\n    pass", "sympy"),
    ("try:\n    pass\nexcept ImportError:\n    import sympy", "sympy"),
    ("try:\n    pass\nexcept ImportError:\n    pass\nelse:\n    import sympy", "sympy"),
    ("try:\n    pass\nexcept ImportError:\n    pass\nfinally:\n    import sympy", "sympy"),
    ("try:\n    def f():\n        import sympy\nexcept ImportError:\n    pass", "sympy"),  # runs when called
    ("try:\n    f = lambda: __import__('sympy')\nexcept ImportError:\n    pass", "sympy"),
    ("try:\n    import pinocchio\nfinally:\n    pass", "pinocchio"),
    ("try:\n    import sympy\nexcept ImportError:\n    import scipy", "scipy"),
    # a guarded import does not excuse the same module used through an unguarded one
    ("import scipy\ntry:\n    import scipy.linalg\nexcept ImportError:\n    pass\nR = scipy.spatial.transform.Rotation",
     "scipy"),
    # nor does a guarded import the policy allows: it binds its names in the kernel, and their uses count
    ("try:\n    from mpl_toolkits.mplot3d import axes3d\nexcept ImportError:\n    axes3d = None\nQ = axes3d._Quaternion",
     QUATERNION),
    ("import importlib\ntry:\n    m = importlib.import_module('mpl_toolkits.mplot3d.axes3d')\nexcept ImportError:\n"
     "    m = None\nQ = getattr(m, '_Quaternion')", QUATERNION),
])
def test_an_import_outside_a_guarding_try_is_refused(source, module):
    violations = find_forbidden_imports(nb_of("import numpy as np", source), NAMING)
    assert [v.module for v in violations][:1] == [module], violations


@pytest.mark.slow  # seconds of computing: make test-fast leaves it out
@settings(max_examples=100, deadline=None)
@given(handlers=st.lists(st.lists(st.sampled_from(["ValueError", "KeyError", "OSError", "LookupError", "ImportError",
                                                   "ModuleNotFoundError", "Exception", "BaseException"]),
                                  min_size=1, max_size=3), min_size=1, max_size=3),
       module=st.sampled_from(["sympy", "scipy.spatial.transform", "pinocchio", "mpl_toolkits.mplot3d.axes3d._Quaternion"]))
def test_a_try_guards_an_import_exactly_when_one_of_its_handlers_catches_a_failed_import(handlers, module):
    parent, _, name = module.rpartition(".")
    statement = f"from {parent} import {name}" if name.startswith("_") else f"import {module}"
    source = "try:\n    " + statement + "".join(f"\nexcept ({', '.join(kinds)},):\n    pass" for kinds in handlers)
    catches = any(set(kinds) & {"ImportError", "ModuleNotFoundError", "Exception", "BaseException"} for kinds in handlers)
    assert (find_forbidden_imports(nb_of(source), NAMING) == []) == catches, source


@settings(max_examples=25, deadline=None)
@given(st.lists(st.text(alphabet="ab%\n =x\u20ac\U0001d535", min_size=0, max_size=3000), min_size=1, max_size=40))
def test_the_memory_of_transformed_cells_stays_within_its_bytes_and_answers_as_the_transformation(sources):
    """Bounded by bytes, not by entries: long or wide (non-ASCII) cells cannot grow it past its budget, and a
    remembered text gives what the transformation gives."""
    from grader.engine import policy

    memory = policy._Remembered(64 * 1024)
    for source in sources + sources[::-1]:
        assert memory(source) == policy._transformed(source)
        held = sum(sys.getsizeof(k) + sys.getsizeof(v) for k, (v, _) in memory._texts.items())
        assert held == memory.used <= memory.budget
        assert all(size <= memory.budget // 16 for _, size in memory._texts.values())
