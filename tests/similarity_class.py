"""A class for the similarity report, written by hand: ten honest students who each wrote their own code
(different formulas and styles), two who copied, one who took functions from public solutions.

Each honest student's version of a function is a genuinely different implementation (loops or vectorised
code, another formula: Rodrigues by the skew matrix, by outer products, by the Euler-Rodrigues parameters,
by a power series; Euler angles composed from rot_x/y/z, from explicit elements, from quaternions, ...).
The copies were made by hand from one honest student's code: names changed, comments changed,
functions and independent lines moved, docstrings dropped. The rotation matrices about one axis are
short and alike for everyone, as they are in a real class.

:func:`write_class` writes the notebooks with nbformat, starting from the masters in ``solutions/``
released (:func:`grader.course.release.release_notebook`): every cell keeps the skeleton's code (the
signatures, docstrings and provided helpers) but the graded functions a student wrote.
"""
from __future__ import annotations

import ast
import functools
import textwrap
from pathlib import Path

import nbformat

from grader.course.masters import master_functions
from grader.layout import Layout
from grader.notebooks import read_notebook
from grader.release import release_notebook

HONEST = ("ann", "bob", "cem", "dia", "eli", "fin", "gia", "hal", "ida", "jon")
#: kim copied cem's two notebooks; lou copied two of hal's functions; mia took two from public solutions.
COPIES = {("kim", "cem"): ("euler_to_matrix", "axis_angle_to_matrix", "matrix_to_axis_angle", "quat_mul",
                          "quat_to_matrix"),
          ("lou", "hal"): ("euler_to_matrix", "quat_mul")}
PUBLIC_COPIES = {"mia": {"matrix_to_axis_angle": "rotations_solution.py", "quat_to_matrix": "lab_solution.ipynb"}}

ROT = {
    "rot_x": """
def rot_x(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
""",
    "rot_y": """
def rot_y(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
""",
    "rot_z": """
def rot_z(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
""",
}

EULER = [
    """
def euler_to_matrix(angles, order):
    _check_order(order)
    axes = {"X": rot_x, "Y": rot_y, "Z": rot_z}
    R = np.eye(3)
    if order.isupper():
        for letter, angle in zip(order, angles):
            R = R @ axes[letter](angle)
    else:
        for letter, angle in zip(order.upper(), angles):
            R = axes[letter](angle) @ R
    return R
""", """
def _basic(axis_index, a):
    c, s = np.cos(a), np.sin(a)
    i, j = (axis_index + 1) % 3, (axis_index + 2) % 3
    M = np.eye(3)
    M[i, i] = c
    M[j, j] = c
    M[i, j] = -s
    M[j, i] = s
    return M


def euler_to_matrix(angles, order):
    _check_order(order)
    idx = ["xyz".index(ch) for ch in order.lower()]
    m0, m1, m2 = (_basic(k, a) for k, a in zip(idx, angles))
    if order.islower():
        return m2 @ m1 @ m0
    return m0 @ m1 @ m2
""", """
from functools import reduce


def euler_to_matrix(angles, order):
    _check_order(order)
    pick = lambda ch: rot_x if ch in "xX" else rot_y if ch in "yY" else rot_z
    mats = [pick(ch)(a) for ch, a in zip(order, angles)]
    if order == order.lower():
        mats.reverse()  # extrinsic: the first rotation is applied first, so it goes last
    return reduce(np.matmul, mats)
""", """
def euler_to_matrix(angles, order):
    _check_order(order)
    if order.islower():
        # extrinsic abc is intrinsic CBA with the angles reversed
        return euler_to_matrix(angles[::-1], order[::-1].upper())
    result = np.identity(3)
    for k in range(3):
        if order[k] == "X":
            result = np.dot(result, rot_x(angles[k]))
        elif order[k] == "Y":
            result = np.dot(result, rot_y(angles[k]))
        else:
            result = np.dot(result, rot_z(angles[k]))
    return result
""", """
def euler_to_matrix(angles, order):
    _check_order(order)
    basis = np.eye(3)
    factors = []
    for ch, theta in zip(order.lower(), angles):
        factors.append(axis_angle_to_matrix(basis["xyz".find(ch)], theta))
    if order.isupper():
        total = factors[0] @ (factors[1] @ factors[2])
    else:
        total = factors[2] @ (factors[1] @ factors[0])
    return total
""", """
def euler_to_matrix(angles, order):
    if len(order) != 3 or order.lower().strip("xyz"):
        raise ValueError("bad order " + order)
    table = (rot_x, rot_y, rot_z)
    extrinsic = order.islower()
    out = np.eye(3)
    i = 0
    while i < 3:
        step = table[ord(order.lower()[i]) - ord("x")](angles[i])
        out = step.dot(out) if extrinsic else out.dot(step)
        i += 1
    return out
""", """
def euler_to_matrix(angles, order):
    _check_order(order)
    a = np.asarray(angles, dtype=float)
    stack = np.stack([{"x": rot_x, "y": rot_y, "z": rot_z}[o](t) for o, t in zip(order.lower(), a)])
    if order.islower():
        stack = stack[::-1]
    return np.einsum("ij,jk,kl->il", stack[0], stack[1], stack[2])
""", """
def euler_to_matrix(angles, order):
    _check_order(order)
    R = np.eye(3)
    for n, axis in enumerate(order.lower()):
        c = np.cos(angles[n])
        s = np.sin(angles[n])
        if axis == "x":
            M = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
        elif axis == "y":
            M = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
        else:
            M = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
        R = R @ M if order.isupper() else M @ R
    return R
""", """
def euler_to_matrix(angles, order):
    _check_order(order)
    chain = [globals()["rot_" + letter.lower()](value) for letter, value in zip(order, angles)]
    if not order.isupper():
        chain = list(reversed(chain))
    product = chain[0]
    for factor in chain[1:]:
        product = np.matmul(product, factor)
    return product
""", """
def euler_to_matrix(angles, order):
    _check_order(order)
    q = np.array([1.0, 0.0, 0.0, 0.0])
    for axis, half in zip(order.lower(), np.asarray(angles) / 2):
        e = np.zeros(4)
        e[0] = np.cos(half)
        e[1 + "xyz".index(axis)] = np.sin(half)
        a, b = (q, e) if order.isupper() else (e, q)
        q = np.array([a[0] * b[0] - a[1:] @ b[1:], *(a[0] * b[1:] + b[0] * a[1:] + np.cross(a[1:], b[1:]))])
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
""",
]

SKEW = [
    """
def skew(v):
    x, y, z = v
    return np.array([[0, -z, y], [z, 0, -x], [-y, x, 0]])
""", """
def skew(v):
    return np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
""", """
def skew(v):
    return np.cross(np.eye(3), v)
""",
]

RODRIGUES = [
    """
def axis_angle_to_matrix(axis, angle):
    axis = np.asarray(axis, dtype=float)
    length = np.linalg.norm(axis)
    if length < 1e-12:
        raise ValueError("zero axis")
    K = skew(axis / length)
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K
""", """
def axis_angle_to_matrix(axis, angle):
    u = np.array(axis, dtype=float)
    n = np.sqrt(np.dot(u, u))
    if n == 0:
        raise ValueError("the axis must not be zero")
    u /= n
    c, s = np.cos(angle), np.sin(angle)
    return c * np.eye(3) + s * skew(u) + (1 - c) * np.outer(u, u)
""", """
import math


def axis_angle_to_matrix(axis, angle):
    x, y, z = axis
    norm = math.sqrt(x * x + y * y + z * z)
    if norm <= 0:
        raise ValueError("axis has zero length")
    x, y, z = x / norm, y / norm, z / norm
    c = math.cos(angle)
    s = math.sin(angle)
    t = 1 - c
    return np.array([
        [t * x * x + c, t * x * y - s * z, t * x * z + s * y],
        [t * x * y + s * z, t * y * y + c, t * y * z - s * x],
        [t * x * z - s * y, t * y * z + s * x, t * z * z + c],
    ])
""", """
def axis_angle_to_matrix(axis, angle):
    # Euler-Rodrigues parameters a, b, c, d
    k = np.asarray(axis, float)
    if not np.any(k):
        raise ValueError("axis is zero")
    k = k / np.linalg.norm(k)
    a = np.cos(angle / 2.0)
    b, c, d = -k * np.sin(angle / 2.0)
    aa, bb, cc, dd = a * a, b * b, c * c, d * d
    bc, ad, ac, ab, bd, cd = b * c, a * d, a * c, a * b, b * d, c * d
    return np.array([[aa + bb - cc - dd, 2 * (bc + ad), 2 * (bd - ac)],
                     [2 * (bc - ad), aa + cc - bb - dd, 2 * (cd + ab)],
                     [2 * (bd + ac), 2 * (cd - ab), aa + dd - bb - cc]])
""", """
def axis_angle_to_matrix(axis, angle):
    v = np.asarray(axis, dtype=float)
    size = np.linalg.norm(v)
    if size < 1e-9:
        raise ValueError("cannot rotate about a zero axis")
    A = skew(v) * (angle / size)
    result = np.eye(3)
    term = np.eye(3)
    for n in range(1, 40):  # exp(A) as a power series
        term = term @ A / n
        result = result + term
    return result
""", """
def axis_angle_to_matrix(axis, angle):
    n = np.asarray(axis, dtype=float)
    mag = np.linalg.norm(n)
    if mag == 0.0:
        raise ValueError("axis must be nonzero")
    n = n / mag
    columns = []
    for e in np.eye(3):
        rotated = e * np.cos(angle) + np.cross(n, e) * np.sin(angle) + n * np.dot(n, e) * (1 - np.cos(angle))
        columns.append(rotated)
    return np.column_stack(columns)
""", """
import math


def axis_angle_to_matrix(axis, angle):
    if np.allclose(axis, 0):
        raise ValueError("zero-length axis")
    unit = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    K = skew(unit)
    KK = np.outer(unit, unit) - np.identity(3)  # K @ K for a unit axis
    return np.identity(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * KK
""", """
def axis_angle_to_matrix(axis, angle):
    axis = np.asarray(axis, dtype=float)
    n = float(np.linalg.norm(axis))
    if n < 1e-12:
        raise ValueError("axis_angle_to_matrix needs a nonzero axis")
    w = np.cos(angle / 2)
    x, y, z = np.sin(angle / 2) * axis / n
    return np.array([
        [w * w + x * x - y * y - z * z, 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), w * w - x * x + y * y - z * z, 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), w * w - x * x - y * y + z * z],
    ])
""", """
def axis_angle_to_matrix(axis, angle):
    v = np.asarray(axis, dtype=np.float64).reshape(3)
    norm_v = np.linalg.norm(v)
    if norm_v <= 1e-15:
        raise ValueError("axis = 0")
    W = skew(v) / norm_v
    W2 = np.matmul(W, W)
    sin_a = np.sin(angle)
    one_minus_cos = 1.0 - np.cos(angle)
    return np.eye(3) + sin_a * W + one_minus_cos * W2
""", """
def axis_angle_to_matrix(axis, angle):
    axis = np.array(axis, dtype=float)
    if np.linalg.norm(axis) < 1e-10:
        raise ValueError("Axis must be non-zero.")
    axis /= np.linalg.norm(axis)
    I = np.eye(3)
    cross_terms = np.cross(axis, I)  # row i is axis x e_i, column i of the skew matrix
    R = np.cos(angle) * I + np.sin(angle) * cross_terms.T + (1 - np.cos(angle)) * np.outer(axis, axis)
    return R
""",
]

LOG = [
    """
def matrix_to_axis_angle(R):
    R = np.asarray(R, dtype=float)
    angle = np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1))
    if angle < 1e-9:
        return np.array([1.0, 0.0, 0.0]), 0.0
    if np.pi - angle < 1e-6:
        w, V = np.linalg.eigh(R)
        axis = V[:, np.argmax(w)]
        return axis / np.linalg.norm(axis), float(angle)
    axis = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]) / (2 * np.sin(angle))
    return axis, float(angle)
""", """
import math


def matrix_to_axis_angle(R):
    vals, vecs = np.linalg.eig(R)
    i = np.argmin(np.abs(vals - 1))
    u = np.real(vecs[:, i])
    u = u / np.linalg.norm(u)
    cos_t = (np.trace(R) - 1) / 2
    sin_t = 0.5 * u @ np.array([R[2][1] - R[1][2], R[0][2] - R[2][0], R[1][0] - R[0][1]])
    theta = math.atan2(sin_t, cos_t)
    if theta < 0:
        theta, u = -theta, -u
    if theta < 1e-10:
        return np.array([1.0, 0, 0]), 0.0
    return u, theta
""", """
import math


def matrix_to_axis_angle(R):
    m = np.asarray(R, dtype=float)
    w = math.sqrt(max(0.0, 1 + m[0, 0] + m[1, 1] + m[2, 2])) / 2
    x = math.copysign(math.sqrt(max(0.0, 1 + m[0, 0] - m[1, 1] - m[2, 2])) / 2, m[2, 1] - m[1, 2])
    y = math.copysign(math.sqrt(max(0.0, 1 - m[0, 0] + m[1, 1] - m[2, 2])) / 2, m[0, 2] - m[2, 0])
    z = math.copysign(math.sqrt(max(0.0, 1 - m[0, 0] - m[1, 1] + m[2, 2])) / 2, m[1, 0] - m[0, 1])
    v = np.array([x, y, z])
    s = np.linalg.norm(v)
    if s < 1e-12:
        return np.array([1.0, 0.0, 0.0]), 0.0
    return v / s, 2 * math.atan2(s, w)
""", """
import math


def matrix_to_axis_angle(R):
    R = np.array(R, dtype=float)
    c = (R[0, 0] + R[1, 1] + R[2, 2] - 1.0) / 2.0
    c = min(1.0, max(-1.0, c))
    theta = math.acos(c)
    if abs(theta) < 1e-8:
        return np.array([1.0, 0.0, 0.0]), 0.0
    if abs(theta - math.pi) < 1e-5:
        S = (R + np.eye(3)) / 2
        k = 0
        for j in range(1, 3):
            if S[j, j] > S[k, k]:
                k = j
        axis = S[:, k] / math.sqrt(S[k, k])
        return axis / np.linalg.norm(axis), theta
    axis = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    return axis / (2 * math.sin(theta)), theta
""", """
def _vee(S):
    return np.array([S[2, 1], S[0, 2], S[1, 0]])


def matrix_to_axis_angle(R):
    R = np.asarray(R, dtype=float)
    cos_angle = np.clip(0.5 * (np.trace(R) - 1.0), -1.0, 1.0)
    angle = float(np.arccos(cos_angle))
    if np.isclose(angle, 0.0):
        return np.array([1.0, 0.0, 0.0]), 0.0
    if np.isclose(angle, np.pi):
        B = 0.5 * (R + np.eye(3))
        axis = np.sqrt(np.maximum(np.diag(B), 0.0))
        i = int(np.argmax(axis))
        for j in range(3):
            if j != i and B[i, j] < 0:
                axis[j] = -axis[j]
        return axis / np.linalg.norm(axis), angle
    axis = _vee(R - R.T) / (2.0 * np.sin(angle))
    return axis, angle
""", """
def matrix_to_axis_angle(R):
    R = np.asarray(R, dtype=float)
    _, _, vt = np.linalg.svd(R - np.eye(3))
    axis = vt[-1]  # the null space of R - I
    v = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    s = axis.dot(v) / 2
    c = (np.trace(R) - 1) / 2
    ang = np.arctan2(s, c)
    if ang < 0:
        axis, ang = -axis, -ang
    if ang < 1e-12:
        axis = np.array([1.0, 0.0, 0.0])
        ang = 0.0
    return axis, float(ang)
""", """
def matrix_to_axis_angle(R):
    trace = R[0][0] + R[1][1] + R[2][2]
    theta = np.arccos(max(-1.0, min(1.0, (trace - 1) / 2)))
    if theta == 0:
        return np.array([1.0, 0.0, 0.0]), 0.0
    rx = R[2][1] - R[1][2]
    ry = R[0][2] - R[2][0]
    rz = R[1][0] - R[0][1]
    length = np.sqrt(rx ** 2 + ry ** 2 + rz ** 2)
    if length < 1e-9:
        d = np.sqrt(np.clip((np.diag(R) + 1) / 2, 0, None))
        if R[0][1] < 0:
            d[1] = -d[1]
        if R[0][2] < 0:
            d[2] = -d[2]
        return d / np.linalg.norm(d), float(theta)
    return np.array([rx, ry, rz]) / length, float(theta)
""", """
def matrix_to_axis_angle(R):
    R = np.asarray(R, dtype=float)
    A = (R - R.T) / 2
    s = np.array([A[2, 1], A[0, 2], A[1, 0]])
    sin_theta = np.linalg.norm(s)
    cos_theta = (np.trace(R) - 1) / 2
    theta = np.arctan2(sin_theta, cos_theta)
    if sin_theta > 1e-7:
        return s / sin_theta, float(theta)
    if cos_theta > 0:
        return np.array([1.0, 0.0, 0.0]), 0.0
    uu = (R + np.eye(3)) / 2
    col = np.argmax(np.diagonal(uu))
    u = uu[col] / np.sqrt(uu[col, col])
    return u, float(np.pi)
""", """
import math


def matrix_to_axis_angle(R):
    R = np.asarray(R, dtype=float)
    t = np.trace(R)
    angle = math.acos(max(min((t - 1) * 0.5, 1.0), -1.0))
    if angle < 1e-10:
        return np.array([1.0, 0.0, 0.0]), 0.0
    if angle > math.pi - 1e-6:
        xx, yy, zz = (R[0, 0] + 1) / 2, (R[1, 1] + 1) / 2, (R[2, 2] + 1) / 2
        if xx >= yy and xx >= zz:
            x = math.sqrt(xx)
            y, z = R[0, 1] / (2 * x), R[0, 2] / (2 * x)
        elif yy >= zz:
            y = math.sqrt(yy)
            x, z = R[0, 1] / (2 * y), R[1, 2] / (2 * y)
        else:
            z = math.sqrt(zz)
            x, y = R[0, 2] / (2 * z), R[1, 2] / (2 * z)
        return np.array([x, y, z]), angle
    k = 1 / (2 * math.sin(angle))
    return k * np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]), angle
""", """
import math


def matrix_to_axis_angle(R):
    M = np.asarray(R, dtype=float)
    w, v = np.linalg.eig(M)
    axis = np.real(v[:, np.argmax(np.real(w))])
    axis /= np.linalg.norm(axis)
    helper = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    p = np.cross(axis, helper)
    p /= np.linalg.norm(p)
    q = M @ p
    angle = math.atan2(np.dot(np.cross(p, q), axis), np.dot(p, q))
    if angle < 0:
        angle, axis = -angle, -axis
    if angle < 1e-12:
        return np.array([1.0, 0.0, 0.0]), 0.0
    return axis, angle
""",
]

QUAT_MUL = [
    """
def quat_mul(q1, q2):
    a1, b1, c1, d1 = q1
    a2, b2, c2, d2 = q2
    return np.array([a1 * a2 - b1 * b2 - c1 * c2 - d1 * d2,
                     a1 * b2 + b1 * a2 + c1 * d2 - d1 * c2,
                     a1 * c2 - b1 * d2 + c1 * a2 + d1 * b2,
                     a1 * d2 + b1 * c2 - c1 * b2 + d1 * a2])
""", """
def quat_mul(q1, q2):
    s1, v1 = q1[0], np.array(q1[1:], dtype=float)
    s2, v2 = q2[0], np.array(q2[1:], dtype=float)
    scalar = s1 * s2 - np.dot(v1, v2)
    vector = s1 * v2 + s2 * v1 + np.cross(v1, v2)
    return np.hstack(([scalar], vector))
""", """
def quat_mul(q1, q2):
    w, x, y, z = np.asarray(q1, dtype=float)
    L = np.array([[w, -x, -y, -z],
                  [x, w, -z, y],
                  [y, z, w, -x],
                  [z, -y, x, w]])
    return L.dot(np.asarray(q2, dtype=float))
""", """
def quat_mul(q1, q2):
    # table[i][j] = (sign, index) of e_i * e_j for the basis 1, i, j, k
    table = [[(1, 0), (1, 1), (1, 2), (1, 3)],
             [(1, 1), (-1, 0), (1, 3), (-1, 2)],
             [(1, 2), (-1, 3), (-1, 0), (1, 1)],
             [(1, 3), (1, 2), (-1, 1), (-1, 0)]]
    out = np.zeros(4)
    for i in range(4):
        for j in range(4):
            sign, k = table[i][j]
            out[k] += sign * q1[i] * q2[j]
    return out
""", """
def quat_mul(q1, q2):
    p = np.asarray(q1, dtype=float)
    w, x, y, z = q2
    right = np.array([[w, -x, -y, -z], [x, w, z, -y], [y, -z, w, x], [z, y, -x, w]])
    return right @ p
""", """
def quat_mul(q1, q2):
    a = np.asarray(q1, dtype=float)
    b = np.asarray(q2, dtype=float)
    w = a[0] * b[0] - a[1:].dot(b[1:])
    cross = np.array([a[2] * b[3] - a[3] * b[2], a[3] * b[1] - a[1] * b[3], a[1] * b[2] - a[2] * b[1]])
    xyz = a[0] * b[1:] + b[0] * a[1:] + cross
    return np.array([w, xyz[0], xyz[1], xyz[2]])
""", """
def quat_mul(q1, q2):
    # q = (w + x i) + (y + z i) j as a pair of complex numbers (Cayley-Dickson)
    a1, b1 = complex(q1[0], q1[1]), complex(q1[2], q1[3])
    a2, b2 = complex(q2[0], q2[1]), complex(q2[2], q2[3])
    a = a1 * a2 - b1 * b2.conjugate()
    b = a1 * b2 + b1 * a2.conjugate()
    return np.array([a.real, a.imag, b.real, b.imag])
""", """
def quat_mul(q1, q2):
    C = np.zeros((4, 4, 4))  # C[k, i, j]: the e_k part of e_i e_j
    C[0, 0, 0] = C[1, 0, 1] = C[2, 0, 2] = C[3, 0, 3] = 1
    C[1, 1, 0] = C[2, 2, 0] = C[3, 3, 0] = 1
    C[0, 1, 1] = C[0, 2, 2] = C[0, 3, 3] = -1
    C[3, 1, 2] = C[1, 2, 3] = C[2, 3, 1] = 1
    C[2, 1, 3] = C[3, 2, 1] = C[1, 3, 2] = -1
    return np.einsum("kij,i,j->k", C, np.asarray(q1, float), np.asarray(q2, float))
""", """
def quat_mul(q1, q2):
    w1 = q1[0]
    x1 = q1[1]
    y1 = q1[2]
    z1 = q1[3]
    w2, x2, y2, z2 = (float(c) for c in q2)
    w = w1 * w2 - (x1 * x2 + y1 * y2 + z1 * z2)
    x = w1 * x2 + w2 * x1 + (y1 * z2 - z1 * y2)
    y = w1 * y2 + w2 * y1 + (z1 * x2 - x1 * z2)
    z = w1 * z2 + w2 * z1 + (x1 * y2 - y1 * x2)
    return np.array([w, x, y, z], dtype=float)
""", """
def quat_mul(q1, q2):
    s, v = float(q1[0]), np.asarray(q1[1:], dtype=float)
    x, y, z = v
    V = np.array([[0, -z, y], [z, 0, -x], [-y, x, 0]])
    M = np.block([[np.array([[s]]), -v[None, :]], [v[:, None], s * np.eye(3) + V]])
    return M @ np.asarray(q2, dtype=float)
""",
]

QUAT_TO_MATRIX = [
    """
def quat_to_matrix(q):
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q)
    w, x, y, z = q
    return np.array([[1 - 2 * (y ** 2 + z ** 2), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x ** 2 + z ** 2), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x ** 2 + y ** 2)]])
""", """
def quat_to_matrix(q):
    w, x, y, z = quat_normalize(q)
    ww, xx, yy, zz = w * w, x * x, y * y, z * z
    return np.array([
        [ww + xx - yy - zz, 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), ww - xx + yy - zz, 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), ww - xx - yy + zz]])
""", """
def quat_to_matrix(q):
    q = np.asarray(q, dtype=float)
    q = q / np.sqrt(np.sum(q ** 2))
    w, v = q[0], q[1:]
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return (w * w - v @ v) * np.eye(3) + 2 * np.outer(v, v) + 2 * w * vx
""", """
def quat_to_matrix(q):
    unit = quat_normalize(q)
    cols = [quat_rotate(unit, e) for e in np.eye(3)]
    return np.stack(cols, axis=1)
""", """
def quat_to_matrix(q):
    q = quat_normalize(q)
    conj = q * np.array([1.0, -1.0, -1.0, -1.0])
    M = quat_left_matrix(q) @ quat_right_matrix(conj)
    return M[1:, 1:]
""", """
def quat_to_matrix(q):
    q = np.array(q, dtype=float)
    q /= np.linalg.norm(q)
    R = np.zeros((3, 3))
    for j in range(3):
        p = np.zeros(4)
        p[j + 1] = 1.0
        r = quat_mul(quat_mul(q, p), quat_conj(q))
        R[:, j] = r[1:]
    return R
""", """
import math


def quat_to_matrix(q):
    n = math.sqrt(sum(c * c for c in q))
    w, x, y, z = (c / n for c in q)
    R = np.empty((3, 3))
    R[0, 0] = 1 - 2 * y * y - 2 * z * z
    R[0, 1] = 2 * x * y - 2 * w * z
    R[0, 2] = 2 * x * z + 2 * w * y
    R[1, 0] = 2 * x * y + 2 * w * z
    R[1, 1] = 1 - 2 * x * x - 2 * z * z
    R[1, 2] = 2 * y * z - 2 * w * x
    R[2, 0] = 2 * x * z - 2 * w * y
    R[2, 1] = 2 * y * z + 2 * w * x
    R[2, 2] = 1 - 2 * x * x - 2 * y * y
    return R
""", """
def quat_to_matrix(q):
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q)
    Q = np.outer(q, q) * 2
    return np.array([
        [1 - Q[2, 2] - Q[3, 3], Q[1, 2] - Q[0, 3], Q[1, 3] + Q[0, 2]],
        [Q[1, 2] + Q[0, 3], 1 - Q[1, 1] - Q[3, 3], Q[2, 3] - Q[0, 1]],
        [Q[1, 3] - Q[0, 2], Q[2, 3] + Q[0, 1], 1 - Q[1, 1] - Q[2, 2]]])
""", """
def quat_to_matrix(q):
    q = quat_normalize(q)
    angle = 2 * np.arctan2(np.linalg.norm(q[1:]), q[0])
    if np.linalg.norm(q[1:]) < 1e-12:
        return np.eye(3)
    u = q[1:] / np.linalg.norm(q[1:])
    K = np.array([[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * (K @ K)
""", """
def quat_to_matrix(q):
    w, x, y, z = np.asarray(q, dtype=float) / np.linalg.norm(q)
    E = np.array([[-x, w, -z, y], [-y, z, w, -x], [-z, -y, x, w]])
    G = np.array([[-x, w, z, -y], [-y, -z, w, x], [-z, y, -x, w]])
    return E @ G.T
""",
]

#: What each honest student wrote: (notebook, {function: code}); the variant of each function is a rotation
#: of the list, so that no two students share one.
VARIANTS = {"euler_to_matrix": EULER, "axis_angle_to_matrix": RODRIGUES, "matrix_to_axis_angle": LOG,
            "quat_mul": QUAT_MUL, "quat_to_matrix": QUAT_TO_MATRIX}
NOTEBOOK_OF = {"rot_x": "01_rotations", "rot_y": "01_rotations", "rot_z": "01_rotations", "skew": "01_rotations",
               "euler_to_matrix": "01_rotations", "axis_angle_to_matrix": "01_rotations",
               "matrix_to_axis_angle": "01_rotations", "quat_mul": "02_quaternions", "quat_to_matrix": "02_quaternions"}
#: The functions that are long enough to be evidence, which every honest student wrote differently.
COMPARED = tuple(VARIANTS)


def honest_code(index: int) -> dict[str, str]:
    """Function -> code of honest student ``index`` (0..9)."""
    code = dict(ROT)
    code["skew"] = SKEW[index % len(SKEW)]
    for k, (function, variants) in enumerate(VARIANTS.items()):
        code[function] = variants[(index + 3 * k) % len(variants)]
    return code


# --- the copies, by hand ---------------------------------------------------------------------------

def _cem() -> dict[str, str]:
    return honest_code(HONEST.index("cem"))


KIM = {  # cem's code: names changed, comments and docstrings changed, functions and lines moved
    "rot_z": """
def rot_z(angle):
    # rotation about z
    co, si = np.cos(angle), np.sin(angle)
    return np.array([[co, -si, 0.0], [si, co, 0.0], [0.0, 0.0, 1.0]])
""",
    "rot_x": """
def rot_x(angle):
    co, si = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, co, -si], [0.0, si, co]])
""",
    "rot_y": """
def rot_y(angle):
    co, si = np.cos(angle), np.sin(angle)
    return np.array([[co, 0.0, si], [0.0, 1.0, 0.0], [-si, 0.0, co]])
""",
}


def kim_code() -> dict[str, str]:
    """kim's notebooks: cem's, with every local renamed, comments changed and lines and functions moved."""
    cem = _cem()
    assert cem["euler_to_matrix"] == EULER[2], "the hand-made copy below is of EULER[2]"
    assert cem["axis_angle_to_matrix"] == RODRIGUES[5] and cem["matrix_to_axis_angle"] == LOG[8]
    assert cem["quat_mul"] == QUAT_MUL[1] and cem["quat_to_matrix"] == QUAT_TO_MATRIX[4]
    code = dict(KIM)
    code["skew"] = cem["skew"]
    code["euler_to_matrix"] = """
from functools import reduce


def euler_to_matrix(angles, order):
    \"\"\"My Euler angles.\"\"\"
    _check_order(order)
    chooser = lambda letter: rot_x if letter in "xX" else rot_y if letter in "yY" else rot_z
    matrices = [chooser(letter)(theta) for letter, theta in zip(order, angles)]
    if order == order.lower():  # lower case means extrinsic
        matrices.reverse()
    return reduce(np.matmul, matrices)
"""
    code["axis_angle_to_matrix"] = """
def axis_angle_to_matrix(axis, angle):
    k = np.asarray(axis, dtype=float)
    size = np.linalg.norm(k)
    if size == 0.0:
        raise ValueError("zero axis given")
    k = k / size
    result_cols = []
    for basis_vec in np.eye(3):
        # Rodrigues for one vector
        v_rot = (basis_vec * np.cos(angle) + np.cross(k, basis_vec) * np.sin(angle)
                 + k * np.dot(k, basis_vec) * (1 - np.cos(angle)))
        result_cols.append(v_rot)
    return np.column_stack(result_cols)
"""
    code["matrix_to_axis_angle"] = """
import math


def matrix_to_axis_angle(R):
    m = np.asarray(R, dtype=float)
    tr = np.trace(m)
    theta = math.acos(max(min((tr - 1) * 0.5, 1.0), -1.0))
    if theta < 1e-10:
        return np.array([1.0, 0.0, 0.0]), 0.0
    if theta > math.pi - 1e-6:  # near a half turn: read the axis from the symmetric part
        a2, b2, c2 = (m[0, 0] + 1) / 2, (m[1, 1] + 1) / 2, (m[2, 2] + 1) / 2
        if a2 >= b2 and a2 >= c2:
            ux = math.sqrt(a2)
            uy, uz = m[0, 1] / (2 * ux), m[0, 2] / (2 * ux)
        elif b2 >= c2:
            uy = math.sqrt(b2)
            ux, uz = m[0, 1] / (2 * uy), m[1, 2] / (2 * uy)
        else:
            uz = math.sqrt(c2)
            ux, uy = m[0, 2] / (2 * uz), m[1, 2] / (2 * uz)
        return np.array([ux, uy, uz]), theta
    factor = 1 / (2 * math.sin(theta))
    return factor * np.array([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]]), theta
"""
    code["quat_mul"] = """
def quat_mul(q1, q2):
    b, vb = q2[0], np.array(q2[1:], dtype=float)
    a, va = q1[0], np.array(q1[1:], dtype=float)
    vec = a * vb + b * va + np.cross(va, vb)
    real = a * b - np.dot(va, vb)
    return np.hstack(([real], vec))
"""
    code["quat_to_matrix"] = """
def quat_to_matrix(q):
    qn = quat_normalize(q)
    qc = qn * np.array([1.0, -1.0, -1.0, -1.0])
    prod = quat_left_matrix(qn) @ quat_right_matrix(qc)
    return prod[1:, 1:]
"""
    return code


def lou_code() -> dict[str, str]:
    """lou's: hal's euler_to_matrix and quat_mul, renamed and reworded; the rest not done."""
    hal = honest_code(HONEST.index("hal"))
    assert hal["euler_to_matrix"] == EULER[7] and hal["quat_mul"] == QUAT_MUL[6]
    return {"euler_to_matrix": """
def euler_to_matrix(angles, order):
    _check_order(order)
    out = np.eye(3)
    for idx, ax in enumerate(order.lower()):
        sn = np.sin(angles[idx])
        cs = np.cos(angles[idx])
        if ax == "x":
            elem = np.array([[1, 0, 0], [0, cs, -sn], [0, sn, cs]])
        elif ax == "y":
            elem = np.array([[cs, 0, sn], [0, 1, 0], [-sn, 0, cs]])
        else:
            elem = np.array([[cs, -sn, 0], [sn, cs, 0], [0, 0, 1]])
        # intrinsic: multiply on the right
        out = out @ elem if order.isupper() else elem @ out
    return out
""", "quat_mul": """
def quat_mul(q1, q2):
    p2, r2 = complex(q2[0], q2[1]), complex(q2[2], q2[3])
    p1, r1 = complex(q1[0], q1[1]), complex(q1[2], q1[3])
    first = p1 * p2 - r1 * r2.conjugate()
    second = p1 * r2 + r1 * p2.conjugate()
    return np.array([first.real, first.imag, second.real, second.imag])
"""}


PUBLIC_PY = '''"""Lab 1 solutions (a public repository)."""
import numpy as np


def hat(w):
    return np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])


def rotation_to_axis_angle(rot):
    """Log map of SO(3)."""
    rot = np.asarray(rot, dtype=float)
    tr = np.trace(rot)
    theta = np.arccos(np.clip(0.5 * (tr - 1.0), -1.0, 1.0))
    if theta < 1e-8:
        return np.array([1.0, 0.0, 0.0]), 0.0
    if theta > np.pi - 1e-8:
        sym = (rot + np.eye(3)) * 0.5
        best = int(np.argmax(np.diag(sym)))
        ax = sym[:, best] / np.sqrt(sym[best, best])
        return ax / np.linalg.norm(ax), theta
    log = (rot - rot.T) * (theta / (2.0 * np.sin(theta)))
    ax = np.array([log[2, 1], log[0, 2], log[1, 0]]) / theta
    return ax, theta


def rodrigues(axis, angle):
    axis = np.asarray(axis, dtype=float)
    axis = axis / np.linalg.norm(axis)
    K = hat(axis)
    return np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * (K @ K)
'''

PUBLIC_NOTEBOOK_CODE = '''
def quaternion_to_rotation(quat):
    quat = np.asarray(quat, dtype=float)
    qw, qx, qy, qz = quat / np.linalg.norm(quat)
    xx, yy, zz = qx * qx, qy * qy, qz * qz
    xy, xz, yz = qx * qy, qx * qz, qy * qz
    wx, wy, wz = qw * qx, qw * qy, qw * qz
    return np.array([[1.0 - 2.0 * (yy + zz), 2.0 * (xy - wz), 2.0 * (xz + wy)],
                     [2.0 * (xy + wz), 1.0 - 2.0 * (xx + zz), 2.0 * (yz - wx)],
                     [2.0 * (xz - wy), 2.0 * (yz + wx), 1.0 - 2.0 * (xx + yy)]])
'''


def mia_code() -> dict[str, str]:
    """mia's: the public rotation_to_axis_angle and quaternion_to_rotation, renamed; the rest not done."""
    return {"matrix_to_axis_angle": """
def matrix_to_axis_angle(R):
    M = np.asarray(R, dtype=float)
    trace_m = np.trace(M)
    ang = np.arccos(np.clip(0.5 * (trace_m - 1.0), -1.0, 1.0))
    if ang < 1e-8:
        return np.array([1.0, 0.0, 0.0]), 0.0
    if ang > np.pi - 1e-8:
        S = (M + np.eye(3)) * 0.5
        j = int(np.argmax(np.diag(S)))
        u = S[:, j] / np.sqrt(S[j, j])
        return u / np.linalg.norm(u), ang
    L = (M - M.T) * (ang / (2.0 * np.sin(ang)))
    u = np.array([L[2, 1], L[0, 2], L[1, 0]]) / ang
    return u, ang
""", "quat_to_matrix": """
def quat_to_matrix(q):
    q = np.asarray(q, dtype=float)
    w, x, y, z = q / np.linalg.norm(q)
    x2, y2, z2 = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    return np.array([[1.0 - 2.0 * (y2 + z2), 2.0 * (xy - wz), 2.0 * (xz + wy)],
                     [2.0 * (xy + wz), 1.0 - 2.0 * (x2 + z2), 2.0 * (yz - wx)],
                     [2.0 * (xz - wy), 2.0 * (yz + wx), 1.0 - 2.0 * (x2 + y2)]])
"""}


# --- writing the notebooks --------------------------------------------------------------------------

def _defs(source: str) -> list[tuple[str, str]]:
    """(name, text) of each top-level statement group of a cell: a def with what follows it up to the next."""
    tree = ast.parse(source)
    lines = source.splitlines()
    found = []
    for n, node in enumerate(tree.body):
        end = tree.body[n + 1].lineno - 1 if n + 1 < len(tree.body) else len(lines)
        name = node.name if isinstance(node, ast.FunctionDef) else f"<{n}>"
        found.append((name, "\n".join(lines[node.lineno - 1:end]).rstrip() + "\n"))
    return found


def _with_docstring(code: str, skeleton_def: str) -> str:
    """``code`` with the skeleton's docstring put back under its def line (a student keeps it)."""
    tree = ast.parse(skeleton_def)
    node = tree.body[0]
    if not (isinstance(node, ast.FunctionDef) and ast.get_docstring(node)):
        return code
    doc_lines = skeleton_def.splitlines()[node.body[0].lineno - 1:node.body[0].end_lineno]
    out = []
    for line in textwrap.dedent(code).strip("\n").splitlines():
        out.append(line)
        if line.startswith(f"def {node.name}(") and '"""' not in code:
            out += doc_lines
    return "\n".join(out) + "\n"


def skeletons(layout: Layout) -> dict[str, nbformat.NotebookNode]:
    """The released skeleton of the two notebooks the class writes, from the masters (a fresh copy)."""
    return {nb: nbformat.reads(text, as_version=4) for nb, text in _released(layout).items()}


@functools.cache
def _graded(layout: Layout) -> dict[str, frozenset[str]]:
    """The graded functions of the two notebooks, as the masters define them."""
    return {nb: frozenset(master_functions(layout.solution(nb))) for nb in ("01_rotations", "02_quaternions")}


@functools.cache
def _released(layout: Layout) -> dict[str, str]:
    return {nb: nbformat.writes(release_notebook(read_notebook(layout.solution(nb))))
            for nb in ("01_rotations", "02_quaternions")}


def student_notebooks(layout: Layout, code: dict[str, str], *, reorder: bool = False) -> dict[str, nbformat.NotebookNode]:
    """The student's notebooks: every graded cell holds the skeleton's code but the functions in ``code``
    (with the docstring the skeleton gives, unless the code has its own). ``reorder``: the functions of
    each cell in reverse order."""
    graded = _graded(layout)
    assert set(code) <= graded["01_rotations"] | graded["02_quaternions"], "write only graded functions"
    notebooks = {}
    for nb, nb_copy in skeletons(layout).items():
        for cell in nb_copy.cells:
            if cell.cell_type != "code" or "kinegrade" not in cell.metadata:
                continue
            parts = []
            for name, text in _defs(cell.source):
                if name in code:
                    written = textwrap.dedent(code[name]).strip("\n")
                    parts.append(_with_docstring(written, text) if name in graded[nb] else written + "\n")
                else:
                    parts.append(text)
            if reorder:
                parts.reverse()
            cell.source = "\n\n".join(p.rstrip("\n") for p in parts) + "\n"
        notebooks[nb] = nb_copy
    return notebooks


def write_student(folder: Path, layout: Layout, code: dict[str, str], *, reorder: bool = False) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    for nb, notebook in student_notebooks(layout, code, reorder=reorder).items():
        nbformat.write(notebook, folder / f"{nb}.ipynb")


def write_class(root: Path, layout: Layout) -> tuple[Path, Path]:
    """The class in ``root / "class"`` and the public solutions in ``root / "public"``."""
    submissions, public = root / "class", root / "public"
    for index, name in enumerate(HONEST):
        write_student(submissions / name, layout, honest_code(index))
    write_student(submissions / "kim", layout, kim_code(), reorder=True)
    write_student(submissions / "lou", layout, lou_code())
    write_student(submissions / "mia", layout, mia_code())
    public.mkdir(parents=True)
    (public / "rotations_solution.py").write_text(PUBLIC_PY, encoding="utf-8")
    notebook = nbformat.v4.new_notebook(cells=[nbformat.v4.new_markdown_cell("# Lab 2 (solutions)"),
                                               nbformat.v4.new_code_cell("import numpy as np"),
                                               nbformat.v4.new_code_cell(PUBLIC_NOTEBOOK_CODE.strip())])
    nbformat.write(notebook, public / "lab_solution.ipynb")
    return submissions, public
