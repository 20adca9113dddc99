"""A function's code as a stream of tokens that copying does not change, and its fingerprints.

A :class:`Unit` is one function as it is compared: its ``def`` and the helpers of its own document that
it calls (transitively), walked in its syntax tree (``ast``). What the walk normalises away:

- layout: comments, whitespace, line breaks, parentheses (the tree has none of them);
- docstrings and other bare strings, ``pass``; what strings hold (every string is ``S``);
- names the author chose: each use of a function's parameter or local becomes the number of local
  names used since the last use of the same name (0 at its first), Baker's parameterized strings, so
  that renaming changes nothing and a variable added or split changes only the tokens near it; the
  document's own helper functions are all ``F`` and its global variables ``G``; an import alias becomes
  what it names (``np.cos``, ``numpy.cos`` and ``from numpy import cos`` are alike); keyword names in
  calls of the author's own functions are dropped;
- order: the helpers follow the function in the order it first uses them, whatever order the document
  defines them in; each run of simple statements (assignments, calls) is put in one canonical order
  that keeps every dependency between them (by name), so swapping independent lines changes nothing
  (the order sorts statements by their tokens, names left out but for those used before the run).

What stays: every name the function does not bind (library functions, attributes, builtins, the
course's function names), numbers, operators and the structure.

Fingerprints follow Schleimer, Wilkerson and Aiken, "Winnowing" (SIGMOD 2003), as MOSS does: every
``k`` consecutive tokens (a k-gram) are hashed with BLAKE2b (the same in every process, unlike
``hash()``), and the minimum of every window of ``w`` hashes is kept, so that any run of at least
``w + k - 1`` tokens two units share is sure to share a kept fingerprint.
"""
from __future__ import annotations

import ast
import hashlib
import warnings
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

__all__ = ["Source", "Document", "Piece", "Unit", "parse_document", "unit_of", "kgram_hashes", "winnow",
           "UNPARSABLE"]

#: What parsing a cell may raise on hostile input: bad syntax, a null byte, nesting too deep.
UNPARSABLE = (SyntaxError, ValueError, RecursionError, MemoryError)
#: Statements reordered within a run; any other statement (a branch, a loop, a return) ends the run.
_SIMPLE = (ast.Assign, ast.AugAssign, ast.AnnAssign, ast.Expr)
#: A run longer than this keeps its order (the canonical order costs the square of its length).
_MAX_RUN = 200
_FUNCTIONS = (ast.FunctionDef, ast.AsyncFunctionDef)
_SCOPES = (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda, ast.ClassDef)


@dataclass(frozen=True)
class Source:
    """One text of code: a notebook's code cell or a ``.py`` file; ``where`` names it in reports."""

    where: str
    text: str


@dataclass(frozen=True)
class Document:
    """The code of one notebook or file: its top-level functions (the last definition of a name wins, as
    when the notebook runs top to bottom), what its imports name, and its global variables."""

    sources: tuple[Source, ...]
    #: name -> (index into ``sources``, the ``def``).
    functions: dict[str, tuple[int, ast.FunctionDef | ast.AsyncFunctionDef]]
    #: An imported name -> the dotted name it stands for ("np" -> "numpy", "norm" -> "numpy.linalg.norm").
    aliases: dict[str, str]
    globals: frozenset[str]
    #: Why sources were left out (a cell that does not parse).
    notes: tuple[str, ...] = ()


@dataclass(frozen=True)
class Piece:
    """One ``def`` of a unit as it was written: lines ``first``.. of source ``source``."""

    source: int
    where: str
    first: int
    lines: tuple[str, ...]


@dataclass(frozen=True)
class Unit:
    """One function, normalised: a token stream, and where in the document each token came from."""

    function: str
    tokens: tuple[str, ...]
    #: (source index, line in that source) of each token.
    origins: tuple[tuple[int, int], ...]
    #: The function's ``def`` first, then its helpers, in the order the tokens walk them.
    pieces: tuple[Piece, ...]
    #: Token positions of the signatures of those ``def``s (the skeleton gives them, or could have).
    signatures: frozenset[int] = frozenset()


def parse_document(sources: Sequence[Source]) -> Document:
    """Parse every source (a cell that is not Python translated as IPython does: magics, shell lines); a
    source that does not parse is left out with a note."""
    from IPython.core.inputtransformer2 import TransformerManager

    transformer = TransformerManager()
    functions: dict[str, tuple[int, ast.FunctionDef | ast.AsyncFunctionDef]] = {}
    aliases: dict[str, str] = {}
    names: set[str] = set()
    notes = []
    for index, source in enumerate(sources):
        try:
            tree = _parse(source.text, transformer)
        except UNPARSABLE as exc:
            notes.append(f"{source.where} {_why_unparsable(exc)}; the functions in it are not compared")
            continue
        for node in tree.body:
            if isinstance(node, _FUNCTIONS):
                functions[node.name] = (index, node)
            elif isinstance(node, (ast.Assign, ast.AnnAssign, ast.AugAssign)):
                targets = node.targets if isinstance(node, ast.Assign) else [node.target]
                names.update(n.id for t in targets for n in ast.walk(t) if isinstance(n, ast.Name))
        for found in _walk(tree):
            if isinstance(found, ast.Import):
                for alias in found.names:  # "import numpy.linalg" binds numpy; "import numpy.linalg as la" binds la
                    top = alias.name.partition(".")[0]
                    aliases[alias.asname or top] = alias.name if alias.asname else top
            elif isinstance(found, ast.ImportFrom) and found.level == 0 and found.module:
                aliases.update((a.asname or a.name, f"{found.module}.{a.name}") for a in found.names if a.name != "*")
    return Document(tuple(sources), functions, aliases, frozenset(names - set(functions)), tuple(notes))


def _parse(text: str, transformer: Any) -> ast.Module:
    """``text`` parsed as Python, else (a magic, a shell line) as IPython translates it."""
    try:
        return ast.parse(text)
    except SyntaxError:
        with warnings.catch_warnings():  # IPython warns of odd line ends; a failure is noted by the caller
            warnings.simplefilter("ignore")
            return ast.parse(transformer.transform_cell(text))


def _why_unparsable(exc: BaseException) -> str:
    if isinstance(exc, SyntaxError):
        return f"does not parse (line {exc.lineno}: {exc.msg})" if exc.lineno else f"does not parse ({exc.msg})"
    if isinstance(exc, UnicodeError):
        return "holds text that is not valid Unicode (a lone surrogate)"
    if isinstance(exc, ValueError):
        return f"cannot be parsed ({exc})"
    return "nests too deeply to be read"


def _walk(tree: ast.AST) -> Iterator[ast.AST]:
    """Every node below ``tree``, without recursion (a hostile cell nests deeper than the stack)."""
    pending = [tree]
    while pending:
        node = pending.pop()
        yield node
        pending.extend(ast.iter_child_nodes(node))


def unit_of(document: Document, function: str, *, kept: frozenset[str]) -> Unit | None:
    """The unit of ``function`` in ``document``, None when the document does not define it. Names in
    ``kept`` (the course's graded functions) are left as they are and their code is not taken in: each
    is compared as a unit of its own. Raises RecursionError on code nested too deeply to walk."""
    if function not in document.functions:
        return None
    walker = _Walker(document, kept)
    queue = [function]
    pieces = []
    while queue:
        name = queue.pop(0)
        index, node = document.functions[name]
        walker.source = index
        walker.function(node, top=True)
        walker.done.add(name)
        queue += [h for h in walker.helpers if h not in walker.done and h not in queue]
        pieces.append(_piece(document, index, node))
    return Unit(function, tuple(walker.tokens), tuple(walker.origins), tuple(pieces), frozenset(walker.signatures))


def _piece(document: Document, index: int, node: ast.FunctionDef | ast.AsyncFunctionDef) -> Piece:
    first = min([node.lineno, *(d.lineno for d in node.decorator_list)])
    lines = document.sources[index].text.splitlines()
    return Piece(index, document.sources[index].where, first, tuple(lines[first - 1:node.end_lineno or first]))


@dataclass
class _Scope:
    """A function's names while it is walked: which it binds, and when each was last and first used."""

    bound: frozenset[str]
    uses: int = 0
    last: dict[str, int] = field(default_factory=dict)
    #: name -> its rank in order of first use.
    first: dict[str, int] = field(default_factory=dict)


def _bound(node: ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda) -> frozenset[str]:
    """The names a function binds: its parameters and what its body assigns (comprehensions included,
    nested functions' own locals not), less what it declares global or nonlocal. Imports are left to the
    aliases of the document."""
    args = node.args
    names = {a.arg for a in [*args.posonlyargs, *args.args, *args.kwonlyargs, args.vararg, args.kwarg] if a}
    free: set[str] = set()
    pending: list[ast.AST] = list(node.body) if isinstance(node.body, list) else [node.body]
    while pending:
        child = pending.pop()
        if isinstance(child, _SCOPES):
            if not isinstance(child, ast.Lambda):
                names.add(child.name)
                pending += child.decorator_list
            continue
        if isinstance(child, ast.Name) and not isinstance(child.ctx, ast.Load):
            names.add(child.id)
        elif isinstance(child, ast.ExceptHandler) and child.name:
            names.add(child.name)
        elif isinstance(child, (ast.Global, ast.Nonlocal)):
            free.update(child.names)
        pending.extend(ast.iter_child_nodes(child))
    return frozenset(names - free)


class _Walker:
    """Emits the tokens of the ``def``s of one unit (see the module's docstring for what is normalised)."""

    def __init__(self, document: Document, kept: frozenset[str]) -> None:
        self.document, self.kept = document, kept
        self.tokens: list[str] = []
        self.origins: list[tuple[int, int]] = []
        self.scopes: list[_Scope] = []
        #: The document's helper functions the unit uses, in order of first use; those already walked.
        self.helpers: list[str] = []
        self.done: set[str] = set()
        self.source = 0
        self.line = 0
        self.signatures: set[int] = set()
        #: While computing a statement's sort key: placeholders are not numbered, helpers not recorded.
        self.blank = False

    def emit(self, token: str) -> None:
        self.tokens.append(token)
        self.origins.append((self.source, self.line))

    # --- names ---

    def name(self, name: str) -> list[str]:
        """The tokens ``name`` stands for where it is used."""
        for scope in reversed(self.scopes):
            if name in scope.bound:
                if self.blank:  # a name seen before the statement keeps its identity in the sort key
                    return [f"r{scope.first[name]}" if name in scope.first else "v"]
                scope.uses += 1
                previous = scope.last.get(name)
                scope.last[name] = scope.uses
                scope.first.setdefault(name, len(scope.first) + 1)
                return [f"v{0 if previous is None else scope.uses - previous}"]
        if name in self.document.functions and name not in self.kept:
            if not self.blank and name not in self.helpers:
                self.helpers.append(name)
            return ["F"]
        if name in self.document.aliases:
            module, *attributes = self.document.aliases[name].split(".")
            return [*(f".{a}" for a in reversed(attributes)), f"m:{module}"]
        if name in self.document.globals:
            return ["G"]
        return [f"n:{name}"]

    def own(self, func: ast.expr) -> bool:
        """Whether a call's target is the author's own function (a helper or a local)."""
        return isinstance(func, ast.Name) and self.name_kind(func.id) in ("local", "helper")

    def name_kind(self, name: str) -> str:
        if any(name in s.bound for s in self.scopes):
            return "local"
        return "helper" if name in self.document.functions and name not in self.kept else "other"

    # --- nodes ---

    def function(self, node: ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda, *, top: bool = False) -> None:
        self.line, start = node.lineno, len(self.tokens)
        self.emit("lambda" if isinstance(node, ast.Lambda) else type(node).__name__)
        if not isinstance(node, ast.Lambda):
            if not top:  # a nested def is a local of the enclosing function
                for token in self.name(node.name):
                    self.emit(token)
            for decorator in node.decorator_list:
                self.node(decorator)
        for default in [*node.args.defaults, *(d for d in node.args.kw_defaults if d is not None)]:
            self.node(default)
        self.scopes.append(_Scope(_bound(node)))
        args = node.args
        for arg in [*args.posonlyargs, *args.args, *args.kwonlyargs, args.vararg, args.kwarg]:
            if arg is not None:
                self.node(arg)
        if isinstance(node, ast.Lambda):
            self.node(node.body)
        else:
            if node.returns is not None:
                self.node(node.returns)
            if top:
                self.signatures.update(range(start, len(self.tokens)))
            self.block(node.body)
        self.scopes.pop()

    def node(self, node: ast.AST) -> None:
        if isinstance(node, (ast.expr_context, ast.Pass)):
            return
        outer = self.line
        self.line = getattr(node, "lineno", outer)
        if isinstance(node, (*_FUNCTIONS, ast.Lambda)):
            self.function(node)
        elif isinstance(node, ast.Name):
            for token in self.name(node.id):
                self.emit(token)
        elif isinstance(node, ast.arg):
            for token in self.name(node.arg):
                self.emit(token)
            if node.annotation is not None:
                self.node(node.annotation)
        elif isinstance(node, ast.Constant):
            value = node.value
            self.emit("S" if isinstance(value, str) else "B" if isinstance(value, bytes) else
                      f"c:{type(value).__name__}:{value!r}")
        elif isinstance(node, ast.JoinedStr):
            self.emit("S")
        elif isinstance(node, ast.Attribute):
            self.emit(f".{node.attr}")
            self.node(node.value)
        elif isinstance(node, ast.Call):
            self.call(node)
        elif isinstance(node, ast.ExceptHandler):
            self.emit("except")
            if node.type is not None:
                self.node(node.type)
            if node.name:
                for token in self.name(node.name):
                    self.emit(token)
            self.block(node.body)
        elif isinstance(node, ast.alias):
            self.emit(f"import:{node.name}")
        elif isinstance(node, ast.ImportFrom):
            self.emit(f"from:{node.module}")
            for alias in node.names:
                self.node(alias)
        elif isinstance(node, (ast.Global, ast.Nonlocal)):
            self.emit(type(node).__name__)
        else:
            self.generic(node)
        self.line = outer

    def call(self, node: ast.Call) -> None:
        self.emit("Call")
        self.node(node.func)
        for arg in node.args:
            self.node(arg)
        own = self.own(node.func)
        for keyword in node.keywords:
            self.emit("kw" if own else f"kw:{keyword.arg or '**'}")
            self.node(keyword.value)

    def generic(self, node: ast.AST) -> None:
        self.emit(type(node).__name__)
        for _, value in ast.iter_fields(node):
            if isinstance(value, list):
                if value and isinstance(value[0], ast.stmt):
                    self.block(value)
                    continue
                for item in value:
                    if isinstance(item, ast.AST):
                        self.node(item)
                    elif item is None:  # a ** entry of a dict display
                        self.emit("None")
            elif isinstance(value, ast.AST):
                self.node(value)

    # --- statements ---

    def block(self, body: list[ast.stmt]) -> None:
        """A block of statements: bare strings (docstrings) and ``pass`` left out, each run of simple
        statements in canonical order."""
        run: list[ast.stmt] = []
        for statement in body:
            if isinstance(statement, ast.Pass) or (isinstance(statement, ast.Expr)
                                                   and isinstance(statement.value, ast.Constant)):
                continue
            if isinstance(statement, _SIMPLE):
                run.append(statement)
                continue
            self.run(run)
            run = []
            self.node(statement)
        self.run(run)

    def run(self, run: list[ast.stmt]) -> None:
        local = frozenset().union(*(scope.bound for scope in self.scopes))
        for statement in _canonical_order(run, self.key, local) if len(run) <= _MAX_RUN else run:
            self.node(statement)

    def key(self, statement: ast.stmt) -> tuple[str, ...]:
        """A statement's tokens with every local name alike: the same whatever the author named things."""
        tokens, origins, blank = self.tokens, self.origins, self.blank
        self.tokens, self.origins, self.blank = [], [], True
        try:
            self.node(statement)
            return tuple(self.tokens)
        finally:
            self.tokens, self.origins, self.blank = tokens, origins, blank


def _effects(statement: ast.stmt, local: frozenset[str]) -> tuple[set[str], set[str]]:
    """(``local`` names read, ``local`` names possibly written) by a simple statement. A call whose value is
    dropped may change what it is given, and a method call may change its object: both count as writes.
    Other names (modules, builtins, the course's functions) order nothing: a function cannot rebind them."""
    reads: set[str] = set()
    writes: set[str] = set()
    for node in _walk(statement):
        if isinstance(node, ast.Name):
            (reads if isinstance(node.ctx, ast.Load) else writes).add(node.id)
        elif isinstance(node, (ast.Subscript, ast.Attribute)) and not isinstance(node.ctx, ast.Load):
            writes.update(n.id for n in _walk(node.value) if isinstance(n, ast.Name))
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and isinstance(node.func.value, ast.Name):
            writes.add(node.func.value.id)
    if isinstance(statement, ast.AugAssign):
        reads |= writes
    if isinstance(statement, ast.Expr):
        writes |= reads
    return reads & local, writes & local


def _canonical_order(run: list[ast.stmt], key: Callable[[ast.stmt], tuple[str, ...]],
                     local: frozenset[str]) -> list[ast.stmt]:
    """``run`` in the one order, among those that keep each statement after the ones it depends on (through
    the ``local`` names), that takes the smallest key first (ties: the order written)."""
    if len(run) < 2:
        return run
    effects = [_effects(s, local) for s in run]
    keys = [key(s) for s in run]
    before = [{i for i in range(j) if effects[i][1] & (effects[j][0] | effects[j][1]) or effects[j][1] & effects[i][0]}
              for j in range(len(run))]
    placed: list[int] = []
    while len(placed) < len(run):
        ready = [j for j in range(len(run)) if j not in placed and before[j] <= set(placed)]
        placed.append(min(ready, key=lambda j: (keys[j], j)))
    return [run[j] for j in placed]


def kgram_hashes(tokens: Sequence[str], k: int) -> list[int]:
    """The 64-bit BLAKE2b hash of every k-gram of ``tokens``, by start position (none when shorter than k)."""
    return [int.from_bytes(hashlib.blake2b("\x1f".join(tokens[i:i + k]).encode(), digest_size=8).digest(), "big")
            for i in range(len(tokens) - k + 1)]


def winnow(hashes: Sequence[int], window: int) -> list[tuple[int, int]]:
    """(hash, position) kept by winnowing: the rightmost minimum of every window of ``window`` hashes,
    each position once (a sequence shorter than one window keeps its minimum)."""
    kept: list[tuple[int, int]] = []
    for start in range(max(len(hashes) - window + 1, 1 if hashes else 0)):
        chunk = hashes[start:start + window]
        low = min(chunk)
        position = start + max(i for i, h in enumerate(chunk) if h == low)
        if not kept or kept[-1][1] != position:
            kept.append((low, position))
    return kept
