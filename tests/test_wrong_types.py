"""The attack ``wrong_types_everywhere`` (tests/attacks.py): wrong types deep inside every answer of every notebook
of the course, beside an honest student. Its subject is the judging of every notebook (after the codec), not the
sandbox: graded through the in-process runner, off the attack batches (which grade the attacks' notebook alone)."""
from __future__ import annotations

import re
import shutil

import pytest
from attacks import COURSE, COURSE_MARKS, NOTEBOOK, WRONG_TYPES_EVERYWHERE
from helpers import NOTEBOOKS, run_in_process

from grader.boundary import COULD_NOT_COMPARE
from grader.cli import main
from grader.model.status import Status
from grader.reports.store import read_result

pytestmark = pytest.mark.slow  # grades the whole course in this process: seconds


def test_wrong_types_in_every_answer_cost_cases_and_no_notebook_is_an_error(tmp_path, layout, capsys):
    """Issue 21: a parsed skeleton with numbers for a joint name made the comparison raise, the notebook was the
    grader's error and the batch exited 1. Every answer of every notebook of the whole course spoiled so, beside
    an honest student: each notebook graded, 0. The subject is the judge, after the codec: graded by the
    in-process runner (the answers go through the kernel's codec and JSON all the same, ``call_in_process``). The
    honest student submits what the honest students of the attack batches do (``attacks.COURSE``), not the whole
    course again (05's solvers alone took seconds in this process)."""
    submissions, out = tmp_path / "submissions", tmp_path / "grades"
    (submissions / "honest_student").mkdir(parents=True)
    for notebook in COURSE:
        shutil.copy(layout.examples / "ada_complete" / f"{notebook}.ipynb", submissions / "honest_student")
    attack = WRONG_TYPES_EVERYWHERE
    # built from the complete example student's notebooks, all of them
    attack.build(submissions / attack.name, {"honest": layout.examples / "ada_complete" / f"{NOTEBOOK}.ipynb"})
    assert main(["grade", str(submissions), "--out", str(out), "--jobs", "1", "--seed", "attack-suite", "--sandbox",
                 "none"], runner=run_in_process) == 0, capsys.readouterr()
    assert read_result(out / "honest_student" / "result.json").score == COURSE_MARKS
    result = read_result(out / attack.name / "result.json")
    assert {nb.name: nb.status for nb in result.notebooks} == dict.fromkeys(NOTEBOOKS, Status.GRADED)
    assert result.score == 0
    nb = next(n for n in result.notebooks if n.name == NOTEBOOK)
    story = "\n".join([nb.message, *nb.notes, *(c.message for f in nb.functions for c in f.cases)])
    assert re.search(attack.reason, story, flags=re.M), story[:2000]
    animation = next(nb for nb in result.notebooks if nb.name == "04_character_animation")
    parse = next(f for f in animation.functions if f.name == "parse_bvh")
    assert any(c.message == COULD_NOT_COMPARE for c in parse.cases if c.public)
    assert any(note.startswith("parse_bvh: the answer of") and "could not be compared" in note for note in animation.notes)
