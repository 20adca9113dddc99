"""The import policy's static half: find forbidden imports in a notebook's code, in the grader's process.

The runtime half is the import block the kernel boot script installs before any student code
runs, and, under bubblewrap, the forbidden packages are hidden from the kernel altogether. This
scan catches ``import x``, ``from x import y``, attribute chains such as ``scipy.spatial.transform``,
and ``__import__`` / ``importlib.import_module`` / ``exec`` / ``eval`` called with literal strings.
IPython magics are translated to Python first, as the kernel would.
"""
from __future__ import annotations

import ast
from dataclasses import dataclass

import nbformat

from ..errors import ForbiddenImportError
from .notebook import cell_name

__all__ = ["Violation", "find_forbidden_imports", "check_imports"]


@dataclass(frozen=True)
class Violation:
    cell: int
    line: int
    module: str
    #: The cell as Jupyter shows it ("code cell 2 (`import scipy`)").
    where: str = ""

    def message(self) -> str:
        where = self.where or f"cell {self.cell}"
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


def _scan(tree: ast.AST, forbidden: tuple[str, ...], depth: int = 0) -> list[tuple[int, str]]:
    found = []
    for node in ast.walk(tree):
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            names = [node.module] + [f"{node.module}.{alias.name}" for alias in node.names]
        elif isinstance(node, ast.Attribute):
            dotted = _dotted(node)
            names = [dotted] if dotted and "." in dotted else []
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
                        except SyntaxError:
                            continue
                        found += [(node.lineno, m) for _, m in _scan(inner, forbidden, depth + 1)]
        for name in names:
            module = _matches(name, forbidden)
            if module:
                found.append((getattr(node, "lineno", 0), module))
    return found


def find_forbidden_imports(nb: nbformat.NotebookNode, forbidden: tuple[str, ...]) -> list[Violation]:
    """Every use of a forbidden module in the notebook's code cells."""
    if not forbidden:
        return []
    from IPython.core.inputtransformer2 import TransformerManager

    transformer = TransformerManager()  # type: ignore[no-untyped-call]  # IPython's is unannotated
    violations = []
    for index, cell in enumerate(nb.cells):
        if cell.cell_type != "code":
            continue
        try:
            tree = ast.parse(transformer.transform_cell(cell.source))
        except (SyntaxError, ValueError, RecursionError, MemoryError):
            continue  # the cell will fail to run, which the kernel reports
        seen = set()
        for line, module in _scan(tree, forbidden):
            if module not in seen:
                seen.add(module)
                violations.append(Violation(index, line, module, cell_name(nb, index)))
    return violations


def check_imports(nb: nbformat.NotebookNode, forbidden: tuple[str, ...]) -> None:
    """Raise :class:`ForbiddenImportError`, naming every use, if the notebook uses a forbidden module."""
    violations = find_forbidden_imports(nb, forbidden)
    if violations:
        raise ForbiddenImportError(" ".join(v.message() for v in violations))
