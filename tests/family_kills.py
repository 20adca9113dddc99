"""Which cases kill which mutant: the audit's mutants of a master function (and any other implementation given
as source), each judged on every one of the function's cases in this process, as ``kinegrade audit`` judges
them, recording every case it fails rather than the first.

A family of hidden cases earns its place when it kills a mutant, or a bug found in real code, that none of the
function's other cases kill (issue 23 item 4): :func:`kills_only_by` finds those.
"""
from __future__ import annotations

import ast
from collections.abc import Iterable
from dataclasses import dataclass

from grader import audit
from grader.course.protocol import CaseContext
from grader.engine.harness import call_in_process
from grader.grade import GradingContext
from grader.judge.compare import judge
from grader.judge.mutants import function_def, mutants_of
from grader.judge.references import trusted_namespace
from grader.model.cases import Case
from grader.notebooks import read_notebook

#: Seconds one call may take (a mutated loop bound can run away), as in the audit.
CALL_LIMIT = 5.0


@dataclass(frozen=True)
class Kills:
    """One implementation's failed cases: ``name`` (a mutant's change, or a real bug's name), and for a mutant
    its mutation operator."""

    name: str
    failed: frozenset[int]
    operator: str = ""


def kill_matrix(ctx: GradingContext, notebook: str, function: str, others: dict[str, str] | None = None,
                student: str = "audit", *, mutants: bool = True,
                independent: bool = False) -> tuple[list[Case], list[Kills]]:
    """The cases of ``function`` (one student's, as the audit draws them) and, for every mutant of its master
    (with its private helpers, as the audit mutates them) and every source in ``others`` (name -> cell that
    redefines the function over the master), the indices of the cases it fails; only ``others`` when not
    ``mutants``. Judged against the masters' answers, or the course module's independent ones when
    ``independent`` (a real bug's verdict, decided without the references under test)."""
    rubric = ctx.rubrics[notebook]
    frub = next(f for f in rubric.functions if f.name == function)
    nb = read_notebook(ctx.options.layout.solution(notebook))
    namespace = trusted_namespace(nb, notebook, f"kinegrade_family_{notebook}")
    sources = audit._sources(nb)
    helpers = audit._helpers(sources, function)
    originals = "\n\n".join(ast.unparse(function_def(sources[name], name)) for name in (function, *helpers))
    cases = ctx.cases(student, rubric)[function]
    module = ctx.course.module(notebook)
    if independent:
        case_ctx = CaseContext(ctx.robots)
        expected = [module.independent[function](case, case_ctx) for case in cases]
    else:
        expected = ctx.oracle(notebook).expected(frub, cases)
    codec = module.codecs.get(function, "numbers")
    implementations = [(f"{m.function} line {m.line} ({m.operator}): {m.change}", m.source, m.operator)
                       for name in (function, *helpers) for m in mutants_of(sources[name], name) if mutants]
    implementations += [(name, source, "") for name, source in (others or {}).items()]
    found = []
    for name, source, operator in implementations:
        space = dict(namespace)
        exec(compile(originals, f"<{function}>", "exec"), space)
        try:
            exec(compile(source, f"<{name}>", "exec"), space)
        except SyntaxError:
            found.append(Kills(name, frozenset(range(len(cases))), operator))
            continue
        got = call_in_process(space[function], cases, CALL_LIMIT, codec)
        failed = {i for i, (case, exp, value) in enumerate(zip(cases, expected, got))
                  if not judge(case, exp, value, frub, module.comparators).passed}
        found.append(Kills(name, frozenset(failed), operator))
    return cases, found


def kills_only_by(cases: list[Case], matrix: Iterable[Kills], family: frozenset[int], old: frozenset[int]) -> list[str]:
    """The implementations that fail a case of ``family`` and none of ``old``."""
    return [k.name for k in matrix if k.failed & family and not k.failed & old]
