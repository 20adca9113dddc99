"""The course's settings for a term: ``course.toml`` at the kit's root (optional), and the extensions file.

::

    [late]
    grace_minutes = 15            # a submission this close after its deadline is on time
    penalty_percent = 10          # of the notebook's raw score, for every started day (or hour) late
    per = "day"                   # "day" or "hour"
    cap_percent = 50              # the most the policy takes
    extensions = "extensions.csv" # optional, relative to course.toml

    [late.deadlines]              # the LMS's local time, as zip archives give submission times
    01_rotations = 2026-10-05T23:59:00

    [lms.columns]                 # the LMS assignment each notebook is exported as (Canvas: "Name (id)")
    01_rotations = "Lab 1: Rotations (1001)"

The extensions file is CSV with a header ``student,notebook,extension`` (more columns, e.g. a note, are
kept out): ``notebook`` is a course notebook or ``*`` (all); ``extension`` is ``excused`` or extra time
``3d``, ``36h``, ``90m``. It is read on every run: editing it changes no result file, only the gradebook,
the feedback and the exports the next ``grade`` writes.
"""
from __future__ import annotations

import csv
import io
import re
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from datetime import date, datetime, timedelta
from pathlib import Path
from typing import Any

from ..errors import UsageError
from ..model.late import Extension, LatePolicy

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

__all__ = ["COURSE_FILE", "CourseSettings", "load_settings", "read_extensions", "parse_duration"]

#: The settings file's name, at the kit's root.
COURSE_FILE = "course.toml"
_UNITS = {"day": timedelta(days=1), "hour": timedelta(hours=1)}
_LATE_KEYS = {"grace_minutes", "penalty_percent", "per", "cap_percent", "extensions", "deadlines"}


@dataclass(frozen=True)
class CourseSettings:
    """What ``course.toml`` says (all empty without one)."""

    late: LatePolicy | None = None
    #: The extensions file, when ``[late]`` names one.
    extensions: Path | None = None
    #: Notebook -> the LMS assignment's column name.
    columns: Mapping[str, str] = field(default_factory=dict)
    path: Path | None = None


def _number(table: Mapping[str, Any], key: str, where: str, default: float, most: float | None = None) -> float:
    value = table.get(key, default)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not value >= 0 or (most is not None and value > most):
        bound = f"between 0 and {most:g}" if most is not None else "0 or more"
        raise UsageError(f"{where}: {key} must be a number {bound}, got {value!r}")
    return float(value)


def _deadline(value: Any, key: str, where: str) -> datetime:
    if isinstance(value, datetime):
        if value.tzinfo is not None:
            raise UsageError(f"{where}: deadline {key} = {value.isoformat()} has a UTC offset; write it in the LMS's "
                             f"local time without one (e.g. {value.replace(tzinfo=None).isoformat()}), the clock "
                             f"submission times are given in")
        return value
    if isinstance(value, date):
        raise UsageError(f"{where}: deadline {key} = {value.isoformat()} has no time of day; write e.g. "
                         f"{value.isoformat()}T23:59:00")
    raise UsageError(f"{where}: deadline {key} must be a date and time (e.g. 2026-10-05T23:59:00), got {value!r}")


def _late(table: Any, notebooks: tuple[str, ...], where: str, folder: Path) -> tuple[LatePolicy, Path | None]:
    if not isinstance(table, dict):
        raise UsageError(f"{where}: [late] must be a table")
    unknown = sorted(set(table) - _LATE_KEYS)
    if unknown:
        raise UsageError(f"{where}: [late] has no key {', '.join(unknown)} (known: {', '.join(sorted(_LATE_KEYS))})")
    per = table.get("per", "day")
    if per not in _UNITS:
        raise UsageError(f"{where}: [late] per must be \"day\" or \"hour\", got {per!r}")
    deadlines = table.get("deadlines", {})
    if not isinstance(deadlines, dict):
        raise UsageError(f"{where}: [late.deadlines] must be a table of notebook = date and time")
    strange = sorted(set(deadlines) - set(notebooks))
    if strange:
        raise UsageError(f"{where}: [late.deadlines] names {', '.join(strange)}, not a course notebook "
                         f"({', '.join(notebooks)})")
    extensions = table.get("extensions")
    if extensions is not None and not isinstance(extensions, str):
        raise UsageError(f"{where}: [late] extensions must be a file name, got {extensions!r}")
    policy = LatePolicy(
        deadlines={k: _deadline(v, k, where) for k, v in deadlines.items()},
        grace=timedelta(minutes=_number(table, "grace_minutes", where, 0)),
        penalty=_number(table, "penalty_percent", where, 0, 100), unit=_UNITS[per],
        cap=_number(table, "cap_percent", where, 100, 100))
    return policy, (folder / extensions) if extensions else None


def load_settings(path: Path, notebooks: tuple[str, ...]) -> CourseSettings:
    """The settings in ``path`` (empty when there is no such file), checked against the course's ``notebooks``."""
    if not path.is_file():
        return CourseSettings()
    where = str(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise UsageError(f"{where} cannot be read: {exc}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise UsageError(f"{where} is not valid TOML: {exc}") from exc
    unknown = sorted(set(data) - {"late", "lms"})
    if unknown:
        raise UsageError(f"{where}: no table [{'], ['.join(unknown)}] (known: [late], [lms])")
    late, extensions = _late(data["late"], notebooks, where, path.parent) if "late" in data else (None, None)
    lms = data.get("lms", {})
    columns = lms.get("columns", {}) if isinstance(lms, dict) else None
    if not isinstance(columns, dict) or not all(isinstance(v, str) and v.strip() for v in columns.values()):
        raise UsageError(f"{where}: [lms.columns] must be a table of notebook = \"LMS assignment name\"")
    strange = sorted(set(columns) - set(notebooks))
    if strange:
        raise UsageError(f"{where}: [lms.columns] names {', '.join(strange)}, not a course notebook")
    return CourseSettings(late, extensions, dict(columns), path)


def parse_duration(text: str) -> timedelta | None:
    """``3d``, ``36h``, ``90m`` (whole or decimal numbers) as a timedelta; None for anything else."""
    match = re.fullmatch(r"\s*(\d+(?:\.\d+)?)\s*([dhm])\s*", text)
    if not match:
        return None
    amount, unit = float(match[1]), match[2]
    return timedelta(days=amount) if unit == "d" else timedelta(hours=amount) if unit == "h" else timedelta(minutes=amount)


def read_extensions(path: Path | None, notebooks: tuple[str, ...]) -> dict[str, dict[str, Extension]]:
    """student -> notebook -> extension, from the extensions file (empty without one). A later row for the
    same student and notebook replaces an earlier one; a row for ``*`` applies to every notebook."""
    if path is None:
        return {}
    try:
        text = path.read_bytes().decode("utf-8-sig")
    except FileNotFoundError:
        raise UsageError(f"{path} does not exist (course.toml's [late] extensions names it); create it with the "
                         f"header student,notebook,extension, or remove the key") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise UsageError(f"{path} cannot be read: {exc}") from exc
    reader = csv.DictReader(io.StringIO(text, newline=""))
    missing = sorted({"student", "notebook", "extension"} - set(reader.fieldnames or ()))
    if missing:
        raise UsageError(f"{path}: the header must name student, notebook, extension (missing: {', '.join(missing)})")
    found: dict[str, dict[str, Extension]] = {}
    for line, row in enumerate(reader, start=2):
        student, notebook, given = ((row.get(k) or "").strip() for k in ("student", "notebook", "extension"))
        if not student:
            raise UsageError(f"{path}, line {line}: no student")
        if notebook not in ("*", "", *notebooks):
            raise UsageError(f"{path}, line {line}: {notebook!r} is not a course notebook ({', '.join(notebooks)}) "
                             f"nor * (all)")
        if given.lower() == "excused":
            extension = Extension(excused=True)
        else:
            extra = parse_duration(given)
            if extra is None:
                raise UsageError(f"{path}, line {line}: extension {given!r} must be excused or extra time such as "
                                 f"3d, 36h or 90m")
            extension = Extension(extra=extra)
        for name in (notebooks if notebook in ("*", "") else (notebook,)):
            found.setdefault(student, {})[name] = extension
    return found
