"""What ``kinegrade check`` prints: the public cases of one notebook, said as the feedback says them but shorter.

One line per function that passes; the functions not written yet share one line; per failing function one block:
its first failed cases with input, expected and received values, the error, the mistake's hint (once) and the
student's own line, then the self-checks that failed on it (each once, at the student's line, never inside the
notebook's ``check`` helper). A value too long for a line is cut between entries, never inside one, at the first
entry where expected and received differ, with an ellipsis; the feedback file (:func:`check_feedback`) has it
whole. Every line goes through :func:`~.document.plain` (text the student chose is shown as it is, its control
characters as escapes); the CI job summary is Markdown, through :func:`~.document.markdown_blocks`."""
from __future__ import annotations

import re
import textwrap

from ..layout import CHECK_FEEDBACK
from ..model.results import CaseResult, FunctionResult, NotebookResult, StudentResult, points
from ..model.status import Status
from ..notebooks import failing_line
from .document import Code, Heading, Inline, Para, Table, Text, markdown_blocks, plain
from .feedback import bonus_note, bonus_total, case_title, cell_error_text, error_note, feedback_markdown, function_state
from .words import count

__all__ = ["check_lines", "summary_markdown", "check_feedback", "fit", "MAX_CASES_SHOWN", "WIDTH", "CHECK_FEEDBACK",
           "MESSAGE_LINES"]


MAX_CASES_SHOWN = 2
#: The width a value is shown in after its label (the terminal's 110 columns less the indent and label).
WIDTH = 96
_ELLIPSIS = "…"
_ENTRY = re.compile(r"\S+")
_PENDING = "NotImplementedError"


def fit(value: str, other: str = "", width: int = WIDTH) -> tuple[str, bool]:
    """``value`` on one line (whitespace collapsed, controls as escapes) and whether it was cut: when longer than
    ``width``, a window of whole entries (never a number or a word cut) that starts just before the first entry
    where it differs from ``other`` (the value it is compared with), with an ellipsis where entries were left out."""
    line = " ".join(plain(value).split())
    if len(line) <= width:
        return line, False
    entries = _ENTRY.findall(line)
    theirs = _ENTRY.findall(" ".join(plain(other).split()))
    differs = next((k for k, (a, b) in enumerate(zip(entries, theirs)) if a != b), min(len(entries), len(theirs)))
    start = max(0, differs - 2) if differs < len(entries) else 0
    shown: list[str] = []
    used = len(_ELLIPSIS) + 1 if start else 0
    for entry in entries[start:]:
        if shown and used + len(entry) + 1 > width - len(_ELLIPSIS) - 1:
            break
        shown.append(entry)
        used += len(entry) + 1
    while start and start + len(shown) == len(entries) and used + len(entries[start - 1]) + 1 <= width - len(_ELLIPSIS) - 1:
        start -= 1  # the window reached the end with room to spare: more of what comes before
        shown.insert(0, entries[start])
        used += len(entries[start]) + 1
    head = f"{_ELLIPSIS} " if start else ""
    tail = f" {_ELLIPSIS}" if start + len(shown) < len(entries) else ""
    return head + " ".join(shown) + tail, True


def _case_lines(case: CaseResult, hint_shown: set[str]) -> tuple[list[Text], bool]:
    """A failed case's lines (title, values, hint unless already shown for this function, the student's line)
    and whether a value was cut."""
    note = error_note(case)
    lines: list[Text] = [f"       {case_title(case)}: {case.message}" + (f" ({note})" if note else "")]
    cut = False
    values = (("input", case.inputs, ""),) if case.joints else (
        ("input", case.inputs, ""), ("expected", case.expected, case.received), ("received", case.received, case.expected))
    for label, value, other in values:
        if value:
            text, was_cut = fit(value, other)
            cut = cut or was_cut
            lines.append(f"         {label + ':':10s}{text}")
    off = [(name, p, r) for name, p, r in case.joints if p > 1e-6 or r > 1e-4]
    if off:  # forward kinematics: the joints that are off, not the raw arrays
        text = "; ".join(f"{name} {p:.3g} m, {r:.3g}°" for name, p, r in off[:4])
        lines.append(f"         {'joints:':10s}{text}" + (f"; {_ELLIPSIS} ({len(off) - 4} more)" if len(off) > 4 else ""))
        cut = cut or len(off) > 4
    if case.hint and case.hint not in hint_shown:
        hint_shown.add(case.hint)
        lines.append(f"         {'hint:':10s}{case.hint}")
    line = failing_line(case.traceback)
    if line:
        lines.append((f"         {'your line:':10s} ", Code(line)))
    return lines, cut


#: At most this many lines of a failed self-check's message (the notebook's check helper says what, expected,
#: received and the tolerance on a line each).
MESSAGE_LINES = 5


def _self_check_lines(errors: list[dict], detailed: bool) -> tuple[list[Text], bool]:
    """The self-checks that failed on one function, and whether a message was cut; their message only when
    ``detailed`` (the public cases passed, so no block above shows values): each of its first lines fit to one
    terminal line, after the kit's indent and label, so that none starts a line of its own."""
    lines: list[Text] = []
    cut = False
    for err in errors:
        lines.append(("       self-check ", *_cell_error_head(err)))
        said = [line for line in str(err["evalue"]).splitlines() if line.strip()] if detailed else []
        for k, line in enumerate(said[:MESSAGE_LINES]):
            text, was_cut = fit(line)
            lines.append(f"         {'said:' if k == 0 else '':10s}{text}")
            cut = cut or was_cut
        if len(said) > MESSAGE_LINES:
            lines.append(f"         {'':10s}{_ELLIPSIS}")
            cut = True
    return lines, cut


def _cell_error_head(err: dict) -> tuple[Inline, ...]:
    """Which cell failed and at which line, without the exception's message (shown below it where needed)."""
    where = str(err.get("where") or f"cell {err['cell']}")
    at: tuple[Inline, ...] = (" at ", Code(str(err["line"]))) if err.get("line") else ()
    if err["ename"] == "AssertionError":
        return ("in ", where, " failed", *at)
    return ("in ", where, f" raised {err['ename']}", *at)


def _function_lines(fn: FunctionResult, errors: list[dict]) -> tuple[list[Text], bool]:
    state = function_state(fn)
    head = (f"  {'ok  ' if state == 'passed' else 'FAIL'} {fn.name:24s} {fn.passed}/{len(fn.cases)} public cases"
            f"{bonus_note(fn)}")
    if state == "passed":
        checks, cut = _self_check_lines(errors, detailed=True)
        return [head, *checks], cut
    if state == "not tested":
        failed = [c for c in fn.cases if not c.passed]
        return [head + (f": {failed[0].message}" if failed else ": not tested"), *_self_check_lines(errors, False)[0]], False
    lines: list[Text] = [head]
    cut = False
    hints: set[str] = set()
    failed = [c for c in fn.cases if not c.passed]
    for case in failed[:MAX_CASES_SHOWN]:
        more, was_cut = _case_lines(case, hints)
        lines += more
        cut = cut or was_cut
    if len(failed) > MAX_CASES_SHOWN:
        lines.append(f"       {_ELLIPSIS} and {count(len(failed) - MAX_CASES_SHOWN, 'more failing case')}")
        cut = True
    return lines + _self_check_lines(errors, detailed=False)[0], cut


def _by_function(nb: NotebookResult) -> tuple[dict[str, list[dict]], list[dict]]:
    """The notebook's failed cells by the graded function each is about, and those about none: of the functions
    a cell may be about (most likely first), the first that fails its public cases, else the first. A cell
    stopped by ``raise NotImplementedError()`` is left out when it calls a function not written yet (that
    function's line says it), else it is an exercise not done yet, among those about none."""
    states = {fn.name: function_state(fn) for fn in nb.functions}
    by: dict[str, list[dict]] = {}
    others = []
    for err in nb.cell_errors:
        about = [f for f in err.get("functions", ()) if f in states]
        if err["ename"] == _PENDING and any(states[f] == "not implemented" for f in about):
            continue
        if about and err["ename"] != _PENDING:
            culprit = next((f for f in about if states[f] != "passed"), about[0])
            by.setdefault(culprit, []).append(err)
        else:
            others.append(err)
    return by, others


def check_lines(label: str, nb: NotebookResult) -> tuple[list[str], bool]:
    """The terminal lines for one checked notebook, and whether any value was cut (the feedback file has it)."""
    if nb.status != Status.GRADED:
        return [plain(f"{label}: {nb.status}: {nb.message}")], False
    lines: list[Text] = [f"{label}: {points(nb.score)} / {points(nb.max_score)} points on the public cases{bonus_total(nb)}"]
    if nb.message:
        lines.append(f"  {nb.message}")
    lines += [("  note: ", n) for n in nb.notes]
    by, others = _by_function(nb)
    exercises = [err for err in others if err["ename"] == _PENDING]
    lines += [("  ", *cell_error_text(err)) for err in others if err["ename"] != _PENDING]
    if exercises:  # ungraded exercises (a line to complete) not done yet
        lines.append((f"  {count(len(exercises), 'cell')} still {'raises' if len(exercises) == 1 else 'raise'} ",
                      Code("NotImplementedError()"), " (an exercise to complete): ",
                      ", ".join(str(e.get("where") or f"cell {e['cell']}") for e in exercises)))
    pending = [fn.name for fn in nb.functions if function_state(fn) == "not implemented"]
    cut = False
    for fn in nb.functions:
        if fn.name not in pending:
            more, was_cut = _function_lines(fn, by.get(fn.name, []))
            lines += more
            cut = cut or was_cut
    if pending:
        wrapped = textwrap.wrap(", ".join(pending), 100, initial_indent="  not implemented yet: ",
                                subsequent_indent=" " * 8, break_on_hyphens=False)
        lines += wrapped
        lines += _self_check_lines([e for name in pending for e in by.get(name, [])], detailed=False)[0]
    return [plain(line) for line in lines], cut


def check_feedback(checked: list[NotebookResult], sandbox: str, version: str) -> str:
    """The feedback file of a check (Markdown): the feedback page of the public cases, every value whole."""
    result = StudentResult("your notebooks (public cases only)", tuple(checked), "public cases only", sandbox, "", version)
    return feedback_markdown(result)


def summary_markdown(checked: list[NotebookResult], earned: str, possible: str) -> str:
    """The CI job summary (Markdown): per notebook one row per function, or one for a notebook that did not run."""
    rows: list[tuple[Text, ...]] = []
    for nb in checked:
        if nb.status != Status.GRADED:
            rows.append((nb.name, f"({nb.status})", nb.message, f"{points(0)} / {points(nb.max_score)}"))
            continue
        for fn in nb.functions:
            ok = function_state(fn) == "passed"
            rows.append((nb.name, Code(fn.name), f"{fn.passed}/{len(fn.cases)} {'✅' if ok else '❌'}",
                         f"{points(fn.score)} / {points(fn.max_score)}{bonus_note(fn)}"))
    return markdown_blocks((Heading(2, "kinegrade check (public cases)"),
                            Table(("notebook", "function", "public cases", "points"), tuple(rows), numeric=(2, 3)),
                            Para((f"{earned} / {possible} points on the public cases.",), "total"),
                            Para(("Hidden cases are graded later.",))))
