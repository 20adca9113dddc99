"""The gradebook: one row per student (gradebook.csv, and the table ``grade`` prints), one rubric per gradebook."""
from __future__ import annotations

from ..errors import UsageError
from ..model.results import StudentResult, notebook_names, points
from .document import csv_text, plain
from .late import late_summary

__all__ = ["gradebook_csv", "summary_table", "check_same_rubrics"]


def gradebook_csv(results: list[StudentResult]) -> str:
    """One row per student: student, one column per notebook (every notebook of ``results``) after the late
    penalty, total, max_total, status; then the raw scores beside them (``<notebook> raw``, ``raw_total``) and
    what the late policy did (``late``). Points as shown everywhere: two decimals; a total is the sum of the
    shown notebook scores. Where a rubric offers bonus points, ``bonus`` (after max_total) says how many of the
    raw total are bonus: a total may be above max_total."""
    notebooks = notebook_names(results)
    bonus = any(r.bonus_max for r in results)  # a course without bonus points keeps its columns
    rows = [["student", *notebooks, "total", "max_total", *(["bonus"] if bonus else []), "status",
             *(f"{n} raw" for n in notebooks), "raw_total", "late"]]
    for result in sorted(results, key=lambda r: r.student):
        final = {nb.name: points(result.final(nb)) for nb in result.notebooks}
        raw = {nb.name: points(nb.score) for nb in result.notebooks}
        rows.append([result.student, *(final.get(n, "") for n in notebooks), points(result.shown_score),
                     points(result.max_score), *([points(result.bonus_score)] if bonus else []), result.status,
                     *(raw.get(n, "") for n in notebooks), points(result.raw_shown_score),
                     "; ".join(late_summary(m) for m in result.late)])
    return csv_text(rows)


def summary_table(results: list[StudentResult]) -> str:
    """A plain-text table for the terminal (scores after the late penalty, with a ``late`` column when the
    policy took points from anyone), then the notes on files found under other names or in nested folders
    (the student should hear about them, and so should the instructor) and on late work."""
    notebooks = notebook_names(results)
    ordered = sorted(results, key=lambda r: r.student)
    late = any(r.shown_score != r.raw_shown_score for r in results)
    bonus = any(r.bonus_max for r in results)
    headers = ["student", *notebooks, "total", *(["late"] if late else []), *(["bonus"] if bonus else []), "status"]
    rows = []
    for r in ordered:
        scores = {nb.name: f"{points(r.final(nb))}/{points(nb.max_score)}" for nb in r.notebooks}
        deducted = r.raw_shown_score - r.shown_score
        rows.append([plain(r.student), *(scores.get(n, "-") for n in notebooks),
                     f"{points(r.shown_score)}/{points(r.max_score)}",
                     *([f"-{points(deducted)}" if deducted else ""] if late else []),
                     *([points(r.bonus_score)] if bonus else []), ", ".join(r.statuses)])
    widths = [max(len(h), *(len(row[i]) for row in rows)) if rows else len(h) for i, h in enumerate(headers)]
    lines = ["  ".join(h.ljust(w) for h, w in zip(headers, widths)).rstrip(), "  ".join("-" * w for w in widths)]
    lines += ["  ".join(c.ljust(w) for c, w in zip(row, widths)).rstrip() for row in rows]
    notes = [f"  {plain((r.student, ': ', note))}" for r in ordered for note in r.extra_notes]
    notes += [f"  {plain((r.student, ': late: ', late_summary(m)))}" for r in ordered for m in r.late]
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
