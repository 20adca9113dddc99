"""Stage 5: the files people read: result.json, feedback.md / .html per student, gradebook.csv.

Every file is written atomically: its text goes to a staging folder beside the output folder
(never inside it), then is renamed into place, so the output folder never holds a partly written file.
"""
from __future__ import annotations

import contextlib
import json
import math
import os
import re
import tempfile
from pathlib import Path

from ..status import Status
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
    csv_text,
    html_page,
    markdown,
    plain,
)
from .results import CaseResult, FunctionResult, NotebookResult, StudentResult, notebook_names, points
from .words import count

__all__ = ["Writer", "gradescope_json", "grader_error_text", "feedback_document", "feedback_markdown", "feedback_html",
           "gradebook_csv", "summary_table", "read_result", "function_state", "not_run", "case_title", "error_text",
           "error_note", "diff_spans", "cell_error_text", "cell_error_texts", "MAX_FAILURES_SHOWN"]

MAX_FAILURES_SHOWN = 3


class Writer:
    """Atomic writes below one output folder."""

    def __init__(self, out: Path) -> None:
        self.out = out
        out.mkdir(parents=True, exist_ok=True)
        self.staging = out.parent / f".{out.name}.staging"
        try:
            self.staging.mkdir(exist_ok=True)
        except OSError:  # parent not writable: fall back to a hidden folder inside
            self.staging = out / ".staging"
            self.staging.mkdir(exist_ok=True)
        for leftover in self.staging.glob("*.tmp"):  # from a run that was killed mid-write
            leftover.unlink(missing_ok=True)

    def close(self) -> None:
        """Remove the staging folder if nothing is left in it (a killed run may leave files; they are
        cleared the next time)."""
        with contextlib.suppress(OSError):
            self.staging.rmdir()

    def write(self, relative: str, text: str) -> Path:
        target = self.out / relative
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=self.staging, suffix=".tmp")
        try:
            os.fchmod(fd, 0o644)
            # a lone surrogate that slipped through must not lose the file: it is written escaped
            with os.fdopen(fd, "w", encoding="utf-8", errors="backslashreplace", newline="") as f:
                f.write(text)
                f.flush()
                os.fsync(f.fileno())
            Path(tmp).replace(target)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        return target

    def write_student(self, result: StudentResult, *, feedback: bool = True) -> None:
        """result.json last: its presence marks the student's files as complete. grader-error.txt holds
        the grader's tracebacks when it failed on the student, and is removed when it no longer did.
        Without ``feedback`` (the feedback pages themselves failed) older pages are removed, not kept."""
        errors = grader_error_text(result)
        if errors:
            self.write(f"{result.student}/grader-error.txt", errors)
        else:
            (self.out / result.student / "grader-error.txt").unlink(missing_ok=True)
        if feedback:
            self.write(f"{result.student}/feedback.md", feedback_markdown(result))
            self.write(f"{result.student}/feedback.html", feedback_html(result))
        else:
            for name in ("feedback.md", "feedback.html"):
                (self.out / result.student / name).unlink(missing_ok=True)
        self.write(f"{result.student}/result.json", json.dumps(gradescope_json(result), indent=1, sort_keys=True) + "\n")


def grader_error_text(result: StudentResult) -> str:
    """The grader's tracebacks for the notebooks it failed on (empty when it failed on none)."""
    parts = [f"== {nb.name}: the grader failed ==\n{nb.grader_error}" for nb in result.notebooks if nb.grader_error]
    return "\n".join(parts)


def read_result(path: Path) -> StudentResult:
    """A StudentResult back from a result.json written by :func:`gradescope_json`."""
    data = json.loads(path.read_text(encoding="utf-8"))
    return StudentResult.from_json(data["extra_data"]["kinegrade"])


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


def _function_summary(fn: FunctionResult) -> str:
    if not fn.cases:
        return "not tested"
    public = sum(c.public for c in fn.cases)
    return f"{fn.passed}/{len(fn.cases)} cases passed ({public} public, {len(fn.cases) - public} hidden)"


def _first_failure(fn: FunctionResult) -> str:
    failed = [c for c in fn.cases if not c.passed and c.ran]
    lines = not_run(fn)
    if failed:
        c = failed[0]
        lines.insert(0, f"First failing case: {case_title(c)}: {c.message}" + (f"\nHint: {c.hint}" if c.hint else ""))
    return "\n".join(lines)


def not_run(fn: FunctionResult) -> list[str]:
    """Cases never run, as counts only: their labels, inputs and expected values stay out of feedback."""
    lines = []
    for reason in dict.fromkeys(c.message for c in fn.cases if not c.ran):
        group = [c for c in fn.cases if not c.ran and c.message == reason]
        public, hidden = sum(c.public for c in group), sum(not c.public for c in group)
        counts = " and ".join(count(n, f"{kind} case") for n, kind in ((public, "public"), (hidden, "hidden")) if n)
        lines.append(f"{counts} not run: {reason.removeprefix('not tested: ')}")
    return lines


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
            output = _function_summary(fn) if fn.cases else (nb.message or "not tested")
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
            "grader_version": result.grader_version, "result_key": result.key,
            "notebooks": {nb.name: {"score": nb.score, "max_score": nb.max_score, "status": nb.status,
                                    "message": nb.message} for nb in result.notebooks},
            "kinegrade": result.to_json(),
        },
    }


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
    blocks: list[Block] = [Heading(3, (Code(fn.signature or fn.name), f": {points(fn.score)} / {points(fn.max_score)}"),
                                   _anchor(nb.name, fn.name))]
    if state == "not implemented":
        return [*blocks, Para(("Not implemented yet: replace ", Code("raise NotImplementedError()"), " with your code."),
                              "failed")]
    if state == "not tested":
        reason = next((c.message for c in fn.cases), "")
        if nb.message and nb.message in reason:  # the notebook's reason is shown once, above
            return [*blocks, Para(("Not tested (see above).",), "failed")]
        return [*blocks, *(Para((f"{line}.",), "failed") for line in not_run(fn) or ["Not tested"])]
    failed = [c for c in fn.cases if not c.passed and c.ran]
    blocks.append(Para((f"{_function_summary(fn)}.",)))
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


def _notebook_blocks(nb: NotebookResult, pictures: dict[str, tuple[str, str]]) -> list[Block]:
    blocks: list[Block] = [Heading(2, f"{nb.name}: {points(nb.score)} / {points(nb.max_score)} ({nb.status})",
                                   _anchor(nb.name))]
    if nb.message:
        blocks.append(Para((nb.message,), "" if nb.status == Status.GRADED else "failed"))
    items = [("Note: ", n) for n in nb.notes] + cell_error_texts(nb.cell_errors)
    if items:
        blocks.append(Bullets(tuple(items)))
    # a notebook that was not graded gets no section per function: its reason above says it for all
    with_section = [fn for fn in nb.functions if function_state(fn) != "passed"] if nb.status == Status.GRADED else []
    if nb.functions:
        rows: list[tuple[Inline, ...]] = []
        for fn in nb.functions:
            name: Inline = Link(Code(fn.name), _anchor(nb.name, fn.name)) if fn in with_section else Code(fn.name)
            cases = "" if function_state(fn) == "not tested" and nb.status != Status.GRADED else _function_summary(fn)
            rows.append((name, f"{points(fn.score)} / {points(fn.max_score)}", _state_text(fn), cases))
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
        item: list = [Link(nb.name, _anchor(nb.name)), f": {points(nb.score)} / {points(nb.max_score)} ({nb.status})"]
        if failing and nb.status == Status.GRADED:
            item.append("; to look at: ")
            for k, fn in enumerate(failing):
                item += ([", "] if k else []) + [Link(Code(fn.name), _anchor(nb.name, fn.name))]
        contents.append(tuple(item))
    blocks: list[Block] = [Para(("Contents",), "note"), Bullets(tuple(contents)),
                           Para((f"Total: {points(result.shown_score)} / {points(result.max_score)}",), "total")]
    if result.extra_notes:
        blocks.append(Bullets(tuple((n,) for n in result.extra_notes)))
    for nb in result.notebooks:
        blocks += _notebook_blocks(nb, pictures)
    return Document(("Feedback for ", result.student), tuple(blocks))


def _pictures(result: StudentResult) -> dict[str, tuple[str, str]]:
    return {f"{nb.name}:{function}": (label, png) for nb in result.notebooks for function, label, png in nb.pictures}


def feedback_markdown(result: StudentResult) -> str:
    """Readable feedback: per notebook and function the points, what was tested, and what went wrong."""
    return markdown(feedback_document(result))


def feedback_html(result: StudentResult) -> str:
    """A self-contained page (no network needed): the Markdown's content, with pictures beside their case."""
    return html_page(feedback_document(result, _pictures(result)), nav=2)


def gradebook_csv(results: list[StudentResult]) -> str:
    """One row per student: student, one column per notebook (every notebook of ``results``), total,
    max_total, status (points as shown everywhere: two decimals; the total is the sum of the shown
    notebook scores)."""
    notebooks = notebook_names(results)
    rows = [["student", *notebooks, "total", "max_total", "status"]]
    for result in sorted(results, key=lambda r: r.student):
        scores = {nb.name: nb.score for nb in result.notebooks}
        rows.append([result.student, *(points(scores[n]) if n in scores else "" for n in notebooks),
                     points(result.shown_score), points(result.max_score), result.status])
    return csv_text(rows)


def summary_table(results: list[StudentResult]) -> str:
    """A plain-text table for the terminal, then the notes on files found under other names or in
    nested folders (the student should hear about them, and so should the instructor)."""
    notebooks = notebook_names(results)
    headers = ["student", *notebooks, "total", "status"]
    rows = []
    for r in sorted(results, key=lambda r: r.student):
        scores = {nb.name: f"{points(nb.score)}/{points(nb.max_score)}" for nb in r.notebooks}
        rows.append([plain(r.student), *(scores.get(n, "-") for n in notebooks),
                     f"{points(r.shown_score)}/{points(r.max_score)}", ", ".join(r.statuses)])
    widths = [max(len(h), *(len(row[i]) for row in rows)) if rows else len(h) for i, h in enumerate(headers)]
    lines = ["  ".join(h.ljust(w) for h, w in zip(headers, widths)).rstrip(), "  ".join("-" * w for w in widths)]
    lines += ["  ".join(c.ljust(w) for c, w in zip(row, widths)).rstrip() for row in rows]
    notes = [f"  {plain((r.student, ': ', note))}" for r in sorted(results, key=lambda r: r.student)
             for note in r.extra_notes]
    if notes:
        lines += ["", "notes:", *notes]
    return "\n".join(lines)
