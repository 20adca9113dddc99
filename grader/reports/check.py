"""What ``kinegrade check`` prints: the public cases of one notebook, said as the feedback says them
but shorter. An unimplemented function is one line; a notebook that could not run says why once."""
from __future__ import annotations

from ..model.results import FunctionResult, NotebookResult, points
from ..model.status import Status
from ..notebooks import failing_line
from .feedback import case_title, cell_error_texts, error_note, function_state

__all__ = ["check_lines", "summary_rows", "MAX_CASES_SHOWN"]

MAX_CASES_SHOWN = 2
_WIDTH = 110


def _compact(text: str) -> str:
    """A value on one line (whitespace collapsed), cut at a readable width."""
    line = " ".join(text.split())
    return line if len(line) <= _WIDTH else line[:_WIDTH - 3] + "..."


def _function_lines(fn: FunctionResult) -> list[str]:
    state = function_state(fn)
    head = f"  {'ok  ' if state == 'passed' else 'FAIL'} {fn.name:24s} {fn.passed}/{len(fn.cases)} public cases"
    if state == "passed":
        return [head]
    if state == "not implemented":
        return [head + ": not implemented yet"]
    failed = [c for c in fn.cases if not c.passed]
    if state == "not tested":
        return [head + f": {failed[0].message}" if failed else head + ": not tested"]
    lines = [head]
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
            lines.append(f"         {'raised at':10s}`{line}`")
    if len(failed) > MAX_CASES_SHOWN:
        lines.append(f"       ... and {len(failed) - MAX_CASES_SHOWN} more")
    return lines


def check_lines(label: str, nb: NotebookResult) -> list[str]:
    """The terminal lines for one checked notebook."""
    if nb.status != Status.GRADED:
        return [f"{label}: {nb.status}: {nb.message}"]
    lines = [f"{label}: {points(nb.score)} / {points(nb.max_score)} points on the public cases"]
    if nb.message:
        lines.append(f"  {nb.message}")
    lines += [f"  note: {n}" for n in nb.notes]
    lines += [f"  {text}" for text in cell_error_texts(nb.cell_errors)]
    for fn in nb.functions:
        lines += _function_lines(fn)
    return lines


def summary_rows(nb: NotebookResult) -> list[str]:
    """Markdown table rows for a CI job summary (one per function, or one for a notebook that did not run)."""
    if nb.status != Status.GRADED:
        return [f"| {nb.name} | ({nb.status}) | {nb.message.replace('|', '/')} | {points(0)} / {points(nb.max_score)} |"]
    rows = []
    for fn in nb.functions:
        ok = function_state(fn) == "passed"
        rows.append(f"| {nb.name} | `{fn.name}` | {fn.passed}/{len(fn.cases)} {'✅' if ok else '❌'} | "
                    f"{points(fn.score)} / {points(fn.max_score)} |")
    return rows
