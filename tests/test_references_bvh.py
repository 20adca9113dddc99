"""04_character_animation references: BVH parsing, channel rotations against scipy, FK against Pinocchio.

The Pinocchio model of a BVH skeleton is built here, independently of the notebook: a free-flyer for the
root, a spherical joint for every other joint with rotation channels (a translation joint before it when
the joint has position channels too), End Sites as frames fixed to their parent joint. Channel values
become Pinocchio configurations through scipy's ``Rotation.from_euler`` with the channels' axes as an
uppercase (intrinsic) sequence.
"""
from __future__ import annotations

import re

import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial.transform import Rotation, Slerp

from grader.judge.references import load_references
from grader.rubric import FunctionRubric, NotebookRubric

NOTEBOOK = "04_character_animation"
FUNCTIONS = ("parse_bvh", "channel_rotation", "fk_frame", "fk_clip", "wxyz_to_xyzw", "retarget", "local_pose",
             "blend_poses", "resample", "make_a_pose")
CLIPS = ("walk60", "run_forward")
TAIT_BRYAN = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")


@pytest.fixture(scope="module")
def bvh(layout):
    """The notebook's functions (the graded ones and the given A-pose builder), loaded from the master."""
    rubric = NotebookRubric(NOTEBOOK, "", tuple(FunctionRubric(name, 1.0, "array") for name in FUNCTIONS))
    return load_references(layout, rubric).functions


@pytest.fixture(scope="module")
def clips(layout, bvh):
    return {name: bvh["parse_bvh"]((layout.data / "bvh" / f"{name}.bvh").read_text()) for name in CLIPS}


# --- an independent oracle: Pinocchio ------------------------------------------------------------

def _axes(channels: list[str], kind: str) -> str:
    return "".join(c[0] for c in channels if c.endswith(kind))


class PinocchioSkeleton:
    """A Pinocchio model of a BVH skeleton and the configuration of a frame of channel values."""

    def __init__(self, skeleton: dict):
        self.skeleton = skeleton
        self.model = pin.Model()
        self.frame_of = {}       # BVH joint index -> Pinocchio frame id of that joint's origin
        self.rotation_joint = {}  # BVH joint index -> Pinocchio joint id that carries its rotation
        for j, (name, parent, offset, channels) in enumerate(zip(
                skeleton["names"], skeleton["parents"], skeleton["offsets"], skeleton["channels"])):
            placement = pin.SE3(np.eye(3), np.asarray(offset, dtype=float))
            parent_joint = 0 if parent < 0 else self.rotation_joint[parent]
            if parent < 0:
                joint = self.model.addJoint(0, pin.JointModelFreeFlyer(), placement, name)
            elif not channels:
                self.frame_of[j] = self.model.addFrame(
                    pin.Frame(name, parent_joint, placement, pin.FrameType.OP_FRAME))
                continue
            else:
                if _axes(channels, "position"):
                    parent_joint = self.model.addJoint(parent_joint, pin.JointModelTranslation(), placement,
                                                       name + "_translation")
                    placement = pin.SE3.Identity()
                joint = self.model.addJoint(parent_joint, pin.JointModelSpherical(), placement, name)
            self.rotation_joint[j] = joint
            self.frame_of[j] = self.model.addFrame(
                pin.Frame(name + "_origin", joint, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
        self.data = self.model.createData()

    def configuration(self, frame: np.ndarray) -> np.ndarray:
        q, start = [], 0
        for channels in self.skeleton["channels"]:
            values = dict(zip(channels, frame[start:start + len(channels)]))
            start += len(channels)
            if not channels:
                continue
            axes = _axes(channels, "rotation")
            angles = [values[a + "rotation"] for a in axes]
            quat = Rotation.from_euler(axes, angles, degrees=True).as_quat() if axes else np.array([0, 0, 0, 1.0])
            position = [values.get(a + "position", 0.0) for a in "XYZ"]
            if len(q) == 0:  # the root's free-flyer: the OFFSET is its placement, channels add to it
                q += [*position, *quat]
            else:
                q += ([*position] if _axes(channels, "position") else []) + [*quat]
        return np.array(q)

    def placements(self, frame: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Global positions (M, 3) and rotation matrices (M, 3, 3) of every BVH joint, End Sites included."""
        pin.framesForwardKinematics(self.model, self.data, self.configuration(frame))
        frames = [self.data.oMf[self.frame_of[j]] for j in range(len(self.skeleton["names"]))]
        return np.array([f.translation for f in frames]), np.array([f.rotation for f in frames])


def matrices(quaternions_wxyz: np.ndarray) -> np.ndarray:
    q = np.asarray(quaternions_wxyz)
    return Rotation.from_quat(q.reshape(-1, 4)[:, [1, 2, 3, 0]]).as_matrix().reshape((*q.shape[:-1], 3, 3))


# --- skeletons the clips do not have -----------------------------------------------------------

def random_skeleton(rng: np.random.Generator, joints: int, *, depth_first: bool, three_rotations: bool = False) -> dict:
    """A random skeleton: random channel orders (also 1 and 2 rotation channels), position channels on some
    non-root joints, several children of the root; a deep chain when ``depth_first``."""
    names, parents, offsets, channels = ["root"], [-1], [rng.normal(size=3)], [
        ["Xposition", "Yposition", "Zposition"] + [a + "rotation" for a in rng.choice(TAIT_BRYAN)]]
    for j in range(1, joints):
        parent = j - 1 if depth_first else int(rng.integers(0, j)) if j > 3 else 0
        rotations = [a + "rotation" for a in rng.choice(TAIT_BRYAN)][: 3 if three_rotations else int(rng.integers(1, 4))]
        positions = [a + "position" for a in "ZXY"] if rng.random() < 0.2 else []
        mixed = rotations + positions
        names.append(f"j{j}")
        parents.append(parent)
        offsets.append(rng.normal(size=3) * 0.3)
        channels.append([mixed[k] for k in rng.permutation(len(mixed))])
    for j in range(joints):
        if j not in parents:
            names.append(names[j] + "_end")
            parents.append(j)
            offsets.append(rng.normal(size=3) * 0.1)
            channels.append([])
    return {"names": names, "parents": parents, "offsets": np.array(offsets), "channels": channels}


def random_motion(rng: np.random.Generator, skeleton: dict, frames: int) -> np.ndarray:
    n = sum(len(c) for c in skeleton["channels"])
    motion = rng.uniform(-180.0, 180.0, size=(frames, n))
    motion[rng.random(size=motion.shape) < 0.1] = rng.choice([-180.0, 180.0, 179.999, -179.999])
    is_position = np.array([c.endswith("position") for cs in skeleton["channels"] for c in cs])
    motion[:, is_position] = rng.normal(size=(frames, int(is_position.sum())))
    return motion


def to_bvh(skeleton: dict, motion: np.ndarray, frame_time: float) -> str:
    """BVH text of a skeleton (End Sites named <parent>_end) and motion, for round trips."""
    children = {j: [c for c, p in enumerate(skeleton["parents"]) if p == j] for j in range(len(skeleton["names"]))}

    def block(j: int, depth: int) -> list[str]:
        pad = "  " * depth
        head = "End Site" if not skeleton["channels"][j] else ("ROOT " if depth == 0 else "JOINT ") + skeleton["names"][j]
        lines = [pad + head, pad + "{", pad + "  OFFSET " + " ".join(repr(float(v)) for v in skeleton["offsets"][j])]
        if skeleton["channels"][j]:
            lines.append(pad + f"  CHANNELS {len(skeleton['channels'][j])} " + " ".join(skeleton["channels"][j]))
        for c in children[j]:
            lines += block(c, depth + 1)
        return [*lines, pad + "}"]

    rows = [" ".join(repr(float(v)) for v in row) for row in motion]
    return "\n".join(["HIERARCHY", *block(0, 0), "MOTION", f"Frames: {len(motion)}", f"Frame Time: {frame_time}", *rows])


def depth_first_order(skeleton: dict) -> dict:
    """The same skeleton with its joints renumbered in the order a BVH file lists them."""
    order: list[int] = []

    def visit(j: int) -> None:
        order.append(j)
        for c, p in enumerate(skeleton["parents"]):
            if p == j:
                visit(c)

    visit(0)
    new = {old: k for k, old in enumerate(order)}
    return {"names": [skeleton["names"][j] for j in order],
            "parents": [new[skeleton["parents"][j]] if skeleton["parents"][j] >= 0 else -1 for j in order],
            "offsets": skeleton["offsets"][order], "channels": [skeleton["channels"][j] for j in order]}


# --- parsing ---------------------------------------------------------------------------------------

@pytest.mark.parametrize("clip", CLIPS)
def test_parse_reads_what_the_file_says(layout, clips, clip):
    text = (layout.data / "bvh" / f"{clip}.bvh").read_text()
    skeleton, motion, frame_time = clips[clip]
    joints = re.findall(r"(?:ROOT|JOINT)\s+(\S+)", text)
    assert [n for n in skeleton["names"] if not n.endswith("_end")] == joints
    assert sum(n.endswith("_end") for n in skeleton["names"]) == text.count("End Site")
    assert sum(len(c) for c in skeleton["channels"]) == sum(int(n) for n in re.findall(r"CHANNELS\s+(\d+)", text))
    assert motion.shape == (int(re.search(r"Frames:\s+(\d+)", text).group(1)), 63)
    assert frame_time == pytest.approx(0.016667)
    first_row = [float(v) for v in text.split("Frame Time:")[1].splitlines()[1].split()]
    np.testing.assert_array_equal(motion[0], first_row)
    for j, parent in enumerate(skeleton["parents"]):
        assert parent < j
        if skeleton["names"][j].endswith("_end"):
            assert skeleton["names"][parent] + "_end" == skeleton["names"][j] and skeleton["channels"][j] == []


def test_the_two_clips_list_the_same_joints_in_different_orders(clips):
    walk, run = clips["walk60"][0], clips["run_forward"][0]
    assert sorted(walk["names"]) == sorted(run["names"]) and walk["names"] != run["names"]
    for j, name in enumerate(walk["names"]):
        np.testing.assert_array_equal(walk["offsets"][j], run["offsets"][run["names"].index(name)])


def test_parse_round_trips_unseen_skeletons(bvh):
    rng = np.random.default_rng(4)
    for trial in range(10):
        skeleton = depth_first_order(random_skeleton(rng, int(rng.integers(2, 12)), depth_first=trial % 2 == 0))
        motion = random_motion(rng, skeleton, 3)
        parsed, parsed_motion, frame_time = bvh["parse_bvh"](to_bvh(skeleton, motion, 0.04))
        assert parsed["names"] == skeleton["names"] and parsed["parents"] == skeleton["parents"]
        assert parsed["channels"] == skeleton["channels"]
        np.testing.assert_array_equal(parsed["offsets"], skeleton["offsets"])
        np.testing.assert_array_equal(parsed_motion, motion)
        assert frame_time == 0.04


@pytest.mark.parametrize("text, words", [
    ("", "HIERARCHY"),
    ("HIERARCHY ROOT a { OFFSET 0 0 0 CHANNELS 3 Xrotation Yrotation Zrotation", "ends"),
    ("HIERARCHY ROOT a { OFFSET 0 0 0 CHANNELS 1 Xrotation } MOTION Frames: 2 Frame Time: 0.1 1.0", "expected 2 frames"),
    ("HIERARCHY ROOT a { OFFSET 0 0 0 BOGUS } MOTION Frames: 0 Frame Time: 0.1", "unexpected 'BOGUS'"),
    ("HIERARCHY ROOT a { OFFSET 0 0 0 } ROOT b { OFFSET 0 0 0 } MOTION Frames: 0 Frame Time: 0.1", "one ROOT"),
])
def test_parse_rejects_malformed_text_with_a_message(bvh, text, words):
    with pytest.raises(ValueError, match=re.escape(words)):
        bvh["parse_bvh"](text)


# --- rotations: scipy -------------------------------------------------------------------------------

def test_channel_rotation_is_intrinsic_in_listed_order_in_degrees(bvh):
    rng = np.random.default_rng(5)
    for order in (*TAIT_BRYAN, "ZX", "Y"):
        for _ in range(5):
            angles = rng.uniform(-180, 180, size=len(order))
            channels = [a + "rotation" for a in order]
            expected = Rotation.from_euler(order, angles, degrees=True).as_matrix()
            np.testing.assert_allclose(bvh["channel_rotation"](channels, angles), expected, atol=1e-12)
            mixed = ["Xposition", *channels, "Zposition"]
            np.testing.assert_allclose(bvh["channel_rotation"](mixed, [5.0, *angles, -2.0]), expected, atol=1e-12)


@pytest.mark.parametrize("clip", CLIPS)
def test_orientations_agree_with_scipy_in_both_layouts(bvh, clips, clip):
    skeleton, motion, _ = clips[clip]
    _, orientations = bvh["fk_clip"](skeleton, motion)
    xyzw = bvh["wxyz_to_xyzw"](orientations)
    np.testing.assert_array_equal(xyzw[..., 3], orientations[..., 0])
    root = Rotation.from_euler("XYZ", motion[:, 3:6], degrees=True).as_quat()   # scipy stores [x, y, z, w]
    sign = np.sign(np.sum(root * xyzw[:, 0], axis=-1, keepdims=True))
    np.testing.assert_allclose(sign * xyzw[:, 0], root, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(orientations, axis=-1), 1.0, atol=1e-12)


# --- forward kinematics: Pinocchio --------------------------------------------------------------

@pytest.mark.slow  # seconds of computing: make test-fast leaves it out
@pytest.mark.parametrize("clip", CLIPS)
def test_fk_clip_agrees_with_pinocchio_at_every_frame(bvh, clips, clip):
    skeleton, motion, _ = clips[clip]
    oracle = PinocchioSkeleton(skeleton)
    positions, orientations = bvh["fk_clip"](skeleton, motion)
    assert positions.shape == (len(motion), 25, 3) and orientations.shape == (len(motion), 25, 4)
    rotations = matrices(orientations)
    for f, frame in enumerate(motion):
        expected_positions, expected_rotations = oracle.placements(frame)
        assert np.abs(positions[f] - expected_positions).max() <= 1e-9, f
        assert np.abs(rotations[f] - expected_rotations).max() <= 1e-9, f


@pytest.mark.parametrize("clip", CLIPS)
def test_fk_frame_agrees_with_pinocchio_at_random_poses(bvh, clips, clip):
    skeleton, _, _ = clips[clip]
    oracle = PinocchioSkeleton(skeleton)
    rng = np.random.default_rng(6)
    for frame in random_motion(rng, skeleton, 20):
        positions, orientations = bvh["fk_frame"](skeleton, frame)
        expected_positions, expected_rotations = oracle.placements(frame)
        assert np.abs(positions - expected_positions).max() <= 1e-9
        assert np.abs(matrices(orientations) - expected_rotations).max() <= 1e-9


@pytest.mark.parametrize("depth_first", [True, False], ids=["deep chain", "branching"])
def test_fk_agrees_with_pinocchio_on_unseen_skeletons(bvh, depth_first):
    rng = np.random.default_rng(7 + depth_first)
    for _ in range(6):
        skeleton = random_skeleton(rng, int(rng.integers(2, 16)), depth_first=depth_first)
        oracle = PinocchioSkeleton(skeleton)
        motion = random_motion(rng, skeleton, 8)
        positions, orientations = bvh["fk_clip"](skeleton, motion)
        for f, frame in enumerate(motion):
            expected_positions, expected_rotations = oracle.placements(frame)
            assert np.abs(positions[f] - expected_positions).max() <= 1e-9
            assert np.abs(matrices(orientations[f]) - expected_rotations).max() <= 1e-9
            frame_positions, _frame_orientations = bvh["fk_frame"](skeleton, frame)
            np.testing.assert_allclose(frame_positions, positions[f], atol=1e-12)


# --- retargeting, blending, resampling -------------------------------------------------------------

@pytest.mark.slow  # seconds of numerics over a whole clip
def test_retargeting_the_a_pose_walk_gives_back_walk60s_positions(bvh, clips):
    walk, walk_motion, _ = clips["walk60"]
    run = clips["run_forward"][0]
    a_pose, a_motion = bvh["make_a_pose"](walk, walk_motion)
    assert not np.allclose(a_pose["offsets"], walk["offsets"])
    expected = np.array([PinocchioSkeleton(walk).placements(frame)[0] for frame in walk_motion])
    a_positions = np.array([PinocchioSkeleton(a_pose).placements(frame)[0] for frame in a_motion[::10]])
    np.testing.assert_allclose(a_positions, expected[::10], atol=1e-9)
    back = bvh["retarget"](a_pose, a_motion, run)
    oracle = PinocchioSkeleton(run)
    order = [run["names"].index(name) for name in walk["names"]]
    for f, frame in enumerate(back):
        assert np.abs(oracle.placements(frame)[0][order] - expected[f]).max() <= 1e-9, f


def test_retarget_handles_position_channels_below_the_root(bvh):
    rng = np.random.default_rng(9)
    skeleton = random_skeleton(rng, 8, depth_first=True, three_rotations=True)
    skeleton["channels"][3] = ["Yposition", "Zrotation", "Xposition", "Xrotation", "Yrotation", "Zposition"]
    motion = random_motion(rng, skeleton, 5)
    turned = {**skeleton, "offsets": skeleton["offsets"].copy()}
    turned["offsets"][4] = Rotation.from_rotvec([0.0, 0.0, 0.7]).apply(skeleton["offsets"][4])
    back = bvh["retarget"](skeleton, motion, turned)
    source, target = PinocchioSkeleton(skeleton), PinocchioSkeleton(turned)
    for frame, new in zip(motion, back):
        np.testing.assert_allclose(target.placements(new)[0], source.placements(frame)[0], atol=1e-9)


def test_local_pose_matches_scipy_and_is_sign_continuous(bvh, clips):
    skeleton, motion, _ = clips["walk60"]
    translations, rotations = bvh["local_pose"](skeleton, motion)
    joint = skeleton["names"].index("lKnee")
    start = sum(len(c) for c in skeleton["channels"][:joint])
    expected = Rotation.from_euler("XYZ", motion[:, start:start + 3], degrees=True).as_quat()[:, [3, 0, 1, 2]]
    sign = np.sign(np.sum(expected * rotations[:, joint], axis=-1, keepdims=True))
    np.testing.assert_allclose(sign * rotations[:, joint], expected, atol=1e-12)
    assert np.all(np.einsum("fmi,fmi->fm", rotations[1:], rotations[:-1]) >= 0)
    assert np.all(rotations[0, :, 0] >= 0)
    np.testing.assert_allclose(translations[:, 0], motion[:, :3] + skeleton["offsets"][0])


def test_blend_poses_is_per_joint_slerp_and_lerp(bvh):
    rng = np.random.default_rng(10)
    qa, qb = Rotation.random(6, random_state=1), Rotation.random(6, random_state=2)
    ta, tb = rng.normal(size=(6, 3)), rng.normal(size=(6, 3))
    for t in (0.0, 0.3, 0.5, 1.0):
        translations, rotations = bvh["blend_poses"]((ta, qa.as_quat()[:, [3, 0, 1, 2]]),
                                                   (tb, -qb.as_quat()[:, [3, 0, 1, 2]]), t)  # -q: same rotations
        np.testing.assert_allclose(translations, (1 - t) * ta + t * tb, atol=1e-12)
        expected = [Slerp([0, 1], Rotation.concatenate([qa[k], qb[k]]))(t).as_matrix() for k in range(6)]
        np.testing.assert_allclose(matrices(rotations), expected, atol=1e-9)


def test_resample_matches_scipy_slerp_at_the_new_times(bvh, clips):
    skeleton, motion, dt = clips["run_forward"]
    translations, rotations = bvh["local_pose"](skeleton, motion)
    new_t, new_q = bvh["resample"]((translations, rotations), dt, 1 / 24)
    times = np.arange(len(new_t)) / 24
    assert len(new_t) == int(np.floor((len(motion) - 1) * dt * 24 + 1e-9)) + 1
    for j in range(len(skeleton["names"])):
        key = Rotation.from_quat(rotations[:, j][:, [1, 2, 3, 0]])
        expected = Slerp(np.arange(len(motion)) * dt, key)(times).as_matrix()
        np.testing.assert_allclose(matrices(new_q[:, j]), expected, atol=1e-9)
        for axis in range(3):
            np.testing.assert_allclose(new_t[:, j, axis], np.interp(times, np.arange(len(motion)) * dt,
                                                                   translations[:, j, axis]), atol=1e-12)
