"""Rubrics: per notebook, the graded functions, their points, comparisons, tolerances and limits.

Rubrics are TOML files in ``grader/rubrics/`` (or a folder given with ``--rubrics``), one per
notebook, edited by instructors. Loading checks the type and range of every key, refuses unknown
keys, and says which file, table and key is wrong and what it should be. What only the course knows
(the names ``compare`` and ``oracle`` may take, the course's defaults) is given by the caller:
``course/registry.py`` loads rubrics with the judge's and the course module's names.
"""
from __future__ import annotations

import re
import sys
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

from .errors import RubricError
from .model.cases import Case
from .notebooks import CELL_CHARS, NOTEBOOK_MB

__all__ = ["KernelLimits", "BonusPart", "FunctionRubric", "NotebookRubric", "load_rubric", "Check", "NameChecks", "dotted_names",
           "DEFAULT_RUBRICS", "HIDDEN_FEEDBACK"]

DEFAULT_RUBRICS = Path(__file__).with_name("rubrics")
#: What feedback shows of a failed hidden case: the label (with pass/fail, error size, diagnosis), also
#: the input and the student's output, or everything including the expected value.
HIDDEN_FEEDBACK = ("label", "input", "full")


@dataclass(frozen=True)
class KernelLimits:
    """Resource limits of one kernel and everything it starts (the rubric's ``[limits]`` table)."""

    memory_mb: int = 2048
    #: The notebook's CPU budget: CPU seconds of all the kernel's processes together, in cells, harness cells
    #: and between them (the grader stops the notebook past it); each process's rlimit is twice that.
    cpu_seconds: int = 300
    #: The CPUs the kernel's processes together may use at once (its cgroup's CPU quota, where it has one).
    cpus: float = 1.0
    processes: int = 64
    file_size_mb: int = 64
    open_files: int = 256
    output_bytes_per_cell: int = 1024 * 1024
    output_bytes: int = 1024 * 1024
    #: Size of each folder the kernel can write under bubblewrap (its /tmp and its working folder, both
    #: tmpfs: memory of the host, which the memory limit does not count).
    disk_mb: int = 256
    #: What the grader reads of a submission before anything runs: the notebook file's size, and each code
    #: cell's source in characters (parsing a cell for the import scan takes some 400 bytes per character).
    notebook_mb: int = NOTEBOOK_MB
    cell_chars: int = CELL_CHARS

    def rlimits(self) -> dict[str, int]:
        """The kernel boot script's limit names and values. The CPU rlimit is a backstop at twice the notebook's
        budget: the grader's watchdog, which counts every process, stops the notebook first."""
        return {"memory_bytes": self.memory_mb * 2**20, "cpu_seconds": 2 * self.cpu_seconds,
                "processes": self.processes, "file_bytes": self.file_size_mb * 2**20,
                "open_files": self.open_files}


@dataclass(frozen=True)
class BonusPart:
    """The cases of a function that count as a bonus (a ``[functions.<name>.bonus]`` table): those whose argument
    at position ``argument`` (from 0) is a string that ``matches`` (a regular expression, searched), worth
    ``points`` above the notebook's maximum; the other cases share the function's own points."""

    points: float
    argument: int
    matches: str
    #: What the part is, as reports name it ("proper Euler and extrinsic sequences").
    title: str = ""

    def holds(self, case: Case) -> bool:
        value = case.args[self.argument] if self.argument < len(case.args) else None
        return isinstance(value, str) and re.search(self.matches, value) is not None


@dataclass(frozen=True)
class FunctionRubric:
    """How one graded function is judged (a ``[functions.<name>]`` table)."""

    name: str
    points: float
    #: The comparator that judges each case: one of ``judge/compare.py`` or of the course module's.
    compare: str
    #: The tolerance, in the comparison's own terms: radians (geodesic angle) for ``rotation``,
    #: ``euler``, ``axis_angle`` and ``rotvec``; metres for FK positions (``fk_chain``, ``fk_tree``);
    #: absolute per entry, up to sign, for ``quat_rotation``; and for ``array``, ``scalar`` and
    #: ``decomposition`` relative to the size of the answer: max |error| <= tol * (1 + max |expected|).
    tol: float = 1e-6
    #: Radians, for the orientations of FK comparisons.
    angle_tol: float = 1e-6
    #: Number of random hidden cases (fixed edge cases come on top).
    hidden: int = 12
    #: CPU seconds for the function's public cases together, and again for its hidden ones (two harness cells).
    timeout: float = 20.0
    #: Where expected outputs come from: ``"reference"`` (the master's function) or an oracle of the course
    #: module (``"pinocchio"``).
    oracle: str = "reference"
    #: Share of a failed case's points granted when a misconception is diagnosed (0 by default).
    diagnosed_share: float = 0.0
    #: ``bonus = true``: the whole function is optional, its points come above the notebook's maximum.
    bonus: bool = False
    #: Or only some of its cases are (``[functions.<name>.bonus]``), with points of their own above the maximum.
    bonus_part: BonusPart | None = None

    @property
    def bonus_points(self) -> float:
        """The points above the notebook's maximum this function can earn."""
        return self.points if self.bonus else (self.bonus_part.points if self.bonus_part else 0.0)

    @property
    def main_points(self) -> float:
        """The points this function counts towards the notebook's maximum."""
        return 0.0 if self.bonus else self.points

    def is_bonus(self, case: Case) -> bool:
        """Whether ``case`` counts for the bonus points rather than the function's own."""
        return self.bonus or (self.bonus_part is not None and self.bonus_part.holds(case))


@dataclass(frozen=True)
class NotebookRubric:
    notebook: str
    title: str
    functions: tuple[FunctionRubric, ...]
    #: Where the notebook's case generators and misconception detectors live (see ``course/registry.py``).
    course_module: str = ""
    cell_timeout: float = 30.0
    notebook_timeout: float = 300.0
    #: Modules a notebook may not import (the course's defaults fill it in where the rubric does not set it).
    forbidden_imports: tuple[str, ...] = ()
    #: Dotted names inside allowed modules that would do a graded function's work (a class, a function, a
    #: method: ``mpl_toolkits.mplot3d.axes3d._Quaternion``); the course's defaults fill it in likewise.
    forbidden_names: tuple[str, ...] = ()
    limits: KernelLimits = field(default_factory=KernelLimits)
    #: What feedback shows of failed hidden cases: "label" (default), "input" or "full".
    hidden_feedback: str = "label"

    @property
    def max_score(self) -> float:
        """The notebook's maximum: bonus points come on top of it."""
        return sum(f.main_points for f in self.functions)

    @property
    def bonus_max(self) -> float:
        return sum(f.bonus_points for f in self.functions)

    def function(self, name: str) -> FunctionRubric:
        return next(f for f in self.functions if f.name == name)


# --- validation: one check per key, each returning what the value should be, or None when it is fine ---

Check = Callable[[Any], "str | None"]


def _number(low: float, *, above: bool = False, high: float | None = None) -> Check:
    wanted = f"a number {'>' if above else '>='} {low:g}" + (f" and <= {high:g}" if high is not None else "")

    def check(value: Any) -> str | None:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return wanted
        ok = (value > low if above else value >= low) and (high is None or value <= high)
        return None if ok else wanted
    return check


def _whole(low: int) -> Check:
    def check(value: Any) -> str | None:
        ok = isinstance(value, int) and not isinstance(value, bool) and value >= low
        return None if ok else f"a whole number >= {low}"
    return check


def _text(value: Any) -> str | None:
    return None if isinstance(value, str) and value.strip() else "a non-empty string"


def _one_of(names: tuple[str, ...]) -> Check:
    def check(value: Any) -> str | None:
        return None if value in names else f"one of {', '.join(repr(n) for n in names)}"
    return check


def _modules(value: Any) -> str | None:
    ok = isinstance(value, list) and all(isinstance(m, str) and m.strip() for m in value)
    return None if ok else "a list of module names (strings)"


def dotted_names(value: Any) -> str | None:
    """``forbidden_names``: what a list of dotted names inside modules should be, or None when it is that."""
    ok = isinstance(value, (list, tuple)) and all(
        isinstance(n, str) and len(n.split(".")) >= 2 and all(part.isidentifier() for part in n.split("."))
        for n in value)
    return None if ok else "a list of dotted names of a module's attributes (strings such as 'package.module.Name')"


_FUNCTION_KEYS: dict[str, Check] = {
    "points": _number(0), "compare": _text, "tol": _number(0, above=True),
    "angle_tol": _number(0, above=True), "hidden": _whole(0), "timeout": _number(0, above=True),
    "oracle": _text, "diagnosed_share": _number(0, high=1),
    "bonus": lambda v: None if isinstance(v, (bool, dict)) else "true or false, or a table of a bonus part",
}
_BONUS_KEYS: dict[str, Check] = {"points": _number(0, above=True), "argument": _whole(0), "matches": _text,
                                 "title": _text}
_LIMIT_KEYS: dict[str, Check] = {**{key: _whole(1) for key in (
    "memory_mb", "cpu_seconds", "processes", "file_size_mb", "open_files", "output_bytes_per_cell", "output_bytes",
    "disk_mb", "notebook_mb", "cell_chars")}, "cpus": _number(0.01, high=1024)}
_NOTEBOOK_KEYS: dict[str, Check] = {
    "notebook": _text, "title": _text, "course_module": _text, "cell_timeout": _number(0, above=True),
    "notebook_timeout": _number(0, above=True), "forbidden_imports": _modules, "forbidden_names": dotted_names,
    "hidden_feedback": _one_of(HIDDEN_FEEDBACK),
}


def _checked(table: Any, checks: dict[str, Check], where: str, required: tuple[str, ...] = ()) -> dict[str, Any]:
    """``table``'s keys, each checked; unknown keys and missing required ones are errors."""
    if not isinstance(table, dict):
        raise RubricError(f"{where}: should be a table of keys, got {table!r}")
    for key in required:
        if key not in table:
            raise RubricError(f"{where}: `{key}` is required ({checks[key](None)})")
    for key, value in table.items():
        if key not in checks:
            raise RubricError(f"{where}: unknown key {key!r}; allowed: {', '.join(checks)}")
        wanted = checks[key](value)
        if wanted:
            raise RubricError(f"{where} {key}: must be {wanted}, got {value!r}")
    return dict(table)


#: The checks of a function table's keys whose values only the course knows (``compare``, ``oracle``), for the
#: rubric's ``course_module``: what ``load_rubric`` asks of its caller.
NameChecks = Callable[[str], Mapping[str, Check]]


def load_rubric(path: Path, names: NameChecks | None = None, defaults: Mapping[str, Any] | None = None) -> NotebookRubric:
    """Read and validate one rubric file; a :class:`RubricError` names the file, table and key.

    ``names(course_module)`` gives the checks of ``compare`` and ``oracle`` (the course registry's: the
    judge's comparators and the course module's; without it, any name). ``defaults`` fill in top-level
    keys the rubric does not set (the course's ``forbidden_imports`` and ``forbidden_names``)."""
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise RubricError(f"cannot read rubric {path}: {exc}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise RubricError(f"{path} is not valid TOML: {exc}") from exc
    functions_table = data.pop("functions", None)
    if not isinstance(functions_table, dict) or not functions_table:
        raise RubricError(f"{path}: needs a [functions.<name>] table for each graded function")
    limits = KernelLimits(**_checked(data.pop("limits", {}), _LIMIT_KEYS, f"{path} [limits]"))
    top = {**(defaults or {}), **_checked(data, _NOTEBOOK_KEYS, f"{path} (top level)", ("notebook", "title", "course_module"))}
    if "forbidden_imports" in top:
        top["forbidden_imports"] = tuple(top["forbidden_imports"])
    function_keys = {**_FUNCTION_KEYS, **(names(top["course_module"]) if names else {})}
    if "forbidden_names" in top:
        top["forbidden_names"] = tuple(top["forbidden_names"])
    functions = []
    for name, table in functions_table.items():
        where = f"{path} [functions.{name}]"
        keys = _checked(table, function_keys, where, ("points", "compare"))
        if isinstance(keys.get("bonus"), dict):
            keys["bonus_part"] = _bonus_part(keys.pop("bonus"), f"{path} [functions.{name}.bonus]")
        functions.append(FunctionRubric(name=name, **keys))
    return NotebookRubric(functions=tuple(functions), limits=limits, **top)


def _bonus_part(table: dict[str, Any], where: str) -> BonusPart:
    part = BonusPart(**_checked(table, _BONUS_KEYS, where, ("points", "argument", "matches")))
    try:
        re.compile(part.matches)
    except re.error as exc:
        raise RubricError(f"{where} matches: not a regular expression ({exc}): {part.matches!r}") from exc
    return part
