"""Misconceptions shared by the course's notebooks: their hints, and detectors used by more than one.

A detector (see ``judge/diagnose.py``) names the mistake that explains a failed case; the hint is
what the student reads. Conventions: column vectors, active rotations, radians, quaternions
``[w, x, y, z]``.
"""
from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from ..judge.diagnose import close
from ..kinematics import geometry as geo
from ..model.cases import Case
from ..rubric import FunctionRubric

__all__ = ["HINTS", "FUNCTION_HINTS", "hints", "function_hints", "axis_angle_shape", "quat_reversed"]

#: name -> the hint shown to the student.
HINTS = {
    "transposed": "Your matrix is the transpose (the inverse) of the right one. The columns of R are the "
                  "images of the x, y, z axes; R^T undoes R.",
    "order_reversed": "The factors are multiplied in the wrong order. Products of rotations do not commute: "
                      "q1 q2 != q2 q1 (the v1 x v2 term changes sign) and R1 R2 != R2 R1.",
    "intrinsic_extrinsic": "Intrinsic and extrinsic are swapped. Uppercase 'ZYX' (a, b, c) is intrinsic: "
                           "R = Rz(a) Ry(b) Rx(c); lowercase 'xyz' (a, b, c) is extrinsic: R = Rz(c) Ry(b) Rx(a), "
                           "the first rotation rightmost.",
    "degrees": "Degrees and radians are mixed up: the course works in radians (np.radians / np.degrees "
               "convert at the boundary only).",
    "xyzw": "The quaternion is in [x, y, z, w] order; the course uses [w, x, y, z] (scalar first, q = [w, v]).",
    "conjugate": "That is the conjugate / inverse of the right quaternion: q* = [w, -v] rotates the other way.",
    "half_angle": "The half angle is off: q = [cos(theta/2), sin(theta/2) u] rotates by theta.",
    "negative_angle": "The rotation goes the wrong way: the sign of sin(theta) is flipped (check where the "
                      "minus sign sits).",
    "axis_not_normalized": "The axis is not normalized: Rodrigues' formula and q = [cos, sin u] need a unit axis "
                           "u = axis / |axis|.",
    "not_normalized": "The result is not normalized: divide by the norm (Gram-Schmidt normalizes each column; "
                      "a rotation quaternion has |q| = 1).",
    "long_arc": "Slerp went the long way round: if q0 . q1 < 0, use -q1 (the same rotation) to take the shorter arc.",
    "axis_angle_range": "Axis and angle describe the right rotation, but the angle must be in [0, pi]: "
                        "(u, theta) and (-u, 2 pi - theta) are the same rotation.",
    "axis_flipped": "The axis points the wrong way (the rotation is inverted): R - R^T = 2 sin(theta) [u]x fixes "
                    "its sign.",
    "gimbal_exact_test": "The gimbal-lock branch misses this matrix: built from angles, it is at lock only up to "
                         "rounding (R[2, 0] = -0.9999999999999997 for 'ZYX' [-2.71, pi/2, 3.0]), so a test for exactly "
                         "+-1 (or no test) lets atan2 read the first and third angles from rounding noise. Test with "
                         "a tolerance, e.g. |cos b| < 1e-7.",
    "pi_axis_sign": "At angle pi, R - R^T = 2 sin(theta) [u]x is zero up to rounding, so the signs taken from it are "
                    "noise. Take the axis from the column of R + R^T - (tr R - 1) I = 2 (1 - cos theta) u u^T with "
                    "the largest diagonal entry: it fixes the relative signs (u and -u are both right at pi).",
    "inverse_norm": "The inverse divides by |q|; it must divide by |q|^2: q^-1 = q* / |q|^2, so that q q^-1 = 1 "
                    "(the two agree only for unit quaternions).",
    "normalize_sign_flip": "Normalizing changed the sign: q / |q| keeps the sign of w. -q is the same rotation, but "
                           "quat_normalize's contract is q / |q|, not the hemisphere w >= 0.",
    "input_not_normalized": "q is used without normalizing it: the rotation formulas (the matrix of q, q v q*, "
                            "slerp's angle) hold only for unit quaternions. Divide q by |q| first, as the docstring says.",
    "gimbal_lock": "Gimbal lock is not handled: when the middle angle makes the first and third axes line up, "
                   "only their sum or difference is defined. Set the third angle to 0 and solve for the first.",
    "inverse_translation": "The inverse's translation is wrong: undoing p' = R p + t gives p = R^T (p' - t), so "
                           "T^-1 = [[R^T, -R^T t], [0, 1]]: the translation is rotated back too (-t or -R t hold "
                           "only when R = I).",
    "left_right_swapped": "Q_L and Q_R are swapped: q p = Q_L(q) p multiplies by q on the left, p q = Q_R(q) p on "
                          "the right; the two differ in the signs of the cross-product part (the 3x3 block).",
    "quat_reversed": "Reversing [w, x, y, z] gives [z, y, x, w], not [x, y, z, w]: the scalar moves to the end and "
                     "the vector part keeps its order, q[..., [1, 2, 3, 0]] (np.roll(q, -1, axis=-1)), not q[..., ::-1].",
    "fk_order": "The chain is composed in the wrong order: the parent's orientation stands on the left, "
                "Q_i = Q_{i-1} R_i (not R_i Q_{i-1}).",
    "fk_child_rotation": "Each link's offset is rotated by the wrong joint: p_{i+1} = p_i + Q_i o_i uses the "
                         "orientation of joint i, the link's parent.",
    "fk_placement_rotation": "The joint placement's rotation is ignored: T_k = T_parent * placement * T_q(q_k), "
                             "and the placement has a rotation as well as a translation.",
    "fk_world_axis": "The joint axis is taken in the world frame; it is given in the joint's own frame, so the "
                     "joint motion T_q comes after the parent and the placement: T_parent * placement * T_q.",
    "fk_freeflyer_order": "The free-flyer quaternion is read in Pinocchio's order [t_x, t_y, t_z, q_x, q_y, q_z, q_w]; "
                          "the course's layout is [t_x, t_y, t_z, q_w, q_x, q_y, q_z] (scalar first).",
    "bvh_channel_order": "The channel order is ignored: a BVH joint's rotation channels multiply in the order "
                         "the file lists them (`Zrotation Xrotation Yrotation` is R = Rz Rx Ry), not always "
                         "Rx Ry Rz.",
    "bvh_degrees": "BVH angles are in degrees: convert with np.radians before cos and sin.",
    "bvh_extrinsic": "The rotations are multiplied in reverse (extrinsic) order: each BVH channel turns about "
                     "the joint's moving axes, so the first listed channel stands leftmost, R = R_1 R_2 R_3.",
    "bvh_own_rotation": "Each offset is rotated by the joint's own orientation: a joint sits at "
                        "x_j = x_parent + Q_parent t_j; its own rotation moves its children, not itself.",
    "bvh_compose_order": "Orientations are composed in the wrong order: the parent's stands on the left, "
                         "Q_j = Q_parent R_j (not R_j Q_parent).",
    "bvh_xyzw": "The orientations are in [x, y, z, w] order; fk_frame and fk_clip return [w, x, y, z] "
                "(wxyz_to_xyzw is the separate step for engines).",
    "ik_not_unit": "Your rotations are not unit quaternions: the norm drifts a little at every product and grows "
                   "down the chain (a child's orientation multiplies its parent's). Normalise each quaternion "
                   "after composing (q / |q|), and build turns from a unit axis.",
    "ik_moved_off_chain": "A joint off the chain turned: IK may turn only chain[:-1]. The end joint itself "
                          "(chain[-1]) and every joint outside the chain keep their rotations.",
    "ik_jacobian_local_axes": "The Jacobian's columns are about the joint's local axes: a column is "
                              "omega x (x_end - x_j) for omega the world's x, y, z axes (the contract's world-frame "
                              "rotation vectors), not the joint's own axes Q_j e_x, Q_j e_y, Q_j e_z.",
    "ik_jacobian_sign": "The Jacobian has the wrong sign: turning by omega moves the end by omega x r "
                        "(r = x_end - x_j), and omega x r = -r x omega, i.e. the block is -[r]x.",
    "ik_pole_side": "The middle joint bends away from the pole: of the two solutions of the law of cosines, the "
                    "contract asks the one on the pole's side of the line a-target (add the perpendicular "
                    "part of pole - a, do not subtract it).",
    "ik_translation_world_frame": "The local translations are in the world frame: t_j = Q_parent^T (x_j - "
                                  "x_parent), the difference of positions turned back into the parent's frame.",
    "ik_pin_moving_target": "The foot follows the clip: its target is taken from each frame, where the foot already "
                            "is, so nothing turns. Pin it to where it is at the first pinned frame: compute that "
                            "target once, before the loop over the frames.",
}

#: (mistake, function) -> what the hint adds for the function tested, where the general hint would
#: leave the student looking.
FUNCTION_HINTS = {
    ("negative_angle", "rot_x"): " In R_x = [[1, 0, 0], [0, c, -s], [0, s, c]] the minus sign is in row 2, column 3.",
    ("negative_angle", "rot_y"): " In R_y = [[c, 0, s], [0, 1, 0], [-s, 0, c]] the minus sign is in the bottom-left entry.",
    ("negative_angle", "rot_z"): " In R_z = [[c, -s, 0], [s, c, 0], [0, 0, 1]] the minus sign is in row 1, column 2.",
    ("negative_angle", "euler_to_matrix"): " Check the elementary rotations R_x, R_y, R_z it is built from.",
    ("negative_angle", "complex_rotate"): " Multiplying by e^{i alpha} turns counterclockwise: z' = e^{i alpha} z, "
                                          "with e^{i alpha} = cos(alpha) + i sin(alpha).",
    ("transposed", "skew"): " In [v]x the entry in row 1, column 2 is -v_z: [v]x w must equal v x w, and its "
                            "transpose gives w x v.",
    ("transposed", "matrix_to_sixd"): " The 6D vector holds the first two columns of R, R[:, 0] and R[:, 1], not its rows.",
    ("transposed", "shear_matrix"): " hxy (x leaks into y) sits in row y, column x.",
    ("transposed", "transform_points"): " Points are rows: R p for each row p is points @ R.T, and points @ R applies R^T.",
    ("transposed", "local_to_global"): " Local to global is p = R p' + t; R^T goes the other way (global_to_local).",
    ("transposed", "global_to_local"): " Global to local undoes p = R p' + t with R^T: p' = R^T (p - t).",
    ("transposed", "invert_transform"): " The inverse's rotation block is R^T, and its translation -R^T t.",
}


def quat_reversed(rubric: FunctionRubric, case: Case, expected: Any, received: Any) -> str | None:
    """[w, x, y, z] -> [x, y, z, w] written as a reversal (``q[..., ::-1]``): the received array is the input
    reversed along its last axis where the right answer is not."""
    try:
        q = np.asarray(case.args[0], dtype=float)
        r = np.asarray(received, dtype=float)
    except (TypeError, ValueError, IndexError):
        return None
    if q.ndim == 0 or q.shape[-1] != 4 or r.shape != q.shape or close(q[..., ::-1], expected, 1e-9):
        return None
    return "quat_reversed" if close(r, q[..., ::-1], 1e-9) else None


def hints(*names: str) -> dict[str, str]:
    """The hints of ``names``, for a course module's ``misconceptions``."""
    return {name: HINTS[name] for name in names}


def function_hints(named: Mapping[str, str], functions: Iterable[str]) -> dict[tuple[str, str], str]:
    """What the hints add per function, for a course module's ``function_hints``: the entries of
    FUNCTION_HINTS whose mistake the module ``named`` and whose function is one of its ``functions``."""
    wanted = set(functions)
    return {key: text for key, text in FUNCTION_HINTS.items() if key[0] in named and key[1] in wanted}


def axis_angle_shape(rubric: FunctionRubric, case: Case, expected: Any, received: Any) -> str | None:
    """An (axis, angle) answer for the right rotation outside [0, pi], for the inverse, in degrees or
    with the half or double angle."""
    if not (isinstance(received, tuple) and len(received) == 2):
        return None
    axis, angle = received
    exp_axis, exp_angle = expected
    try:
        axis, angle = np.asarray(axis, dtype=float), float(np.asarray(angle))
    except (TypeError, ValueError):
        return None
    if axis.shape != (3,) or not np.all(np.isfinite(axis)) or not np.isfinite(angle) or np.linalg.norm(axis) == 0:
        return None
    expected_R = np.eye(3) if np.linalg.norm(exp_axis) == 0 else geo.axis_angle_to_matrix(exp_axis, exp_angle)
    got_R = geo.axis_angle_to_matrix(axis, angle)
    if (angle < 0 or angle > np.pi + 1e-9) and geo.geodesic_angle(expected_R, got_R) < 1e-6:
        return "axis_angle_range"
    if geo.geodesic_angle(expected_R.T, got_R) < 1e-6:
        return "axis_flipped"
    exp_axis = np.asarray(exp_axis, dtype=float)
    if (exp_angle > np.pi - 1e-6 and abs(angle - exp_angle) < 1e-6 and close(np.abs(axis), np.abs(exp_axis), 1e-6)
            and not close(axis, exp_axis, 1e-6) and not close(axis, -exp_axis, 1e-6)):
        return "pi_axis_sign"
    if exp_angle < 1e-3:  # tiny angles: degrees, half and double angles all look alike
        return None
    if abs(angle - np.degrees(exp_angle)) < 1e-6:
        return "degrees"
    if abs(angle - exp_angle / 2) < 1e-6 or abs(angle - 2 * exp_angle) < 1e-6:
        return "half_angle"
    return None
