"""The one writer of text into the kit's reports: whatever a student chose (an exception's text, a returned
string, a cell's first line, a file or folder name) is text in Markdown, HTML and on a terminal, never markup.

Inline text is one line: every run of whitespace (newlines included) becomes one space, and control
characters (C0, DEL, C1, the bidirectional overrides) are shown as escapes (``\\x1b``), so nothing can
start a line, move a terminal's cursor or turn the text around. Then, for Markdown (CommonMark and what
GitHub adds to it), outside code: ``&`` and ``<`` become entities, and a backslash escapes every ASCII
punctuation character that means something somewhere (emphasis, links and images, code, headings, tables,
strikethrough, math, mentions; a ``_`` not inside a word), a ``:`` or ``.`` that could start an autolink or an
emoji, and, at the start of a line, what would make it a list item or a quote. Code is delimited by a backtick run
longer than any run in it (spans, as CommonMark says, padded with a space when they start or end with a
backtick or a space; fences at least three long).
"""
from __future__ import annotations

import html
import re

__all__ = ["visible", "one_line", "md_text", "md_code", "md_fence", "html_text", "terminal_text"]

#: Characters shown as escapes everywhere: C0 controls (but tab and newline, which whitespace rules handle),
#: DEL, C1 controls, and the bidirectional formatting characters (they reorder what a reader sees).
_CONTROL = re.compile("[\x00-\x08\x0b-\x1f\x7f-\x9f\u061c\u200e\u200f\u202a-\u202e\u2066-\u2069]")
#: ASCII punctuation that Markdown or GitHub gives a meaning wherever it stands: escapes, code, emphasis, links
#: and images, headings' closing ``#``, tables, strikethrough, math, mentions and e-mail autolinks.
_ALWAYS = re.compile(r"[\\`*\[\]#|~$@]")
#: A ``_`` that could delimit emphasis: one not between two letters or digits (``rot_y`` is inert).
_UNDERSCORE = re.compile(r"(?<![^\W_])_|_(?![^\W_])")
#: A ``:`` or ``.`` before a letter or a ``/``, which could be part of an autolink (``http://``, ``www.x``,
#: ``x.com``) or an emoji (``:smile:``); prose keeps its own (``Total: 2``, ``3.5``, ``done.``).
_LINKISH = re.compile(r"[:.](?=[^\W\d_]|/)")
#: At the start of a line: a quote, a bullet, a thematic break or setext underline, an ordered list's number.
_LINE_START = re.compile(r"^( ?)([>+=-])|^( ?\d{1,9})([.)])(?= |$)")


def visible(text: str) -> str:
    """``text`` with control characters shown as escapes (``\\x1b``, ``\\u202e``); newlines and tabs kept."""
    return _CONTROL.sub(lambda m: f"\\x{ord(m.group()):02x}" if ord(m.group()) < 0x100 else f"\\u{ord(m.group()):04x}",
                        text.replace("\r\n", "\n").replace("\r", "\n"))


def one_line(text: str) -> str:
    """``text`` as inline text: whitespace runs (newlines too) as one space, control characters as escapes."""
    return re.sub(r"\s+", " ", visible(text))


def md_text(text: str, *, line_start: bool = False) -> str:
    """Plain ``text`` as Markdown that renders as exactly that text (on one line). ``line_start``: it begins
    a line (or a list item, a quote, a table cell), where a ``-``, ``+`` or ``1.`` would start a list."""
    out = one_line(text)
    out = out.replace("&", "&amp;").replace("<", "&lt;")
    for pattern in (_ALWAYS, _UNDERSCORE, _LINKISH):
        out = pattern.sub(lambda m: "\\" + m.group(), out)
    if line_start:
        out = _LINE_START.sub(lambda m: f"{m.group(1)}\\{m.group(2)}" if m.group(2) else f"{m.group(3)}\\{m.group(4)}", out)
    return out


def md_code(text: str, *, in_table: bool = False) -> str:
    """``text`` as a Markdown code span: delimited by one backtick more than its longest run of backticks,
    padded with a space where it starts or ends with a backtick or a space (CommonMark strips one each side).
    In a table a ``|`` still ends the cell, code or not: it is escaped there (GFM unescapes it)."""
    code = one_line(text) or " "
    fence = "`" * (_longest_run(code) + 1)
    if code[0] in "` " or code[-1] in "` ":
        code = f" {code} "
    if in_table:
        code = code.replace("|", "\\|")
    return f"{fence}{code}{fence}"


def md_fence(text: str) -> list[str]:
    """``text`` as the lines of a fenced code block whose fence is longer than any backtick run in it."""
    body = visible(text).rstrip("\n").split("\n")
    fence = "`" * max(3, _longest_run(text) + 1)
    return [fence, *body, fence]


def html_text(text: str, *, inline: bool = True) -> str:
    """``text`` escaped for HTML (inline text on one line, as in Markdown; a block keeps its lines)."""
    return html.escape(one_line(text) if inline else visible(text))


def terminal_text(text: str) -> str:
    """``text`` for one line of a terminal: no Markdown escapes, every line break or other whitespace a space
    (the kit's own runs of spaces align columns), control characters as escapes."""
    return re.sub(r"[^\S ]", " ", visible(text))


def _longest_run(text: str) -> int:
    return max((len(run) for run in re.findall("`+", text)), default=0)
