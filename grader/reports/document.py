"""The view model of every page people read, and its renderers (Markdown, HTML, and plain text for terminals).

A page is a :class:`Document`: a title and a list of blocks. Builders (``feedback``, ``class_report``,
``check``) decide what a page says; the renderers here decide only how it looks, so feedback.md and
feedback.html (and class_report.md and .html) never say different things. Inline text is typed: a ``str``
is plain text and :class:`Code` is code, so no builder writes markup, and whatever text a student chose
stays text: every renderer writes it through ``text.py``, the kit's one writer of text. CSV, the third text
format of the kit, is written here too (:func:`csv_text`), for the gradebook and the LMS exports.
"""
from __future__ import annotations

import csv
import html
import io
from collections.abc import Sequence
from dataclasses import dataclass, field

from .text import html_text, md_code, md_fence, md_text, terminal_text, visible

__all__ = ["Document", "Heading", "Para", "Bullets", "Table", "Link", "Styled", "Code", "CodeBlock", "Compare", "Span",
           "Picture", "Fold", "Beside", "Block", "Inline", "Text", "markdown", "markdown_blocks", "html_page",
           "plain", "csv_text", "csv_rows", "csv_records", "csv_cell", "Exact"]


@dataclass(frozen=True)
class Code:
    """Inline code (a function's name, a line of source): monospace, never markup."""

    text: str


@dataclass(frozen=True)
class Link:
    """Inline text pointing at an anchor of the same page (``#anchor``)."""

    text: str | Code
    anchor: str


@dataclass(frozen=True)
class Styled:
    """Inline text with a meaning the HTML shows by colour: ``passed``, ``failed``, ``muted``."""

    text: str | Code
    style: str


#: One piece of inline text: plain text (a ``str``), code, a link, styled text.
Inline = str | Code | Link | Styled
#: Inline text: one piece or several in a row.
Text = str | Code | Link | Styled | tuple[Inline, ...]


def _pieces(text: Text) -> tuple[Inline, ...]:
    return text if isinstance(text, tuple) else (text,)


@dataclass(frozen=True)
class Heading:
    level: int
    text: Text
    anchor: str = ""


@dataclass(frozen=True)
class Para:
    """A paragraph; ``style`` is "", ``failed``, ``passed``, ``hint``, ``note`` or ``total``."""

    parts: tuple[Inline, ...]
    style: str = ""


@dataclass(frozen=True)
class Bullets:
    items: tuple[tuple[Inline, ...], ...]


@dataclass(frozen=True)
class Table:
    headers: tuple[str, ...]
    rows: tuple[tuple[Text, ...], ...]
    #: Indexes of numeric columns (right-aligned).
    numeric: tuple[int, ...] = ()
    #: An anchor per row (HTML ``id``), so that other parts of the page can link to a row.
    anchors: tuple[str, ...] = ()


@dataclass(frozen=True)
class CodeBlock:
    """Preformatted text under a caption."""

    caption: str
    text: str


@dataclass(frozen=True)
class Span:
    """A piece of preformatted text; ``marked`` where it differs from the other side."""

    text: str
    marked: bool = False


@dataclass(frozen=True)
class Compare:
    """Two preformatted values side by side (expected, received), differing entries marked."""

    left_caption: str
    left: tuple[Span, ...]
    right_caption: str
    right: tuple[Span, ...]


@dataclass(frozen=True)
class Picture:
    """A base64 PNG (shown in HTML only: Markdown pages are text)."""

    png: str
    alt: str


@dataclass(frozen=True)
class Fold:
    """Blocks folded away under a one-line summary (``<details>`` in HTML)."""

    summary: str
    blocks: tuple[Block, ...]


@dataclass(frozen=True)
class Beside:
    """Blocks with a picture beside them (below them on a narrow page)."""

    blocks: tuple[Block, ...]
    picture: Picture | None = None


Block = Heading | Para | Bullets | Table | CodeBlock | Compare | Picture | Fold | Beside


@dataclass(frozen=True)
class Document:
    title: Text
    blocks: tuple[Block, ...] = field(default_factory=tuple)


# --- Markdown ---------------------------------------------------------------------------------------

def _md_inline(text: Text, *, in_table: bool = False) -> str:
    """Inline text as Markdown, starting a line (of a paragraph, list item, quote, heading or table cell)."""
    out = ""
    for piece in _pieces(text):
        if isinstance(piece, Link):  # plain text: .md files are read where in-page anchors do not exist
            out += _md_piece(piece.text, in_table, not out.strip())
        elif isinstance(piece, Styled):
            inner = _md_piece(piece.text, in_table, not out.strip()).strip()  # ** next to a space would not bold
            out += f"**{inner}**" if piece.style == "failed" and inner else inner
        else:
            out += _md_piece(piece, in_table, not out.strip())
    return out


def _md_piece(piece: str | Code, in_table: bool, line_start: bool) -> str:
    if isinstance(piece, Code):
        return md_code(piece.text, in_table=in_table)
    return md_text(piece, line_start=line_start and not in_table)  # a table cell holds no blocks


def _side_by_side(left: str, right: str, captions: tuple[str, str]) -> list[str]:
    """Two texts as aligned columns of one code block."""
    a, b = [captions[0], *visible(left).split("\n")], [captions[1], *visible(right).split("\n")]
    width = max(len(line) for line in a)
    rows = [f"{x.ljust(width)}   {y}".rstrip() for x, y in zip(a + [""] * (len(b) - len(a)), b + [""] * (len(a) - len(b)))]
    return md_fence("\n".join(rows))


def _md_block(block: Block) -> list[str]:
    if isinstance(block, Heading):
        return ["#" * block.level + " " + _md_inline(block.text), ""]
    if isinstance(block, Para):
        text = _md_inline(block.parts)
        if block.style == "hint":
            text = "> " + text
        elif block.style == "total":
            text = f"**{text}**"
        return [text, ""]
    if isinstance(block, Bullets):
        return [*(f"- {_md_inline(item)}" for item in block.items), ""]
    if isinstance(block, Table):
        aligns = ["---:" if i in block.numeric else "---" for i in range(len(block.headers))]
        lines = ["| " + " | ".join(md_text(h, line_start=True) for h in block.headers) + " |", "|" + "|".join(aligns) + "|"]
        lines += ["| " + " | ".join(_md_inline(c, in_table=True) for c in row) + " |" for row in block.rows]
        return [*lines, ""]
    if isinstance(block, CodeBlock):
        return [f"{md_text(block.caption, line_start=True)}:", "", *md_fence(block.text), ""]
    if isinstance(block, Compare):
        left, right = "".join(s.text for s in block.left), "".join(s.text for s in block.right)
        return [*_side_by_side(left, right, (block.left_caption, block.right_caption)), ""]
    if isinstance(block, Picture):
        return []
    if isinstance(block, Fold):
        return [f"{md_text(block.summary, line_start=True)}:", "", *(line for b in block.blocks for line in _md_block(b))]
    if isinstance(block, Beside):
        return [line for b in block.blocks for line in _md_block(b)]
    raise TypeError(f"not a block: {block!r}")


def markdown_blocks(blocks: tuple[Block, ...] | list[Block]) -> str:
    """Blocks as Markdown (pictures left out), without a title."""
    lines = [line for block in blocks for line in _md_block(block)]
    while lines and lines[-1] == "":
        lines.pop()
    return "\n".join(lines) + "\n"


def markdown(doc: Document) -> str:
    """The page as Markdown (pictures left out)."""
    return markdown_blocks((Heading(1, doc.title), *doc.blocks))


# --- plain text, for terminals ----------------------------------------------------------------------

def plain(text: Text) -> str:
    """Inline text on one terminal line: code in backticks, nothing escaped, control characters shown as escapes."""
    out = ""
    for piece in _pieces(text):
        if isinstance(piece, (Link, Styled)):
            out += plain(piece.text)
        elif isinstance(piece, Code):
            out += f"`{terminal_text(piece.text)}`"
        else:
            out += terminal_text(piece)
    return out


# --- HTML -------------------------------------------------------------------------------------------

CSS = """body{font-family:system-ui,sans-serif;max-width:62rem;margin:1.5rem auto;padding:0 1rem;color:#222;
line-height:1.4}table{border-collapse:collapse;margin:.4rem 0}td,th{border:1px solid #ccc;padding:.2rem .55rem;
vertical-align:top}th{background:#f3f3f3}td.num{text-align:right;font-variant-numeric:tabular-nums}
pre{background:#f5f5f5;padding:.45rem .6rem;margin:.2rem 0;overflow-x:auto;font-size:.85rem}
.passed{color:#1a7f37}.failed{color:#c62828}.muted{color:#666}.total{font-weight:bold;font-size:1.1rem}
.hint{background:#fff8e1;padding:.3rem .6rem;border-left:4px solid #f9a825}.note{color:#555}
.compare{display:flex;gap:.8rem;flex-wrap:wrap}.compare>div{flex:1 1 14rem;min-width:0}
.compare .cap{font-size:.85rem;color:#555;margin:0}mark{background:#ffd7d7;color:#8b0000}
.beside{display:flex;gap:1rem;flex-wrap:wrap;align-items:flex-start;border-top:1px solid #eee;padding-top:.4rem}
.beside>.main{flex:1 1 26rem;min-width:0}.beside>figure{flex:0 0 auto;margin:0}
img{max-width:100%;height:auto}details{margin:.3rem 0}summary{cursor:pointer;color:#444}
nav{background:#fafafa;border:1px solid #e5e5e5;padding:.3rem .9rem;margin:.6rem 0}nav ul{margin:.2rem 0}
h2{border-bottom:1px solid #ddd;padding-bottom:.15rem;margin-top:1.8rem}"""


def _h_inline(text: Text) -> str:
    out = ""
    for piece in _pieces(text):
        if isinstance(piece, Link):
            out += f"<a href='#{html.escape(piece.anchor)}'>{_h_inline(piece.text)}</a>"
        elif isinstance(piece, Styled):
            out += f"<span class='{html.escape(piece.style)}'>{_h_inline(piece.text)}</span>"
        elif isinstance(piece, Code):
            out += f"<code>{html_text(piece.text)}</code>"
        else:
            out += html_text(piece)
    return out


def _h_pre(text: str) -> str:
    return html_text(text, inline=False)


def _h_spans(spans: tuple[Span, ...]) -> str:
    return "".join(f"<mark>{_h_pre(s.text)}</mark>" if s.marked else _h_pre(s.text) for s in spans)


def _h_block(block: Block) -> str:
    if isinstance(block, Heading):
        anchor = f" id='{html.escape(block.anchor)}'" if block.anchor else ""
        return f"<h{block.level}{anchor}>{_h_inline(block.text)}</h{block.level}>"
    if isinstance(block, Para):
        style = f" class='{html.escape(block.style)}'" if block.style else ""
        return f"<p{style}>{_h_inline(block.parts)}</p>"
    if isinstance(block, Bullets):
        return "<ul>" + "".join(f"<li>{_h_inline(item)}</li>" for item in block.items) + "</ul>"
    if isinstance(block, Table):
        head = "".join(f"<th>{html_text(h)}</th>" for h in block.headers)
        ids = [f" id='{html.escape(a)}'" if a else "" for a in block.anchors] or [""] * len(block.rows)
        rows = "".join(f"<tr{ident}>" + "".join(f"<td{' class=num' if i in block.numeric else ''}>{_h_inline(c)}</td>"
                                                for i, c in enumerate(row)) + "</tr>" for ident, row in zip(ids, block.rows))
        return f"<table><tr>{head}</tr>{rows}</table>"
    if isinstance(block, CodeBlock):
        return f"<p class='cap'>{html_text(block.caption)}</p><pre>{_h_pre(block.text)}</pre>"
    if isinstance(block, Compare):
        return (f"<div class='compare'><div><p class='cap'>{html_text(block.left_caption)}</p><pre>{_h_spans(block.left)}"
                f"</pre></div><div><p class='cap'>{html_text(block.right_caption)}</p><pre>{_h_spans(block.right)}</pre>"
                f"</div></div>")
    if isinstance(block, Picture):
        return f"<img alt='{html_text(block.alt)}' src='data:image/png;base64,{html.escape(block.png)}'>"
    if isinstance(block, Fold):
        return f"<details><summary>{html_text(block.summary)}</summary>{''.join(map(_h_block, block.blocks))}</details>"
    if isinstance(block, Beside):
        figure = f"<figure>{_h_block(block.picture)}</figure>" if block.picture else ""
        return f"<div class='beside'><div class='main'>{''.join(map(_h_block, block.blocks))}</div>{figure}</div>"
    raise TypeError(f"not a block: {block!r}")


def html_page(doc: Document, *, nav: int = 0) -> str:
    """The page as self-contained HTML (no network needed). The first ``nav`` blocks form the
    navigation box (the table of contents)."""
    body = [f"<h1>{_h_inline(doc.title)}</h1>"]
    blocks = list(doc.blocks)
    if nav:
        body.append("<nav>" + "".join(_h_block(b) for b in blocks[:nav]) + "</nav>")
    body += [_h_block(b) for b in blocks[nav:]]
    return "\n".join(["<!DOCTYPE html>", "<html lang='en'><head><meta charset='utf-8'>",
                      "<meta name='viewport' content='width=device-width, initial-scale=1'>",
                      f"<title>{html.escape(plain(doc.title))}</title><style>{CSS}</style></head><body>",
                      *body, "</body></html>"]) + "\n"


# --- CSV --------------------------------------------------------------------------------------------

#: What a spreadsheet reads as the start of a formula.
FORMULA_START = ("=", "+", "-", "@", "\t", "\r")


@dataclass(frozen=True)
class Exact:
    """A CSV cell written exactly as it is: an identifier an LMS import matches character for character
    (the LMS's own user id), where the formula guard of :func:`csv_text` would make it match nobody."""

    text: str


def csv_text(rows: Sequence[Sequence[str | Exact]]) -> str:
    """Rows as CSV text, RFC 4180 (``\\r\\n`` line ends, so that a ``\\r`` inside a cell is quoted too): the kit's
    one CSV writer. A cell a spreadsheet would take for a formula (a student folder named
    ``=HYPERLINK(...)`` or ``+1``) gets a leading ``'``, as spreadsheets write it, and so does a cell that
    starts with ``'`` (which a spreadsheet would hide), so that :func:`csv_rows` reads every cell back as it
    was. :class:`Exact` cells are written as they are."""
    def cell(value: str | Exact) -> str:
        if isinstance(value, Exact):
            return value.text
        return f"'{value}" if isinstance(value, str) and value[:1] in _GUARDED else value

    buffer = io.StringIO()
    csv.writer(buffer, lineterminator="\r\n").writerows([[cell(c) for c in row] for row in rows])
    return buffer.getvalue()


_GUARDED = (*FORMULA_START, "'")


def csv_cell(text: str) -> str:
    """A cell of :func:`csv_text` as it was before the formula guard (the kit's readers undo it)."""
    return text[1:] if text[:1] == "'" else text


def csv_rows(text: str) -> list[list[str]]:
    """The rows of a CSV file the kit wrote, every cell as it was given to :func:`csv_text`."""
    return [[csv_cell(c) for c in row] for row in csv.reader(io.StringIO(text))]


def csv_records(text: str) -> list[dict[str, str]]:
    """The rows of a CSV file the kit wrote, as dicts keyed by its first row (see :func:`csv_rows`)."""
    rows = csv_rows(text)
    return [dict(zip(rows[0], row)) for row in rows[1:]] if rows else []
