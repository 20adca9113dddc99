"""LMS bulk downloads in, gradebooks out.

``collect`` turns a zip of submissions as Canvas or Moodle export them into the submissions layout
``SUBMISSIONS/<student id>/<notebook>.ipynb`` plus ``roster.csv`` (id, name, source file); files it
cannot place are reported, never guessed. Names recognised:

- Canvas:  ``<name>_<user id>_<submission id>_<file>``, ``<name>_LATE_<user id>_<submission id>_<file>``;
  Canvas appends ``-1``, ``-2`` ... to a file submitted again, and the highest number is the latest.
- Moodle:  ``<Full Name>_<participant id>_assignsubmission_file_/<file>`` (a folder per student), or the
  same prefix on the file name itself when the download is flattened.
- Already laid out: ``<student>/<file>``.

Archive paths are only read, never used to write: a member such as ``../../x`` cannot escape.
"""
from __future__ import annotations

import json
import re
import zipfile
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

from ..archive import ArchiveLimits, Budget, member_problem, read_member
from ..errors import UsageError
from ..model.results import StudentResult, points
from ..reports.document import Exact, csv_records, csv_text

__all__ = ["Placed", "Unplaced", "collect", "canvas_csv", "moodle_csv", "jsonl", "read_roster"]

_CANVAS = re.compile(r"^(?P<name>[^_/]+?)_(?:LATE_)?(?P<id>\d+)_(?P<sub>\d+)_(?P<file>.+)$")
_MOODLE = re.compile(r"^(?P<name>[^/]+?)_(?P<id>\d+)_assignsubmission_(?:file|onlinetext)_/?(?P<file>.*)$")
_VERSION = re.compile(r"^(?P<base>.+?)(?:-(?P<n>\d+))?\.ipynb$")
MAX_MEMBER_BYTES = 64 * 2**20
MAX_TOTAL_BYTES = 4 * 2**30
#: What a bulk download may hold: notebooks of some thousand students, each resubmitted a few times.
LIMITS = ArchiveLimits(MAX_MEMBER_BYTES, MAX_TOTAL_BYTES, members=100_000)


@dataclass(frozen=True)
class Placed:
    student: str
    name: str
    notebook: str
    source: str


@dataclass(frozen=True)
class Unplaced:
    source: str
    reason: str


def _identify(member: str) -> tuple[str, str, str] | None:
    """(student id, student name, file name) from an archive member's path."""
    path = PurePosixPath(member)
    parts = [p for p in path.parts if p not in ("", ".")]
    for index in range(len(parts)):  # a Moodle folder anywhere in the path
        match = _MOODLE.match("/".join(parts[index:]))
        if match and match["file"]:
            return match["id"], match["name"], PurePosixPath(match["file"]).name
    match = _CANVAS.match(parts[-1])
    if match:
        return match["id"], match["name"], match["file"]
    if len(parts) >= 2:
        return parts[-2], parts[-2], parts[-1]
    return None


def _notebook_of(filename: str, notebooks: tuple[str, ...]) -> tuple[str, int] | None:
    match = _VERSION.match(filename)
    if not match or match["base"] not in notebooks:
        return None
    return match["base"], int(match["n"] or 0)


def collect(archive: Path, out: Path, notebooks: tuple[str, ...]) -> tuple[list[Placed], list[Unplaced]]:
    """Unpack an LMS bulk download of the course's ``notebooks`` into ``out``; returns what was placed
    and what was not."""
    try:
        zf = zipfile.ZipFile(archive)
    except (OSError, zipfile.BadZipFile) as exc:
        raise UsageError(f"{archive} is not a readable zip archive: {exc}") from exc
    chosen: dict[tuple[str, str], tuple[int, zipfile.ZipInfo, str]] = {}
    unplaced: list[Unplaced] = []
    budget = Budget(LIMITS)
    with zf:
        for info in zf.infolist():
            if info.is_dir() or "__MACOSX" in info.filename:
                continue
            problem = member_problem(info)
            if problem:
                unplaced.append(Unplaced(info.filename, f"{problem}; not unpacked"))
                continue
            who = _identify(info.filename)
            if who is None:
                unplaced.append(Unplaced(info.filename, "no student id in the name (not a Canvas or Moodle export?)"))
                continue
            student, name, filename = who
            # + and = are safe in folder names on every system (an address jane+cs1@uni.example is an id)
            if not re.fullmatch(r"[A-Za-z0-9._@+=-]+", student) or student.startswith("."):
                unplaced.append(Unplaced(info.filename, f"the student id {student!r} is not a safe folder name"))
                continue
            notebook = _notebook_of(filename, notebooks)
            if notebook is None:
                unplaced.append(Unplaced(info.filename, f"{filename} is not a course notebook "
                                                        f"({', '.join(n + '.ipynb' for n in notebooks)})"))
                continue
            too_many = budget.take(info)
            if too_many:
                unplaced.append(Unplaced(info.filename, f"{too_many}; not unpacked"))
                continue
            key = (student, notebook[0])
            if key not in chosen or notebook[1] > chosen[key][0]:
                if key in chosen:
                    unplaced.append(Unplaced(chosen[key][1].filename, "an older version; the latest was kept"))
                chosen[key] = (notebook[1], info, name)
            else:
                unplaced.append(Unplaced(info.filename, "an older version; the latest was kept"))
        placed = []
        for (student, stem), (_, info, name) in sorted(chosen.items()):
            try:
                data = read_member(zf, info, MAX_MEMBER_BYTES)
            except ValueError as exc:
                unplaced.append(Unplaced(info.filename, str(exc)))
                continue
            folder = out / student
            folder.mkdir(parents=True, exist_ok=True)
            (folder / f"{stem}.ipynb").write_bytes(data)
            placed.append(Placed(student, name, stem, info.filename))
    roster: dict[str, tuple[str, str]] = {}
    for p in placed:
        roster.setdefault(p.student, (p.name, p.source))
    rows = [["student", "name", "source"], *([s, n, src] for s, (n, src) in sorted(roster.items()))]
    (out / "roster.csv").write_text(csv_text(rows), encoding="utf-8")
    return placed, unplaced


def read_roster(path: Path | None) -> dict[str, str]:
    """student id -> name, from a roster.csv written by ``collect`` (empty when there is none)."""
    if path is None or not path.is_file():
        return {}
    # bytes, decoded: text mode would turn a \r inside a quoted cell into \n
    return {row["student"]: row.get("name", "") for row in csv_records(path.read_bytes().decode("utf-8"))}


def _lms_id(student: str, roster: dict[str, str]) -> str | Exact:
    """The id cell of an LMS export: an id of the roster (the LMS's own) exactly, for its import to match;
    any other name guarded like every cell of the kit's CSV files."""
    return Exact(student) if student in roster else student


def canvas_csv(results: list[StudentResult], assignment: str, roster: dict[str, str]) -> str:
    """Canvas's gradebook import: Student, ID, SIS User ID, SIS Login ID, Section, then the assignment,
    with a 'Points Possible' row. ID is the Canvas user id (the student folder name from ``collect``)."""
    rows: list[list[str | Exact]] = [["Student", "ID", "SIS User ID", "SIS Login ID", "Section", assignment]]
    if results:
        rows.append(["Points Possible", "", "", "", "", points(results[0].max_score)])
    rows += [[roster.get(r.student, r.student), _lms_id(r.student, roster), "", "", "", points(r.shown_score)]
             for r in sorted(results, key=lambda r: r.student)]
    return csv_text(rows)


def moodle_csv(results: list[StudentResult], assignment: str, roster: dict[str, str]) -> str:
    """Moodle's grade import (CSV): Identifier (map it to 'ID number' or the participant id when
    importing), Full name, the assignment's grade, and its feedback."""
    rows: list[list[str | Exact]] = [["Identifier", "Full name", assignment, f"{assignment} (feedback)"]]
    for r in sorted(results, key=lambda r: r.student):
        summary = "; ".join(f"{nb.name}: {points(nb.score)}/{points(nb.max_score)} ({nb.status})" for nb in r.notebooks)
        rows.append([_lms_id(r.student, roster), roster.get(r.student, ""), points(r.shown_score), summary])
    return csv_text(rows)


def jsonl(results: list[StudentResult]) -> str:
    """One JSON object per line and student: scores per notebook, total, status."""
    lines = [json.dumps({"student": r.student, "total": r.score, "max_total": r.max_score, "status": r.status,
                         "notebooks": {nb.name: {"score": nb.score, "max_score": nb.max_score, "status": nb.status}
                                       for nb in r.notebooks}}, sort_keys=True)
             for r in sorted(results, key=lambda r: r.student)]
    return "\n".join(lines) + ("\n" if lines else "")
