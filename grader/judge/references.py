"""The reference implementations: the master notebooks' own functions, loaded in the grader's process.

The masters are trusted (they are the instructor's). Only their definitions are executed: the
imports, functions and classes of each code cell, not the checks or figures between them.
"""
from __future__ import annotations

import ast
import inspect
import types
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import nbformat

from ..errors import SolutionError
from ..layout import Layout
from ..notebooks import code_cells, read_notebook
from ..rubric import NotebookRubric

__all__ = ["References", "load_references", "definitions_only", "trusted_namespace"]

_DEFINITIONS = (ast.Import, ast.ImportFrom, ast.FunctionDef, ast.ClassDef)


def definitions_only(source: str, filename: str) -> types.CodeType:
    """Compile only the imports and definitions of a cell's source."""
    tree = ast.parse(source, filename=filename)
    tree.body = [node for node in tree.body if isinstance(node, _DEFINITIONS)]
    return compile(tree, filename, "exec")


@dataclass(frozen=True)
class References:
    """The reference functions of one notebook, by name."""

    notebook: str
    functions: dict[str, Callable[..., Any]]

    def __getitem__(self, name: str) -> Callable[..., Any]:
        return self.functions[name]

    def signature(self, name: str) -> str:
        return f"{name}{inspect.signature(self.functions[name])}"


def trusted_namespace(nb: nbformat.NotebookNode, where: str, module: str) -> dict[str, Any]:
    """The namespace made by running the imports and definitions of a trusted notebook's code cells
    (a master, or the kit's own test notebooks); never for students' notebooks."""
    namespace: dict[str, Any] = {"__name__": module}
    for index, source in code_cells(nb):
        cell = f"{where}, cell {index}"
        try:
            exec(definitions_only(source, cell), namespace)
        except Exception as exc:
            raise SolutionError(f"{cell} does not run: {type(exc).__name__}: {exc}") from exc
    return namespace


def load_references(layout: Layout, rubric: NotebookRubric) -> References:
    """Load the master notebook for ``rubric`` and return its graded functions."""
    path = layout.solution(rubric.notebook)
    try:
        nb = read_notebook(path)
    except Exception as exc:
        raise SolutionError(f"cannot read the master notebook {path}: {exc}") from exc
    namespace = trusted_namespace(nb, path.name, f"kinegrade_reference_{rubric.notebook}")
    missing = [f.name for f in rubric.functions if not callable(namespace.get(f.name))]
    if missing:
        raise SolutionError(f"{path.name} does not define {', '.join(missing)}, which the rubric grades")
    return References(rubric.notebook, {f.name: namespace[f.name] for f in rubric.functions})
