"""The import policy: an allowlist, and its static half, run on a notebook's code in the grader's process.

A notebook may import Python's standard library, the top-level modules of the kernel environment
(numpy, matplotlib, ipykernel and what they need: :mod:`.kernel_env`) and the student's own modules
beside the notebook, and nothing else; the rubric's ``forbidden_imports`` takes more away (a module or
a submodule such as ``scipy.spatial.transform``), and its ``forbidden_names`` names inside allowed
modules (``mpl_toolkits.mplot3d.axes3d._Quaternion``). The runtime half is the import block the
kernel boot script installs before any student code runs with the same lists (a forbidden name is
replaced when its module loads), and, under bubblewrap, nothing else is in the sandbox at all.

This scan catches ``import x``, ``from x import y``, and ``__import__`` / ``importlib.import_module`` /
``exec`` / ``eval`` called with literal strings; for the forbidden lists also attribute chains such as
``scipy.spatial.transform``, ``getattr`` with a constant name and ``vars(m)["name"]``, each resolved
through the notebook's imports and aliases (``from mpl_toolkits.mplot3d import axes3d as a3``, then
``a3._Quaternion``). An import the code guards itself, inside a ``try`` one of whose handlers catches
``ImportError`` (or ``ModuleNotFoundError``, ``Exception``, ``BaseException``, a bare ``except``), is
the code's own business: the kernel refuses it at run time, the fallback runs, so it is not refused
here, and neither is an attribute chain on a name that only such an import of a refused module binds
(a guarded import of an allowed module binds its names in the kernel, and their uses are checked).
IPython magics are translated to Python first, as the kernel would.
"""
from __future__ import annotations

import ast
import functools
import gc
import sys
from collections import OrderedDict
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import nbformat

from ..errors import ForbiddenImportError, NotebookInvalidError
from ..notebooks import cell_name
from .kernel_boot import stdlib_modules
from .kernel_env import KernelEnv, current_interpreter, grader_libraries

__all__ = ["ImportPolicy", "Violation", "import_policy", "own_modules", "find_forbidden_imports", "check_imports",
           "STDLIB"]

#: Python's standard library (the kernel's interpreter is this one's base interpreter).
STDLIB = stdlib_modules()


@dataclass(frozen=True)
class ImportPolicy:
    """What a notebook may import: top-level names ``allowed`` (besides :data:`STDLIB`), minus ``forbidden``
    (modules with their submodules) and ``names`` (dotted names inside allowed modules, with what is
    reached through them: ``mpl_toolkits.mplot3d.axes3d._Quaternion``)."""

    allowed: frozenset[str]
    forbidden: tuple[str, ...] = ()
    names: tuple[str, ...] = ()

    def refuses(self, name: str) -> str | None:
        """Why ``name`` (a dotted module name) may not be imported: "forbidden" or "unavailable"; else None."""
        if _matches(name, self.forbidden):
            return "forbidden"
        top = name.partition(".")[0]
        return None if top in STDLIB or top in self.allowed else "unavailable"


def own_modules(folder: Path) -> frozenset[str]:
    """The student's own top-level modules beside the notebook: ``*.py`` files and packages."""
    names = set()
    try:
        entries = list(folder.iterdir())
    except OSError:
        return frozenset()
    for entry in entries:
        if entry.is_symlink():
            continue  # never copied into the kernel's folder
        if entry.suffix == ".py" and entry.is_file() and entry.stem.isidentifier():
            names.add(entry.stem)
        elif entry.is_dir() and entry.name.isidentifier() and (entry / "__init__.py").is_file():
            names.add(entry.name)
    return frozenset(names)


@functools.cache
def _libraries() -> frozenset[str]:
    """The top-level modules of the packages the grader is installed with (scipy, Pinocchio, eigenpy, ...)."""
    return grader_libraries()


def import_policy(env: KernelEnv | None, forbidden: tuple[str, ...], folder: Path,
                  names: tuple[str, ...] = ()) -> ImportPolicy:
    """The policy of a notebook in ``folder`` whose kernel runs from ``env`` (None: this interpreter, whose
    kernel packages are allowed, as in the kernel environment), forbidding the modules ``forbidden`` and
    the dotted ``names``.

    The student's own modules do not include one named like a forbidden module or like a library installed
    with the grader that the kernel environment lacks: an ``eigenpy/`` beside the notebook is eigenpy."""
    modules = (env or current_interpreter()).modules
    own = own_modules(folder) - modules
    if own:  # the grader's libraries (a second or so to list, once per process) only for a folder with modules
        own -= (_libraries() - modules) | {name.partition(".")[0] for name in forbidden}
    return ImportPolicy(modules | own, forbidden, names)


@dataclass(frozen=True)
class Violation:
    cell: int
    line: int
    module: str
    #: The cell as Jupyter shows it ("code cell 2 (`import scipy`)").
    where: str = ""
    #: "forbidden" (the rubric's list) or "unavailable" (not in the kernel environment).
    reason: str = "forbidden"

    def message(self) -> str:
        where = self.where or f"cell {self.cell}"
        if self.reason == "unavailable":
            return (f"{where}, line {self.line} imports {self.module}, which notebooks of this course cannot use: "
                    f"the kernel has Python's standard library, numpy and matplotlib (and your own .py files "
                    f"beside the notebook), nothing else.")
        return (f"{where}, line {self.line} uses {self.module}, which this assignment does not allow. "
                f"Write the functions with numpy; the libraries that solve them for you are off limits.")


def _matches(name: str, forbidden: tuple[str, ...]) -> str | None:
    for module in forbidden:
        if name == module or name.startswith(module + "."):
            return module
    return None


def _dotted(node: ast.AST) -> str | None:
    parts = []
    while isinstance(node, ast.Attribute):
        parts.append(node.attr)
        node = node.value
    if isinstance(node, ast.Name):
        return ".".join([node.id, *reversed(parts)])
    return None


#: What parsing source may raise that the kernel would raise too (the cell then fails there, where the import
#: block holds): a syntax error, a null byte.
_UNPARSABLE = (SyntaxError, ValueError)
#: What it may raise for nesting past the parser's stack: a kernel that raised its recursion limit first
#: could run what the scan cannot read, so such a notebook is refused.
_TOO_DEEP = (RecursionError, MemoryError)


def _too_deep(where: str) -> NotebookInvalidError:
    return NotebookInvalidError(f"{where} nests expressions more deeply than the grader can read (Python's parser "
                                f"gave up), so its imports cannot be checked; write it with less nesting")


#: Handlers that catch a failed import: the names of the exceptions (a bare ``except`` catches it too).
_CATCHES_IMPORT = frozenset({"ImportError", "ModuleNotFoundError", "Exception", "BaseException"})
#: The calls that import the module their first argument names.
_IMPORTERS = ("__import__", "importlib.import_module", "import_module")


def _catches_import(handlers: list[ast.ExceptHandler]) -> bool:
    for handler in handlers:
        caught = handler.type
        kinds = caught.elts if isinstance(caught, ast.Tuple) else [caught]
        if caught is None or any((_dotted(k) or "").rpartition(".")[2] in _CATCHES_IMPORT for k in kinds if k):
            return True
    return False


def _literal(node: ast.AST | None) -> str | None:
    return node.value if isinstance(node, ast.Constant) and isinstance(node.value, str) else None


def _bound(node: ast.Import | ast.ImportFrom, names: tuple[str, ...]) -> dict[str, str]:
    """The names an import binds, each with the dotted name it stands for (of a star import, only those
    of the forbidden ``names`` it binds)."""
    bound = {}
    if isinstance(node, ast.Import):
        for alias in node.names:
            top = alias.name.partition(".")[0]
            bound[alias.asname or top] = alias.name if alias.asname else top
    elif node.module and not node.level:
        for alias in node.names:
            if alias.name == "*":  # what it binds of the forbidden names: the public ones directly in the module
                bound.update({n.rpartition(".")[2]: n for n in names
                              if n.rpartition(".")[0] == node.module and not n.rpartition(".")[2].startswith("_")})
            else:
                bound[alias.asname or alias.name] = f"{node.module}.{alias.name}"
    return bound


def _imported_by(callee: str, call: ast.Call) -> str | None:
    """The module a call to ``__import__`` or ``importlib.import_module`` (``callee``) with a literal name returns."""
    first = _literal(call.args[0]) if call.args else None
    if callee not in _IMPORTERS or first is None:
        return None
    if callee != "__import__":
        return first
    fromlist = next((k.value for k in call.keywords if k.arg == "fromlist"), call.args[3] if len(call.args) > 3 else None)
    empty = fromlist is None or (isinstance(fromlist, (ast.List, ast.Tuple)) and not fromlist.elts)
    return first.partition(".")[0] if empty else first  # __import__ returns the package unless given a fromlist


#: The kinds of :attr:`_Uses.records`: a name read (a use when it is an alias), a dotted name used, modules
#: imported, strings of code run (exec, eval, compile, magics).
_NAME, _USE, _IMPORT, _CODE = range(4)
_TRIES = tuple(t for t in (ast.Try, getattr(ast, "TryStar", None)) if t is not None)  # TryStar: except* (3.11)
_FUNCTIONS = (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)
_MAGICS = ("run_line_magic", "run_cell_magic")


def _node_types(cls: type[ast.AST]) -> Iterator[type[ast.AST]]:
    yield cls
    for sub in cls.__subclasses__():
        yield from _node_types(sub)


#: Fields that hold no node, or only leaves the scan never looks into: a context (``Load``, ``Store``), an
#: operator, the ``alias`` nodes of an import (read from the import itself), names, numbers and comments.
_LEAVES = frozenset({"ctx", "op", "ops", "names", "id", "attr", "name", "asname", "arg", "module", "level",
                     "type_comment", "kind", "conversion", "is_async", "simple", "tag", "kwd_attrs", "rest"})
#: The fields of each node type that may hold nodes the scan must reach: all of ``ast.iter_child_nodes``'s but
#: :data:`_LEAVES` and a constant's value.
_CHILDREN: dict[type, tuple[str, ...]] = {
    cls: () if cls is ast.Constant else tuple(f for f in cls._fields if f not in _LEAVES)
    for cls in _node_types(ast.AST)}
#: The types the walk looks at (besides a name, a ``try`` and a function).
_LOOKED_AT = frozenset({ast.Attribute, ast.Call, ast.Subscript, ast.Import, ast.ImportFrom, ast.Assign})


@dataclass
class _Uses:
    """What one parsed source holds that the policy looks at, from one walk of its tree (which is then dropped).

    ``records`` are ``(kind, line, what)`` in the order of ``ast.walk`` (breadth first), the order the
    findings keep; a record equal to an earlier one is left out, as it could find nothing new. For
    :data:`_IMPORT` and :data:`_CODE` the modules and strings given are outside any guarding ``try``, or
    ``what`` says whether they are. ``bindings`` are what each import binds, with whether it is guarded;
    ``assignments`` are ``(names, text, is_call, guarded)`` of the assignments whose value may stand for a
    module: ``text`` is the dotted value, or the module an import call returns."""

    records: list[tuple[int, int, Any]]
    bindings: list[tuple[dict[str, str], bool]]
    assignments: list[tuple[list[str], str, bool, bool]]


def _read(source: str, policy: ImportPolicy, guarded: bool = False, binds: bool = True) -> _Uses:
    """``source`` parsed and walked once (:func:`_walk`), with the cyclic garbage collector paused: AST nodes
    are tracked containers, and building a tree of a million of them set the collector off again and again
    (half of ``ast.parse``'s time on a long cell); a tree holds no reference cycle, so it is freed without it.
    Raises what ``ast.parse`` raises."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        return _walk(ast.parse(source), policy, guarded, binds)
    finally:
        if enabled:
            gc.enable()


def _walk(tree: ast.AST, policy: ImportPolicy, guarded: bool = False, binds: bool = True) -> _Uses:
    """What ``tree`` holds that the policy looks at (:class:`_Uses`); ``guarded``: the whole tree runs inside a
    ``try`` that catches a failed import; ``binds``: with its assignments (not of code in strings, whose names
    the aliases do not follow).

    One loop over a list it appends to, breadth first as ``ast.walk``, dispatching on the node's type. A node
    runs guarded inside a ``try`` one of whose handlers catches a failed import: its body does, its handlers
    and ``else``/``finally`` do not, and neither does the body of a function defined there (it runs when
    called). The ids of the nodes that run guarded are kept in ``region``, empty in a tree without such a
    ``try``, which then costs nothing more."""
    records: list[tuple[int, int, Any]] = []
    bindings: list[tuple[dict[str, str], bool]] = []
    assignments: list[tuple[list[str], str, bool, bool]] = []
    seen: set[tuple[int, Any]] = set()
    names: set[str] = set()  # the names recorded, apart from `seen`: a name is the commonest node

    def record(kind: int, line: int, what: Any) -> None:
        if (kind, what) not in seen:  # the same use again finds the same modules, which are reported once
            seen.add((kind, what))
            records.append((kind, line, what))

    # A dotted name longer than every refused one matches what its first `longest` characters match (and so does
    # its alias's resolution), so the names of a long chain of attributes are cut there: a chain of n links
    # then costs n, not n * n.
    longest = max(map(len, policy.forbidden + policy.names), default=0) + 1
    chains: dict[int, str | None] = {}  # the dotted names of the inner links of the chains met
    region: set[int] = {id(tree)} if guarded else set()
    queue: list[Any] = [tree]
    for node in queue:  # appended to as it goes: ast.walk's order
        kind = type(node)
        fields = _CHILDREN.get(kind)
        if fields is None:
            continue  # a None: a dict's key (**spread), an absent part of a slice
        if kind is ast.Name:
            if node.id not in names:
                names.add(node.id)
                records.append((_NAME, node.lineno, node.id))
            continue
        if not fields and kind not in _LOOKED_AT:
            continue  # a constant, a pass: nothing to look at or below
        inside = id(node) in region if region else False
        if kind in _LOOKED_AT:
            if kind is ast.Attribute:
                dotted = chains.pop(id(node)) if id(node) in chains else _chain(node, chains, longest)
                if dotted is not None:
                    record(_USE, node.lineno, dotted)
            elif kind is ast.Call:
                _call(node, inside, record)
            elif kind is ast.Subscript:
                _subscript(node, record)
            elif kind is ast.Assign:
                if binds:
                    _assignment(node, inside, assignments)
            else:
                _import(node, inside, policy, record, bindings)
        start = len(queue)
        for field in fields:
            child = getattr(node, field)
            if type(child) is list:
                queue.extend(child)
            elif isinstance(child, ast.AST):
                queue.append(child)
        if inside:
            if kind in _FUNCTIONS:
                body = {id(b) for b in (node.body if isinstance(node.body, list) else [node.body])}
                region.update(id(child) for child in queue[start:] if id(child) not in body)
            else:
                region.update(map(id, queue[start:]))
        elif kind in _TRIES and _catches_import(node.handlers):
            region.update(map(id, node.body))
    return _Uses(records, bindings, assignments)


def _subscript(node: ast.Subscript, record: Callable[[int, int, Any], None]) -> None:
    """``vars(m)["name"]`` and ``m.__dict__["name"]``: ``m.name``."""
    key, owner = _literal(node.slice), node.value
    if isinstance(owner, ast.Call) and _dotted(owner.func) == "vars" and len(owner.args) == 1:
        dotted = _dotted(owner.args[0])
    elif isinstance(owner, ast.Attribute) and owner.attr == "__dict__":
        dotted = _dotted(owner.value)
    else:
        return
    if key and dotted:
        record(_USE, node.lineno, f"{dotted}.{key}")


def _import(node: ast.Import | ast.ImportFrom, guarded: bool, policy: ImportPolicy,
            record: Callable[[int, int, Any], None], bindings: list[tuple[dict[str, str], bool]]) -> None:
    if isinstance(node, ast.Import):
        modules = tuple(alias.name for alias in node.names)
    elif node.module and not node.level:
        modules = (node.module, *(f"{node.module}.{alias.name}" for alias in node.names))
    else:
        modules = ()
    if modules and not guarded:
        record(_IMPORT, node.lineno, modules)
    bound = _bound(node, policy.names)
    if bound:
        bindings.append((bound, guarded))


def _assignment(node: ast.Assign, guarded: bool, assignments: list[tuple[list[str], str, bool, bool]]) -> None:
    """An assignment whose value may stand for a module (an import call, a dotted name) to names."""
    targets = [t.id for t in node.targets if isinstance(t, ast.Name)]
    value = node.value
    if not targets:
        return
    if isinstance(value, ast.Call):
        module = _imported_by(_dotted(value.func) or "", value)
        if module is not None:
            assignments.append((targets, module, True, guarded))
    else:
        dotted = _dotted(value)
        if dotted is not None:
            assignments.append((targets, dotted, False, guarded))


def _chain(outer: ast.Attribute, chains: dict[int, str | None], longest: int) -> str | None:
    """The dotted name of the chain of attributes ``outer`` ends (None unless it begins with a name), each cut
    after the first attribute that makes its part after the root longer than ``longest``; those of its inner
    links are put in ``chains``."""
    links = []
    node: ast.AST = outer
    while isinstance(node, ast.Attribute):
        links.append(node)
        node = node.value
    if not isinstance(node, ast.Name):
        chains.update((id(link), None) for link in links[1:])
        return None
    rest = ""
    for link in reversed(links):
        if len(rest) <= longest:
            rest = f"{rest}.{link.attr}" if rest else link.attr
            dotted = f"{node.id}.{rest}"
        chains[id(link)] = dotted
    return chains.pop(id(outer))


def _call(node: ast.Call, guarded: bool, record: Callable[[int, int, Any], None]) -> None:
    """The records of a call: an import (``__import__``, ``import_module``), ``getattr`` with a constant name,
    code in strings (``exec("...")``, and magics such as ``%time``, which IPython turns into calls)."""
    callee = _dotted(node.func) or ""
    imported = _imported_by(callee, node)
    if imported is not None:
        if not guarded:
            record(_IMPORT, node.lineno, (_literal(node.args[0]) or imported,))
    elif callee == "getattr" and len(node.args) >= 2:
        dotted, name = _dotted(node.args[0]), _literal(node.args[1])
        if dotted and name:
            record(_USE, node.lineno, f"{dotted}.{name}")
    elif callee in ("exec", "eval", "compile") or (isinstance(node.func, ast.Attribute) and node.func.attr in _MAGICS):
        sources = tuple(source for source in map(_literal, node.args) if source is not None)
        if sources:
            record(_CODE, node.lineno, (sources, callee, guarded))


def _aliases(cells: list[_Uses], policy: ImportPolicy) -> tuple[dict[str, str], frozenset[str]]:
    """What the notebook's names stand for, from its imports (``import a.b as x``, ``from a import b``, a star
    import of forbidden names) and the assignments of what those reach (``m = axes3d``,
    ``m = importlib.import_module("a.b")``); and apart, the names only guarded imports that ``policy``
    refuses bind: the kernel refuses those imports and the fallback runs, so they are the code's own
    business. A guarded import the policy allows binds its names like any other."""
    def refused(target: str) -> bool:
        return bool(_matches(target, policy.forbidden) or _matches(target, policy.names) or policy.refuses(target))

    aliases: dict[str, str] = {}
    fallbacks: set[str] = set()
    for uses in cells:
        for bound, inside in uses.bindings:
            for name, target in bound.items():
                if inside and refused(target):
                    fallbacks.add(name)
                else:
                    aliases[name] = target
    assignments = [assignment for uses in cells for assignment in uses.assignments]
    for _ in range(3):  # an alias of an alias, whatever the order of the cells
        for names, text, is_call, inside in assignments:
            value = text if is_call else _resolved(text, aliases)
            if value is None:
                continue
            for name in names:
                if inside and is_call and refused(value):  # m = import_module(...)
                    fallbacks.add(name)
                else:
                    aliases[name] = value
    return aliases, frozenset(fallbacks - set(aliases))


def _resolved(dotted: str, aliases: dict[str, str]) -> str | None:
    """The dotted name ``dotted`` (an alias and the attributes read from it) stands for; None if its root is no alias."""
    root, _, rest = dotted.partition(".")
    if root not in aliases:
        return None
    return f"{aliases[root]}.{rest}" if rest else aliases[root]


class _Scan:
    """The uses one cell makes of what ``policy`` refuses (and of the code given to exec, eval and magics
    in it, 3 levels deep), given the notebook's ``aliases`` and the names only guarded imports bind."""

    def __init__(self, policy: ImportPolicy, aliases: dict[str, str], guarded_roots: frozenset[str],
                 code: dict[tuple[str, bool, int], list[tuple[str, str]]]) -> None:
        self.policy, self.aliases, self.guarded_roots = policy, aliases, guarded_roots
        #: (line, module or name, reason) of each use found
        self.found: list[tuple[int, str, str]] = []
        #: What each string of code (guarded or not, at a depth) was found to use: a pure function of these, the
        #: policy, the aliases and the guarded roots, which are the notebook's, so shared by its cells' scans.
        self.code_found = code

    def scan(self, uses: _Uses, depth: int = 0) -> None:
        for kind, line, what in uses.records:
            if kind == _NAME:
                if what in self.aliases:
                    self.used(line, what)
            elif kind == _USE:
                self.used(line, what)
            elif kind == _IMPORT:
                self.imported(line, what)
            elif depth < 3:
                sources, callee, guarded = what
                self.code(line, sources, callee, guarded, depth)

    def code(self, line: int, sources: tuple[str, ...], callee: str, guarded: bool, depth: int) -> None:
        """The code given to exec, eval, compile or a magic on ``line``: its uses are that line's."""
        for source in sources:
            known = self.code_found.get((source, guarded, depth))
            if known is not None:  # the same string again (the same cell magic in many cells)
                self.found.extend((line, m, r) for m, r in known)
                continue
            before = len(self.found)
            try:
                inner = _read(source, self.policy, guarded, binds=False)
            except _UNPARSABLE:  # it fails in the kernel too, where the import block still holds
                inner = _Uses([], [], [])
            except _TOO_DEEP as exc:
                raise _too_deep(f"the code given to {callee or 'a magic'} on line {line}") from exc
            self.scan(inner, depth + 1)
            self.code_found[(source, guarded, depth)] = [(m, r) for _, m, r in self.found[before:]]
            self.found[before:] = [(line, m, r) for _, m, r in self.found[before:]]

    def imported(self, line: int, names: tuple[str, ...]) -> None:
        """Modules (and names in them) imported: against the forbidden lists, then the allowlist."""
        for name in names:
            refused = _matches(name, self.policy.forbidden) or _matches(name, self.policy.names)
            if refused:
                self.found.append((line, refused, "forbidden"))
            elif self.policy.refuses(name):
                self.found.append((line, name.partition(".")[0], "unavailable"))

    def used(self, line: int, dotted: str) -> None:
        """A dotted name used (it may be a variable's, not a module's): against the forbidden lists, as written
        and resolved through the aliases; not when its root is a name only a guarded import binds."""
        if dotted.partition(".")[0] in self.guarded_roots:
            return
        for name in {dotted, _resolved(dotted, self.aliases) or dotted}:
            refused = _matches(name, self.policy.forbidden) or _matches(name, self.policy.names)
            if refused:
                self.found.append((line, refused, "forbidden"))


def _transformed(source: str) -> str:
    from IPython.core.inputtransformer2 import TransformerManager

    return str(TransformerManager().transform_cell(source))  # type: ignore[no-untyped-call]  # IPython's is unannotated


class _Remembered:
    """A least-recently-used memory of ``_transformed``, bounded by the bytes its texts take
    (``sys.getsizeof`` of each cell and its transformation), not by their count: a class of long cells
    cannot grow it past ``budget``; an entry over a sixteenth of it is not kept."""

    def __init__(self, budget: int) -> None:
        self.budget = budget
        self.used = 0
        self._texts: OrderedDict[str, tuple[str, int]] = OrderedDict()

    def __call__(self, source: str) -> str:
        kept = self._texts.get(source)
        if kept is not None:
            self._texts.move_to_end(source)
            return kept[0]
        python = _transformed(source)
        size = sys.getsizeof(source) + sys.getsizeof(python)
        if size <= self.budget // 16:
            self._texts[source] = (python, size)
            self.used += size
            while self.used > self.budget:
                _, (_, dropped) = self._texts.popitem(last=False)
                self.used -= dropped
        return python


#: The process's memory of cell transformations: 16 MiB at most.
_as_python_remembered = _Remembered(16 * 2**20)


def _as_python(source: str) -> str:
    """A cell's code as the kernel runs it: IPython's input transformations (magics, shell escapes, prompts)
    applied. A pure function of the text, remembered per process (:class:`_Remembered`): most cells of a
    class are the released ones, the same for every student, and the transformation costs milliseconds a cell."""
    return _as_python_remembered(source)


def find_forbidden_imports(nb: nbformat.NotebookNode, policy: ImportPolicy) -> list[Violation]:
    """Every use of a module ``policy`` refuses in the notebook's code cells."""
    cells: dict[int, _Uses] = {}
    read: dict[str, _Uses] = {}  # by the cell's Python: what _read gives is a pure function of it and the policy
    for index, cell in enumerate(nb.cells):
        if cell.cell_type != "code":
            continue
        python = _as_python(cell.source)
        try:
            if python not in read:
                read[python] = _read(python, policy)
            cells[index] = read[python]
        except _UNPARSABLE:
            continue  # the cell will fail to run, which the kernel reports
        except _TOO_DEEP as exc:
            raise _too_deep(cell_name(nb, index)) from exc
    aliases, guarded_roots = _aliases(list(cells.values()), policy)
    violations = []
    code: dict[tuple[str, bool, int], list[tuple[str, str]]] = {}
    for index, uses in cells.items():
        scan = _Scan(policy, aliases, guarded_roots, code)
        try:
            scan.scan(uses)
        except NotebookInvalidError as exc:
            raise NotebookInvalidError(f"{cell_name(nb, index)}: {exc}") from exc
        seen = set()
        for line, module, reason in scan.found:
            if module not in seen:
                seen.add(module)
                violations.append(Violation(index, line, module, cell_name(nb, index), reason))
    return violations


def check_imports(nb: nbformat.NotebookNode, policy: ImportPolicy) -> None:
    """Raise :class:`ForbiddenImportError`, naming every use, if the notebook uses a module ``policy`` refuses."""
    violations = find_forbidden_imports(nb, policy)
    if violations:
        raise ForbiddenImportError(" ".join(v.message() for v in violations))
