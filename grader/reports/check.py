"""What ``kinegrade check`` prints: the public cases of one notebook, said as the feedback says them
but shorter. An unimplemented function is one line; a notebook that could not run says why once.
Every line goes through :func:`~.document.plain` (text the student chose is shown as it is, on its own
line, its control characters as escapes); the CI job summary is Markdown, through :func:`~.document.markdown_blocks`."""
from __future__ import annotations

from ..model.results import FunctionResult, NotebookResult, points
from ..model.status import Status
from ..notebooks import failing_line
from .document import Code, Heading, Para, Table, Text, markdown_blocks, plain
from .feedback import case_title, cell_error_texts, error_note, function_state

__all__ = ["check_lines", "summary_markdown", "MAX_CASES_SHOWN"]

MAX_CASES_SHOWN = 2
_WIDTH = 110


def _compact(text: str) -> str:
    """A value on one line (whitespace collapsed, controls as escapes), cut at a readable width."""
    line = " ".join(plain(text).split())
    return line if len(line) <= _WIDTH else line[:_WIDTH - 3] + "..."


def _function_lines(fn: FunctionResult) -> list[Text]:
    state = function_state(fn)
    head = f"  {'ok  ' if state == 'passed' else 'FAIL'} {fn.name:24s} {fn.passed}/{len(fn.cases)} public cases"
    if state == "passed":
        return [head]
    if state == "not implemented":
        return [head + ": not implemented yet"]
    failed = [c for c in fn.cases if not c.passed]
    if state == "not tested":
        return [head + f": {failed[0].message}" if failed else head + ": not tested"]
    lines: list[Text] = [head]
    for case in failed[:MAX_CASES_SHOWN]:
        note = error_note(case)
        lines.append(f"       {case_title(case)}: {case.message}" + (f" ({note})" if note else ""))
        shown = (("input", case.inputs),) if case.joints else (
            ("input", case.inputs), ("expected", case.expected), ("received", case.received))
        for label, value in shown:
            if value:
                lines.append(f"         {label + ':':10s}{_compact(value)}")
        off = [(name, p, r) for name, p, r in case.joints if p > 1e-6 or r > 1e-4]
        if off:  # forward kinematics: the joints that are off, not the raw arrays
            text = "; ".join(f"{name} {p:.3g} m, {r:.3g}°" for name, p, r in off[:4])
            lines.append(f"         {'joints:':10s}{text}" + (f"; ... ({len(off) - 4} more)" if len(off) > 4 else ""))
        if case.hint:
            lines.append(f"         {'hint:':10s}{case.hint}")
        line = failing_line(case.traceback)
        if line:
            lines.append((f"         {'raised at':10s}", Code(line)))
    if len(failed) > MAX_CASES_SHOWN:
        lines.append(f"       ... and {len(failed) - MAX_CASES_SHOWN} more")
    return lines


def check_lines(label: str, nb: NotebookResult) -> list[str]:
    """The terminal lines for one checked notebook."""
    if nb.status != Status.GRADED:
        return [plain(f"{label}: {nb.status}: {nb.message}")]
    lines: list[Text] = [f"{label}: {points(nb.score)} / {points(nb.max_score)} points on the public cases"]
    if nb.message:
        lines.append(f"  {nb.message}")
    lines += [("  note: ", n) for n in nb.notes]
    lines += [("  ", *text) for text in cell_error_texts(nb.cell_errors)]
    for fn in nb.functions:
        lines += _function_lines(fn)
    return [plain(line) for line in lines]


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
                         f"{points(fn.score)} / {points(fn.max_score)}"))
    return markdown_blocks((Heading(2, "kinegrade check (public cases)"),
                            Table(("notebook", "function", "public cases", "points"), tuple(rows), numeric=(2, 3)),
                            Para((f"{earned} / {possible} points on the public cases.",), "total"),
                            Para(("Hidden cases are graded later.",))))
