"""Notebook 04's functions as real code writes them, each with the one bug that a family of hidden cases is
there to catch (issue 23 item 4: each new family kills a mutant or a real bug that no other case kills).

Each is a cell that runs over the master (as tests/real_bugs.py's do): it may call the master's own functions,
and where it keeps them (``_parse_whole = parse_bvh``) it changes only what the real code does differently.
``BUGS[family]`` lists ``(function, what, source)``; a family's mutants, where the masters' own mutants
already show it, are not listed (two End Sites: the master's End Site counter).
"""
from __future__ import annotations

#: bvh-python 0.3's tokenizer keeps a line only when a newline ends it (the panel's parse_bvh).
NO_FINAL_NEWLINE = '''
_parse_whole = parse_bvh

def parse_bvh(text):
    return _parse_whole("".join(line + "\\n" for line in text.split("\\n")[:-1]))
'''

#: A tokenizer of its own, ``re.split("[ \\t\\n]+", text)``: "\\r" sticks to the word before it
#: (modelled by making it a non-space character the master's ``split`` keeps).
CR_IN_WORDS = '''
_parse_whole = parse_bvh

def parse_bvh(text):
    return _parse_whole(text.replace("\\r", "\\x00"))
'''

#: Holden's BVH.load reads a frame as ``line.strip().split(' ')``: a tab or a second space is no separator.
SPLIT_ON_ONE_SPACE = '''
_parse_whole = parse_bvh

def parse_bvh(text):
    skeleton, motion, frame_time = _parse_whole(text)
    lines = text.split("Frame Time:")[1].split("\\n")[1:]
    rows = [[float(word) for word in line.strip().split(" ")] for line in lines if line.strip()]
    return skeleton, np.array(rows, dtype=float).reshape(motion.shape), frame_time
'''

#: GAMES-105 lab 1's load_motion_data stops at the first line without numbers after ``Frame Time``.
STOP_AT_BLANK_LINE = '''
_parse_whole = parse_bvh

def parse_bvh(text):
    skeleton, motion, frame_time = _parse_whole(text)
    rows = []
    for line in text.split("Frame Time:")[1].split("\\n")[1:]:
        data = [float(x) for x in line.split()]
        if len(data) == 0:
            break
        rows.append(data)
    return skeleton, np.array(rows, dtype=float).reshape(-1, motion.shape[1]), frame_time
'''

#: Frame values read with ``re.findall(r"-?\\d+\\.\\d+", line)``: no exponent, a digit before the point.
DECIMALS_ONLY = '''
import re as _re
_parse_whole = parse_bvh

def parse_bvh(text):
    skeleton, motion, frame_time = _parse_whole(text)
    lines = text.split("Frame Time:")[1].split("\\n")[1:]
    rows = [[float(v) for v in _re.findall(r"-?\\d+\\.\\d+", line)] for line in lines if line.strip()]
    return skeleton, np.array(rows, dtype=float).reshape(motion.shape), frame_time
'''

#: Holden's BVH.load reads the frame time with ``Frame Time:\\s+([\\d\\.]+)``: "8.3e-03" reads as 8.3.
FRAME_TIME_DIGITS = '''
import re as _re
_parse_whole = parse_bvh

def parse_bvh(text):
    skeleton, motion, _ = _parse_whole(text)
    return skeleton, motion, float(_re.search(r"Frame Time:\\s+([\\d\\.]+)", text).group(1))
'''

#: Holden's BVH.load names joints with ``ROOT (\\w+)`` / ``JOINT\\s+(\\w+)``: "mixamorig:Hips" reads as "mixamorig".
WORD_NAMES = '''
import re as _re
_parse_whole = parse_bvh

def parse_bvh(text):
    skeleton, motion, frame_time = _parse_whole(text)
    names = [_re.match(r"\\w+", name).group() for name in skeleton["names"]]
    return {**skeleton, "names": names}, motion, frame_time
'''

#: fairmotion applies a joint's channels one by one in listed order as transforms: a position channel
#: after a rotation channel is turned by it. For the vectorised functions, through ``_local_motion``.
_FAIRMOTION_LOCAL = '''
def _local_motion(skeleton, motion):
    motion = np.atleast_2d(np.asarray(motion, dtype=float))
    F, M = len(motion), len(skeleton["names"])
    translations = np.broadcast_to(np.asarray(skeleton["offsets"], dtype=float), (F, M, 3)).copy()
    rotations = np.broadcast_to(np.eye(3), (F, M, 3, 3)).copy()
    start = 0
    for j, channels in enumerate(skeleton["channels"]):
        for k, name in enumerate(channels):
            column = motion[:, start + k]
            if name.endswith("position"):
                step = np.zeros((F, 3))
                step[:, "XYZ".index(name[0])] = column
                translations[:, j] += np.einsum("fij,fj->fi", rotations[:, j], step)
            else:
                rotations[:, j] = rotations[:, j] @ axis_rotation(name[0], np.radians(column))
        start += len(channels)
    return translations, rotations
'''
#: fk_frame from the cell's own local rotations, joint after joint (real code that has a ``_local_motion``).
_FK_FROM_LOCAL = '''

def fk_frame(skeleton, frame):
    translations, rotations = _local_motion(skeleton, np.asarray(frame, dtype=float)[None])
    positions, orientations = np.zeros_like(translations[0]), np.zeros_like(rotations[0])
    for j, parent in enumerate(skeleton["parents"]):
        if parent < 0:
            positions[j], orientations[j] = translations[0, j], rotations[0, j]
        else:
            orientations[j] = orientations[parent] @ rotations[0, j]
            positions[j] = positions[parent] + orientations[parent] @ translations[0, j]
    return positions, matrix_to_quat_wxyz(orientations)
'''
FAIRMOTION = _FAIRMOTION_LOCAL
FAIRMOTION_FRAME = _FAIRMOTION_LOCAL + _FK_FROM_LOCAL

#: GAMES-105 lab 1 code reads the root's position from the frame's first three numbers (its clips list
#: Xposition Yposition Zposition first): modelled by naming the root's first three channels so.
_ROOT_FIRST_THREE = '''
def _lab1_channels(skeleton):
    root = list(skeleton["channels"][0])
    rotations = [c for c in root if c.endswith("rotation")]
    return {**skeleton, "channels": [(["Xposition", "Yposition", "Zposition"] + rotations)[:len(root)],
                                     *skeleton["channels"][1:]]}
'''
ROOT_FIRST_THREE_FRAME = _ROOT_FIRST_THREE + '''
_fk_whole = fk_frame

def fk_frame(skeleton, frame):
    return _fk_whole(_lab1_channels(skeleton), frame)
'''
ROOT_FIRST_THREE_LOCAL = _ROOT_FIRST_THREE + '''
_local_whole = _local_motion

def _local_motion(skeleton, motion):
    return _local_whole(_lab1_channels(skeleton), motion)
'''

#: Euler angles kept per axis, ``euler[j] = (x, y, z)``, with a three-letter order per joint, "XYZ" for a
#: joint that lists fewer than three rotation channels (PyMO's fallback for such joints, ``rot_order =
#: "XYZ"``, which zeroes their angles too): one channel, or two listed in XYZ's order, turn right;
#: ``Zrotation Xrotation`` turns by Rx Rz, not Rz Rx.
XYZ_BELOW_THREE = '''
def _local_motion(skeleton, motion):
    motion = np.atleast_2d(np.asarray(motion, dtype=float))
    F, M = len(motion), len(skeleton["names"])
    translations = np.broadcast_to(np.asarray(skeleton["offsets"], dtype=float), (F, M, 3)).copy()
    euler, orders, start = np.zeros((F, M, 3)), [], 0
    for j, channels in enumerate(skeleton["channels"]):
        for k, name in enumerate(channels):
            (translations if name.endswith("position") else euler)[:, j, "XYZ".index(name[0])] += motion[:, start + k]
        start += len(channels)
        order = "".join(c[0] for c in channels if c.endswith("rotation"))
        orders.append(order if len(order) == 3 else "XYZ")
    rotations = np.broadcast_to(np.eye(3), (F, M, 3, 3)).copy()
    for j, order in enumerate(orders):
        for axis in order:
            rotations[:, j] = rotations[:, j] @ axis_rotation(axis, np.radians(euler[:, j, "XYZ".index(axis)]))
    return translations, rotations
'''
XYZ_BELOW_THREE_FRAME = XYZ_BELOW_THREE + _FK_FROM_LOCAL

#: A frame read in blocks of three, as Holden's BVH.load reads 3 or 6 channels per joint: a joint's values
#: are its next ``len(channels)`` numbers, but the reader steps on by three for its positions and three for
#: its rotations. Right while every joint with rotations has three (and a short joint is the last one).
_TRIPLES = '''
def _triples(skeleton):
    columns, start = [], 0
    for channels in skeleton["channels"]:
        columns += range(start, start + len(channels))
        start += 3 * len({name[1:] for name in channels})     # "position", "rotation"
    return columns
'''
TRIPLES_FRAME = _TRIPLES + '''
_fk_whole = fk_frame

def fk_frame(skeleton, frame):
    return _fk_whole(skeleton, np.asarray(frame, dtype=float)[_triples(skeleton)])
'''
TRIPLES_LOCAL = _TRIPLES + '''
_local_whole = _local_motion

def _local_motion(skeleton, motion):
    return _local_whole(skeleton, np.atleast_2d(np.asarray(motion, dtype=float))[:, _triples(skeleton)])
'''

#: Holden's Quaternions.slerp: above q0 . q1 = 0.99 a lerp, not normalised again.
HOLDEN_SLERP = '''
def _slerp(q0, q1, t):
    q1 = np.where(np.sum(q0 * q1, axis=-1, keepdims=True) < 0, -q1, q1)
    dot = np.sum(q0 * q1, axis=-1, keepdims=True)
    omega = np.arccos(np.clip(dot, -1.0, 1.0))
    sin = np.where(dot > 0.99, 1.0, np.sin(omega))
    return np.where(dot > 0.99, (1 - t) * q0 + t * q1, (np.sin((1 - t) * omega) * q0 + np.sin(t * omega) * q1) / sin)
'''

#: pyquaternion's (and many others') slerp: a normalised lerp above q0 . q1 = 0.9995.
NLERP_SLERP = '''
_slerp_exact = _slerp

def _slerp(q0, q1, t):
    q1 = np.where(np.sum(q0 * q1, axis=-1, keepdims=True) < 0, -q1, q1)
    lerp = (1 - t) * q0 + t * q1
    lerp = lerp / np.linalg.norm(lerp, axis=-1, keepdims=True)
    return np.where(np.sum(q0 * q1, axis=-1, keepdims=True) > 0.9995, lerp, _slerp_exact(q0, q1, t))
'''

#: Arithmetic straight on the arguments, no ``np.asarray``: a list in raises TypeError.
LIST_BLEND = '''
def blend_poses(pose_a, pose_b, t):
    (ta, qa), (tb, qb) = pose_a, pose_b
    return (1.0 - t) * ta + t * tb, _slerp(qa, qb, t)
'''
LIST_CHANNELS = '''
def channel_rotation(channels, values):
    radians = values * (np.pi / 180)
    R = np.eye(3)
    for name, value in zip(channels, radians):
        if name.endswith("rotation"):
            R = R @ axis_rotation(name[0], value)
    return R
'''
LIST_XYZW = '''
def wxyz_to_xyzw(quaternions):
    return quaternions[..., [1, 2, 3, 0]]
'''

#: family tag -> (function, what the real code does, its cell).
BUGS: dict[str, tuple[tuple[str, str, str], ...]] = {
    "no final newline": (("parse_bvh", "bvh-python's tokenizer", NO_FINAL_NEWLINE),),
    "CRLF line ends": (("parse_bvh", "a tokenizer that splits at spaces, tabs and \\n only", CR_IN_WORDS),),
    "tabs": (("parse_bvh", "Holden's frame reader", SPLIT_ON_ONE_SPACE),),
    "several spaces and trailing spaces": (("parse_bvh", "Holden's frame reader", SPLIT_ON_ONE_SPACE),),
    "blank lines": (("parse_bvh", "GAMES-105 lab 1's load_motion_data", STOP_AT_BLANK_LINE),),
    "numbers in exponent notation": (("parse_bvh", "numbers read as -?digits.digits", DECIMALS_ONLY),),
    "numbers without a leading zero": (("parse_bvh", "numbers read as -?digits.digits", DECIMALS_ONLY),),
    "Frame Time in exponent notation": (("parse_bvh", "Holden's Frame Time pattern", FRAME_TIME_DIGITS),),
    "namespaced names": (("parse_bvh", "Holden's joint-name patterns", WORD_NAMES),),
    "positions_after": (("fk_frame", "fairmotion's channels as transforms", FAIRMOTION_FRAME),
                        ("fk_clip", "fairmotion's channels as transforms", FAIRMOTION),
                        ("local_pose", "fairmotion's channels as transforms", FAIRMOTION)),
    "root_rotations_only": (("fk_frame", "GAMES-105 lab 1's root position", ROOT_FIRST_THREE_FRAME),
                            ("fk_clip", "GAMES-105 lab 1's root position", ROOT_FIRST_THREE_LOCAL),
                            ("local_pose", "GAMES-105 lab 1's root position", ROOT_FIRST_THREE_LOCAL)),
    "few_rotations": (("fk_frame", "XYZ's order below three rotation channels", XYZ_BELOW_THREE_FRAME),
                      ("fk_clip", "XYZ's order below three rotation channels", XYZ_BELOW_THREE),
                      ("local_pose", "XYZ's order below three rotation channels", XYZ_BELOW_THREE),
                      ("fk_frame", "a frame read in blocks of three", TRIPLES_FRAME),
                      ("fk_clip", "a frame read in blocks of three", TRIPLES_LOCAL),
                      ("local_pose", "a frame read in blocks of three", TRIPLES_LOCAL)),
    "near": (("blend_poses", "Holden's slerp", HOLDEN_SLERP), ("blend_poses", "pyquaternion's slerp", NLERP_SLERP),
             ("resample", "pyquaternion's slerp", NLERP_SLERP)),
    "list": (("blend_poses", "no np.asarray", LIST_BLEND), ("channel_rotation", "no np.asarray", LIST_CHANNELS),
             ("wxyz_to_xyzw", "no np.asarray", LIST_XYZW)),
}

#: Rules that only hidden cases used to check (issue 24 item 3), each broken by real code; a public case
#: must now fail each: (function, what the code does, its cell).
PUBLIC_RULES: tuple[tuple[str, str, str], ...] = (
    ("fk_frame", "GAMES-105 lab 1 code: an End Site's orientation is the identity", '''
_fk_whole = fk_frame

def fk_frame(skeleton, frame):
    positions, orientations = _fk_whole(skeleton, frame)
    ends = [j for j, c in enumerate(skeleton["channels"]) if not c and j not in skeleton["parents"]]
    orientations[ends] = [1.0, 0.0, 0.0, 0.0]
    return positions, orientations
'''),
    ("resample", "no clamp at the clip's end: frames f and f + 1", '''
def resample(pose, frame_time, new_frame_time):
    translations, rotations = (np.asarray(x, dtype=float) for x in pose)
    F = len(translations)
    G = int(np.floor((F - 1) * frame_time / new_frame_time + 1e-9)) + 1
    s = np.arange(G) * new_frame_time / frame_time
    f = np.floor(s + 1e-9).astype(int)
    u = (s - f)[:, None, None]
    return (1 - u) * translations[f] + u * translations[f + 1], _slerp(rotations[f], rotations[f + 1], u)
'''),
    ("parse_bvh", "Frames: 0 refused (the motion reshaped to (F, -1))", '''
_parse_whole = parse_bvh

def parse_bvh(text):
    skeleton, motion, frame_time = _parse_whole(text)
    return skeleton, motion.reshape(len(motion), -1), frame_time
'''),
    ("parse_bvh", "a frame missing not refused (Frames ignored: as many frames as the numbers make)", '''
import re as _re
_parse_whole = parse_bvh

def parse_bvh(text):
    head, _, motion = text.partition("Frame Time:")
    numbers = motion.split()[1:]
    skeleton = _parse_whole(_re.sub(r"Frames:\\s*\\d+", "Frames: 0", head) + "Frame Time: 1\\n")[0]
    width = sum(len(c) for c in skeleton["channels"])
    kept = np.array(numbers[:len(numbers) // width * width], dtype=float).reshape(-1, width)
    return skeleton, kept, float(motion.split()[0])
'''),
)
