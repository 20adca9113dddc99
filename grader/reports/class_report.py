"""The class report: score histograms, pass rates per function, frequent misconceptions, and the
students whose notebooks were not graded. Built from result files alone (``kinegrade report DIR``)."""
from __future__ import annotations

import html
from collections import Counter
from dataclasses import dataclass

import numpy as np

from ..status import Status
from .results import StudentResult, notebook_names

__all__ = ["ClassSummary", "summarize", "class_report_markdown", "class_report_html"]


@dataclass(frozen=True)
class ClassSummary:
    students: int
    scores: dict[str, list[float]]                          # notebook -> score of each student
    pass_rates: list[tuple[str, str, float, float, float]]  # notebook, function, mean share, full marks, cases
    misconceptions: list[tuple[str, str, int, str]]          # function, mistake, students who made it, hint
    not_graded: list[tuple[str, str, Status, str]]          # student, notebook, status, message


def summarize(results: list[StudentResult]) -> ClassSummary:
    scores = {n: [nb.score for r in results for nb in r.notebooks if nb.name == n] for n in notebook_names(results)}
    by_function: dict[tuple[str, str], list] = {}
    mistakes: Counter = Counter()
    hints: dict[str, str] = {}
    not_graded: list[tuple[str, str, Status, str]] = []
    for r in sorted(results, key=lambda r: r.student):
        for nb in r.notebooks:
            if nb.status is not Status.GRADED:
                not_graded.append((r.student, nb.name, nb.status, nb.message))
            for fn in nb.functions:
                by_function.setdefault((nb.name, fn.name), []).append(fn)
                for diagnosis, hint in {(c.diagnosis, c.hint) for c in fn.cases if c.diagnosis}:
                    mistakes[(fn.name, diagnosis)] += 1
                    hints[diagnosis] = hint
    pass_rates = []
    for (notebook, function), fns in by_function.items():
        share = float(np.mean([f.score / f.max_score for f in fns if f.max_score]))
        full = float(np.mean([f.cases != () and f.passed == len(f.cases) for f in fns]))
        cases = sum(f.passed for f in fns) / max(1, sum(len(f.cases) for f in fns))
        pass_rates.append((notebook, function, share, full, cases))
    ordered = sorted(mistakes.items(), key=lambda item: (-item[1], item[0]))
    return ClassSummary(len(results), scores, pass_rates, [(f, m, n, hints[m]) for (f, m), n in ordered], not_graded)


def _histogram_png(scores: list[float], title: str) -> str:
    import matplotlib.pyplot as plt

    from .pictures import figure_png

    fig, ax = plt.subplots(figsize=(4.5, 2.6))
    ax.hist(scores, bins=np.linspace(0, 100, 11).tolist(), color="tab:blue", edgecolor="white")
    ax.set(title=title, xlabel="score", ylabel="students", xlim=(0, 100))
    fig.tight_layout()
    return figure_png(fig)


def class_report_markdown(summary: ClassSummary) -> str:
    out = ["# Class report", "", f"{summary.students} students.", "", "## Scores", "",
           "| notebook | mean | median | min | max |", "|---|---:|---:|---:|---:|"]
    for notebook, scores in summary.scores.items():
        if scores:
            out.append(f"| {notebook} | {np.mean(scores):.1f} | {np.median(scores):.1f} | {min(scores):g} | {max(scores):g} |")
    out += ["", "## Pass rate per function", "",
            "| notebook | function | mean share of points | full marks | cases passed |", "|---|---|---:|---:|---:|"]
    out += [f"| {n} | `{f}` | {s:.0%} | {full:.0%} | {c:.0%} |" for n, f, s, full, c in summary.pass_rates]
    out += ["", "## Most frequent misconceptions", ""]
    if summary.misconceptions:
        out += ["| function | mistake | students | hint |", "|---|---|---:|---|"]
        out += [f"| `{f}` | {m} | {n} | {hint} |" for f, m, n, hint in summary.misconceptions]
    else:
        out.append("None recognised.")
    out += ["", "## Not graded", ""]
    if summary.not_graded:
        out += ["| student | notebook | status | reason |", "|---|---|---|---|"]
        out += [f"| {s} | {n} | {st} | {m.replace('|', '/')} |" for s, n, st, m in summary.not_graded]
    else:
        out.append("Every notebook of every student was graded.")
    return "\n".join(out) + "\n"


def class_report_html(summary: ClassSummary) -> str:
    h = html.escape
    out = ["<!DOCTYPE html>", "<html lang='en'><head><meta charset='utf-8'><title>Class report</title>",
           "<style>body{font-family:system-ui,sans-serif;max-width:64rem;margin:2rem auto;padding:0 1rem}"
           "table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:.2rem .5rem}</style></head><body>",
           f"<h1>Class report</h1><p>{summary.students} students.</p><h2>Scores</h2>"]
    for notebook, scores in summary.scores.items():
        if scores:
            png = _histogram_png(scores, notebook)
            out.append(f"<img alt='score histogram of {h(notebook)}' src='data:image/png;base64,{png}'>")
    out.append("<h2>Pass rate per function</h2><table><tr><th>notebook</th><th>function</th>"
               "<th>mean share of points</th><th>full marks</th><th>cases passed</th></tr>")
    out += [f"<tr><td>{h(n)}</td><td><code>{h(f)}</code></td><td>{s:.0%}</td><td>{full:.0%}</td><td>{c:.0%}</td></tr>"
            for n, f, s, full, c in summary.pass_rates]
    out.append("</table><h2>Most frequent misconceptions</h2>")
    if summary.misconceptions:
        out.append("<table><tr><th>function</th><th>mistake</th><th>students</th><th>hint</th></tr>")
        out += [f"<tr><td><code>{h(f)}</code></td><td>{h(m)}</td><td>{n}</td><td>{h(hint)}</td></tr>"
                for f, m, n, hint in summary.misconceptions]
        out.append("</table>")
    else:
        out.append("<p>None recognised.</p>")
    out.append("<h2>Not graded</h2>")
    if summary.not_graded:
        out.append("<table><tr><th>student</th><th>notebook</th><th>status</th><th>reason</th></tr>")
        out += [f"<tr><td>{h(s)}</td><td>{h(n)}</td><td>{h(st)}</td><td>{h(m)}</td></tr>" for s, n, st, m in summary.not_graded]
        out.append("</table>")
    else:
        out.append("<p>Every notebook of every student was graded.</p>")
    out.append("</body></html>")
    return "\n".join(out) + "\n"
