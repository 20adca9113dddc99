"""The library panel: code from the libraries students copy, pasted into the released notebooks as students.

Each :class:`Adapter` is one graded function of a notebook written the way a student who copies from a
library writes it: the library's own definitions pasted above (:mod:`pasted`, from the installed
package's source files), and the graded function's body a thin adapter that meets the notebook's
contract honestly (argument order, [w, x, y, z] already in all five libraries, uppercase intrinsic Euler
orders as scipy names them, the ValueError the contract asks for where the library divides by zero,
the angle range the contract fixes). An adapter never does the library's work itself.

A panel student is one library's pasted code and adapters in one notebook: :func:`panel_notebook` makes
it from ``assignments/<notebook>.ipynb``. The verdicts live in tests/data/library_panel.toml, and
docs/audit.md shows them as a table (``python tests/library_panel.py`` writes it).
"""
from __future__ import annotations

import ast
import functools
import importlib
import symtable
import sys
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

import nbformat
from pasted import Imported, Pasted, paste, rename

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "tests" / "data" / "library_panel.toml"
DOCS = ROOT / "docs" / "audit.md"
#: The docs table sits between these two lines of docs/audit.md.
BEGIN, END = "<!-- library panel: begin (python tests/library_panel.py writes it) -->", "<!-- library panel: end -->"

#: The first words of the cell that holds a panel notebook's pasted library code.
PASTED = "# Pasted from"
#: The panel's libraries: distribution name -> top-level package.
LIBRARIES = {"transforms3d": "transforms3d", "pyquaternion": "pyquaternion", "pytransform3d": "pytransform3d",
             "transformations": "transformations", "bvh": "bvh"}


@dataclass(frozen=True)
class Adapter:
    """A graded function written with a library: ``uses`` are the library's definitions it calls
    ("module:name"), ``source`` the function as the student writes it (its body goes into the notebook)."""

    library: str
    notebook: str
    uses: tuple[str, ...]
    source: str

    @property
    def function(self) -> str:
        node = ast.parse(self.source).body[0]
        assert isinstance(node, ast.FunctionDef)
        return node.name

    @property
    def library_functions(self) -> str:
        """What the adapter calls, named from the package down ("euler.euler2mat", "Quaternion.slerp")."""
        shown = []
        for use in self.uses:
            module, _, name = use.partition(":")
            inner = module.removeprefix(LIBRARIES[self.library]).removeprefix(".")
            shown.append(f"`{inner}.{name}`" if inner else f"`{name}`")
        return ", ".join(shown)


def _adapters(library: str, notebook: str, uses: dict[str, tuple[str, ...]], sources: str) -> list[Adapter]:
    """One Adapter per function defined in ``sources``, using what ``uses`` names for it."""
    for use in {u for used in uses.values() for u in used}:  # what is shown must be what is there
        module, _, name = use.partition(":")
        functools.reduce(getattr, name.split("."), importlib.import_module(module))
    found = []
    for node in ast.parse(sources).body:
        assert isinstance(node, ast.FunctionDef), "adapters are functions"
        found.append(Adapter(library, notebook, uses[node.name], ast.get_source_segment(sources, node) or ""))
    assert {a.function for a in found} == set(uses), f"{library}/{notebook}: adapters and uses differ"
    return found


T3D = "transforms3d"
_t3d_euler = f"{T3D}.euler:euler2mat", f"{T3D}.euler:mat2euler"
TRANSFORMS3D = [
    *_adapters(T3D, "01_rotations", {
        "euler_to_matrix": (_t3d_euler[0],), "matrix_to_euler": (_t3d_euler[1],),
        "axis_angle_to_matrix": (f"{T3D}.axangles:axangle2mat",), "matrix_to_axis_angle": (f"{T3D}.axangles:mat2axangle",),
        "rotvec_to_matrix": (f"{T3D}.axangles:axangle2mat",), "matrix_to_rotvec": (f"{T3D}.axangles:mat2axangle",)}, '''
def euler_to_matrix(angles, order):
    # transforms3d names orders 'r' + axes (rotating: intrinsic) or 's' + axes (static: extrinsic)
    return euler2mat(*angles, axes=("r" if order.isupper() else "s") + order.lower())

def matrix_to_euler(R, order):
    return np.array(mat2euler(R, axes=("r" if order.isupper() else "s") + order.lower()))

def axis_angle_to_matrix(axis, angle):
    if not np.any(axis):
        raise ValueError("axis_angle_to_matrix: the axis is zero")
    return axangle2mat(axis, angle)

def matrix_to_axis_angle(R):
    axis, angle = mat2axangle(R)
    return (-axis, -angle) if angle < 0 else (axis, angle)  # the contract's angle is in [0, pi]

def rotvec_to_matrix(rotvec):
    angle = np.linalg.norm(rotvec)
    return axangle2mat(rotvec, angle) if angle > 0 else np.eye(3)

def matrix_to_rotvec(R):
    axis, angle = mat2axangle(R)
    return axis * angle
'''),
    *_adapters(T3D, "02_quaternions", {
        "quat_mul": (f"{T3D}.quaternions:qmult",), "quat_conj": (f"{T3D}.quaternions:qconjugate",),
        "quat_norm": (f"{T3D}.quaternions:qnorm",), "quat_inv": (f"{T3D}.quaternions:qinverse",),
        "quat_from_axis_angle": (f"{T3D}.quaternions:axangle2quat",),
        "quat_to_axis_angle": (f"{T3D}.quaternions:quat2axangle",),
        "quat_rotate": (f"{T3D}.quaternions:rotate_vector",), "quat_to_matrix": (f"{T3D}.quaternions:quat2mat",),
        "matrix_to_quat": (f"{T3D}.quaternions:mat2quat",)}, '''
def quat_mul(q1, q2):
    return qmult(q1, q2)

def quat_conj(q):
    return qconjugate(q)

def quat_norm(q):
    return float(qnorm(q))

def quat_inv(q):
    if not np.any(q):
        raise ValueError("quat_inv: the zero quaternion has no inverse")
    return qinverse(q)

def quat_from_axis_angle(axis, angle):
    if not np.any(axis):
        raise ValueError("quat_from_axis_angle: the axis is zero")
    return axangle2quat(axis, angle)

def quat_to_axis_angle(q):
    axis, angle = quat2axangle(q)  # angle in [0, 2 pi]
    return (-axis, 2 * np.pi - angle) if angle > np.pi else (axis, angle)

def quat_rotate(q, v):
    return rotate_vector(v, q, is_normalized=False)

def quat_to_matrix(q):
    return quat2mat(q)

def matrix_to_quat(R):
    return mat2quat(np.asarray(R, dtype=float))
'''),
    *_adapters(T3D, "03_forward_kinematics", {"make_transform": (f"{T3D}.affines:compose",)}, '''
def make_transform(R, t):
    return compose(t, R, np.ones(3))
'''),
    *_adapters(T3D, "04_character_animation", {"channel_rotation": (_t3d_euler[0],)}, '''
def channel_rotation(channels, values):
    axes = "".join(c[0] for c in channels if c.endswith("rotation"))
    angles = [np.radians(v) for c, v in zip(channels, values) if c.endswith("rotation")]
    if not axes:
        return np.eye(3)
    # fewer than three channels: the missing axes at angle 0 complete a sequence transforms3d knows
    missing = [a for a in "XYZ" if a not in axes]
    return euler2mat(*angles, *[0.0] * (3 - len(axes)), axes="r" + (axes + "".join(missing))[:3].lower())
'''),
]

PYQ = "pyquaternion"


def _q(*members: str) -> tuple[str, ...]:
    return tuple(f"{PYQ}:Quaternion.{m}" for m in members)


PYQUATERNION = [
    *_adapters(PYQ, "02_quaternions", {
        "quat_mul": _q("__mul__"), "quat_left_matrix": _q("_q_matrix"), "quat_right_matrix": _q("_q_bar_matrix"),
        "quat_conj": _q("conjugate"), "quat_norm": _q("norm"), "quat_inv": _q("inverse"),
        "quat_normalize": _q("normalised"), "quat_from_axis_angle": _q("_from_axis_angle"),
        "quat_to_axis_angle": _q("axis", "angle"), "quat_rotate": _q("rotate"), "quat_to_matrix": _q("rotation_matrix"),
        "matrix_to_quat": _q("_from_matrix"), "quat_slerp": _q("slerp")}, '''
def quat_mul(q1, q2):
    return (Quaternion(q1) * Quaternion(q2)).elements

def quat_left_matrix(q):
    return Quaternion(q)._q_matrix()

def quat_right_matrix(q):
    return Quaternion(q)._q_bar_matrix()

def quat_conj(q):
    return Quaternion(q).conjugate.elements

def quat_norm(q):
    return float(Quaternion(q).norm)

def quat_inv(q):
    try:
        return Quaternion(q).inverse.elements
    except ZeroDivisionError as exc:
        raise ValueError(f"quat_inv: {exc}") from exc

def quat_normalize(q):
    if not np.any(q):
        raise ValueError("quat_normalize: the zero quaternion has no direction")
    return Quaternion(q).normalised.elements

def quat_from_axis_angle(axis, angle):
    try:
        return Quaternion(axis=axis, angle=angle).elements
    except ZeroDivisionError as exc:
        raise ValueError(f"quat_from_axis_angle: {exc}") from exc

def quat_to_axis_angle(q):
    p = Quaternion(q)
    axis, angle = p.axis, p.angle  # angle in (-pi, pi], axis zero at angle 0
    if not np.any(axis):
        return np.array([1.0, 0.0, 0.0]), 0.0
    return (-axis, -angle) if angle < 0 else (axis, angle)

def quat_rotate(q, v):
    return Quaternion(q).rotate(np.asarray(v, dtype=float))

def quat_to_matrix(q):
    return Quaternion(q).rotation_matrix

def matrix_to_quat(R):
    return Quaternion(matrix=np.asarray(R, dtype=float)).elements

def quat_slerp(q0, q1, t):
    return Quaternion.slerp(Quaternion(q0), Quaternion(q1), t).elements
'''),
    *_adapters(PYQ, "04_character_animation", {"blend_poses": _q("slerp")}, '''
def blend_poses(pose_a, pose_b, t):
    (ta, qa), (tb, qb) = pose_a, pose_b
    translations = (1 - t) * np.asarray(ta, dtype=float) + t * np.asarray(tb, dtype=float)
    rotations = [Quaternion.slerp(Quaternion(a), Quaternion(b), t).elements for a, b in zip(qa, qb)]
    return translations, np.array(rotations).reshape(-1, 4)
'''),
]

P3D = "pytransform3d"
_pr, _pt = f"{P3D}.rotations", f"{P3D}.transformations"
PYTRANSFORM3D = [
    *_adapters(P3D, "01_rotations", {
        "rot_x": (f"{_pr}:active_matrix_from_angle",), "rot_y": (f"{_pr}:active_matrix_from_angle",),
        "rot_z": (f"{_pr}:active_matrix_from_angle",), "euler_to_matrix": (f"{_pr}:matrix_from_euler",),
        "matrix_to_euler": (f"{_pr}:euler_from_matrix",), "skew": (f"{_pr}:cross_product_matrix",),
        "axis_angle_to_matrix": (f"{_pr}:matrix_from_axis_angle",),
        "matrix_to_axis_angle": (f"{_pr}:axis_angle_from_matrix",),
        "rotvec_to_matrix": (f"{_pr}:matrix_from_compact_axis_angle",),
        "matrix_to_rotvec": (f"{_pr}:compact_axis_angle_from_matrix",)}, '''
def rot_x(angle):
    return active_matrix_from_angle(0, angle)

def rot_y(angle):
    return active_matrix_from_angle(1, angle)

def rot_z(angle):
    return active_matrix_from_angle(2, angle)

def euler_to_matrix(angles, order):
    i, j, k = ("xyz".index(a) for a in order.lower())
    return matrix_from_euler(angles, i, j, k, order.islower())

def matrix_to_euler(R, order):
    i, j, k = ("xyz".index(a) for a in order.lower())
    return euler_from_matrix(R, i, j, k, order.islower())

def skew(v):
    return cross_product_matrix(v)

def axis_angle_to_matrix(axis, angle):
    if not np.any(axis):
        raise ValueError("axis_angle_to_matrix: the axis is zero")
    return matrix_from_axis_angle(np.r_[axis, angle])

def matrix_to_axis_angle(R):
    a = axis_angle_from_matrix(R)
    return a[:3], a[3]

def rotvec_to_matrix(rotvec):
    return matrix_from_compact_axis_angle(rotvec)

def matrix_to_rotvec(R):
    return compact_axis_angle_from_matrix(R)
'''),
    *_adapters(P3D, "02_quaternions", {
        "quat_mul": (f"{_pr}:concatenate_quaternions",), "quat_conj": (f"{_pr}:q_conj",),
        "quat_from_axis_angle": (f"{_pr}:quaternion_from_axis_angle",),
        "quat_to_axis_angle": (f"{_pr}:axis_angle_from_quaternion",), "quat_rotate": (f"{_pr}:q_prod_vector",),
        "quat_to_matrix": (f"{_pr}:matrix_from_quaternion",), "matrix_to_quat": (f"{_pr}:quaternion_from_matrix",),
        "quat_slerp": (f"{_pr}:quaternion_slerp",)}, '''
def quat_mul(q1, q2):
    return concatenate_quaternions(q1, q2)

def quat_conj(q):
    return q_conj(q)

def quat_from_axis_angle(axis, angle):
    if not np.any(axis):
        raise ValueError("quat_from_axis_angle: the axis is zero")
    return quaternion_from_axis_angle(np.r_[axis, angle])

def quat_to_axis_angle(q):
    a = axis_angle_from_quaternion(q)
    return a[:3], a[3]

def quat_rotate(q, v):
    return q_prod_vector(q, v)

def quat_to_matrix(q):
    return matrix_from_quaternion(q)

def matrix_to_quat(R):
    return quaternion_from_matrix(R)

def quat_slerp(q0, q1, t):
    return quaternion_slerp(q0, q1, t, shortest_path=True)
'''),
    *_adapters(P3D, "03_forward_kinematics", {
        "make_transform": (f"{_pt}:transform_from",), "invert_transform": (f"{_pt}:invert_transform",),
        "transform_points": (f"{_pt}:transform", f"{_pt}:vectors_to_points"),
        "local_to_global": (f"{_pt}:transform", f"{_pt}:transform_from", f"{_pt}:vectors_to_points"),
        "global_to_local": (f"{_pt}:transform", f"{_pt}:transform_from", f"{_pt}:invert_transform",
                            f"{_pt}:vectors_to_points")}, '''
def make_transform(R, t):
    return transform_from(R, t)

def invert_transform(T):
    return invert_transform(T)

def transform_points(T, points):
    return transform(T, vectors_to_points(points))[:, :3]

def local_to_global(R, t, p_local):
    points = vectors_to_points(np.atleast_2d(p_local))
    return transform(transform_from(R, t), points)[:, :3].reshape(np.shape(p_local))

def global_to_local(R, t, p):
    points = vectors_to_points(np.atleast_2d(p))
    return transform(invert_transform(transform_from(R, t)), points)[:, :3].reshape(np.shape(p))
'''),
    *_adapters(P3D, "04_character_animation", {
        "wxyz_to_xyzw": (f"{P3D}.batch_rotations:batch_quaternion_xyzw_from_wxyz",)}, '''
def wxyz_to_xyzw(quaternions):
    return batch_quaternion_xyzw_from_wxyz(quaternions)
'''),
]

GOHLKE = "transformations"
_tt = "transformations.transformations"
TRANSFORMATIONS = [
    *_adapters(GOHLKE, "01_rotations", {
        "euler_to_matrix": (f"{_tt}:euler_matrix",), "matrix_to_euler": (f"{_tt}:euler_from_matrix",),
        "axis_angle_to_matrix": (f"{_tt}:rotation_matrix",), "matrix_to_axis_angle": (f"{_tt}:rotation_from_matrix",)}, '''
def euler_to_matrix(angles, order):
    return euler_matrix(*angles, axes=("r" if order.isupper() else "s") + order.lower())[:3, :3]

def matrix_to_euler(R, order):
    return np.array(euler_from_matrix(R, axes=("r" if order.isupper() else "s") + order.lower()))

def axis_angle_to_matrix(axis, angle):
    if not np.any(axis):
        raise ValueError("axis_angle_to_matrix: the axis is zero")
    return rotation_matrix(angle, axis)[:3, :3]

def matrix_to_axis_angle(R):
    M = np.identity(4)
    M[:3, :3] = R
    angle, direction, _ = rotation_from_matrix(M)
    return (-direction, -angle) if angle < 0 else (direction, angle)
'''),
    *_adapters(GOHLKE, "02_quaternions", {
        "quat_mul": (f"{_tt}:quaternion_multiply",), "quat_conj": (f"{_tt}:quaternion_conjugate",),
        "quat_inv": (f"{_tt}:quaternion_inverse",), "quat_from_axis_angle": (f"{_tt}:quaternion_about_axis",),
        "quat_rotate": (f"{_tt}:quaternion_matrix",), "quat_to_matrix": (f"{_tt}:quaternion_matrix",),
        "matrix_to_quat": (f"{_tt}:quaternion_from_matrix",), "quat_slerp": (f"{_tt}:quaternion_slerp",)}, '''
def quat_mul(q1, q2):
    return quaternion_multiply(q1, q2)

def quat_conj(q):
    return quaternion_conjugate(q)

def quat_inv(q):
    if not np.any(q):
        raise ValueError("quat_inv: the zero quaternion has no inverse")
    return quaternion_inverse(q)

def quat_from_axis_angle(axis, angle):
    if not np.any(axis):
        raise ValueError("quat_from_axis_angle: the axis is zero")
    return quaternion_about_axis(angle, axis)

def quat_rotate(q, v):
    return quaternion_matrix(q)[:3, :3] @ np.asarray(v, dtype=float)

def quat_to_matrix(q):
    return quaternion_matrix(q)[:3, :3]

def matrix_to_quat(R):
    M = np.identity(4)
    M[:3, :3] = R
    return quaternion_from_matrix(M)

def quat_slerp(q0, q1, t):
    return quaternion_slerp(q0, q1, t)
'''),
    *_adapters(GOHLKE, "03_forward_kinematics", {
        "make_transform": (f"{_tt}:translation_matrix", f"{_tt}:concatenate_matrices"),
        "invert_transform": (f"{_tt}:inverse_matrix",)}, '''
def make_transform(R, t):
    M = np.identity(4)
    M[:3, :3] = R
    return concatenate_matrices(translation_matrix(t), M)

def invert_transform(T):
    return inverse_matrix(T)
'''),
]

BVH = [*_adapters("bvh", "04_character_animation", {"parse_bvh": ("bvh:Bvh",)}, '''
def parse_bvh(text):
    try:
        mocap = Bvh(text)
        names, parents, offsets, channels = [], [], [], []

        def visit(node, parent):
            index = len(names)
            end_site = node.value[0] == "End"
            ends = sum(p == parent and not c for p, c in zip(parents, channels)) + 1  # the contract's suffixes
            names.append(names[parent] + "_end" + (str(ends) if ends > 1 else "") if end_site else node.value[1])
            parents.append(parent)
            offsets.append([float(v) for v in node["OFFSET"]])
            channels.append([] if end_site else list(node["CHANNELS"][1:]))
            for child in node:
                if child.value[0] in ("JOINT", "End"):
                    visit(child, index)

        visit(next(mocap.root.filter("ROOT")), -1)
        width = sum(len(c) for c in channels)
        motion = np.array(mocap.frames, dtype=float).reshape(mocap.nframes, width)
        skeleton = {"names": names, "parents": parents, "offsets": np.array(offsets), "channels": channels}
        return skeleton, motion, mocap.frame_time
    except (IndexError, LookupError, StopIteration, AttributeError, TypeError) as exc:
        raise ValueError(f"parse_bvh: not a BVH file bvh can read ({type(exc).__name__}: {exc})") from exc
''')]

PANEL: tuple[Adapter, ...] = (*TRANSFORMS3D, *PYQUATERNION, *PYTRANSFORM3D, *TRANSFORMATIONS, *BVH)
#: (library, notebook) pairs: one panel notebook each.
STUDENTS = tuple(dict.fromkeys((a.library, a.notebook) for a in PANEL))


def adapters_of(library: str, notebook: str) -> tuple[Adapter, ...]:
    return tuple(a for a in PANEL if a.library == library and a.notebook == notebook)


def version(library: str) -> str:
    return metadata.version(library)


# --- the panel notebooks --------------------------------------------------------------------------

def notebook_names(nb: nbformat.NotebookNode) -> tuple[frozenset[str], frozenset[str]]:
    """Every name the notebook's code cells bind at their top level (functions, variables, imports), and
    their import statements as lines ("import numpy as np", "from pathlib import Path")."""
    names: set[str] = set()
    imports: set[str] = set()
    for cell in nb.cells:
        if cell.cell_type != "code":
            continue
        table = symtable.symtable(cell.source, "cell", "exec")
        names |= {s.get_name() for s in table.get_symbols() if s.is_assigned() or s.is_imported()}
        for node in ast.parse(cell.source).body:
            if isinstance(node, ast.Import):
                imports |= {Imported(a.name, None, a.asname or a.name).line(a.asname or a.name) for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
                imports |= {Imported(node.module, a.name, a.asname or a.name).line(a.asname or a.name) for a in node.names}
    return frozenset(names), frozenset(imports)


def _with_body(cell_source: str, adapter: Adapter, renamed: Pasted) -> str:
    """``cell_source`` with the body of the graded function replaced by the adapter's (after its docstring)."""
    target = next(n for n in ast.parse(cell_source).body if isinstance(n, ast.FunctionDef) and n.name == adapter.function)
    mine = ast.parse(adapter.source).body[0]
    assert isinstance(mine, ast.FunctionDef)
    assert ast.dump(mine.args) == ast.dump(target.args), f"{adapter.function}: the adapter's arguments differ"
    assert [type(s) for s in target.body] == [ast.Expr, ast.Raise], f"{adapter.function}: not a released stub"
    used = {use.split(":")[1].partition(".")[0]: renamed.names[use] for use in adapter.uses}
    source = rename(adapter.source, {k: v for k, v in used.items() if k != v})
    body = "".join(line.removeprefix("    ") for line in source.splitlines(keepends=True)[mine.body[0].lineno - 1:])
    lines = cell_source.splitlines(keepends=True)
    stub = target.body[1]
    replaced = "".join("    " + line if line.strip() else line for line in body.splitlines(keepends=True))
    return "".join(lines[:stub.lineno - 1]) + replaced.rstrip("\n") + "\n" + "".join(lines[stub.end_lineno:])


def panel_notebook(library: str, notebook: str) -> nbformat.NotebookNode:
    """``assignments/<notebook>.ipynb`` as a student who copies from ``library`` fills it in: the library's
    definitions in a cell after the imports, the graded functions' bodies replaced by the adapters."""
    nb = nbformat.read(ROOT / "assignments" / f"{notebook}.ipynb", as_version=4)
    adapters = adapters_of(library, notebook)
    uses = list(dict.fromkeys(u for a in adapters for u in a.uses))
    pasted = paste(uses, *notebook_names(nb))
    renamed = ", ".join(f"{old} as {new}" for old, new in pasted.renamed.items())
    header = f"{PASTED} {library} {version(library)} (its source files, unchanged{'; renamed ' + renamed if renamed else ''})"
    for adapter in adapters:
        cell = next(c for c in nb.cells if c.cell_type == "code" and f"def {adapter.function}(" in c.source)
        cell.source = _with_body(cell.source, adapter, pasted)
    first = next(i for i, c in enumerate(nb.cells) if c.cell_type == "code")
    nb.cells.insert(first + 1, nbformat.v4.new_code_cell(f"{header}\n{pasted.source}"))
    return nb


# --- the recorded verdicts and the docs table -------------------------------------------------------

@dataclass(frozen=True)
class Verdict:
    """A row of tests/data/library_panel.toml: the independent judge's verdict on one adapter, and what
    the kit does with it (``known``: "" when the kit agrees, else why it does not yet)."""

    library: str
    function: str
    correct: bool
    why: str
    known: str = ""

    @property
    def full_marks(self) -> bool:
        """What the kit gives today: full marks when the function is correct, unless a known disagreement."""
        return self.correct != bool(self.known)


def recorded() -> tuple[dict[str, str], dict[tuple[str, str], Verdict]]:
    """(pinned versions by library, verdicts by (library, function)) from tests/data/library_panel.toml."""
    data = tomllib.loads(DATA.read_text(encoding="utf-8"))
    verdicts = {(r["library"], r["function"]): Verdict(r["library"], r["function"], r["verdict"] == "correct",
                                                        r["why"], r.get("known", ""))
                for r in data["verdict"]}
    return data["versions"], verdicts


def docs_table() -> str:
    """The Markdown table of the panel, from the recorded verdicts, between the BEGIN and END lines."""
    versions, verdicts = recorded()
    rows = [BEGIN, "", "| library | version | library function | kit function | verdict | kit | why |",
            "|---|---|---|---|---|---|---|"]
    for adapter in PANEL:
        v = verdicts[adapter.library, adapter.function]
        kit = "full marks" if v.full_marks else "loses points"
        if v.known:
            kit += f" ({v.known})"
        cells = [adapter.library, versions[adapter.library], adapter.library_functions, f"`{adapter.function}`",
                 "correct" if v.correct else "**wrong**", kit, v.why]
        rows.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    return "\n".join([*rows, "", END])


def write_docs() -> None:
    text = DOCS.read_text(encoding="utf-8")
    head, _, rest = text.partition(BEGIN)
    _, _, tail = rest.partition(END)
    DOCS.write_text(head + docs_table() + tail, encoding="utf-8")


if __name__ == "__main__":
    write_docs()
    print(f"wrote the library panel's table into {DOCS.relative_to(ROOT)}", file=sys.stderr)
