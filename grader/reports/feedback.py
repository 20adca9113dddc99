"""Stage 5: the feedback page people read, feedback.md / .html per student, and the words it says a
result in (a function's state, a case's title, its error in degrees or metres), which the other reports use.
"""
from __future__ import annotations

import math
import re

from ..model.results import CaseResult, FunctionResult, NotebookResult, StudentResult, points
from ..model.status import Status
from .document import (
    Beside,
    Block,
    Bullets,
    Code,
    CodeBlock,
    Compare,
    Document,
    Fold,
    Heading,
    Inline,
    Link,
    Para,
    Picture,
    Span,
    Styled,
    Table,
    html_page,
    markdown,
)
from .late import late_explanation
from .words import count

__all__ = ["feedback_document", "feedback_markdown", "feedback_html", "function_state", "function_summary", "not_run",
           "notebook_notes", "bonus_note", "bonus_total",
           "case_title", "error_text", "error_note", "diff_spans", "cell_error_text", "cell_error_texts",
           "MAX_FAILURES_SHOWN"]

MAX_FAILURES_SHOWN = 3


def cell_error_text(err: dict) -> tuple[Inline, ...]:
    """A cell's exception as the student sees it: which cell, and for a failed check which line."""
    where = str(err.get("where") or f"cell {err['cell']}")
    line = str(err.get("line", ""))
    at: tuple[Inline, ...] = (" at ", Code(line)) if line else ()
    if err["ename"] == "AssertionError":
        return ("The check in ", where, " failed", *at, *((f" ({err['evalue']})",) if err["evalue"] else ()))
    return (f"{where[0].upper()}{where[1:]} raised {err['ename']}" + (f": {err['evalue']}" if err["evalue"] else ""), *at)


def cell_error_texts(errors: tuple[dict, ...]) -> list[tuple[Inline, ...]]:
    """One line per cell error; the cells that stopped at a function not written yet share one line."""
    pending = [e for e in errors if e["ename"] == "NotImplementedError"]
    lines = [cell_error_text(e) for e in errors if e["ename"] != "NotImplementedError"]
    if pending:
        lines.append((f"{count(len(pending), 'check cell')} stopped at a function not written yet (",
                      Code("raise NotImplementedError()"), ")"))
    return lines


def notebook_notes(nb: NotebookResult) -> list[tuple[Inline, ...]]:
    """What a notebook's section says below its message, one item each: the grader's notes on the run (files
    left out, output cut off, a cell interrupted), then the cells that raised. Gradescope's notebook test
    says the same."""
    return [("Note: ", n) for n in nb.notes] + cell_error_texts(nb.cell_errors)


def function_state(fn: FunctionResult) -> str:
    """``passed``, ``failed``, ``not implemented`` or ``not tested`` (no outputs came back)."""
    failed = [c for c in fn.cases if not c.passed]
    if not fn.cases or not any(c.ran for c in fn.cases):
        return "not tested"
    if not failed:
        return "passed"
    if len(failed) == len(fn.cases) and all(c.message.startswith("not implemented") for c in failed):
        return "not implemented"
    return "failed"


def function_summary(fn: FunctionResult) -> str:
    """How many of the function's cases passed, of how many public and hidden ones."""
    if not fn.cases:
        return "not tested"
    public = sum(c.public for c in fn.cases)
    return f"{fn.passed}/{len(fn.cases)} cases passed ({public} public, {len(fn.cases) - public} hidden)"


def not_run(fn: FunctionResult) -> list[str]:
    """Cases never run, as counts only: their labels, inputs and expected values stay out of feedback."""
    lines = []
    for reason in dict.fromkeys(c.message for c in fn.cases if not c.ran):
        group = [c for c in fn.cases if not c.ran and c.message == reason]
        public, hidden = sum(c.public for c in group), sum(not c.public for c in group)
        counts = " and ".join(count(n, f"{kind} case") for n, kind in ((public, "public"), (hidden, "hidden")) if n)
        lines.append(f"{counts} not run: {reason.removeprefix('not tested: ')}")
    return lines


def bonus_note(fn: FunctionResult) -> str:
    """What of a function's points are bonus (above the notebook's maximum), for its points: "" when none."""
    if not fn.bonus_max:
        return ""
    if fn.bonus_max >= fn.max_score:
        return " (bonus)"
    return f" (of them {points(fn.bonus_max)} bonus, {points(fn.bonus_score)} earned)"


def bonus_total(result: NotebookResult | StudentResult) -> str:
    """The bonus points earned, said after a total that counts them: "" when the rubric offers none."""
    if not result.bonus_max:
        return ""
    return f", with {points(result.bonus_score)} of {points(result.bonus_max)} bonus points"


def case_title(case: CaseResult) -> str:
    """The case's label with public/hidden said once (public labels may already say it)."""
    kind = "public" if case.public else "hidden"
    return case.label if f"({kind})" in case.label else f"{case.label} ({kind})"


def error_text(case: CaseResult) -> str:
    """The size of the error in the unit people think in: degrees for angles, metres for positions."""
    if case.error is None or not math.isfinite(case.error):
        return ""
    if case.unit == "rad":
        return f"{math.degrees(case.error):.3g}°"
    return f"{case.error:.3g} m" if case.unit == "m" else f"{case.error:.3g}"


_NUMBER = re.compile(r"-?(?:\d+\.?\d*(?:e[+-]?\d+)?|nan|inf)")


def diff_spans(left: str, right: str, tol: float = 1e-4) -> tuple[tuple[Span, ...], tuple[Span, ...]]:
    """Both texts as spans, the numbers that differ (entry by entry) marked; unmarked when the two
    do not have the same number of entries."""
    a, b = list(_NUMBER.finditer(left)), list(_NUMBER.finditer(right))
    if len(a) != len(b) or not a:
        return (Span(left),), (Span(right),)
    differs = []
    for x, y in zip(a, b):
        u, v = float(x.group()), float(y.group())
        same = (math.isnan(u) and math.isnan(v)) or u == v or abs(u - v) <= tol * max(1.0, abs(u))
        differs.append(not same)

    def spans(text: str, matches: list) -> tuple[Span, ...]:
        out, at = [], 0
        for m, marked in zip(matches, differs):
            out += [Span(text[at:m.start()]), Span(m.group(), marked)]
            at = m.end()
        out.append(Span(text[at:]))
        return tuple(s for s in out if s.text)

    return spans(left, a), spans(right, b)


def error_note(case: CaseResult) -> str:
    """The error in degrees or metres, when the message does not say it already."""
    error = error_text(case)
    if case.unit in ("rad", "m") and error and ("°" if case.unit == "rad" else " m") not in case.message:
        return f"error {error}"
    return ""


def _case_blocks(case: CaseResult) -> list[Block]:
    head: list = [Styled(case_title(case), "failed"), f": {case.message}"]
    if error_note(case):
        head.append(f" ({error_note(case)})")
    blocks: list[Block] = [Para(tuple(head))]
    if case.hint:
        blocks.append(Para((f"Hint: {case.hint}",), "hint"))
    values: list[Block] = [CodeBlock("Input", case.inputs)] if case.inputs else []
    if case.expected or case.received:
        left, right = diff_spans(case.expected, case.received)
        values.append(Compare("Expected", left, "Received (yours)", right))
    if case.joints:  # forward kinematics: per joint what is off; the arrays are folded away
        rows = tuple((name, f"{position:.4g}", f"{rotation:.3g}") for name, position, rotation in case.joints)
        blocks.append(Table(("joint", "position error (m)", "rotation error (°)"), rows, numeric=(1, 2)))
        if values:
            blocks.append(Fold("Input and full arrays (expected and yours)", tuple(values)))
    else:
        blocks += values
    if case.traceback:
        blocks.append(CodeBlock("Your code raised (last lines)", case.traceback.rstrip("\n")))
    return blocks


def _anchor(*parts: str) -> str:
    return "-".join(re.sub(r"[^A-Za-z0-9_]+", "-", p) for p in parts)


def _state_text(fn: FunctionResult) -> Styled:
    state = function_state(fn)
    return Styled({"passed": "✓ passed", "failed": "✗ failed", "not implemented": "✗ not implemented",
                   "not tested": "not tested"}[state], "passed" if state == "passed" else "failed")


def _function_blocks(nb: NotebookResult, fn: FunctionResult, picture: tuple[str, str] | None) -> list[Block]:
    state = function_state(fn)
    blocks: list[Block] = [Heading(3, (Code(fn.signature or fn.name), f": {points(fn.score)} / {points(fn.max_score)}"
                                       + bonus_note(fn)), _anchor(nb.name, fn.name))]
    if state == "not implemented":
        return [*blocks, Para(("Not implemented yet: replace ", Code("raise NotImplementedError()"), " with your code."),
                              "failed")]
    if state == "not tested":
        reason = next((c.message for c in fn.cases), "")
        if nb.message and nb.message in reason:  # the notebook's reason is shown once, above
            return [*blocks, Para(("Not tested (see above).",), "failed")]
        return [*blocks, *(Para((f"{line}.",), "failed") for line in not_run(fn) or ["Not tested"])]
    failed = [c for c in fn.cases if not c.passed and c.ran]
    blocks.append(Para((f"{function_summary(fn)}.",)))
    placed = False
    for case in failed[:MAX_FAILURES_SHOWN]:
        shown = None
        if picture is not None and picture[0] == case.label:
            shown, placed = Picture(picture[1], f"{fn.name}, {case.label}: expected and yours"), True
        blocks.append(Beside(tuple(_case_blocks(case)), shown))
    if len(failed) > MAX_FAILURES_SHOWN:
        blocks.append(Para((f"... and {len(failed) - MAX_FAILURES_SHOWN} more failing cases.",)))
    blocks += [Para((f"{line}.",)) for line in not_run(fn)]
    if picture is not None and not placed:
        blocks.append(Beside((Para((f"Picture of the case {picture[0]}.",)),),
                             Picture(picture[1], f"{fn.name}, {picture[0]}: expected and yours")))
    return blocks


def _notebook_blocks(result: StudentResult, nb: NotebookResult, pictures: dict[str, tuple[str, str]]) -> list[Block]:
    blocks: list[Block] = [Heading(2, f"{nb.name}: {points(result.final(nb))} / {points(nb.max_score)}{bonus_total(nb)} "
                                      f"({nb.status})", _anchor(nb.name))]
    blocks += [Para((late_explanation(m, nb.score),), "failed" if m.deducted else "note")
               for m in result.late if m.notebook == nb.name]
    if nb.message:
        blocks.append(Para((nb.message,), "" if nb.status == Status.GRADED else "failed"))
    items = notebook_notes(nb)
    if items:
        blocks.append(Bullets(tuple(items)))
    # a notebook that was not graded gets no section per function: its reason above says it for all
    with_section = [fn for fn in nb.functions if function_state(fn) != "passed"] if nb.status == Status.GRADED else []
    if nb.functions:
        rows: list[tuple[Inline, ...]] = []
        for fn in nb.functions:
            name: Inline = Link(Code(fn.name), _anchor(nb.name, fn.name)) if fn in with_section else Code(fn.name)
            cases = "" if function_state(fn) == "not tested" and nb.status != Status.GRADED else function_summary(fn)
            rows.append((name, f"{points(fn.score)} / {points(fn.max_score)}{bonus_note(fn)}", _state_text(fn), cases))
        blocks.append(Table(("function", "points", "result", "cases"), tuple(rows), numeric=(1,)))
    for fn in with_section:
        blocks += _function_blocks(nb, fn, pictures.get(f"{nb.name}:{fn.name}"))
    return blocks


def feedback_document(result: StudentResult, pictures: dict[str, tuple[str, str]] | None = None) -> Document:
    """The feedback page: total, contents, then per notebook its table and each function that did not
    pass. ``pictures``: ``notebook:function`` -> (case label, base64 PNG)."""
    pictures = pictures or {}
    contents = []
    for nb in result.notebooks:
        failing = [fn for fn in nb.functions if function_state(fn) != "passed"]
        late = " (late)" if result.deducted(nb.name) else ""
        item: list = [Link(nb.name, _anchor(nb.name)),
                      f": {points(result.final(nb))} / {points(nb.max_score)}{bonus_total(nb)} ({nb.status}){late}"]
        if failing and nb.status == Status.GRADED:
            item.append("; to look at: ")
            for k, fn in enumerate(failing):
                item += ([", "] if k else []) + [Link(Code(fn.name), _anchor(nb.name, fn.name))]
        contents.append(tuple(item))
    blocks: list[Block] = [Para(("Contents",), "note"), Bullets(tuple(contents)),
                           Para((f"Total: {points(result.shown_score)} / {points(result.max_score)}{bonus_total(result)}" + (
                               f" ({points(result.raw_shown_score)} before the late penalty)"
                               if result.shown_score != result.raw_shown_score else ""),), "total")]
    if result.extra_notes:
        blocks.append(Bullets(tuple((n,) for n in result.extra_notes)))
    for nb in result.notebooks:
        blocks += _notebook_blocks(result, nb, pictures)
    return Document(("Feedback for ", result.student), tuple(blocks))


def _pictures(result: StudentResult) -> dict[str, tuple[str, str]]:
    return {f"{nb.name}:{function}": (label, png) for nb in result.notebooks for function, label, png in nb.pictures}


def feedback_markdown(result: StudentResult) -> str:
    """Readable feedback: per notebook and function the points, what was tested, and what went wrong."""
    return markdown(feedback_document(result))


def feedback_html(result: StudentResult) -> str:
    """A self-contained page (no network needed): the Markdown's content, with pictures beside their case."""
    return html_page(feedback_document(result, _pictures(result)), nav=2)
