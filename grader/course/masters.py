"""Master notebooks: the solution regions that release strips, and the graded functions they define.

A graded function is a public top-level function defined in a code cell that holds a solution
region (``### BEGIN SOLUTION`` ... ``### END SOLUTION``).
"""
from __future__ import annotations

import ast
from pathlib import Path

from ..errors import SolutionError, SubmissionError
from ..notebooks import code_cells, read_notebook

__all__ = ["BEGIN", "END", "strip_solutions", "graded_functions", "master_functions"]

BEGIN, END = "### BEGIN SOLUTION", "### END SOLUTION"


def strip_solutions(source: str) -> str:
    """Replace each BEGIN/END SOLUTION region by ``raise NotImplementedError()`` at its indentation."""
    out, inside = [], False
    for number, line in enumerate(source.splitlines(), 1):
        stripped = line.strip()
        if stripped == BEGIN:
            if inside:
                raise SolutionError(f"line {number}: {BEGIN} inside another solution region")
            inside = True
            out.append(line[: len(line) - len(line.lstrip())] + "raise NotImplementedError()")
        elif stripped == END:
            if not inside:
                raise SolutionError(f"line {number}: {END} without {BEGIN}")
            inside = False
        elif not inside:
            out.append(line)
    if inside:
        raise SolutionError(f"{BEGIN} is never closed by {END}")
    return "\n".join(out)


def graded_functions(source: str) -> list[str]:
    """Public top-level functions defined in a cell that holds a solution region."""
    if BEGIN not in source:
        return []
    tree = ast.parse(source)
    return [node.name for node in tree.body if isinstance(node, ast.FunctionDef) and not node.name.startswith("_")]


def master_functions(path: Path) -> list[str]:
    """The graded functions of the master notebook at ``path``, in notebook order."""
    try:
        nb = read_notebook(path)
        return [name for _, source in code_cells(nb) for name in graded_functions(source)]
    except (SubmissionError, SyntaxError) as exc:
        raise SolutionError(f"the master notebook {path} cannot be read: {exc}") from exc
