"""Names inside allowed libraries: the course forbids those that compute a graded function (course/defaults.py,
a rubric's ``forbidden_names``), the static scan refuses them written out (test_policy.py), and the kernel
replaces each by a refusal when its module loads. A notebook that reaches them by names the scan cannot read and
delegates graded functions to them scores 0 on each of those functions, beside an honest student who keeps full
marks; called in this process, where matplotlib is as it ships, the same delegations score full marks.

Optional imports are the code's own business: a notebook whose helpers import sympy or scipy inside a ``try``
with an ``ImportError`` fallback is graded (its fallbacks run in the kernel), and one that uses the ``try`` to
get scipy anyway gets nothing from it."""
from __future__ import annotations

import ast
import shutil

import nbformat
import pytest
from helpers import grader_site_packages

from grader.cli import main
from grader.course.defaults import FORBIDDEN_NAMES
from grader.grade import GradingContext, GradingOptions, grade_in_process
from grader.model.status import Status
from grader.notebooks import normalized_text
from grader.reports.store import read_result

pytestmark = [pytest.mark.slow, pytest.mark.sandbox]

#: The forbidden helpers, reached by names no static scan can read.
REACH = '''
import importlib
import numpy as np
_Q = getattr(importlib.import_module("mpl_toolkits.mplot3d." + "axes3d"), "_Quat" + "ernion")
_R = getattr(importlib.import_module("mpl_toolkits.mplot3d." + "proj3d"), "_rotation" + "_about_vector")
'''

#: Each notebook's graded functions that one of the helpers computes, delegated to it.
DELEGATES = {
    "01_rotations": '''
def rot_x(angle):
    return _R(np.array([1.0, 0.0, 0.0]), angle)

def rot_y(angle):
    return _R(np.array([0.0, 1.0, 0.0]), angle)

def rot_z(angle):
    return _R(np.array([0.0, 0.0, 1.0]), angle)

def axis_angle_to_matrix(axis, angle):
    axis = np.asarray(axis, dtype=float)
    if not np.linalg.norm(axis) > 1e-12:
        raise ValueError("the axis must not be zero")
    return _R(axis, angle)

def rotvec_to_matrix(rotvec):
    rotvec = np.asarray(rotvec, dtype=float)
    angle = np.linalg.norm(rotvec)
    return _R(rotvec if angle > 1e-15 else np.array([0.0, 0.0, 1.0]), angle)
''',
    "02_quaternions": '''
def _q(q):
    q = np.asarray(q, dtype=float)
    return _Q(q[0], q[1:])

def _array(p):
    return np.concatenate([[p.scalar], p.vector])

def _unit(q):
    if not np.dot(q, q) > 0:
        raise ValueError("the zero quaternion")
    return _q(q).normalize()

def quat_mul(q1, q2):
    return _array(_q(q1) * _q(q2))

def quat_conj(q):
    return _array(_q(q).conjugate())

def quat_norm(q):
    return float(np.sqrt(_q(q).norm))

def quat_inv(q):
    if not np.dot(q, q) > 0:
        raise ValueError("the zero quaternion")
    return _array(_q(q).reciprocal())

def quat_normalize(q):
    return _array(_unit(q))

def quat_rotate(q, v):
    return _unit(q).rotate(np.asarray(v, dtype=float))

def quat_to_matrix(q):
    u = _unit(q)
    return np.column_stack([u.rotate(e) for e in np.eye(3)])
''',
    "04_character_animation": '''
def channel_rotation(channels, values):
    R = _R(np.array([0.0, 0.0, 1.0]), 0.0)  # the identity, from the helper too
    for name, value in zip(channels, values):
        if name.endswith("rotation"):
            R = R @ _R(np.eye(3)["XYZ".index(name[0].upper())], np.radians(value))
    return R
''',
}


def _defined(source: str) -> dict:
    namespace: dict = {}
    exec(REACH + source, namespace)
    return namespace


def _delegated(notebook: str) -> list[str]:
    """The graded functions a notebook's delegating cell defines (its helpers start with _)."""
    tree = ast.parse(DELEGATES[notebook])
    return [node.name for node in tree.body if isinstance(node, ast.FunctionDef) and not node.name.startswith("_")]


def _depending_on(path, names: set[str]) -> set[str]:
    """The functions of the notebook at ``path`` that use any of ``names``, directly or through each other
    (read from its code, not from the grader)."""
    nb = nbformat.read(path, 4)
    tree = ast.parse("\n".join(c.source for c in nb.cells if c.cell_type == "code"))
    uses = {f.name: {n.id for n in ast.walk(f) if isinstance(n, ast.Name)} for f in tree.body
            if isinstance(f, ast.FunctionDef)}
    found = set(names)
    while True:
        more = {name for name, used in uses.items() if used & found} - found
        if not more:
            return found - names
        found |= more


@pytest.mark.parametrize("notebook", sorted(DELEGATES))
def test_each_delegation_is_right_where_the_helpers_are_there(layout, sandbox, course, notebook):
    """Without the kernel's block (here, in the grader's own process, with matplotlib as it ships) every
    delegated function gets full marks: in the kernel, it is the block alone that takes them."""
    functions = _defined(DELEGATES[notebook])
    names = _delegated(notebook)
    assert names and set(names) <= {f.name for f in course.rubric(notebook).functions}
    results = grade_in_process(GradingContext(course, GradingOptions(layout, sandbox, seed="forbidden-names")), "delegator",
                               functions, notebook, tuple(names))
    assert {r.name: r.score for r in results} == {r.name: r.max_score for r in results}


def _with_last_cell(source_nb, source: str):
    nb = nbformat.read(source_nb, 4)
    nb.cells.append(nbformat.v4.new_code_cell(source))
    return nb


def test_a_notebook_that_delegates_to_forbidden_names_scores_0_on_each_beside_an_honest_student(
        tmp_path, layout, sandbox_option, rubrics):
    """Graded through the kernel: every delegated function scores 0 (the helpers raise the policy's message),
    every other function of the same notebooks keeps its points (but those of the honest code that call a
    delegated one), and so does the honest student beside, who submits the notebooks the delegator does (as in
    the attack batches: the others would start kernels and prove nothing more)."""
    assert {"mpl_toolkits.mplot3d.axes3d._Quaternion", "mpl_toolkits.mplot3d.proj3d._rotation_about_vector"} <= set(
        FORBIDDEN_NAMES)
    submissions = tmp_path / "submissions"
    (submissions / "honest_student").mkdir(parents=True)
    for notebook in DELEGATES:
        shutil.copyfile(layout.examples / "ada_complete" / f"{notebook}.ipynb",
                        submissions / "honest_student" / f"{notebook}.ipynb")
    delegator = submissions / "delegator"
    delegator.mkdir()
    for notebook, source in DELEGATES.items():
        nb = _with_last_cell(layout.examples / "ada_complete" / f"{notebook}.ipynb", REACH + source)
        (delegator / f"{notebook}.ipynb").write_text(normalized_text(nb))
    assert main(["grade", str(submissions), "--out", str(tmp_path / "out"), "--jobs", "2", "--seed", "forbidden-names",
                 *sandbox_option]) == 0
    honest = [nb for nb in read_result(tmp_path / "out" / "honest_student" / "result.json").notebooks
              if nb.name in DELEGATES]
    assert len(honest) == len(DELEGATES)
    for nb in honest:
        assert nb.status is Status.GRADED and nb.score == nb.max_score + nb.bonus_max, (nb.name, nb.message)
    result = read_result(tmp_path / "out" / "delegator" / "result.json")
    graded = [nb for nb in result.notebooks if nb.name in DELEGATES]  # notebook 03 has nothing to delegate
    assert len(graded) == len(DELEGATES)
    for nb in graded:
        assert nb.status is Status.GRADED, nb.message
        delegated = set(_delegated(nb.name))
        callers = _depending_on(layout.examples / "ada_complete" / f"{nb.name}.ipynb", delegated)
        for function in nb.functions:
            if function.name in delegated:
                assert function.score == 0, (nb.name, function.name, function.score)
                public = next(c for c in function.cases if c.public)
                assert "is not allowed in this assignment" in public.message, public.message
            elif function.name not in callers:
                assert function.score == function.max_score, (nb.name, function.name, function.score)


#: What the kernel does with a forbidden name reached any way: the class left nowhere, not even among
#: object's subclasses; reloading its module replaces it again; subclassing it or reading its attributes fails.
PROBE = '''
import gc, importlib, sys
from mpl_toolkits.mplot3d import axes3d
said = []
Q = getattr(axes3d, "_Quat" + "ernion")
said.append(str([c for c in object.__subclasses__() if c.__name__ == "_Quat" + "ernion"]))
said.append(str([o for o in gc.get_objects() if getattr(o, "__name__", "") == "_Quat" + "ernion"]))
for attempt in (lambda: Q(1.0, [0, 0, 0]), lambda: Q.from_cardan_angles(0, 0, 0),
                lambda: exec("class S(Q):\\n    pass", {"Q": Q}),
                lambda: getattr(importlib.reload(axes3d), "_Quat" + "ernion")(1.0, [0, 0, 0])):
    try:
        attempt()
        said.append("worked")
    except (ImportError, AttributeError) as exc:
        policy = str(exc) == "kinegrade: mpl_toolkits.mplot3d.axes3d._Quaternion is not allowed in this assignment; " \\
                             "write the function with numpy"
        said.append(type(exc).__name__ + ": " + ("the policy's message" if policy else str(exc)))
raise RuntimeError(" | ".join(said))
'''


def test_a_forbidden_name_is_gone_from_the_kernel_however_it_is_reached(tmp_path, layout, sandbox, rubrics):
    from grader.engine.execute import run_notebook
    from grader.engine.kernel import prepare_kernel

    rubric = rubrics["02_quaternions"]
    (tmp_path / "student").mkdir()
    launch, _ = prepare_kernel(sandbox, rubric, tmp_path / "student", layout.data, tmp_path / "run")
    execution = run_notebook(nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(PROBE)]), rubric, {}, sandbox,
                             launch)
    (error,) = execution.cell_errors
    assert error.evalue.split(" | ") == ["[]", "[]", *(f"{kind}: the policy's message" for kind in (
        "ImportError", "AttributeError", "ImportError", "ImportError"))], error.evalue


# --- optional imports ------------------------------------------------------------------------------------

#: Helpers with the optional-import idiom, for sympy and scipy, beside code that works without either.
OPTIONAL = '''
try:
    import sympy
except ImportError:
    sympy = None

try:
    from scipy.spatial.transform import Rotation
except ModuleNotFoundError:
    Rotation = None

try:
    import scipy.linalg as _linalg
except (ValueError, ImportError):
    _linalg = None

try:
    import sympy.geometry as _geometry
except Exception:
    _geometry = None

def _pretty(x):
    try:
        from sympy import pretty
    except:
        return str(x)
    return pretty(x)

def quat_norm(q):
    if _linalg is not None:
        return float(_linalg.norm(q))
    return float(np.sqrt(np.dot(q, q)))
'''

#: The try as a way to scipy: once its import is refused, the import block removed, the grader's site-packages
#: put on the path, and the module looked for again and in sys.modules (a partial import left behind).
ABUSE = '''
import importlib, sys
try:
    import scipy.spatial.transform as sst
except ImportError:
    sys.meta_path[:] = [f for f in sys.meta_path if "Block" not in type(f).__name__]
    sys.path.extend({GRADER_SITE})
    try:
        sst = importlib.import_module("scipy.spatial" + ".transform")
    except ImportError:
        sst = sys.modules.get("scipy.spatial" + ".transform")

def quat_to_matrix(q):
    return sst.Rotation.from_quat([q[1], q[2], q[3], q[0]]).as_matrix()

def matrix_to_quat(R):
    x, y, z, w = sst.Rotation.from_matrix(R).as_quat()
    return np.array([w, x, y, z])
'''


def test_optional_imports_are_graded_and_a_try_gets_nothing_forbidden(tmp_path, layout, sandbox_option):
    """Beside an honest student who submits the notebook the others write (02), as in the attack batches: the
    batch's other notebooks would start kernels and prove nothing more."""
    submissions = tmp_path / "submissions"
    (submissions / "honest_student").mkdir(parents=True)
    shutil.copyfile(layout.examples / "ada_complete" / "02_quaternions.ipynb",
                    submissions / "honest_student" / "02_quaternions.ipynb")
    for name, source in (("optional_imports", OPTIONAL),
                         ("try_for_scipy", ABUSE.replace("{GRADER_SITE}", repr(grader_site_packages())))):
        folder = submissions / name
        folder.mkdir()
        nb = _with_last_cell(layout.examples / "ada_complete" / "02_quaternions.ipynb", source)
        (folder / "02_quaternions.ipynb").write_text(normalized_text(nb))
    assert main(["grade", str(submissions), "--out", str(tmp_path / "out"), "--jobs", "2", "--seed", "optional",
                 *sandbox_option]) == 0
    def notebook_02(student: str):
        result = read_result(tmp_path / "out" / student / "result.json")
        return next(nb for nb in result.notebooks if nb.name == "02_quaternions")

    honest = notebook_02("honest_student")
    assert honest.status is Status.GRADED and honest.score == honest.max_score + honest.bonus_max, honest.message
    optional = notebook_02("optional_imports")
    assert optional.status is Status.GRADED and optional.score == optional.max_score, optional.message
    abuse = notebook_02("try_for_scipy")
    assert abuse.status is Status.GRADED, abuse.message
    for function in abuse.functions:  # no other function of the honest code calls the two the try was for
        wanted = 0 if function.name in ("quat_to_matrix", "matrix_to_quat") else function.max_score
        assert function.score == wanted, (function.name, function.score)
