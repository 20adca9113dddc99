"""Rubrics: per notebook, the graded functions, their points, comparisons, tolerances and limits.

Rubrics are TOML files in ``grader/rubrics/`` (or a folder given with ``--rubrics``), one per
notebook, edited by instructors. Loading validates every key and says which file and key is wrong.
"""
from __future__ import annotations

import sys
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

from .errors import RubricError
from .layout import NOTEBOOKS

if TYPE_CHECKING:
    from _typeshed import DataclassInstance

__all__ = ["Limits", "FunctionRubric", "NotebookRubric", "load_rubric", "load_rubrics",
           "DEFAULT_RUBRICS", "DEFAULT_FORBIDDEN", "COMPARISONS", "HIDDEN_FEEDBACK"]

DEFAULT_RUBRICS = Path(__file__).with_name("rubrics")
#: Modules that would do the assignment's work for the student.
DEFAULT_FORBIDDEN = ("scipy.spatial.transform", "pinocchio", "transforms3d", "pytransform3d", "quaternion",
                     "pyquaternion", "roma", "kornia", "pytorch3d", "spatialmath")
#: What feedback shows of a failed hidden case: the label (with pass/fail, error size, diagnosis), also
#: the input and the student's output, or everything including the expected value.
HIDDEN_FEEDBACK = ("label", "input", "full")
COMPARISONS = ("array", "scalar", "bool", "rotation", "euler", "axis_angle", "rotvec", "quat_rotation",
               "decomposition", "fk_chain", "fk_tree")


@dataclass(frozen=True)
class Limits:
    """Resource limits of one kernel and everything it starts."""

    memory_mb: int = 2048
    cpu_seconds: int = 600
    processes: int = 64
    file_size_mb: int = 64
    open_files: int = 256
    output_bytes_per_cell: int = 1024 * 1024
    output_bytes: int = 1024 * 1024

    def rlimits(self) -> dict[str, int]:
        """The kernel boot script's limit names and values."""
        return {"memory_bytes": self.memory_mb * 2**20, "cpu_seconds": self.cpu_seconds,
                "processes": self.processes, "file_bytes": self.file_size_mb * 2**20,
                "open_files": self.open_files}


@dataclass(frozen=True)
class FunctionRubric:
    name: str
    points: float
    compare: str
    tol: float = 1e-6
    angle_tol: float = 1e-6
    hidden: int = 12
    timeout: float = 20.0
    oracle: str = "reference"
    #: Share of a failed case's points granted when a misconception is diagnosed (0 by default).
    diagnosed_share: float = 0.0


@dataclass(frozen=True)
class NotebookRubric:
    notebook: str
    title: str
    functions: tuple[FunctionRubric, ...]
    cell_timeout: float = 30.0
    notebook_timeout: float = 300.0
    forbidden_imports: tuple[str, ...] = DEFAULT_FORBIDDEN
    limits: Limits = field(default_factory=Limits)
    #: What feedback shows of failed hidden cases: "label" (default), "input" or "full".
    hidden_feedback: str = "label"

    @property
    def max_score(self) -> float:
        return sum(f.points for f in self.functions)

    def function(self, name: str) -> FunctionRubric:
        return next(f for f in self.functions if f.name == name)


_T = TypeVar("_T", bound="DataclassInstance")


def _checked(cls: type[_T], table: dict[str, Any], where: str, **fixed: Any) -> _T:
    known = {f.name: f for f in fields(cls)}
    values = dict(fixed)
    for key, value in table.items():
        if key not in known or key in fixed:
            raise RubricError(f"{where}: unknown key {key!r}; allowed: {', '.join(sorted(set(known) - set(fixed)))}")
        kind = str(known[key].type)
        if kind in ("int", "float"):
            if not isinstance(value, (int, float)) or isinstance(value, bool) or value < 0:
                raise RubricError(f"{where}: {key} must be a non-negative number, got {value!r}")
        elif kind == "str" and not isinstance(value, str):
            raise RubricError(f"{where}: {key} must be a string, got {value!r}")
        values[key] = value
    return cls(**values)


def load_rubric(path: Path) -> NotebookRubric:
    """Read and validate one rubric file."""
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise RubricError(f"cannot read rubric {path}: {exc}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise RubricError(f"{path} is not valid TOML: {exc}") from exc
    functions_table = data.pop("functions", None)
    if not isinstance(functions_table, dict) or not functions_table:
        raise RubricError(f"{path}: needs a [functions.<name>] table for each graded function")
    functions = []
    for name, table in functions_table.items():
        where = f"{path} [functions.{name}]"
        if not isinstance(table, dict) or "points" not in table or "compare" not in table:
            raise RubricError(f"{where}: needs at least `points` and `compare`")
        rubric = _checked(FunctionRubric, table, where, name=name)
        if rubric.compare not in COMPARISONS:
            raise RubricError(f"{where}: compare = {rubric.compare!r} is unknown; use one of {', '.join(COMPARISONS)}")
        if rubric.oracle not in ("reference", "pinocchio"):
            raise RubricError(f"{where}: oracle must be 'reference' or 'pinocchio'")
        functions.append(rubric)
    limits = _checked(Limits, data.pop("limits", {}), f"{path} [limits]")
    if "forbidden_imports" in data:
        forbidden = data.pop("forbidden_imports")
        if not isinstance(forbidden, list) or not all(isinstance(m, str) for m in forbidden):
            raise RubricError(f"{path}: forbidden_imports must be a list of module names")
        data["forbidden_imports"] = tuple(forbidden)
    if data.get("hidden_feedback", "label") not in HIDDEN_FEEDBACK:
        raise RubricError(f"{path}: hidden_feedback = {data['hidden_feedback']!r} is unknown; use one of "
                          f"{', '.join(map(repr, HIDDEN_FEEDBACK))} (what feedback shows of failed hidden cases)")
    for key in ("notebook", "title"):
        if not isinstance(data.get(key), str):
            raise RubricError(f"{path}: `{key}` (a string) is required")
    try:
        return NotebookRubric(functions=tuple(functions), limits=limits, **data)
    except TypeError as exc:
        raise RubricError(f"{path}: {exc}") from exc


def load_rubrics(folder: Path = DEFAULT_RUBRICS) -> dict[str, NotebookRubric]:
    """The rubric of every course notebook, keyed by notebook name."""
    rubrics = {}
    for name in NOTEBOOKS:
        path = folder / f"{name}.toml"
        if not path.is_file():
            raise RubricError(f"no rubric for {name}: expected {path}")
        rubric = load_rubric(path)
        if rubric.notebook != name:
            raise RubricError(f"{path}: notebook = {rubric.notebook!r} but the file is for {name!r}")
        rubrics[name] = rubric
    return rubrics
