"""Release: solution regions stripped, stable notebooks, generated files current, students need only numpy."""
from __future__ import annotations

import ast
import json
import shutil

import nbformat
import pytest
from helpers import NOTEBOOKS

from grader.cli import main
from grader.course.masters import graded_functions, strip_solutions
from grader.course.registry import load_course
from grader.errors import SolutionError
from grader.layout import Layout
from grader.notebooks import normalized_text
from grader.release import build_release, release_notebook, stale_files


def test_strip_keeps_indentation_and_code_around():
    source = "def f(x):\n    \"\"\"doc\"\"\"\n    ### BEGIN SOLUTION\n    return x + 1\n    ### END SOLUTION\n\nprint(f)"
    assert strip_solutions(source) == "def f(x):\n    \"\"\"doc\"\"\"\n    raise NotImplementedError()\n\nprint(f)"


@pytest.mark.parametrize("source", ["### BEGIN SOLUTION\nx = 1", "x = 1\n### END SOLUTION",
                                    "### BEGIN SOLUTION\n### BEGIN SOLUTION\n### END SOLUTION"])
def test_unbalanced_markers_are_errors(source):
    with pytest.raises(SolutionError):
        strip_solutions(source)


def test_graded_functions_skip_private_helpers():
    source = "def _helper():\n    pass\n\ndef rot_x(a):\n    ### BEGIN SOLUTION\n    pass\n    ### END SOLUTION\n"
    assert graded_functions(source) == ["rot_x"]
    assert graded_functions("def rot_x(a):\n    pass\n") == []


def test_release_check_passes_on_the_committed_tree(capsys):
    assert main(["release", "--check"]) == 0


def test_release_check_fails_when_stale(tmp_path, layout):
    copy = tmp_path / "kit"
    for folder in ("solutions", "assignments", "examples"):
        shutil.copytree(layout.root / folder, copy / folder, symlinks=True)
    nb = nbformat.read(copy / "solutions" / "01_rotations.ipynb", 4)
    nb.cells[0].source += "\n\nA new paragraph."
    (copy / "solutions" / "01_rotations.ipynb").write_text(normalized_text(nb))
    stale = stale_files(build_release(Layout(copy), load_course(Layout(copy))))
    assert copy / "assignments" / "01_rotations.ipynb" in stale
    assert main(["--root", str(copy), "release", "--check"]) == 1


@pytest.mark.parametrize("folder", ["solutions", "assignments"])
@pytest.mark.parametrize("name", NOTEBOOKS)
def test_notebooks_are_stored_cleared_and_stable(layout, folder, name):
    path = layout.root / folder / f"{name}.ipynb"
    text = path.read_text(encoding="utf-8")
    nb = nbformat.reads(text, as_version=4)
    nbformat.validate(nb)
    assert normalized_text(nb) == text, "not in the stable JSON form: run `make release`"
    for cell in nb.cells:
        if cell.cell_type == "code":
            assert cell.outputs == [] and cell.execution_count is None
    assert len({cell.id for cell in nb.cells}) == len(nb.cells)


@pytest.mark.parametrize("name", NOTEBOOKS)
def test_released_cells_keep_ids_and_name_their_functions(layout, rubrics, name):
    master = nbformat.read(layout.solution(name), 4)
    released = nbformat.read(layout.assignment(name), 4)
    assert [c.id for c in master.cells] == [c.id for c in released.cells]
    named = [f for c in released.cells for f in c.metadata.get("kinegrade", {}).get("functions", [])]
    assert named == [f.name for f in rubrics[name].functions]
    text = layout.assignment(name).read_text()
    assert "BEGIN SOLUTION" not in text and "END SOLUTION" not in text


@pytest.mark.parametrize("folder", ["solutions", "assignments"])
@pytest.mark.parametrize("name", NOTEBOOKS)
def test_notebooks_need_only_numpy_and_matplotlib(layout, folder, name):
    nb = nbformat.read(layout.root / folder / f"{name}.ipynb", 4)
    imported = set()
    for cell in nb.cells:
        if cell.cell_type != "code":
            continue
        for node in ast.walk(ast.parse(cell.source)):
            if isinstance(node, ast.Import):
                imported |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom):
                imported.add(node.module.split(".")[0])
    assert imported <= {"numpy", "matplotlib", "json", "pathlib", "math"}, imported


@pytest.mark.parametrize("name", NOTEBOOKS)
def test_conventions_are_stated_at_the_top(layout, name):
    intro = nbformat.read(layout.assignment(name), 4).cells[0].source
    for phrase in ("Right-handed", "column vectors", "Active", "radians", "[w, x, y, z]", "[x, y, z, w]"):
        assert phrase.lower() in intro.lower(), phrase


def test_headings_carry_the_lectures_terms(layout):
    headings = [line for name in NOTEBOOKS for c in nbformat.read(layout.assignment(name), 4).cells
                if c.cell_type == "markdown" for line in c.source.splitlines() if line.startswith("## ")]
    assert any("欧拉角" in h for h in headings) and any("四元数" in h or "Slerp" in h for h in headings)
    assert any("前向运动学" in h or "运动学树" in h for h in headings)


def test_public_fk_checks_come_from_pinocchio(layout, robots):
    import numpy as np

    from grader.kinematics.robots import pin_fk
    checks = json.loads((layout.data / "fk_checks.json").read_text())
    assert {c["robot"] for c in checks} >= {"ur5", "solo12", "panda"}
    for check in checks:
        rotations, translations = pin_fk(robots.model(check["robot"]), np.array(check["q"]))
        np.testing.assert_allclose(translations, check["translations"], atol=1e-9)
        np.testing.assert_allclose(rotations, check["rotations"], atol=1e-9)


def test_complete_example_student_is_the_masters(layout):
    for name in NOTEBOOKS:
        master = nbformat.read(layout.solution(name), 4)
        example = nbformat.read(layout.examples / "ada_complete" / f"{name}.ipynb", 4)
        assert [c.source for c in master.cells] == [c.source for c in example.cells]
        assert release_notebook(master).cells[0].source == example.cells[0].source


def test_exercises_without_graded_functions_are_stripped_too():
    master = nbformat.v4.new_notebook()
    master.cells = [nbformat.v4.new_code_cell("x = 1\n### BEGIN SOLUTION\ny = 2 * x\n### END SOLUTION\nprint(y)"),
                    nbformat.v4.new_code_cell("def _helper():\n    ### BEGIN SOLUTION\n    return 1\n    ### END SOLUTION")]
    released = release_notebook(master)
    assert released.cells[0].source == "x = 1\nraise NotImplementedError()\nprint(y)"
    assert released.cells[1].source == "def _helper():\n    raise NotImplementedError()"
    assert all("kinegrade" not in c.metadata for c in released.cells)


def test_the_public_tree_has_every_joint_type_and_a_free_flyer_below_its_root(layout):
    tree = json.loads((layout.data / "mixed_joints.json").read_text())
    types = {j["type"] for j in tree["joints"]}
    assert types >= {"spherical", "planar", "translation", "free_flyer", "revolute", "prismatic"}
    flyer = next(j for j in tree["joints"] if j["type"] == "free_flyer")
    assert flyer["parent"] >= 0 and tree["joints"][flyer["parent"]]["parent"] == -1
    assert "mixed_joints" in {c["robot"] for c in json.loads((layout.data / "fk_checks.json").read_text())}
