"""Mutants of a reference function: one small, plausible mistake each, made on its syntax tree.

The operators are the mistakes students make in this unit: arithmetic and comparison operators,
sign flips, off-by-one constants and indices, swapped indices and arguments, transposes and swapped
matrix products, a dropped normalization (``x / n`` -> ``x``), ``|x|`` for ``|x|^2`` and back,
``arctan`` for ``arctan2``, a branch always or never taken, and a dropped statement. Mutation
libraries (mutmut, cosmic-ray) mutate files of a package and rerun a test command per mutant; here
the code lives in notebook cells and each mutant is judged in the grader's process, so a small
mutator over ``ast`` fits better.
"""
from __future__ import annotations

import ast
import copy
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

__all__ = ["Mutant", "mutants_of", "function_def"]

_SWAPS: dict[type, tuple[type, ...]] = {
    ast.Add: (ast.Sub,), ast.Sub: (ast.Add,), ast.Mult: (ast.Div,), ast.Div: (ast.Mult,),
    ast.Pow: (ast.Mult,), ast.MatMult: (),
    ast.Lt: (ast.LtE, ast.Gt), ast.LtE: (ast.Lt, ast.GtE), ast.Gt: (ast.GtE, ast.Lt), ast.GtE: (ast.Gt, ast.LtE),
    ast.Eq: (ast.NotEq,), ast.NotEq: (ast.Eq,), ast.And: (ast.Or,), ast.Or: (ast.And,),
}


@dataclass(frozen=True)
class Mutant:
    """One mutant: the whole function's new source, and what changed where."""

    function: str
    index: int
    operator: str
    line: int
    change: str
    source: str


#: Makes the mutated node from a copy of the original (typed Any: each operator knows its node type).
Make = Callable[[Any], ast.AST]


def _const(node: ast.Constant) -> list[tuple[str, Make]]:
    value = node.value
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return []
    out = [("off by one", _constant(value + 1)), ("off by one", _constant(value - 1))]
    if value != 0:
        out.append(("sign flip", _constant(-value)))
    return out


def _constant(value: float) -> Make:
    return lambda n: ast.Constant(value)


def _swapped_op(kind: type, new: type) -> Make:
    """The node with operator ``new`` in place of its own (a BinOp, Compare or BoolOp)."""
    def make(n: Any) -> ast.AST:
        if kind is ast.Compare:
            return ast.Compare(n.left, [new()], n.comparators)
        if kind is ast.BoolOp:
            return ast.BoolOp(new(), n.values)
        return ast.BinOp(n.left, new(), n.right)
    return make


def _call(node: ast.Call) -> list[tuple[str, Make]]:
    out: list[tuple[str, Make]] = []
    name = ast.unparse(node.func)
    if len(node.args) >= 2 and not any(isinstance(a, ast.Starred) for a in node.args[:2]):
        def swap(n: Any) -> ast.AST:
            n.args[0], n.args[1] = n.args[1], n.args[0]
            return n
        out.append(("swapped arguments", swap))
    if name.endswith("arctan2") and len(node.args) == 2:
        out.append(("arctan for arctan2", lambda n: ast.Call(
            ast.Attribute(ast.Name("np", ast.Load()), "arctan", ast.Load()),
            [ast.BinOp(n.args[0], ast.Div(), n.args[1])], [])))
    if ("normalize" in name or name.endswith("clip")) and node.args:
        out.append(("dropped normalization", lambda n: n.args[0]))
    if name.endswith("linalg.norm") and len(node.args) == 1 and not node.keywords:  # |x| for |x|^2 and back
        out.append(("norm squared for norm", lambda n: ast.Call(ast.Attribute(ast.Name("np", ast.Load()), "dot",
                                                                              ast.Load()), [n.args[0], n.args[0]], [])))
    if name.endswith("dot") and len(node.args) == 2 and ast.dump(node.args[0]) == ast.dump(node.args[1]):
        out.append(("norm for norm squared", lambda n: ast.Call(ast.Attribute(ast.Attribute(
            ast.Name("np", ast.Load()), "linalg", ast.Load()), "norm", ast.Load()), [n.args[0]], [])))
    return out


def _candidates(node: ast.AST, docstring: ast.AST | None) -> list[tuple[str, Make]]:
    out: list[tuple[str, Make]] = []
    if isinstance(node, ast.BinOp):
        for new in _SWAPS.get(type(node.op), ()):
            out.append(("arithmetic operator", _swapped_op(ast.BinOp, new)))
        if isinstance(node.op, ast.Div):
            out.append(("dropped normalization", lambda n: n.left))
        if isinstance(node.op, ast.MatMult):
            out.append(("swapped product", lambda n: ast.BinOp(n.right, ast.MatMult(), n.left)))
            out.append(("transpose", lambda n: ast.BinOp(ast.Attribute(n.left, "T", ast.Load()), ast.MatMult(), n.right)))
    elif isinstance(node, ast.Compare) and len(node.ops) == 1:
        for new in _SWAPS.get(type(node.ops[0]), ()):
            out.append(("comparison operator", _swapped_op(ast.Compare, new)))
    elif isinstance(node, ast.BoolOp):
        for new in _SWAPS.get(type(node.op), ()):
            out.append(("boolean operator", _swapped_op(ast.BoolOp, new)))
    elif isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.Not)):
        out.append(("sign flip" if isinstance(node.op, ast.USub) else "negated condition", lambda n: n.operand))
    elif isinstance(node, ast.Constant):
        out += _const(node)
    elif isinstance(node, ast.Call):
        out += _call(node)
    elif isinstance(node, ast.Attribute) and node.attr == "T":
        out.append(("transpose", lambda n: n.value))
    elif isinstance(node, ast.Subscript) and isinstance(node.slice, ast.Tuple) and len(node.slice.elts) == 2:
        def swap_index(n: Any) -> ast.AST:
            n.slice.elts.reverse()
            return n
        out.append(("swapped indices", swap_index))
    elif isinstance(node, ast.If):
        out.append(("branch never taken", lambda n: ast.If(ast.Constant(False), n.body, n.orelse)))
        out.append(("branch always taken", lambda n: ast.If(ast.Constant(True), n.body, n.orelse)))
    elif isinstance(node, (ast.Assign, ast.AugAssign)) or (isinstance(node, ast.Expr) and node is not docstring):
        out.append(("dropped statement", lambda n: ast.Pass()))
    return out


def _points(node: ast.AST) -> Iterator[tuple[ast.AST, str, int | None, ast.AST]]:
    """(parent, field, list index or None, child) in preorder below ``node``; messages (f-strings,
    raise statements) and nested definitions are not the computation and are skipped."""
    for name, value in ast.iter_fields(node):
        children = value if isinstance(value, list) else [value]
        for index, child in enumerate(children):
            if not isinstance(child, ast.AST) or isinstance(child, (ast.JoinedStr, ast.FunctionDef, ast.Raise)):
                continue
            yield node, name, index if isinstance(value, list) else None, child
            yield from _points(child)


def _put(parent: ast.AST, name: str, index: int | None, node: ast.AST) -> None:
    if index is None:
        setattr(parent, name, node)
    else:
        getattr(parent, name)[index] = node


def function_def(source: str, name: str) -> ast.FunctionDef:
    """The definition of ``name`` in a cell's source."""
    for node in ast.parse(source).body:
        if isinstance(node, ast.FunctionDef) and node.name == name:
            return node
    raise KeyError(name)


def _docstring(tree: ast.FunctionDef) -> ast.AST | None:
    first = tree.body[0] if tree.body else None
    if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant) and isinstance(first.value.value, str):
        return first
    return None


def mutants_of(source: str, name: str) -> Iterator[Mutant]:
    """Every mutant of function ``name`` defined in ``source``, in a fixed order."""
    tree = function_def(source, name)
    docstring = _docstring(tree)
    index = 0
    for parent, field_name, position, node in list(_points(tree)):
        for operator, make in _candidates(node, docstring):
            new = ast.copy_location(make(copy.deepcopy(node)), node)
            _put(parent, field_name, position, ast.fix_missing_locations(new))
            try:
                mutated = ast.unparse(tree)
            finally:
                _put(parent, field_name, position, node)
            before = ast.unparse(node).splitlines()[0][:80]
            after = "pass" if isinstance(new, ast.Pass) else ast.unparse(new).splitlines()[0][:80]
            yield Mutant(name, index, operator, getattr(node, "lineno", tree.lineno) - tree.lineno + 1,
                         f"{before} -> {after}", mutated)
            index += 1
