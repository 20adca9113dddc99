"""Pictures for feedback: coordinate frames of a failing rotation, a robot skeleton for failing FK, and
the pictures course modules add (their ``PICTURES``, see ``course/registry.py``).

Pure functions from arrays to base64 PNG text (embedded in feedback.html, so the page opens offline).
Output is deterministic: same arrays, same bytes. Conventions: column vectors; the columns of R are
the rotated x, y, z axes.
"""
from __future__ import annotations

import base64
import io
from collections.abc import Callable
from typing import Any, Literal

import matplotlib

matplotlib.use("Agg")  # before pyplot is imported
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from ..model.cases import Case
from ..model.results import FunctionResult
from ..rubric import FunctionRubric

__all__ = ["frames_png", "skeleton_png", "figure_png", "picture_of_failure", "Picture", "finite", "pair"]

#: A course module's picture of a failed case: (rubric, case, expected, received) -> base64 PNG, or None
#: when this case has nothing to draw.
Picture = Callable[[FunctionRubric, Case, Any, Any], "str | None"]

_COLORS = ("tab:red", "tab:green", "tab:blue")


#: Pixels per inch of every picture: with fonts of at least 10 pt, text is at least 10 px high
#: wherever the page shows the picture at half its natural size or more.
DPI = 100
FONT = 10


def figure_png(fig: Figure) -> str:
    """A figure as deterministic base64 PNG text (no software version in the metadata); closes it."""
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=DPI, metadata={"Software": None})
    plt.close(fig)
    return base64.b64encode(buffer.getvalue()).decode("ascii")


def _style_axes(ax: Any, title: str, unit: str = "", names: str = "xyz") -> None:
    ax.set_title(title, fontsize=FONT + 1)
    for axis, name in zip((ax.xaxis, ax.yaxis, ax.zaxis), names):
        axis.set_label_text(f"{name}{unit}", fontsize=FONT)
    ax.tick_params(labelsize=FONT)
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):  # few ticks: labels that do not run into each other
        axis.set_major_locator(MaxNLocator(3))
    ax.set_box_aspect((1, 1, 1))


def _style_legend(ax: Any, handles: list) -> None:
    """A legend of the line styles actually drawn (solid: expected, dashed: yours)."""
    if handles:
        ax.legend(handles=handles, fontsize=FONT, loc="upper left", frameon=False)


def frames_png(expected: np.ndarray, received: np.ndarray, title: str) -> str:
    """Expected axes solid, received axes dashed, both at the origin; axis tips labelled x, y, z in their
    colour. R (3, 3) each."""
    fig = plt.figure(figsize=(4.2, 4.4))
    ax = fig.add_subplot(projection="3d")
    handles = []
    styles: tuple[tuple[np.ndarray, Literal["-", "--"], str], ...] = ((expected, "-", "expected"), (received, "--", "yours"))
    for R, style, label in styles:
        for k, color in enumerate(_COLORS):
            ax.plot(*np.array([[0, 0, 0], R[:, k]]).T, style, color=color, lw=2.5 if style == "-" else 1.8)
            ax.text(*(R[:, k] * 1.12), "xyz"[k], color=color, fontsize=FONT, ha="center", va="center")
        handles.append(plt.Line2D([], [], color="0.2", linestyle=style, lw=2, label=label))
    ax.set(xlim=(-1, 1), ylim=(-1, 1), zlim=(-1, 1))
    _style_axes(ax, title)
    _style_legend(ax, handles)
    fig.tight_layout()
    return figure_png(fig)


def skeleton_png(parents: list[int], expected: np.ndarray, received: np.ndarray, title: str,
                 names: str = "xyz") -> str:
    """Skeletons of joint positions (n, 3): expected (Pinocchio's or the reference's) solid, received
    dashed; the view frames both skeletons whole, with equal scales on the three axes, the third one up.
    ``names`` labels the three coordinates drawn ("xzy" for a Y-up skeleton given as (x, z, y))."""
    fig = plt.figure(figsize=(4.6, 4.6))
    ax = fig.add_subplot(projection="3d")
    handles = []
    links = [(parent, k) for k, parent in enumerate(parents) if parent >= 0]
    skeletons: tuple[tuple[np.ndarray, Literal["-", "--"], str, str], ...] = (
        (expected, "-", "tab:blue", "expected"), (received, "--", "tab:red", "yours"))
    for points, style, color, label in skeletons:
        for parent, k in links:
            ax.plot(*np.array([points[parent], points[k]]).T, style, color=color, marker="o", ms=3.5, lw=2)
        if links:
            handles.append(plt.Line2D([], [], color=color, linestyle=style, marker="o", ms=3.5, lw=2, label=label))
    both = np.concatenate([expected, received])
    low, high = both.min(axis=0), both.max(axis=0)
    center, radius = (low + high) / 2, max(float((high - low).max()) / 2 * 1.1, 0.05)
    ax.set(xlim=(center[0] - radius, center[0] + radius), ylim=(center[1] - radius, center[1] + radius),
           zlim=(center[2] - radius, center[2] + radius))
    ax.view_init(elev=22, azim=-55)
    _style_axes(ax, title, " (m)", names)
    _style_legend(ax, handles)
    fig.tight_layout()
    return figure_png(fig)


def picture_of_failure(rubric: FunctionRubric, cases: list[Case], expected: list, received: list,
                       scored: FunctionResult, course: Picture | None = None, *,
                       hidden_too: bool = False) -> tuple[str, str] | None:
    """(label, base64 PNG) of the first failed case that has a picture, or None. ``course`` is the course
    module's picture of this function (its ``PICTURES``), tried instead of the built-in ones: frames for
    ``compare = "rotation"``, a skeleton for ``fk_tree`` and ``fk_chain``, drawn only where both the
    expected and the received answer are well-formed arrays (an expected ``Raised`` or a received
    ``Opaque`` has nothing to draw). A picture shows the expected answer: of a hidden case only when
    ``hidden_too`` (a rubric whose ``hidden_feedback`` shows expected values anyway)."""
    for case, exp, got, result in zip(cases, expected, received, scored.cases):
        if result.passed or not (case.public or hidden_too):
            continue
        title = f"{rubric.name}: {case.label}"
        if course is not None:
            png = course(rubric, case, exp, got)
            if png:
                return case.label, png
            continue
        if rubric.compare == "rotation":
            want, frame = finite(exp, (3, 3)), finite(got, (3, 3))
            if want is not None and frame is not None:
                return case.label, frames_png(want, frame, title)
        elif rubric.compare in ("fk_tree", "fk_chain") and pair(exp) and pair(got):
            k = 1 if rubric.compare == "fk_tree" else 0  # which of the pair holds the joint positions
            want = finite(exp[k])
            positions = finite(got[k], want.shape) if want is not None else None
            if want is None or positions is None or positions.ndim != 2 or positions.shape[1] != 3:
                continue
            parents = (case.args[0].parents if rubric.compare == "fk_tree"
                       else list(range(-1, len(positions) - 1)))
            if len(parents) == len(positions):
                return case.label, skeleton_png(parents, want, positions, title)
    return None


def pair(value: Any) -> bool:
    """Whether ``value`` is a tuple of two (an FK answer's shape)."""
    return isinstance(value, tuple) and len(value) == 2


def finite(value: Any, shape: tuple[int, ...] | None = None) -> np.ndarray | None:
    """``value`` as a finite float array (of ``shape``, if given), or None: anything else has no picture."""
    if not isinstance(value, (np.ndarray, list)):  # Raised, Opaque, Missing, None, a number: nothing to draw
        return None
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return None
    if shape is not None and array.shape != tuple(shape):
        return None
    return array if np.all(np.isfinite(array)) else None
