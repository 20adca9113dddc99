"""Case generation: seeded, reproducible, public cases fixed, edge cases present."""
from __future__ import annotations

import json

import numpy as np
import pytest

from grader.course.cases import case_seed, generate_cases
from grader.course.protocol import CaseContext
from grader.model.cases import Case
from grader.model.values import encode_value


def text(case: Case) -> str:
    """Everything a case calls its function with, arrays, strings and robot trees alike, as JSON."""
    return json.dumps([case.label, encode_value(list(case.args)), encode_value(case.kwargs)], sort_keys=True)


@pytest.mark.parametrize("function", ["rot_x", "matrix_to_euler", "quat_slerp", "transform_points",
                                      "forward_kinematics"])
def test_same_seed_same_cases_other_seed_other_cases(robots, function, generators):
    ctx = CaseContext(robots)
    a, b, c = (generate_cases(generators[function], 12, np.random.default_rng(case_seed("s", student, "n")), ctx)
               for student in ("ada", "ada", "bob"))
    assert len(a) == len(b) == len(c) > 12
    assert [text(x) for x in a] == [text(x) for x in b]
    random_a, random_c = ([text(x) for x in cases if "random" in x.tags] for cases in (a, c))
    assert len(random_a) == len(random_c) >= 12
    differ = sum(x != y for x, y in zip(random_a, random_c, strict=True))
    assert differ >= len(random_a) // 2, f"only {differ} of {len(random_a)} random cases differ between students"
    public_a, public_c = ([text(x) for x in cases if x.public] for cases in (a, c))
    assert public_a and public_a == public_c


def test_case_seed_mixes_all_three_parts():
    seeds = {case_seed(s, st, nb) for s in ("a", "b") for st in ("x", "y") for nb in ("1", "2")}
    assert len(seeds) == 8


def test_every_function_has_public_and_hidden_cases(robots, generators):
    ctx = CaseContext(robots)
    for function in generators:
        cases = generate_cases(generators[function], 6, np.random.default_rng(0), ctx)
        assert any(c.public for c in cases) and sum(not c.public for c in cases) >= 6, function
        assert len(generate_cases(generators[function], 6, np.random.default_rng(0), ctx, public_only=True)) < len(cases)


def test_edge_cases_are_there(robots, generators):
    ctx = CaseContext(robots)
    tags = {f: {t for c in generate_cases(generators[f], 4, np.random.default_rng(0), ctx) for t in c.tags} for f in generators}
    assert {"gimbal"} <= tags["matrix_to_euler"]
    assert {"zero", "pi"} <= tags["rot_x"] and {"pi", "near_pi", "small"} <= tags["matrix_to_axis_angle"]
    assert {"near_pi", "pi"} <= tags["matrix_to_quat"] and {"antipodal", "equal", "flip"} <= tags["quat_slerp"]
    assert {"nonunit"} <= tags["quat_mul"] and {"invalid"} <= tags["quat_inv"] and {"batch"} <= tags["transform_points"]
    assert {"unseen", "synthetic", "shipped"} <= tags["forward_kinematics"]
    labels = {c.label for c in generate_cases(generators["euler_to_matrix"], 1, np.random.default_rng(0), ctx)}
    assert {"intrinsic XYZ", "extrinsic zxz"} <= labels


def test_the_seed_decides_only_the_random_part(robots, generators):
    """Every case not tagged random (public cases, edge families) is the same for every student; the random
    ones differ, and there are as many as the rubric asks."""
    ctx = CaseContext(robots)
    for function in generators:
        a = generate_cases(generators[function], 8, np.random.default_rng(case_seed("s", "ada", "n")), ctx)
        b = generate_cases(generators[function], 8, np.random.default_rng(case_seed("s", "bob", "n")), ctx)
        assert [c.label for c in a if "random" not in c.tags] == [c.label for c in b if "random" not in c.tags]
        assert len(a) == len(b), function
        for case, other in zip(a, b):
            assert (text(case) == text(other)) != ("random" in case.tags), (function, case.label)
        assert sum("random" in c.tags for c in a) >= 8, function


def test_every_family_case_is_fixed_and_hidden(robots, generators):
    ctx = CaseContext(robots)
    families = [c for f in generators for c in generate_cases(generators[f], 2, np.random.default_rng(0), ctx)
                if "family" in c.tags]
    assert len(families) > 500 and not any(c.public or "random" in c.tags for c in families)
    labels = {c.label for c in families}
    for expected in ("near gimbal lock (1e-13), ZYX (intrinsic)", "near gimbal lock (0.001), zxz (extrinsic)",
                     "gimbal lock, xyz (extrinsic), exact entries",
                     "angle pi - 1e-06 about a tilted axis with a negative component",
                     "q1 close to -q0, midway", "talos at its upper joint limits", "nearly singular, det < 0"):
        assert expected in labels, expected


def test_every_generator_yields_its_public_cases_first(generators):
    """`check` stops at the first hidden case (it must not build hidden robots), so order matters."""
    from grader.kinematics.robots import RobotLibrary

    ctx = CaseContext(RobotLibrary())
    for function, generator in generators.items():
        public = [row.public for row in generator.fixed(np.random.default_rng(0), ctx)]
        assert public == sorted(public, reverse=True) and public[0], function
        assert not any(row.public for row in generator.random(np.random.default_rng(0), 4, ctx)), function


def test_two_public_rows_with_one_label_are_refused(robots):
    """A public case is known by its label (its expected output in assignments/data is keyed by it)."""
    from grader.course.protocol import CaseGenerator, CaseRow
    from grader.errors import RubricError

    def fixed(rng, ctx):
        yield CaseRow("twice", (1.0,), public=True)
        yield CaseRow("twice", (2.0,), public=True)
    with pytest.raises(RubricError, match="two public rows of a case generator have the label 'twice'"):
        generate_cases(CaseGenerator(fixed, None), 0, np.random.default_rng(0), CaseContext(robots), public_only=True)


def test_public_labels_are_unique_for_every_function(robots, generators):
    ctx = CaseContext(robots)
    for function, generator in generators.items():
        labels = [c.label for c in generate_cases(generator, 0, np.random.default_rng(0), ctx, public_only=True)]
        assert len(labels) == len(set(labels)), function
