"""The fixed rows drawn once per process (``course/cases.py``): the same cases as drawn afresh, for every student
and notebook; the random rows still each student's own; nothing a grading does to its cases reaching the next;
and a generator, a context, the public-only choice or the cases' version that differs drawing its own rows."""
from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from grader.course import cases as cases_module
from grader.course.cases import generate_cases
from grader.course.protocol import CaseContext, CaseGenerator, CaseRow
from grader.errors import RubricError
from grader.grade import GradingContext, GradingOptions
from grader.kinematics.robots import RobotLibrary
from grader.model.cases import Case
from grader.model.values import encode_value

STUDENTS = ("ada", "bob", "chen")


def text(cases: list[Case]) -> list[str]:
    """Everything each case is (its label, values, public flag and tags) as JSON: arrays, dicts and trees alike."""
    return [json.dumps([c.label, encode_value(list(c.args)), encode_value(c.kwargs), c.public, list(c.tags)],
                       sort_keys=True) for c in cases]


def fresh(ctx: GradingContext, student: str, notebook: str, monkeypatch: pytest.MonkeyPatch) -> dict[str, list[Case]]:
    """The student's cases drawn as if no fixed row had been kept: a process's first drawing."""
    with monkeypatch.context() as m:
        m.setattr(cases_module, "_FIXED", cases_module._FixedRows())
        return ctx.cases(student, ctx.rubrics[notebook])


@pytest.mark.parametrize("public_only", [False, True])
def test_kept_fixed_rows_give_the_cases_drawn_afresh_for_every_student(layout, course, no_sandbox, monkeypatch,
                                                                         public_only):
    ctx = GradingContext(course, GradingOptions(layout, no_sandbox, seed="s", public_only=public_only))
    for notebook in course.names:
        for student in STUDENTS:
            kept = ctx.cases(student, ctx.rubrics[notebook])  # from the second student on, the kept rows
            again = fresh(ctx, student, notebook, monkeypatch)
            assert kept.keys() == again.keys()
            for function in kept:
                assert text(kept[function]) == text(again[function]), (notebook, function, student)


def test_random_rows_stay_each_students_own(layout, course, no_sandbox):
    ctx = GradingContext(course, GradingOptions(layout, no_sandbox, seed="s"))
    for notebook in course.names:
        drawn = {s: ctx.cases(s, ctx.rubrics[notebook]) for s in STUDENTS}
        for function in drawn[STUDENTS[0]]:
            random = {s: text([c for c in drawn[s][function] if "random" in c.tags]) for s in STUDENTS}
            fixed = {s: text([c for c in drawn[s][function] if "random" not in c.tags]) for s in STUDENTS}
            assert len({json.dumps(f) for f in fixed.values()}) == 1, (notebook, function)
            if random[STUDENTS[0]]:
                assert len({json.dumps(r) for r in random.values()}) == len(STUDENTS), (notebook, function)


def test_what_one_grading_does_to_its_cases_reaches_no_other(layout, course, no_sandbox, monkeypatch):
    monkeypatch.setattr(cases_module, "_FIXED", cases_module._FixedRows())
    ctx = GradingContext(course, GradingOptions(layout, no_sandbox, seed="s"))
    for notebook in course.names:
        said = {}
        for student in ("ada", "bob"):  # ada's fixed rows are drawn, bob's come from those kept
            drawn = ctx.cases(student, ctx.rubrics[notebook])
            said[student] = {f: text(c) for f, c in drawn.items()}
            for rows in drawn.values():  # every array, list and dict of the cases changed where it stands
                for case in rows:
                    _scribble(case.args)
                    _scribble(case.kwargs)
        for student in ("ada", "bob"):
            assert {f: text(c) for f, c in ctx.cases(student, ctx.rubrics[notebook]).items()} == said[student], notebook


def _scribble(value: object) -> None:
    if isinstance(value, np.ndarray) and value.dtype.kind == "f" and value.flags.writeable:
        value[...] = 1234.5
    elif isinstance(value, list):
        value.append("scribbled")
        for item in value[:-1]:
            _scribble(item)
    elif isinstance(value, dict):
        for item in list(value.values()):
            _scribble(item)
        value["scribbled"] = 1
    elif isinstance(value, tuple):
        for item in value:
            _scribble(item)


class Counting:
    """A generator's fixed part that counts how often it is drawn; ``fail`` raises instead, once."""

    def __init__(self, fail: bool = False) -> None:
        self.calls, self.fail = 0, fail

    def __call__(self, rng: np.random.Generator, ctx: CaseContext):  # type: ignore[no-untyped-def]
        self.calls += 1
        if self.fail:
            self.fail = False
            raise RubricError("broken on purpose")
        yield CaseRow("public", (rng.normal(size=3),), public=True)
        yield CaseRow("hidden", (rng.normal(size=3),))


def test_a_generator_is_drawn_once_and_anything_that_differs_draws_again(robots, monkeypatch):
    monkeypatch.setattr(cases_module, "_FIXED", cases_module._FixedRows())
    fixed = Counting()
    generator = CaseGenerator(fixed, lambda rng, n, ctx: (CaseRow(f"r{i}", (rng.normal(),)) for i in range(n)))
    ctx = CaseContext(robots)
    a = generate_cases(generator, 2, np.random.default_rng(1), ctx)
    b = generate_cases(generator, 2, np.random.default_rng(2), ctx)
    # once for the constant seed (kept), once per grading stream (its draws are dropped: the random rows follow them)
    assert fixed.calls == 1 + 2
    assert text(a)[:2] == text(b)[:2] and text(a)[2:] != text(b)[2:]
    calls = fixed.calls
    generate_cases(generator, 2, np.random.default_rng(1), ctx, public_only=True)
    assert fixed.calls == calls + 1  # public only: its own rows
    generate_cases(generator, 2, np.random.default_rng(1), CaseContext(RobotLibrary(shipped=ctx.data)))
    assert fixed.calls == calls + 1 + 2  # another robot library
    generate_cases(generator, 2, np.random.default_rng(1), dataclasses.replace(ctx, data=ctx.data / "elsewhere"))
    assert fixed.calls == calls + 1 + 2 + 2  # another data folder
    generate_cases(dataclasses.replace(generator), 2, np.random.default_rng(1), ctx)
    assert fixed.calls == calls + 1 + 2 + 2 + 1  # an equal generator is the same one: only its grading stream
    monkeypatch.setattr(cases_module, "CASES_VERSION", cases_module.CASES_VERSION + 1)
    generate_cases(generator, 2, np.random.default_rng(1), ctx)
    assert fixed.calls == calls + 1 + 2 + 2 + 1 + 2  # other cases' version


def test_a_generator_that_raised_is_drawn_again(robots, monkeypatch):
    monkeypatch.setattr(cases_module, "_FIXED", cases_module._FixedRows())
    fixed = Counting(fail=True)
    generator = CaseGenerator(fixed)
    with pytest.raises(RubricError, match="broken on purpose"):
        generate_cases(generator, 0, np.random.default_rng(1), CaseContext(robots))
    assert [c.label for c in generate_cases(generator, 0, np.random.default_rng(1), CaseContext(robots))] == [
        "public", "hidden"]


def test_a_clips_legs_are_cut_once_and_each_caller_gets_its_own_copy(layout):
    """pin_foot's windows of a clip (``legs_clip``, kept per process): the same values as cut afresh, and what one
    caller writes into its copy reaches no later one."""
    from grader.course import inverse_kinematics as ik

    ik._legs_clip.cache_clear()
    first = ik.legs_clip(layout.data, "walk60", 41, 37)
    kept = ik.legs_clip(layout.data, "walk60", 41, 37)
    assert ik._legs_clip.cache_info().hits == 1
    ik._legs_clip.cache_clear()
    afresh = ik.legs_clip(layout.data, "walk60", 41, 37)
    for got in (first, kept):
        assert [got[0][k] for k in ("names", "parents", "channels")] == [afresh[0][k] for k in ("names", "parents", "channels")]
        assert all(np.array_equal(a, b) for a, b in zip((got[0]["offsets"], *got[1:]), (afresh[0]["offsets"], *afresh[1:])))
    first[1][:] = 0.0
    first[2][:] = 0.0
    first[0]["offsets"][:] = 0.0
    first[0]["names"].append("scribbled")
    first[0]["channels"][0].append("scribbled")
    again = ik.legs_clip(layout.data, "walk60", 41, 37)
    assert again[0]["names"] == afresh[0]["names"] and again[0]["channels"] == afresh[0]["channels"]
    assert np.array_equal(again[1], afresh[1]) and np.array_equal(again[2], afresh[2])
    assert np.array_equal(again[0]["offsets"], afresh[0]["offsets"])
