"""`kinegrade grade` on the bundled examples: full marks, zero, exact partial scores, bad files, timeouts."""
from __future__ import annotations

import csv
import json

import numpy as np
import pytest
from helpers import (
    BONUS,
    EXAMPLES_ARGS,
    EXAMPLES_SEED,
    EXAMPLES_TIMEOUT,
    FULL_MARKS,
    MAX_TOTAL,
    NOTEBOOKS,
    assert_gradescope_schema,
    rendered_text,
    without_timing,
)
from scipy.spatial.transform import Rotation

from grader.cli import main
from grader.engine.execute import WAIT_FACTOR
from grader.grade import BLANK_MESSAGE, GradingContext, GradingOptions
from grader.model.status import Status
from grader.reports.store import read_result

# the tests reading `graded_examples` run in one process: the other, instead of waiting while it is made, runs the rest
pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("examples")]


def result(out, student):
    return read_result(out / student / "result.json")


def functions(res, notebook):
    return {f.name: f for nb in res.notebooks if nb.name == notebook for f in nb.functions}


def test_complete_student_gets_full_marks(graded_examples):
    res = result(graded_examples, "ada_complete")
    assert res.max_score == MAX_TOTAL and res.score == FULL_MARKS and res.status is Status.GRADED  # with the bonus points
    assert all(c.passed for nb in res.notebooks for f in nb.functions for c in f.cases)
    for nb in res.notebooks:  # where a worker's time went; running the kernel holds its execution
        assert set(nb.stages) == {"read and scan", "cases", "run", "judge and pictures"}
        assert nb.stages["run"] >= nb.seconds > 0


def test_untouched_skeleton_is_blank_with_zero_and_not_implemented(graded_examples):
    res = result(graded_examples, "ben_untouched")
    assert res.score == 0 and res.status is Status.BLANK and {nb.status for nb in res.notebooks} == {Status.BLANK}
    messages = {c.message for nb in res.notebooks for f in nb.functions for c in f.cases}
    assert messages == {"not implemented yet: replace `raise NotImplementedError()` with your code"}
    text = rendered_text(graded_examples / "ben_untouched" / "feedback.md")
    # once per notebook, not per function
    assert "01_rotations: 0.00 / 100.00, with 0.00 of 4.00 bonus points (blank)" in text and BLANK_MESSAGE in text
    assert text.count(BLANK_MESSAGE) == len(NOTEBOOKS)


#: matrix_to_euler's public lock cases whose zero entries are exact (the others carry rounding noise).
EXACT_PUBLIC_LOCKS = ("gimbal lock ZYX (pitch 90°)", "gimbal lock extrinsic xyz (pitch -90°)")


def _expected_passes(robots):
    """Which cases each of carla's bugs must pass, reasoned from the bug, not from the grader."""
    def identity_placements(label):
        tree = robots.tree(label.split()[0])
        return all(np.allclose(j.placement[0], np.eye(3)) for j in tree.joints)
    def order_of(case):
        return case.args[1]

    def tait_bryan(case):
        return order_of(case)[0].lower() != order_of(case)[2].lower()

    def parallel_vector_parts(case):
        v1, v2 = (np.asarray(q, dtype=float)[1:] for q in case.args)
        return np.linalg.norm(np.cross(v1, v2)) <= 1e-6 * (1 + np.linalg.norm(v1) * np.linalg.norm(v2))

    def self_inverse(case):  # rotations by 0 or pi, or the zero vector: the inverse rotation gives the same
        q, v = (np.asarray(a, dtype=float) for a in case.args)
        return abs(q[0]) < 1e-12 or np.linalg.norm(q[1:]) < 1e-12 or not v.any()

    def rotation_values(channels, values):
        return np.array([v for name, v in zip(channels, values) if name.endswith("rotation")])

    def world_frame_translations_land(case):
        parents, positions, orientations = (np.asarray(a, dtype=float) for a in case.args)
        landed = positions.copy()
        for j, p in enumerate(parents.astype(int)):
            if p >= 0:  # scipy's quaternions are [x, y, z, w]
                turned = Rotation.from_quat(orientations[p][[1, 2, 3, 0]]).apply(positions[j] - positions[p])
                landed[j] = landed[p] + turned
        return bool(np.linalg.norm(landed - positions, axis=-1).max() <= 1e-9)

    def y_angles_zero(case):
        angles, order = case.args
        return all(abs(np.sin(a)) < 1e-6 for a, axis in zip(angles, order.lower()) if axis == "y")

    return {
        # sign of sin flipped in R_y: right only where sin(angle) = 0 (to 1e-6)
        ("01_rotations", "rot_y"): lambda c: bool({"zero", "pi", "small"} & set(c.tags)),
        # built on that R_y: right only where every y rotation is by 0 (or there is none)
        ("01_rotations", "euler_to_matrix"): y_angles_zero,
        # arcsin and no gimbal-lock branch for Tait-Bryan orders: wrong at lock (the first and third
        # angles come from atan2 of exact zeros or of rounding noise) and 1e-13 from it (entries of 1e-13
        # carry relative rounding errors of 1e-3); the two first public lock cases have exact zeros that atan2
        # reads as 0, the other public ones (built from angles, and 1e-13 from lock) show the bug to `check`
        ("01_rotations", "matrix_to_euler"): lambda c: c.label in EXACT_PUBLIC_LOCKS or not (
            tait_bryan(c) and ("gimbal" in c.tags or c.label.startswith("near gimbal lock (1e-13)"))),
        # v2 x v1 for v1 x v2: right only when the vector parts are parallel (or zero)
        ("02_quaternions", "quat_mul"): parallel_vector_parts,
        # the sandwich with that product rotates by the inverse: right where that is the same rotation
        ("02_quaternions", "quat_rotate"): self_inverse,
        # Q_i = R_i Q_{i-1}: right when the rotations commute
        ("03_forward_kinematics", "fk_chain"): lambda c: c.label in ("planar L-shape", "one link",
                                                                    "straight, no rotation"),
        # placement rotation ignored: right only for trees whose placements are all identity
        ("03_forward_kinematics", "forward_kinematics"): lambda c: identity_placements(c.label),
        # BVH degrees used as radians: right only where every rotation channel is 0
        ("04_character_animation", "channel_rotation"): lambda c: not rotation_values(c.args[0], c.args[1]).any(),
        # built on that channel_rotation: the same, over every joint's channels of the frame
        ("04_character_animation", "fk_frame"): lambda c: not rotation_values(
            [n for names in c.args[0]["channels"] for n in names], c.args[1]).any(),
        # [x, y, z, w] returned: only a quaternion whose four entries are +-1/2 (with matching signs) reads
        # as the same rotation in both layouts, and every case has joints at other orientations
        ("04_character_animation", "fk_clip"): lambda c: False,
        # local translations left in the world frame: right only where FK with them (t_j = x_j - x_p turned
        # by Q_p) still lands every joint within the rubric's 1e-9 m (joints whose parents are not turned)
        ("05_inverse_kinematics", "global_to_local"): world_frame_translations_land,
    }


def _points(rubric, cases, rule) -> float:
    """The points of ``rule``'s passed cases: the function's own over its main cases, the bonus over its bonus ones."""
    total = 0.0
    for bonus, points in ((False, rubric.main_points), (True, rubric.bonus_points)):
        part = [c for c in cases if rubric.is_bonus(c) == bonus]
        total += points * sum(map(rule, part)) / len(part) if part else 0.0
    return total


def test_buggy_student_gets_exactly_the_expected_partial_scores(graded_examples, rubrics, robots, layout, sandbox,
                                                                course):
    res = result(graded_examples, "carla_buggy")
    expected = _expected_passes(robots)
    ctx = GradingContext(course, GradingOptions(layout, sandbox, seed=EXAMPLES_SEED))  # the same cases again, to reason about
    for nb in res.notebooks:
        assert nb.status is Status.GRADED
        cases = ctx.cases("carla_buggy", ctx.rubrics[nb.name])
        for fn in nb.functions:
            rule = expected.get((nb.name, fn.name), lambda c: True)
            assert [c.label for c in cases[fn.name]] == [c.label for c in fn.cases], (nb.name, fn.name)
            assert [c.passed for c in fn.cases] == [rule(c) for c in cases[fn.name]], (nb.name, fn.name)
            rubric = rubrics[nb.name].function(fn.name)
            assert fn.score == pytest.approx(_points(rubric, cases[fn.name], rule), abs=1e-4)
            if (nb.name, fn.name) in expected:
                assert 0 <= fn.score < fn.max_score
            else:
                assert fn.score == fn.max_score == rubric.main_points + rubric.bonus_points
    assert 0 < res.score < MAX_TOTAL


def test_buggy_students_feedback_names_each_mistake(graded_examples):
    res = result(graded_examples, "carla_buggy")
    named = {(nb.name, f.name): {c.diagnosis for c in f.cases if not c.passed} - {""}
             for nb in res.notebooks for f in nb.functions if f.score < f.max_score}
    assert named == {
        ("01_rotations", "rot_y"): {"negative_angle"},
        # at lock, YXY collapses to one R_y, whose flipped sign is its transpose: both names are right
        ("01_rotations", "euler_to_matrix"): {"negative_angle", "transposed"},
        ("01_rotations", "matrix_to_euler"): {"gimbal_lock", "gimbal_exact_test"},
        ("02_quaternions", "quat_mul"): {"order_reversed"},
        ("02_quaternions", "quat_rotate"): {"order_reversed"},
        ("03_forward_kinematics", "fk_chain"): {"fk_order"},
        ("03_forward_kinematics", "forward_kinematics"): {"fk_placement_rotation"},
        ("04_character_animation", "channel_rotation"): {"bvh_degrees"},
        ("04_character_animation", "fk_frame"): {"bvh_degrees"},
        ("04_character_animation", "fk_clip"): {"bvh_xyzw"},
        ("05_inverse_kinematics", "global_to_local"): {"ik_translation_world_frame"},
    }
    text = (graded_examples / "carla_buggy" / "feedback.md").read_text()
    assert text.count("Hint:") >= 10 and "Gimbal lock is not handled" in text
    # fk_frame fails where her channel_rotation does: the feedback says which to fix first
    (bvh,) = [nb for nb in res.notebooks if nb.name == "04_character_animation"]
    assert [n for n in bvh.notes if "calls your" in n] == [
        "fk_frame calls your channel_rotation, which fails 25 of 26 cases: fix channel_rotation first, and fk_frame "
        "may pass with it"]
    assert "fk_frame calls your channel_rotation" in text


def test_invalid_and_missing_notebooks(graded_examples):
    res = result(graded_examples, "dan_invalid")
    status = {nb.name: nb for nb in res.notebooks}
    assert status["01_rotations"].status is Status.INVALID and status["01_rotations"].score == 0
    assert "not valid JSON" in status["01_rotations"].message and "line" in status["01_rotations"].message
    assert status["02_quaternions"].status is Status.GRADED and status["02_quaternions"].score == 100
    assert status["03_forward_kinematics"].status is Status.MISSING
    assert all(status[name].status is Status.MISSING for name in NOTEBOOKS[2:])
    assert "was not submitted" in status["03_forward_kinematics"].message


def test_an_endless_loop_in_a_stray_cell_costs_only_that_cell(graded_examples):
    res = result(graded_examples, "eve_loops")
    status = {nb.name: nb for nb in res.notebooks}
    # eve's functions are right: the loop cell is interrupted, recorded, and the notebook goes on
    assert status["01_rotations"].status is Status.GRADED and status["01_rotations"].score == 104  # with its bonus
    limit = EXAMPLES_TIMEOUT  # the run's --timeout (the rubric's own limit: test_make_grade)
    ((cell, message),) = [(e["cell"], e["evalue"]) for e in status["01_rotations"].cell_errors]
    # the CPU-time limit, or on a very busy machine the wall-clock one: interrupted either way
    named = "code cell 2 (`# wait until the plot looks right`)"  # as Jupyter shows it to eve
    assert cell == 3 and message in (f"{named} ran past {limit:g} s of CPU time and was interrupted (an endless loop?)",
                                     f"{named} ran past {limit * WAIT_FACTOR:g} s of wall-clock time and was "
                                     f"interrupted (waiting for something?)")
    assert all(status[name].score == 100 for name in NOTEBOOKS[1:])
    assert res.status is Status.GRADED


STUDENTS = ["ada_complete", "ben_untouched", "carla_buggy", "dan_invalid", "eve_loops", "fay_late", "gil_copied"]


def test_gradebook(graded_examples):
    rows = list(csv.DictReader((graded_examples / "gradebook.csv").open()))
    assert list(rows[0]) == ["student", *NOTEBOOKS, "total", "max_total", "bonus", "status",
                             *(f"{n} raw" for n in NOTEBOOKS), "raw_total", "late"]
    by_student = {r["student"]: r for r in rows}
    assert sorted(by_student) == STUDENTS
    assert by_student["ada_complete"]["total"] == f"{FULL_MARKS:.2f}" and by_student["ada_complete"]["bonus"] == f"{BONUS:.2f}"
    assert by_student["eve_loops"]["status"] == "graded"
    assert by_student["dan_invalid"]["02_quaternions"] == "100.00" and by_student["ben_untouched"]["status"] == "blank"
    for row in rows:  # the total is the sum of the notebook scores as shown; the raw ones are kept beside them
        assert f"{sum(float(row[n]) for n in NOTEBOOKS if row[n]):.2f}" == row["total"]
        assert f"{sum(float(row[f'{n} raw']) for n in NOTEBOOKS if row[n]):.2f}" == row["raw_total"]
        if row["student"] != "fay_late":
            assert row["raw_total"] == row["total"] and row["late"] == ""


def test_the_late_student(graded_examples):
    """fay hands in the masters: 03 ten minutes after its deadline (within the 15 minutes of grace), 04
    1 d 9 h 31 min after (two started days at 10%: 20% of her 100 points), as course.toml and
    examples/submissions/roster.csv say."""
    fay = {r["student"]: r for r in csv.DictReader((graded_examples / "gradebook.csv").open())}["fay_late"]
    raw = {n: "104.00" if n == "01_rotations" else "100.00" for n in NOTEBOOKS}  # 01 with its 4 bonus points
    assert {n: fay[n] for n in NOTEBOOKS} == {**raw, "04_character_animation": "80.00"}
    assert {n: fay[f"{n} raw"] for n in NOTEBOOKS} == raw
    assert (fay["total"], fay["raw_total"], fay["status"]) == (f"{FULL_MARKS - 20:.2f}", f"{FULL_MARKS:.2f}", "graded")
    assert fay["late"] == ("03_forward_kinematics submitted 2026-11-03 00:09:00, 10 min after the deadline "
                           "2026-11-02 23:59:00: within the grace period, nothing deducted; 04_character_animation "
                           "submitted 2026-11-18 09:30:00, 1 d 9 h 31 min after the deadline 2026-11-16 23:59:00: "
                           "-20% (-20.00 points)")
    res = result(graded_examples, "fay_late")
    assert res.score == FULL_MARKS and [nb.score for nb in res.notebooks] == [float(raw[n]) for n in NOTEBOOKS]  # raw
    text = rendered_text(graded_examples / "fay_late" / "feedback.md")
    assert "04_character_animation: 80.00 / 100.00 (graded)" in text
    assert (f"Total: {FULL_MARKS - 20:.2f} / {MAX_TOTAL:.2f}, with {BONUS:.2f} of {BONUS:.2f} bonus points "
            f"({FULL_MARKS:.2f} before the late penalty)") in text
    assert ("The course deducts 10% of the notebook's points for every started day after the deadline after a "
            "grace period of 15 min, at most 50%. Your score: 80.00 (100.00 before the penalty).") in text


def test_result_json_follows_gradescopes_schema(graded_examples, rubrics):
    for student in graded_examples.iterdir():
        if student.is_dir():
            assert_gradescope_schema(json.loads((student / "result.json").read_text()))
    data = json.loads((graded_examples / "carla_buggy" / "result.json").read_text())
    assert set(data) >= {"score", "execution_time", "output", "tests", "extra_data"}
    # a test per notebook (its notes, no points), then one per function (its points)
    assert [t["name"] for t in data["tests"] if "score" not in t] == list(rubrics)
    assert len([t for t in data["tests"] if "score" in t]) == sum(len(r.functions) for r in rubrics.values())
    test = next(t for t in data["tests"] if t["name"] == "02_quaternions:quat_mul")
    assert test["tags"] == ["02_quaternions", "quat_mul"] and test["status"] == "failed"
    assert set(test) >= {"name", "score", "max_score", "status", "output", "tags", "visibility"}
    assert data["score"] == pytest.approx(sum(t.get("score", 0) for t in data["tests"]), abs=1e-3)
    extra = data["extra_data"]
    assert extra["student"] == "carla_buggy" and extra["max_score"] == MAX_TOTAL
    assert extra["sandbox"] in ("bubblewrap", "none") and extra["seed"].startswith("sha256:")
    assert EXAMPLES_SEED not in json.dumps(data), "the seed itself must never reach a student"
    assert set(extra["notebooks"]["01_rotations"]) == {"score", "max_score", "status", "message"}


def test_feedback_shows_inputs_expected_received_and_errors(graded_examples):
    text = (graded_examples / "carla_buggy" / "feedback.md").read_text()
    assert "### `quat_mul(q1, q2)`" in text and "Input:" in text and "Expected" in text and "Received (yours)" in text
    assert "off by" in text and "°" in text and " m from where it should be" in text
    page = (graded_examples / "carla_buggy" / "feedback.html").read_text()
    assert page.startswith("<!DOCTYPE html>") and "quat_mul" in page and "http" not in page
    eve = rendered_text(graded_examples / "eve_loops" / "feedback.md")
    assert "(graded)" in eve and "code cell 2 (`# wait until the plot looks right`) ran past" in eve
    assert "was interrupted" in eve


def test_rerun_skips_current_results_and_force_reproduces_them(graded_examples, copy_of, layout, capsys,
                                                               sandbox_option):
    out = copy_of(graded_examples)
    before = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    capsys.readouterr()
    assert main(["grade", str(layout.examples), "--out", str(out), *EXAMPLES_ARGS, *sandbox_option]) == 0
    printed = capsys.readouterr().out
    assert "0 graded, 7 unchanged" in printed
    assert ("late: 1 notebook penalised, 20.00 points deducted; 1 more late within the grace period, an extension "
            "or excused") in printed
    assert "blank (handed in as released, every function still raising NotImplementedError): ben_untouched" in printed
    assert {p: p.read_bytes() for p in out.rglob("*") if p.is_file()} == before
    assert main(["grade", str(layout.examples / "carla_buggy"), "--out", str(out), *EXAMPLES_ARGS, *sandbox_option,
                 "--force"]) == 0
    old = json.loads(before[out / "carla_buggy" / "result.json"])
    new = json.loads((out / "carla_buggy" / "result.json").read_text())
    assert without_timing(old) == without_timing(new)
    # regrading one student keeps the whole class in the gradebook
    assert (out / "gradebook.csv").read_bytes() == before[out / "gradebook.csv"]


def test_class_report(graded_examples, copy_of):
    text = (graded_examples / "class_report.md").read_text()
    assert "7 students." in text
    assert f"| ben_untouched | {', '.join(NOTEBOOKS)} |" in text
    assert "ben_untouched | 01_rotations | blank" not in text  # blank is its own section, not "not graded"
    assert "| dan_invalid | 01_rotations | invalid |" in text and "| dan_invalid | 03_forward_kinematics | missing |" in text
    assert "eve_loops" not in text  # her stray loop was interrupted: all her notebooks were graded
    # only an actual wrong answer counts: carla made these mistakes, and gil copied her quat_mul
    assert "| `matrix_to_euler` | gimbal_lock | 1 |" in text and "| `quat_mul` | order_reversed | 2 |" in text
    # ben's blank notebook is left out: 4 of the 6 others have full marks, carla and gil their share of 10 points
    shares = [f.score / f.max_score for s in ("carla_buggy", "gil_copied") for f in functions(result(
        graded_examples, s), "02_quaternions").values() if f.name == "quat_mul"]
    assert all(0 < share < 1 for share in shares)
    assert f"| 02_quaternions | `quat_mul` | {(4 + sum(shares)) / 6:.0%} | 67% |" in text
    page = (graded_examples / "class_report.html").read_text()
    assert page.count("data:image/png;base64,") == len(NOTEBOOKS) + 1  # a histogram per notebook, the pass-rate bars
    assert "| `fk_clip` | bvh_xyzw | 1 |" in text and "| `channel_rotation` | bvh_degrees | 1 |" in text
    assert "| `global_to_local` | ik_translation_world_frame | 1 |" in text
    out = copy_of(graded_examples)
    (out / "class_report.md").unlink()
    assert main(["report", str(out)]) == 0
    assert (out / "class_report.md").read_text() == text


def test_report_on_a_folder_without_results_is_a_usage_error(tmp_path, capsys):
    assert main(["report", str(tmp_path)]) == 2
    assert "no results in" in capsys.readouterr().err
