"""Gradebooks as LMSs take them: Canvas and Moodle get one column per notebook, named as the LMS assignment
(course.toml or --column), scores after the late penalty, rows matched to the roster's LMS ids; who does not
match is listed on the terminal and in a report, and --strict writes nothing then. The layouts are checked
against the formats Canvas and Moodle document (tests/data/lms/, with SOURCES.md)."""
from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import pytest

from grader.cli import main
from grader.model.late import LateMark
from grader.model.results import FunctionResult, NotebookResult, StudentResult
from grader.model.status import Status
from grader.reports.roster import RosterRow, roster_csv
from grader.reports.store import Writer

DATA = Path(__file__).parent / "data" / "lms"
NB1, NB2 = "01_rotations", "02_quaternions"


def _result(student: str, first: float, second: float, late: tuple[LateMark, ...] = ()) -> StudentResult:
    notebooks = (NotebookResult(NB1, Status.GRADED, first, 100.0, functions=(
                     FunctionResult("rot_x", first / 2, 50.0), FunctionResult("rot_y", first / 2, 50.0))),
                 NotebookResult(NB2, Status.GRADED, second, 100.0, functions=(FunctionResult("quat_mul", second, 100.0),)))
    return StudentResult(student, notebooks, "s", "none", "h", "v", late=late)


LATE = LateMark(NB2, "2026-10-07 01:00:00", "2026-10-06 23:59:00", "2026-10-06 23:59:00", 3660.0, 10.0, 8.0,
                penalty=10.0)


@pytest.fixture
def results_dir(tmp_path) -> Path:
    out = tmp_path / "grades"
    writer = Writer(out)
    for result in (_result("1234", 95.0, 80.0, (LATE,)), _result("77", 40.0, 0.0), _result("stray", 10.0, 10.0)):
        writer.write_student(result)
    writer.close()
    return out


@pytest.fixture
def roster(tmp_path) -> Path:
    path = tmp_path / "roster.csv"
    path.write_text(roster_csv([RosterRow("1234", "Doe, Jane", NB1, lms_id="1234"),
                                RosterRow("77", "Ana Li", NB1, lms_id="77"),
                                RosterRow("999", "Gone Away", NB1, lms_id="999")]))
    return path


def _rows(text: str) -> list[list[str]]:
    return list(csv.reader(io.StringIO(text)))


def test_canvas_export_has_canvas_documented_layout(results_dir, roster, tmp_path, capsys):
    documented = _rows((DATA / "canvas_gradebook.csv").read_text())
    out = tmp_path / "canvas.csv"
    assert main(["export", str(results_dir), "--format", "canvas", "--roster", str(roster), "--out", str(out),
                 "--column", f"{NB1}={documented[0][5]}", "--column", f"{NB2}={documented[0][6]}"]) == 0
    rows = _rows(out.read_text())
    assert rows[0] == documented[0]  # identity columns, then the assignments as Canvas names them
    assert rows[1][0].strip() == documented[1][0].strip() == "Points Possible" and rows[1][1:5] == documented[1][1:5]
    assert all(len(row) == len(documented[0]) for row in rows)
    body = {row[1]: row for row in rows[2:]}
    assert sorted(body) == ["1234", "77"]  # matched by the roster's Canvas ids; "stray" is in no roster
    assert body["1234"][0] == "Doe, Jane" and body["1234"][5:] == ["95.00", "72.00"]  # late: 80 less 10%
    err = capsys.readouterr().err
    assert "1 graded student(s) not in the roster, left out of the file: stray" in err
    assert "1 student(s) in the roster with no result: 999" in err
    report = (tmp_path / "canvas.csv.report.txt").read_text()
    assert "stray" in report and "999" in report


def test_moodle_export_is_what_moodles_import_reads(results_dir, roster, tmp_path):
    documented = _rows((DATA / "moodle_grades.csv").read_text())
    out = tmp_path / "moodle.csv"
    assert main(["export", str(results_dir), "--format", "moodle", "--roster", str(roster), "--out", str(out),
                 "--column", f"{NB1}={documented[0][6]}", "--column", f"{NB2}=Assignment: Lab 2"]) == 0
    rows = _rows(out.read_text())
    header = rows[0]
    assert header[2] == documented[0][6] and len(set(header)) == len(header)
    assert all(len(row) == len(header) for row in rows)  # Moodle refuses a row of another length
    for row in rows[1:]:  # every grade cell a number (Moodle refuses others)
        assert all(float(row[i]) >= 0 for i in (2, 4))
    by_id = {row[0]: row for row in rows[1:]}
    assert sorted(by_id) == ["1234", "77"]
    assert by_id["1234"][4] == "72.00" and "-10% (-8.00 points)" in by_id["1234"][5]


def test_strict_refuses_to_write_when_anyone_does_not_match(results_dir, roster, tmp_path, capsys):
    out = tmp_path / "canvas.csv"
    assert main(["export", str(results_dir), "--format", "canvas", "--roster", str(roster), "--out", str(out),
                 "--strict"]) == 2
    assert not out.exists() and "--strict: nothing written" in capsys.readouterr().err
    assert main(["export", str(results_dir), "--format", "moodle", "--strict"]) == 2  # no roster at all
    assert "no --roster" in capsys.readouterr().err
    everyone = tmp_path / "everyone.csv"
    everyone.write_text(roster_csv([RosterRow(s, lms_id=f"u{s}") for s in ("1234", "77", "stray")]))
    assert main(["export", str(results_dir), "--format", "canvas", "--roster", str(everyone), "--out", str(out),
                 "--strict"]) == 0
    assert [row[1] for row in _rows(out.read_text())[2:]] == ["u1234", "u77", "ustray"]  # the LMS ids, not folders


def test_columns_come_from_course_toml_and_two_notebooks_never_share_one(results_dir, roster, tmp_path, capsys):
    kit = tmp_path / "kit"
    kit.mkdir()
    (kit / "course.toml").write_text(f'[lms.columns]\n{NB1} = "Lab 1 (1001)"\n')
    root = Path(__file__).resolve().parent.parent
    for name in ("solutions", "assignments"):
        (kit / name).symlink_to(root / name)
    assert main(["--root", str(kit), "export", str(results_dir), "--format", "canvas", "--roster", str(roster)]) == 0
    assert _rows(capsys.readouterr().out)[0][5:] == ["Lab 1 (1001)", NB2]
    assert main(["--root", str(kit), "export", str(results_dir), "--format", "canvas", "--column",
                 f"{NB2}=Lab 1 (1001)"]) == 2
    assert "two notebooks are exported as one LMS column" in capsys.readouterr().err


@pytest.mark.parametrize(("args", "message"), [
    (["--format", "canvas", "--per-function"], "--per-function is for --format csv or jsonl"),
    (["--format", "csv", "--strict"], "--strict is for --format canvas or moodle"),
    (["--format", "canvas", "--column", "09_x=A"], "expected NOTEBOOK=NAME with NOTEBOOK one of"),
    (["--format", "canvas", "--column", "no equals sign"], "expected NOTEBOOK=NAME"),
])
def test_wrong_export_options_are_usage_errors(results_dir, capsys, args, message):
    assert main(["export", str(results_dir), *args]) == 2
    assert message in capsys.readouterr().err


def test_per_function_gradebook(results_dir, capsys):
    assert main(["export", str(results_dir), "--format", "csv", "--per-function"]) == 0
    rows = list(csv.DictReader(io.StringIO(capsys.readouterr().out)))
    assert list(rows[0])[:4] == ["student", f"{NB1}:rot_x", f"{NB1}:rot_y", f"{NB2}:quat_mul"]
    jane = next(r for r in rows if r["student"] == "1234")
    assert (jane[f"{NB1}:rot_x"], jane[f"{NB2}:quat_mul"], jane["raw_total"], jane["late_deducted"], jane["total"]) == (
        "47.50", "80.00", "175.00", "8.00", "167.00")
    assert main(["export", str(results_dir), "--format", "jsonl", "--per-function"]) == 0
    first = json.loads(capsys.readouterr().out.splitlines()[0])
    assert first["notebooks"][NB1]["functions"]["rot_y"] == {"score": 47.5, "max_score": 50.0}
    assert first["final"] == 167.0 and first["total"] == 175.0


def test_the_kits_gradebook_as_csv(results_dir, capsys):
    assert main(["export", str(results_dir), "--format", "csv"]) == 0
    rows = {r["student"]: r for r in csv.DictReader(io.StringIO(capsys.readouterr().out))}
    assert (rows["1234"][NB2], rows["1234"][f"{NB2} raw"], rows["1234"]["total"], rows["1234"]["raw_total"]) == (
        "72.00", "80.00", "167.00", "175.00")
    assert rows["77"]["late"] == "" and rows["1234"]["late"].startswith(f"{NB2} submitted 2026-10-07 01:00:00, 1 h 1 min")
