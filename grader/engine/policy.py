"""The import policy: an allowlist, and its static half, run on a notebook's code in the grader's process.

A notebook may import Python's standard library, the top-level modules of the kernel environment
(numpy, matplotlib, ipykernel and what they need: :mod:`.kernel_env`) and the student's own modules
beside the notebook, and nothing else; the rubric's ``forbidden_imports`` takes more away (a module or
a submodule such as ``scipy.spatial.transform``). The runtime half is the import block the kernel boot
script installs before any student code runs with the same lists, and, under bubblewrap, nothing
else is in the sandbox at all. This scan catches ``import x``, ``from x import y``, and
``__import__`` / ``importlib.import_module`` / ``exec`` / ``eval`` called with literal strings, and, for
the forbidden list, attribute chains such as ``scipy.spatial.transform``. IPython magics are
translated to Python first, as the kernel would.
"""
from __future__ import annotations

import ast
import functools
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
    (modules with their submodules)."""

    allowed: frozenset[str]
    forbidden: tuple[str, ...] = ()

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


def import_policy(env: KernelEnv | None, forbidden: tuple[str, ...], folder: Path) -> ImportPolicy:
    """The policy of a notebook in ``folder`` whose kernel runs from ``env`` (None: this interpreter, whose
    kernel packages are allowed, as in the kernel environment).

    The student's own modules do not include one named like a forbidden module or like a library installed
    with the grader that the kernel environment lacks: an ``eigenpy/`` beside the notebook is eigenpy."""
    modules = (env or current_interpreter()).modules
    taken = (_libraries() - modules) | {name.partition(".")[0] for name in forbidden}
    return ImportPolicy(modules | (own_modules(folder) - taken), forbidden)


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


def _scan(tree: ast.AST, policy: ImportPolicy, depth: int = 0) -> list[tuple[int, str, str]]:
    """(line, module, reason) of each use ``policy`` refuses: imports against both lists, attribute chains
    (which may be variables, not modules) against the forbidden list only."""
    found = []
    for node in ast.walk(tree):
        names: list[str] = []
        imported = True
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            names = [node.module] + [f"{node.module}.{alias.name}" for alias in node.names]
        elif isinstance(node, ast.Attribute):
            dotted = _dotted(node)
            names, imported = ([dotted] if dotted and "." in dotted else []), False
        elif isinstance(node, ast.Call):
            callee = _dotted(node.func) or ""
            literal = (node.args[0].value if node.args and isinstance(node.args[0], ast.Constant)
                       and isinstance(node.args[0].value, str) else None)
            if literal is not None and callee in ("__import__", "importlib.import_module", "import_module"):
                names = [literal]
            elif depth < 3 and (callee in ("exec", "eval", "compile") or (
                    isinstance(node.func, ast.Attribute) and node.func.attr in ("run_line_magic", "run_cell_magic"))):
                # code inside strings: exec("..."), and magics such as %time, which IPython turns into calls
                for arg in node.args:
                    if isinstance(arg, ast.Constant) and isinstance(arg.value, str):
                        try:
                            inner = ast.parse(arg.value)
                        except _UNPARSABLE:  # it fails in the kernel too, where the import block still holds
                            continue
                        except _TOO_DEEP as exc:
                            raise _too_deep(f"the code given to {callee or 'a magic'} on line {node.lineno}") from exc
                        found += [(node.lineno, m, r) for _, m, r in _scan(inner, policy, depth + 1)]
        for name in names:
            module = _matches(name, policy.forbidden)
            if module:
                found.append((getattr(node, "lineno", 0), module, "forbidden"))
            elif imported and policy.refuses(name):
                found.append((getattr(node, "lineno", 0), name.partition(".")[0], "unavailable"))
    return found


def find_forbidden_imports(nb: nbformat.NotebookNode, policy: ImportPolicy) -> list[Violation]:
    """Every use of a module ``policy`` refuses in the notebook's code cells."""
    from IPython.core.inputtransformer2 import TransformerManager

    transformer = TransformerManager()  # type: ignore[no-untyped-call]  # IPython's is unannotated
    violations = []
    for index, cell in enumerate(nb.cells):
        if cell.cell_type != "code":
            continue
        try:
            tree = ast.parse(transformer.transform_cell(cell.source))
        except _UNPARSABLE:
            continue  # the cell will fail to run, which the kernel reports
        except _TOO_DEEP as exc:
            raise _too_deep(cell_name(nb, index)) from exc
        try:
            found = _scan(tree, policy)
        except NotebookInvalidError as exc:
            raise NotebookInvalidError(f"{cell_name(nb, index)}: {exc}") from exc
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
