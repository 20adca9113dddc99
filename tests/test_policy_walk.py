"""The import scan's walk (one pass per tree, records instead of trees, guarded regions, cut chains of attributes)
finds exactly what a plain reference finds: the scan written the obvious way here, over ``ast.walk`` with each
node's guard worked out from its parent, the notebook's aliases from every import and assignment. Sources are
generated: nested try/except/else/finally, functions, lambdas, imports, import calls, getattr, vars, chains of
attributes and code in strings given to exec, eval, compile and magics."""
from __future__ import annotations

import ast
import sys

import nbformat
import pytest
from helpers import scaled
from hypothesis import given
from hypothesis import strategies as st
from IPython.core.inputtransformer2 import TransformerManager

from grader.engine.policy import STDLIB, ImportPolicy, find_forbidden_imports
from grader.errors import NotebookInvalidError

POLICY = ImportPolicy(frozenset({"numpy", "scipy", "mpl_toolkits", "helpers"}),
                      ("scipy.spatial.transform", "pinocchio"), ("mpl_toolkits.mplot3d.axes3d._Quaternion",))

# --- the reference --------------------------------------------------------------------------------------------

#: IPython's transformation of a cell (magics into calls), as the kernel applies it.
IPYTHON = TransformerManager()
CATCHING = {"ImportError", "ModuleNotFoundError", "Exception", "BaseException"}
IMPORT_CALLS = {"__import__", "importlib.import_module", "import_module"}
TRIES = (ast.Try, ast.TryStar) if sys.version_info >= (3, 11) else (ast.Try,)


def dotted(node):
    """``a.b.c`` for a chain of attributes on a name, else None."""
    attributes = []
    while isinstance(node, ast.Attribute):
        attributes.append(node.attr)
        node = node.value
    return ".".join([node.id, *reversed(attributes)]) if isinstance(node, ast.Name) else None


def string(node):
    return node.value if isinstance(node, ast.Constant) and isinstance(node.value, str) else None


def catches_import(handlers):
    for handler in handlers:
        if handler.type is None:
            return True
        types = handler.type.elts if isinstance(handler.type, ast.Tuple) else [handler.type]
        if any((dotted(t) or "").split(".")[-1] in CATCHING for t in types):
            return True
    return False


def walked(tree, guarded=False):
    """Every node in ast.walk's order, with whether it runs inside a try that catches a failed import."""
    guard = {id(tree): guarded}
    for node in ast.walk(tree):
        inside = guard[id(node)]
        yield node, inside
        for field, value in ast.iter_fields(node):
            for child in value if isinstance(value, list) else [value]:
                if not isinstance(child, ast.AST):
                    continue
                if isinstance(node, TRIES) and field == "body":
                    guard[id(child)] = inside or catches_import(node.handlers)
                elif isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)) and field == "body":
                    guard[id(child)] = False  # runs when called
                else:
                    guard[id(child)] = inside


def matched(name, modules):
    return next((m for m in modules if name == m or name.startswith(m + ".")), None)


def refused(name):
    """Why the policy refuses the module or name ``name``: (what it matched, reason), or None."""
    hit = matched(name, POLICY.forbidden) or matched(name, POLICY.names)
    if hit:
        return hit, "forbidden"
    top = name.split(".")[0]
    return None if top in STDLIB or top in POLICY.allowed else (top, "unavailable")


def import_call(call):
    """The module a call of __import__ / import_module with a literal name returns, or None."""
    callee, first = dotted(call.func), string(call.args[0]) if call.args else None
    if callee not in IMPORT_CALLS or first is None:
        return None
    if callee != "__import__":
        return first
    fromlist = next((k.value for k in call.keywords if k.arg == "fromlist"), call.args[3] if len(call.args) > 3 else None)
    if fromlist is None or (isinstance(fromlist, (ast.List, ast.Tuple)) and not fromlist.elts):
        return first.split(".")[0]
    return first


def aliases_of(trees):
    aliases, fallbacks, assignments = {}, set(), []
    for tree in trees:
        for node, inside in walked(tree):
            if isinstance(node, ast.Import):
                bound = {(a.asname or a.name.split(".")[0]): (a.name if a.asname else a.name.split(".")[0])
                         for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
                bound = {}
                for a in node.names:
                    if a.name == "*":
                        bound.update({n.split(".")[-1]: n for n in POLICY.names
                                      if n.rsplit(".", 1)[0] == node.module and not n.split(".")[-1].startswith("_")})
                    else:
                        bound[a.asname or a.name] = node.module + "." + a.name
            else:
                if isinstance(node, ast.Assign):
                    assignments.append((node, inside))
                continue
            for name, target in bound.items():
                if inside and refused(target):
                    fallbacks.add(name)
                else:
                    aliases[name] = target
    for _ in range(3):
        for node, inside in assignments:
            if isinstance(node.value, ast.Call):
                value = import_call(node.value)
            else:
                path = dotted(node.value)
                root = path.split(".")[0] if path else None
                value = None if root not in aliases else aliases[root] + path[len(root):]
            for target in node.targets:
                if value is not None and isinstance(target, ast.Name):
                    if inside and isinstance(node.value, ast.Call) and refused(value):
                        fallbacks.add(target.id)
                    else:
                        aliases[target.id] = value
    return aliases, fallbacks - set(aliases)


def found_in(tree, aliases, fallbacks, guarded=False, depth=0):
    """(line, module, reason) of each use in ``tree``, in the walk's order."""
    found = []

    def use(line, path):
        root, rest = path.split(".")[0], path[len(path.split(".")[0]):]
        if root in fallbacks:
            return
        for name in {path, aliases[root] + rest if root in aliases else path}:
            hit = matched(name, POLICY.forbidden) or matched(name, POLICY.names)
            if hit:
                found.append((line, hit, "forbidden"))

    def imports(line, names):
        found.extend((line, *refused(name)) for name in names if refused(name))

    for node, inside in walked(tree, guarded):
        line = getattr(node, "lineno", 0)
        if isinstance(node, ast.Import) and not inside:
            imports(line, [a.name for a in node.names])
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level and not inside:
            imports(line, [node.module] + [node.module + "." + a.name for a in node.names])
        elif isinstance(node, ast.Attribute) and dotted(node):
            use(line, dotted(node))
        elif isinstance(node, ast.Name) and node.id in aliases:
            use(line, node.id)
        elif isinstance(node, ast.Subscript) and string(node.slice):
            owner = node.value
            if isinstance(owner, ast.Call) and dotted(owner.func) == "vars" and len(owner.args) == 1:
                path = dotted(owner.args[0])
            elif isinstance(owner, ast.Attribute) and owner.attr == "__dict__":
                path = dotted(owner.value)
            else:
                path = None
            if path:
                use(line, path + "." + string(node.slice))
        elif isinstance(node, ast.Call):
            callee = dotted(node.func) or ""
            if import_call(node) is not None:
                if not inside:
                    imports(line, [string(node.args[0]) or import_call(node)])
            elif callee == "getattr" and len(node.args) >= 2:
                if dotted(node.args[0]) and string(node.args[1]):
                    use(line, dotted(node.args[0]) + "." + string(node.args[1]))
            elif depth < 3 and (callee in ("exec", "eval", "compile") or (
                    isinstance(node.func, ast.Attribute) and node.func.attr in ("run_line_magic", "run_cell_magic"))):
                for source in filter(None, map(string, node.args)):
                    try:
                        inner = ast.parse(source)
                    except (SyntaxError, ValueError):
                        continue
                    found.extend((line, m, r) for _, m, r in found_in(inner, aliases, fallbacks, inside, depth + 1))
    return found


def reference(sources):
    """What the scan should report of a notebook of ``sources``: (cell, line, module, reason), each module
    once per cell at its first use."""
    trees = {}
    for index, source in enumerate(sources):
        try:
            trees[index] = ast.parse(IPYTHON.transform_cell(source))
        except (SyntaxError, ValueError):
            continue
    aliases, fallbacks = aliases_of(trees.values())
    report = []
    for index, tree in trees.items():
        seen = set()
        for line, module, reason in found_in(tree, aliases, fallbacks):
            if module not in seen:
                seen.add(module)
                report.append((index, line, module, reason))
    return report


def scanned(sources):
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(s) for s in sources])
    return [(v.cell, v.line, v.module, v.reason) for v in find_forbidden_imports(nb, POLICY)]


# --- generated sources ------------------------------------------------------------------------------------------

MODULES = st.sampled_from(["scipy", "scipy.spatial", "scipy.spatial.transform", "numpy", "numpy.linalg", "os",
                           "pinocchio", "mpl_toolkits.mplot3d", "mpl_toolkits.mplot3d.axes3d", "helpers", "sklearn",
                           "importlib"])
ATTRS = st.sampled_from(["spatial", "transform", "Rotation", "axes3d", "_Quaternion", "mplot3d", "linalg", "x"])
NAMES = st.sampled_from(["m", "np", "sp", "a3", "R", "x", "scipy", "mpl_toolkits", "pinocchio", "importlib"])
HANDLERS = st.sampled_from(["except ImportError:", "except ModuleNotFoundError as e:", "except Exception:",
                            "except BaseException:", "except:", "except (ValueError, ImportError):",
                            "except ValueError:", "except KeyError:", "except builtins.ImportError:",
                            "except* ImportError:", "except* ValueError:"])


@st.composite
def expressions(draw, depth):
    chain = draw(NAMES) + "".join("." + a for a in draw(st.lists(ATTRS, max_size=4)))
    choices = [
        st.just(chain),
        st.builds(lambda m: f"__import__({m!r})", MODULES),
        st.builds(lambda m: f"__import__({m!r}, fromlist=['x'])", MODULES),
        st.builds(lambda m: f"importlib.import_module({m!r})", MODULES),
        st.builds(lambda m: f"import_module({m!r})", MODULES),
        st.builds(lambda a: f"getattr({chain}, {a!r})", ATTRS),
        st.builds(lambda a: f"vars({chain})[{a!r}]", ATTRS),
        st.builds(lambda a: f"{chain}.__dict__[{a!r}]", ATTRS),
        st.builds(lambda: f"{chain}().{chain}"),
        st.builds(lambda e: f"(lambda: {e})", expressions(depth + 1)) if depth < 3 else st.just("1"),
    ]
    if depth < 2:
        code = sources(depth + 1).map(repr)
        choices += [st.builds(lambda c, f: f"{f}({c})", code, st.sampled_from(["exec", "eval", "compile", "print"])),
                    st.builds(lambda c: f"get_ipython().run_cell_magic('time', '', {c})", code)]
    return draw(st.one_of(choices))


@st.composite
def statements(draw, depth, indent=""):
    """Lines of code at ``indent``."""
    simple = st.one_of(
        st.builds(lambda m: f"import {m}", MODULES),
        st.builds(lambda m, n: f"import {m} as {n}", MODULES, NAMES),
        st.builds(lambda m, a: f"from {m} import {a}", MODULES, ATTRS),
        st.builds(lambda m, a, n: f"from {m} import {a} as {n}", MODULES, ATTRS, NAMES),
        st.builds(lambda m: f"from {m} import *", MODULES),
        st.just("from . import x"),
        st.builds(lambda n, e: f"{n} = {e}", NAMES, expressions(depth)),
        expressions(depth),
        st.just("%time import pinocchio"),
        st.just("pass"),
    )
    if depth >= 3:
        return [indent + draw(simple)]
    body = statements(depth + 1, indent + "    ")
    kind = draw(st.sampled_from(["simple", "simple", "simple", "try", "def", "if", "class"]))
    if kind == "simple":
        return [indent + draw(simple)]
    if kind == "def":
        return [f"{indent}def f(a={draw(expressions(depth))}):", *draw(body)]
    if kind in ("if", "class"):
        return [f"{indent}{'if x:' if kind == 'if' else 'class C:'}", *draw(body)]
    star = draw(st.booleans())
    handlers = [h for h in draw(st.lists(HANDLERS, min_size=1, max_size=2)) if h.startswith("except*") == star]
    handlers = handlers or (["except* ImportError:"] if star else ["except ImportError:"])
    lines = [f"{indent}try:", *draw(body)]
    for handler in handlers:
        lines += [indent + handler, *draw(body)]
    if draw(st.booleans()):
        lines += [f"{indent}else:", *draw(body)]
    if draw(st.booleans()):
        lines += [f"{indent}finally:", *draw(body)]
    return lines


@st.composite
def sources(draw, depth=0):
    return "\n".join(line for _ in range(draw(st.integers(1, 4))) for line in draw(statements(depth)))


@given(st.lists(sources(), min_size=1, max_size=3))
@scaled(150, deadline=None)
def test_the_scan_finds_what_the_reference_walk_finds(cells):
    assert sorted(scanned(cells)) == sorted(reference(cells))


@pytest.mark.parametrize("cells", [
    # a long chain of attributes: its names are cut where longer ones cannot match anything else
    ["import scipy as s\nx = s.spatial.transform" + ".spatial" * 2000, "y = scipy" + ".a" * 2500],
    ["from mpl_toolkits.mplot3d import axes3d as a3\nq = a3._Quaternion" + ".x" * 1000,
     "import numpy as n\nn" + ".mpl_toolkits" * 1000],
    ["from scipy.spatial import transform as " + "t" * 80 + "\n" + "t" * 80 + ".Rotation" * 900],
    ["import scipy.spatial.transform as t\nt" + ".Rotation" * 900, "x = pinocchio" + ".y" * 900],
    # the body of a guarded function runs unguarded, its defaults guarded
    ["try:\n    def f(a=__import__('pinocchio')):\n        import pinocchio\nexcept ImportError:\n    pass"],
    ["try:\n    exec('import pinocchio\\ndef g():\\n    import sklearn')\nexcept ImportError:\n    pass"],
    ["global a, b\nd = {**x, 'k': scipy.spatial.transform}\ny = z[::2]", "import scipy"],
    # the same string of code, or cell, again: guarded or not, each finds what it finds, on its own line
    ["exec('import pinocchio')", "try:\n    exec('import pinocchio')\nexcept ImportError:\n    pass",
     "x = 1\n\nexec('import pinocchio')", "exec('import pinocchio')"],
    ["%%writefile -a bulk.py\nimport sklearn\nx = 1\n"] * 3 + ["x = 1\nexec('exec(\"import sklearn\")')"] * 2,
])
def test_cases_the_walk_takes_a_shortcut_on(cells):
    assert sorted(scanned(cells)) == sorted(reference(cells))
    assert scanned(cells)


def test_code_in_a_string_nested_too_deeply_still_makes_the_notebook_invalid():
    with pytest.raises(NotebookInvalidError, match="the code given to exec on line 2"):
        scanned(["x = 1\nexec(" + repr("-" * 200_000 + "1") + ")"])


EVERY_KIND = '''
import a.b as c
from .x import y as z
global g
async def f(p: int = 1, *q, r, **s) -> None:
    nonlocal n
    async with a as b, c:
        async for i in j:
            x: int = f"{a!r:>{w}}" + b"" @ (yield) @ (yield from z) @ (await q)
    match v:
        case {"k": 1, **rest} | [1, *others] | C(1, a=2) | None | (1 as w):
            del d[1:2:3], e.f
        case _ if not -a < b <= c is not d in e:
            raise X from Y
    return [k for k in l if k], {k: v async for k, v in m}, {s for s in t}, (g for g in h)
class K(B, metaclass=M):
    x = lambda a, /, b=1, *, c: a if b else c
try:
    assert a, b
except* E as e:
    pass
while x := f():
    break
'''


def test_the_fields_the_walk_skips_hold_no_node_it_must_reach():
    """The walk skips some fields of every node (``_LEAVES``): on Python's own sources and every kind of statement,
    they hold only names, numbers, strings and leaves without children (a context, an operator, an import's
    alias), which the scan never looks into."""
    import inspect
    import json
    import logging

    from grader.engine import policy
    leaves = (ast.expr_context, ast.operator, ast.unaryop, ast.cmpop, ast.boolop, ast.alias)
    for source in (EVERY_KIND, inspect.getsource(ast), inspect.getsource(logging), inspect.getsource(json)):
        for node in ast.walk(ast.parse(source)):
            for field in set(node._fields) & policy._LEAVES:
                value = getattr(node, field)
                for item in value if isinstance(value, list) else [value]:
                    assert not isinstance(item, ast.AST) or (isinstance(item, leaves) and not list(
                        ast.iter_child_nodes(item))), (type(node).__name__, field)
