"""Figures: pure functions from arrays to base64 PNG text (embedded in HTML pages, so they open offline).

Coordinate frames (a rotation's axes), skeletons of joint positions, and the PNG of any matplotlib figure.
Output is deterministic: same arrays, same bytes. Conventions: column vectors; the columns of R are the
rotated x, y, z axes. Low in the layers: the reports draw histograms with it, the judge and the course
the pictures of failed cases.
"""
from __future__ import annotations

import base64
import io
from types import ModuleType
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["pyplot", "frames_png", "skeleton_png", "figure_png", "finite", "pair", "DPI", "FONT"]

_COLORS = ("tab:red", "tab:green", "tab:blue")


#: Pixels per inch of every picture: with fonts of at least 10 pt, text is at least 10 px high
#: wherever the page shows the picture at half its natural size or more.
DPI = 100
FONT = 10


def pyplot() -> ModuleType:
    """matplotlib's pyplot on the Agg backend, imported when the first picture is drawn (importing this
    module costs no matplotlib)."""
    import matplotlib

    matplotlib.use("Agg")  # before pyplot is imported
    import matplotlib.pyplot as plt

    return plt


def figure_png(fig: Figure) -> str:
    """A figure as deterministic base64 PNG text (no software version in the metadata); closes it."""
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=DPI, metadata={"Software": None})
    pyplot().close(fig)
    return base64.b64encode(buffer.getvalue()).decode("ascii")


def _style_axes(ax: Any, title: str, unit: str = "", names: str = "xyz") -> None:
    from matplotlib.ticker import MaxNLocator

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
    plt = pyplot()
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
    plt = pyplot()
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
