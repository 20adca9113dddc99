"""Independent expected values for every graded function: scipy's ``Rotation``, Pinocchio, and formulas
other than the masters' (quaternions as 2x2 complex matrices, homogeneous products, QR for
Gram-Schmidt; for notebook 04 scipy's ``from_euler`` and ``Slerp`` and a BVH reader of its own).
``kinegrade audit`` judges surviving mutants against them, and tests check the masters
against them.

Conventions: column vectors, active rotations, radians, quaternions ``[w, x, y, z]``. scipy stores
``[x, y, z, w]``: :func:`_from_wxyz` / :func:`_to_wxyz` convert here, at this module's boundary.
"""
from __future__ import annotations

import re
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np

from ..errors import UsageError
from ..kinematics.robots import RobotLibrary, pin_fk
from ..model.values import Raised

__all__ = ["independent_expected", "INDEPENDENT"]


def _rotation() -> Any:
    try:
        from scipy.spatial.transform import Rotation
    except ImportError as exc:
        raise UsageError("the independent check needs scipy: pip install 'kinegrade[audit]'") from exc
    return Rotation


def _invalid(what: str) -> Raised:
    return Raised("ValueError", what, value_error=True)


def _to_wxyz(xyzw: np.ndarray, axis: int | None = None) -> np.ndarray:
    return np.roll(np.asarray(xyzw, dtype=float), 1, axis=axis)


def _from_wxyz(q: Any, axis: int | None = None) -> np.ndarray:
    return np.roll(np.asarray(q, dtype=float), -1, axis=axis)


def _complex(q: Any) -> np.ndarray:
    """q = w + x i + y j + z k as the 2x2 complex matrix [[w + x i, y + z i], [-y + z i, w - x i]]."""
    w, x, y, z = np.asarray(q, dtype=float)
    return np.array([[w + 1j * x, y + 1j * z], [-y + 1j * z, w - 1j * x]])


def _quat(m: np.ndarray) -> np.ndarray:
    return np.array([m[0, 0].real, m[0, 0].imag, m[0, 1].real, m[0, 1].imag])


def _qmul(a: Any, b: Any) -> np.ndarray:
    return _quat(_complex(a) @ _complex(b))


def _matrix(rotvec_or_none: Any) -> np.ndarray:
    return _rotation().from_rotvec(np.asarray(rotvec_or_none, dtype=float)).as_matrix()


def _unit_or_invalid(v: Any, what: str) -> np.ndarray | Raised:
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v) if np.linalg.norm(v) > 1e-12 else _invalid(what)


def _axis_angle(rotvec: np.ndarray) -> tuple[np.ndarray, float]:
    angle = float(np.linalg.norm(rotvec))
    return (rotvec / angle, angle) if angle > 0 else (np.array([1.0, 0.0, 0.0]), 0.0)


def _shear(**h: float) -> np.ndarray:
    M = np.eye(3)
    for name, value in h.items():  # h_ab: the a coordinate adds to the b coordinate
        M["xyz".index(name[2]), "xyz".index(name[1])] = value
    return M


def _is_rotation(R: Any, tol: float = 1e-6) -> bool:
    R = np.asarray(R, dtype=float)
    if R.shape != (3, 3) or not np.all(np.isfinite(R)):
        return False
    return bool(np.abs(R.T @ R - np.eye(3)).max() <= tol and abs(np.linalg.det(R) - 1.0) < tol)


def _sixd(x: Any) -> np.ndarray | Raised:
    x = np.asarray(x, dtype=float)
    if not np.linalg.norm(x[:3]) > 1e-12:
        return _invalid("zero first column")
    Q, T = np.linalg.qr(np.column_stack([x[:3], x[3:]]))
    if not abs(T[1, 1]) > 1e-12:
        return _invalid("parallel columns")
    Q = Q * np.sign(np.diag(T))  # Gram-Schmidt keeps each column's direction: positive diagonal
    return np.column_stack([Q, np.cross(Q[:, 0], Q[:, 1])])


def _slerp(q0: Any, q1: Any, t: float) -> np.ndarray:
    R = _rotation()
    r0, r1 = R.from_quat(_from_wxyz(q0)), R.from_quat(_from_wxyz(q1))
    return _to_wxyz((r0 * R.from_rotvec(t * (r0.inv() * r1).as_rotvec())).as_quat())


def _homogeneous(R: Any, t: Any) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


def _apply(T: np.ndarray, points: Any) -> np.ndarray:
    p = np.asarray(points, dtype=float)
    flat = np.atleast_2d(p)
    out = np.einsum("ij,nj->ni", T, np.column_stack([flat, np.ones(len(flat))]))[:, :3]
    return out.reshape(p.shape)


def _fk_chain(offsets: Any, rotations: Any) -> tuple[np.ndarray, np.ndarray]:
    T, positions, orientations = np.eye(4), [np.zeros(3)], []
    for o, R in zip(np.asarray(offsets, dtype=float), np.asarray(rotations, dtype=float)):
        T = T @ _homogeneous(R, np.zeros(3))  # rotate at the joint, then walk the link in the new frame
        orientations.append(T[:3, :3].copy())
        T = T @ _homogeneous(np.eye(3), o)
        positions.append(T[:3, 3].copy())
    return np.array(positions), np.array(orientations)


# --- notebook 04: BVH skeletons (dicts of names, parents, offsets (M, 3), channels), angles in degrees ---

_HIERARCHY = re.compile(r"(ROOT|JOINT)\s+(\S+)|End\s+Site|OFFSET\s+(\S+)\s+(\S+)\s+(\S+)"
                        r"|CHANNELS\s+(\d+)((?:\s+[XYZ](?:position|rotation))*)|([{}])|(\S+)")


def _parse_bvh(text: str) -> Any:
    """A BVH reader by regular expressions (the master walks tokens): (skeleton, motion, frame_time)."""
    head, found, tail = text.partition("MOTION")
    if not found or not head.lstrip().startswith("HIERARCHY"):
        return _invalid("no HIERARCHY or MOTION")
    names: list[str] = []
    parents: list[int] = []
    offsets: list[list[float]] = []
    channels: list[list[str]] = []
    open_joints: list[int] = []
    for m in _HIERARCHY.finditer(head.lstrip()[len("HIERARCHY"):]):
        keyword, name, *offset, count, listed, brace, other = m.groups()
        if other is not None:
            return _invalid(f"unexpected {other!r}")
        if brace == "{":
            open_joints.append(len(names) - 1)
        elif brace == "}":
            if not open_joints:
                return _invalid("unbalanced braces")
            open_joints.pop()
        elif count is not None:
            channels[open_joints[-1]] = listed.split()
            if len(channels[open_joints[-1]]) != int(count):
                return _invalid("channel count")
        elif offset[0] is not None:
            offsets[open_joints[-1]] = [float(v) for v in offset]
        else:
            parents.append(open_joints[-1] if open_joints else -1)
            names.append(name if keyword else names[open_joints[-1]] + "_end")
            offsets.append([0.0, 0.0, 0.0])
            channels.append([])
    header = re.match(r"\s*Frames:\s*(\d+)\s+Frame\s+Time:\s*(\S+)", tail)
    if open_joints or not names or header is None:
        return _invalid("unclosed joints or no MOTION header")
    values = np.array(tail[header.end():].split(), dtype=float)
    frames, width = int(header.group(1)), sum(map(len, channels))
    if values.size != frames * width:
        return _invalid("frames x channels")
    skeleton = {"names": names, "parents": parents, "offsets": np.array(offsets), "channels": channels}
    return skeleton, values.reshape(frames, width), float(header.group(2))


def _joint_rotation(channels: list[str], values: Any) -> Any:
    """scipy's rotation of one joint: its rotation channels as an intrinsic (uppercase) sequence, in degrees."""
    axes = "".join(c[0] for c, _ in zip(channels, values) if c.endswith("rotation"))
    angles = [float(v) for c, v in zip(channels, values) if c.endswith("rotation")]
    if not axes:
        return _rotation().identity()
    return _rotation().from_euler(axes, angles[0] if len(axes) == 1 else angles, degrees=True)


def _joint_values(skeleton: dict[str, Any], frame: Any) -> list[tuple[np.ndarray, Any]]:
    """Per joint: (local translation: offset + position channels, scipy local rotation)."""
    frame, start, local = np.asarray(frame, dtype=float), 0, []
    for offset, channels in zip(np.asarray(skeleton["offsets"], dtype=float), skeleton["channels"]):
        values = frame[start:start + len(channels)]
        start += len(channels)
        shift = np.array([sum(v for c, v in zip(channels, values) if c == f"{a}position") for a in "XYZ"])
        local.append((offset + shift, _joint_rotation(channels, values)))
    return local


def _bvh_fk(skeleton: dict[str, Any], frame: Any) -> tuple[np.ndarray, np.ndarray]:
    """Global positions (M, 3) and orientations [w, x, y, z] (M, 4) by composing scipy rotations."""
    orientations: list[Any] = []
    positions: list[np.ndarray] = []
    for parent, (t, R) in zip(skeleton["parents"], _joint_values(skeleton, frame)):
        if parent < 0:
            orientations.append(R)
            positions.append(t)
        else:
            orientations.append(orientations[parent] * R)
            positions.append(positions[parent] + orientations[parent].apply(t))
    return np.array(positions), np.array([_to_wxyz(R.as_quat()) for R in orientations])


def _bvh_fk_clip(skeleton: dict[str, Any], motion: Any) -> tuple[np.ndarray, np.ndarray]:
    frames = [_bvh_fk(skeleton, frame) for frame in np.atleast_2d(np.asarray(motion, dtype=float))]
    return np.array([f[0] for f in frames]), np.array([f[1] for f in frames])


def _local_pose(skeleton: dict[str, Any], motion: Any) -> tuple[np.ndarray, np.ndarray]:
    """Local translations and rotations [w, x, y, z], each quaternion on the side of the one before it
    (the identity's before frame 0)."""
    motion = np.atleast_2d(np.asarray(motion, dtype=float))
    translations, quats = [], []
    previous = np.tile([1.0, 0.0, 0.0, 0.0], (len(skeleton["names"]), 1))
    for frame in motion:
        local = _joint_values(skeleton, frame)
        q = np.array([_to_wxyz(R.as_quat()) for _, R in local])
        q = np.where(np.sum(q * previous, axis=1, keepdims=True) < 0, -q, q)
        translations.append([t for t, _ in local])
        quats.append(q)
        previous = q
    return np.array(translations, dtype=float).reshape(len(motion), -1, 3), np.array(quats).reshape(len(motion), -1, 4)


def _slerp_joints(times: np.ndarray, rotations: np.ndarray, at: np.ndarray) -> np.ndarray:
    """scipy's Slerp per joint: rotations (T, M, 4) [w, x, y, z] at ``times`` (T,), sampled at ``at``."""
    from scipy.spatial.transform import Slerp

    R = _rotation()
    if len(times) == 1:
        return np.repeat(rotations, len(at), axis=0)
    return np.stack([_to_wxyz(Slerp(times, R.from_quat(_from_wxyz(rotations[:, j], axis=-1)))(at).as_quat(), axis=-1)
                     for j in range(rotations.shape[1])], axis=1)


def _blend_poses(pose_a: Any, pose_b: Any, t: float) -> tuple[np.ndarray, np.ndarray]:
    (ta, qa), (tb, qb) = ((np.asarray(x, dtype=float) for x in pose) for pose in (pose_a, pose_b))
    return (1 - t) * ta + t * tb, _slerp_joints(np.array([0.0, 1.0]), np.stack([qa, qb]), np.array([t]))[0]


def _resample(pose: Any, frame_time: float, new_frame_time: float) -> tuple[np.ndarray, np.ndarray]:
    translations, rotations = (np.asarray(x, dtype=float) for x in pose)
    times = np.arange(len(translations)) * frame_time
    count = int(np.floor(times[-1] / new_frame_time + 1e-9)) + 1
    at = np.minimum(np.arange(count) * new_frame_time, times[-1])
    flat = translations.reshape(len(times), -1)
    moved = np.column_stack([np.interp(at, times, flat[:, k]) for k in range(flat.shape[1])])
    return moved.reshape(count, *translations.shape[1:]), _slerp_joints(times, rotations, at)


def _scipy(name: str) -> Callable[..., Any]:
    def euler(axis: str) -> Callable[[float], np.ndarray]:
        return lambda angle: _rotation().from_euler(axis, angle).as_matrix()

    table: dict[str, Callable[..., Any]] = {
        "rot_x": euler("x"), "rot_y": euler("y"), "rot_z": euler("z"),
        "scale_matrix": lambda s: np.eye(3) * np.asarray(s, dtype=float),
        "shear_matrix": _shear, "is_rotation_matrix": _is_rotation,
        "euler_to_matrix": lambda angles, order: _rotation().from_euler(order, angles).as_matrix(),
        "matrix_to_euler": lambda R, order: _rotation().from_matrix(R).as_euler(order),
        "skew": lambda v: np.column_stack([np.cross(v, e) for e in np.eye(3)]),
        "axis_angle_to_matrix": lambda axis, angle: (lambda u: u if isinstance(u, Raised) else _matrix(u * angle))(
            _unit_or_invalid(axis, "zero axis")),
        "matrix_to_axis_angle": lambda R: _axis_angle(_rotation().from_matrix(R).as_rotvec()),
        "rotvec_to_matrix": _matrix,
        "matrix_to_rotvec": lambda R: _rotation().from_matrix(R).as_rotvec(),
        "matrix_to_sixd": lambda R: np.asarray(R, dtype=float).T[:2].reshape(6),
        "sixd_to_matrix": _sixd,
        "decompose_linear": lambda M: None,  # judged by M == R1 diag(s) R2 alone
        "complex_rotate": lambda p, a: np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]) @ p,
        "quat_mul": _qmul,
        "quat_left_matrix": lambda q: np.column_stack([_qmul(q, e) for e in np.eye(4)]),
        "quat_right_matrix": lambda q: np.column_stack([_qmul(e, q) for e in np.eye(4)]),
        "quat_conj": lambda q: _quat(_complex(q).conj().T),
        "quat_norm": lambda q: float(np.sqrt(np.linalg.det(_complex(q)).real)),
        "quat_inv": lambda q: _quat(np.linalg.inv(_complex(q))) if np.any(q) else _invalid("zero"),
        "quat_normalize": lambda q: (np.asarray(q, dtype=float) / np.sqrt(np.linalg.det(_complex(q)).real)
                                     if np.any(q) else _invalid("zero")),
        "quat_from_axis_angle": lambda axis, angle: (lambda u: u if isinstance(u, Raised) else _to_wxyz(
            _rotation().from_rotvec(u * angle).as_quat()))(_unit_or_invalid(axis, "zero axis")),
        "quat_to_axis_angle": lambda q: _axis_angle(_rotation().from_quat(_from_wxyz(q)).as_rotvec()),
        "quat_rotate": lambda q, v: _rotation().from_quat(_from_wxyz(q)).apply(v),
        "quat_to_matrix": lambda q: _rotation().from_quat(_from_wxyz(q)).as_matrix(),
        "matrix_to_quat": lambda R: _to_wxyz(_rotation().from_matrix(R).as_quat()),
        "quat_slerp": _slerp,
        "make_transform": _homogeneous,
        "invert_transform": lambda T: np.linalg.inv(T),
        "transform_points": _apply,
        "local_to_global": lambda R, t, p: _apply(_homogeneous(R, t), p),
        "global_to_local": lambda R, t, p: _apply(np.linalg.inv(_homogeneous(R, t)), p),
        "fk_chain": _fk_chain,
        "parse_bvh": _parse_bvh,
        "channel_rotation": lambda channels, values: _joint_rotation(channels, values).as_matrix(),
        "fk_frame": _bvh_fk,
        "fk_clip": _bvh_fk_clip,
        "wxyz_to_xyzw": lambda q: _from_wxyz(q, axis=-1),
        # judged by where the target motion puts the joints (FK of the source): only the shape is used
        "retarget": lambda source, motion, target: np.zeros((len(np.atleast_2d(motion)), sum(map(len, target["channels"])))),
        "local_pose": _local_pose,
        "blend_poses": _blend_poses,
        "resample": _resample,
    }
    return table[name]


#: The functions with an independent expected value (forward_kinematics: Pinocchio).
INDEPENDENT = ("rot_x", "rot_y", "rot_z", "scale_matrix", "shear_matrix", "is_rotation_matrix", "euler_to_matrix",
               "matrix_to_euler", "skew", "axis_angle_to_matrix", "matrix_to_axis_angle", "rotvec_to_matrix",
               "matrix_to_rotvec", "matrix_to_sixd", "sixd_to_matrix", "decompose_linear", "complex_rotate",
               "quat_mul", "quat_left_matrix", "quat_right_matrix", "quat_conj", "quat_norm", "quat_inv",
               "quat_normalize", "quat_from_axis_angle", "quat_to_axis_angle", "quat_rotate", "quat_to_matrix",
               "matrix_to_quat", "quat_slerp", "make_transform", "invert_transform", "transform_points",
               "local_to_global", "global_to_local", "fk_chain", "forward_kinematics", "parse_bvh", "channel_rotation",
               "fk_frame", "fk_clip", "wxyz_to_xyzw", "retarget", "local_pose", "blend_poses", "resample")


def independent_expected(function: str, args: tuple, kwargs: dict, robots: RobotLibrary) -> Any:
    """The right output of ``function(*args, **kwargs)`` (:class:`Raised` for input the contract rejects),
    computed without the masters."""
    if function == "forward_kinematics":
        tree, q = args
        return pin_fk(robots.model(tree.name), q)
    if function not in INDEPENDENT:
        raise UsageError(f"no independent check for {function!r}; known: {', '.join(INDEPENDENT)}")
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore")  # scipy's "gimbal lock detected": the locked cases are on purpose
        return _scipy(function)(*args, **kwargs)
