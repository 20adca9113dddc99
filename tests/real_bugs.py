"""Implementations as found in real code, wrong and right, each a cell that redefines one function.

Wrong ones (``BUGGY``) carry the bugs that third-party rotation code was found to have; the kit must
take points from each for every student id. Right ones (``CORRECT``) take other valid routes (the
other Euler solution at gimbal lock, ``-q``, any axis at angle 0, an eigenvector method); they must
keep full marks. Each cell runs over a complete notebook, so the functions it calls are the master's.
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Variant:
    name: str
    notebook: str
    function: str
    source: str
    #: The misconception the detector must name on its failed cases ("" when none is expected).
    diagnosis: str = ""


# ROS tf's transformations.euler_from_matrix (Gohlke's algorithm, as in transforms3d): the gimbal-lock
# branch triggers only within 4 machine epsilons, and near lock the angles come from atan2 of tiny,
# noisy entries. The kit's order names map onto tf's axes: 'xyz' is tf's static 'sxyz', 'ZYX' its
# rotating 'rzyx' (= static 'sxyz' with the first and last angle swapped).
TF_EULER = '''
import math

def matrix_to_euler(R, order):
    _EPS = np.finfo(float).eps * 4.0
    _NEXT_AXIS = [1, 2, 0, 1]
    static = order.lower()[::-1] if order.isupper() else order
    frame = 1 if order.isupper() else 0
    i = "xyz".index(static[0])
    repetition = 1 if static[0] == static[2] else 0
    parity = 0 if "xyz".index(static[1]) == (i + 1) % 3 else 1
    j = _NEXT_AXIS[i + parity]
    k = _NEXT_AXIS[i - parity + 1]
    M = np.asarray(R, dtype=float)
    if repetition:
        sy = math.sqrt(M[i, j] * M[i, j] + M[i, k] * M[i, k])
        if sy > _EPS:
            ax = math.atan2(M[i, j], M[i, k]); ay = math.atan2(sy, M[i, i]); az = math.atan2(M[j, i], -M[k, i])
        else:
            ax = math.atan2(-M[j, k], M[j, j]); ay = math.atan2(sy, M[i, i]); az = 0.0
    else:
        cy = math.sqrt(M[i, i] * M[i, i] + M[j, i] * M[j, i])
        if cy > _EPS:
            ax = math.atan2(M[k, j], M[k, k]); ay = math.atan2(-M[k, i], cy); az = math.atan2(M[j, i], M[i, i])
        else:
            ax = math.atan2(-M[j, k], M[j, j]); ay = math.atan2(-M[k, i], cy); az = 0.0
    if parity:
        ax, ay, az = -ax, -ay, -az
    if frame:
        ax, az = az, ax
    return np.array([ax, ay, az])
'''

# A hobbyist's ZYX-style decomposition (any Tait-Bryan order) whose lock branch tests |sin b| == 1
# exactly: matrices built from angles carry rounding noise and never hit it.
EXACT_LOCK_EULER = '''
_right_matrix_to_euler = matrix_to_euler

def matrix_to_euler(R, order):
    R = np.asarray(R, dtype=float)
    if order.islower() or order[0] == order[2]:
        return _right_matrix_to_euler(R, order)
    i, j, k = ("XYZ".index(c) for c in order)
    e = 1.0 if (j - i) % 3 == 1 else -1.0
    s = np.clip(e * R[i, k], -1.0, 1.0)
    b = np.arcsin(s)
    if abs(s) == 1.0:
        M = R @ {0: rot_x, 1: rot_y, 2: rot_z}[j](b).T
        p1, p2 = (i + 1) % 3, (i + 2) % 3
        return np.array([np.arctan2(M[p2, p1], M[p1, p1]), b, 0.0])
    return np.array([np.arctan2(-e * R[j, k], R[k, k]), b, np.arctan2(-e * R[i, j], R[i, i])])
'''

# pytransform3d-like axis-angle: near pi the axis magnitudes come from the diagonal and their signs
# from R - R^T, which at pi is rounding noise.
SIGNS_FROM_ANTISYMMETRIC = '''
def matrix_to_axis_angle(R):
    R = np.asarray(R, dtype=float)
    angle = float(np.arccos(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)))
    vee = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if angle < 1e-12:
        return np.array([1.0, 0.0, 0.0]), 0.0
    if np.pi - angle < 1e-4:
        axis = np.sqrt(np.maximum(np.diag(R) + 1.0, 0.0) / 2.0)
        axis = np.where(vee < 0, -axis, axis)
        return axis / np.linalg.norm(axis), angle
    return vee / (2.0 * np.sin(angle)), angle
'''

# Angle from a clipped arccos (clipped to keep gradients finite): 1.4e-4 rad low near pi.
CLIPPED_ARCCOS = '''
def matrix_to_axis_angle(R):
    R = np.asarray(R, dtype=float)
    angle = float(np.arccos(np.clip((np.trace(R) - 1.0) / 2.0, -1.0 + 1e-8, 1.0 - 1e-8)))
    vee = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if np.linalg.norm(vee) > 1e-6:
        return vee / np.linalg.norm(vee), angle
    B = R + R.T - (np.trace(R) - 1.0) * np.eye(3)
    col = B[:, np.argmax(np.diag(B))]
    return col / np.linalg.norm(col), angle
'''

QUAT_TO_MATRIX_UNNORMALIZED = '''
def quat_to_matrix(q):
    w, x, y, z = np.asarray(q, dtype=float)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])
'''

# The inverse of a hobbyist's quaternion helpers: conjugate over the norm, not the squared norm.
INVERSE_BY_NORM = '''
def quat_inv(q):
    q = np.asarray(q, dtype=float)
    n = np.linalg.norm(q)
    if n == 0:
        raise ValueError("zero quaternion")
    return quat_conj(q) / n
'''

# Normalizing into the hemisphere w >= 0 where the contract asks for q / |q|.
NORMALIZE_FLIPS_SIGN = '''
def quat_normalize(q):
    q = np.asarray(q, dtype=float)
    n = np.linalg.norm(q)
    if n == 0:
        raise ValueError("zero quaternion")
    return -q / n if q[0] < 0 else q / n
'''

# 2 atan2(|v|, w) without taking -q for w < 0: the angle comes out as 2 pi - theta, in (pi, 2 pi).
AXIS_ANGLE_WITHOUT_FLIP = '''
def quat_to_axis_angle(q):
    q = np.asarray(q, dtype=float) / np.linalg.norm(q)
    s = np.linalg.norm(q[1:])
    if s < 1e-15:
        return np.array([1.0, 0.0, 0.0]), 0.0
    return q[1:] / s, float(2.0 * np.arctan2(s, q[0]))
'''

# Holden's slerp (and many like it): above q0 . q1 = 0.99 a linear blend, not normalized again.
LERP_NOT_NORMALIZED = '''
def quat_slerp(q0, q1, t):
    q0, q1 = quat_normalize(q0), quat_normalize(q1)
    if q0 @ q1 < 0.0:
        q1 = -q1
    d = float(q0 @ q1)
    if d > 0.99:
        return (1.0 - t) * q0 + t * q1
    omega = np.arccos(d)
    return (np.sin((1.0 - t) * omega) * q0 + np.sin(t * omega) * q1) / np.sin(omega)
'''

# A zero test far too coarse (|q| < 1e-3 taken for zero): the identity for small but valid quaternions.
COARSE_ZERO_TEST = '''
_right_quat_to_matrix = quat_to_matrix

def quat_to_matrix(q):
    if np.dot(q, q) < 1e-6:
        return np.eye(3)
    return _right_quat_to_matrix(q)
'''

# The chain composed the wrong way (R_i Q): right in a plane, where rotations commute.
FK_CHAIN_WRONG_WAY = '''
def fk_chain(offsets, rotations):
    offsets, rotations = np.asarray(offsets, dtype=float), np.asarray(rotations, dtype=float)
    positions, orientations, Q = [np.zeros(3)], [], np.eye(3)
    for offset, R in zip(offsets, rotations):
        Q = R @ Q
        orientations.append(Q)
        positions.append(positions[-1] + Q @ offset)
    return np.array(positions), np.array(orientations)
'''

BUGGY = (
    Variant("tf euler_from_matrix", "01_rotations", "matrix_to_euler", TF_EULER),
    Variant("exact-equality lock test", "01_rotations", "matrix_to_euler", EXACT_LOCK_EULER, "gimbal_exact_test"),
    Variant("axis signs from R - R^T at pi", "01_rotations", "matrix_to_axis_angle", SIGNS_FROM_ANTISYMMETRIC,
            "pi_axis_sign"),
    Variant("clipped arccos near pi", "01_rotations", "matrix_to_axis_angle", CLIPPED_ARCCOS),
    Variant("quat_to_matrix without normalizing", "02_quaternions", "quat_to_matrix", QUAT_TO_MATRIX_UNNORMALIZED,
            "input_not_normalized"),
    Variant("inverse divided by |q|", "02_quaternions", "quat_inv", INVERSE_BY_NORM, "inverse_norm"),
    Variant("normalizing flips the sign", "02_quaternions", "quat_normalize", NORMALIZE_FLIPS_SIGN,
            "normalize_sign_flip"),
    Variant("angle 2 pi - theta", "02_quaternions", "quat_to_axis_angle", AXIS_ANGLE_WITHOUT_FLIP, "axis_angle_range"),
    Variant("slerp as a lerp not normalized above 0.99", "02_quaternions", "quat_slerp", LERP_NOT_NORMALIZED),
    Variant("zero test at |q| < 1e-3", "02_quaternions", "quat_to_matrix", COARSE_ZERO_TEST),
    Variant("fk_chain composed the wrong way", "03_forward_kinematics", "fk_chain", FK_CHAIN_WRONG_WAY, "fk_order"),
)

# The other solution at gimbal lock: the third angle carries the sum (or difference), the first is 0.
OTHER_LOCK_SOLUTION = '''
_right_matrix_to_euler = matrix_to_euler

def matrix_to_euler(R, order):
    a, b, c = _right_matrix_to_euler(R, order)
    if c == 0.0:  # the master's lock branch: give the angle to the third axis instead
        for third in (a, -a):
            other = np.array([0.0, b, third])
            if np.allclose(euler_to_matrix(other, order), R, atol=1e-9):
                return other
    return np.array([a, b, c])
'''

# The other Euler triple away from lock too: (a + pi, pi - b, c + pi) for Tait-Bryan, (a + pi, -b, c + pi)
# for proper Euler angles describe the same rotation.
OTHER_TRIPLE = '''
_right_matrix_to_euler = matrix_to_euler

def matrix_to_euler(R, order):
    a, b, c = _right_matrix_to_euler(R, order)
    proper = order[0].lower() == order[2].lower()
    return np.array([a + np.pi, -b if proper else np.pi - b, c + np.pi])
'''

NEGATED_QUAT = '''
_right_matrix_to_quat = matrix_to_quat

def matrix_to_quat(R):
    return -_right_matrix_to_quat(R)
'''

# The symmetric 4x4 matrix whose top eigenvector is the quaternion (Bar-Itzhack): robust everywhere.
EIGEN_QUAT = '''
def matrix_to_quat(R):
    R = np.asarray(R, dtype=float)
    (a, b, c), (d, e, f), (g, h, i) = R
    K = np.array([[a + e + i, h - f, c - g, d - b],
                  [h - f, a - e - i, b + d, c + g],
                  [c - g, b + d, e - a - i, f + h],
                  [d - b, c + g, f + h, i - a - e]]) / 3.0
    values, vectors = np.linalg.eigh(K)
    return vectors[:, np.argmax(values)]
'''

ANY_AXIS_AT_ZERO = '''
_right_matrix_to_axis_angle = matrix_to_axis_angle

def matrix_to_axis_angle(R):
    axis, angle = _right_matrix_to_axis_angle(R)
    if angle < 1e-12:
        return np.array([0.0, 0.6, -0.8]), 0.0
    return axis, angle
'''

# The zero tests of the libraries students read: ROS tf's (Gohlke's transformations) quaternion_matrix
# returns the identity when |q|^2 < 4 eps, transforms3d's quat2mat when |q|^2 < eps; for every other q they
# normalize. Correct for the contract, which grades no norm below 1e-7 but zero.
TF_QUATERNION_MATRIX = '''
def quat_to_matrix(q):
    q = np.array(q, dtype=float, copy=True)
    n = np.dot(q, q)
    if n < np.finfo(float).eps * 4.0:
        return np.identity(3)
    q *= np.sqrt(2.0 / n)
    q = np.outer(q, q)
    return np.array([[1.0 - q[2, 2] - q[3, 3], q[1, 2] - q[3, 0], q[1, 3] + q[2, 0]],
                     [q[1, 2] + q[3, 0], 1.0 - q[1, 1] - q[3, 3], q[2, 3] - q[1, 0]],
                     [q[1, 3] - q[2, 0], q[2, 3] + q[1, 0], 1.0 - q[1, 1] - q[2, 2]]])
'''

TF_QUATERNION_ROTATE = TF_QUATERNION_MATRIX.replace("def quat_to_matrix(q):", "def _tf_matrix(q):") + '''

def quat_rotate(q, v):
    return _tf_matrix(q) @ np.asarray(v, dtype=float)
'''

TRANSFORMS3D_QUAT2MAT = '''
def quat_to_matrix(q):
    w, x, y, z = q
    Nq = w * w + x * x + y * y + z * z
    if Nq < np.finfo(float).eps:
        return np.eye(3)
    s = 2.0 / Nq
    X, Y, Z = x * s, y * s, z * s
    wX, wY, wZ = w * X, w * Y, w * Z
    xX, xY, xZ = x * X, x * Y, x * Z
    yY, yZ, zZ = y * Y, y * Z, z * Z
    return np.array([[1.0 - (yY + zZ), xY - wZ, xZ + wY],
                     [xY + wZ, 1.0 - (xX + zZ), yZ - wX],
                     [xZ - wY, yZ + wX, 1.0 - (xX + yY)]])
'''

# pyquaternion's slerp: a normalized lerp above q0 . q1 = 0.9995, within 5e-7 per entry of slerp there.
NLERP_ABOVE_09995 = '''
def quat_slerp(q0, q1, t):
    q0, q1 = quat_normalize(q0), quat_normalize(q1)
    d = float(q0 @ q1)
    if d < 0.0:
        q1, d = -q1, -d
    if d > 0.9995:
        return quat_normalize(q0 + t * (q1 - q0))
    omega = np.arccos(d)
    return (np.sin((1.0 - t) * omega) * q0 + np.sin(t * omega) * q1) / np.sin(omega)
'''

CORRECT = (
    Variant("nlerp above 0.9995", "02_quaternions", "quat_slerp", NLERP_ABOVE_09995),
    Variant("tf quaternion_matrix (zero test 4 eps)", "02_quaternions", "quat_to_matrix", TF_QUATERNION_MATRIX),
    Variant("tf quaternion_matrix times v", "02_quaternions", "quat_rotate", TF_QUATERNION_ROTATE),
    Variant("transforms3d quat2mat (zero test eps)", "02_quaternions", "quat_to_matrix", TRANSFORMS3D_QUAT2MAT),
    Variant("other Euler solution at lock", "01_rotations", "matrix_to_euler", OTHER_LOCK_SOLUTION),
    Variant("other Euler triple", "01_rotations", "matrix_to_euler", OTHER_TRIPLE),
    Variant("-q from matrix_to_quat", "02_quaternions", "matrix_to_quat", NEGATED_QUAT),
    Variant("eigenvector matrix_to_quat", "02_quaternions", "matrix_to_quat", EIGEN_QUAT),
    Variant("any axis at angle 0", "01_rotations", "matrix_to_axis_angle", ANY_AXIS_AT_ZERO),
)
