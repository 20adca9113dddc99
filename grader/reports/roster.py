"""roster.csv: who handed in what, when; written by ``collect``, read by ``grade`` (submission times for the
late policy) and ``export`` (names and LMS ids).

One row per student and notebook placed: ``student`` (the folder), ``name``, ``notebook``, ``source`` (the
archive member), ``submitted`` (ISO date and time in the LMS's local time, from the archive; empty when
unknown), ``late`` (``yes`` when the LMS marked the file late), ``lms_id`` (the id the LMS's grade import
matches; the folder name when empty). A roster an instructor writes needs only ``student``; one from an
older kit (``student,name,source``) is read too.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

from ..errors import UsageError
from .document import csv_records, csv_text

__all__ = ["RosterRow", "Roster", "roster_csv", "read_roster", "ROSTER_FILE", "ROSTER_COLUMNS"]

ROSTER_FILE = "roster.csv"
ROSTER_COLUMNS = ("student", "name", "notebook", "source", "submitted", "late", "lms_id")


@dataclass(frozen=True)
class RosterRow:
    student: str
    name: str = ""
    notebook: str = ""
    source: str = ""
    submitted: datetime | None = None
    late: bool = False
    lms_id: str = ""


@dataclass(frozen=True)
class Roster:
    rows: tuple[RosterRow, ...] = ()
    path: Path | None = None

    @property
    def students(self) -> tuple[str, ...]:
        return tuple(dict.fromkeys(r.student for r in self.rows))

    def names(self) -> dict[str, str]:
        """student -> name (the first row's that has one)."""
        found: dict[str, str] = {}
        for r in self.rows:
            if r.name and r.student not in found:
                found[r.student] = r.name
        return found

    def lms_ids(self) -> dict[str, str]:
        """student -> the LMS's id of the student (the folder name where the roster gives none)."""
        found: dict[str, str] = {}
        for r in self.rows:
            if r.student not in found or (r.lms_id and found[r.student] == r.student):
                found[r.student] = r.lms_id or r.student
        return found

    def submitted(self, student: str) -> dict[str, datetime]:
        """notebook -> when ``student`` submitted it (only the notebooks whose time is known)."""
        return {r.notebook: r.submitted for r in self.rows if r.student == student and r.notebook and r.submitted}

    def times(self) -> Mapping[str, dict[str, datetime]]:
        return {s: self.submitted(s) for s in self.students}


def roster_csv(rows: list[RosterRow]) -> str:
    return csv_text([list(ROSTER_COLUMNS), *([r.student, r.name, r.notebook, r.source,
                                               r.submitted.isoformat(sep=" ") if r.submitted else "",
                                               "yes" if r.late else "", r.lms_id] for r in rows)])


def read_roster(path: Path | None) -> Roster:
    """The roster at ``path`` (empty when None); a file that is not a roster is a usage error that says why."""
    if path is None:
        return Roster()
    try:
        # bytes, decoded: text mode would turn a \r inside a quoted cell into \n
        records = csv_records(path.read_bytes().decode("utf-8-sig"))
    except (OSError, UnicodeDecodeError) as exc:
        raise UsageError(f"{path} cannot be read as a roster: {exc}") from exc
    rows = []
    for line, record in enumerate(records, start=2):
        student = record.get("student", "").strip()
        if not student:
            raise UsageError(f"{path}, line {line}: no student (a roster's header names at least student; "
                             f"`kinegrade collect` writes {','.join(ROSTER_COLUMNS)})")
        when = record.get("submitted", "").strip()
        try:
            submitted = datetime.fromisoformat(when) if when else None
        except ValueError:
            raise UsageError(f"{path}, line {line}: submitted {when!r} is not a date and time "
                             f"(e.g. 2026-10-05 23:59:00)") from None
        if submitted is not None and submitted.tzinfo is not None:
            raise UsageError(f"{path}, line {line}: submitted {when!r} has a UTC offset; write it in the LMS's local "
                             f"time without one, the clock course.toml's deadlines are in")
        rows.append(RosterRow(student, record.get("name", ""), record.get("notebook", "").strip(),
                              record.get("source", ""), submitted, record.get("late", "").strip().lower() == "yes",
                              record.get("lms_id", "").strip()))
    return Roster(tuple(rows), path)
