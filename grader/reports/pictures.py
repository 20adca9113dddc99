"""Pictures for feedback: coordinate frames of a failing rotation, a robot skeleton for failing FK.

Pure functions from arrays to base64 PNG text (embedded in feedback.html, so the page opens offline).
Output is deterministic: same arrays, same bytes. Conventions: column vectors; the columns of R are
the rotated x, y, z axes.
"""
from __future__ import annotations

import base64
import io

import matplotlib

matplotlib.use("Agg")  # before pyplot is imported
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

__all__ = ["frames_png", "skeleton_png", "figure_png"]

_COLORS = ("tab:red", "tab:green", "tab:blue")


def figure_png(fig: Figure) -> str:
    """A figure as deterministic base64 PNG text (no software version in the metadata); closes it."""
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=72, metadata={"Software": None})
    plt.close(fig)
    return base64.b64encode(buffer.getvalue()).decode("ascii")


def frames_png(expected: np.ndarray, received: np.ndarray, title: str) -> str:
    """Expected axes solid, received axes dashed, both at the origin. R (3, 3) each."""
    fig = plt.figure(figsize=(4.2, 4.2))
    ax = fig.add_subplot(projection="3d")
    for R, style, label in ((expected, "-", "expected"), (received, "--", "yours")):
        for k, color in enumerate(_COLORS):
            ax.plot(*np.array([[0, 0, 0], R[:, k]]).T, style, color=color, lw=2.5 if style == "-" else 1.8,
                    label=f"{label} {'xyz'[k]}")
    ax.set(xlim=(-1, 1), ylim=(-1, 1), zlim=(-1, 1), xlabel="x", ylabel="y", zlabel="z")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=6, loc="upper left", ncols=2)
    return figure_png(fig)


def skeleton_png(parents: list[int], expected: np.ndarray, received: np.ndarray, title: str) -> str:
    """Skeletons of joint positions (n, 3): expected (Pinocchio's) solid, received dashed."""
    fig = plt.figure(figsize=(4.8, 4.8))
    ax = fig.add_subplot(projection="3d")
    for points, style, color, label in ((expected, "-", "tab:blue", "expected"), (received, "--", "tab:red", "yours")):
        for k, parent in enumerate(parents):
            if parent >= 0:
                ax.plot(*np.array([points[parent], points[k]]).T, style, color=color, marker="o", ms=3,
                        label=label if k == next(i for i, p in enumerate(parents) if p >= 0) else None)
    both = np.concatenate([expected, received])
    center, radius = both.mean(axis=0), max(float(np.ptp(both, axis=0).max()) / 2, 0.05)
    ax.set(xlim=(center[0] - radius, center[0] + radius), ylim=(center[1] - radius, center[1] + radius),
           zlim=(center[2] - radius, center[2] + radius), xlabel="x (m)", ylabel="y (m)", zlabel="z (m)")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7)
    return figure_png(fig)
