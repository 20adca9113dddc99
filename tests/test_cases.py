"""Case generation: seeded, reproducible, public cases fixed, edge cases present."""
from __future__ import annotations

import numpy as np

from grader.judge.cases import GENERATORS, CaseContext, case_seed, generate_cases


def inputs(cases):
    return [np.concatenate([np.ravel(np.asarray(a, dtype=float)) for a in c.args if not isinstance(a, (str, dict))]
                           or [np.zeros(0)]) for c in cases]


def test_same_seed_same_cases_other_seed_other_cases(robots):
    ctx = CaseContext(robots)
    for function in ("rot_x", "matrix_to_euler", "quat_slerp", "transform_points"):
        a = generate_cases(function, 12, np.random.default_rng(case_seed("s", "ada", "n")), ctx)
        b = generate_cases(function, 12, np.random.default_rng(case_seed("s", "ada", "n")), ctx)
        c = generate_cases(function, 12, np.random.default_rng(case_seed("s", "bob", "n")), ctx)
        assert all(np.array_equal(x, y) for x, y in zip(inputs(a), inputs(b)))
        assert not all(np.array_equal(x, y) for x, y in zip(inputs(a), inputs(c)))
        public_a = [x for case, x in zip(a, inputs(a)) if case.public]
        public_c = [x for case, x in zip(c, inputs(c)) if case.public]
        assert public_a and all(np.array_equal(x, y) for x, y in zip(public_a, public_c))


def test_case_seed_mixes_all_three_parts():
    seeds = {case_seed(s, st, nb) for s in ("a", "b") for st in ("x", "y") for nb in ("1", "2")}
    assert len(seeds) == 8


def test_every_function_has_public_and_hidden_cases(robots):
    ctx = CaseContext(robots)
    for function in GENERATORS:
        cases = generate_cases(function, 6, np.random.default_rng(0), ctx)
        assert any(c.public for c in cases) and sum(not c.public for c in cases) >= 6, function
        assert len(generate_cases(function, 6, np.random.default_rng(0), ctx, public_only=True)) < len(cases)


def test_edge_cases_are_there(robots):
    ctx = CaseContext(robots)
    tags = {f: {t for c in generate_cases(f, 4, np.random.default_rng(0), ctx) for t in c.tags} for f in GENERATORS}
    assert {"gimbal"} <= tags["matrix_to_euler"]
    assert {"zero", "pi"} <= tags["rot_x"] and {"pi", "near_pi", "small"} <= tags["matrix_to_axis_angle"]
    assert {"near_pi", "pi"} <= tags["matrix_to_quat"] and {"antipodal", "equal", "flip"} <= tags["quat_slerp"]
    assert {"nonunit"} <= tags["quat_mul"] and {"invalid"} <= tags["quat_inv"] and {"batch"} <= tags["transform_points"]
    assert {"unseen", "synthetic", "shipped"} <= tags["forward_kinematics"]
    labels = {c.label for c in generate_cases("euler_to_matrix", 1, np.random.default_rng(0), ctx)}
    assert {"intrinsic XYZ", "extrinsic zxz"} <= labels
