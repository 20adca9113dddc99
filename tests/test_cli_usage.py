"""Every subcommand with bad arguments: one line, exit 2, no traceback, nothing done. Help that says
what each command does and every option's default. The output folder is never a student; shards for
any class size, merged only when complete."""
from __future__ import annotations

import argparse
import csv
import json
import shutil
import subprocess
import sys

import pytest
from helpers import class_copy, rendered_text, run_in_process

from grader.cli import EXIT_STATUSES, _parser, main


@pytest.fixture(scope="module")
def places(tmp_path_factory, layout):
    """Files and folders the bad invocations point at."""
    root = tmp_path_factory.mktemp("usage")
    (root / "a_file.txt").write_text("not a folder")
    (root / "my_rotations.ipynb").write_text("{}")  # a file, not named as a course notebook
    (root / "folder").mkdir()
    shutil.copyfile(layout.assignment("01_rotations"), root / "folder" / "01_rotations.ipynb")  # no data/ beside it
    (root / "empty").mkdir()
    (root / "not_a_zip.zip").write_text("no")
    broken = root / "broken_rubrics"
    shutil.copytree(layout.root / "grader" / "rubrics", broken)
    (broken / "02_quaternions.toml").write_text("notebook = [")
    return root


BAD = [
    # (argv with {root} and {examples} filled in, what the one line says)
    (["grade", "{root}/missing"], "does not exist"),
    (["grade", "{examples}", "--jobs", "0"], "--jobs: must be at least 1"),
    (["grade", "{examples}", "--jobs", "two"], "--jobs: expected a whole number"),
    (["grade", "{examples}", "--timeout", "0"], "--timeout: must be more than 0 seconds"),
    (["grade", "{examples}", "--timeout", "-3"], "--timeout: must be more than 0 seconds"),
    (["grade", "{examples}", "--timeout", "soon"], "--timeout: expected a number of seconds"),
    (["grade", "{examples}", "--out", "{root}/a_file.txt"], "is a file"),
    (["grade", "{examples}", "--rubrics", "{root}/missing"], "--rubrics"),
    (["grade", "{examples}", "--rubrics", "{root}/broken_rubrics"], "02_quaternions.toml is not valid TOML"),
    (["grade", "{examples}", "--shard", "4/4"], "--shard 4/4"),
    (["grade", "{examples}", "--sandbox", "maybe"], "invalid choice"),
    (["grade", "{examples}", "--frobnicate"], "unrecognized arguments"),
    (["grade", "{root}/a_file.txt"], "is not one of the course notebooks"),
    (["grade", "{root}/empty"], "no submissions found"),
    (["merge", "--out", "{root}/m"], "the following arguments are required: sources"),
    (["merge", "{root}/missing", "--out", "{root}/m"], "is not a folder of grading results"),
    (["merge", "{root}/folder", "--out", "{root}/a_file.txt"], "is a file"),
    (["merge", "{root}/empty", "--out", "{root}/m"], "no results in"),
    (["check", "README.md"], "is not a course notebook"),
    (["check", "{root}/my_rotations.ipynb"], "did you mean 01_rotations.ipynb"),
    (["check", "{root}/01_rotations.ipynb"], "01_rotations.ipynb: no such file"),
    (["check", "{root}/nothere.ipynb"], "nothere.ipynb: no such file"),
    # a student's install (no kit checkout: --root at an empty folder) with a notebook but no data/ beside it
    (["--root", "{root}/empty", "check", "{root}/folder/01_rotations.ipynb"],
     "copy the data/ folder of the assignments next to your notebooks"),
    (["check", "{examples}/ada_complete/01_rotations.ipynb", "--timeout", "0"], "--timeout: must be more than 0"),
    (["release", "--frobnicate"], "unrecognized arguments"),
    (["collect", "{root}/missing.zip", "--out", "{root}/subs"], "does not exist"),
    (["collect", "{root}/not_a_zip.zip", "--out", "{root}/subs"], "not a readable zip"),
    (["collect", "{root}/not_a_zip.zip", "--out", "{root}/a_file.txt"], "is a file"),
    (["export", "{root}/missing", "--format", "canvas"], "is not a folder of grading results"),
    (["export", "{root}/empty", "--format", "xlsx"], "invalid choice"),
    (["export", "{root}/empty", "--format", "csv", "--strict"], "--strict is for --format canvas or moodle"),
    (["export", "{root}/empty", "--format", "canvas", "--out", "{root}/folder"], "is a folder"),
    (["export", "{root}/empty", "--format", "canvas", "--roster", "{root}/missing.csv"], "--roster"),
    (["export", "{root}/empty", "--format", "jsonl"], "no results in"),
    (["gradescope-zip", "--out", "{root}/folder"], "is a folder"),
    (["gradescope-run", "--autograder", "{root}/missing"], "is --autograder Gradescope's"),
    (["report", "{root}/missing"], "is not a folder of grading results"),
    (["report", "{root}/empty"], "no results in"),
    (["export-robot", "no_such_robot"], "known robots: "),
    (["audit", "--sample", "-1"], "--sample: must be 0 (all) or more"),
    (["audit", "--function", "no_such_function"], "not a graded function"),
    (["audit", "--out", "{root}/folder"], "is a folder"),
    (["export-robot", "ur5", "--out", "{root}/folder"], "is a folder"),
    (["--root", "{root}/missing", "check", "x.ipynb"], "--root"),
    (["frobnicate"], "invalid choice"),
]


@pytest.mark.parametrize("argv,says", BAD, ids=[" ".join(a) for a, _ in BAD])
def test_bad_arguments_get_one_line_and_exit_2(argv, says, places, layout, capsys, monkeypatch):
    monkeypatch.chdir(layout.root)
    argv = [a.format(root=places, examples=layout.examples) for a in argv]
    assert main(argv) == 2
    captured = capsys.readouterr()
    lines = [line for line in captured.err.splitlines() if line.strip()]
    assert "Traceback" not in captured.err + captured.out
    assert says in captured.err, captured.err
    assert len(lines) == 1, lines  # one line, and nothing was started before it (no warnings, no progress)
    assert not (places / "m").exists() and not (places / "subs").exists()


def test_a_bad_argument_in_a_real_process_prints_no_traceback(places):
    done = subprocess.run([sys.executable, "-m", "grader", "grade", str(places / "missing"), "--timeout", "x"],
                          capture_output=True, text=True)
    assert done.returncode == 2 and "Traceback" not in done.stderr and done.stderr.count("\n") == 1


def test_export_makes_the_folders_of_its_out_file(tmp_path, make_student, capsys):
    out = tmp_path / "grades"
    folder = make_student("ada", notebooks=("02_quaternions",))
    assert main(["grade", str(folder), "--out", str(out), "--seed", "x", "--sandbox", "none", "--jobs", "1"],
                runner=run_in_process) == 0
    target = tmp_path / "exports" / "term1" / "canvas.csv"
    assert main(["export", str(out), "--format", "canvas", "--out", str(target)]) == 0
    assert next(csv.reader(target.open()))[:2] == ["Student", "ID"]
    assert not list(tmp_path.glob(".*.staging")), "an empty staging folder was left beside the output"


def subcommands() -> dict[str, argparse.ArgumentParser]:
    action = next(a for a in _parser()._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


@pytest.mark.parametrize("name", sorted(subcommands()))
def test_help_starts_with_a_sentence_and_says_every_default(name, capsys):
    assert main([name, "--help"]) == 0
    text = capsys.readouterr().out
    description = text.split("\n\n")[1]
    assert description[0].isupper() and "." in description, description
    parser = subcommands()[name]
    for action in parser._actions:
        if isinstance(action, argparse._HelpAction):
            continue
        assert action.help, f"{name} {action.dest} has no help"
        if action.option_strings:
            rendered = parser._get_formatter()._get_help_string(action)
            assert "(default" in rendered or "(required)" in rendered, (name, action.dest, rendered)


def test_readme_lists_every_subcommand_option_and_exit_status(layout):
    readme = (layout.root / "README.md").read_text()
    for name in subcommands():
        assert f"kinegrade {name}" in readme, name
    assert "--root" in readme and "--allow-partial" in readme and "--strict" in readme
    for status in EXIT_STATUSES:
        assert f"`{status}`" in readme.split("Exit status")[1][:1500], status


@pytest.mark.slow
def test_grading_dot_twice_never_grades_the_output_folder(tmp_path, make_student, monkeypatch, capsys):
    subs = tmp_path / "submissions"
    for student in ("ada", "ben"):
        make_student(student, source="ada_complete" if student == "ada" else "ben_untouched",
                     notebooks=("02_quaternions",), root=subs)
    monkeypatch.chdir(subs)
    args = ["grade", ".", "--out", "grades", "--seed", "dot", "--sandbox", "none", "--jobs", "1"]
    assert main(args, runner=run_in_process) == 0
    assert main(args, runner=run_in_process) == 0
    assert "0 graded, 2 unchanged" in capsys.readouterr().out
    rows = list(csv.DictReader((subs / "grades" / "gradebook.csv").open()))
    assert [r["student"] for r in rows] == ["ada", "ben"]
    assert sorted(p.name for p in subs.iterdir()) == ["ada", "ben", "grades"]  # no staging folder left


@pytest.mark.slow
def test_stray_names_and_nested_folders_are_found_and_said(tmp_path, layout, capsys):
    subs = tmp_path / "submissions"
    source = layout.examples / "ada_complete" / "02_quaternions.ipynb"
    (subs / "mia").mkdir(parents=True)
    shutil.copyfile(source, subs / "mia" / "02_Quaternions (1).ipynb")
    shutil.copyfile(source, subs / "mia" / "quaternions.ipynb")
    (subs / "nina" / "assignments").mkdir(parents=True)
    shutil.copyfile(source, subs / "nina" / "assignments" / "02_quaternions.ipynb")
    out = tmp_path / "grades"
    assert main(["grade", str(subs), "--out", str(out), "--seed", "x", "--sandbox", "none", "--jobs", "1"],
                runner=run_in_process) == 0
    terminal = capsys.readouterr().out
    for student in ("mia", "nina"):
        data = json.loads((out / student / "result.json").read_text())
        assert data["extra_data"]["notebooks"]["02_quaternions"]["score"] == 100, student
    assert "mia: 02_Quaternions (1).ipynb was graded as 02_quaternions.ipynb" in terminal
    assert "mia: quaternions.ipynb is not part of the course and was not graded (did you mean 02_quaternions.ipynb?" in terminal
    assert "nina: assignments/02_quaternions.ipynb was found in a subfolder and graded as 02_quaternions.ipynb" in terminal
    assert "02_Quaternions (1).ipynb was graded as 02_quaternions.ipynb" in rendered_text(out / "mia" / "feedback.md")


@pytest.mark.slow
def test_the_shipped_workflow_layout_seven_students_four_shards(tmp_path, layout, capsys):
    """What .github/workflows/grade-class.yml runs with its default input: examples/submissions in 4
    shards (one of them empty), then the merge of grades-0..3. Shards and merge are the subject: the notebooks
    run in this process (test_scheduling grades in workers), and every student hands in only their notebook 02
    (``helpers.class_copy``; each of the seven submitted one): the shards split the seven students by name whatever
    they submitted, and the other notebooks (eve's endless loop in 01, 05's solvers) would only add CPU time."""
    common = ["--seed", "workflow", "--jobs", "1", "--sandbox", "none"]
    submissions = class_copy(layout.examples, tmp_path / "submissions", notebooks=("02_quaternions",))
    for k in range(4):
        assert main(["grade", str(submissions), "--shard", f"{k}/4", "--out", str(tmp_path / f"grades-{k}"),
                     *common], runner=run_in_process) == 0
        label = json.loads((tmp_path / f"grades-{k}" / "shard.json").read_text())
        assert label["shard"] == f"{k}/4"
    assert json.loads((tmp_path / "grades-1" / "shard.json").read_text())["students"] == []  # the empty shard
    shards = [str(tmp_path / f"grades-{k}") for k in range(4)]
    capsys.readouterr()
    assert main(["merge", *shards[:3], "--out", str(tmp_path / "partial")]) == 2
    assert "1 shard of 4 missing (3/4)" in capsys.readouterr().err
    assert main(["merge", *shards[:3], "--out", str(tmp_path / "partial"), "--allow-partial"]) == 0
    assert main(["merge", *shards, "--out", str(tmp_path / "grades")]) == 0
    rows = list(csv.DictReader((tmp_path / "grades" / "gradebook.csv").open()))
    assert [r["student"] for r in rows] == sorted(p.name for p in layout.examples.iterdir() if p.is_dir())
    assert "7 students from 4 folders merged" in capsys.readouterr().out
    assert "7 students." in (tmp_path / "grades" / "class_report.md").read_text()


def test_exit_statuses_are_documented_in_help(capsys):
    assert main(["--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert all(f"{k} = " in text for k in EXIT_STATUSES)
