"""`kinegrade audit`: mutants of the masters, judged on the hidden cases; the shipped cases kill at least
95% of the non-equivalent mutants of every function."""
from __future__ import annotations

import warnings

import numpy as np
import pytest
from helpers import GRADED, NOTEBOOKS

from grader.audit import Verdict, audit, audit_markdown, audit_table
from grader.cli import main
from grader.course.cases import generate_cases
from grader.course.protocol import CaseContext
from grader.grade import GradingContext, GradingOptions
from grader.judge.compare import judge
from grader.judge.mutants import mutants_of

SOURCE = '''
def f(R, q, n):
    """docstring"""
    u = q / np.linalg.norm(q)
    if n > 1e-12:
        a = np.arctan2(R[2, 1], R[1, 1])
    return R.T @ u, -a
'''


def test_the_mutator_makes_the_mistakes_students_make():
    changes = {(m.operator, m.change) for m in mutants_of(SOURCE, "f")}
    for expected in [("dropped normalization", "q / np.linalg.norm(q) -> q"),
                     ("norm squared for norm", "np.linalg.norm(q) -> np.dot(q, q)"),
                     ("comparison operator", "n > 1e-12 -> n >= 1e-12"),
                     ("arctan for arctan2", "np.arctan2(R[2, 1], R[1, 1]) -> np.arctan(R[2, 1] / R[1, 1])"),
                     ("swapped arguments", "np.arctan2(R[2, 1], R[1, 1]) -> np.arctan2(R[1, 1], R[2, 1])"),
                     ("swapped indices", "R[2, 1] -> R[1, 2]"), ("off by one", "2 -> 3"),
                     ("transpose", "R.T -> R"), ("swapped product", "R.T @ u -> u @ R.T"),
                     ("sign flip", "-a -> a"), ("branch never taken", "if n > 1e-12: -> if False:")]:
        assert expected in changes, expected
    assert not any("docstring" in c for _, c in changes)
    sources = [m.source for m in mutants_of(SOURCE, "f")]
    assert len(set(sources)) == len(sources) and all(compile(s, "m", "exec") for s in sources)
    assert [m.index for m in mutants_of(SOURCE, "f")] == list(range(len(sources)))  # a fixed order


@pytest.mark.slow  # seconds of computing: make test-fast leaves it out
def test_the_masters_pass_the_independent_check(layout, sandbox, course):
    """scipy, Pinocchio and other formulas agree with every master on dense random and edge inputs."""
    ctx = GradingContext(course, GradingOptions(layout, sandbox, seed="independent"))
    warnings.simplefilter("ignore")
    for notebook, rubric in ctx.rubrics.items():
        module = ctx.course.module(notebook)
        oracle, comparators, case_ctx = ctx.oracle(notebook), module.comparators, CaseContext(ctx.robots)
        for function in rubric.functions:
            generator = module.cases[function.name]
            cases = generate_cases(generator, 40, np.random.default_rng(5), case_ctx)
            for case, got in zip(cases, oracle.expected(function, cases)):
                want = module.independent[function.name](case, case_ctx)
                assert judge(case, want, got, function, comparators).passed, (function.name, case.label)


@pytest.mark.slow  # judges every mutant of every function of a notebook: a minute for all of them
@pytest.mark.parametrize("notebook", NOTEBOOKS)  # one notebook a test: xdist's processes share the work
def test_the_hidden_cases_kill_95_percent_of_every_functions_mutants(layout, sandbox, course, notebook):
    functions = [name.split(":")[1] for name in GRADED if name.startswith(f"{notebook}:")]
    shipped = audit(GradingContext(course, GradingOptions(layout, sandbox, seed="audit-test")), only=functions)
    assert [r.function for r in shipped] == functions
    assert sum(len(r.outcomes) for r in shipped) > 1000 * len(functions) / len(GRADED)  # over 1000 in all
    weak = {r.function: f"{100 * r.score:.1f}%: " + "; ".join(o.mutant.change for o in r.gaps)
            for r in shipped if r.score < 0.95}
    assert not weak, weak
    # most mutants are real mistakes: "equivalent" must not be where the mutants go to hide
    assert sum(r.count(Verdict.EQUIVALENT) for r in shipped) < 0.15 * sum(len(r.outcomes) for r in shipped)


@pytest.mark.slow
def test_weak_cases_are_reported_as_gaps(layout, sandbox, course):
    """With the public cases only, mutants survive that the dense test shows to be wrong."""
    ctx = GradingContext(course, GradingOptions(layout, sandbox, seed="audit-test", public_only=True))
    results = audit(ctx, only=["matrix_to_euler", "quat_slerp"])
    assert all(r.score < 0.95 and r.gaps for r in results)
    text = audit_markdown(results)
    assert "## Surviving non-equivalent mutants" in text and results[0].gaps[0].mutant.change in text
    assert "gap: matrix_to_euler" in audit_table(results)


def test_audit_command_writes_the_report(tmp_path, capsys):
    out = tmp_path / "audit.md"
    assert main(["audit", "--function", "quat_inv", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "quat_inv" in printed and "mutation score" in printed
    assert out.read_text().startswith("# Mutation audit of the hidden cases")
    assert main(["audit", "--function", "no_such_function"]) == 2
    assert "not a graded function" in capsys.readouterr().err
