"""Shards: a deterministic split of the class, merged back into exactly one unsharded run; --jobs
does not change results."""
from __future__ import annotations

import shutil
import subprocess
import sys

import pytest
from helpers import IN_PROCESS_ARGS, class_copy, run_in_process, without_timing

from grader.batch import SHARD_FILE, ShardLabel, parse_shard, shard_of
from grader.cli import main
from grader.errors import UsageError
from grader.model.key import KeyOptions
from grader.model.results import NotebookResult, StudentResult
from grader.model.status import Status
from grader.reports.store import Writer


def test_shard_of_splits_everyone_exactly_once():
    students = [f"s{i:03d}" for i in range(200)]
    for n in (1, 2, 3, 8):
        shards = [[s for s in students if shard_of(s, n) == k] for k in range(n)]
        assert sorted(s for shard in shards for s in shard) == students
        assert all(len(shard) > 200 / n / 2 for shard in shards)  # roughly balanced


# The first 12 hex digits of each id's SHA-256, modulo N, worked out with coreutils' sha256sum
# (e.g. `printf ada | sha256sum` starts fdee430d40bd): a shard never depends on the kit's version.
KNOWN_SHARDS = [("ada", 4, 1), ("ada", 3, 2), ("ada", 7, 1), ("ben_untouched", 4, 0), ("ben_untouched", 7, 2),
                ("carla_buggy", 4, 3), ("carla_buggy", 3, 0), ("s042", 4, 3), ("s042", 7, 0)]


@pytest.mark.parametrize("student,n,expected", KNOWN_SHARDS)
def test_shard_of_is_the_ids_sha256(student, n, expected):
    assert shard_of(student, n) == expected


@pytest.mark.slow  # two interpreters importing the kit
def test_shard_of_is_the_same_in_every_process():
    """Python's own hash() of a string changes per process; the shard must not."""
    students = [f"student-{i}" for i in range(40)]
    code = f"from grader.batch import shard_of; print([shard_of(s, 5) for s in {students!r}])"
    seen = {subprocess.run([sys.executable, "-c", code], env={"PYTHONHASHSEED": seed}, capture_output=True,
                           text=True, check=True).stdout for seed in ("1", "2")}
    assert seen == {f"{[shard_of(s, 5) for s in students]}\n"}


@pytest.mark.parametrize("text,env,expected", [
    ("2/4", {}, (2, 4)), ("auto/4", {"JOB_COMPLETION_INDEX": "3"}, (3, 4)),
    ("auto/3", {"SLURM_ARRAY_TASK_ID": "5", "SLURM_ARRAY_TASK_MIN": "4"}, (1, 3)),
    ("auto/2", {"KINEGRADE_SHARD_INDEX": "0", "JOB_COMPLETION_INDEX": "1"}, (0, 2)),
])
def test_parse_shard(text, env, expected):
    assert parse_shard(text, env) == expected


@pytest.mark.parametrize("text,env", [("4/4", {}), ("x/2", {}), ("1/0", {}), ("auto/2", {}), ("1", {})])
def test_parse_shard_errors(text, env):
    with pytest.raises(UsageError, match="--shard"):
        parse_shard(text, env)


@pytest.mark.slow
def test_shards_graded_one_at_a_time_merge_into_the_unsharded_run(tmp_path, layout):
    """Three shards merged: the same files as the unsharded run of the same class, all graded in process
    (sharding is the subject; test_scheduling shows that parallelism changes no result either). The class is
    every example student with notebooks 01 and 02 only (``helpers.class_copy``): shards split students, and
    the seven of them split into three non-empty shards; which notebooks each submitted changes nothing of the
    split or the merge, and 05's solvers and eve's later loop would only add minutes."""
    submissions = class_copy(layout.examples, tmp_path / "submissions")
    whole = tmp_path / "whole"
    assert main(["grade", str(submissions), "--out", str(whole), *IN_PROCESS_ARGS], runner=run_in_process) == 0
    shards = [tmp_path / f"shard{k}" for k in range(3)]
    for k, out in enumerate(shards):
        assert main(["grade", str(submissions), "--out", str(out), "--shard", f"{k}/3", *IN_PROCESS_ARGS],
                    runner=run_in_process) == 0
        assert list(out.glob("*/result.json")), f"shard {k} graded no one: the split is not real"
    merged = tmp_path / "merged"
    assert main(["merge", *map(str, shards), "--out", str(merged)]) == 0
    assert len(list(whole.glob("*/result.json"))) == len([p for p in layout.examples.iterdir() if p.is_dir()])
    students = sorted(p.parent.name for p in whole.glob("*/result.json"))
    assert sorted(p.parent.name for p in merged.glob("*/result.json")) == students
    for name in ("gradebook.csv", "class_report.md"):
        assert (merged / name).read_text() == (whole / name).read_text(), name
    for student in students:
        assert without_timing(merged / student / "result.json") == without_timing(whole / student / "result.json")
        for name in ("feedback.md", "feedback.html"):
            assert (merged / student / name).read_text() == (whole / student / name).read_text(), (student, name)


@pytest.mark.slow
def test_merge_refuses_overlap_and_mixed_seeds(tmp_path, layout, graded_examples_in_process, copy_of, capsys):
    graded = graded_examples_in_process
    assert main(["merge", str(graded), str(copy_of(graded)), "--out", str(tmp_path / "m")]) == 2
    assert "ada_complete is in both" in capsys.readouterr().err
    ada = tmp_path / "ada"
    shutil.copytree(graded / "ada_complete", ada / "ada_complete")
    other = tmp_path / "other"
    assert main(["grade", str(layout.examples / "ben_untouched" / "02_quaternions.ipynb"), "--out", str(other),
                 "--seed", "another-seed", "--sandbox", "none"], runner=run_in_process) == 0
    assert main(["merge", str(ada), str(other), "--out", str(tmp_path / "m")]) == 2
    assert "different seeds" in capsys.readouterr().err
    assert not (tmp_path / "m").exists()


@pytest.mark.slow
def test_more_shards_than_students_merge_with_their_empty_shards(tmp_path, layout, graded_examples_in_process):
    """One student in four shards: the three empty shards' folders merge like the others."""
    shards = [tmp_path / f"shard{k}" for k in range(4)]
    for k, out in enumerate(shards):
        assert main(["grade", str(layout.examples / "dan_invalid"), "--out", str(out), "--shard", f"{k}/4",
                     *IN_PROCESS_ARGS], runner=run_in_process) == 0
    assert sum(not list(out.glob("*/result.json")) for out in shards) == 3
    merged = tmp_path / "merged"
    assert main(["merge", *map(str, shards), "--out", str(merged)]) == 0
    assert [p.parent.name for p in merged.glob("*/result.json")] == ["dan_invalid"]
    assert without_timing(merged / "dan_invalid" / "result.json") == without_timing(
        graded_examples_in_process / "dan_invalid" / "result.json")


def test_merge_of_only_empty_shards_is_refused(tmp_path, capsys):
    for name in ("a", "b"):
        (tmp_path / name).mkdir()
        (tmp_path / name / "gradebook.csv").write_text("student,total,max_total,status\n")
    assert main(["merge", str(tmp_path / "a"), str(tmp_path / "b"), "--out", str(tmp_path / "m")]) == 2
    assert "every shard is empty" in capsys.readouterr().err


def test_shards_with_a_student_the_grader_failed_on_merge(tmp_path, layout, course):
    """A result the grader failed on records no grading options: it says nothing about the shard's options
    (merge refused such shards as graded with different --public-only)."""
    options = KeyOptions(False, None, "none", 1, {}, "abc", dict.fromkeys(course.names, "0"),
                         dict.fromkeys(course.names, "0")).to_json()
    graded = NotebookResult("01_rotations", Status.GRADED, 0.0, 100.0)
    failed = NotebookResult("01_rotations", Status.ERROR, 0.0, 100.0, "the grader failed", grader_error="Traceback")
    for k, result in enumerate((StudentResult("ada", (graded,), "seed", "none", "h", "kit", options=options),
                                StudentResult("ben", (failed,), "seed", "none", "h", "kit"))):
        writer = Writer(tmp_path / f"shard{k}")
        writer.write(SHARD_FILE, ShardLabel(k, 2, "seed", "kit", (result.student,)).to_json())
        writer.write_student(result)
    assert main(["merge", str(tmp_path / "shard0"), str(tmp_path / "shard1"), "--out", str(tmp_path / "m")]) == 0
    assert sorted(p.parent.name for p in (tmp_path / "m").glob("*/result.json")) == ["ada", "ben"]
