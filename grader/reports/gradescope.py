"""Gradescope's results.json: the schema every ``result.json`` follows, with the kit's own record under
``extra_data`` (from which gradebooks, merges and class reports are rebuilt)."""
from __future__ import annotations

from ..model.results import FunctionResult, StudentResult, points
from .feedback import case_title, function_summary, not_run

__all__ = ["gradescope_json"]


def _first_failure(fn: FunctionResult) -> str:
    failed = [c for c in fn.cases if not c.passed and c.ran]
    lines = not_run(fn)
    if failed:
        c = failed[0]
        lines.insert(0, f"First failing case: {case_title(c)}: {c.message}" + (f"\nHint: {c.hint}" if c.hint else ""))
    return "\n".join(lines)


def _hidden_detail(fn: FunctionResult) -> str:
    """The inputs (and expected values) of failed hidden cases, where the rubric's hidden_feedback keeps them."""
    out = []
    for c in fn.cases:
        if not c.public and not c.passed and c.inputs:
            out.append(f"{c.label}: {c.message}\nInput:\n{c.inputs}\nReceived:\n{c.received}"
                       + (f"\nExpected:\n{c.expected}" if c.expected else ""))
    return "\n\n".join(out)


def gradescope_json(result: StudentResult) -> dict:
    """Gradescope's results.json schema, with the kit's fields under ``extra_data``."""
    tests = []
    for nb in result.notebooks:
        for fn in nb.functions:
            output = function_summary(fn) if fn.cases else (nb.message or "not tested")
            failure = _first_failure(fn)
            tests.append({
                "name": f"{nb.name}:{fn.name}", "score": fn.score, "max_score": fn.max_score,
                "status": "passed" if fn.cases and fn.passed == len(fn.cases) else "failed",
                "output": output + (f"\n{failure}" if failure else ""),
                "tags": [nb.name, fn.name], "visibility": "visible",
            })
            detail = _hidden_detail(fn)
            if detail:  # only when the rubric's hidden_feedback keeps inputs: shown once grades are published
                tests.append({"name": f"{nb.name}:{fn.name} (hidden cases)", "score": 0.0, "max_score": 0.0,
                              "output": detail, "tags": [nb.name, fn.name, "hidden"],
                              "visibility": "after_published"})
    lines = [f"{nb.name}: {points(nb.score)} / {points(nb.max_score)} ({nb.status})" + (f": {nb.message}" if nb.message else "")
             for nb in result.notebooks]
    return {
        "score": result.score,
        "execution_time": result.execution_time,
        "output": "\n".join(lines),
        "tests": tests,
        "extra_data": {
            "student": result.student, "max_score": result.max_score, "seed": result.seed_fingerprint,
            "sandbox": result.sandbox, "submission_hash": result.submission_hash,
            "grader_version": result.grader_version, "result_key": result.key.to_json(),
            "notebooks": {nb.name: {"score": nb.score, "max_score": nb.max_score, "status": nb.status,
                                    "message": nb.message} for nb in result.notebooks},
            "kinegrade": result.to_json(),
        },
    }
