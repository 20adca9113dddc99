"""The class report: score histograms, pass rates per function, frequent misconceptions, and the
students whose notebooks were not graded. Built from result files alone (``kinegrade report DIR``)."""
from __future__ import annotations

import re
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from ..model.results import StudentResult, notebook_names, points
from ..model.status import Status
from .document import Block, Code, Document, Heading, Link, Para, Picture, Table, html_page, markdown
from .store import Writer
from .words import plural

__all__ = ["ClassSummary", "summarize", "class_report_document", "class_report_markdown", "class_report_html",
           "write_class_report"]


@dataclass(frozen=True)
class ClassSummary:
    students: int
    scores: dict[str, list[float]]                          # notebook -> score of each student
    pass_rates: list[tuple[str, str, float, float, float]]  # notebook, function, mean share, full marks, cases
    misconceptions: list[tuple[str, str, int, str]]          # function, mistake, students who made it, hint
    not_graded: list[tuple[str, str, Status, str]]          # student, notebook, status, message
    blank: list[tuple[str, str]]                            # student, notebook handed in as released
    #: notebook -> (bonus points offered, bonus points earned by each student), for notebooks that offer some
    bonus: dict[str, tuple[float, list[float]]] = field(default_factory=dict)
    #: (notebook, function) -> the bonus points among its points
    bonus_functions: dict[tuple[str, str], float] = field(default_factory=dict)


def summarize(results: list[StudentResult]) -> ClassSummary:
    scores = {n: [nb.score for r in results for nb in r.notebooks if nb.name == n] for n in notebook_names(results)}
    by_function: dict[tuple[str, str], list] = {}
    mistakes: Counter = Counter()
    hints: dict[str, str] = {}
    not_graded: list[tuple[str, str, Status, str]] = []
    blank: list[tuple[str, str]] = []
    for r in sorted(results, key=lambda r: r.student):
        for nb in r.notebooks:
            if nb.status is Status.BLANK:  # says nothing of how hard a function is: kept out of the rates
                blank.append((r.student, nb.name))
                continue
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
    bonus = {n: (max(nb.bonus_max for r in results for nb in r.notebooks if nb.name == n),
                 [nb.bonus_score for r in results for nb in r.notebooks if nb.name == n]) for n in scores}
    bonus_functions = {key: max(f.bonus_max for f in fns) for key, fns in by_function.items() if any(f.bonus_max for f in fns)}
    return ClassSummary(len(results), scores, pass_rates, [(f, m, n, hints[m]) for (f, m), n in ordered], not_graded,
                        blank, {n: b for n, b in bonus.items() if b[0]}, bonus_functions)


def _histogram_png(scores: list[float], title: str) -> str:
    from matplotlib.ticker import MaxNLocator

    from ..figures import figure_png, pyplot

    fig, ax = pyplot().subplots(figsize=(4.6, 2.8))
    ax.hist(scores, bins=np.linspace(0, 100, 11).tolist(), color="tab:blue", edgecolor="white")
    ax.set(xlim=(0, 100))
    ax.set_title(title, fontsize=11)
    ax.set_xlabel("score", fontsize=10)
    ax.set_ylabel("students", fontsize=10)
    ax.yaxis.set_major_locator(MaxNLocator(integer=True))  # whole students
    ax.tick_params(labelsize=10)
    fig.tight_layout()
    return figure_png(fig)


def _pass_rate_png(rates: list[tuple[str, float]]) -> str:
    """Horizontal bars of the mean share of points per function, lowest first (at the top)."""
    from ..figures import figure_png, pyplot

    ordered = sorted(rates, key=lambda item: (item[1], item[0]))
    fig, ax = pyplot().subplots(figsize=(6.4, 0.9 + 0.26 * len(ordered)))
    y = np.arange(len(ordered))[::-1]
    shares = [100 * share for _, share in ordered]
    ax.barh(y, shares, color=["tab:red" if v < 50 else "tab:orange" if v < 80 else "tab:green" for v in shares])
    ax.set_yticks(y, [name for name, _ in ordered], fontsize=10)
    ax.set_xlim(0, 100)
    ax.set_ylim(-0.6, len(ordered) - 0.4)
    ax.set_xlabel("mean share of points (%)", fontsize=10)
    ax.tick_params(axis="x", labelsize=10)
    fig.tight_layout()
    return figure_png(fig)


def _anchor(notebook: str, function: str) -> str:
    return "-".join(re.sub(r"[^A-Za-z0-9_]+", "-", part) for part in ("rate", notebook, function))


def class_report_document(summary: ClassSummary, *, pictures: bool = True) -> Document:
    """The class report's content; ``pictures`` False skips drawing them (the Markdown has none)."""
    blocks: list[Block] = [Para((f"{summary.students} {plural(summary.students, 'student')}.",)),
                           Heading(2, "Scores", "scores")]
    rows = tuple((notebook, f"{np.mean(scores):.1f}", f"{np.median(scores):.1f}", points(min(scores)),
                  points(max(scores))) for notebook, scores in summary.scores.items() if scores)
    blocks.append(Table(("notebook", "mean", "median", "min", "max"), rows, numeric=(1, 2, 3, 4)))
    if summary.bonus:  # scores above count the bonus points; the maximum does not
        blocks.append(Para(("Bonus points (above each notebook's maximum, counted in the scores above):",)))
        blocks.append(Table(("notebook", "bonus offered", "mean earned", "students with some"), tuple(
            (notebook, points(offered), points(float(np.mean(earned))), str(sum(e > 0 for e in earned)))
            for notebook, (offered, earned) in summary.bonus.items()), numeric=(1, 2, 3)))
    if pictures:
        blocks += [Picture(_histogram_png(scores, notebook), f"score histogram of {notebook}")
                   for notebook, scores in summary.scores.items() if scores]
    blocks.append(Heading(2, "Pass rate per function", "pass-rates"))
    if summary.blank:
        blocks.append(Para(("Blank notebooks are left out of the pass rates and misconceptions (they count as 0 in "
                            "the scores above).",)))
    if pictures and summary.pass_rates:
        blocks.append(Picture(_pass_rate_png([(f, s) for _, f, s, _, _ in summary.pass_rates]),
                              "pass rate per function, lowest first"))
    rates = sorted(summary.pass_rates, key=lambda r: (r[2], r[0], r[1]))
    blocks.append(Table(("notebook", "function", "mean share of points", "full marks", "cases passed"),
                        tuple((n, (Code(f), _bonus_of(summary, n, f)), f"{s:.0%}", f"{full:.0%}", f"{c:.0%}")
                              for n, f, s, full, c in rates),
                        numeric=(2, 3, 4), anchors=tuple(_anchor(n, f) for n, f, *_ in rates)))
    blocks.append(Heading(2, "Most frequent misconceptions", "misconceptions"))
    notebook_of = {f: n for n, f, *_ in summary.pass_rates}
    if summary.misconceptions:
        blocks.append(Table(("function", "mistake", "students", "hint"), tuple(
            (Link(Code(f), _anchor(notebook_of[f], f)) if f in notebook_of else Code(f), m, str(n), hint)
            for f, m, n, hint in summary.misconceptions), numeric=(2,)))
    else:
        blocks.append(Para(("None recognised.",)))
    blocks.append(Heading(2, "Not graded", "not-graded"))
    if summary.not_graded:
        blocks.append(Table(("student", "notebook", "status", "reason"), tuple(summary.not_graded)))
    else:
        blocks.append(Para(("Every notebook of every student was graded.",)))
    blocks.append(Heading(2, "Blank", "blank"))
    if summary.blank:
        blocks.append(Para(("Handed in as released: every graded function still raises NotImplementedError "
                            "(0 points).",)))
        blocks.append(Table(("student", "notebooks"), tuple(
            (student, ", ".join(nb for s, nb in summary.blank if s == student))
            for student in dict.fromkeys(s for s, _ in summary.blank))))
    else:
        blocks.append(Para(("No notebook was handed in blank.",)))
    return Document("Class report", tuple(blocks))


def _bonus_of(summary: ClassSummary, notebook: str, function: str) -> str:
    """After a function's name: whether its points, or some of them, are bonus."""
    bonus = summary.bonus_functions.get((notebook, function))
    return f" (with {points(bonus)} bonus)" if bonus else ""


def class_report_markdown(summary: ClassSummary) -> str:
    return markdown(class_report_document(summary, pictures=False))


def class_report_html(summary: ClassSummary) -> str:
    return html_page(class_report_document(summary))


def write_class_report(writer: Writer, results: list[StudentResult]) -> None:
    """class_report.md and class_report.html of ``results`` in the writer's output folder."""
    summary = summarize(results)
    writer.write("class_report.md", class_report_markdown(summary))
    writer.write("class_report.html", class_report_html(summary))
