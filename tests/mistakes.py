"""The classic mistakes, one notebook each: ada's complete notebook with one mistake put in. Graded once per
run through the in-process runner (``graded_mistakes_in_process``, for test_diagnose's names and hints), the
first mistake of each notebook in sandboxed kernels too (``graded_mistakes``: test_fairness checks the judgings
agree), judged for the grade's ids by test_fairness and on the public cases by test_public_cases."""
from __future__ import annotations

from pathlib import Path

import nbformat

from grader.notebooks import normalized_text

#: The seed the mistake notebooks are graded with (each student named after its mistake).
MISTAKES_SEED = "diagnose-tests"


def wrap(function: str, body: str) -> str:
    """A last cell that keeps the student's right function and returns it with one mistake."""
    return f"_right_{function} = {function}\n\n" + body.replace("RIGHT", f"_right_{function}")


# (mistake, notebook, function, edit): an edit is a final cell, or (old, new) text in the notebook
MISTAKES = [
    ("transposed", "02_quaternions", "quat_to_matrix", wrap("quat_to_matrix", "def quat_to_matrix(q):\n    return RIGHT(q).T")),
    ("order_reversed", "02_quaternions", "quat_mul", ("np.cross(v1, v2)", "np.cross(v2, v1)")),
    ("intrinsic_extrinsic", "01_rotations", "euler_to_matrix",
     wrap("euler_to_matrix", "def euler_to_matrix(angles, order):\n    return RIGHT(angles, order.swapcase())")),
    ("degrees", "01_rotations", "rot_z", wrap("rot_z", "def rot_z(angle):\n    return RIGHT(np.radians(angle))")),
    ("xyzw", "02_quaternions", "matrix_to_quat",
     wrap("matrix_to_quat", "def matrix_to_quat(R):\n    w, x, y, z = RIGHT(R)\n    return np.array([x, y, z, w])")),
    ("conjugate", "02_quaternions", "quat_from_axis_angle",
     wrap("quat_from_axis_angle", "def quat_from_axis_angle(axis, angle):\n    return quat_conj(RIGHT(axis, angle))")),
    ("half_angle", "02_quaternions", "quat_from_axis_angle",
     ("[[np.cos(angle / 2.0)], np.sin(angle / 2.0) * axis / n]", "[[np.cos(angle)], np.sin(angle) * axis / n]")),
    ("negative_angle", "01_rotations", "rot_y",
     ("return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])",
      "return np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])")),
    ("axis_not_normalized", "01_rotations", "axis_angle_to_matrix",
     "def axis_angle_to_matrix(axis, angle):\n    K = skew(axis)\n"
     "    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K"),
    ("not_normalized", "01_rotations", "sixd_to_matrix",
     "def sixd_to_matrix(x):\n    x = np.asarray(x, dtype=float)\n    b1 = x[:3]\n"
     "    b2 = x[3:] - (b1 @ x[3:]) / (b1 @ b1) * b1\n"
     "    return np.column_stack([b1, b2, np.cross(b1, b2)])"),
    ("long_arc", "02_quaternions", "quat_slerp", ("    if q0 @ q1 < 0.0:\n        q1 = -q1\n", "")),
    ("axis_angle_range", "01_rotations", "matrix_to_axis_angle",
     wrap("matrix_to_axis_angle",
          "def matrix_to_axis_angle(R):\n    axis, angle = RIGHT(R)\n    return -axis, 2 * np.pi - angle")),
    ("axis_flipped", "02_quaternions", "quat_to_axis_angle",
     wrap("quat_to_axis_angle", "def quat_to_axis_angle(q):\n    axis, angle = RIGHT(q)\n    return -axis, angle")),
    ("gimbal_lock", "01_rotations", "matrix_to_euler",
     ("    if abs(np.cos(b)) < 1e-7:\n        return np.array([_first_angle_at_lock(R, i, j, b), b, 0.0])\n", "")),
    ("fk_order", "03_forward_kinematics", "fk_chain", ("        Q = Q @ rotations[i]\n", "        Q = rotations[i] @ Q\n")),
    ("fk_child_rotation", "03_forward_kinematics", "fk_chain",
     "def fk_chain(offsets, rotations):\n    offsets, rotations = np.asarray(offsets, float), np.asarray(rotations, float)\n"
     "    n = len(offsets)\n    Q = [np.eye(3)]\n    for R in rotations:\n        Q.append(Q[-1] @ R)\n"
     "    positions = np.zeros((n + 1, 3))\n    for i in range(n):\n"
     "        child = Q[i + 2] if i + 1 < n else Q[i + 1]  # the next joint's orientation\n"
     "        positions[i + 1] = positions[i] + child @ offsets[i]\n    return positions, np.array(Q[1:])"),
    ("fk_placement_rotation", "03_forward_kinematics", "forward_kinematics",
     ("R_local, t_local = Rp @ Rq, Rp @ tq + tp", "R_local, t_local = Rq, tq + tp")),
    ("fk_world_axis", "03_forward_kinematics", "forward_kinematics",
     ("        rotations[k] = R_parent @ R_local\n        translations[k] = R_parent @ t_local + t_parent",
      "        rotations[k] = Rq @ R_parent @ Rp\n        translations[k] = Rq @ (R_parent @ tp + t_parent) + tq")),
    ("fk_freeflyer_order", "03_forward_kinematics", "forward_kinematics",
     ("tq, Rq = v[:3], quaternion_matrix(v[3:])", "tq, Rq = v[:3], quaternion_matrix([v[6], v[3], v[4], v[5]])")),
    # the mistakes seen in real third-party code (tests/real_bugs.py), each also through a kernel here
    ("gimbal_exact_test", "01_rotations", "matrix_to_euler",
     ("    if abs(np.cos(b)) < 1e-7:\n        return np.array([_first_angle_at_lock(R, i, j, b), b, 0.0])\n"
      "    return np.array([np.arctan2(-e * R[j, k]",
      "    if abs(R[i, k]) == 1.0:\n        return np.array([_first_angle_at_lock(R, i, j, b), b, 0.0])\n"
      "    return np.array([np.arctan2(-e * R[j, k]")),
    ("pi_axis_sign", "01_rotations", "matrix_to_axis_angle",
     wrap("matrix_to_axis_angle",
          "def matrix_to_axis_angle(R):\n    axis, angle = RIGHT(R)\n    if angle > np.pi - 1e-6:  # signs from R - R^T\n"
          "        R = np.asarray(R, dtype=float)\n"
          "        s = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])\n"
          "        axis = np.abs(axis) * np.where(s < 0, -1.0, 1.0)\n    return axis, angle")),
    ("inverse_norm", "02_quaternions", "quat_inv",
     wrap("quat_inv", "def quat_inv(q):\n    RIGHT(q)  # raises for zero\n"
                      "    return quat_conj(q) / np.linalg.norm(np.asarray(q, dtype=float))")),
    ("normalize_sign_flip", "02_quaternions", "quat_normalize",
     wrap("quat_normalize", "def quat_normalize(q):\n    u = RIGHT(q)\n    return -u if u[0] < 0 else u")),
    ("input_not_normalized", "02_quaternions", "quat_rotate",
     wrap("quat_rotate", "def quat_rotate(q, v):\n    p = np.concatenate([[0.0], np.asarray(v, dtype=float)])\n"
                         "    return quat_mul(quat_mul(q, p), quat_conj(q))[1:]")),
    ("inverse_translation", "03_forward_kinematics", "invert_transform",
     ("return make_transform(R.T, -R.T @ t)", "return make_transform(R.T, -t)")),
    ("left_right_swapped", "02_quaternions", "quat_left_matrix",
     "def quat_left_matrix(q):\n    return quat_right_matrix(q)"),
    # the six classic BVH mistakes (notebook 04)
    ("bvh_channel_order", "04_character_animation", "channel_rotation",
     ("for name, value in zip(channels, values):", "for name, value in sorted(zip(channels, values)):")),
    ("bvh_degrees", "04_character_animation", "channel_rotation",
     ("R = R @ axis_rotation(name[0], np.radians(value))", "R = R @ axis_rotation(name[0], value)")),
    ("bvh_extrinsic", "04_character_animation", "channel_rotation",
     ("R = R @ axis_rotation(name[0], np.radians(value))", "R = axis_rotation(name[0], np.radians(value)) @ R")),
    ("bvh_own_rotation", "04_character_animation", "fk_frame",
     ("positions[j] = positions[parent] + orientations[parent] @ t", "positions[j] = positions[parent] + orientations[j] @ t")),
    ("bvh_compose_order", "04_character_animation", "fk_frame",
     ("orientations[j] = orientations[parent] @ R", "orientations[j] = R @ orientations[parent]")),
    ("bvh_xyzw", "04_character_animation", "fk_clip",
     wrap("fk_clip", "def fk_clip(skeleton, motion):\n    positions, q = RIGHT(skeleton, motion)\n"
                     "    return positions, q[..., [1, 2, 3, 0]]")),
    ("quat_reversed", "04_character_animation", "wxyz_to_xyzw",
     ("return np.asarray(quaternions, dtype=float)[..., [1, 2, 3, 0]]",
      "return np.asarray(quaternions, dtype=float)[..., ::-1]")),
    # the classic IK mistakes (notebook 05), one per detector
    ("ik_not_unit", "05_inverse_kinematics", "ccd_ik",
     ("    rotations[j] = turned / np.linalg.norm(turned)", "    rotations[j] = turned")),
    ("ik_moved_off_chain", "05_inverse_kinematics", "ccd_ik",
     wrap("ccd_ik", "def ccd_ik(skeleton, pose, chain, target, iterations=100):\n"
                    "    rotations = RIGHT(skeleton, pose, chain, target, iterations)\n"
                    "    rotations[chain[-1]] = quat_mul(rotations[chain[-1]], quat_from_rotvec([0.0, 0.3, 0.0]))\n"
                    "    return rotations")),
    ("ik_jacobian_local_axes", "05_inverse_kinematics", "end_jacobian",
     ("        blocks.append(-np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]]))",
      "        blocks.append(-np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])"
      " @ quat_to_matrix(fk_local(skeleton['parents'], *pose)[1][j]))")),
    ("ik_jacobian_sign", "05_inverse_kinematics", "end_jacobian",
     ("        blocks.append(-np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]]))",
      "        blocks.append(np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]]))")),
    ("ik_pole_side", "05_inverse_kinematics", "two_bone_ik",
     ("    side = side / np.linalg.norm(side)", "    side = -side / np.linalg.norm(side)")),
    ("ik_translation_world_frame", "05_inverse_kinematics", "global_to_local",
     ("translations[j] = quat_to_matrix(orientations[p]).T @ (positions[j] - positions[p])",
      "translations[j] = positions[j] - positions[p]")),
    ("ik_pin_moving_target", "05_inverse_kinematics", "pin_foot",
     ("        pinned[f] = ccd_ik(skeleton, (translations[f], rotations[f]), chain, target)",
      "        target = fk_local(skeleton['parents'], translations[f], rotations[f])[0][chain[-1]]\n"
      "        pinned[f] = ccd_ik(skeleton, (translations[f], rotations[f]), chain, target)")),
]


def mistake_notebook(examples: Path, notebook: str, edit: str | tuple[str, str]) -> str:
    """ada's ``notebook`` with ``edit`` made (a final cell, or (old, new) text in the one cell that has old), as
    the text of a notebook file."""
    nb = nbformat.read(examples / "ada_complete" / f"{notebook}.ipynb", 4)
    if isinstance(edit, tuple):
        hits = [c for c in nb.cells if c.cell_type == "code" and edit[0] in c.source]
        assert len(hits) == 1, edit[0]
        hits[0].source = hits[0].source.replace(*edit)
    else:
        nb.cells.append(nbformat.v4.new_code_cell(edit))
    return normalized_text(nb)
