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
from collections.abc import Mapping
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path, PurePosixPath

from ..archive import ArchiveLimits, Budget, member_problem, read_member
from ..errors import UsageError
from ..model.results import NotebookResult, StudentResult, points
from ..reports.document import Exact, csv_text
from ..reports.late import late_summary
from ..reports.roster import ROSTER_FILE, Roster, RosterRow, roster_csv

__all__ = ["Placed", "Unplaced", "collect", "Matching", "match_roster", "columns_of", "canvas_csv", "moodle_csv",
           "per_function_csv", "matching_report", "jsonl"]

_CANVAS = re.compile(r"^(?P<name>[^_/]+?)_(?P<late>LATE_)?(?P<id>\d+)_(?P<sub>\d+)_(?P<file>.+)$")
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
    #: When the archive says the file was written (Canvas and Moodle give it the submission time), in the
    #: LMS's local time: a zip holds no time zone.
    submitted: datetime | None = None
    #: The LMS marked the file late (Canvas's ``_LATE_`` in the name).
    late: bool = False


@dataclass(frozen=True)
class Unplaced:
    source: str
    reason: str


def _identify(member: str) -> tuple[str, str, str, bool] | None:
    """(student id, student name, file name, marked late) from an archive member's path."""
    path = PurePosixPath(member)
    parts = [p for p in path.parts if p not in ("", ".")]
    for index in range(len(parts)):  # a Moodle folder anywhere in the path
        match = _MOODLE.match("/".join(parts[index:]))
        if match and match["file"]:
            return match["id"], match["name"], PurePosixPath(match["file"]).name, False
    match = _CANVAS.match(parts[-1])
    if match:
        return match["id"], match["name"], match["file"], bool(match["late"])
    if len(parts) >= 2:
        return parts[-2], parts[-2], parts[-1], False
    return None


def _member_time(info: zipfile.ZipInfo) -> datetime | None:
    """The member's time as the archive holds it (none for the zip format's empty date, 1980-01-01 00:00)."""
    try:
        when = datetime(*info.date_time)
    except ValueError:
        return None
    return None if when == datetime(1980, 1, 1) else when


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
    chosen: dict[tuple[str, str], tuple[int, zipfile.ZipInfo, str, bool]] = {}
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
            student, name, filename, late = who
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
                chosen[key] = (notebook[1], info, name, late)
            else:
                unplaced.append(Unplaced(info.filename, "an older version; the latest was kept"))
        placed = []
        for (student, stem), (_, info, name, late) in sorted(chosen.items()):
            try:
                data = read_member(zf, info, MAX_MEMBER_BYTES)
            except ValueError as exc:
                unplaced.append(Unplaced(info.filename, str(exc)))
                continue
            folder = out / student
            folder.mkdir(parents=True, exist_ok=True)
            (folder / f"{stem}.ipynb").write_bytes(data)
            placed.append(Placed(student, name, stem, info.filename, _member_time(info), late))
    rows = [RosterRow(p.student, p.name, p.notebook, p.source, p.submitted, p.late, p.student) for p in placed]
    (out / ROSTER_FILE).write_text(roster_csv(rows), encoding="utf-8")
    return placed, unplaced


@dataclass(frozen=True)
class Matching:
    """Graded students against the roster: their LMS ids, who has no row (``unmatched``: an import would match
    nobody, so they are left out of the file) and who is in the roster with no result (``missing``)."""

    ids: dict[str, str]
    unmatched: tuple[str, ...] = ()
    missing: tuple[str, ...] = ()
    #: No roster was given: every student's id is the folder name (right when ``collect`` made the folders).
    no_roster: bool = False


def match_roster(results: list[StudentResult], roster: Roster) -> Matching:
    """Each graded student's LMS id from ``roster`` (without one: the folder name, flagged)."""
    graded = sorted(r.student for r in results)
    if not roster.rows:
        return Matching({s: s for s in graded}, no_roster=True)
    ids = roster.lms_ids()
    return Matching({s: ids[s] for s in graded if s in ids}, tuple(s for s in graded if s not in ids),
                    tuple(s for s in sorted(ids) if s not in set(graded)))


def columns_of(notebooks: list[str], mapping: Mapping[str, str]) -> dict[str, str]:
    """notebook -> the LMS column it is exported as: the course's mapping, else the notebook's name. Two
    notebooks on one column would overwrite each other: refused."""
    named = {n: mapping.get(n, n) for n in notebooks}
    twice = sorted({c for c in named.values() if list(named.values()).count(c) > 1})
    if twice:
        raise UsageError(f"two notebooks are exported as one LMS column ({', '.join(twice)}); give each its own "
                         f"name in course.toml's [lms.columns] or with --column")
    return named


def _id_cell(matching: Matching, student: str) -> str | Exact:
    """The id cell: a roster's LMS id exactly, for the import to match it; a folder name (no roster) guarded
    like every other cell of the kit's CSV files (``=1+2`` must not reach a spreadsheet as a formula)."""
    return matching.ids[student] if matching.no_roster else Exact(matching.ids[student])


def _late_note(result: StudentResult, notebook: str) -> str:
    return "; ".join(late_summary(m) for m in result.late if m.notebook == notebook)


def canvas_csv(results: list[StudentResult], columns: Mapping[str, str], matching: Matching,
               names: Mapping[str, str]) -> str:
    """Canvas's gradebook import: Student, ID, SIS User ID, SIS Login ID, Section, then one column per
    notebook (``columns``: notebook -> the Canvas assignment's column, "Name (assignment id)" as Canvas's own
    export writes it), with a 'Points Possible' row; scores after the late penalty. ID is the Canvas user id
    (``matching``); students the roster does not know are left out."""
    notebooks = list(columns)
    rows: list[list[str | Exact]] = [["Student", "ID", "SIS User ID", "SIS Login ID", "Section",
                                      *(columns[n] for n in notebooks)]]
    kept = sorted((r for r in results if r.student in matching.ids), key=lambda r: r.student)
    if results:
        most = {n: m for r in results for n, m in r.max_scores().items()}
        rows.append(["Points Possible", "", "", "", "", *(points(most[n]) for n in notebooks)])
    for r in kept:
        scores = {nb.name: points(r.final(nb)) for nb in r.notebooks}
        rows.append([names.get(r.student, r.student), _id_cell(matching, r.student), "", "", "",
                     *(scores.get(n, "") for n in notebooks)])
    return csv_text(rows)


def moodle_csv(results: list[StudentResult], columns: Mapping[str, str], matching: Matching,
               names: Mapping[str, str]) -> str:
    """Moodle's grade import (CSV): Identifier (map it to the user field its ids are: the participant id of
    Moodle's download is the user id, "userid"), Full name, then per notebook its grade after the late
    penalty (``columns``: notebook -> the grade item's column) and "<column> (Feedback)": the status, the
    points and what the late policy took (Moodle imports feedback and grades of an item together)."""
    notebooks = list(columns)
    header: list[str | Exact] = ["Identifier", "Full name"]
    for n in notebooks:
        header += [columns[n], f"{columns[n]} (Feedback)"]
    rows = [header]
    for r in sorted((r for r in results if r.student in matching.ids), key=lambda r: r.student):
        by_name = {nb.name: nb for nb in r.notebooks}
        row: list[str | Exact] = [_id_cell(matching, r.student), names.get(r.student, "")]
        for n in notebooks:
            nb = by_name.get(n)
            if nb is None:
                row += ["", ""]
                continue
            late = _late_note(r, n)
            row += [points(r.final(nb)), f"{points(nb.score)}/{points(nb.max_score)} ({nb.status})"
                    + (f"; {late}" if late else "")]
        rows.append(row)
    return csv_text(rows)


def per_function_csv(results: list[StudentResult]) -> str:
    """One row per student, one column per graded function (``notebook:function``, raw points), then the raw
    total, what the late policy took, the total, the most and the status."""
    functions = list(dict.fromkeys(f"{nb.name}:{fn.name}" for r in sorted(results, key=lambda r: r.student)
                                   for nb in r.notebooks for fn in nb.functions))
    rows: list[list[str | Exact]] = [["student", *functions, "raw_total", "late_deducted", "total", "max_total",
                                      "status"]]
    for r in sorted(results, key=lambda r: r.student):
        got = {f"{nb.name}:{fn.name}": points(fn.score) for nb in r.notebooks for fn in nb.functions}
        rows.append([r.student, *(got.get(f, "") for f in functions), points(r.raw_shown_score),
                     points(r.raw_shown_score - r.shown_score), points(r.shown_score), points(r.max_score), r.status])
    return csv_text(rows)


def matching_report(matching: Matching, what: str) -> list[str]:
    """Lines that say who an LMS import will not match (empty when everyone matches)."""
    lines = []
    if matching.no_roster:
        lines.append(f"{what}: no --roster: the ID column holds the folder names, which an LMS import matches only "
                     f"when they are its user ids (as `kinegrade collect` names them)")
    if matching.unmatched:
        lines.append(f"{what}: {len(matching.unmatched)} graded student(s) not in the roster, left out of the file: "
                     f"{', '.join(matching.unmatched)}")
    if matching.missing:
        lines.append(f"{what}: {len(matching.missing)} student(s) in the roster with no result: "
                     f"{', '.join(matching.missing)}")
    return lines


def jsonl(results: list[StudentResult], *, per_function: bool = False) -> str:
    """One JSON object per line and student: scores per notebook (raw, and after the late penalty), total,
    status; with ``per_function``, each function's points too."""
    def notebook(r: StudentResult, nb: NotebookResult) -> dict:
        data = {"score": nb.score, "final": r.final(nb), "max_score": nb.max_score, "status": nb.status}
        if per_function:
            data["functions"] = {fn.name: {"score": fn.score, "max_score": fn.max_score} for fn in nb.functions}
        return data

    lines = [json.dumps({"student": r.student, "total": r.score, "final": r.shown_score, "max_total": r.max_score,
                         "status": r.status, "late": [m.to_json() for m in r.late],
                         "notebooks": {nb.name: notebook(r, nb) for nb in r.notebooks}}, sort_keys=True)
             for r in sorted(results, key=lambda r: r.student)]
    return "\n".join(lines) + ("\n" if lines else "")
