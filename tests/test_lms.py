"""LMS bulk downloads in (Canvas, Moodle), gradebooks out (Canvas, Moodle CSV, JSON lines)."""
from __future__ import annotations

import csv
import io
import json
import zipfile

import pytest
from helpers import NOTEBOOKS

from grader.cli import main


@pytest.fixture
def notebook_bytes(layout):
    return (layout.examples / "ada_complete" / "02_quaternions.ipynb").read_bytes()


def make_zip(path, members, when=(2026, 10, 6, 8, 30, 0)):
    with zipfile.ZipFile(path, "w") as zf:
        for name, data in members.items():
            zf.writestr(zipfile.ZipInfo(name, date_time=when), data)
    return path


def test_collect_canvas_and_moodle(tmp_path, notebook_bytes, capsys):
    archive = make_zip(tmp_path / "bulk.zip", {
        "doejane_1234_5678_01_rotations.ipynb": b"old",
        "doejane_1234_5679_01_rotations-1.ipynb": b"newer",
        "doejane_LATE_1234_5680_02_quaternions.ipynb": notebook_bytes,
        "smithbob_2222_9999_notes.pdf": b"%PDF",
        "Ana Li_77_assignsubmission_file_/03_forward_kinematics.ipynb": b"ana",
        "Ana Li_77_assignsubmission_file_02_quaternions.ipynb": b"ana2",
        "../../etc/evil_3_4_01_rotations.ipynb": b"evil",
        "readme.txt": b"x",
    })
    out = tmp_path / "submissions"
    assert main(["collect", str(archive), "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert (out / "1234" / "01_rotations.ipynb").read_bytes() == b"newer"
    assert (out / "1234" / "02_quaternions.ipynb").read_bytes() == notebook_bytes
    assert (out / "77" / "03_forward_kinematics.ipynb").read_bytes() == b"ana"
    assert (out / "77" / "02_quaternions.ipynb").read_bytes() == b"ana2"
    # a path in the archive never decides where a file goes: "evil" lands as student 3, inside out/
    assert (out / "3" / "01_rotations.ipynb").read_bytes() == b"evil"
    assert not (tmp_path / "etc").exists()
    assert "notes.pdf is not a course notebook" in err and "readme.txt" in err and "an older version" in err
    rows = list(csv.DictReader((out / "roster.csv").open()))
    assert {r["student"]: r["name"] for r in rows} == {"1234": "doejane", "77": "Ana Li", "3": "evil"}
    # one row per student and notebook, with the archive's time and Canvas's LATE flag
    by = {(r["student"], r["notebook"]): r for r in rows}
    assert sorted(by) == [("1234", "01_rotations"), ("1234", "02_quaternions"), ("3", "01_rotations"),
                          ("77", "02_quaternions"), ("77", "03_forward_kinematics")]
    assert by[("1234", "02_quaternions")]["late"] == "yes" and by[("1234", "01_rotations")]["late"] == ""
    assert by[("1234", "02_quaternions")]["submitted"] == "2026-10-06 08:30:00"
    assert by[("1234", "01_rotations")]["source"] == "doejane_1234_5679_01_rotations-1.ipynb"
    assert {r["lms_id"] for r in rows} == {"1234", "77", "3"}


def test_collect_rejects_a_non_zip(tmp_path, capsys):
    (tmp_path / "x.zip").write_text("not a zip")
    assert main(["collect", str(tmp_path / "x.zip"), "--out", str(tmp_path / "s")]) == 2
    assert "not a readable zip" in capsys.readouterr().err


@pytest.mark.slow
def test_collected_class_grades_and_exports(tmp_path, notebook_bytes, capsys, sandbox_option):
    archive = make_zip(tmp_path / "bulk.zip", {"doejane_1234_5678_02_quaternions.ipynb": notebook_bytes,
                                               "Ana Li_77_assignsubmission_file_/02_quaternions.ipynb": b"{bad"})
    subs, out = tmp_path / "submissions", tmp_path / "grades"
    assert main(["collect", str(archive), "--out", str(subs)]) == 0
    assert main(["grade", str(subs), "--out", str(out), "--seed", "lms", *sandbox_option]) == 0
    capsys.readouterr()
    assert main(["export", str(out), "--format", "canvas", "--column", "02_quaternions=Unit 2 (22)", "--roster",
                 str(subs / "roster.csv")]) == 0
    rows = list(csv.reader(io.StringIO(capsys.readouterr().out)))
    columns = ["Unit 2 (22)" if n == "02_quaternions" else n for n in NOTEBOOKS]
    assert rows[0] == ["Student", "ID", "SIS User ID", "SIS Login ID", "Section", *columns]
    assert rows[1][0] == "Points Possible" and rows[1][5:] == ["100.00"] * len(NOTEBOOKS)
    # points as shown everywhere: two decimals
    scores = ["100.00" if n == "02_quaternions" else "0.00" for n in NOTEBOOKS]
    assert ["doejane", "1234", "", "", "", *scores] in rows
    assert ["Ana Li", "77", "", "", "", *["0.00"] * len(NOTEBOOKS)] in rows
    assert main(["export", str(out), "--format", "moodle", "--roster", str(subs / "roster.csv")]) == 0
    rows = list(csv.reader(io.StringIO(capsys.readouterr().out)))
    assert rows[0][:4] == ["Identifier", "Full name", "01_rotations", "01_rotations (Feedback)"]
    assert rows[1][:2] == ["1234", "doejane"] and rows[1][4:6] == ["100.00", "100.00/100.00 (graded)"]
    target = tmp_path / "grades.jsonl"
    assert main(["export", str(out), "--format", "jsonl", "--out", str(target)]) == 0
    lines = [json.loads(line) for line in target.read_text().splitlines()]
    assert [(x["student"], x["total"], x["status"]) for x in lines] == [("1234", 100, "missing"), ("77", 0, "missing")]
    assert lines[1]["notebooks"]["02_quaternions"]["status"] == "invalid"


def test_a_roster_name_that_looks_like_a_formula_comes_back_as_it_was(tmp_path):
    from grader.reports.document import csv_text
    from grader.reports.roster import read_roster

    (tmp_path / "roster.csv").write_text(csv_text([["student", "name"], ["-u1", "=Ada Lovelace"], ["u2", "Ben"]]))
    assert read_roster(tmp_path / "roster.csv").names() == {"-u1": "=Ada Lovelace", "u2": "Ben"}
