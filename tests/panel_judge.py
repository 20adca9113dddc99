"""The library panel's independent judge: is a graded function correct, by its notebook's contract?

Decided without the kit's references, cases or comparisons: expected values from scipy's ``Rotation``
and ``Slerp``, plain numpy formulas (quaternions as 2x2 complex matrices, homogeneous products) and,
for BVH text, the kit's independent reader (``grader.course.bvh_independent``, regular expressions, not the
master's tokens), on inputs of the judge's own: random ones from a fixed seed and the edges each
contract names (gimbal lock and near it, angle 0 and pi, zero axes and quaternions that must raise
ValueError, the shorter arc, near-identical rotations, BVH text as files come: CRLF, tabs, blank lines,
exponent notation, no final newline, the shipped clips). Tolerances are the rubric's.

Quaternion norms are drawn from 1e-4 to 1e4: below about 1e-7 the libraries' own zero tests (ROS tf,
transforms3d) legitimately take a quaternion for zero, and the contracts say nothing there.
"""
from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

ROOT = Path(__file__).resolve().parent.parent
SEED = 20230


@dataclass(frozen=True)
class Check:
    """One input: ``args`` for the function, and ``verify(output)``, which returns why it is wrong or ""
    (``raises``: the function must raise ValueError instead)."""

    label: str
    args: tuple
    verify: Callable[[Any], str] | None = None
    raises: bool = False


def judge(function: Callable[..., Any], checks: list[Check]) -> list[str]:
    """Every check ``function`` fails, described (an empty list: correct)."""
    failures = []
    for check in checks:
        try:
            with np.errstate(all="ignore"):
                got = function(*_copies(check.args))
        except Exception as exc:  # a function under judgement may raise anything
            if not (check.raises and isinstance(exc, ValueError)):
                failures.append(f"{check.label}: raised {type(exc).__name__}: {str(exc)[:80]}")
            continue
        if check.raises:
            failures.append(f"{check.label}: returned instead of raising ValueError")
            continue
        assert check.verify is not None
        try:
            why = check.verify(got)
        except Exception as exc:  # an output of the wrong kind
            why = f"unusable output ({type(exc).__name__}: {str(exc)[:60]})"
        if why:
            failures.append(f"{check.label}: {why}")
    return failures


def _copies(args: tuple) -> tuple:
    return tuple(a.copy() if isinstance(a, np.ndarray) else a for a in args)


# --- comparisons, in the rubric's terms -------------------------------------------------------------

def _array(got: Any, *, want: Any, tol: float) -> str:
    got, want = np.asarray(got, dtype=float), np.asarray(want, dtype=float)
    if got.shape != want.shape:
        return f"shape {got.shape}, not {want.shape}"
    error = float(np.abs(got - want).max(initial=0.0)) if np.all(np.isfinite(got)) else np.inf
    return f"off by {error:.3g}" if error > tol * (1 + float(np.abs(want).max(initial=0.0))) else ""


def _rotation(got: Any, *, want: np.ndarray, tol: float) -> str:
    """Within ``tol`` radians: the spectral norm of the difference is 2 sin(angle / 2) for two rotations."""
    got = np.asarray(got, dtype=float)
    if got.shape != (3, 3) or not np.all(np.isfinite(got)):
        return f"not a finite (3, 3) matrix: shape {got.shape}"
    error = float(np.linalg.norm(got - want, 2))
    return f"{error:.3g} rad from the rotation" if error > tol else ""


def _quaternion(got: Any, *, want: np.ndarray, tol: float) -> str:
    """q or -q, every entry within ``tol``, and a unit quaternion."""
    got = np.asarray(got, dtype=float)
    if got.shape != (4,):
        return f"shape {got.shape}, not (4,)"
    error = min(float(np.abs(got - want).max()), float(np.abs(got + want).max()))
    if not error <= tol:
        return f"off by {error:.3g} (up to sign)"
    return "" if abs(np.linalg.norm(got) - 1) <= tol else f"norm {np.linalg.norm(got):.9g}, not 1"


def _axis_angle(got: Any, *, R: np.ndarray, tol: float) -> str:
    axis, angle = got
    axis, angle = np.asarray(axis, dtype=float), float(angle)
    if axis.shape != (3,) or abs(np.linalg.norm(axis) - 1) > tol:
        return f"the axis {axis} is not a unit (3,) vector"
    if not -tol <= angle <= np.pi + tol:
        return f"angle {angle:.9g} outside [0, pi]"
    return _rotation(Rotation.from_rotvec(axis * angle).as_matrix(), want=R, tol=tol)


def _rotvec(got: Any, *, R: np.ndarray, tol: float) -> str:
    got = np.asarray(got, dtype=float)
    if got.shape != (3,) or not np.linalg.norm(got) <= np.pi + tol:
        return f"not a rotation vector of norm <= pi: {got}"
    return _rotation(Rotation.from_rotvec(got).as_matrix(), want=R, tol=tol)


def _quaternion_angle(got: np.ndarray, want: np.ndarray) -> np.ndarray:
    """Rotation angles (...,) between unit quaternions, up to sign: 4 arcsin(|q - p| / 2), exact near 0."""
    chord = np.minimum(np.linalg.norm(got - want, axis=-1), np.linalg.norm(got + want, axis=-1))
    return 4 * np.arcsin(np.clip(chord / 2, 0.0, 1.0))


def _pose(got: Any, *, translations: np.ndarray, rotations: np.ndarray, tol: float, angle_tol: float) -> str:
    t, q = (np.asarray(x, dtype=float) for x in got)
    if t.shape != translations.shape or q.shape != rotations.shape:
        return f"shapes {t.shape} and {q.shape}, not {translations.shape} and {rotations.shape}"
    if not np.abs(t - translations).max(initial=0.0) <= tol:
        return f"translations off by {np.abs(t - translations).max():.3g}"
    norms = np.linalg.norm(q, axis=-1)
    if not np.abs(norms - 1).max(initial=0.0) <= 1e-6:
        return f"rotations not unit quaternions (norm {norms.flat[np.argmax(np.abs(norms - 1))]:.9g})"
    angle = _quaternion_angle(q / norms[..., None], rotations).max(initial=0.0)
    return f"a rotation off by {angle:.3g} rad" if not angle <= angle_tol else ""


# --- inputs ---------------------------------------------------------------------------------------

def _rng(name: str) -> np.random.Generator:
    return np.random.default_rng([SEED, *name.encode()])


def _unit(rng: np.random.Generator, n: int = 3) -> np.ndarray:
    v = rng.normal(size=n)
    return v / np.linalg.norm(v)


def _axis_matrix(axis: Any, angle: float) -> np.ndarray:
    axis = np.asarray(axis, dtype=float)
    return Rotation.from_rotvec(axis / np.linalg.norm(axis) * angle).as_matrix()


def _hard_rotations(rng: np.random.Generator) -> Iterator[tuple[str, np.ndarray]]:
    """The rotations conversions get wrong: the identity, tiny angles, pi and just below it about coordinate
    and tilted axes, small angles about random axes, and the 24 rotations with exact entries 0 and +-1."""
    yield "identity", np.eye(3)
    tilted = [np.array(a, dtype=float) for a in ([1, 1, 0], [0, -1, 1], [1, -2, 3], [-0.2, 0.1, -0.9])]
    for axis in [*np.eye(3), *tilted, _unit(rng)]:
        for angle in (1e-9, 1e-6, np.pi - 1e-9, np.pi - 1e-6, np.pi - 1e-3, np.pi):
            yield f"angle {angle:.9g} about {np.round(axis, 3)}", _axis_matrix(axis, angle)
    for exponent in range(-10, -4):
        yield f"angle 1e{exponent} about a random axis", _axis_matrix(_unit(rng), 10.0 ** exponent)
    for i, R in enumerate(Rotation.create_group("O").as_matrix()):
        yield f"exact entries #{i}", np.round(R)


def _rotations(rng: np.random.Generator, n: int = 40) -> Iterator[tuple[str, np.ndarray]]:
    yield from _hard_rotations(rng)
    for i, R in enumerate(Rotation.random(n, random_state=rng).as_matrix()):
        yield f"random rotation #{i}", R


ORDERS = tuple(o for o in ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX", "XYX", "XZX", "YXY", "YZY", "ZXZ", "ZYZ"))
ALL_ORDERS = ORDERS + tuple(o.lower() for o in ORDERS)


def _lock_angles(order: str, offset: float, rng: np.random.Generator) -> np.ndarray:
    """Angles at gimbal lock of ``order`` (middle angle +-pi/2, or 0 / pi for a repeated axis), moved by ``offset``."""
    a, c = rng.uniform(-np.pi, np.pi, size=2)
    if order[0].lower() == order[2].lower():
        middle = offset if rng.uniform() < 0.5 else np.pi - offset
    else:
        middle = rng.choice([-1.0, 1.0]) * (np.pi / 2 - offset)
    return np.array([a, middle, c])


def _quaternions(rng: np.random.Generator, n: int = 40) -> Iterator[tuple[str, np.ndarray]]:
    """Quaternions of any norm from 1e-4 to 1e4, either sign of w, and the hard rotations."""
    yield "identity", np.array([1.0, 0.0, 0.0, 0.0])
    yield "minus the identity", np.array([-1.0, 0.0, 0.0, 0.0])
    yield "angle pi (w = 0)", np.array([0.0, 0.6, 0.0, -0.8])
    yield "a tiny vector part", np.array([1.0, 1e-9, -2e-9, 0.5e-9])
    yield "w < 0", np.array([-0.5, 0.5, -0.5, 0.5]) * 3
    for i in range(n):
        q = _unit(rng, 4) * 10 ** rng.uniform(-4, 4)
        yield f"random, norm {np.linalg.norm(q):.3g} #{i}", q


def _axes(rng: np.random.Generator, n: int = 30) -> Iterator[tuple[str, np.ndarray, float]]:
    """(label, axis, angle) with axes of any norm from 1e-6 to 1e6 and the angles 0, pi, 2 pi, negative ones."""
    for axis in np.eye(3):
        for angle in (0.0, np.pi, -np.pi / 2, 2 * np.pi):
            yield f"{angle:.4g} about {axis}", axis, angle
    for i in range(n):
        axis = _unit(rng) * 10 ** rng.uniform(-6, 6)
        yield f"random axis of norm {np.linalg.norm(axis):.3g} #{i}", axis, float(rng.uniform(-2 * np.pi, 2 * np.pi))


def _complex(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q
    return np.array([[w + 1j * x, y + 1j * z], [-y + 1j * z, w - 1j * x]])


def _quaternion_of(m: np.ndarray) -> np.ndarray:
    return np.array([m[0, 0].real, m[0, 0].imag, m[0, 1].real, m[0, 1].imag])


def _hamilton(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return _quaternion_of(_complex(a) @ _complex(b))


def _scipy_quat(q: np.ndarray) -> Rotation:
    return Rotation.from_quat(np.roll(np.asarray(q, dtype=float) / np.linalg.norm(q), -1))


def _wxyz(r: Rotation) -> np.ndarray:
    return np.roll(r.as_quat(), 1, axis=-1)


def _slerp_expected(q0: np.ndarray, q1: np.ndarray, t: float) -> np.ndarray:
    return _wxyz(Slerp([0.0, 1.0], Rotation.concatenate([_scipy_quat(q0), _scipy_quat(q1)]))([t])[0])


def _slerp_pairs(rng: np.random.Generator, n: int = 30) -> Iterator[tuple[str, np.ndarray, np.ndarray, float]]:
    """(label, q0, q1, t): the shorter arc, near-identical rotations (q0.q1 above 0.99 and 0.9995), nearly
    opposite ones, equal and opposite quaternions, non-unit ones, t = 0 and 1."""
    q0 = _unit(rng, 4)
    for half_angle, what in ((0.14, "q0.q1 near 0.99"), (0.03162, "q0.q1 just above 0.9995"),
                             (0.02, "q0.q1 above 0.9995"), (1e-5, "nearly equal"), (np.pi / 2 - 5e-4, "nearly opposite")):
        q1 = _wxyz(_scipy_quat(q0) * Rotation.from_rotvec(2 * half_angle * _unit(rng)))
        q1 = q1 if q1 @ q0 > 0 else -q1
        for t in (0.2, 0.5, 0.79):
            yield f"{what}, t = {t}", q0, q1, t
            yield f"{what}, q1 on the other side, t = {t}", q0, -q1, t
    for t in (0.0, 1.0, 0.3):
        yield f"equal, t = {t}", q0, q0, t
        yield f"q1 = -q0, t = {t}", q0, -q0, t
    for i in range(n):
        a, b = _unit(rng, 4) * rng.uniform(0.3, 3.0), _unit(rng, 4) * rng.uniform(0.3, 3.0)
        yield f"random #{i}", a, b, float(rng.choice([0.0, 1.0, rng.uniform()])) if i < 6 else float(rng.uniform())


def _rigid(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    return Rotation.random(random_state=rng).as_matrix(), rng.normal(size=3) * 2


def _homogeneous(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


def _apply(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    flat = np.atleast_2d(points)
    return (np.column_stack([flat, np.ones(len(flat))]) @ T.T)[:, :3].reshape(np.shape(points))


# --- one list of checks per graded function ------------------------------------------------------------

def _euler(got: Any, *, R: np.ndarray, order: str, tol: float) -> str:
    got = np.asarray(got, dtype=float)
    if got.shape != (3,):
        return f"shape {got.shape}, not (3,)"
    return _rotation(Rotation.from_euler(order, got).as_matrix(), want=R, tol=tol)


def _axis_rotations(function: str, rng: np.random.Generator, tol: float) -> Iterator[Check]:
    for angle in (0.0, np.pi, -np.pi / 2, 1e-9, 100.0, *rng.uniform(-2 * np.pi, 2 * np.pi, size=20)):
        want = Rotation.from_euler(function[-1], angle).as_matrix()
        yield Check(f"angle {angle:.6g}", (float(angle),), partial(_rotation, want=want, tol=tol))


def _euler_to_matrix(rng: np.random.Generator, tol: float) -> Iterator[Check]:
    for order in ALL_ORDERS:
        for angles in (rng.uniform(-np.pi, np.pi, size=3), _lock_angles(order, 0.0, rng), rng.uniform(-7, 7, size=3)):
            want = Rotation.from_euler(order, angles).as_matrix()
            yield Check(f"{order} {np.round(angles, 4)}", (angles, order), partial(_rotation, want=want, tol=tol))


def _matrix_to_euler(rng: np.random.Generator, tol: float) -> Iterator[Check]:
    for order in ALL_ORDERS:
        matrices = [("random", Rotation.random(random_state=rng).as_matrix()), ("identity", np.eye(3))]
        for offset in (0.0, 1e-12, 1e-9, 1e-6):
            locked = Rotation.from_euler(order, _lock_angles(order, offset, rng)).as_matrix()
            matrices.append((f"gimbal lock + {offset:g}", locked))
        quarter_turns = np.round(_lock_angles(order, 0.0, rng) / (np.pi / 2)) * np.pi / 2
        matrices.append(("gimbal lock, exact entries", np.round(Rotation.from_euler(order, quarter_turns).as_matrix())))
        for what, R in matrices:
            yield Check(f"{order} {what}", (R, order), partial(_euler, R=R, order=order, tol=tol))


def _axis_angle_inputs(function: str, rng: np.random.Generator, tol: float) -> Iterator[Check]:
    yield Check("a zero axis", (np.zeros(3), 0.5), raises=True)
    for label, axis, angle in _axes(rng):
        r = Rotation.from_rotvec(axis / np.linalg.norm(axis) * angle)
        if function == "axis_angle_to_matrix":
            yield Check(label, (axis, angle), partial(_rotation, want=r.as_matrix(), tol=tol))
        else:
            yield Check(label, (axis, angle), partial(_quaternion, want=_wxyz(r), tol=tol))


def _from_matrix(function: str, rng: np.random.Generator, tol: float) -> Iterator[Check]:
    for label, R in _rotations(rng):
        if function == "matrix_to_axis_angle":
            yield Check(label, (R,), partial(_axis_angle, R=R, tol=tol))
        elif function == "matrix_to_rotvec":
            yield Check(label, (R,), partial(_rotvec, R=R, tol=tol))
        else:
            yield Check(label, (R,), partial(_quaternion, want=_wxyz(Rotation.from_matrix(R)), tol=tol))


def _rotvec_to_matrix(rng: np.random.Generator, tol: float) -> Iterator[Check]:
    yield Check("zero", (np.zeros(3),), partial(_rotation, want=np.eye(3), tol=tol))
    for label, axis, angle in _axes(rng):
        rotvec = axis / np.linalg.norm(axis) * angle
        yield Check(label, (rotvec,), partial(_rotation, want=Rotation.from_rotvec(rotvec).as_matrix(), tol=tol))


def _algebra_expected(function: str, a: np.ndarray, b: np.ndarray) -> Any:
    """Quaternion algebra through 2x2 complex matrices (the masters multiply components)."""
    norm = float(np.sqrt(np.linalg.det(_complex(a)).real))
    conj = _complex(a).conj().T
    return {"quat_mul": lambda: _hamilton(a, b),
            "quat_left_matrix": lambda: np.column_stack([_hamilton(a, e) for e in np.eye(4)]),
            "quat_right_matrix": lambda: np.column_stack([_hamilton(e, a) for e in np.eye(4)]),
            "quat_conj": lambda: _quaternion_of(conj), "quat_norm": lambda: norm,
            "quat_inv": lambda: _quaternion_of(np.linalg.inv(_complex(a))), "quat_normalize": lambda: a / norm}[function]()


def _algebra(function: str, rng: np.random.Generator, tol: float) -> Iterator[Check]:
    if function in ("quat_inv", "quat_normalize"):
        yield Check("zero", (np.zeros(4),), raises=True)
    for i, ((_, a), (_, b)) in enumerate(zip(_quaternions(rng), _quaternions(_rng(function + "'")))):
        args = (a, b) if function == "quat_mul" else (a,)
        yield Check(f"#{i}, norm {np.linalg.norm(a):.3g}", args, partial(_array, want=_algebra_expected(function, a, b), tol=tol))


def _of_quaternion(function: str, rng: np.random.Generator, tol: float) -> Iterator[Check]:
    for label, q in _quaternions(rng):
        r = _scipy_quat(q)
        if function == "quat_to_axis_angle":
            yield Check(label, (q,), partial(_axis_angle, R=r.as_matrix(), tol=tol))
        elif function == "quat_rotate":
            v = rng.normal(size=3) * 3
            yield Check(label, (q, v), partial(_array, want=r.apply(v), tol=tol))
        else:
            yield Check(label, (q,), partial(_rotation, want=r.as_matrix(), tol=tol))


def _quat_slerp(rng: np.random.Generator, tol: float) -> Iterator[Check]:
    for label, q0, q1, t in _slerp_pairs(rng):
        yield Check(label, (q0, q1, t), partial(_quaternion, want=_slerp_expected(q0, q1, t), tol=tol))


def _transforms(function: str, rng: np.random.Generator, tol: float) -> Iterator[Check]:
    if function in ("make_transform", "invert_transform"):
        for i in range(10):
            R, t = _rigid(rng)
            args, want = ((R, t), _homogeneous(R, t)) if function == "make_transform" else (
                (_homogeneous(R, t),), np.linalg.inv(_homogeneous(R, t)))
            yield Check(f"#{i}", args, partial(_array, want=want, tol=tol))
    elif function == "transform_points":
        for n in (1, 5, 0):
            T, points = _homogeneous(*_rigid(rng)), rng.normal(size=(n, 3))
            yield Check(f"{n} points", (T, points), partial(_array, want=_apply(T, points), tol=tol))
    else:
        for shape in ((3,), (1, 3), (6, 3)):
            (R, t), points = _rigid(rng), rng.normal(size=shape)
            T = _homogeneous(R, t) if function == "local_to_global" else np.linalg.inv(_homogeneous(R, t))
            yield Check(f"points {shape}", (R, t, points), partial(_array, want=_apply(T, points), tol=tol))


def _skew(rng: np.random.Generator, tol: float) -> Iterator[Check]:
    for v in [np.zeros(3), *rng.normal(size=(10, 3))]:
        want = np.column_stack([np.cross(v, e) for e in np.eye(3)])
        yield Check(f"v = {np.round(v, 3)}", (v,), partial(_array, want=want, tol=tol))


def _channel_rotation(rng: np.random.Generator, tol: float) -> Iterator[Check]:
    for channels in _channel_lists(rng):
        values = rng.uniform(-180, 180, size=len(channels))
        axes = "".join(c[0] for c in channels if c.endswith("rotation"))
        angles = [v for c, v in zip(channels, values) if c.endswith("rotation")]
        want = Rotation.from_euler(axes, angles, degrees=True).as_matrix() if axes else np.eye(3)
        yield Check(" ".join(channels) or "no channels", (channels, values), partial(_rotation, want=want, tol=tol))


def _blend_poses(rng: np.random.Generator, tol: float, angle_tol: float) -> Iterator[Check]:
    for label, a, b, t in _pose_pairs(rng):
        translations = (1 - t) * a[0] + t * b[0]
        rotations = np.array([_slerp_expected(qa, qb, t) for qa, qb in zip(a[1], b[1])])
        yield Check(label, (a, b, t), partial(_pose, translations=translations, rotations=rotations, tol=tol,
                                              angle_tol=angle_tol))


def _wxyz_to_xyzw(rng: np.random.Generator) -> Iterator[Check]:
    for q in ([1.0, 2.0, 3.0, 4.0], [[1, 0, 0, 0], [0.5, 0.5, 0.5, 0.5]], rng.normal(size=4), rng.normal(size=(3, 4)),
              rng.normal(size=(2, 3, 4)), np.zeros((0, 4))):
        want = np.roll(np.asarray(q, dtype=float), -1, axis=-1)
        yield Check(f"{type(q).__name__} of shape {np.shape(q)}", (q,), partial(_array, want=want, tol=0.0))


def checks_for(function: str, tol: float, angle_tol: float) -> list[Check]:
    """The judge's checks of ``function`` with the rubric's tolerances (``tol``, and ``angle_tol`` for poses)."""
    rng = _rng(function)
    families: dict[str, Callable[[], Iterator[Check]]] = {
        **{f: partial(_axis_rotations, f, rng, tol) for f in ("rot_x", "rot_y", "rot_z")},
        "euler_to_matrix": partial(_euler_to_matrix, rng, tol), "matrix_to_euler": partial(_matrix_to_euler, rng, tol),
        "skew": partial(_skew, rng, tol),
        **{f: partial(_axis_angle_inputs, f, rng, tol) for f in ("axis_angle_to_matrix", "quat_from_axis_angle")},
        **{f: partial(_from_matrix, f, rng, tol) for f in ("matrix_to_axis_angle", "matrix_to_rotvec", "matrix_to_quat")},
        "rotvec_to_matrix": partial(_rotvec_to_matrix, rng, tol),
        **{f: partial(_algebra, f, rng, tol) for f in ("quat_mul", "quat_left_matrix", "quat_right_matrix", "quat_conj",
                                                       "quat_norm", "quat_inv", "quat_normalize")},
        **{f: partial(_of_quaternion, f, rng, tol) for f in ("quat_to_axis_angle", "quat_rotate", "quat_to_matrix")},
        "quat_slerp": partial(_quat_slerp, rng, tol),
        **{f: partial(_transforms, f, rng, tol) for f in ("make_transform", "invert_transform", "transform_points",
                                                          "local_to_global", "global_to_local")},
        "channel_rotation": partial(_channel_rotation, rng, tol), "blend_poses": partial(_blend_poses, rng, tol, angle_tol),
        "wxyz_to_xyzw": partial(_wxyz_to_xyzw, rng), "parse_bvh": partial(_bvh_checks, rng, tol),
    }
    if function not in families:
        raise KeyError(f"the panel's judge has no checks for {function}")
    return list(families[function]())


# --- notebook 04 ----------------------------------------------------------------------------------------

def _channel_lists(rng: np.random.Generator) -> Iterator[list[str]]:
    for order in ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX"):
        yield [a + "rotation" for a in order]
    yield []
    yield ["Yrotation"]
    yield ["Zrotation", "Xrotation"]
    yield ["Xposition", "Yposition", "Zposition", "Zrotation", "Yrotation", "Xrotation"]
    yield ["Zrotation", "Xposition", "Yrotation", "Yposition", "Xrotation", "Zposition"]
    for _ in range(10):
        yield [a + "rotation" for a in rng.permutation(list("XYZ"))]


def _pose_pairs(rng: np.random.Generator) -> Iterator[tuple[str, tuple, tuple, float]]:
    def pose(m: int) -> tuple[np.ndarray, np.ndarray]:
        return rng.normal(size=(m, 3)), np.array([_unit(rng, 4) for _ in range(m)])

    for label, q0, q1, t in _slerp_pairs(rng, n=0):
        if np.isclose(np.linalg.norm(q0), 1) and np.isclose(np.linalg.norm(q1), 1):
            a, b = pose(1), pose(1)
            yield label, (a[0], q0[None]), (b[0], q1[None]), t
    for i in range(15):
        m = int(rng.integers(1, 12))
        yield f"random, {m} joints #{i}", pose(m), pose(m), float(rng.choice([0.0, 1.0, rng.uniform()]))


def _bvh_checks(rng: np.random.Generator, tol: float) -> list[Check]:
    """The shipped clips (CRLF, no final newline) with and without a final newline, random skeletons written
    in every style, and malformed text, which must raise ValueError."""
    from grader.course.character_animation import NOTEBOOK  # its independent answers: the kit's own BVH reader
    from grader.model.cases import Case
    from grader.model.values import Raised

    def expected(text: str) -> Any:
        return NOTEBOOK.independent["parse_bvh"](Case("panel", (text,)), None)  # it reads text alone

    clips = [(p.stem, p.read_text(encoding="utf-8")) for p in sorted((ROOT / "assignments" / "data" / "bvh").glob("*.bvh"))]
    texts = [*clips, *((f"{name} with a final newline", text + "\r\n") for name, text in clips)]
    texts += [(f"random skeleton #{i}, {', '.join(style)}", _bvh_text(rng, style)) for i, style in enumerate(_STYLES * 2)]
    checks = []
    for label, text in texts:
        want = expected(text)
        assert not isinstance(want, Raised), f"{label}: the independent reader refuses it: {want}"
        checks.append(Check(label, (text,), partial(_parsed, want=want, tol=tol)))
    lines = _bvh_text(rng, ("LF",)).splitlines()
    text = "\n".join(lines) + "\n"
    for label, malformed in (("truncated in the hierarchy", text[: len(text) // 3]),
                             ("a frame missing", "\n".join(lines[:-1]) + "\n"),
                             ("a number missing in the last frame", "\n".join([*lines[:-1], lines[-1].rsplit(" ", 1)[0]]) + "\n"),
                             ("no MOTION", text.partition("MOTION")[0])):
        assert isinstance(expected(malformed), Raised), label
        checks.append(Check(label, (malformed,), raises=True))
    return checks


def _parsed(got: Any, *, want: tuple, tol: float) -> str:
    skeleton, motion, frame_time = got
    skeleton_w, motion_w, frame_time_w = want
    for key in ("names", "parents", "channels"):
        if [list(c) if isinstance(c, (list, tuple)) else c for c in skeleton[key]] != list(skeleton_w[key]):
            return f"skeleton[{key!r}] differs"
    return (_absolute(skeleton["offsets"], skeleton_w["offsets"], tol, "the offsets")
            or _absolute(motion, motion_w, tol, "the motion") or _absolute(frame_time, frame_time_w, tol, "the frame time"))


def _absolute(got: Any, want: Any, tol: float, what: str) -> str:
    got, want = np.asarray(got, dtype=float), np.asarray(want, dtype=float)
    if got.shape != want.shape:
        return f"{what}: shape {got.shape}, not {want.shape}"
    return f"{what} off by {np.abs(got - want).max():.3g}" if np.abs(got - want).max(initial=0.0) > tol else ""


#: How the judge's BVH texts are written: each a few of these at once.
_STYLES = (("LF",), ("CRLF", "no final newline"), ("tabs", "blank lines"), ("several spaces", "exponent notation"),
           ("no final newline",), ("CRLF", "tabs", "exponent notation"))


def _bvh_text(rng: np.random.Generator, style: tuple[str, ...]) -> str:
    """A random skeleton's BVH file written in ``style``: several root children, position channels after the
    rotations (also below the root), joints with one or two rotation channels, End Sites on the leaves."""
    count = int(rng.integers(3, 9))
    parents = [-1] + [int(rng.integers(0, j)) for j in range(1, count)]
    children: dict[int, list[int]] = {j: [c for c in range(count) if parents[c] == j] for j in range(count)}

    def channels(j: int) -> list[str]:
        rotations = [a + "rotation" for a in rng.permutation(list("XYZ"))[: int(rng.choice([3, 3, 2, 1]))]]
        positions = [a + "position" for a in "XYZ"]
        if j == 0:
            return positions + rotations if rng.uniform() < 0.7 else rotations + positions
        return rotations + positions if rng.uniform() < 0.2 else rotations

    listed = [channels(j) for j in range(count)]
    number = "{:.6e}" if "exponent notation" in style else "{:.6f}"
    indent, gap = ("\t" if "tabs" in style else "  "), ("   " if "several spaces" in style else " ")

    def block(j: int, depth: int) -> list[str]:
        pad = indent * depth
        lines = [pad + ("ROOT " if j == 0 else "JOINT ") + f"j{j}_{'abc'[j % 3]}", pad + "{",
                 pad + indent + "OFFSET" + gap + gap.join(number.format(v) for v in rng.uniform(-1, 1, size=3)),
                 pad + indent + f"CHANNELS{gap}{len(listed[j])}{gap}" + gap.join(listed[j])]
        for c in children[j]:
            lines += block(c, depth + 1)
        if not children[j]:
            lines += [pad + indent + "End Site", pad + indent + "{",
                      pad + indent * 2 + "OFFSET" + gap + gap.join(number.format(v) for v in rng.uniform(-1, 1, size=3)),
                      pad + indent + "}"]
        return [*lines, pad + "}"]

    frames = int(rng.integers(1, 6))
    width = sum(map(len, listed))
    rows = [gap.join(number.format(v) for v in rng.uniform(-180, 180, size=width)) for _ in range(frames)]
    lines = ["HIERARCHY", *block(0, 0), "MOTION", f"Frames:{gap}{frames}", f"Frame Time:{gap}{number.format(1 / 60)}", *rows]
    if "blank lines" in style:
        lines = [line for pair in zip(lines, [""] * len(lines)) for line in pair]
    newline = "\r\n" if "CRLF" in style else "\n"
    return newline.join(lines) + ("" if "no final newline" in style else newline)
