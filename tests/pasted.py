"""Library code pasted into a notebook the way a student pastes it: the definitions a function needs, as
they stand in the installed library's source files, with the imports they use (numpy and the standard
library only: nothing else is in the students' kernel).

``paste(["transforms3d.quaternions:quat2mat"], taken)`` follows every global name the definitions load
(in their bodies, decorators and defaults) to where the library binds it: a definition or assignment
of the same file, or an import, followed into the library's other modules. What it cannot paste (an
import of a package outside the kernel, a name bound nowhere) is an error, never a silent gap. Names
that the notebook binds as well (``taken``) are renamed ``<library>_<name>`` throughout the pasted code.
"""
from __future__ import annotations

import ast
import builtins
import dis
import functools
import importlib.util
import io
import symtable
import sys
import tokenize
from dataclasses import dataclass
from pathlib import Path
from types import CodeType

#: What pasted code may import: numpy and the standard library, as the students' kernel has them.
ALLOWED_IMPORTS = frozenset({"numpy"}) | frozenset(sys.stdlib_module_names)


class PasteError(Exception):
    """A definition that cannot be pasted into a notebook as it stands."""


@dataclass(frozen=True)
class Statement:
    """A top-level statement of a library file that binds ``name``."""

    module: str
    name: str
    text: str
    node: ast.stmt


@dataclass(frozen=True)
class Imported:
    """``name`` bound by an import: ``import module as name`` (attr None) or ``from module import attr as name``."""

    module: str
    attr: str | None
    name: str

    def line(self, as_name: str) -> str:
        if self.attr is None:
            return f"import {self.module}" if as_name == self.module else f"import {self.module} as {as_name}"
        return f"from {self.module} import {self.attr}" + (f" as {as_name}" if as_name != self.attr else "")


@functools.cache
def _bindings(module: str) -> dict[str, Statement | Imported]:
    """Every name bound at the top level of ``module``'s source file (the last binding wins, as at run time)."""
    spec = importlib.util.find_spec(module)
    if spec is None or not spec.origin or not spec.origin.endswith(".py"):
        raise PasteError(f"{module} has no Python source file to paste from")
    text = Path(spec.origin).read_text(encoding="utf-8")
    lines = text.splitlines(keepends=True)
    package = module if spec.origin.endswith("__init__.py") else module.rpartition(".")[0]
    found: dict[str, Statement | Imported] = {}
    for node in ast.parse(text).body:
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            source = (importlib.util.resolve_name("." * node.level + (node.module or ""), package)
                      if isinstance(node, ast.ImportFrom) else None)
            for alias in node.names:
                if alias.name == "*" or source == "__future__":
                    continue
                if source is None:  # import a.b binds a; import a.b as c binds c to a.b
                    bound = alias.asname or alias.name.partition(".")[0]
                    found[bound] = Imported(alias.name if alias.asname else bound, None, bound)
                else:
                    found[alias.asname or alias.name] = Imported(source, alias.name, alias.asname or alias.name)
            continue
        first = min([node.lineno, *(d.lineno for d in getattr(node, "decorator_list", ()))])
        segment = "".join(lines[first - 1:node.end_lineno])
        for name in _bound_names(node):
            found[name] = Statement(module, name, segment, node)
    return found


def _bound_names(node: ast.stmt) -> list[str]:
    if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
        return [node.name]
    targets = node.targets if isinstance(node, ast.Assign) else [node.target] if isinstance(
        node, (ast.AnnAssign, ast.AugAssign)) else []
    return [n.id for t in targets for n in ast.walk(t) if isinstance(n, ast.Name)]


def _code_objects(code: CodeType):
    yield code
    for const in code.co_consts:
        if isinstance(const, CodeType):
            yield from _code_objects(const)


def _loaded_globals(statement: Statement) -> set[str]:
    """The global names ``statement`` loads, at definition time or when its functions run."""
    code = compile(ast.Module(body=[statement.node], type_ignores=[]), statement.module, "exec")
    names = {i.argval for c in _code_objects(code) for i in dis.get_instructions(c)
             if i.opname in ("LOAD_GLOBAL", "LOAD_NAME", "LOAD_FROM_DICT_OR_GLOBALS")}
    if isinstance(statement.node, ast.ClassDef):  # a class body loads its own attributes by name
        names -= {n for s in statement.node.body for n in _bound_names(s)}
    return names


def _is_module(name: str) -> bool:
    parent = importlib.util.find_spec(name.rpartition(".")[0])
    return bool(parent and parent.submodule_search_locations and importlib.util.find_spec(name))


def _resolve(module: str, name: str, library: str) -> Statement | Imported:
    """Where ``name``, as ``module`` sees it, is defined: a statement of the library, or an allowed import."""
    binding = _bindings(module).get(name)
    if binding is None:
        raise PasteError(f"{module} binds no {name!r} at its top level")
    if isinstance(binding, Imported):
        top = binding.module.partition(".")[0]
        if top == library:
            if binding.attr is None:
                raise PasteError(f"{module} uses the module {binding.module} as {name!r}: paste what it uses instead")
            if _is_module(f"{binding.module}.{binding.attr}"):
                raise PasteError(f"{module} imports the module {binding.module}.{binding.attr}")
            return _resolve(binding.module, binding.attr, library)
        if top not in ALLOWED_IMPORTS:
            raise PasteError(f"{module}'s {name!r} comes from {binding.module}, which the students' kernel lacks")
    return binding


@dataclass(frozen=True)
class Pasted:
    """The code to paste; what each use is called in it; the library's names it renamed, with their new names."""

    source: str
    names: dict[str, str]
    renamed: dict[str, str]


def paste(uses: list[str], taken: frozenset[str] = frozenset(), imports: frozenset[str] = frozenset()) -> Pasted:
    """The definitions ``uses`` ("package.module:name", or "package.module:Class.member") need, in an order
    that runs: imports first, then each statement after those it loads. Names in ``taken`` are renamed
    ``<library>_<name>``, but for an import the notebook has too (``imports``: lines like "import numpy as np")."""
    library = uses[0].partition(".")[0].partition(":")[0]
    order: list[Statement | Imported] = []
    seen: dict[str, Statement | Imported] = {}
    names: dict[str, str] = {}

    def visit(binding: Statement | Imported) -> None:
        known = seen.get(binding.name)
        if known is not None:
            if known != binding:
                raise PasteError(f"two different definitions named {binding.name!r}: {known} and {binding}")
            return
        seen[binding.name] = binding
        if isinstance(binding, Statement):
            for loaded in sorted(_loaded_globals(binding)):
                if loaded in _bindings(binding.module):
                    visit(_resolve(binding.module, loaded, library))
                elif not hasattr(builtins, loaded):
                    raise PasteError(f"{binding.module}.{binding.name} loads {loaded!r}, bound nowhere")
        order.append(binding)

    for use in uses:
        module, _, name = use.partition(":")
        binding = _resolve(module, name.partition(".")[0], library)  # a class's member: the class
        visit(binding)
        names[use] = binding.name
    renamed = {n: f"{library}_{n}" for n, b in seen.items()
               if n in taken and not (isinstance(b, Imported) and b.line(n) in imports)}
    lines = [b.line(renamed.get(b.name, b.name)) for b in order if isinstance(b, Imported)]
    statements = [rename(b.text, renamed) for b in order if isinstance(b, Statement)]
    source = "\n".join([*lines, "", "", *(s.rstrip("\n") + "\n\n" for s in statements)]).rstrip() + "\n"
    return Pasted(source, {use: renamed.get(bound, bound) for use, bound in names.items()}, renamed)


def rename(source: str, renamed: dict[str, str]) -> str:
    """``source`` with the global names in ``renamed`` renamed (not attributes, not keyword arguments); refused
    where one of them is also a local name somewhere in it (a parameter, a local variable)."""
    if not renamed:
        return source
    _refuse_local_uses(symtable.symtable(source, "pasted", "exec"), set(renamed))
    tokens = [t for t in tokenize.generate_tokens(io.StringIO(source).readline)
              if t.type not in (tokenize.NL, tokenize.NEWLINE, tokenize.COMMENT, tokenize.INDENT, tokenize.DEDENT)]
    edits: list[tuple[int, int, int, str]] = []
    depth = 0
    for i, token in enumerate(tokens):
        depth += token.string in "([{" if token.type == tokenize.OP else 0
        depth -= token.string in ")]}" if token.type == tokenize.OP else 0
        attribute = i > 0 and tokens[i - 1].string == "."
        keyword = depth > 0 and i + 1 < len(tokens) and tokens[i + 1].string == "="  # f(name=...)
        if token.type == tokenize.NAME and token.string in renamed and not attribute and not keyword:
            edits.append((token.start[0], token.start[1], token.end[1], renamed[token.string]))
    lines = source.splitlines(keepends=True)
    for row, start, end, new in sorted(edits, reverse=True):
        lines[row - 1] = lines[row - 1][:start] + new + lines[row - 1][end:]
    return "".join(lines)


def _refuse_local_uses(table: symtable.SymbolTable, names: set[str]) -> None:
    for child in table.get_children():
        for name in names:
            try:
                symbol = child.lookup(name)
            except KeyError:
                continue
            if symbol.is_local() or symbol.is_parameter():
                raise PasteError(f"{name!r} is also a local name in {child.get_name()}: cannot rename it")
        _refuse_local_uses(child, names)
