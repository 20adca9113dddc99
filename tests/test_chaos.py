"""Fault isolation as a property: break each stage of the pipeline in turn, with an exception type the
grader has never seen, for one notebook of one student, with --jobs 1 and --jobs 2. Every other
student's files are byte for byte those of an undisturbed run (wall-clock fields aside), so is the
victim's other notebook, and the gradebook has every row. A stage of the grader's own (loading, the
scan, the kernel, a reference, a comparator that fails on the expected value too, the writer) makes the
run exit 1 naming the victim; a stage that works on the student's value (decoding, comparing, formatting
it) costs the cases, never the notebook, and a stage that is only an aid (a hint, a picture) is dropped
with a note, the score unchanged."""
from __future__ import annotations

import csv
import functools
import json
import shutil
from pathlib import Path

import chaos
import pytest
from helpers import made_once, run_in_process, shared_folder, without_timing

from grader.batch import discover, grade_batch
from grader.boundary import COULD_NOT_COMPARE
from grader.cli import main
from grader.course.registry import load_course
from grader.grade import GradingContext, GradingOptions

pytestmark = pytest.mark.slow
VICTIM = "carla_buggy"
#: student -> notebooks submitted: small, and the victim's NOTEBOOK has failing cases with pictures and hints
CLASS = {"ada_complete": ("02_quaternions",), "ben_untouched": ("02_quaternions",),
         VICTIM: (chaos.NOTEBOOK, "02_quaternions")}
ARGS = ["--seed", "chaos", "--timeout", "10"]
#: The stages inside a kernel's run, broken where a real kernel runs; the others are broken in the notebooks
#: run by the in-process runner (the stage is the subject, not the kernel), against an undisturbed run of it.
KERNEL_STAGES = ("kernel start", "harness decode")


@pytest.fixture(scope="module")
def submissions(tmp_path_factory, layout):
    root = tmp_path_factory.mktemp("chaos") / "submissions"
    for student, notebooks in CLASS.items():
        (root / student).mkdir(parents=True)
        for notebook in notebooks:
            shutil.copyfile(layout.examples / student / f"{notebook}.ipynb", root / student / f"{notebook}.ipynb")
    return root


@pytest.fixture(scope="module")
def undisturbed(tmp_path_factory, submissions, sandbox_option):
    """The class graded in kernels, made once per run (``made_once``): the kernel stages' tests that compare
    with it may run in either of xdist's processes."""
    def grade(out: Path) -> Path:
        assert main(["grade", str(submissions), "--out", str(out), "--jobs", "2", *ARGS, *sandbox_option]) == 0
        return out
    return made_once(shared_folder(tmp_path_factory, "chaos-undisturbed"), grade)


@pytest.fixture(scope="module")
def undisturbed_in_process(tmp_path_factory, submissions):
    out = tmp_path_factory.mktemp("undisturbed-in-process")
    assert main(["grade", str(submissions), "--out", str(out), "--jobs", "1", *ARGS, "--sandbox", "none"],
                runner=run_in_process) == 0
    return out


def how(stage: str, sandbox_option, request) -> tuple[list[str], dict, object]:
    """(the command line's options, the runner argument, the undisturbed run) a stage is broken with."""
    if stage in KERNEL_STAGES:
        return list(sandbox_option), {}, request.getfixturevalue("undisturbed")
    return ["--sandbox", "none"], {"runner": run_in_process}, request.getfixturevalue("undisturbed_in_process")


def notebook_record(path, name):
    record = without_timing(path)["extra_data"]["kinegrade"]
    return next(nb for nb in record["notebooks"] if nb["name"] == name)


def rows(out):
    with (out / "gradebook.csv").open() as f:
        return {row["student"]: row for row in csv.DictReader(f)}


@pytest.mark.parametrize("jobs", [1, 2])
@pytest.mark.parametrize("stage", list(chaos.STAGES))
def test_a_broken_stage_costs_only_its_notebook(stage, jobs, submissions, tmp_path, monkeypatch, layout, sandbox,
                                                 no_sandbox, sandbox_option, capsys, request):
    out = tmp_path / "out"
    options, runner, undisturbed = how(stage, sandbox_option, request)
    chaos.install(stage, VICTIM, monkeypatch.setattr)
    if jobs == 1:  # through the command line: its exit status and what it prints
        code = main(["grade", str(submissions), "--out", str(out), "--jobs", "1", *ARGS, *options], **runner)
        errored = [VICTIM] if code == 1 else []
        err = capsys.readouterr().err
        assert code in (0, 1) and (code == 1) == (f"error: the grader failed on {VICTIM}" in err), err[-2000:]
    else:  # worker processes: the fault is installed in each of them through the batch's test seam
        ctx = GradingContext(load_course(layout), GradingOptions(layout, no_sandbox if runner else sandbox,
                                                                 seed="chaos", cell_timeout=10.0, **runner))
        outcome = grade_batch(ctx, discover(submissions, load_course(layout).names), out, jobs=2,
                              worker_setup=functools.partial(chaos.install, stage, VICTIM))
        errored = [r.student for r in outcome.errored]

    for student in CLASS:  # nobody else notices
        if student == VICTIM:
            continue
        assert without_timing(out / student / "result.json") == without_timing(undisturbed / student / "result.json")
        for name in ("feedback.md", "feedback.html"):
            assert (out / student / name).read_bytes() == (undisturbed / student / name).read_bytes()
        assert not (out / student / "grader-error.txt").exists()
    assert set(rows(out)) == set(CLASS) and (out / "class_report.html").is_file()

    victim = json.loads((out / VICTIM / "result.json").read_text())["extra_data"]
    before = json.loads((undisturbed / VICTIM / "result.json").read_text())["extra_data"]
    record = notebook_record(out / VICTIM / "result.json", chaos.NOTEBOOK)
    undisturbed_record = notebook_record(undisturbed / VICTIM / "result.json", chaos.NOTEBOOK)
    if stage in chaos.AIDS:  # the hint or picture is dropped with a note; the score does not move
        assert errored == [] and victim["notebooks"] == before["notebooks"]
        assert any(("picture" if stage == "pictures" else "misconception check") in n for n in record["notes"]), \
            record["notes"]
        assert not (out / VICTIM / "grader-error.txt").exists()
        return
    if stage in chaos.CASES:  # the cases judged in that stage fail (or lose what they show); the notebook is graded
        assert errored == [] and record["status"] == "graded" and not (out / VICTIM / "grader-error.txt").exists()
        cases = [c for f in record["functions"] for c in f["cases"]]
        said = {"harness decode": "could not be read", "compare": "could not be compared with the expected one",
                "format": "could not be shown"}[stage]
        assert any(said in n for n in record["notes"]), record["notes"]
        if stage == "format":  # the verdicts stand: only what the failed cases show is lost
            shown = [c for f in undisturbed_record["functions"] for c in f["cases"] if c.get("received")]
            assert record["score"] == undisturbed_record["score"] and shown and not any(c.get("received") for c in cases)
        else:  # no answer was compared: no case passed that needed it, the notebook's score fell
            assert record["score"] < undisturbed_record["score"]
            if stage == "compare":
                assert any(c.get("message") == COULD_NOT_COMPARE for c in cases)
        assert notebook_record(out / VICTIM / "result.json", "02_quaternions") == notebook_record(
            undisturbed / VICTIM / "result.json", "02_quaternions")
        return
    assert errored == [VICTIM]
    assert rows(out)[VICTIM]["status"] == "error"
    assert victim["notebooks"][chaos.NOTEBOOK]["status"] == "error"
    assert "chaos" in (out / VICTIM / "grader-error.txt").read_text()
    assert STAGE_TYPES[stage] in (out / VICTIM / "grader-error.txt").read_text()
    if stage != "feedback writer":  # a notebook's stage costs that notebook, not the student's others
        assert notebook_record(out / VICTIM / "result.json", "02_quaternions") == notebook_record(
            undisturbed / VICTIM / "result.json", "02_quaternions")


STAGE_TYPES = {stage: (error("x") if isinstance(error, type) else error()).__class__.__name__
               for stage, (_, _, error, *_) in chaos.STAGES.items()}


def test_the_next_run_regrades_an_errored_student(submissions, tmp_path, monkeypatch, capsys):
    out = tmp_path / "out"
    common = [str(submissions / VICTIM), "--out", str(out), "--jobs", "1", *ARGS, "--sandbox", "none"]
    with monkeypatch.context() as patch:
        chaos.install("loader", VICTIM, patch.setattr)
        # --jobs 1: the fault is installed in this process, where one worker-less run grades
        assert main(["grade", *common], runner=run_in_process) == 1
    assert (out / VICTIM / "grader-error.txt").is_file()
    capsys.readouterr()
    assert main(["grade", *common], runner=run_in_process) == 0
    assert "1 result was made when the grader failed: regraded" in capsys.readouterr().out
    assert not (out / VICTIM / "grader-error.txt").exists()


@pytest.mark.xdist_group("leftovers")  # a killed worker leaves its folders to the next batch's sweep
def test_a_worker_that_dies_is_retried_once_and_takes_no_one_else_down(submissions, undisturbed_in_process, tmp_path,
                                                                        layout, no_sandbox):
    """Workers grade a notebook at a time: the notebook that kills its worker twice is the only one lost,
    the victim's other notebook and every notebook that shared the dead worker's pool are graded in full
    (in process: the workers are the subject)."""
    out, undisturbed = tmp_path / "out", undisturbed_in_process
    ctx = GradingContext(load_course(layout), GradingOptions(layout, no_sandbox, seed="chaos", cell_timeout=10.0,
                                                             runner=run_in_process))
    outcome = grade_batch(ctx, discover(submissions, load_course(layout).names), out, jobs=2,
                          worker_setup=functools.partial(chaos.kill_worker, VICTIM))
    assert [r.student for r in outcome.errored] == [VICTIM]
    assert "died on this notebook twice" in (out / VICTIM / "grader-error.txt").read_text()
    assert rows(out)[VICTIM]["status"] == "error"
    assert notebook_record(out / VICTIM / "result.json", chaos.NOTEBOOK)["status"] == "error"
    assert notebook_record(out / VICTIM / "result.json", "02_quaternions") == notebook_record(
        undisturbed / VICTIM / "result.json", "02_quaternions")
    for student in CLASS:
        if student != VICTIM:
            assert without_timing(out / student / "result.json") == without_timing(
                undisturbed / student / "result.json")


@pytest.mark.xdist_group("leftovers")
def test_workers_that_die_before_grading_end_the_batch_with_errors_not_a_loop(submissions, tmp_path, layout, no_sandbox):
    """No new pool fares better than one whose workers all die at start: every notebook is ``error``
    with the reason, the batch finishes and writes everything."""
    out = tmp_path / "out"
    ctx = GradingContext(load_course(layout), GradingOptions(layout, no_sandbox, seed="chaos", cell_timeout=10.0,
                                                             runner=run_in_process))
    outcome = grade_batch(ctx, discover(submissions, load_course(layout).names), out, jobs=2,
                          worker_setup=chaos.die_at_start)
    assert sorted(r.student for r in outcome.errored) == sorted(CLASS)
    assert "the grading workers died before they could grade" in (out / VICTIM / "grader-error.txt").read_text()
    assert set(rows(out)) == set(CLASS) and (out / "class_report.html").is_file()
