"""The Gradescope autograder: its zip, its settings, and submissions run through an emulated /autograder tree
(the zip unpacked into a temporary root; ``setup.sh``'s installs replaced by this environment's Python, which
``KINEGRADE_PYTHON`` names) graded exactly as ``kinegrade grade`` grades the same student folder."""
from __future__ import annotations

import dataclasses
import json
import os
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import nbformat
import pytest
from helpers import (
    EXAMPLES_SEED,
    NOTEBOOKS,
    assert_gradescope_schema,
    class_copy,
    run_in_process,
    scaled,
    without_timing,
)
from hypothesis import given
from hypothesis import strategies as st

from grader.cache import grader_fingerprint
from grader.cli import main
from grader.course.registry import load_course
from grader.errors import UsageError
from grader.integrations.gradescope import NOT_STARTED, SETTINGS_FILE, AutograderSettings, student_id
from grader.layout import Layout
from grader.model.results import NotebookResult, StudentResult, points
from grader.model.status import Status
from grader.notebooks import normalized_text
from grader.reports.feedback import feedback_markdown
from grader.reports.gradescope import gradescope_json
from grader.reports.store import read_result
from grader.rubric import DEFAULT_RUBRICS, load_rubric

PERFECT = "ada_complete"


def _zip(tmp_path: Path, *args: str) -> Path:
    out = tmp_path / "autograder.zip"
    assert main(["gradescope-zip", "--out", str(out), *args]) == 0
    return out


def test_zip_holds_the_kit_the_whole_data_tree_the_settings_and_executable_scripts(tmp_path, monkeypatch, layout):
    monkeypatch.setenv("KINEGRADE_SECRET", "course-secret")
    out = _zip(tmp_path, "--jobs", "3", "--hidden-feedback", "input", "--sandbox", "bubblewrap")
    with zipfile.ZipFile(out) as archive:
        names = set(archive.namelist())
        assert {"setup.sh", "run_autograder", "pyproject.toml", "grader/cli.py", "grader/rubrics/01_rotations.toml",
                "solutions/03_forward_kinematics.ipynb", "assignments/data/ur5.json", "secret.txt",
                SETTINGS_FILE} <= names
        data = {f"assignments/data/{p.relative_to(layout.data).as_posix()}" for p in layout.data.rglob("*") if p.is_file()}
        assert "assignments/data/bvh/walk60.bvh" in data and data <= names
        assert archive.getinfo("run_autograder").external_attr >> 16 & 0o111
        assert archive.read("secret.txt") == b"course-secret"
        assert json.loads(archive.read(SETTINGS_FILE)) == {"sandbox": "bubblewrap", "jobs": 3, "hidden_feedback": "input"}
        assert b"KINEGRADE_SANDBOX" not in archive.read("run_autograder")  # nothing an instructor cannot set
        assert b"KINEGRADE_JOBS" not in archive.read("run_autograder")
    assert main(["gradescope-zip", "--out", str(tmp_path / "b.zip"), "--no-secret"]) == 0
    with zipfile.ZipFile(tmp_path / "b.zip") as archive:
        assert "secret.txt" not in archive.namelist()
        assert json.loads(archive.read(SETTINGS_FILE)) == {"sandbox": "bubblewrap", "jobs": 1, "hidden_feedback": None}


def test_the_unpacked_zip_is_the_kit_the_fingerprint_hashes(tmp_path, layout, course):
    """Everything that decides a grade (masters, every data file at any depth, code, rubrics) is in the zip:
    the kit unpacked from it has the fingerprint of the kit it was built from."""
    with zipfile.ZipFile(_zip(tmp_path, "--no-secret")) as archive:
        archive.extractall(tmp_path / "source")
    unpacked = Layout(tmp_path / "source")
    assert grader_fingerprint(unpacked, load_course(unpacked)) == grader_fingerprint(layout, course)


@pytest.mark.parametrize("args", [["--jobs", "0"], ["--hidden-feedback", "everything"], ["--sandbox", "maybe"]])
def test_bad_zip_settings_are_usage_errors(tmp_path, args, capsys):
    assert main(["gradescope-zip", "--out", str(tmp_path / "a.zip"), *args]) == 2
    assert not (tmp_path / "a.zip").exists()


@pytest.mark.parametrize(("text", "message"), [
    ("[1]", "not a JSON object"), ('{"sandbox": "nope"}', "sandbox 'nope'"), ('{"jobs": true}', "jobs True"),
    ('{"jobs": 2, "colour": "red"}', "unknown settings colour"), ("{", "Expecting"),
    ('{"hidden_feedback": "all"}', "hidden_feedback 'all'")])
def test_a_broken_settings_file_says_what_and_what_to_do(tmp_path, text, message):
    (tmp_path / SETTINGS_FILE).write_text(text)
    with pytest.raises(UsageError, match=message) as caught:
        AutograderSettings.read(tmp_path / SETTINGS_FILE)
    assert "build the zip again" in str(caught.value)
    assert AutograderSettings.read(tmp_path / "missing.json") == AutograderSettings()


@pytest.mark.parametrize(("metadata", "expected"), [
    (None, "submission"), ({"id": 7, "users": [{"email": "a@b.c", "sid": "2026 01/9"}]}, "2026_01_9"),
    ({"users": [{"sid": ".."}]}, "_.."), ({"users": [{"sid": "../x"}]}, "_.._x"), ([1, 2], "submission"),
    ({"users": "nobody", "id": 12}, "12"), ({"users": [None]}, "submission")])
def test_student_id_from_metadata_is_a_safe_folder_name(tmp_path, metadata, expected):
    if metadata is not None:
        (tmp_path / "submission_metadata.json").write_text(json.dumps(metadata))
    assert student_id(tmp_path) == expected


def test_every_note_of_a_notebook_is_in_its_gradescope_test_as_in_feedback_md():
    notes = ("helper.so: compiled code (an ELF file); not copied", "output over the limit of 64 KiB per cell was cut off")
    interrupted = {"cell": 3, "where": "code cell 2", "line": "", "ename": "CellTimeoutError",
                   "evalue": "code cell 2 ran past 30 s of CPU time and was interrupted (an endless loop?)"}
    raised = {"cell": 5, "where": "code cell 4", "line": "x = 1 / 0", "ename": "ZeroDivisionError",
              "evalue": "division by zero\x1b[2J"}
    forbidden = NotebookResult("01_rotations", Status.FORBIDDEN, 0.0, 100.0, "the notebook imports scipy, which the "
                               "course does not allow (only numpy and matplotlib, and your own .py files beside it)")
    ran = NotebookResult("02_quaternions", Status.GRADED, 50.0, 100.0, notes=notes, cell_errors=(interrupted, raised))
    result = StudentResult("s", (forbidden, ran), "seed", "bubblewrap", "hash", "v",
                           extra_notes=("02_quaternions (1).ipynb was graded as 02_quaternions.ipynb",
                                        "work.zip was unpacked into work/ (3 files) and graded from there"))
    data = gradescope_json(result)
    assert_gradescope_schema(data)
    tests = {t["name"]: t for t in data["tests"]}
    markdown = feedback_markdown(result)
    for text in notes:
        assert text in tests["02_quaternions"]["output"] and text in markdown.replace("\\", "")
    assert interrupted["evalue"] in tests["02_quaternions"]["output"]
    assert "Code cell 4 raised ZeroDivisionError: division by zero\\x1b[2J at `x = 1 / 0`" in tests["02_quaternions"]["output"]
    assert "\x1b" not in json.dumps(data["tests"])  # a terminal escape is shown, never sent
    assert forbidden.message in tests["01_rotations"]["output"] and tests["01_rotations"]["status"] == "failed"
    for note in result.extra_notes:  # the notes on the whole submission head the results, as feedback.md
        assert f"Note: {note}" in data["output"]
    assert "Graded by kinegrade v in the bubblewrap sandbox." in data["output"]


def _run_autograder(root: Path, extra_env: dict[str, str] | None = None, python: str = sys.executable
                    ) -> tuple[subprocess.CompletedProcess, dict]:
    script = root / "source" / "run_autograder"
    env = {**os.environ, "AUTOGRADER_ROOT": str(root), "KINEGRADE_PYTHON": python, **(extra_env or {})}
    env.pop("KINEGRADE_SECRET", None)  # only secret.txt, as on Gradescope
    env.pop("KINEGRADE_SANDBOX", None)
    done = subprocess.run([str(script)], env=env, capture_output=True, text=True, timeout=900)
    results = root / "results" / "results.json"
    return done, (json.loads(results.read_text()) if results.is_file() else {})


def _autograder(tmp_path: Path, zip_path: Path, submission: Path | None = None, sid: str = "s123") -> Path:
    root = tmp_path / "autograder"
    with zipfile.ZipFile(zip_path) as archive:
        archive.extractall(root / "source")
    (root / "source" / "run_autograder").chmod(0o755)
    if submission is not None:
        shutil.copytree(submission, root / "submission", symlinks=True)
    else:
        (root / "submission").mkdir()
    # no submission id: the same cases as `grade` (an id re-draws the random ones per attempt)
    (root / "submission_metadata.json").write_text(json.dumps({"users": [{"sid": sid, "email": "c@x"}]}))
    return root


#: bubblewrap as it fails where the container refuses new namespaces (its --help still works).
_REFUSING_BWRAP = """#!/bin/sh
if [ "$1" = "--help" ]; then echo "usage: bwrap [OPTIONS...] [--] COMMAND [ARGS...]"; echo "    --size BYTES"; exit 0; fi
echo "bwrap: No permissions to create new namespace, likely because the kernel does not allow \
non-privileged user namespaces. On e.g. debian this can be enabled with 'sysctl kernel.unprivileged_userns_clone=1'." >&2
exit 1
"""


@pytest.mark.slow
def test_a_sandbox_refusing_namespaces_gives_the_student_a_result_and_the_instructor_a_line(tmp_path, layout):
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    (bin_dir / "bwrap").write_text(_REFUSING_BWRAP)
    (bin_dir / "bwrap").chmod(0o755)
    root = _autograder(tmp_path, _zip(tmp_path, "--no-secret"), layout.examples / PERFECT)
    done, results = _run_autograder(root, {"PATH": f"{bin_dir}:{os.environ['PATH']}"})
    assert done.returncode == 1
    assert_gradescope_schema(results)
    assert results["score"] == 0 and results["output"] == f"{NOT_STARTED[0].upper()}{NOT_STARTED[1:]}."
    assert "No permissions to create new namespace" in results["extra_data"]["kinegrade_error"]
    lines = [line for line in done.stderr.splitlines() if "could not start" in line]
    assert len(lines) == 1 and "nothing was graded" in lines[0] and "docs/integrations.md" in lines[0], done.stderr
    assert "Traceback" not in done.stderr + done.stdout


@pytest.mark.slow
def test_a_grader_that_does_not_run_still_leaves_a_results_json(tmp_path):
    root = _autograder(tmp_path, _zip(tmp_path, "--no-secret"))
    done, results = _run_autograder(root, python="/bin/false")
    assert done.returncode == 1 and "the grader wrote no results.json" in done.stderr
    assert_gradescope_schema(results)
    assert results["score"] == 0 and "your instructor has been told" in results["output"]


def _with_helper(notebook: Path, target: Path) -> None:
    """``notebook`` with a first code cell importing the student's own module ``mymath`` (beside it)."""
    nb = nbformat.read(notebook, 4)
    nb.cells.insert(0, nbformat.v4.new_code_cell("import mymath\nassert mymath.TURN == 360"))
    target.write_text(normalized_text(nb))


#: What the student of the gradescope-run test uploads: a notebook that imports a helper module beside it, one
#: that a browser renamed, and 04, which reads the BVH clips of the course data. Not 03 nor 05 (whose IK solvers
#: took 26 s of that student's 59 s in kernels, twice): their runs are the same as theirs.
UPLOADED = ("01_rotations", "02_quaternions", "04_character_animation")


def _student_folder(layout, folder: Path) -> Path:
    """The perfect notebooks of :data:`UPLOADED` as a student uploads them: nested in a folder, one renamed by a
    browser, a helper module beside the one that imports it; notebook 04 reads the BVH clips of the course data."""
    upload = folder / "upload"
    upload.mkdir(parents=True)
    for name in UPLOADED:
        shutil.copyfile(layout.examples / PERFECT / f"{name}.ipynb", upload / f"{name}.ipynb")
    _with_helper(layout.examples / PERFECT / "01_rotations.ipynb", upload / "01_rotations.ipynb")
    (upload / "mymath.py").write_text("TURN = 360\n")
    (upload / "02_quaternions.ipynb").rename(upload / "02_quaternions (1).ipynb")
    return folder


@pytest.mark.slow
def test_gradescope_run_grades_a_submission_as_grade_does(tmp_path, layout, monkeypatch, sandbox_option):
    """The same student folder graded by `kinegrade grade` and through run_autograder: the same result, field
    by field but the wall-clock ones, full marks, and no cell error on either side (the BVH clips are there)."""
    student = _student_folder(layout, tmp_path / "class" / "s123")
    monkeypatch.setenv("KINEGRADE_SECRET", "gs-secret")
    assert main(["grade", str(tmp_path / "class"), "--out", str(tmp_path / "grades"), "--jobs", "2",
                 *sandbox_option]) == 0
    local = json.loads((tmp_path / "grades" / "s123" / "result.json").read_text())
    root = _autograder(tmp_path, _zip(tmp_path, "--jobs", "2", *sandbox_option), student)
    done, remote = _run_autograder(root)
    assert done.returncode == 0, done.stderr[-3000:]
    assert_gradescope_schema(remote)
    assert without_timing(remote) == without_timing(local)
    marks = sum(r.max_score + r.bonus_max for r in (load_rubric(DEFAULT_RUBRICS / f"{n}.toml") for n in UPLOADED))
    assert remote["score"] == marks and remote["extra_data"]["sandbox"] == sandbox_option[1]  # bonus too
    ran = {nb["name"]: nb for nb in remote["extra_data"]["kinegrade"]["notebooks"]}
    for name, nb in ran.items():
        assert nb["cell_errors"] == [] and nb["status"] == ("graded" if name in UPLOADED else "missing"), nb
    notes = remote["extra_data"]["kinegrade"]["extra_notes"]
    assert "upload/02_quaternions (1).ipynb was found in a subfolder and graded as 02_quaternions.ipynb" in notes
    assert len(notes) == len(UPLOADED) and all(f"Note: {note}" in remote["output"] for note in notes)  # one per subfolder find


def _quick(nb, rubric, *args):
    """``run_in_process`` with every cell stopped after 5 s of CPU time instead of the rubric's (eve's endless
    loop), whoever asks: ``grade`` and gradescope-run, compared below, grade alike under it."""
    return run_in_process(nb, dataclasses.replace(rubric, cell_timeout=5), *args)


#: The example class's notebooks the Gradescope class test grades: what each student's story needs (dan's invalid 01,
#: eve's loop in 01, gil's copied 02, fay's 04 late past the grace period), not 03 (fay's is late within the grace
#: period, which costs nothing) nor 05, whose IK solvers took 25 to 45 s of each complete student in this process as
#: in kernels: their uploads and results are as any other notebook's.
CLASS_NOTEBOOKS = ("01_rotations", "02_quaternions", "04_character_animation")


@pytest.mark.slow  # kernel-free, but a class graded twice in this process
def test_the_example_class_graded_on_gradescope_as_by_grade(tmp_path, layout, monkeypatch):
    """Every example student through gradescope-run (in this process, from the unpacked zip) gets the result
    `kinegrade grade` gave them, and every results.json fits Gradescope's schema. Both grade through the
    in-process runner: the subject is what gradescope-run makes of a student's upload (its folder, id, seed,
    settings, late days, missing and invalid notebooks, a stopped loop), not the kernel, whose run both share
    (gradescope-run's in kernels: the test above); each student's notebooks of :data:`CLASS_NOTEBOOKS`."""
    monkeypatch.setenv("KINEGRADE_SECRET", EXAMPLES_SEED)
    examples, graded = class_copy(layout.examples, tmp_path / "class", notebooks=CLASS_NOTEBOOKS), tmp_path / "grades"
    assert main(["grade", str(examples), "--out", str(graded), "--seed", EXAMPLES_SEED, "--jobs", "1",
                 "--sandbox", "none"], runner=_quick) == 0
    source = _autograder(tmp_path, _zip(tmp_path, "--jobs", "1", "--sandbox", "none")) / "source"
    for folder in sorted(p for p in examples.iterdir() if p.is_dir()):  # not roster.csv
        root = tmp_path / folder.name
        shutil.copytree(folder, root / "submission")
        (root / "submission_metadata.json").write_text(json.dumps({"users": [{"sid": folder.name}]}))
        assert main(["--root", str(source), "gradescope-run", "--autograder", str(root)], runner=_quick) == 0
        remote = json.loads((root / "results" / "results.json").read_text())
        assert_gradescope_schema(remote)
        local = without_timing(graded / folder.name / "result.json")
        if local["extra_data"]["kinegrade"].get("late"):  # Gradescope applies its own late policy: the raw total
            kept = read_result(graded / folder.name / "result.json")
            total = f"Total: {points(kept.raw_shown_score)} / {points(kept.max_score)}"
            late = f"After the course's late penalty: {points(kept.shown_score)} / {points(kept.max_score)}"
            assert local["score"] == kept.score and local["output"].startswith(f"{total}\n{late} "), local["output"]
            for doc in (local, remote):  # said only where the course's own late policy applied
                doc["output"] = "\n".join(line for line in doc["output"].split("\n")
                                           if not line.startswith("After the course's late penalty: "))
            if "late" in remote["extra_data"]["kinegrade"]:
                local["extra_data"]["kinegrade"]["late"] = remote["extra_data"]["kinegrade"]["late"]
            else:
                del local["extra_data"]["kinegrade"]["late"]
        assert without_timing(remote) == local, folder.name
    assert sorted(p.name for p in examples.iterdir() if p.is_dir()) == sorted(
        p.name for p in layout.examples.iterdir() if p.is_dir())
    late = json.loads((graded / "fay_late" / "result.json").read_text())["extra_data"]["kinegrade"]
    assert late.get("late"), "fay's late notebooks were left out"
    eve = json.loads((tmp_path / "eve_loops" / "results" / "results.json").read_text())
    assert "ran past 5 s of CPU time" in json.dumps(eve["tests"]), "eve's loop was not stopped as a kernel's is"


@pytest.mark.slow
def test_on_gradescope_every_note_reaches_the_notebooks_test(tmp_path, layout, sandbox_option, monkeypatch):
    """A forbidden import, a file left out, a zip left packed, a renamed notebook: each is said in the test of
    its notebook, or at the top of the results for the whole submission."""
    monkeypatch.setenv("KINEGRADE_SECRET", "gs-secret")
    upload = tmp_path / "upload"
    upload.mkdir()
    nb = nbformat.read(layout.examples / PERFECT / "01_rotations.ipynb", 4)
    nb.cells.insert(0, nbformat.v4.new_code_cell("import scipy"))
    (upload / "01_Rotations.ipynb").write_text(normalized_text(nb))
    shutil.copyfile(layout.examples / PERFECT / "02_quaternions.ipynb", upload / "02_quaternions.ipynb")
    (upload / "fast.so").write_bytes(b"\x7fELF\x02\x01\x01" + bytes(64))
    with zipfile.ZipFile(upload / "rest.zip", "w") as archive:
        for name in NOTEBOOKS[2:]:
            archive.write(layout.examples / PERFECT / f"{name}.ipynb", f"{name}.ipynb")
        archive.writestr("../../escape.py", "x = 1\n")
    root = _autograder(tmp_path, _zip(tmp_path, "--jobs", "2", *sandbox_option), upload)
    assert main(["--root", str(root / "source"), "gradescope-run", "--autograder", str(root)]) == 0
    results = json.loads((root / "results" / "results.json").read_text())
    assert_gradescope_schema(results)
    tests = {t["name"]: t["output"] for t in results["tests"]}
    assert "imports scipy" in tests["01_rotations"]
    assert "fast.so: compiled code" in tests["02_quaternions"]
    assert f"Note: rest.zip was unpacked into rest/ ({len(NOTEBOOKS[2:])} files) and graded from there" in results["output"]
    assert "Note: rest.zip: ../../escape.py was left out: a path outside the archive's folder" in results["output"]
    assert "Note: 01_Rotations.ipynb was graded as 01_rotations.ipynb" in results["output"]
    scores = results["extra_data"]["notebooks"]
    assert [scores[n]["score"] for n in NOTEBOOKS] == [0] + [100] * (len(NOTEBOOKS) - 1)
    assert not (tmp_path / "escape.py").exists() and not (root / "escape.py").exists()


def test_the_zips_hidden_feedback_applies_to_every_rubric_and_to_the_result_key(layout, course, sandbox):
    from grader.grade import GradingContext, GradingOptions

    plain = GradingContext(course, GradingOptions(layout, sandbox))
    shown = GradingContext(course, GradingOptions(layout, sandbox, hidden_feedback="input"))
    assert {r.hidden_feedback for r in shown.rubrics.values()} == {"input"}
    assert {r.hidden_feedback for r in plain.rubrics.values()} == {"label"}
    assert plain.key("h").diff(shown.key("h"))  # a result made in another mode is not kept


_HOSTILE = st.text(st.characters(codec="utf-8"), max_size=40) | st.sampled_from(
    ["\x1b[2J\x1b[H", "line\nFirst failing case: forged", "\u202eevil", "<script>x</script>", "`code` *b*"])


@scaled(80)
@given(_HOSTILE, _HOSTILE, _HOSTILE, _HOSTILE, st.sampled_from(list(Status)))
def test_results_json_fits_the_schema_and_carries_no_control_character_whatever_the_student_wrote(
        message, note, evalue, received, status):
    from grader.model.results import CaseResult, FunctionResult

    case = CaseResult("public one", True, False, f"raised ValueError: {evalue}", received=received, inputs=note,
                      traceback=evalue)
    hidden = CaseResult("hidden one", False, False, "the answer is wrong", label_message="the answer is wrong")
    fn = FunctionResult("quat_mul", 0.0, 10.0, (case, hidden), "quat_mul(q1, q2)")
    nb = NotebookResult("02_quaternions", status, 0.0, 10.0, message, (fn,), notes=(note,),
                        cell_errors=({"cell": 1, "where": note, "line": evalue, "ename": "E", "evalue": evalue},))
    data = gradescope_json(StudentResult("s", (nb,), "seed", "bubblewrap", "hash", "v", extra_notes=(note,)))
    assert_gradescope_schema(data)
    shown = [data["output"], *(t["output"] for t in data["tests"]), *(t["name"] for t in data["tests"])]
    for text in shown:
        assert not re.search("[\x00-\x09\x0b-\x1f\x7f-\x9f\u202a-\u202e\u2066-\u2069]", text), text
    # one line per note: a student's newline never starts a line of the grader's
    assert "\nFirst failing case: forged" not in "\n".join(shown).replace("First failing case: public one", "")
