"""Course module of 04_character_animation: BVH case generators, misconception detectors and more, by function.

Skeletons are the notebook's dicts (``names``, ``parents`` with -1 for the root, ``offsets`` (M, 3),
``channels``: per joint the channel names in the order a BVH file lists them, ``[]`` for an End Site);
a frame is one row of channel values, angles in degrees. A joint's rotation channels multiply in listed
order, each about the moving axes (``Zrotation Xrotation Yrotation`` is intrinsic "ZXY"); its local
translation is its offset plus its position channels; ``Q_j = Q_parent R_j``, ``x_j = x_parent +
Q_parent t_j`` (position channels are never turned by the rotations, wherever they are listed).
Hidden cases use skeletons students have not seen: other channel orders, position channels below the
root and after the rotations, a 3-channel root, one or two rotation channels, two End Sites of a joint
(``<parent>_end``, ``<parent>_end2``), deep chains, several children of the root, angles near +-180
degrees; BVH text as other exporters write it (``bvh_variant``, a pure transform of a clean clip); and
near-identical poses for blending and resampling. Quaternions ``[w, x, y, z]``; orientations are judged
by the angle of the rotation between two quaternions (``rotation_angles``).

Besides cases and detectors, the notebook needs what the engine does not have: its comparators (poses
judged in metres and by rotation, up to each quaternion's sign or with the sign the contract fixes;
retargeting judged by where the joints go; a parsed file by its structure and numbers), the ``data``
codec for ``parse_bvh`` (its result holds names and channel lists), the skeleton picture of a failed
FK case, and independent answers of its own (``course/bvh_independent.py``: a BVH reader and scipy).
"""
from __future__ import annotations

import re
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np

from ..judge.compare import Comparison, array_of, describe
from ..judge.diagnose import Detector, close
from ..kinematics import geometry as geo
from ..model.cases import Case
from ..model.verdicts import Mismatch, Verdict
from ..rubric import FunctionRubric
from .bvh_independent import INDEPENDENT
from .misconceptions import hints, quat_reversed
from .protocol import CaseContext, CaseGenerator, CaseRow, NotebookModule

__all__ = ["NOTEBOOK", "bvh_fk_variant",
           "channel_rotation_variant", "random_skeleton", "random_motion", "bvh_text", "bvh_variant", "TEXT_STYLES",
           "end_site_name", "rest_turned", "rotation_angles", "compare_pose", "compare_retarget", "compare_parsed"]

TAIT_BRYAN = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")


# --- skeletons the students have not seen --------------------------------------------------------

def _rotations(order: str) -> list[str]:
    return [axis + "rotation" for axis in order]


_POSITIONS = ["Xposition", "Yposition", "Zposition"]


def random_skeleton(rng: np.random.Generator, joints: int, *, chain: bool = False, root_children: int = 1,
                    orders: tuple[str, ...] = TAIT_BRYAN, positions_below_root: bool = False,
                    root: str = "positions first", rotation_counts: tuple[int, ...] = (3,),
                    positions_after: bool = False, end_sites: int = 1) -> dict:
    """A skeleton in BVH order (depth first, End Sites after the leaves): a deep chain when ``chain``,
    else ``root_children`` branches from the root; channel orders drawn from ``orders``.

    As files have them: ``root`` is "positions first" (6 channels), "positions last" or "rotations only"
    (3 channels); other joints have one of ``rotation_counts`` rotation channels; every third joint has
    position channels too when ``positions_below_root``, listed after its rotations when ``positions_after``;
    the first leaf has ``end_sites`` End Sites."""
    parents = [-1]
    for j in range(1, joints):
        if chain or j <= root_children:
            parents.append(j - 1 if chain else 0)
        else:
            parents.append(int(rng.integers(1, j)))
    root_rotations = _rotations(rng.choice(["ZXY", "XYZ", "ZYX"]))
    channels = [{"positions first": _POSITIONS + root_rotations, "positions last": root_rotations + _POSITIONS,
                 "rotations only": root_rotations}[root]]
    for j in range(1, joints):
        joint = _rotations(str(rng.choice(orders)))
        if rotation_counts != (3,):
            joint = joint[:int(rng.choice(rotation_counts))]
        if positions_below_root and j % 3 == 1:
            joint = joint + _POSITIONS if positions_after else _POSITIONS + joint
        channels.append(joint)
    skeleton = {"names": ["hips"] + [f"joint{j}" for j in range(1, joints)], "parents": parents,
                "offsets": rng.uniform(-0.4, 0.4, size=(joints, 3)), "channels": channels}
    return _depth_first(_with_end_sites(skeleton, rng, end_sites))


def end_site_name(parent: str, k: int) -> str:
    """The name of a joint's k-th End Site (k = 1, 2, ...): ``<parent>_end``, then ``<parent>_end2``, ..."""
    return f"{parent}_end" + (str(k) if k > 1 else "")


def _with_end_sites(skeleton: dict, rng: np.random.Generator, end_sites: int = 1) -> dict:
    leaves = [j for j in range(len(skeleton["names"])) if j not in skeleton["parents"]]
    ends = [(j, k) for j in leaves for k in range(1, (end_sites if j == leaves[0] else 1) + 1)]
    return {"names": skeleton["names"] + [end_site_name(skeleton["names"][j], k) for j, k in ends],
            "parents": skeleton["parents"] + [j for j, _ in ends],
            "offsets": np.vstack([skeleton["offsets"], rng.uniform(-0.2, 0.2, size=(len(ends), 3))]),
            "channels": skeleton["channels"] + [[] for _ in ends]}


def _depth_first(skeleton: dict, rng: np.random.Generator | None = None) -> dict:
    """The joints renumbered in the order a BVH file lists them (parents first, children in order, or
    in a random order of siblings when ``rng`` is given)."""
    order: list[int] = []
    stack = [0]
    while stack:
        j = stack.pop()
        order.append(j)
        children = [c for c, p in enumerate(skeleton["parents"]) if p == j][::-1]
        stack += list(rng.permutation(children)) if rng is not None and children else children
    new = {old: k for k, old in enumerate(order)}
    return {"names": [skeleton["names"][j] for j in order],
            "parents": [new[skeleton["parents"][j]] if skeleton["parents"][j] >= 0 else -1 for j in order],
            "offsets": np.asarray(skeleton["offsets"])[order], "channels": [skeleton["channels"][j] for j in order]}


def bvh_text(skeleton: dict, motion: np.ndarray, frame_time: float) -> str:
    """The BVH file of a skeleton in BVH order and its motion: LF line ends, two spaces of indentation per
    level, single spaces between words, numbers with six decimals, a final newline (``bvh_variant`` varies it)."""
    children = {j: [c for c, p in enumerate(skeleton["parents"]) if p == j] for j in range(len(skeleton["names"]))}

    def block(j: int, depth: int) -> list[str]:
        pad = "  " * depth
        channels = skeleton["channels"][j]
        head = "End Site" if not channels else ("ROOT " if depth == 0 else "JOINT ") + skeleton["names"][j]
        lines = [pad + head, pad + "{", pad + "  OFFSET " + " ".join(f"{v:.6f}" for v in skeleton["offsets"][j])]
        if channels:
            lines.append(pad + f"  CHANNELS {len(channels)} " + " ".join(channels))
        for c in children[j]:
            lines += block(c, depth + 1)
        return [*lines, pad + "}"]

    rows = [" ".join(f"{v:.6f}" for v in row) for row in np.atleast_2d(motion)]
    return "\n".join(["HIERARCHY", *block(0, 0), "MOTION", f"Frames: {len(rows)}", f"Frame Time: {frame_time:.6f}",
                      *rows]) + "\n"


#: How exporters write BVH text (``bvh_variant``): each style changes how a file is written, never what it says,
#: but for "namespaced names", which renames every joint the way Mixamo does.
TEXT_STYLES = ("no final newline", "CRLF line ends", "tabs", "several spaces and trailing spaces", "blank lines",
               "numbers in exponent notation", "Frame Time in exponent notation", "numbers without a leading zero",
               "namespaced names")

_NUMBER = re.compile(r"(?<![\w.:])-?\d+\.\d+(?:[eE][-+]?\d+)?(?![\w.])")   # a decimal with a point, not a count


def _exponent(match: re.Match[str]) -> str:
    """A number in the shortest exponent notation that reads back as the same float ("1.25e-01")."""
    return np.format_float_scientific(float(match.group()), unique=True, exp_digits=2)


def _no_leading_zero(match: re.Match[str]) -> str:
    return re.sub(r"^(-?)0\.", r"\1.", match.group())


def bvh_variant(text: str, style: str) -> str:
    """``text`` (a BVH file with LF line ends and single spaces, as :func:`bvh_text` writes it) written in
    ``style`` (one of ``TEXT_STYLES``): a pure transform, so that every clean clip gives a case of each style."""
    keep = r"(?<!End)(?<!Frame) +"            # the spaces between words, but in "End Site" and "Frame Time:"
    head, _, motion = text.partition("MOTION\n")
    if style == "no final newline":
        return text.rstrip("\n")
    if style == "CRLF line ends":
        return text.replace("\n", "\r\n")
    if style == "tabs":
        return re.sub(keep, "\t", text)
    if style == "several spaces and trailing spaces":
        return re.sub(r"\n", "  \n", re.sub(keep, "   ", text))
    if style == "blank lines":
        return text.replace("\n", "\n\n").replace("MOTION\n\n", "MOTION\n\n\n")
    if style == "numbers in exponent notation":
        return _NUMBER.sub(_exponent, text)
    if style == "Frame Time in exponent notation":
        return re.sub(r"(?<=Frame Time: )\S+", _exponent, text)
    if style == "numbers without a leading zero":
        return _NUMBER.sub(_no_leading_zero, text)
    if style == "namespaced names":
        return re.sub(r"^(\s*(?:ROOT|JOINT) )(\S+)", r"\1mixamorig:\2", head, flags=re.M) + "MOTION\n" + motion
    raise ValueError(f"bvh_variant: no style {style!r}; the styles are {TEXT_STYLES}")


def rest_turned(skeleton: dict, rng: np.random.Generator, joints: int = 2) -> dict:
    """The same skeleton with the children's offsets of a few joints turned by a random rotation (the way
    an A-pose differs from a T-pose) and the siblings listed in another order."""
    turned = {**skeleton, "offsets": np.array(skeleton["offsets"], dtype=float)}
    movable = [j for j in range(len(skeleton["names"])) if skeleton["parents"].count(j) == 1]  # one bone each
    for j in rng.choice(movable, size=min(joints, len(movable)), replace=False):
        R = geo.axis_angle_to_matrix(geo.random_unit(rng), float(rng.uniform(0.3, 1.2)))
        for c, p in enumerate(skeleton["parents"]):
            if p == j:
                turned["offsets"][c] = R @ turned["offsets"][c]
    return _depth_first(turned, rng)


def random_motion(rng: np.random.Generator, skeleton: dict, frames: int, *, near_180: bool = False) -> np.ndarray:
    """Channel values (frames, C): angles in degrees (within 0.01 of +-180 when ``near_180``), positions in metres."""
    names = [c for cs in skeleton["channels"] for c in cs]
    motion = np.empty((frames, len(names)))
    for k, name in enumerate(names):
        if name.endswith("position"):
            motion[:, k] = rng.normal(size=frames) * 0.5
        elif near_180:
            motion[:, k] = rng.choice([-1.0, 1.0], size=frames) * (180.0 - rng.uniform(0.0, 0.01, size=frames))
        else:
            motion[:, k] = rng.uniform(-180.0, 180.0, size=frames)
    return motion


#: The notebook's toy skeleton (its public check): hips with 6 channels, a spine, its End Site, an arm.
TOY = {"names": ["hips", "spine", "spine_end", "arm"], "parents": [-1, 0, 1, 0],
       "offsets": np.array([[0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.5, 0.0], [1.0, 0.0, 0.0]]),
       "channels": [["Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation"],
                    ["Xrotation", "Yrotation", "Zrotation"], [], ["Yrotation"]]}
TOY_FRAME = np.array([1.0, 2.0, 3.0, 90.0, 0.0, 0.0, 0.0, 0.0, -90.0, 30.0])
#: The toy with its spine bent (30° about x, then 40° about y): the End Site's orientation is the spine's,
#: which is not the identity.
TOY_BENT = np.array([1.0, 2.0, 3.0, 90.0, 0.0, 0.0, 30.0, 40.0, 0.0, 30.0])


def _unseen_skeletons(rng: np.random.Generator) -> Iterator[tuple[str, dict, bool, tuple]]:
    """(label, skeleton, angles near 180?, tags) of the hidden skeletons."""
    for order in ("ZXY", "ZYX", "YXZ"):
        yield f"all joints {order}", random_skeleton(rng, 6, orders=(order,)), False, ("order", order)
    yield "position channels below the root", random_skeleton(rng, 7, positions_below_root=True), False, ("positions",)
    yield "deep chain of 20", random_skeleton(rng, 20, chain=True), False, ("deep",)
    yield "five children of the root", random_skeleton(rng, 9, root_children=5), False, ("branching",)
    yield "angles near +-180°", random_skeleton(rng, 6), True, ("near_180",)


#: Two rotation channels listed against XYZ's order: ``Zrotation Xrotation`` is Rz Rx, which XYZ's order turns into Rx Rz.
_AGAINST_XYZ = ("ZX", "YX", "ZY")


def _few_rotations(rng: np.random.Generator) -> dict:
    """A chain whose joints below the root have one or two rotation channels, and in every draw a joint of two
    listed against XYZ's order and a joint of one, each with joints below it that have channels: a reader that
    completes a short joint to XYZ's order, or steps through a frame three values at a time, moves them."""
    skeleton = random_skeleton(rng, 7, chain=True, rotation_counts=(1, 2))
    against, single = (int(j) for j in rng.choice(np.arange(1, 6), size=2, replace=False))
    skeleton["channels"][against] = _rotations(str(rng.choice(_AGAINST_XYZ)))
    skeleton["channels"][single] = _rotations(str(rng.choice(["X", "Y", "Z"])))
    return skeleton


def _file_skeletons(rng: np.random.Generator) -> Iterator[tuple[str, dict, tuple]]:
    """(label, skeleton, tags) of the channel layouts real files have besides six root channels and three
    rotations per joint (each a family: tagged by its name)."""
    yield ("position channels after the rotations, on the root and below it",
           random_skeleton(rng, 7, root="positions last", positions_below_root=True, positions_after=True),
           ("positions_after",))
    yield "a root with rotation channels only", random_skeleton(rng, 6, root="rotations only"), ("root_rotations_only",)
    yield "joints with one or two rotation channels", _few_rotations(rng), ("few_rotations",)
    yield "a joint with two End Sites", random_skeleton(rng, 5, end_sites=2), ("two_end_sites",)


def _public_file_skeletons(seed: int) -> Iterator[tuple[str, dict, tuple, np.random.Generator]]:
    """One skeleton of each of :func:`_file_skeletons`' layouts for a public case, with the generator to draw its
    motion from: every layout a hidden case holds, check shows (drawn on a seed of its own, so the grading stream
    and the hidden rows are as before)."""
    rng = np.random.default_rng(seed)
    for label, skeleton, tags in _file_skeletons(rng):
        yield f"a file's layout: {label}", skeleton, tags, rng


# --- case generators ------------------------------------------------------------------------------

def _channel_rotation_fixed(rng: np.random.Generator, ctx: CaseContext) -> Iterator[CaseRow]:
    yield CaseRow("Zrotation Xrotation Yrotation (30, 45, 60)", (_rotations("ZXY"), np.array([30.0, 45.0, 60.0])),
                  public=True)
    yield CaseRow("position channels do not rotate", (["Xposition", "Yposition", "Zposition", "Yrotation"],
                                                      np.array([1.0, 2.0, 3.0, 90.0])), public=True, tags=("positions",))
    yield CaseRow("no channels (an End Site)", ([], np.zeros(0)), public=True, tags=("empty",))
    yield CaseRow("Xrotation Zrotation Yrotation, the values as a list", (_rotations("XZY"), [-30.0, 120.0, 45.0]),
                  public=True, tags=("list",))
    for order in TAIT_BRYAN:
        yield CaseRow(f"order {order}", (_rotations(order), rng.uniform(-180, 180, size=3)), tags=("order", order))
    yield CaseRow("two channels Zrotation Xrotation", (_rotations("ZX"), rng.uniform(-180, 180, size=2)), tags=("order",))
    yield CaseRow("angles near +-180°", (_rotations("YXZ"), np.array([179.999, -179.999, 180.0])), tags=("near_180",))
    mixed = ["Zrotation", "Xposition", "Yrotation", "Yposition", "Xrotation", "Zposition"]
    yield CaseRow("rotations between position channels", (mixed, rng.uniform(-180, 180, size=6)), tags=("positions",))
    yield CaseRow("values as a list", (_rotations("YZX"), [float(v) for v in rng.uniform(-180, 180, size=3)]),
                  tags=("list",))


def _channel_rotation_random(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[CaseRow]:
    for i in range(n):
        order = str(rng.choice(TAIT_BRYAN))
        yield CaseRow(f"random {order} #{i}", (_rotations(order), rng.uniform(-180, 180, size=3)), tags=(order,))


def _fk_frame_fixed(rng: np.random.Generator, ctx: CaseContext) -> Iterator[CaseRow]:
    yield CaseRow("toy skeleton", (TOY, TOY_FRAME), public=True)
    yield CaseRow("toy skeleton at rest", (TOY, np.zeros(10)), public=True, tags=("rest",))
    yield CaseRow("toy skeleton, the spine bent (its End Site turns with it)", (TOY, TOY_BENT), public=True,
                  tags=("end_site",))
    for label, skeleton, tags, own in _public_file_skeletons(41):
        yield CaseRow(label, (skeleton, random_motion(own, skeleton, 1)[0]), public=True, tags=tags)
    for label, skeleton, near_180, tags in _unseen_skeletons(rng):
        yield CaseRow(label, (skeleton, random_motion(rng, skeleton, 1, near_180=near_180)[0]), tags=tags)
    for label, skeleton, tags in _file_skeletons(rng):
        yield CaseRow(label, (skeleton, random_motion(rng, skeleton, 1)[0]), tags=tags)


def _fk_frame_random(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[CaseRow]:
    for i in range(n):
        skeleton = random_skeleton(rng, int(rng.integers(2, 12)))
        yield CaseRow(f"random skeleton #{i}", (skeleton, random_motion(rng, skeleton, 1)[0]))


def _fk_clip_fixed(rng: np.random.Generator, ctx: CaseContext) -> Iterator[CaseRow]:
    yield CaseRow("toy skeleton, 2 frames", (TOY, np.stack([TOY_FRAME, np.zeros(10)])), public=True)
    yield CaseRow("toy skeleton, the spine bent", (TOY, np.stack([TOY_BENT, TOY_FRAME, TOY_BENT[::-1]])), public=True,
                  tags=("end_site",))
    for label, skeleton, tags, own in _public_file_skeletons(42):
        yield CaseRow(label, (skeleton, random_motion(own, skeleton, 3)), public=True, tags=tags)
    for label, skeleton, near_180, tags in _unseen_skeletons(rng):
        yield CaseRow(label, (skeleton, random_motion(rng, skeleton, 5, near_180=near_180)), tags=tags)
    for label, skeleton, tags in _file_skeletons(rng):
        yield CaseRow(label, (skeleton, random_motion(rng, skeleton, 4)), tags=tags)
    skeleton = random_skeleton(rng, 8)
    yield CaseRow("a clip of one frame", (skeleton, random_motion(rng, skeleton, 1)), tags=("single",))


def _fk_clip_random(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[CaseRow]:
    for i in range(n):
        skeleton = random_skeleton(rng, int(rng.integers(2, 12)))
        yield CaseRow(f"random clip #{i}", (skeleton, random_motion(rng, skeleton, int(rng.integers(2, 30)))))


def _wxyz_to_xyzw_fixed(rng: np.random.Generator, ctx: CaseContext) -> Iterator[CaseRow]:
    yield CaseRow("[1, 2, 3, 4]", (np.array([1.0, 2.0, 3.0, 4.0]),), public=True)
    yield CaseRow("a list, as the self-check passes", ([1.0, 2.0, 3.0, 4.0],), public=True, tags=("list",))
    yield CaseRow("a clip's orientations (frames x joints x 4)", (rng.normal(size=(3, 2, 4)),), tags=("batch",))
    yield CaseRow("a list of lists", (rng.normal(size=(3, 4)).tolist(),), tags=("list",))


def _wxyz_to_xyzw_random(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[CaseRow]:
    for i in range(n):
        shape = (*(int(s) for s in rng.integers(1, 6, size=int(rng.integers(0, 3)))), 4)
        yield CaseRow(f"random stack of {len(shape) - 1} axes #{i}", (rng.normal(size=shape),))


#: The notebook's hand-written file: a 3-channel root with two End Sites, tabs, CRLF, numbers in every notation.
HAND = ("HIERARCHY\r\nROOT\tmixamorig:Hips\r\n{\r\n\tOFFSET\t0\t0\t0\r\n\tCHANNELS\t3\tZrotation\tXrotation\tYrotation\r\n"
        "\tEnd Site\r\n\t{\r\n\t\tOFFSET\t0\t.5\t0\r\n\t}\r\n\tEnd Site\r\n\t{\r\n\t\tOFFSET\t1e-01\t0\t0\r\n\t}\r\n}\r\n"
        "MOTION\r\nFrames:\t1\r\nFrame Time:\t8.333333e-03\r\n90\t0\t-4.5E+01")


def _toy_text(frames: int) -> str:
    return bvh_text(TOY, np.stack([TOY_FRAME, np.zeros(10), TOY_BENT])[:frames].reshape(frames, 10), 0.0333333)


def _parse_bvh_fixed(rng: np.random.Generator, ctx: CaseContext) -> Iterator[CaseRow]:
    toy = _toy_text(2)
    yield CaseRow("toy skeleton, 2 frames", (toy,), public=True)
    yield CaseRow("toy skeleton with tabs, CRLF line ends and no final newline",
                  (bvh_variant(bvh_variant(bvh_variant(_toy_text(3), "tabs"), "CRLF line ends"), "no final newline"),),
                  public=True, tags=("whitespace", "tabs", "CRLF line ends", "no final newline"))
    yield CaseRow("a file as other exporters write it: two End Sites, a namespace, exponents, CRLF", (HAND,), public=True,
                  tags=("two_end_sites", "namespaced names", "numbers in exponent notation", "CRLF line ends"))
    yield CaseRow("Frames: 0 (a skeleton without motion)", (_toy_text(0),), public=True, tags=("empty",))
    yield CaseRow("a truncated file", (toy[: len(toy) // 3],), public=True, tags=("invalid",))
    yield CaseRow("the last frame missing", (toy.rsplit("\n", 2)[0] + "\n",), public=True, tags=("invalid",))
    yield CaseRow("toy skeleton with blank lines", (bvh_variant(toy, "blank lines"),), public=True,
                  tags=("text", "blank lines"))
    for label, skeleton, near_180, tags in _unseen_skeletons(rng):
        text = bvh_text(skeleton, random_motion(rng, skeleton, 3, near_180=near_180), 1 / 120)
        yield CaseRow(label, (text,), tags=tags)
    files = list(_file_skeletons(rng))
    for label, skeleton, tags in files:
        yield CaseRow(label, (bvh_text(skeleton, random_motion(rng, skeleton, 3), 1 / 30),), tags=tags)
    skeleton = random_skeleton(rng, 4)
    yield CaseRow("no frames", (bvh_text(skeleton, np.zeros((0, sum(len(c) for c in skeleton["channels"]))), 0.01),),
                  tags=("empty",))
    text = bvh_text(skeleton, random_motion(rng, skeleton, 2), 0.01)
    yield CaseRow("a truncated file", (text[: len(text) // 3],), tags=("invalid",))
    yield CaseRow("a frame missing at the end", (text.rsplit("\n", 2)[0],), tags=("invalid",))
    # every style of file, written from two clean clips: one of six channels on the root and three
    # rotations per joint, one of positions after the rotations
    clean = [text, bvh_text(files[0][1], random_motion(rng, files[0][1], 2), 1 / 24)]
    for style in TEXT_STYLES:
        for k, clip in enumerate(clean):
            yield CaseRow(f"{style} #{k + 1}", (bvh_variant(clip, style),), tags=("text", style))


def _parse_bvh_random(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[CaseRow]:
    for i in range(n):
        skeleton = random_skeleton(rng, int(rng.integers(2, 10)))
        yield CaseRow(f"random #{i}", (bvh_text(skeleton, random_motion(rng, skeleton, 4), 1 / 60),))


def _retarget_fixed(rng: np.random.Generator, ctx: CaseContext) -> Iterator[CaseRow]:
    base = random_skeleton(np.random.default_rng(0), 8, orders=("XYZ",))  # the public case has seeds of its own
    public = rest_turned(base, np.random.default_rng(1))
    yield CaseRow("turned rest pose, joints reordered", (public, random_motion(np.random.default_rng(2), public, 3), base),
                  public=True)
    base = random_skeleton(np.random.default_rng(3), 7, positions_below_root=True)
    public = rest_turned(base, np.random.default_rng(4), joints=4)
    yield CaseRow("position channels below a turned joint", (public, random_motion(np.random.default_rng(5), public, 2), base),
                  public=True, tags=("positions",))
    for label, skeleton, near_180, tags in _unseen_skeletons(rng):
        source = rest_turned(skeleton, rng)
        yield CaseRow(label, (source, random_motion(rng, source, 3, near_180=near_180), _depth_first(skeleton, rng)),
                      tags=tags)
    yield CaseRow("same rest pose", (base, random_motion(rng, base, 2), _depth_first(base, rng)), tags=("identity",))


def _retarget_random(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[CaseRow]:
    for i in range(n):
        skeleton = random_skeleton(rng, int(rng.integers(3, 12)))
        source = rest_turned(skeleton, rng, joints=3)
        yield CaseRow(f"random #{i}", (source, random_motion(rng, source, 2), skeleton))


def _local_pose_fixed(rng: np.random.Generator, ctx: CaseContext) -> Iterator[CaseRow]:
    spin = np.zeros((3, 10))
    spin[:, 3] = [170.0, 180.0, -170.0]
    yield CaseRow("toy skeleton, 2 frames", (TOY, np.stack([TOY_FRAME, TOY_FRAME])), public=True)
    yield CaseRow("turning past 180° (sign continuity)", (TOY, spin), public=True, tags=("flip",))
    turning = np.array([[0.0, 0.0, 0.0, 100.0 * k, 10.0 * k, -20.0, 30.0 + 10 * k, 40.0 - 15 * k, 25.0 * k, 30.0 - 40 * k]
                        for k in range(1, 7)])   # the hips turn past 180° and 540°; the spine turns about x, y and z
    yield CaseRow("toy skeleton, general angles, 6 frames turning twice past 180°", (TOY, turning), public=True,
                  tags=("flip",))
    for label, skeleton, tags, own in _public_file_skeletons(43):
        yield CaseRow(label, (skeleton, random_motion(own, skeleton, 3)), public=True, tags=tags)
    for label, skeleton, near_180, tags in _unseen_skeletons(rng):
        yield CaseRow(label, (skeleton, random_motion(rng, skeleton, 6, near_180=near_180)), tags=tags)
    for label, skeleton, tags in _file_skeletons(rng):
        yield CaseRow(label, (skeleton, random_motion(rng, skeleton, 4)), tags=tags)


def _local_pose_random(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[CaseRow]:
    for i in range(n):
        skeleton = random_skeleton(rng, int(rng.integers(2, 10)))
        motion = np.cumsum(rng.normal(scale=40.0, size=(20, sum(len(c) for c in skeleton["channels"]))), axis=0)
        yield CaseRow(f"random walk of angles #{i}", (skeleton, motion), tags=("flip",))


def _pose(rng: np.random.Generator, joints: int) -> tuple[np.ndarray, np.ndarray]:
    return rng.normal(size=(joints, 3)), np.array([geo.random_unit(rng, 4) for _ in range(joints)])


def _poses(rng: np.random.Generator, joints: int) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
    return _pose(rng, joints), _pose(rng, joints)


#: The near-identical poses, by their q0 . q1 (labels never state it): above 0.99 (where Holden's slerp
#: becomes a lerp that is not normalised again), just above 0.9995 (where many libraries switch to a
#: normalised lerp, 1.01e-6 rad off there), and nearly equal rotations (where the exact formula divides by
#: a small sine).
NEAR_DOTS = {"close": 0.995, "past the usual lerp switch": 0.999502, "nearly equal": 1 - 1e-9}
#: The blend parameters where a normalised lerp is furthest from slerp (1/2 -+ 1/(2 sqrt 3)), and halfway.
NEAR_TS = (0.2113249, 0.5, 0.7886751)


def _near(rng: np.random.Generator, q: np.ndarray, dot: float) -> np.ndarray:
    """Unit quaternions (M, 4) with ``q[j] . result[j] = dot``: each ``q[j]`` turned about a random axis."""
    half = np.arccos(dot)
    turned = []
    for a in q:
        d = np.concatenate([[np.cos(half)], np.sin(half) * geo.random_unit(rng)])
        turned.append(np.concatenate([[a[0] * d[0] - a[1:] @ d[1:]], a[0] * d[1:] + d[0] * a[1:] + np.cross(a[1:], d[1:])]))
    return np.array(turned)


def _blend_poses_fixed(rng: np.random.Generator, ctx: CaseContext) -> Iterator[CaseRow]:
    z20, z100 = (np.array([[np.cos(np.radians(a) / 2), 0, 0, np.sin(np.radians(a) / 2)]]) for a in (20, 100))
    yield CaseRow("halfway, 20° and 100° about z", ((np.zeros((1, 3)), z20), (np.array([[1.0, 2.0, 0.0]]), z100), 0.5),
                  public=True)
    yield CaseRow("the shorter arc (-q)", ((np.zeros((1, 3)), z20), (np.array([[1.0, 2.0, 0.0]]), -z100), 0.5),
                  public=True, tags=("flip",))
    a, b = _poses(np.random.default_rng(5), 3)   # the public case has a seed of its own
    yield CaseRow("three joints, general rotations, t = 0.3", (a, b, 0.3), public=True)
    yield CaseRow("equal rotations", ((np.zeros((1, 3)), z20), (np.ones((1, 3)), z20), 0.3), public=True, tags=("equal",))
    axis, theta = np.array([1.0, 2.0, -2.0]) / 3, 2 * np.arccos(NEAR_DOTS["past the usual lerp switch"])
    near = [(np.zeros((1, 3)), np.array([[np.cos(a / 2), *(np.sin(a / 2) * axis)]])) for a in (0.0, theta)]
    yield CaseRow("near-identical rotations, q0 . q1 just above 0.9995", (*near, NEAR_TS[0]), public=True, tags=("near",))
    a, b = _poses(np.random.default_rng(7), 2)
    yield CaseRow("two joints, poses as lists", ((a[0].tolist(), a[1].tolist()), (b[0].tolist(), b[1].tolist()), 0.7),
                  public=True, tags=("list",))
    a, b = _poses(rng, 6)
    yield CaseRow("t = 0", (a, b, 0.0), tags=("ends",))
    yield CaseRow("t = 1", (a, b, 1.0), tags=("ends",))
    yield CaseRow("equal poses", (a, a, 0.4), tags=("equal",))
    yield CaseRow("antipodal rotations", (a, (b[0], -a[1]), 0.3), tags=("flip",))
    for kind, dot in NEAR_DOTS.items():   # either sign of q1: the shorter arc too
        a = _pose(rng, 4)
        b = (rng.normal(size=(4, 3)), _near(rng, a[1], dot) * rng.choice([-1.0, 1.0], size=(4, 1)))
        for k, t in enumerate(NEAR_TS):
            yield CaseRow(f"near-identical rotations, {kind} (+-q1) #{k + 1}", (a, b, t), tags=("near",))
    a, b = _poses(rng, 3)
    yield CaseRow("poses as lists", ((a[0].tolist(), a[1].tolist()), (b[0].tolist(), b[1].tolist()), 0.6), tags=("list",))


def _blend_poses_random(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[CaseRow]:
    for i in range(n):
        a, b = _poses(rng, int(rng.integers(1, 20)))
        tags = ("flip",) if np.any(np.sum(a[1] * b[1], axis=1) < 0) else ()
        yield CaseRow(f"random #{i}", (a, b, float(rng.uniform())), tags=tags)


def _clip(frames: int, joints: int, r: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A clip's (translations (F, M, 3), rotations [w, x, y, z] (F, M, 4)), neighbours close and sign-continuous."""
    steps = np.array([[geo.random_unit(r, 4) for _ in range(joints)] for _ in range(frames)])
    rotations = np.cumsum(np.abs(steps) * [4.0, 0.3, 0.3, 0.3], axis=0)
    rotations /= np.linalg.norm(rotations, axis=-1, keepdims=True)
    return np.cumsum(r.normal(scale=0.05, size=(frames, joints, 3)), axis=0), rotations


def _near_clip(frames: int, joints: int, dot: float, r: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A sign-continuous clip whose neighbouring frames' rotations have q_f . q_f-1 = dot at every joint."""
    rotations = [np.array([geo.random_unit(r, 4) for _ in range(joints)])]
    for _ in range(frames - 1):
        rotations.append(_near(r, rotations[-1], dot))
    return np.cumsum(r.normal(scale=0.05, size=(frames, joints, 3)), axis=0), np.array(rotations)


def _resample_fixed(rng: np.random.Generator, ctx: CaseContext) -> Iterator[CaseRow]:
    public = _clip(9, 3, np.random.default_rng(0))
    yield CaseRow("60 -> 30 fps (the last new frame is the clip's last)", (public, 1 / 60, 1 / 30), public=True,
                  tags=("last",))
    yield CaseRow("60 -> 24 fps", (public, 1 / 60, 1 / 24), public=True)
    yield CaseRow("a clip of one frame", (_clip(1, 3, np.random.default_rng(1)), 1 / 30, 1 / 60), public=True,
                  tags=("single",))
    far = _pose(np.random.default_rng(2), 2)
    far_clip = (np.stack([far[0], far[0] + 1.0, far[0] - 0.5]), np.stack([far[1], _near(np.random.default_rng(3), far[1], 0.9),
                                                                           _near(np.random.default_rng(4), far[1], 0.8)]))
    yield CaseRow("60 -> 50 fps, neighbouring frames far apart", (far_clip, 1 / 60, 1 / 50), public=True)
    yield CaseRow("near-identical neighbouring frames", (_near_clip(4, 3, NEAR_DOTS["past the usual lerp switch"],
                                                                    np.random.default_rng(6)), 1 / 60, NEAR_TS[0] / 60),
                  public=True, tags=("near",))
    yield CaseRow("60 -> 120 fps", (_clip(7, 4, rng), 1 / 60, 1 / 120), tags=("upsample",))
    yield CaseRow("the same rate", (_clip(5, 2, rng), 0.04, 0.04), tags=("identity",))
    yield CaseRow("one frame", (_clip(1, 3, rng), 1 / 30, 1 / 60), tags=("single",))
    yield CaseRow("a new rate longer than the clip", (_clip(4, 2, rng), 0.01, 0.5), tags=("single",))
    for kind, dot in NEAR_DOTS.items():
        yield CaseRow(f"near-identical neighbouring frames, {kind}",
                      (_near_clip(4, 3, dot, rng), 1 / 60, NEAR_TS[0] / 60), tags=("near",))


def _resample_random(rng: np.random.Generator, n: int, ctx: CaseContext) -> Iterator[CaseRow]:
    for i in range(n):
        dt, new = float(rng.uniform(0.005, 0.05)), float(rng.uniform(0.005, 0.05))
        yield CaseRow(f"random #{i}", (_clip(int(rng.integers(2, 40)), int(rng.integers(1, 8)), rng), dt, new))


CASES = {"parse_bvh": CaseGenerator(_parse_bvh_fixed, _parse_bvh_random),
         "channel_rotation": CaseGenerator(_channel_rotation_fixed, _channel_rotation_random),
         "fk_frame": CaseGenerator(_fk_frame_fixed, _fk_frame_random),
         "fk_clip": CaseGenerator(_fk_clip_fixed, _fk_clip_random),
         "wxyz_to_xyzw": CaseGenerator(_wxyz_to_xyzw_fixed, _wxyz_to_xyzw_random),
         "retarget": CaseGenerator(_retarget_fixed, _retarget_random),
         "local_pose": CaseGenerator(_local_pose_fixed, _local_pose_random),
         "blend_poses": CaseGenerator(_blend_poses_fixed, _blend_poses_random),
         "resample": CaseGenerator(_resample_fixed, _resample_random)}


# --- misconceptions ---------------------------------------------------------------------------------

def channel_rotation_variant(channels: list[str], values: np.ndarray, bug: str = "") -> np.ndarray:
    """A joint's local rotation (3, 3), right (``bug=""``) or with one channel mistake (``_CHANNEL_BUGS``)."""
    rotations = [(c[0].lower(), float(v)) for c, v in zip(channels, values) if c.endswith("rotation")]
    if bug == "bvh_channel_order":
        rotations = sorted(rotations)
    if bug == "bvh_extrinsic":
        rotations = rotations[::-1]
    R = np.eye(3)
    for axis, value in rotations:
        R = R @ geo.elementary(axis, value if bug == "bvh_degrees" else np.radians(value))
    return R


def bvh_fk_variant(skeleton: dict, frame: np.ndarray, bug: str = "") -> tuple[np.ndarray, np.ndarray]:
    """Global positions (M, 3) and orientation matrices (M, 3, 3) of one frame, right (``bug=""``) or with
    one mistake of ``_FK_BUGS`` (``bvh_xyzw`` is a layout mistake, detected on the quaternions)."""
    frame = np.asarray(frame, dtype=float)
    offsets = np.asarray(skeleton["offsets"], dtype=float)
    M = len(skeleton["names"])
    positions, orientations, start = np.zeros((M, 3)), np.zeros((M, 3, 3)), 0
    for j, (parent, channels) in enumerate(zip(skeleton["parents"], skeleton["channels"])):
        values = frame[start:start + len(channels)]
        start += len(channels)
        t = offsets[j] + [sum(v for c, v in zip(channels, values) if c == f"{a}position") for a in "XYZ"]
        R = channel_rotation_variant(channels, values, bug)
        if parent < 0:
            orientations[j], positions[j] = R, t
            continue
        orientations[j] = R @ orientations[parent] if bug == "bvh_compose_order" else orientations[parent] @ R
        turn = orientations[j] if bug == "bvh_own_rotation" else orientations[parent]
        positions[j] = positions[parent] + turn @ t
    return positions, orientations


def _quaternion_matrices(quaternions: Any) -> np.ndarray:
    q = np.asarray(quaternions, dtype=float)
    return np.array([geo.quat_to_matrix(x) for x in q.reshape(-1, 4)]).reshape((*q.shape[:-1], 3, 3))


def _only(matches: list[str]) -> str | None:
    """The mistake that explains an answer, when exactly one does: on some inputs two mistakes give the same
    answer (ignoring the order of "ZYX" and reversing it both give Rx Ry Rz), and naming either could be wrong."""
    return matches[0] if len(matches) == 1 else None


def _fk_detector(variant: Callable[[Case, str], tuple[np.ndarray, np.ndarray]]) -> Detector:
    """A detector for (positions, quaternions) answers: positions within tol and the quaternions' rotations
    within tol of one variant (so either sign of each quaternion matches)."""
    def detect(rubric: FunctionRubric, case: Case, expected: Any, received: Any) -> str | None:
        if not (isinstance(received, tuple) and len(received) == 2):
            return None
        tol = max(rubric.tol, 1e-6)
        positions, quaternions = (x if isinstance(x, np.ndarray) else np.zeros(0) for x in received)  # arrays only
        if quaternions.shape[-1:] != (4,) or not np.all(np.isfinite(quaternions)):
            return None
        right = variant(case, "")
        matches = ["bvh_xyzw"] if close(positions, right[0], tol) and close(
            _quaternion_matrices(quaternions[..., [3, 0, 1, 2]]), right[1], tol) else []
        for bug in _FK_BUGS:
            wrong = variant(case, bug)
            if close(positions, wrong[0], tol) and close(_quaternion_matrices(quaternions), wrong[1], tol):
                matches.append(bug)
        return _only(matches)
    return detect


_CHANNEL_BUGS = ("bvh_channel_order", "bvh_degrees", "bvh_extrinsic")
_FK_BUGS = (*_CHANNEL_BUGS, "bvh_own_rotation", "bvh_compose_order")


def _channel_detector(rubric: FunctionRubric, case: Case, expected: Any, received: Any) -> str | None:
    """The channel mistake whose rotation (3, 3) the answer is, when exactly one is."""
    tol, (channels, values) = max(rubric.tol, 1e-6), case.args
    return _only([bug for bug in _CHANNEL_BUGS if close(received, channel_rotation_variant(channels, values, bug), tol)])


def _frame_variant(case: Case, bug: str) -> tuple[np.ndarray, np.ndarray]:
    skeleton, frame = case.args
    return bvh_fk_variant(skeleton, frame, bug)


def _clip_variant(case: Case, bug: str) -> tuple[np.ndarray, np.ndarray]:
    skeleton, motion = case.args
    frames = [bvh_fk_variant(skeleton, frame, bug) for frame in np.atleast_2d(motion)]
    return np.array([f[0] for f in frames]), np.array([f[1] for f in frames])


def _long_way(q0: np.ndarray, q1: np.ndarray, t: float) -> np.ndarray:
    """Slerp (M, 4) of unit quaternions without the flip to the shorter arc: the long way wherever q0 . q1 < 0."""
    omega = np.arccos(np.clip(np.sum(q0 * q1, axis=-1, keepdims=True), -1.0, 1.0))
    sin = np.where(np.sin(omega) < 1e-9, 1.0, np.sin(omega))
    return np.where(np.sin(omega) < 1e-9, q0, (np.sin((1 - t) * omega) * q0 + np.sin(t * omega) * q1) / sin)


def _blend_detector(rubric: FunctionRubric, case: Case, expected: Any, received: Any) -> str | None:
    """``long_arc`` when the rotations are slerp's the long way round at the joints where q_a . q_b < 0."""
    if not (isinstance(received, tuple) and len(received) == 2 and isinstance(received[1], np.ndarray)):
        return None
    (_, qa), (_, qb), t = case.args
    qa, qb = (np.asarray(q, dtype=float) for q in (qa, qb))
    qa, qb = qa / np.linalg.norm(qa, axis=-1, keepdims=True), qb / np.linalg.norm(qb, axis=-1, keepdims=True)
    if received[1].shape != qa.shape or not np.all(np.isfinite(received[1])) or not np.any(np.sum(qa * qb, axis=-1) < 0):
        return None
    long = _long_way(qa, qb, float(t))
    if np.all(rotation_angles(received[1], long) < max(rubric.angle_tol, 1e-6)) and \
            not np.all(rotation_angles(received[1], np.asarray(expected[1], dtype=float)) < max(rubric.angle_tol, 1e-6)):
        return "long_arc"
    return None


DETECTORS = {
    "channel_rotation": (_channel_detector,),
    "fk_frame": (_fk_detector(_frame_variant),),
    "fk_clip": (_fk_detector(_clip_variant),),
    "blend_poses": (_blend_detector,),
    "wxyz_to_xyzw": (quat_reversed,),
}


# --- comparisons ----------------------------------------------------------------------------------

def _joint_label(case: Case, index: tuple[Any, ...]) -> str:
    skeleton = case.args[0] if isinstance(case.args[0], dict) else None
    joint = int(index[-1])
    name = f" ({skeleton['names'][joint]})" if skeleton and joint < len(skeleton["names"]) else ""
    return (f"frame {index[0]}, " if len(index) > 1 else "") + f"joint {joint}{name}"


def _pose_pair(value: Any, expected: Any) -> tuple[np.ndarray, np.ndarray]:
    """(positions, quaternions) of an answer, each of its expected shape, or :class:`Mismatch`."""
    if not (isinstance(value, tuple) and len(value) == 2):
        raise Mismatch(f"should return a tuple (positions, quaternions), got {describe(value)}")
    return (array_of(value[0], np.shape(expected[0]), "the positions"),
            array_of(value[1], np.shape(expected[1]), "the quaternions"))


def rotation_angles(quats: np.ndarray, quats_e: np.ndarray) -> np.ndarray:
    """The angle (radians, in [0, pi]) of the rotation between unit quaternions (..., 4) and (..., 4), either sign:
    4 atan2(|q - q_e|, |q + q_e|) with -q_e where that is nearer, well-conditioned near 0, where
    2 arccos(|q . q_e|) would turn a rounding of 1e-16 into an angle of 3e-8."""
    side = np.where(np.sum(quats * quats_e, axis=-1, keepdims=True) < 0, -1.0, 1.0)
    return 4 * np.arctan2(np.linalg.norm(quats - side * quats_e, axis=-1), np.linalg.norm(quats + side * quats_e, axis=-1))


def compare_pose(case: Case, expected: Any, received: Any, rubric: FunctionRubric, *, signed: bool = False) -> Verdict:
    """(positions (..., 3), quaternions (..., 4)): positions within ``tol`` metres, each quaternion unit and its
    rotation within ``angle_tol`` radians of the expected one (``q`` or ``-q``; with ``signed``, also on the side
    of the expected quaternion)."""
    positions_e, quats_e = (np.asarray(x, dtype=float) for x in expected)
    positions, quats = _pose_pair(received, expected)
    distance = np.linalg.norm(positions - positions_e, axis=-1)
    if distance.size and distance.max() > rubric.tol:
        worst = np.unravel_index(int(np.argmax(distance)), distance.shape)
        return Verdict(False, f"{_joint_label(case, worst)} is {distance.max():.4g} m from where it should be",
                       float(distance.max()), "m")
    norms = np.linalg.norm(quats, axis=-1)
    if norms.size and np.abs(norms - 1).max() > 1e-6:
        return Verdict(False, f"the quaternions should be unit; one has norm {norms.flat[np.argmax(np.abs(norms - 1))]:.6g}")
    angle = rotation_angles(quats, quats_e)
    if angle.size and angle.max() > rubric.angle_tol:
        worst = np.unravel_index(int(np.argmax(angle)), angle.shape)
        return Verdict(False, f"the orientation of {_joint_label(case, worst)} is off by {np.degrees(angle.max()):.4g}°",
                       float(angle.max()), "rad")
    dots = np.sum(quats * quats_e, axis=-1)
    if signed and dots.size and dots.min() < 0:
        worst = np.unravel_index(int(np.argmin(dots)), dots.shape)
        return Verdict(False, f"the quaternion of {_joint_label(case, worst)} is the right rotation with the wrong sign "
                              f"(this function's quaternions have a fixed sign, see its contract)")
    return Verdict(True, error=float(distance.max(initial=0.0)), unit="m")


def _signed_pose(case: Case, expected: Any, received: Any, rubric: FunctionRubric) -> Verdict:
    return compare_pose(case, expected, received, rubric, signed=True)


def compare_retarget(case: Case, expected: Any, received: Any, rubric: FunctionRubric) -> Verdict:
    """A target motion (F, C_target) is right when it puts every joint where the source motion does."""
    source, motion, target = case.args
    values = array_of(received, np.shape(expected), "the target motion")
    order = [target["names"].index(name) for name in source["names"]]
    worst, where = 0.0, ""
    for f, (frame, new) in enumerate(zip(np.atleast_2d(motion), values)):
        error = np.linalg.norm(bvh_fk_variant(target, new)[0][order] - bvh_fk_variant(source, frame)[0], axis=-1)
        if error.max(initial=0.0) > worst:
            worst, where = float(error.max()), f"at frame {f}, {source['names'][int(np.argmax(error))]}"
    if worst > rubric.tol:
        return Verdict(False, f"{where} is {worst:.4g} m from where the source motion puts it", worst, "m")
    return Verdict(True, error=worst, unit="m")


def _same_list(value: Any, wanted: list[Any]) -> bool:
    """A list (or, for numbers, an array) equal to ``wanted`` entry by entry."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    return isinstance(value, list) and len(value) == len(wanted) and all(
        (_same_list(v, w) if isinstance(w, list) else v == w) for v, w in zip(value, wanted))


def compare_parsed(case: Case, expected: Any, received: Any, rubric: FunctionRubric) -> Verdict:
    """(skeleton, motion, frame_time) of a BVH text: names, parents and channels exactly, offsets, motion
    and frame time within ``tol``. The function's outputs travel with the ``data`` codec."""
    if not (isinstance(received, tuple) and len(received) == 3):
        raise Mismatch(f"should return a tuple (skeleton, motion, frame_time), got {describe(received)}")
    skeleton_e, motion_e, dt_e = expected
    skeleton = received[0]
    if not isinstance(skeleton, dict):
        raise Mismatch(f"the skeleton should be a dict, got {describe(skeleton)}")
    for key in ("names", "parents", "channels"):
        if not _same_list(skeleton.get(key), list(skeleton_e[key])):
            got = skeleton.get(key)
            shown = repr(got if isinstance(got, (list, np.ndarray)) else describe(got))[:200]
            message = f"skeleton[{key!r}] is wrong: got {shown}"
            return Verdict(False, message if case.public else f"skeleton[{key!r}] is wrong")
    for what, got, want in (("skeleton['offsets']", skeleton.get("offsets"), skeleton_e["offsets"]),
                            ("the motion", received[1], motion_e), ("the frame time", received[2], dt_e)):
        value = array_of(got, np.shape(want), what)
        error = float(np.abs(value - np.asarray(want, dtype=float)).max(initial=0.0))
        if error > rubric.tol:
            return Verdict(False, f"{what} is off by up to {error:.3g}", error)
    return Verdict(True)




# --- pictures -------------------------------------------------------------------------------------

def _skeleton_picture(rubric: FunctionRubric, case: Case, expected: Any, received: Any) -> str | None:
    """The student's skeleton over the reference's at the frame where a joint is furthest from where it
    should be (Y-up, drawn with y upwards); None when the answer has no positions of the right shape."""
    from .. import figures  # matplotlib, only where a picture is drawn

    if not (isinstance(received, tuple) and len(received) == 2 and isinstance(expected, tuple)):
        return None
    want = figures.finite(expected[0])
    got = figures.finite(received[0], want.shape) if want is not None else None
    if want is None or got is None:
        return None
    want, got = want.reshape(-1, *want.shape[-2:]), got.reshape(-1, *got.shape[-2:])   # (frames, M, 3)
    frame = int(np.argmax(np.linalg.norm(got - want, axis=-1).max(axis=-1)))
    title = f"{rubric.name}: {case.label}" + (f", frame {frame}" if len(want) > 1 else "")
    up = [0, 2, 1]   # BVH's y up is the picture's vertical axis
    return figures.skeleton_png(list(case.args[0]["parents"]), want[frame][:, up], got[frame][:, up], title, "xzy")


NOTEBOOK = NotebookModule(
    cases=CASES, detectors=DETECTORS, independent=INDEPENDENT,
    misconceptions=hints("bvh_channel_order", "bvh_degrees", "bvh_extrinsic", "bvh_own_rotation", "bvh_compose_order",
                         "bvh_xyzw", "long_arc", "quat_reversed"),
    function_hints={("long_arc", "blend_poses"): " Per joint: where q_a . q_b < 0, blend towards -q_b (np.where on the "
                                                 "dot products, as in notebook 02's quat_slerp)."},
    comparators={"bvh_parse": Comparison(compare_parsed), "bvh_pose": Comparison(compare_pose),
                 "bvh_pose_signed": Comparison(_signed_pose), "bvh_retarget": Comparison(compare_retarget)},
    codecs={"parse_bvh": "data"},
    pictures={"fk_frame": _skeleton_picture, "fk_clip": _skeleton_picture})
