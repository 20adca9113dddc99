"""similarity.csv and similarity.html: the pairs :func:`~.compare.compare_class` found, highest score first.

The page shows each pair side by side with the matched lines marked, and says first that similarity
is evidence to read, not a verdict. Students' code is shown as text (the renderer escapes it).
"""
from __future__ import annotations

import itertools
from pathlib import Path

from ..errors import UsageError
from ..reports.document import Block, Bullets, Compare, Document, Fold, Heading, Link, Para, Span, Table, csv_text, html_page
from ..reports.document import Code as InlineCode
from .compare import Code, Findings, Match

__all__ = ["CSV_HEADER", "CSV_FILE", "HTML_FILE", "similarity_csv", "similarity_page", "write_report", "line_ranges",
           "owner_name"]

CSV_HEADER = ("student_a", "student_b", "notebook", "function", "score", "matched_lines")
CSV_FILE, HTML_FILE = "similarity.csv", "similarity.html"

VERDICT = ("Similarity is evidence to read, not a verdict. Students write alike by chance, from the same lecture, "
           "textbook or formula, or because they worked together as the course allows; a copy may also have gone "
           "from one to the other without the first knowing. Read each pair side by side, and hear the students, "
           "before concluding anything.")


def owner_name(code: Code) -> str:
    """A side of a pair as the CSV names it: the student, or ``public:<file>`` for a public solution."""
    return f"public:{code.owner}" if code.public else code.owner


def line_ranges(code: Code, lines: frozenset[tuple[int, int]]) -> str:
    """Lines as a reader finds them: "code cell 3 lines 2-6, 9; code cell 5 line 1"."""
    parts = []
    where = {p.source: p.where for p in code.unit.pieces}
    for source, group in itertools.groupby(sorted(lines), key=lambda item: item[0]):
        numbers = [line for _, line in group]
        spans = []
        for _, run in itertools.groupby(enumerate(numbers), key=lambda item: item[1] - item[0]):
            values = [n for _, n in run]
            spans.append(str(values[0]) if len(values) == 1 else f"{values[0]}-{values[-1]}")
        parts.append(f"{where.get(source, f'source {source}')} line{'s' if len(numbers) > 1 else ''} {', '.join(spans)}")
    return "; ".join(parts)


def _matched_lines(found: Match) -> str:
    b = f"{owner_name(found.b)} ({found.b.function})" if found.b.public else owner_name(found.b)
    return f"{found.a.owner}: {line_ranges(found.a, found.lines_a)} | {b}: {line_ranges(found.b, found.lines_b)}"


def similarity_csv(findings: Findings) -> str:
    """similarity.csv: one row per pair at or above the threshold, highest score first."""
    rows = [CSV_HEADER, *((owner_name(m.a), owner_name(m.b), m.a.notebook, m.a.function, f"{m.score:.3f}",
                           _matched_lines(m)) for m in findings.matches)]
    return csv_text(rows)


def _side(code: Code, lines: frozenset[tuple[int, int]]) -> tuple[Span, ...]:
    """The unit's code as written, in document order, each line numbered and marked where matched."""
    spans = []
    pieces = sorted(code.unit.pieces, key=lambda p: (p.source, p.first))
    for n, piece in enumerate(pieces):
        gap = "\n" if n else ""
        spans.append(Span(f"{gap}# {piece.where}\n"))
        for number, text in enumerate(piece.lines, piece.first):
            spans.append(Span(f"{number:4d}  {text}\n", (piece.source, number) in lines))
    return tuple(spans)


def _caption(code: Code) -> str:
    if code.public:
        return f"public solution {code.owner}: function {code.function}"
    return f"{code.owner}: {code.notebook}.ipynb, {code.function}"


def _pair(n: int, found: Match) -> list[Block]:
    a, b = found.a, found.b
    other = f"the public solution {b.owner} ({b.function})" if b.public else b.owner
    return [Heading(2, f"{n}. {a.function} ({a.notebook}): {a.owner} and {other}", f"pair-{n}"),
            Para((f"Score {found.score:.2f}: {found.coverage_a:.0%} of {a.owner}'s own code of ", InlineCode(a.function),
                  f" and {found.coverage_b:.0%} of {other}'s are alike after normalising (marked). Matched lines: "
                  f"{_matched_lines(found)}.")),
            Compare(_caption(a), _side(a, found.lines_a), _caption(b), _side(b, found.lines_b))]


def similarity_page(findings: Findings) -> Document:
    """similarity.html's view model."""
    s = findings.settings
    blocks: list[Block] = [
        Para((VERDICT,), "hint"),
        Para((f"{findings.students} student folder{'s' if findings.students != 1 else ''}"
              f"{f' and {findings.public_files} public solution files' if findings.public_files else ''} compared, "
              f"function by function. Before comparing, the code is normalised: names chosen by the student "
              f"(variables, parameters, helpers), comments, docstrings, whitespace, what strings hold, and the order "
              f"of independent statements and of functions do not count. The released skeleton's own code "
              f"(signatures, docstrings, provided helpers) is left out, and between students so is a passage that "
              f"more than {s.common} of them wrote alike (the usual way to write it; against public solutions it "
              f"counts). A pair is shown when its score (the "
              f"share of both sides' own code that is alike) is at least {s.threshold:.2f} (", InlineCode("--threshold"),
              ").")),
        Para((f"Short functions are alike by necessity: code with fewer than {s.min_tokens} tokens of its own "
              f"(a few lines, such as a rotation about one axis) is not compared.",), "note"),
    ]
    if findings.matches:
        rows = tuple((f"{m.score:.2f}", f"{m.a.function} ({m.a.notebook})", m.a.owner, owner_name(m.b),
                      Link("side by side", f"pair-{n}")) for n, m in enumerate(findings.matches, 1))
        blocks.append(Table(("score", "function", "student", "alike", ""), rows, numeric=(0,)))
    else:
        blocks.append(Para((f"No pair reached the threshold of {s.threshold:.2f}.",)))
    for n, found in enumerate(findings.matches, 1):
        blocks += _pair(n, found)
    blocks += _not_compared(findings)
    return Document("Similarity report", tuple(blocks))


def _not_compared(findings: Findings) -> list[Block]:
    blocks: list[Block] = []
    short = tuple((InlineCode(f), f" ({nb}): {', '.join(who)}") for (nb, f), who in sorted(findings.short.items()))
    unchanged = tuple((InlineCode(f), f" ({nb}): {', '.join(who)}") for (nb, f), who in sorted(findings.unchanged.items()))
    if short or unchanged or findings.notes:
        blocks.append(Heading(2, "Not compared", "not-compared"))
    if short:
        blocks.append(Fold(f"Too short to be evidence ({sum(len(i) for i in findings.short.values())})",
                           (Bullets(short),)))
    if unchanged:
        blocks.append(Fold(f"Only the skeleton's code ({sum(len(i) for i in findings.unchanged.values())})",
                           (Bullets(unchanged),)))
    if findings.notes:
        blocks.append(Fold(f"Skipped ({len(findings.notes)})", (Bullets(tuple((n,) for n in findings.notes)),)))
    return blocks


def write_report(findings: Findings, out: Path) -> tuple[Path, Path]:
    """Write similarity.csv and similarity.html into ``out`` (made if missing)."""
    csv_path, html_path = out / CSV_FILE, out / HTML_FILE
    try:
        out.mkdir(parents=True, exist_ok=True)
        # backslashreplace: no text the kit shows can stop the report (a lone surrogate is not UTF-8)
        csv_path.write_text(similarity_csv(findings), encoding="utf-8", errors="backslashreplace", newline="")
        html_path.write_text(html_page(similarity_page(findings)), encoding="utf-8", errors="backslashreplace")
    except OSError as exc:
        raise UsageError(f"cannot write into {out}: {exc.strerror or exc}") from exc
    return csv_path, html_path
