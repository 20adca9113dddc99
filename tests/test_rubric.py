"""Rubric files: the shipped ones are consistent, a broken one is reported with file and key."""
from __future__ import annotations

import pytest

from grader.errors import RubricError
from grader.judge.cases import GENERATORS
from grader.layout import NOTEBOOKS
from grader.rubric import DEFAULT_FORBIDDEN, DEFAULT_RUBRICS, load_rubric


def test_shipped_rubrics(rubrics, refs):
    assert list(rubrics) == list(NOTEBOOKS)
    for rubric in rubrics.values():
        assert rubric.max_score == 100
        assert rubric.forbidden_imports == DEFAULT_FORBIDDEN
        assert rubric.limits.memory_mb == 2048 and rubric.limits.output_bytes == 2**20
        for function in rubric.functions:
            assert function.name in GENERATORS and function.name in refs


@pytest.mark.parametrize("text,pattern", [
    ("notebook = 'x'\ntitle = 't'\n[functions.f]\npoints = 1\ncompare = 'nope'", "compare = 'nope' is unknown"),
    ("notebook = 'x'\ntitle = 't'\n[functions.f]\npoints = -1\ncompare = 'array'", "points must be a non-negative"),
    ("notebook = 'x'\ntitle = 't'\n[functions.f]\npoints = 1\ncompare = 'array'\ncolour = 1", "unknown key 'colour'"),
    ("notebook = 'x'\ntitle = 't'\n[functions.f]\ncompare = 'array'", "needs at least `points`"),
    ("notebook = 'x'\ntitle = 't'", r"needs a \[functions.<name>\] table"),
    ("notebook = [", "not valid TOML"),
    ("notebook = 'x'\ntitle = 't'\n[limits]\nmemory_mb = 'big'\n[functions.f]\npoints = 1\ncompare = 'array'",
     r"\[limits\]: memory_mb must be a non-negative number"),
])
def test_broken_rubrics_name_the_problem(tmp_path, text, pattern):
    path = tmp_path / "x.toml"
    path.write_text(text)
    with pytest.raises(RubricError, match=pattern) as info:
        load_rubric(path)
    assert str(path) in str(info.value) or "TOML" in str(info.value)


def test_defaults_fill_in(tmp_path):
    path = tmp_path / "x.toml"
    path.write_text("notebook = 'x'\ntitle = 't'\nforbidden_imports = ['numpy']\n[functions.f]\npoints = 2\ncompare = 'array'")
    rubric = load_rubric(path)
    assert rubric.forbidden_imports == ("numpy",) and rubric.cell_timeout == 30 and rubric.functions[0].hidden == 12
    assert (DEFAULT_RUBRICS / "01_rotations.toml").is_file()
