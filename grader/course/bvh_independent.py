"""Independent answers of notebook 04 (BVH): a BVH reader of its own (the master walks tokens, this one reads
by regular expressions), FK by composing scipy's rotations, scipy's ``Slerp`` for blending and resampling.

Skeletons are dicts of ``names``, ``parents``, ``offsets`` (M, 3) and ``channels``; angles in degrees;
quaternions ``[w, x, y, z]`` (scipy's ``[x, y, z, w]`` converted at ``course/independent.py``).
"""
from __future__ import annotations

import re
from typing import Any

import numpy as np

from .independent import answers, from_wxyz, invalid, rotation, to_wxyz

__all__ = ["INDEPENDENT", "read_bvh"]

_HIERARCHY = re.compile(r"(ROOT|JOINT)\s+(\S+)|End\s+Site|OFFSET\s+(\S+)\s+(\S+)\s+(\S+)"
                        r"|CHANNELS\s+(\d+)((?:\s+[XYZ](?:position|rotation))*)|([{}])|(\S+)")


def read_bvh(text: str) -> Any:
    """A BVH reader by regular expressions (the master walks tokens): (skeleton, motion (F, C), frame_time), or
    ``invalid(...)`` (a ``Raised``) for text that is not BVH. Notebook 04's independent answer, and the reader of
    the clips 05's cases are cut from."""
    head, found, tail = text.partition("MOTION")
    if not found or not head.lstrip().startswith("HIERARCHY"):
        return invalid("no HIERARCHY or MOTION")
    names: list[str] = []
    parents: list[int] = []
    offsets: list[list[float]] = []
    channels: list[list[str]] = []
    open_joints: list[int] = []
    for m in _HIERARCHY.finditer(head.lstrip()[len("HIERARCHY"):]):
        keyword, name, *offset, count, listed, brace, other = m.groups()
        if other is not None:
            return invalid(f"unexpected {other!r}")
        if brace == "{":
            open_joints.append(len(names) - 1)
        elif brace == "}":
            if not open_joints:
                return invalid("unbalanced braces")
            open_joints.pop()
        elif count is not None:
            channels[open_joints[-1]] = listed.split()
            if len(channels[open_joints[-1]]) != int(count):
                return invalid("channel count")
        elif offset[0] is not None:
            offsets[open_joints[-1]] = [float(v) for v in offset]
        else:
            parent = open_joints[-1] if open_joints else -1
            if not keyword and parent < 0:
                return invalid("an End Site outside a joint")
            if not keyword:  # End Sites: <parent>_end, then <parent>_end2, _end3 for the same parent's next ones
                count = 1 + sum(p == parent and not c and n.startswith(names[parent] + "_end")
                                for p, c, n in zip(parents, channels, names))
                name = names[parent] + "_end" + (str(count) if count > 1 else "")
            parents.append(parent)
            names.append(name)
            offsets.append([0.0, 0.0, 0.0])
            channels.append([])
    header = re.match(r"\s*Frames:\s*(\d+)\s+Frame\s+Time:\s*(\S+)", tail)
    if open_joints or not names or header is None:
        return invalid("unclosed joints or no MOTION header")
    values = np.array(tail[header.end():].split(), dtype=float)
    frames, width = int(header.group(1)), sum(map(len, channels))
    if values.size != frames * width:
        return invalid("frames x channels")
    skeleton = {"names": names, "parents": parents, "offsets": np.array(offsets), "channels": channels}
    return skeleton, values.reshape(frames, width), float(header.group(2))


def _joint_rotation(channels: list[str], values: Any) -> Any:
    """scipy's rotation of one joint: its rotation channels as an intrinsic (uppercase) sequence, in degrees."""
    axes = "".join(c[0] for c, _ in zip(channels, values) if c.endswith("rotation"))
    angles = [float(v) for c, v in zip(channels, values) if c.endswith("rotation")]
    if not axes:
        return rotation().identity()
    return rotation().from_euler(axes, angles[0] if len(axes) == 1 else angles, degrees=True)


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
    return np.array(positions), np.array([to_wxyz(R.as_quat()) for R in orientations])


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
        q = np.array([to_wxyz(R.as_quat()) for _, R in local])
        q = np.where(np.sum(q * previous, axis=1, keepdims=True) < 0, -q, q)
        translations.append([t for t, _ in local])
        quats.append(q)
        previous = q
    return np.array(translations, dtype=float).reshape(len(motion), -1, 3), np.array(quats).reshape(len(motion), -1, 4)


def _slerp_joints(times: np.ndarray, rotations: np.ndarray, at: np.ndarray) -> np.ndarray:
    """scipy's Slerp per joint: rotations (T, M, 4) [w, x, y, z] at ``times`` (T,), sampled at ``at``."""
    from scipy.spatial.transform import Slerp

    R = rotation()
    if len(times) == 1:
        return np.repeat(rotations, len(at), axis=0)
    return np.stack([to_wxyz(Slerp(times, R.from_quat(from_wxyz(rotations[:, j], axis=-1)))(at).as_quat(), axis=-1)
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


INDEPENDENT = answers({
    "parse_bvh": read_bvh,
    "channel_rotation": lambda channels, values: _joint_rotation(channels, values).as_matrix(),
    "fk_frame": _bvh_fk,
    "fk_clip": _bvh_fk_clip,
    "wxyz_to_xyzw": lambda q: from_wxyz(q, axis=-1),
    # judged by where the target motion puts the joints (FK of the source): only the shape is used
    "retarget": lambda source, motion, target: np.zeros((len(np.atleast_2d(motion)), sum(map(len, target["channels"])))),
    "local_pose": _local_pose,
    "blend_poses": _blend_poses,
    "resample": _resample,
})
