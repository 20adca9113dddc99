"""What `kinegrade check` says predicts the grade: for the example students and for notebooks with planted
mistakes, check in a student's copy (the released notebooks and data/, no kit, no solutions/: the stored expected
outputs) gives every function the same verdict, the same passed cases and the same points as `kinegrade grade
--public-only` in the kit (the masters' live references), and a planted mistake fails in both."""
from __future__ import annotations

import re
import shutil

import nbformat
import pytest
from real_bugs import CLIPPED_ARCCOS, QUAT_TO_MATRIX_UNNORMALIZED, TF_EULER

from grader.cli import main
from grader.model.results import points
from grader.model.status import Status
from grader.reports.feedback import function_state
from grader.reports.store import read_result

# one process grades the class once (``graded``, a module fixture) and runs every check against it
pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("check_predicts_grade")]

#: Classic single mistakes, each a cell appended to a finished notebook (it redefines the function), and the
#: functions whose public cases must catch them. Notebook 03's is issue #24's: FK composed the wrong way round.
PLANTED = {
    "01_rotations": ("""
def rot_x(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, s], [0.0, -s, c]])   # transposed
""" + TF_EULER + CLIPPED_ARCCOS, ("rot_x",)),
    "02_quaternions": ("""
def quat_conj(q):
    return np.asarray(q, dtype=float).copy()   # the vector part not negated
""" + QUAT_TO_MATRIX_UNNORMALIZED, ("quat_conj",)),
    "03_forward_kinematics": ("""
def fk_chain(offsets, rotations):
    offsets, rotations = np.asarray(offsets, dtype=float), np.asarray(rotations, dtype=float)
    positions, orientations = np.zeros((len(offsets) + 1, 3)), np.zeros((len(offsets), 3, 3))
    Q = np.eye(3)
    for i in range(len(offsets)):
        Q = rotations[i] @ Q   # the wrong way round
        orientations[i] = Q
        positions[i + 1] = positions[i] + Q @ offsets[i]
    return positions, orientations
""", ()),  # caught publicly only once fk_chain has a public case of rotations that do not commute (#24 item 1)
    "04_character_animation": ("""
def wxyz_to_xyzw(q):
    return np.asarray(q, dtype=float)[..., ::-1]   # reversed, not rotated
""", ("wxyz_to_xyzw",)),
}
STUDENTS = ("ada_complete", "ben_untouched", "carla_buggy")
ROW = re.compile(r"^\| (?P<notebook>\w+) \| `(?P<function>\w+)` \| (?P<passed>\d+)/(?P<cases>\d+) (?P<ok>✅|❌) \| "
                 r"(?P<points>[\d.]+) / ", re.M)


@pytest.fixture(scope="module")
def submissions(tmp_path_factory, layout):
    folder = tmp_path_factory.mktemp("predict") / "submissions"
    for student in STUDENTS:
        shutil.copytree(layout.examples / student, folder / student)
    planted = folder / "pia_planted"
    planted.mkdir()
    # ada's work with a mistake planted, in the notebooks PLANTED names only: the others would be ada's own, whose
    # check and grade are compared already (05's solvers would only add a minute of kernels)
    for notebook in PLANTED:
        nb = nbformat.read(layout.examples / "ada_complete" / f"{notebook}.ipynb", 4)
        nb.cells.append(nbformat.v4.new_code_cell(PLANTED[notebook][0]))
        nbformat.write(nb, planted / f"{notebook}.ipynb")
    return folder


@pytest.fixture(scope="module")
def graded(submissions, tmp_path_factory, sandbox_option):
    out = tmp_path_factory.mktemp("predict-grades")
    assert main(["grade", str(submissions), "--out", str(out), "--public-only", "--jobs", "2", *sandbox_option]) == 0
    return {student.name: read_result(out / student.name / "result.json") for student in submissions.iterdir()}


def _checked(student: str, submissions, layout, tmp_path, sandbox_option) -> tuple[dict[tuple[str, str], dict], str]:
    """`kinegrade check` in the student's own copy: the notebooks with the released data/ beside them, and a
    kit without solutions/ or assignments/ (as the wheel installs it)."""
    copy = tmp_path / student
    shutil.copytree(submissions / student, copy)
    shutil.copytree(layout.data, copy / "data")
    kit = tmp_path / "installed"
    kit.mkdir(exist_ok=True)
    summary = tmp_path / f"{student}.md"
    notebooks = sorted(str(p) for p in copy.glob("*.ipynb"))
    assert main(["--root", str(kit), "check", *notebooks, "--summary", str(summary), *sandbox_option]) == 0
    text = summary.read_text(encoding="utf-8")
    return {(m["notebook"], m["function"]): m.groupdict() for m in ROW.finditer(text)}, text


@pytest.mark.parametrize("student", [*STUDENTS, "pia_planted"])
def test_check_gives_each_function_the_verdict_and_points_grade_gives(student, submissions, graded, layout, tmp_path,
                                                                     sandbox_option):
    checked, summary = _checked(student, submissions, layout, tmp_path, sandbox_option)
    result = graded[student]
    compared = 0
    submitted = {p.stem for p in (submissions / student).glob("*.ipynb")}
    assert {nb.name for nb in result.notebooks if nb.status != Status.MISSING} == submitted
    for nb in (nb for nb in result.notebooks if nb.name in submitted):
        if nb.status != Status.GRADED:  # a blank or unrunnable notebook: one row, its status, and the grade's 0
            assert f"| {nb.name} | ({nb.status}) |" in summary and nb.score == 0, (nb.name, nb.status)
            assert not [key for key in checked if key[0] == nb.name], nb.name
            continue
        for fn in nb.functions:
            row = checked[(nb.name, fn.name)]
            assert (int(row["passed"]), int(row["cases"])) == (fn.passed, len(fn.cases)), (nb.name, fn.name)
            assert (row["ok"] == "✅") == (function_state(fn) == "passed"), (nb.name, fn.name)
            assert row["points"] == points(fn.score), (nb.name, fn.name)
            compared += 1
    assert compared == len(checked)
    assert compared > 40 or all(nb.status == Status.BLANK for nb in result.notebooks)
    if student == "pia_planted":  # each planted mistake is caught by the public cases, in both
        for notebook, (_, broken) in PLANTED.items():
            for function in broken:
                assert checked[(notebook, function)]["ok"] == "❌", (notebook, function)
