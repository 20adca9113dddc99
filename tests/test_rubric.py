"""Rubric files: the shipped ones are consistent; every key is checked for type and range, and a broken
one is reported with its file, table and key."""
from __future__ import annotations

import re

import numpy as np
import pytest

from grader.course.defaults import FORBIDDEN_IMPORTS, FORBIDDEN_NAMES
from grader.course.registry import comparisons, load_checked_rubric, load_course_module
from grader.errors import RubricError
from grader.judge.compare import COMPARATORS, judge
from grader.kinematics import geometry as geo
from grader.model.cases import Case
from grader.rubric import DEFAULT_RUBRICS, FunctionRubric, load_rubric

HEAD = "notebook = 'x'\ntitle = 't'\ncourse_module = 'm'\n"
#: The course module whose oracle a rubric may name ('pinocchio'), as loading the course checks a rubric with it.
FK = load_course_module("grader.course.forward_kinematics", DEFAULT_RUBRICS / "03_forward_kinematics.toml")
FUNCTION = "[functions.f]\npoints = 1\ncompare = 'array'\n"


def test_shipped_rubrics(course, layout, refs):
    assert course.names == ("01_rotations", "02_quaternions", "03_forward_kinematics", "04_character_animation",
                            "05_inverse_kinematics")
    assert all(layout.solution(name).is_file() for name in course.names)
    for notebook in course.notebooks:
        rubric = notebook.rubric
        assert rubric.max_score == 100
        assert rubric.forbidden_imports == FORBIDDEN_IMPORTS
        assert rubric.forbidden_names == FORBIDDEN_NAMES  # the course's default
        assert rubric.limits.cpus == 1 and rubric.limits.cpu_seconds == 300
        assert rubric.limits.memory_mb == 2048 and rubric.limits.output_bytes == 2**20
        for function in rubric.functions:
            assert function.name in notebook.module.cases and f"{rubric.notebook}:{function.name}" in refs


def test_compare_names_are_the_comparators():
    assert comparisons() == tuple(COMPARATORS)
    assert {"array", "rotation", "quat_rotation", "fk_tree"} <= set(comparisons())


# (text after HEAD, table in the message, key, what the message says it must be)
BROKEN = [
    (FUNCTION + "hidden = 2.5\n", "[functions.f]", "hidden", "a whole number >= 0, got 2.5"),
    (FUNCTION + "hidden = -1\n", "[functions.f]", "hidden", "a whole number >= 0, got -1"),
    (FUNCTION + "hidden = true\n", "[functions.f]", "hidden", "a whole number >= 0, got True"),
    (FUNCTION + "diagnosed_share = 3.0\n", "[functions.f]", "diagnosed_share", "a number >= 0 and <= 1, got 3.0"),
    (FUNCTION + "diagnosed_share = -0.1\n", "[functions.f]", "diagnosed_share", "a number >= 0 and <= 1"),
    (FUNCTION + "tol = 0\n", "[functions.f]", "tol", "a number > 0, got 0"),
    (FUNCTION + "tol = 'small'\n", "[functions.f]", "tol", "a number > 0, got 'small'"),
    (FUNCTION + "angle_tol = -1e-6\n", "[functions.f]", "angle_tol", "a number > 0"),
    (FUNCTION + "timeout = 0\n", "[functions.f]", "timeout", "a number > 0"),
    (FUNCTION + "oracle = 'oracle'\n", "[functions.f]", "oracle", "one of 'reference', 'pinocchio'"),
    ("[functions.f]\npoints = -1\ncompare = 'array'\n", "[functions.f]", "points", "a number >= 0, got -1"),
    ("[functions.f]\npoints = '10'\ncompare = 'array'\n", "[functions.f]", "points", "a number >= 0, got '10'"),
    ("[functions.f]\npoints = 1\ncompare = 'nope'\n", "[functions.f]", "compare", "a built-in comparison ('array', 'scalar'"),
    ("[functions.f]\npoints = 1\ncompare = 3\n", "[functions.f]", "compare", "a built-in comparison ('array'"),
    ("[limits]\nmemory_mb = 'big'\n" + FUNCTION, "[limits]", "memory_mb", "a whole number >= 1, got 'big'"),
    ("[limits]\nprocesses = 0\n" + FUNCTION, "[limits]", "processes", "a whole number >= 1, got 0"),
    ("[limits]\ncpu_seconds = 1.5\n" + FUNCTION, "[limits]", "cpu_seconds", "a whole number >= 1, got 1.5"),
    ("[limits]\nnotebook_mb = 0\n" + FUNCTION, "[limits]", "notebook_mb", "a whole number >= 1, got 0"),
    ("[limits]\ncell_chars = '1k'\n" + FUNCTION, "[limits]", "cell_chars", "a whole number >= 1, got '1k'"),
    ("[limits]\ncpus = 0\n" + FUNCTION, "[limits]", "cpus", "a number >= 0.01 and <= 1024, got 0"),
    ("[limits]\ncpus = 'one'\n" + FUNCTION, "[limits]", "cpus", "a number >= 0.01 and <= 1024, got 'one'"),
    ("[limits]\ncpus = true\n" + FUNCTION, "[limits]", "cpus", "a number >= 0.01 and <= 1024, got True"),
    ("forbidden_names = 'numpy.linalg.inv'\n" + FUNCTION, "(top level)", "forbidden_names", "a list of dotted names"),
    ("forbidden_names = ['numpy']\n" + FUNCTION, "(top level)", "forbidden_names", "a list of dotted names"),
    ("forbidden_names = ['numpy.linalg.']\n" + FUNCTION, "(top level)", "forbidden_names", "a list of dotted names"),
    ("forbidden_names = ['a.b c']\n" + FUNCTION, "(top level)", "forbidden_names", "a list of dotted names"),
    ("cell_timeout = 0\n" + FUNCTION, "(top level)", "cell_timeout", "a number > 0, got 0"),
    ("notebook_timeout = -5\n" + FUNCTION, "(top level)", "notebook_timeout", "a number > 0"),
    ("forbidden_imports = 'scipy'\n" + FUNCTION, "(top level)", "forbidden_imports", "a list of module names"),
    ("forbidden_imports = ['scipy', 3]\n" + FUNCTION, "(top level)", "forbidden_imports", "a list of module names"),
]


@pytest.mark.parametrize("text,table,key,wanted", BROKEN, ids=[f"{b[2]}-{i}" for i, b in enumerate(BROKEN)])
def test_each_key_is_checked_for_type_and_range(tmp_path, text, table, key, wanted):
    path = tmp_path / "x.toml"
    path.write_text(HEAD + text)  # top-level keys in ``text`` come before its first table
    with pytest.raises(RubricError) as info:
        load_checked_rubric(path, FK)
    assert str(info.value).startswith(f"{path} {table} {key}: must be {wanted}"), str(info.value)


@pytest.mark.parametrize("text,pattern", [
    (HEAD + FUNCTION + "colour = 1\n", r"\[functions.f\]: unknown key 'colour'; allowed: points, compare, tol"),
    (HEAD + "colour = 1\n" + FUNCTION, r"\(top level\): unknown key 'colour'; allowed: notebook, title"),
    (HEAD + "[limits]\nram = 1\n" + FUNCTION, r"\[limits\]: unknown key 'ram'; allowed: memory_mb"),
    (HEAD + "[functions.f]\ncompare = 'array'\n", r"\[functions.f\]: `points` is required \(a number >= 0\)"),
    (HEAD + "[functions.f]\npoints = 1\n", r"\[functions.f\]: `compare` is required \(a built-in comparison \('array'"),
    ("title = 't'\ncourse_module = 'm'\n" + FUNCTION, r"\(top level\): `notebook` is required \(a non-empty string\)"),
    ("notebook = 'x'\ntitle = 't'\n" + FUNCTION, r"\(top level\): `course_module` is required"),
    (HEAD.replace("'t'", "''") + FUNCTION, r"\(top level\) title: must be a non-empty string, got ''"),
    (HEAD + "[functions]\nf = 3\n", r"\[functions.f\]: should be a table of keys, got 3"),
    (HEAD + "[functions.f]\npoints = 1\ncompare = 'array'\noracle = 'pinocchio'\n",
     r"\[functions.f\] oracle: 'pinocchio' computes FK .* needs compare = 'fk_tree', not 'array'"),
    ("notebook = 'x'\ntitle = 't'", r"needs a \[functions.<name>\] table"),
    ("notebook = [", "not valid TOML"),
])
def test_broken_rubrics_name_the_problem(tmp_path, text, pattern):
    path = tmp_path / "x.toml"
    path.write_text(text)
    with pytest.raises(RubricError, match=pattern) as info:
        load_checked_rubric(path, FK)
    assert str(path) in str(info.value)


def test_defaults_fill_in_and_values_in_range_are_kept(tmp_path):
    path = tmp_path / "x.toml"
    path.write_text(HEAD + "forbidden_imports = ['numpy']\n" + FUNCTION + "diagnosed_share = 1\ntol = 1e-3\n")
    rubric = load_rubric(path)
    assert rubric.forbidden_imports == ("numpy",) and rubric.cell_timeout == 30 and rubric.functions[0].hidden == 12
    assert rubric.forbidden_names == () and rubric.limits.cpus == 1.0  # no course default given: none
    assert rubric.functions[0].diagnosed_share == 1 and rubric.functions[0].tol == 1e-3
    assert (DEFAULT_RUBRICS / "01_rotations.toml").is_file()


def test_tol_means_what_the_rubric_comment_says():
    """For arrays ``tol`` is relative to the answer's size, for quaternions absolute, for rotations radians."""
    text = (DEFAULT_RUBRICS / "01_rotations.toml").read_text()
    assert re.search(r"tol \* \(1 \+ max \|expected\|\)", text) and "absolute otherwise" not in text
    case = Case("c", ())
    array = FunctionRubric("f", 1, "array", tol=1e-3)
    assert judge(case, np.array([100.0, 0.0]), np.array([100.05, 0.0]), array).passed  # 0.05 <= 1e-3 * 101
    assert not judge(case, np.array([100.0, 0.0]), np.array([100.2, 0.0]), array).passed
    assert not judge(case, np.array([0.0, 0.0]), np.array([0.002, 0.0]), array).passed  # 0.002 > 1e-3 * 1
    quat = FunctionRubric("f", 1, "quat_rotation", tol=1e-3)
    q = np.array([1.0, 0.0, 0.0, 0.0])
    near = np.array([np.cos(1e-3), np.sin(1e-3), 0.0, 0.0])  # entries off by up to 1e-3: absolute
    assert judge(case, q, -near, quat).passed and not judge(case, q, np.array([np.cos(3e-3), np.sin(3e-3), 0, 0]), quat).passed
    rotation = FunctionRubric("f", 1, "rotation", tol=1e-3)
    assert judge(case, np.eye(3), geo.elementary("z", 0.9e-3), rotation).passed
    assert not judge(case, np.eye(3), geo.elementary("z", 1.1e-3), rotation).passed


def test_forbidden_names_default_to_the_courses_and_a_rubric_list_replaces_them(tmp_path):
    path = tmp_path / "x.toml"
    course = {"forbidden_names": ("numpy.linalg.inv",)}
    path.write_text(HEAD + "[limits]\ncpus = 0.5\n" + FUNCTION)
    default = load_rubric(path, defaults=course)
    assert default.forbidden_names == ("numpy.linalg.inv",) and default.limits.cpus == 0.5
    assert load_rubric(path).forbidden_names == ()
    path.write_text(HEAD + "forbidden_names = ['matplotlib.transforms.Affine2D.rotate']\n" + FUNCTION)
    own = load_rubric(path, defaults=course)
    assert own.forbidden_names == ("matplotlib.transforms.Affine2D.rotate",)
    path.write_text(HEAD + "forbidden_names = []\n" + FUNCTION)
    assert load_rubric(path, defaults=course).forbidden_names == ()
