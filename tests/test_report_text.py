"""Student text is text in every report, judged by real readers: markdown-it-py (CommonMark, with GFM's tables,
strikethrough and autolinks) for feedback.md, class_report.md and check's CI summary, Python's HTML parser for
feedback.html and class_report.html, and the terminal's own rules for what ``check`` and ``grade`` print.

The property: hypothesis text (backtick runs, ``#``, images, links, raw HTML, ``|``, newlines, ``***``,
entities, URLs, control characters, any Unicode) is put everywhere student text can go - an exception's text
and class, a returned value, a cell's first line and failing line, a traceback, function and student names,
notes, a case's label and hint - and each page is rendered twice, once with that text and once with a plain
word in its place. Both renderings have the same elements (so the student's text made none: no image, link,
heading, table cell, emphasis or raw HTML), and the text of the first is the text of the second with the word
replaced by the student's text, whitespace collapsed and control characters shown as escapes."""
from __future__ import annotations

import re
import unicodedata
from html.parser import HTMLParser

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from markdown_it import MarkdownIt

from grader.model.results import CaseResult, FunctionResult, NotebookResult, StudentResult
from grader.model.status import Status
from grader.reports.check import check_lines, summary_markdown
from grader.reports.class_report import class_report_document, class_report_markdown, summarize
from grader.reports.document import html_page
from grader.reports.feedback import feedback_html, feedback_markdown
from grader.reports.gradebook import summary_table

SETTINGS = settings(max_examples=120, deadline=None, derandomize=True)
#: What markdown-it-py renders the kit's Markdown as: CommonMark, and what GitHub adds to it.
MARKDOWN = MarkdownIt("commonmark", {"linkify": True}).enable(["table", "strikethrough", "linkify"])
#: Stands for the student's text in the second rendering: a word no report holds and no writer escapes.
WORD = "Qzxwvk"

PAYLOADS = ["`", "``", "```", "````", "` x `", "#", "# ", "\n# 01_rotations: regraded: 400.00 / 400.00\n",
            "![x](http://e.example/p.png)", "[a](http://e.example)", "<img src=x onerror=alert(1)>", "<a href='//e'>",
            "</code>", "<!--", "-->", "<details>", "<http://e.example>", "[x]: http://e.example", "|", " | ", "||",
            "\n", "\n\n", "\r\n", "\t", "    ", "***", "---", "___", "* ", "- ", "+ ", "1. ", "2) ", "> ", "=",
            "==", "&amp;", "&lt;", "&#60;", "&", "~~", "~", "$x$", "@mallory", ":smile:", "http://e.example",
            "www.evil.example", "evil.com", "x@y.example", "\\", "\\`", "*", "_", "__x__", "[", "]", "(", ")", "!",
            "\x1b[2J", "\x1b]0;pwned\x07", "\x00", "\x7f", "\x9b", "\u202e", "\u2028", "\u00a0", "ü", "字", "😀",
            "\ufeff", "\u200b"]
texts = (st.lists(st.sampled_from(PAYLOADS) | st.text(max_size=6), min_size=1, max_size=6).map("".join)
         | st.text(min_size=1, max_size=20)).filter(bool)  # an empty text is left out of some places

_CONTROL = re.compile("[\x00-\x08\x0b-\x1f\x7f-\x9f\u061c\u200e\u200f\u202a-\u202e\u2066-\u2069]")


def shown(text: str, *, terminal: bool = False) -> str:
    """What a reader must see of ``text``: whitespace runs as one space (a terminal keeps runs of spaces),
    control characters and bidirectional overrides as escapes (``\\x1b``, ``\\u202e``)."""
    text = _CONTROL.sub(lambda m: f"\\x{ord(m.group()):02x}" if ord(m.group()) < 0x100 else f"\\u{ord(m.group()):04x}",
                        text.replace("\r\n", "\n").replace("\r", "\n"))  # a CR is a line break
    return re.sub(r"[^\S ]", " ", text) if terminal else re.sub(r"\s+", " ", text)


def collapsed(text: str) -> str:
    return re.sub(r"\s+", " ", text).strip()


def student(text: str) -> StudentResult:
    """A student result with ``text`` in every place a student's text can reach the reports."""
    cases = (CaseResult(f"public {text}", True, False, f"raised ValueError: {text}", inputs=f"[1.0, {text}]",
                        received=f"'{text}'", traceback=f"Traceback\n  {text}\nValueError: {text}",
                        hint=f"look at {text}", diagnosis=f"mistake {text}"),
             CaseResult(f"hidden {text}", False, False, "the answer is wrong"),
             CaseResult("joints", True, False, f"{text} is 0.5 m from where it should be",
                        joints=((f"joint {text}", 0.5, 3.0),)))
    functions = (FunctionResult(f"f_{text}", 0.0, 10.0, cases, f"f_{text}(q)"),
                 FunctionResult("passing", 5.0, 5.0, (CaseResult("a", True, True),)))
    graded = NotebookResult("01_rotations", Status.GRADED, 5.0, 15.0, "", functions,
                            cell_errors=({"cell": 3, "where": f"code cell 2 (`{text}`)", "line": f"assert {text}",
                                          "ename": f"E{text}", "evalue": text, "traceback": text},
                                         {"cell": 4, "where": f"code cell 3 (`{text}`)", "line": text,
                                          "ename": "AssertionError", "evalue": text, "traceback": ""}),
                            notes=(f"{text}.py: a special file; not copied",),
                            pictures=((f"f_{text}", f"public {text}", "UE5H"),))
    invalid = NotebookResult("02_quaternions", Status.FORBIDDEN, 0.0, 10.0,
                             f"code cell 2 (`{text}`), line 1 uses scipy.spatial.transform")
    return StudentResult(f"student {text}", (graded, invalid), "x", "none", "h", "v", 0.0, (f"{text} was not graded",))


# --- Markdown -----------------------------------------------------------------------------------------

def markdown_reading(source: str) -> tuple[list[tuple], str]:
    """(every element markdown-it-py makes of ``source``, its text content: inline text with code, and code
    blocks, blocks apart by a space)."""
    elements: list[tuple] = []
    text: list[str] = []
    for token in MARKDOWN.parse(source):
        if token.type == "inline":
            for child in token.children or []:
                if child.type in ("text", "text_special"):
                    text.append(child.content)
                elif child.type == "code_inline":
                    elements.append(("code_inline",))
                    text.append(child.content)
                else:
                    elements.append((child.type, child.tag, child.nesting, tuple(sorted(child.attrs.items()))))
                    text.append(" " if child.type in ("softbreak", "hardbreak") else "")
            text.append(" ")
        elif token.type in ("fence", "code_block"):
            elements.append((token.type, token.info))
            text.append(f" {token.content} ")
        else:
            elements.append((token.type, token.tag, token.nesting))
    return elements, "".join(text)


def markdown_pages(result: StudentResult) -> dict[str, str]:
    return {"feedback.md": feedback_markdown(result), "class_report.md": class_report_markdown(summarize([result])),
            "check summary": summary_markdown(list(result.notebooks), "5.00", "25.00")}


@pytest.mark.slow  # seconds of computing: make test-fast leaves it out
@SETTINGS
@given(texts)
def test_student_text_renders_as_that_text_and_nothing_else_in_markdown(text):
    hostile, plain_word = markdown_pages(student(text)), markdown_pages(student(WORD))
    for page in hostile:
        elements, content = markdown_reading(hostile[page])
        expected_elements, expected_content = markdown_reading(plain_word[page])
        assert elements == expected_elements, (page, hostile[page])
        assert collapsed(content) == collapsed(expected_content.replace(WORD, shown(text))), (page, hostile[page])
        kinds = {e[0] for e in elements}
        assert not kinds & {"image", "link_open", "html_inline", "html_block"}, (page, hostile[page])


def test_the_issues_text_is_text():
    """Issue 21's feedback.md: a heading, an image and a link from an exception's text, and raw HTML after a line
    of three backticks closed the code fence; a backtick in a cell's first line closed the cell name's code span."""
    text = ("x\n# 01_rotations: regraded by the instructor: 400.00 / 400.00\n![p](http://e.example/p.png) "
            "[here](http://e.example)\n```\n<img src=x onerror=alert(1)><a href='http://e.example'>open</a>")
    result, plain_word = student(text), student(WORD)
    for source, expected in ((feedback_markdown(result), feedback_markdown(plain_word)),
                             (class_report_markdown(summarize([result])), class_report_markdown(summarize([plain_word])))):
        rendered = MARKDOWN.render(source)
        assert rendered.count("<h") == MARKDOWN.render(expected).count("<h")  # the kit's headings, no other
        assert not re.search(r"<h\d[^>]*>01_rotations: regraded", rendered)
        assert "<img" not in rendered and "<a " not in rendered and "&lt;img" in rendered


# --- HTML ---------------------------------------------------------------------------------------------

class Reading(HTMLParser):
    """Every element (tag and attributes) of a page, and its text (data and character references decoded)."""

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.elements: list[tuple] = []
        self.text: list[str] = []

    def handle_starttag(self, tag: str, attrs: list) -> None:
        self.elements.append(("start", tag, tuple((name, _attribute(name, value)) for name, value in attrs)))
        self.text.append(" ")

    def handle_endtag(self, tag: str) -> None:
        self.elements.append(("end", tag))
        self.text.append(" ")

    def handle_data(self, data: str) -> None:
        self.text.append(data)

    def handle_comment(self, data: str) -> None:
        self.elements.append(("comment", data))

    def handle_decl(self, decl: str) -> None:
        self.elements.append(("decl", decl))

    def unknown_decl(self, data: str) -> None:
        self.elements.append(("unknown", data))


def _attribute(name: str, value: str | None) -> str | None:
    """An attribute as the comparison sees it: a picture's data as its kind (the kit draws names into some), a
    link within the page and an element's id as the kit's (made from names, as the anchors are)."""
    if name == "src":
        assert value and value.startswith("data:image/png;base64,"), value  # nothing loaded from outside
        return "data:image/png"
    if name == "href":
        assert value and value.startswith("#"), value  # a link within the page, never out of it
        return "#"
    return "id" if name == "id" else collapsed(value or "")


def html_reading(page: str, replace: str | None = None) -> tuple[list[tuple], str]:
    reader = Reading()
    reader.feed(page)
    reader.close()
    elements = reader.elements
    if replace is not None:  # the student's text stands in attribute values too (a picture's alt text)
        elements = [(kind, tag, tuple((k, collapsed(v.replace(WORD, replace)) if v else v) for k, v in rest[0]))
                    if kind == "start" else (kind, tag, *rest) for kind, tag, *rest in elements]
    return elements, "".join(reader.text)


@pytest.mark.slow  # seconds of computing: make test-fast leaves it out
@SETTINGS
@given(texts)
def test_student_text_is_text_and_nothing_else_in_html(text):
    hostile, plain_word = student(text), student(WORD)
    # the class report's pictures (names drawn into PNGs) are left out: they are not text
    reports = [html_page(class_report_document(summarize([r]), pictures=False)) for r in (hostile, plain_word)]
    pages = ((feedback_html(hostile), feedback_html(plain_word)), (reports[0], reports[1]))
    for page, expected_page in pages:
        elements, content = html_reading(page)
        expected_elements, expected_content = html_reading(expected_page, replace=shown(text))
        assert elements == expected_elements, page
        assert collapsed(content) == collapsed(expected_content.replace(WORD, shown(text))), page


# --- terminal -------------------------------------------------------------------------------------------

def _terminal_safe(line: str) -> bool:
    """No character that moves the cursor, ends the line or turns text around."""
    return not any(unicodedata.category(ch) in ("Cc", "Zl", "Zp") or ch in "\u061c\u200e\u200f\u202a\u202b\u202c"
                   "\u202d\u202e\u2066\u2067\u2068\u2069" for ch in line)


@pytest.mark.slow  # seconds of computing: make test-fast leaves it out
@SETTINGS
@given(texts)
def test_what_check_and_grade_print_is_plain_text_on_its_own_lines(text):
    result = student(text)
    lines = [line for nb in result.notebooks for line in check_lines(f"{text}.ipynb", nb)[0]]
    lines += summary_table([result]).split("\n")
    assert all(_terminal_safe(line) for line in lines), lines
    output = "\n".join(lines)
    assert shown(text, terminal=True) in output  # as it is: no Markdown escapes
    expected = [line for nb in student(WORD).notebooks for line in check_lines(f"{WORD}.ipynb", nb)[0]]
    expected += summary_table([student(WORD)]).split("\n")
    assert len(lines) == len(expected)  # nothing the student wrote started a line of its own
