"""Stage 1: read a notebook from disk and validate it, before anything runs; name its cells.

Every way a file can fail to be a notebook ends in a :class:`NotebookInvalidError` (or
:class:`NotebookMissingError`) whose message says what is wrong, where, and what to do; nothing
here executes code. Low in the layers: the engine reads submissions with it, the judge and the course
read the masters, the reports name cells and failing lines.
"""
from __future__ import annotations

import ast
import json
import os
import re
import stat
import sys
from collections.abc import Collection
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

from .errors import NotebookInvalidError, NotebookMissingError
from .layout import open_regular

if TYPE_CHECKING:  # imported where a notebook is parsed or written: nbformat's validator brings jsonschema
    import nbformat

__all__ = ["NOTEBOOK_MB", "CELL_CHARS", "LoaderLimits", "read_notebook", "parse_notebook", "normalized_text",
           "clear_outputs", "code_cells", "cell_name", "failing_line", "student_frame", "called_functions",
           "defined_functions"]

_FIX = "Open it in Jupyter, check that it runs, save it, and submit the saved .ipynb file."

#: The default bounds of a rubric's ``[limits]``: a notebook file's size in MiB, a code cell's source in characters.
NOTEBOOK_MB = 20
CELL_CHARS = 200_000


class _Bounds(Protocol):
    """A rubric's ``[limits]`` as far as the loader reads them (``rubric.KernelLimits``)."""

    @property
    def notebook_mb(self) -> int: ...

    @property
    def cell_chars(self) -> int: ...


@dataclass(frozen=True)
class LoaderLimits:
    """Bounds on what the loader accepts: the file's size, the number of cells, the length of a cell's
    source and of its metadata (any cell type)."""

    max_bytes: int = NOTEBOOK_MB * 2**20
    max_cells: int = 2000
    max_cell_chars: int = CELL_CHARS
    #: Commas, colons and brackets in the whole file, counted before it is parsed (also inside strings: an
    #: over-estimate of its JSON values). Each empty ``{}`` is bytes in the file but hundreds of bytes once
    #: parsed: 20 MiB of them in the notebook's metadata or a saved output took the grader to 9 GiB. The
    #: course's notebooks have about 3,000; at this limit parsing takes some 150 MiB.
    max_values: int = 500_000

    @classmethod
    def of(cls, limits: _Bounds) -> LoaderLimits:
        """The bounds a rubric's ``[limits]`` table sets."""
        return cls(max_bytes=limits.notebook_mb * 2**20, max_cell_chars=limits.cell_chars)


def read_notebook(path: Path, root: Path | None = None, limits: LoaderLimits = LoaderLimits()) -> nbformat.NotebookNode:
    """Read and validate the notebook at ``path``.

    ``root`` is the submission folder: a symbolic link is read only when it leads to a file inside it.
    Nothing but a regular file is opened (a FIFO or a device is never opened, so nothing blocks), at most
    ``limits.max_bytes`` of it are read, and no link is followed once the path is resolved.
    """
    try:
        info = path.lstat()
    except FileNotFoundError:
        raise NotebookMissingError(f"{path.name} was not submitted. Submit your {path.name} from assignments/.") from None
    except OSError as exc:
        raise NotebookInvalidError(f"{path.name} cannot be read ({exc.strerror}). {_FIX}") from exc
    if stat.S_ISLNK(info.st_mode):
        target = Path(os.path.realpath(path))  # a loop resolves to a link again, without raising
        if root is None or not target.is_relative_to(os.path.realpath(root)):
            raise NotebookInvalidError(f"{path.name} is a symbolic link to a file outside the submission. "
                                       f"Submit the notebook file itself.")
        if target.is_symlink() or not target.exists():
            raise NotebookInvalidError(f"{path.name} is a symbolic link that leads to no file (a loop, or a "
                                       f"missing target). Submit the notebook file itself.")
        return parse_notebook(_read_regular(target, path.name, limits.max_bytes), path.name, limits)
    return parse_notebook(_read_regular(path, path.name, limits.max_bytes), path.name, limits)


def _read_regular(path: Path, name: str, max_bytes: int) -> bytes:
    """At most ``max_bytes`` of the regular file at ``path`` (named ``name`` in messages), opened without
    following a link and without blocking; anything else is refused before it is opened."""
    try:
        if not stat.S_ISREG(path.lstat().st_mode):
            raise NotebookInvalidError(f"{name} is not a regular file. {_FIX}")
        with open_regular(path) as f:
            info = os.fstat(f.fileno())
            if info.st_size > max_bytes:
                raise NotebookInvalidError(f"{name} is {info.st_size / 2**20:.1f} MiB, over the limit of "
                                           f"{max_bytes / 2**20:.0f} MiB. Clear the outputs (Kernel > Restart & "
                                           f"Clear Output), save and submit again.")
            return f.read(max_bytes + 1)
    except OSError as exc:  # a link that loops, a file that vanished or may not be read
        raise NotebookInvalidError(f"{name} cannot be read ({exc.strerror or exc}). {_FIX}") from exc


def parse_notebook(raw: bytes, name: str, limits: LoaderLimits = LoaderLimits()) -> nbformat.NotebookNode:
    """Validate notebook bytes: UTF-8, JSON, nbformat 4, cell count, each cell's length, schema."""
    if len(raw) > limits.max_bytes:
        raise NotebookInvalidError(f"{name} is over the limit of {limits.max_bytes / 2**20:.0f} MiB. "
                                   f"Clear the outputs, save and submit again.")
    if b"\x00" in raw[:8192]:
        raise NotebookInvalidError(f"{name} is a binary file, not a notebook (.ipynb files are JSON text). {_FIX}")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise NotebookInvalidError(f"{name} is not UTF-8 text: byte {exc.start} is {raw[exc.start]:#04x}. "
                                   f"{_FIX}") from exc
    if not text.strip():
        raise NotebookInvalidError(f"{name}: the file is empty. {_FIX}")
    values = sum(raw.count(separator) for separator in (b",", b":", b"[", b"{"))
    if values > limits.max_values:
        raise NotebookInvalidError(f"{name} holds over {limits.max_values:,} JSON values (commas, colons and "
                                   f"brackets: {values:,}), far more than a notebook of this course: clear the "
                                   f"outputs (Kernel > Restart & Clear Output), remove what an extension stored "
                                   f"in the notebook's metadata, save and submit again.")
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        what = exc.msg.removesuffix(" at")  # "Unterminated string starting at": the position follows
        raise NotebookInvalidError(f"{name} is not valid JSON: {what} at line {exc.lineno}, column "
                                   f"{exc.colno}. The file was probably edited outside Jupyter or cut "
                                   f"short. {_FIX}") from exc
    except RecursionError as exc:
        raise NotebookInvalidError(f"{name} nests JSON too deeply to be a notebook. {_FIX}") from exc
    except ValueError as exc:  # a whole number of more digits than Python converts (sys.get_int_max_str_digits)
        raise NotebookInvalidError(f"{name} holds a number too long to read ({exc}). {_FIX}") from exc
    if not isinstance(data, dict) or ("cells" not in data and "worksheets" not in data):
        raise NotebookInvalidError(f"{name} is JSON but not a notebook (no 'cells'). {_FIX}")
    major = data.get("nbformat")
    if major != 4:
        raise NotebookInvalidError(f"{name} is in notebook format {major!r}; the grader reads format 4. "
                                   f"Open it in a current Jupyter and save it to convert it.")
    minor = data.get("nbformat_minor")
    if not isinstance(minor, int) or isinstance(minor, bool):
        raise NotebookInvalidError(f"{name} has no valid nbformat_minor (got {minor!r}). {_FIX}")
    cells = data.get("cells")
    if isinstance(cells, list) and len(cells) > limits.max_cells:
        raise NotebookInvalidError(f"{name} has {len(cells)} cells, over the limit of {limits.max_cells}.")
    _check_cell_lengths(cells if isinstance(cells, list) else [], name, limits.max_cell_chars)
    import nbformat

    try:
        nb: nbformat.NotebookNode = nbformat.reads(text, as_version=4)  # joins multi-line sources as nbformat.read does
        nbformat.validate(nb, relax_add_props=True)
    except nbformat.ValidationError as exc:
        where = "/".join(str(p) for p in getattr(exc, "absolute_path", [])) or "the top level"
        raise NotebookInvalidError(f"{name} does not follow the notebook format at {where}: "
                                   f"{getattr(exc, 'message', exc)}. {_FIX}") from exc
    except (TypeError, ValueError, AttributeError, KeyError, RecursionError, AssertionError) as exc:
        raise NotebookInvalidError(f"{name} does not follow the notebook format ({type(exc).__name__}). "
                                   f"{_FIX}") from exc
    for index, cell in enumerate(nb.cells):
        if cell.get("cell_type") == "code" and not isinstance(cell.get("source"), str):
            raise NotebookInvalidError(f"{name}: cell {index + 1} has no source text. {_FIX}")
    return nb


def _check_cell_lengths(cells: list[Any], name: str, limit: int) -> None:
    """Refuse a cell of any type whose source, or whose metadata as JSON, is longer than ``limit``
    characters, before anything parses or runs it. Attachments (images pasted into markdown) are data
    the grader never reads: only the file's size bounds them."""
    number = 0
    for index, cell in enumerate(cells):
        if not isinstance(cell, dict):
            continue
        kind = cell.get("cell_type")
        number += kind == "code"
        where = f"code cell {number}" if kind == "code" else (
            f"cell {index + 1} ({kind})" if kind in ("markdown", "raw") else f"cell {index + 1}")
        source = cell.get("source")
        parts = source if isinstance(source, list) else [source]
        length = sum(len(part) for part in parts if isinstance(part, str))
        if length > limit:
            fix = ("data belongs in a file read by the code, not in the cell" if kind == "code" else
                   "long text belongs in a file beside the notebook")
            raise NotebookInvalidError(f"{name}: {where} is {length:,} characters long, over the limit of {limit:,} "
                                       f"for one cell. Split it into smaller cells; {fix}.")
        size = _json_length(cell.get("metadata"))
        if size > limit:
            raise NotebookInvalidError(
                f"{name}: the metadata of {where} is over {limit:,} characters long, the limit for one cell. "
                f"Remove what an extension stored in it (Jupyter's property inspector shows a cell's metadata), "
                f"save and submit again.")


def _json_length(value: Any) -> int:
    """The length of ``value`` as JSON (nested as deep as json.loads allowed, or deeper: counted as too long)."""
    try:
        return len(json.dumps(value))
    except (RecursionError, ValueError, TypeError):
        return sys.maxsize


def code_cells(nb: nbformat.NotebookNode) -> list[tuple[int, str]]:
    """(index, source) of every code cell."""
    return [(i, cell.source) for i, cell in enumerate(nb.cells) if cell.cell_type == "code"]


def cell_name(nb: nbformat.NotebookNode, index: int) -> str:
    """Cell ``index`` (over all cells) named as Jupyter shows it: "code cell 2 (`def rot_y(angle):`)",
    counting code cells from 1, with the saved execution count ("In [5]") where there is one."""
    if not 0 <= index < len(nb.cells):
        return "the grader's test cell"
    cell = nb.cells[index]
    if cell.get("cell_type") != "code":
        return f"cell {index + 1}"
    number = sum(c.get("cell_type") == "code" for c in nb.cells[:index + 1])
    first = next((line.strip() for line in str(cell.get("source", "")).splitlines() if line.strip()), "")
    count = cell.get("execution_count")
    label = f"code cell {number}" + (f", In [{count}]" if isinstance(count, int) else "")
    return label + (f" (`{first[:60]}{'...' if len(first) > 60 else ''}`)" if first else " (empty)")


_TRACE_LINE = re.compile(r"(?:Cell In\[\d*\]|File \"(?P<file>[^\"]*)\"), line (\d+)(?:,? in (?P<function>[\w.<>]+))?")
_EXCEPTION_LINE = re.compile(r"^(Traceback|\w+(Error|Exception|Exit|Interrupt)\b)")
#: A frame in an installed library (numpy, the standard library), never the student's line.
_LIBRARY_FILE = re.compile(r"[/\\](?:site|dist)-packages[/\\]|[/\\]lib[/\\]python\d")


def failing_line(traceback: str, helpers: Collection[str] = ()) -> str:
    """The student's line a traceback ends at, as written ("" if none is shown): the innermost frame that is
    neither in an installed library nor in one of ``helpers`` (functions the notebook provides, such as its
    ``check``; the call of the helper is shown instead)."""
    return student_frame(traceback, helpers)[0]


def student_frame(traceback: str, helpers: Collection[str] = ()) -> tuple[str, str]:
    """(line, function) of the innermost frame of the student's code (see :func:`failing_line`); the
    function is "" for a cell's own top level."""
    lines = traceback.splitlines()
    frames = []
    for k, text in enumerate(lines):
        match = _TRACE_LINE.search(text)
        if match:
            following = next((line.strip() for line in lines[k + 1:] if line.strip()), "")
            source = "" if _EXCEPTION_LINE.match(following) or _TRACE_LINE.search(following) else following
            frames.append((match.group("file") or "", match.group("function") or "", source))
    for file, function, source in reversed(frames):
        if function in helpers or (file and _LIBRARY_FILE.search(file)):
            continue
        return source, "" if function == "<module>" else function
    return ("", "") if not frames else (frames[-1][2], "")


def called_functions(source: str, names: Collection[str]) -> list[str]:
    """Which of ``names`` ``source`` calls (``name(``), in the order of their first call."""
    found = sorted((m.start(), m.group(1)) for m in re.finditer(r"(?<![\w.])([A-Za-z_]\w*)\s*\(", source)
                   if m.group(1) in names)
    return list(dict.fromkeys(name for _, name in found))


def defined_functions(source: str) -> list[str]:
    """Names of the functions a cell defines at its top level (none when it does not parse)."""
    try:
        tree = ast.parse(source)
    except (SyntaxError, ValueError):
        return []
    return [node.name for node in tree.body if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))]


def clear_outputs(nb: nbformat.NotebookNode) -> nbformat.NotebookNode:
    """A copy of ``nb`` with outputs, execution counts and execution metadata removed."""
    import nbformat

    nb = nbformat.from_dict(json.loads(json.dumps(nb)))
    for cell in nb.cells:
        if cell.cell_type == "code":
            cell.outputs = []
            cell.execution_count = None
        cell.metadata.pop("execution", None)
        cell.metadata.pop("collapsed", None)
        cell.metadata.pop("scrolled", None)
    return nb


def normalized_text(nb: nbformat.NotebookNode) -> str:
    """The stable JSON text a notebook is committed as (sorted keys, one-space indent, final newline)."""
    import nbformat

    text: str = nbformat.writes(nb, version=4)
    return text if text.endswith("\n") else text + "\n"
