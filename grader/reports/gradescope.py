"""Gradescope's results.json: the schema every ``result.json`` follows, with the kit's own record under
``extra_data`` (from which gradebooks, merges and class reports are rebuilt).

Plain text throughout (``output_format`` "text"), every piece a student chose (a message, a file name, a
cell's exception, a value) written by ``reports/text.py``'s writer (:func:`~grader.reports.document.plain`
for a line, :func:`~grader.reports.text.visible` for a block). The tests, in notebook order:

- ``<notebook>`` (visible, no points): the notebook's status and message, its notes and the cells that
  raised, as feedback.md's section says them;
- ``<notebook>:<function>`` (visible, the function's points): how many cases passed, cases not run (counted)
  and the first failing case: a public one with its input, expected and received values; a hidden one with
  its label, the label mode's message (``CaseResult.label_message``: no error size, in every
  ``hidden_feedback`` mode) and its hint;
- ``<notebook>:<function> (hidden cases)`` (``after_published``, no points), only where ``hidden_feedback``
  keeps inputs: each failed hidden case's message, input, received (and expected) values.

The top-level ``output`` holds the total (raw, as ``score``; the course's late penalty beside it), the notes on
the whole submission (a renamed or nested notebook, a zip unpacked, stray files), each notebook's line, and the
sandbox it was graded in.
"""
from __future__ import annotations

from typing import Any

from ..model.results import CaseResult, FunctionResult, NotebookResult, StudentResult, points
from ..model.status import Status
from .document import plain
from .feedback import case_title, error_note, function_summary, not_run, notebook_notes
from .text import visible

__all__ = ["gradescope_json", "visible_message"]


def visible_message(case: CaseResult) -> str:
    """What a failed case may say in an always-visible test: a public case its message; a hidden one the
    message label mode gives it, whatever the rubric's ``hidden_feedback``."""
    return case.message if case.public else (case.label_message or case.message)


def _block(title: str, text: str) -> list[str]:
    """A titled block of lines (a value, a traceback), each indented: no line of it starts a line of the grader's."""
    return [f"{title}:", *(f"  {line}" for line in visible(text).rstrip("\n").split("\n"))] if text else []


def _first_failure(fn: FunctionResult) -> list[str]:
    failed = [c for c in fn.cases if not c.passed and c.ran]
    lines = [plain(line) for line in not_run(fn)]
    if not failed:
        return lines
    c = failed[0]
    head = f"First failing case: {plain(case_title(c))}: {plain(visible_message(c))}"
    if c.public and error_note(c):
        head += f" ({error_note(c)})"
    shown = [head] + ([f"Hint: {plain(c.hint)}"] if c.hint else [])
    if c.public:
        shown += [*_block("Input", c.inputs), *_block("Expected", c.expected), *_block("Received (yours)", c.received),
                  *_block("Your code raised (last lines)", c.traceback)]
    return shown + lines


def _hidden_detail(fn: FunctionResult) -> str:
    """Failed hidden cases with their inputs (and expected values), where the rubric's hidden_feedback keeps them."""
    out = []
    for c in fn.cases:
        if not c.public and not c.passed and c.inputs:
            note = f" ({error_note(c)})" if error_note(c) else ""
            hint = [f"Hint: {plain(c.hint)}"] if c.hint else []
            out.append("\n".join([f"{plain(c.label)}: {plain(c.message)}{note}", *hint, *_block("Input", c.inputs),
                                  *_block("Received", c.received), *_block("Expected", c.expected),
                                  *_block("Your code raised (last lines)", c.traceback)]))
    return "\n\n".join(out)


def _notebook_test(nb: NotebookResult) -> dict[str, Any]:
    lines = [f"{nb.name}: {points(nb.score)} / {points(nb.max_score)} ({nb.status})"]
    lines += [plain(nb.message)] if nb.message else []
    lines += [f"- {plain(item)}" for item in notebook_notes(nb)]
    return {"name": nb.name, "status": "passed" if nb.status is Status.GRADED else "failed",
            "output": "\n".join(lines), "output_format": "text", "tags": [nb.name], "visibility": "visible"}


def _function_tests(nb: NotebookResult, fn: FunctionResult) -> list[dict[str, Any]]:
    summary = function_summary(fn) if fn.cases else (plain(nb.message) if nb.message else "not tested")
    tests = [{"name": f"{nb.name}:{fn.name}", "score": fn.score, "max_score": fn.max_score,
              "status": "passed" if fn.cases and fn.passed == len(fn.cases) else "failed",
              "output": "\n".join([summary, *_first_failure(fn)]), "output_format": "text",
              "tags": [nb.name, fn.name], "visibility": "visible"}]
    detail = _hidden_detail(fn)
    if detail:  # only when the rubric's hidden_feedback keeps inputs: shown once grades are published
        tests.append({"name": f"{nb.name}:{fn.name} (hidden cases)", "score": 0.0, "max_score": 0.0,
                      "output": detail, "output_format": "text", "tags": [nb.name, fn.name, "hidden"],
                      "visibility": "after_published"})
    return tests


def _overview(result: StudentResult) -> str:
    # The raw total, as ``score`` is: Gradescope applies its own late policy to ``score``; the course's own
    # late penalty (in a local result.json) is said beside it, and applied by the gradebook.
    lines = [f"Total: {points(result.raw_shown_score)} / {points(result.max_score)}"]
    if result.late:
        lines += [f"After the course's late penalty: {points(result.shown_score)} / {points(result.max_score)} "
                  "(the gradebook's figure)"]
    lines += [f"Note: {plain(note)}" for note in result.extra_notes]
    lines += [f"{nb.name}: {points(nb.score)} / {points(nb.max_score)} ({nb.status})"
              + (f": {plain(nb.message)}" if nb.message else "") for nb in result.notebooks]
    where = "in the bubblewrap sandbox" if result.sandbox == "bubblewrap" else f"with sandbox {plain(result.sandbox)}"
    return "\n".join([*lines, f"Graded by kinegrade {result.grader_version} {where}."])


def gradescope_json(result: StudentResult) -> dict:
    """Gradescope's results.json schema, with the kit's fields under ``extra_data``."""
    tests = []
    for nb in result.notebooks:
        tests.append(_notebook_test(nb))
        for fn in nb.functions:
            tests += _function_tests(nb, fn)
    return {
        "score": result.score,
        "execution_time": result.execution_time,
        "output": _overview(result),
        "output_format": "text",
        "test_output_format": "text",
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
