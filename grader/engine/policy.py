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
import collections
import functools
import sys
from collections import OrderedDict
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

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


def _walk(node: ast.AST, guarded: bool = False) -> Iterator[tuple[ast.AST, bool]]:
    """Every node below ``node`` (itself included, in ``ast.walk``'s order), with whether it runs inside a
    ``try`` that catches a failed import: the ``try``'s body does, its handlers and ``else``/``finally`` do
    not, and neither does the body of a function defined there (it runs when called)."""
    pending = collections.deque([(node, guarded)])
    while pending:
        node, guarded = pending.popleft()
        yield node, guarded
        if isinstance(node, ast.Try) or type(node).__name__ == "TryStar":  # TryStar: except* (Python 3.11)
            inner = guarded or _catches_import(node.handlers)  # type: ignore[attr-defined]  # Try or TryStar
            pending.extend((child, inner) for child in node.body)  # type: ignore[attr-defined]
            pending.extend((child, guarded) for child in [*node.handlers, *node.orelse, *node.finalbody])  # type: ignore[attr-defined]
        elif isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
            body = node.body if isinstance(node.body, list) else [node.body]
            pending.extend((child, guarded and not any(child is b for b in body)) for child in ast.iter_child_nodes(node))
        else:
            pending.extend((child, guarded) for child in ast.iter_child_nodes(node))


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


def _imported_by(call: ast.Call) -> str | None:
    """The module a call to ``__import__`` or ``importlib.import_module`` with a literal name returns."""
    callee, first = _dotted(call.func) or "", _literal(call.args[0]) if call.args else None
    if callee not in _IMPORTERS or first is None:
        return None
    if callee != "__import__":
        return first
    fromlist = next((k.value for k in call.keywords if k.arg == "fromlist"), call.args[3] if len(call.args) > 3 else None)
    empty = fromlist is None or (isinstance(fromlist, (ast.List, ast.Tuple)) and not fromlist.elts)
    return first.partition(".")[0] if empty else first  # __import__ returns the package unless given a fromlist


def _aliases(trees: list[ast.AST], policy: ImportPolicy) -> tuple[dict[str, str], frozenset[str]]:
    """What the notebook's names stand for, from its imports (``import a.b as x``, ``from a import b``, a star
    import of forbidden names) and the assignments of what those reach (``m = axes3d``,
    ``m = importlib.import_module("a.b")``); and apart, the names only guarded imports that ``policy``
    refuses bind: the kernel refuses those imports and the fallback runs, so they are the code's own
    business. A guarded import the policy allows binds its names like any other."""
    def refused(target: str) -> bool:
        return bool(_matches(target, policy.forbidden) or _matches(target, policy.names) or policy.refuses(target))

    aliases: dict[str, str] = {}
    fallbacks: set[str] = set()
    assignments: list[tuple[ast.Assign, bool]] = []
    for tree in trees:
        for node, inside in _walk(tree):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                for name, target in _bound(node, policy.names).items():
                    if inside and refused(target):
                        fallbacks.add(name)
                    else:
                        aliases[name] = target
            elif isinstance(node, ast.Assign):
                assignments.append((node, inside))
    for _ in range(3):  # an alias of an alias, whatever the order of the cells
        for node, inside in assignments:
            value = _stands_for(node.value, aliases)
            if value is None:
                continue
            for name in (t.id for t in node.targets if isinstance(t, ast.Name)):
                if inside and isinstance(node.value, ast.Call) and refused(value):  # m = import_module(...)
                    fallbacks.add(name)
                else:
                    aliases[name] = value
    return aliases, frozenset(fallbacks - set(aliases))


def _stands_for(value: ast.AST, aliases: dict[str, str]) -> str | None:
    """The dotted name a value stands for: an imported module, or an alias and the attributes read from it."""
    if isinstance(value, ast.Call):
        return _imported_by(value)
    dotted = _dotted(value)
    root, _, rest = (dotted or "").partition(".")
    return (f"{aliases[root]}.{rest}" if rest else aliases[root]) if root in aliases else None


class _Scan:
    """The uses one cell makes of what ``policy`` refuses (and of the code given to exec, eval and magics
    in it, 3 levels deep), given the notebook's ``aliases`` and the names only guarded imports bind."""

    def __init__(self, policy: ImportPolicy, aliases: dict[str, str], guarded_roots: frozenset[str]) -> None:
        self.policy, self.aliases, self.guarded_roots = policy, aliases, guarded_roots
        #: (line, module or name, reason) of each use found
        self.found: list[tuple[int, str, str]] = []

    def scan(self, tree: ast.AST, guarded: bool = False, depth: int = 0) -> None:
        for node, inside in _walk(tree, guarded):
            line = getattr(node, "lineno", 0)
            if isinstance(node, ast.Import) and not inside:
                self.imported(line, [alias.name for alias in node.names])
            elif isinstance(node, ast.ImportFrom) and node.module and not node.level and not inside:
                self.imported(line, [node.module] + [f"{node.module}.{alias.name}" for alias in node.names])
            elif isinstance(node, ast.Attribute):
                dotted = _dotted(node)
                if dotted and "." in dotted:
                    self.used(line, dotted)
            elif isinstance(node, ast.Name) and node.id in self.aliases:
                self.used(line, node.id)
            elif isinstance(node, ast.Subscript):
                self.subscripted(node, line)
            elif isinstance(node, ast.Call):
                self.called(node, line, inside, depth)

    def subscripted(self, node: ast.Subscript, line: int) -> None:
        """``vars(m)["name"]`` and ``m.__dict__["name"]``: ``m.name``."""
        key, owner = _literal(node.slice), node.value
        if isinstance(owner, ast.Call) and _dotted(owner.func) == "vars" and len(owner.args) == 1:
            dotted = _dotted(owner.args[0])
        elif isinstance(owner, ast.Attribute) and owner.attr == "__dict__":
            dotted = _dotted(owner.value)
        else:
            return
        if key and dotted:
            self.used(line, f"{dotted}.{key}")

    def called(self, node: ast.Call, line: int, guarded: bool, depth: int) -> None:
        callee = _dotted(node.func) or ""
        imported = _imported_by(node)
        if imported is not None:
            if not guarded:
                self.imported(line, [_literal(node.args[0]) or imported])
        elif callee == "getattr" and len(node.args) >= 2:
            dotted, name = _dotted(node.args[0]), _literal(node.args[1])
            if dotted and name:
                self.used(line, f"{dotted}.{name}")
        elif depth < 3 and (callee in ("exec", "eval", "compile") or (
                isinstance(node.func, ast.Attribute) and node.func.attr in ("run_line_magic", "run_cell_magic"))):
            # code inside strings: exec("..."), and magics such as %time, which IPython turns into calls
            for arg in node.args:
                source = _literal(arg)
                if source is None:
                    continue
                try:
                    inner = ast.parse(source)
                except _UNPARSABLE:  # it fails in the kernel too, where the import block still holds
                    continue
                except _TOO_DEEP as exc:
                    raise _too_deep(f"the code given to {callee or 'a magic'} on line {node.lineno}") from exc
                before = len(self.found)
                self.scan(inner, guarded, depth + 1)
                self.found[before:] = [(line, m, r) for _, m, r in self.found[before:]]

    def imported(self, line: int, names: list[str]) -> None:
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
        root, _, rest = dotted.partition(".")
        if root in self.guarded_roots:
            return
        resolved = self.aliases.get(root)
        for name in {dotted, (f"{resolved}.{rest}" if rest else resolved) if resolved else dotted}:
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
    trees: dict[int, ast.AST] = {}
    for index, cell in enumerate(nb.cells):
        if cell.cell_type != "code":
            continue
        try:
            trees[index] = ast.parse(_as_python(cell.source))
        except _UNPARSABLE:
            continue  # the cell will fail to run, which the kernel reports
        except _TOO_DEEP as exc:
            raise _too_deep(cell_name(nb, index)) from exc
    aliases, guarded_roots = _aliases(list(trees.values()), policy)
    violations = []
    for index, tree in trees.items():
        scan = _Scan(policy, aliases, guarded_roots)
        try:
            scan.scan(tree)
        except NotebookInvalidError as exc:
            raise NotebookInvalidError(f"{cell_name(nb, index)}: {exc}") from exc
        found = scan.found
        seen = set()
        for line, module, reason in found:
            if module not in seen:
                seen.add(module)
                violations.append(Violation(index, line, module, cell_name(nb, index), reason))
    return violations


def check_imports(nb: nbformat.NotebookNode, policy: ImportPolicy) -> None:
    """Raise :class:`ForbiddenImportError`, naming every use, if the notebook uses a module ``policy`` refuses."""
    violations = find_forbidden_imports(nb, policy)
    if violations:
        raise ForbiddenImportError(" ".join(v.message() for v in violations))
