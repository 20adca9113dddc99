"""The gradebook: one row per student (gradebook.csv, and the table ``grade`` prints), one rubric per gradebook."""
from __future__ import annotations

from ..errors import UsageError
from ..model.results import StudentResult, notebook_names, points
from .document import csv_text, plain

__all__ = ["gradebook_csv", "summary_table", "check_same_rubrics"]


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


def check_same_rubrics(results: list[StudentResult]) -> None:
    """Refuse a gradebook whose rows were graded out of different maximum scores (different rubrics)."""
    seen: dict[str, dict[float, str]] = {}
    for result in results:
        for notebook, most in result.max_scores().items():
            seen.setdefault(notebook, {}).setdefault(most, result.student)
    mixed = {n: m for n, m in seen.items() if len(m) > 1}
    if mixed:
        detail = "; ".join(f"{n}: " + ", ".join(f"out of {most:g} ({student}, ...)" for most, student in sorted(m.items()))
                           for n, m in sorted(mixed.items()))
        raise UsageError(f"these results were graded with different rubrics and cannot share a gradebook ({detail}). "
                         f"Regrade every student with one rubric (`kinegrade grade ... --force`) or use another --out.")
