"""Which students' code of one graded function is alike beyond chance, and which matches a public solution.

For each graded function every student's :class:`~.fingerprints.Unit` is fingerprinted; what does not
count as evidence is taken out before two units are compared:

- the released skeleton's code (``assignments/<notebook>.ipynb``: signatures, docstrings, the helpers it
  provides): every k-gram of it is subtracted from every unit;
- between students, what many wrote alike: a k-gram found in the code of more than ``common`` students
  (of that function) is the usual way to write it (MOSS's ``-m`` does the same). Matches with public
  solutions count it: that many students took the same public code is what the instructor asks about;
- code too short to be evidence: a unit with fewer than ``min_tokens`` tokens of its own (outside the
  skeleton) is not compared at all (a one-line ``return R.T`` is alike by necessity).

Two units are candidates when they share a winnowed fingerprint; their score is the share of their
tokens (of their own, both sides together) covered by k-grams they share:
``(matched_a + matched_b) / (size_a + size_b)``, 1.0 for a copy whose names, comments, layout and order
of independent lines were changed. Scores at or above ``threshold`` are reported.
"""
from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

from ..errors import SubmissionError, UsageError
from ..layout import SKIPPED_FOLDERS, find_notebook, open_regular, walk
from ..notebooks import read_notebook
from .fingerprints import Document, Source, Unit, kgram_hashes, parse_document, unit_of, winnow
from .settings import Settings

__all__ = ["Graded", "Skeleton", "StudentFolder", "Code", "Match", "Findings", "compare_class", "read_skeleton",
           "code_of", "match", "PUBLIC_SUFFIXES"]

#: Files of a folder of public solutions that are read.
PUBLIC_SUFFIXES = (".py", ".ipynb")
#: The largest public .py file read (bytes); notebooks have the loader's own limit.
_MAX_PUBLIC_BYTES = 2 * 2**20
_DEFAULTS = Settings()


@dataclass(frozen=True)
class Graded:
    """One graded notebook: its graded functions and its released skeleton."""

    notebook: str
    functions: tuple[str, ...]
    skeleton: Path


class StudentFolder(Protocol):
    """A student's submission folder (as :func:`grader.batch.discover` finds them)."""

    @property
    def student(self) -> str: ...
    @property
    def folder(self) -> Path: ...
    @property
    def only(self) -> tuple[str, ...] | None: ...


@dataclass(frozen=True)
class Skeleton:
    """What the released skeleton of one notebook holds: every k-gram hash of its functions, each walked
    as a unit of its own (so that a provided helper, wherever a student's unit takes it in, is
    subtracted), and the tokens of each graded function as released (its stub)."""

    hashes: frozenset[int]
    stubs: dict[str, tuple[str, ...]]


@dataclass(frozen=True)
class Code:
    """One author's unit of one graded function (or one function of a public file), fingerprinted."""

    owner: str
    notebook: str
    function: str
    unit: Unit
    #: The hash of the k-gram at each token position.
    hashes: tuple[int, ...]
    #: The unit's k-gram hashes that are not the skeleton's.
    own: frozenset[int]
    #: Token positions that are the skeleton's: covered by one of its k-grams, or a signature.
    skeleton: frozenset[int]
    public: bool = False

    @property
    def size(self) -> int:
        """Tokens of the author's own: outside the skeleton."""
        return len(self.unit.tokens) - len(self.skeleton)


@dataclass(frozen=True)
class Match:
    """Two units alike: ``b`` is a public file's function when ``b.public``."""

    a: Code
    b: Code
    score: float
    #: (source index, line) of the lines of each side that hold matched tokens.
    lines_a: frozenset[tuple[int, int]]
    lines_b: frozenset[tuple[int, int]]
    #: The share of each side's own tokens that the other side matches.
    coverage_a: float
    coverage_b: float


@dataclass(frozen=True)
class Findings:
    """What :func:`compare_class` found: pairs at or above the threshold (highest score first)."""

    settings: Settings
    matches: tuple[Match, ...]
    students: int
    public_files: int
    #: (notebook, function) -> students whose code of it was too short to compare (skeleton code aside).
    short: dict[tuple[str, str], tuple[str, ...]] = field(default_factory=dict)
    #: (notebook, function) -> students whose code of it is the skeleton's, unchanged.
    unchanged: dict[tuple[str, str], tuple[str, ...]] = field(default_factory=dict)
    #: What was skipped, and why: unreadable notebooks, cells that do not parse, functions not found.
    notes: tuple[str, ...] = ()


# --- reading ----------------------------------------------------------------------------------------

def _notebook_sources(path: Path, root: Path) -> tuple[Source, ...]:
    """The code cells of a notebook, named as Jupyter counts them. Raises SubmissionError."""
    nb = read_notebook(path, root)
    cells = [cell.source for cell in nb.cells if cell.cell_type == "code"]
    return tuple(Source(f"code cell {n}", text) for n, text in enumerate(cells, 1))


def read_skeleton(graded: Graded, k: int) -> Skeleton:
    """The skeleton of ``graded``; UsageError when it cannot be read (the kit's own file)."""
    try:
        document = parse_document(_notebook_sources(graded.skeleton, graded.skeleton.parent))
    except SubmissionError as exc:
        raise UsageError(f"the released skeleton {graded.skeleton} cannot be read ({exc}); run `kinegrade release`") from exc
    kept = frozenset(graded.functions)
    hashes: set[int] = set()
    stubs = {}
    for name in document.functions:
        try:
            unit = unit_of(document, name, kept=kept | {name})
        except RecursionError:
            continue
        if unit is not None:
            hashes.update(kgram_hashes(unit.tokens, k))
            stubs[name] = unit.tokens
    return Skeleton(frozenset(hashes), stubs)


def code_of(owner: str, notebook: str, function: str, document: Document, kept: frozenset[str],
            skeleton: Skeleton, settings: Settings, *, public: bool = False) -> Code | None:
    """``function``'s fingerprinted unit in ``document``; None when it is not defined there. Raises
    RecursionError on code nested too deeply to walk."""
    unit = unit_of(document, function, kept=kept)
    if unit is None:
        return None
    hashes = tuple(kgram_hashes(unit.tokens, settings.k))
    if not public and skeleton.stubs.get(function) == unit.tokens:  # as released: all of it is the skeleton's
        covered = set(range(len(unit.tokens)))
    else:
        covered = {i + j for i, h in enumerate(hashes) if h in skeleton.hashes for j in range(settings.k)}
    return Code(owner, notebook, function, unit, hashes, frozenset(set(hashes) - skeleton.hashes),
                frozenset(covered | unit.signatures), public)


def _student_codes(sub: StudentFolder, course: Sequence[Graded], skeletons: dict[str, Skeleton],
                   settings: Settings, notes: list[str]) -> list[Code]:
    """Every graded function's code of one student; what cannot be read is noted and skipped."""
    codes = []
    names = tuple(g.notebook for g in course)
    if sub.folder.is_symlink():
        notes.append(f"{sub.student}: the folder is a symbolic link; not read")
        return []
    for graded in course:
        if sub.only is not None and graded.notebook not in sub.only:
            continue
        path, _ = find_notebook(sub.folder, graded.notebook, names)
        if path is None:
            notes.append(f"{sub.student}: {graded.notebook}.ipynb was not submitted")
            continue
        try:
            document = parse_document(_notebook_sources(path, sub.folder))
        except SubmissionError as exc:
            notes.append(f"{sub.student}: {exc}")
            continue
        notes += [f"{sub.student}: {graded.notebook}: {note}" for note in document.notes]
        for function in graded.functions:
            try:
                code = code_of(sub.student, graded.notebook, function, document, frozenset(graded.functions),
                               skeletons[graded.notebook], settings)
            except RecursionError:
                notes.append(f"{sub.student}: {graded.notebook}: {function} nests too deeply to compare; skipped")
                continue
            if code is None:
                notes.append(f"{sub.student}: {graded.notebook}: {function} is not defined (or its cell does not parse)")
            else:
                codes.append(code)
    return codes


def _public_documents(folder: Path, notes: list[str]) -> list[tuple[str, Document]]:
    """Every .py and .ipynb file below ``folder`` (links not followed), parsed; unreadable ones noted."""
    found = []
    for entry in walk(folder, skip=SKIPPED_FOLDERS):
        if entry.kind != "file" or not entry.relative.lower().endswith(PUBLIC_SUFFIXES):
            continue
        path, shown = folder / entry.relative, entry.shown
        try:
            if path.suffix.lower() == ".ipynb":
                sources = tuple(Source(f"{shown}, {s.where}", s.text) for s in _notebook_sources(path, folder))
            else:
                with open_regular(path) as f:
                    data = f.read(_MAX_PUBLIC_BYTES + 1)
                if len(data) > _MAX_PUBLIC_BYTES:
                    notes.append(f"{shown}: over {_MAX_PUBLIC_BYTES // 2**20} MiB; not read")
                    continue
                sources = (Source(shown, data.decode("utf-8")),)
        except (SubmissionError, OSError, UnicodeDecodeError) as exc:
            notes.append(f"{shown}: cannot be read ({exc}); skipped")
            continue
        document = parse_document(sources)
        notes += [f"{shown}: {note}" for note in document.notes]
        found.append((shown, document))
    return found


# --- comparing --------------------------------------------------------------------------------------

def match(a: Code, b: Code, k: int, ignore: frozenset[int] = frozenset()) -> Match:
    """How alike ``a`` and ``b`` are: the k-grams they share (skeleton and ``ignore`` aside), the tokens
    and lines those cover on each side, and the score (module docstring)."""
    shared = (a.own & b.own) - ignore

    def matched(code: Code) -> set[int]:
        return {i + j for i, h in enumerate(code.hashes) if h in shared for j in range(k)} - code.skeleton

    tokens_a, tokens_b = matched(a), matched(b)
    total = a.size + b.size
    return Match(a, b, (len(tokens_a) + len(tokens_b)) / total if total else 0.0,
                 frozenset(a.unit.origins[i] for i in tokens_a), frozenset(b.unit.origins[i] for i in tokens_b),
                 len(tokens_a) / a.size if a.size else 0.0, len(tokens_b) / b.size if b.size else 0.0)


def _candidates(codes: Sequence[Code], others: Sequence[Code], settings: Settings,
                common: frozenset[int]) -> set[tuple[int, int]]:
    """Index pairs (into ``codes``, into ``others``) sharing a winnowed fingerprint that is neither the
    skeleton's nor common. ``others`` is ``codes`` itself for pairs within the class (then i < j)."""
    index: dict[int, list[int]] = defaultdict(list)
    for j, code in enumerate(others):
        for h, _ in winnow(code.hashes, settings.window):
            if h in code.own and h not in common:
                index[h].append(j)
    pairs: set[tuple[int, int]] = set()
    within = others is codes
    for i, code in enumerate(codes):
        for h, _ in winnow(code.hashes, settings.window):
            if h in code.own and h not in common:
                pairs.update((i, j) for j in index.get(h, ()) if not within or i < j)
    return pairs


def _common(codes: Iterable[Code], limit: int) -> frozenset[int]:
    """k-gram hashes found in the code of more than ``limit`` students."""
    owners: dict[int, set[str]] = defaultdict(set)
    for code in codes:
        for h in code.own:
            owners[h].add(code.owner)
    return frozenset(h for h, who in owners.items() if len(who) > limit)


def compare_class(submissions: Sequence[StudentFolder], course: Sequence[Graded], settings: Settings = _DEFAULTS,
                  *, against: Path | None = None) -> Findings:
    """Compare every graded function of every student with the same function of every other student, and
    with every function of the files in ``against`` (a folder of public solutions), if given."""
    notes: list[str] = []
    skeletons = {g.notebook: read_skeleton(g, settings.k) for g in course}
    codes = [c for sub in submissions for c in _student_codes(sub, course, skeletons, settings, notes)]
    public = _public_documents(against, notes) if against is not None else []
    by_function: dict[tuple[str, str], list[Code]] = defaultdict(list)
    for code in codes:
        by_function[code.notebook, code.function].append(code)
    matches, short, unchanged = [], {}, {}
    for graded in course:
        kept = frozenset(graded.functions)
        public_codes = _public_codes(public, graded, kept, skeletons[graded.notebook], settings, notes)
        for function in graded.functions:
            everyone = by_function.get((graded.notebook, function), [])
            usable = [c for c in everyone if c.size >= settings.min_tokens]
            short[graded.notebook, function] = tuple(c.owner for c in everyone if 0 < c.size < settings.min_tokens)
            unchanged[graded.notebook, function] = tuple(c.owner for c in everyone if c.size == 0)
            common = _common(usable, settings.common)
            for i, j in _candidates(usable, usable, settings, common):
                found = match(usable[i], usable[j], settings.k, common)
                if found.score >= settings.threshold:
                    matches.append(found)
            matches += _public_matches(usable, public_codes, settings)
    matches.sort(key=lambda m: (-m.score, m.a.notebook, m.a.function, m.a.owner, m.b.owner, m.b.function))
    return Findings(settings, tuple(matches), len(submissions), len(public),
                    {k: v for k, v in short.items() if v}, {k: v for k, v in unchanged.items() if v},
                    tuple(dict.fromkeys(notes)))  # a public file's note comes once per notebook


def _public_codes(public: list[tuple[str, Document]], graded: Graded, kept: frozenset[str], skeleton: Skeleton,
                  settings: Settings, notes: list[str]) -> list[Code]:
    """Every function of the public files (any name) as a unit, long enough to be evidence."""
    found = []
    for shown, document in public:
        for name in document.functions:
            try:
                code = code_of(shown, graded.notebook, name, document, kept, skeleton, settings, public=True)
            except RecursionError:
                notes.append(f"{shown}: {name} nests too deeply to compare; skipped")
                continue
            if code is not None and code.size >= settings.min_tokens:
                found.append(code)
    return found


def _public_matches(usable: list[Code], public_codes: list[Code], settings: Settings) -> list[Match]:
    """For each student's code and each public file, the file's function most alike, if at the threshold."""
    best: dict[tuple[int, str], Match] = {}
    for i, j in sorted(_candidates(usable, public_codes, settings, frozenset())):
        found = match(usable[i], public_codes[j], settings.k)
        key = (i, public_codes[j].owner)
        if found.score >= settings.threshold and (key not in best or found.score > best[key].score):
            best[key] = found
    return list(best.values())
