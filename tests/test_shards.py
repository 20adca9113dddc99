"""Shards: a deterministic split of the class, merged back into exactly one unsharded run; --jobs
does not change results."""
from __future__ import annotations

import shutil

import pytest
from helpers import without_timing

from grader.batch import parse_shard, shard_of
from grader.cli import main
from grader.errors import UsageError

STUDENTS = ("ada_complete", "ben_untouched", "carla_buggy", "dan_invalid")


def test_shard_of_splits_everyone_exactly_once():
    students = [f"s{i:03d}" for i in range(200)]
    for n in (1, 2, 3, 8):
        shards = [[s for s in students if shard_of(s, n) == k] for k in range(n)]
        assert sorted(s for shard in shards for s in shard) == students
        assert all(len(shard) > 200 / n / 2 for shard in shards)  # roughly balanced
    assert shard_of("ada", 4) == shard_of("ada", 4)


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


@pytest.fixture(scope="module")
def quick_class(tmp_path_factory, layout):
    """Students with only 02_quaternions submitted: the whole batch runs in seconds."""
    root = tmp_path_factory.mktemp("class")
    for student in STUDENTS:
        (root / student).mkdir()
        source = layout.examples / student / "02_quaternions.ipynb"
        if source.exists():
            shutil.copyfile(source, root / student / "02_quaternions.ipynb")
    return root


@pytest.mark.slow
def test_shards_merged_equal_one_unsharded_run_and_jobs_do_not_matter(tmp_path, quick_class):
    common = ["--seed", "shards", "--timeout", "5"]
    assert main(["grade", str(quick_class), "--out", str(tmp_path / "whole"), "--jobs", "2", *common]) == 0
    assert main(["grade", str(quick_class), "--out", str(tmp_path / "serial"), "--jobs", "1", *common]) == 0
    for k in range(3):
        assert main(["grade", str(quick_class), "--out", str(tmp_path / f"shard{k}"), "--shard", f"{k}/3", *common]) == 0
    assert main(["merge", *(str(tmp_path / f"shard{k}") for k in range(3)), "--out", str(tmp_path / "merged")]) == 0
    whole = tmp_path / "whole"
    for other in ("serial", "merged"):
        assert (tmp_path / other / "gradebook.csv").read_text() == (whole / "gradebook.csv").read_text()
        assert (tmp_path / other / "class_report.md").read_text() == (whole / "class_report.md").read_text()
        for student in STUDENTS:
            assert without_timing(tmp_path / other / student / "result.json") == without_timing(
                whole / student / "result.json")
            assert (tmp_path / other / student / "feedback.md").read_text() == (whole / student / "feedback.md").read_text()


@pytest.mark.slow
def test_merge_refuses_overlap_and_mixed_seeds(tmp_path, quick_class, capsys):
    a, b = tmp_path / "a", tmp_path / "b"
    assert main(["grade", str(quick_class / "ada_complete"), "--out", str(a), "--seed", "one"]) == 0
    shutil.copytree(a, b)
    assert main(["merge", str(a), str(b), "--out", str(tmp_path / "m")]) == 2
    assert "ada_complete is in both" in capsys.readouterr().err
    c = tmp_path / "c"
    assert main(["grade", str(quick_class / "ben_untouched"), "--out", str(c), "--seed", "two"]) == 0
    assert main(["merge", str(a), str(c), "--out", str(tmp_path / "m")]) == 2
    assert "different seeds" in capsys.readouterr().err
