"""The contract with other packages' private parts (`grader/private_parts.py`): every one the kit
overrides, calls or reads is declared where it is used, still exists with the parameters the kit's code
has, is still called by its package where the kit overrides it, and belongs to a package pinned to the
versions tested. An upgrade that changes one fails here, naming it, before it can change what runs."""
from __future__ import annotations

import argparse
import ast
import concurrent.futures as futures
import functools
import importlib
import importlib.metadata
import inspect
import os
import pkgutil
import re
import sys
import textwrap
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version

import grader
from grader import workers
from grader.private_parts import PrivatePart, declared

if sys.version_info >= (3, 11):
    import tomllib
else:
    import tomli as tomllib

ROOT = Path(__file__).resolve().parent.parent
#: Packages pinned for what the engine relies on without a private member: pyzmq's socket options and
#: monitor events (a frame over MAXMSGSIZE drops the connection for good; :mod:`grader.engine.channels`).
PINNED_FOR_BEHAVIOUR = ("pyzmq",)
#: Underscored names that are public API.
PUBLIC_UNDERSCORED = {"os._exit"}
#: Underscored attributes that are public API on whatever has them: ``_fields``, documented on the ast module's
#: node classes (the import scan reads it) and on named tuples.
PUBLIC_UNDERSCORED_ATTRIBUTES = {"_fields"}
#: How to make a real instance of a class whose attribute the kit reads (by the class's dotted path).
INSTANCES: dict[str, Callable[[], object]] = {
    "jupyter_client.provisioning.local_provisioner.LocalProvisioner":
        lambda: importlib.import_module("jupyter_client.provisioning.local_provisioner").LocalProvisioner(
            kernel_id="kinegrade-contract", kernel_spec=None),
}


# ---- what the kit is made of -------------------------------------------------------------------

@functools.cache
def kit_modules() -> tuple[ModuleType, ...]:
    """Every module of the package, imported (not ``__main__``, which runs the command line)."""
    names = ["grader", *(m.name for m in pkgutil.walk_packages(grader.__path__, "grader."))]
    return tuple(importlib.import_module(name) for name in names if not name.endswith("__main__"))


def is_kit(cls: type) -> bool:
    return cls.__module__ == "grader" or cls.__module__.startswith("grader.")


@functools.cache
def kit_classes() -> tuple[type, ...]:
    return tuple(obj for module in kit_modules() for obj in vars(module).values()
                 if isinstance(obj, type) and obj.__module__ == module.__name__)


def function_of(member: object) -> Any:
    """The function behind a method, static or class method or property (its getter), unwrapped."""
    if isinstance(member, (staticmethod, classmethod)):
        member = member.__func__
    if isinstance(member, property):
        member = member.fget
    return inspect.unwrap(member) if callable(member) else member


def is_private(name: str) -> bool:
    """``_name``, not ``__dunder__`` nor enum's ``_sunder_`` names (public API, and set by enum itself)."""
    return name.startswith("_") and not name.endswith("_")


@dataclass(frozen=True)
class Declaration:
    """One part declared by the kit's function ``user`` (a dotted path)."""

    user: str
    function: Any
    part: PrivatePart


def declarations() -> list[Declaration]:
    found = []
    for module in kit_modules():
        for name, obj in vars(module).items():
            if isinstance(obj, type) and obj.__module__ == module.__name__:
                for member_name, member in vars(obj).items():
                    function = function_of(member)
                    found += [Declaration(f"{module.__name__}.{obj.__qualname__}.{member_name}", function, part)
                              for part in declared(function)]
            elif inspect.isfunction(obj) and obj.__module__ == module.__name__:
                found += [Declaration(f"{module.__name__}.{name}", obj, part) for part in declared(obj)]
    return found


def resolve(path: str) -> tuple[Any, Any]:
    """The object a dotted path names and its parent (a module or a class); AttributeError or
    ImportError when it is gone."""
    parts = path.split(".")
    for cut in range(len(parts) - 1, 0, -1):
        try:
            parent: Any = importlib.import_module(".".join(parts[:cut]))
        except ImportError:
            continue
        for name in parts[cut:-1]:
            parent = getattr(parent, name)
        return getattr(parent, parts[-1]), parent
    raise ImportError(f"no module in {path}")


@functools.cache
def distributions() -> dict[str, list[str]]:
    return importlib.metadata.packages_distributions()


def package_version(path: str) -> str:
    """The distribution and version that ship the module of ``path`` ("Python 3.11.7" for the standard library)."""
    top = path.partition(".")[0]
    if top in sys.stdlib_module_names:
        return f"Python {sys.version.split()[0]}"
    (dist, *_) = distributions()[top]
    return f"{dist} {importlib.metadata.version(dist)}"


# ---- the checks, as functions of what they are given (the self-tests below break each) -------------

def signature_problem(base: Callable[..., Any], override: Callable[..., Any]) -> str | None:
    """Why ``override`` (a method) does not take what ``base`` takes, or None. The positional parameters
    must be the same, in order (a prefix of them when the override takes ``*args``); every keyword the
    base takes must be taken; the override may require nothing the base does not; async stays async."""
    if inspect.iscoroutinefunction(base) != inspect.iscoroutinefunction(override):
        return "one is async and the other is not"
    b_params = list(inspect.signature(base).parameters.values())[1:]  # after self
    o_params = list(inspect.signature(override).parameters.values())[1:]
    positional = (inspect.Parameter.POSITIONAL_ONLY, inspect.Parameter.POSITIONAL_OR_KEYWORD)
    b_pos = [(p.name, p.kind) for p in b_params if p.kind in positional]
    o_pos = [(p.name, p.kind) for p in o_params if p.kind in positional]
    o_kinds = {p.kind for p in o_params}
    o_args, o_kwargs = inspect.Parameter.VAR_POSITIONAL in o_kinds, inspect.Parameter.VAR_KEYWORD in o_kinds
    if (o_pos != b_pos) if not o_args else (o_pos != b_pos[:len(o_pos)]):
        return f"its positional parameters are {[n for n, _ in b_pos]}, the override's {[n for n, _ in o_pos]}"
    b_kw = {p.name for p in b_params if p.kind == inspect.Parameter.KEYWORD_ONLY}
    o_kw = {p.name for p in o_params if p.kind == inspect.Parameter.KEYWORD_ONLY}
    if not o_kwargs and b_kw - o_kw:
        return f"it takes the keywords {sorted(b_kw - o_kw)}, which the override does not"
    required = {p.name for p in o_params if p.kind == inspect.Parameter.KEYWORD_ONLY and p.default is p.empty}
    if required - b_kw:
        return f"it does not take the keywords {sorted(required - b_kw)}, which the override requires"
    b_kinds = {p.kind for p in b_params}
    if inspect.Parameter.VAR_POSITIONAL in b_kinds and not o_args:
        return "it takes *args, which the override does not"
    if inspect.Parameter.VAR_KEYWORD in b_kinds and not o_kwargs:
        return "it takes **kwargs, which the override does not"
    o_by_name = {p.name: p for p in o_params}
    lacking = [p.name for p in b_params if p.default is not p.empty and p.name in o_by_name
               and o_by_name[p.name].default is p.empty]
    if lacking:
        return f"its parameters {lacking} have defaults, which the override's lack"
    return None


@dataclass(frozen=True)
class Override:
    """``cls`` (a kit class) gets ``name`` from the kit's ``owner``, over ``base``'s (another package's)."""

    cls: type
    owner: type
    base: type
    name: str

    @property
    def user(self) -> str:
        return f"{self.owner.__module__}.{self.owner.__qualname__}.{self.name}"


@functools.cache
def module_tree(path: Path) -> ast.Module:
    return ast.parse(path.read_text(encoding="utf-8"))


@functools.cache
def body_names(cls: type) -> frozenset[str]:
    """The names the class statement of ``cls`` defines itself (not those its metaclass adds: traitlets'
    ``_traits``, enum's ``_member_map_``)."""
    node: ast.AST | None = None
    if "<locals>" in cls.__qualname__:
        (node,) = ast.parse(textwrap.dedent(inspect.getsource(cls))).body
    else:
        node = module_tree(Path(inspect.getfile(cls)))
        for name in cls.__qualname__.split("."):
            node = next(n for n in ast.iter_child_nodes(node) if isinstance(n, ast.ClassDef) and n.name == name)
    assert isinstance(node, ast.ClassDef)
    names = set()
    for statement in node.body:
        if isinstance(statement, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            names.add(statement.name)
        elif isinstance(statement, (ast.Assign, ast.AnnAssign)):
            targets = statement.targets if isinstance(statement, ast.Assign) else [statement.target]
            names |= {n.id for t in targets for n in ast.walk(t) if isinstance(n, ast.Name)}
    return frozenset(names)


def foreign_overrides(classes: Iterable[type], kit: Callable[[type], bool]) -> Iterator[Override]:
    """Every member a kit class resolves to a kit class's definition although a class of another package
    further up its MRO defines it too (a mixin's override included)."""
    for cls in classes:
        names = {name for klass in cls.__mro__ if kit(klass) for name in body_names(klass)}
        for name in sorted(names):
            if name.startswith("__") and name.endswith("__"):
                continue
            owners = [klass for klass in cls.__mro__ if name in vars(klass)]
            if owners and kit(owners[0]) and name in body_names(owners[0]):
                base = next((klass for klass in owners if not kit(klass) and klass is not object), None)
                if base is not None:
                    yield Override(cls, owners[0], base, name)


def private_uses(tree: ast.Module, defined: set[str]) -> list[tuple[tuple[str, ...], str, int]]:
    """Every private attribute the source ``tree`` uses that is not in ``defined`` (the kit's own names): as
    (the enclosing class and function names, the attribute, the line), ``x._name`` and
    ``getattr(x, "_name")`` alike."""
    found = []

    def visit(node: ast.AST, scope: tuple[str, ...]) -> None:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            scope = (*scope, node.name)
        name = None
        if (isinstance(node, ast.Attribute) and is_private(node.attr) and node.attr not in PUBLIC_UNDERSCORED_ATTRIBUTES
                and ast.unparse(node) not in PUBLIC_UNDERSCORED):
            name = node.attr
        elif (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
              and node.func.id in ("getattr", "hasattr", "setattr", "delattr") and len(node.args) >= 2
              and isinstance(node.args[1], ast.Constant) and isinstance(node.args[1].value, str)
              and is_private(node.args[1].value)):
            name = node.args[1].value
        if name is not None and name not in defined:
            found.append((scope, name, getattr(node, "lineno", 0)))
        for child in ast.iter_child_nodes(node):
            visit(child, scope)

    visit(tree, ())
    return found


def defined_names(tree: ast.Module) -> set[str]:
    """The names the source ``tree`` defines: functions, classes, assigned names, attributes of ``self`` and
    ``cls`` it assigns, imports."""
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            names.add(node.name)
        elif isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
            names.add(node.id)
        elif (isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Store)
              and isinstance(node.value, ast.Name) and node.value.id in ("self", "cls")):
            names.add(node.attr)
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            names |= {alias.asname or alias.name.partition(".")[0] for alias in node.names}
        elif (isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == "__slots__" for t in node.targets)
              and isinstance(node.value, (ast.Tuple, ast.List))):  # a class's own slots, set by object.__setattr__
            names |= {e.value for e in node.value.elts if isinstance(e, ast.Constant) and isinstance(e.value, str)}
    return names


def kit_sources() -> dict[str, ast.Module]:
    """Each of the package's source files, parsed, by module name."""
    sources = {}
    for path in sorted((ROOT / "grader").rglob("*.py")):
        parts = path.relative_to(ROOT).with_suffix("").parts
        sources[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = module_tree(path)
    return sources


def user_of(module: str, scope: tuple[str, ...]) -> Any:
    """The function that ``scope`` names in ``module``: the outermost function (a closure's parts are
    declared on the function that holds it)."""
    obj: Any = importlib.import_module(module)
    for name in scope:
        obj = vars(obj)[name]
        if inspect.isfunction(function_of(obj)):
            return function_of(obj)
    return None


# ---- the contract ------------------------------------------------------------------------------

DECLARED = declarations()


def test_the_kit_declares_its_private_parts():
    assert {d.part.target for d in DECLARED} >= {
        "nbclient.client.NotebookClient._async_poll_output_msg",
        "nbclient.client.NotebookClient._async_poll_for_reply",
        "jupyter_client.channels.AsyncZMQSocketChannel._recv",
    }


def _changed(declaration: Declaration, what: str) -> str:
    part = declaration.part
    return (f"{package_version(part.target)} changed {part.target}: {what}. {declaration.user} {part.how} it "
            f"({part.why}): check the kit's code against the new one, then widen the pin in pyproject.toml")


@pytest.mark.parametrize("declaration", DECLARED, ids=lambda d: f"{d.part.how}:{d.part.target}")
def test_each_private_part_is_still_there_as_the_kit_uses_it(declaration):
    part = declaration.part
    try:
        member, parent = resolve(part.target)
    except (ImportError, AttributeError) as exc:
        pytest.fail(_changed(declaration, f"it is gone ({exc})"))
    if part.how == "overrides":
        problem = signature_problem(function_of(member), declaration.function)
        assert problem is None, _changed(declaration, problem)
        classes = [cls for cls in kit_classes() if isinstance(parent, type) and issubclass(cls, parent)
                   and function_of(inspect.getattr_static(cls, part.member)) is declaration.function]
        assert classes, f"{declaration.user} declares it overrides {part.target}, but no class of the kit gets it over that one"
    elif part.how == "calls":
        params = list(inspect.signature(function_of(member)).parameters)[1:]
        assert params == list(part.params), _changed(declaration, f"its parameters are {params}, not {list(part.params)}")
    else:
        assert part.how == "reads" and part.value_types, part
        owner = part.target.rpartition(".")[0]
        assert owner in INSTANCES, f"add to INSTANCES a way to make a real {owner}, to check {part.target} on"
        instance = INSTANCES[owner]()
        assert hasattr(instance, part.member), _changed(declaration, "a real instance has no such attribute")
        value = getattr(instance, part.member)
        assert isinstance(value, part.value_types), _changed(declaration, f"it holds a {type(value).__name__}")


@pytest.mark.parametrize("declaration", [d for d in DECLARED if d.part.how == "overrides"],
                         ids=lambda d: d.part.target)
def test_each_private_part_the_kit_overrides_is_still_called(declaration):
    """An override nobody calls is a guard switched off: the package's own code must still call it."""
    part = declaration.part
    assert part.called_from, f"{declaration.user}: name the members of the package that call {part.target}"
    for caller in part.called_from:
        try:
            source = inspect.getsource(function_of(resolve(caller)[0]))
        except (ImportError, AttributeError) as exc:
            pytest.fail(_changed(declaration, f"{caller}, which called it, is gone ({exc})"))
        assert re.search(rf"\bself\.{re.escape(part.member)}\b", source), _changed(
            declaration, f"{caller} no longer calls it, so the override never runs")


def test_every_override_of_another_packages_member_keeps_its_signature_and_a_private_one_is_declared():
    found = list(foreign_overrides(kit_classes(), is_kit))
    assert any(o.name == "_async_poll_for_reply" for o in found)  # the scan sees what is there
    for override in found:
        base = function_of(vars(override.base)[override.name])
        mine = function_of(vars(override.owner)[override.name])
        target = f"{override.base.__module__}.{override.base.__qualname__}.{override.name}"
        if inspect.isfunction(base) and inspect.isfunction(mine):
            problem = signature_problem(base, mine)
            assert problem is None, (f"{package_version(target)} changed {target}: {problem}; {override.user} "
                                     f"overrides it: check the override against the new code")
        if is_private(override.name):
            names = {part.target.rpartition(".")[2] for part in declared(mine) if part.how == "overrides"}
            assert override.name in names, (
                f"{override.user} overrides {target}, a private member of another package: declare it with "
                f"@overrides_private({target!r}, called_from=(...), why=...) (grader/private_parts.py)")


@pytest.mark.slow  # seconds of computing: make test-fast leaves it out
def test_every_private_attribute_of_another_package_the_kit_uses_is_declared():
    sources = kit_sources()
    overridden = {o.name for o in foreign_overrides(kit_classes(), is_kit)}
    defined = set().union(*(defined_names(tree) for tree in sources.values())) - overridden
    for module, tree in sources.items():
        for scope, name, line in private_uses(tree, defined):
            user = user_of(module, scope)
            where = f"{module} line {line} ({'.'.join(scope) or 'module level'})"
            assert user is not None, f"{where} uses {name}, another package's private member, outside a function"
            assert name in {part.member for part in declared(user)}, (
                f"{where} uses {name}, another package's private member: declare it on that function with "
                f"@uses_private(...) or @overrides_private(...) (grader/private_parts.py), or use a public way")


def test_packages_whose_private_parts_the_kit_uses_are_pinned_to_the_versions_tested():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    pins = {canonicalize_name(Requirement(text).name): Requirement(text) for text in project["dependencies"]}
    packages = {package_version(d.part.target).split()[0] for d in DECLARED} - {"Python"} | set(PINNED_FOR_BEHAVIOUR)
    assert {"nbclient", "jupyter_client", "pyzmq"} <= packages
    for package in sorted(packages):
        key = canonicalize_name(package)
        assert key in pins, f"{package} is not among the dependencies in pyproject.toml"
        specifier = pins[key].specifier
        assert any(spec.operator in ("<", "<=", "==", "~=") for spec in specifier), (
            f"pyproject.toml: {pins[key]} has no upper bound; the kit relies on its internals")
        installed = Version(importlib.metadata.version(package))
        assert specifier.contains(installed, prereleases=True), (
            f"{package} {installed} is installed, outside the tested range {specifier}: run the contract test "
            f"and the suite with it, then widen the pin")


# ---- the checks can fail -----------------------------------------------------------------------

class _Base:
    def member(self, a, b=1, *, key=None): ...

    async def poll(self, msg_id): ...


@pytest.mark.parametrize(("override", "says"), [
    (lambda self, a, b=1, *, key=None: None, None),
    (lambda self, a, b=1, **kw: None, None),
    (lambda self, a, *args, key=None: None, None),
    (lambda self, a: None, "positional parameters"),                  # the base gained a parameter
    (lambda self, b, a=1, *, key=None: None, "positional parameters"),  # renamed or reordered
    (lambda self, a, b=1: None, "keywords ['key']"),
    (lambda self, a, b=1, *, key=None, extra: None, "requires"),
    (lambda self, a, b, *, key=None: None, "defaults"),
])
def test_the_signature_check_catches_a_changed_base(override, says):
    problem = signature_problem(_Base.member, override)
    assert problem is None if says is None else says in problem, problem


def test_the_signature_check_catches_a_method_that_stopped_being_async():
    def poll(self, msg_id): ...
    assert "async" in signature_problem(_Base.poll, poll)


def test_the_override_scan_catches_an_undeclared_private_override_and_a_mixins():
    class Formatter(argparse.HelpFormatter):
        def _format_usage(self, usage, actions, groups, prefix): ...

    class Mixin:
        def _get_help_string(self, action): ...

    class Mixed(Mixin, argparse.HelpFormatter):
        pass

    found = {(o.owner, o.name, o.base) for o in foreign_overrides([Formatter, Mixed], lambda c: c in (Formatter, Mixin, Mixed))}
    assert found == {(Formatter, "_format_usage", argparse.HelpFormatter),
                     (Mixin, "_get_help_string", argparse.HelpFormatter)}
    assert declared(Formatter._format_usage) == ()


def test_the_source_scan_finds_private_attributes_but_the_kits_own():
    source = ("import os\n"
              "class Pool:\n"
              "    def end(self, pool):\n"
              "        self._mine = 1\n"
              "        os._exit(self._mine + len(pool._processes) + getattr(pool, '_queue', 0))\n")
    tree = ast.parse(source)
    found = private_uses(tree, defined_names(tree))
    assert [(scope, name) for scope, name, _ in found] == [(("Pool", "end"), "_processes"), (("Pool", "end"), "_queue")]


# ---- a private part the kit stopped using ------------------------------------------------------

def _pid(_: object) -> int:
    return os.getpid()


@pytest.mark.slow
def test_a_batch_knows_its_workers_without_the_executors_private_list():
    """`pool._processes` was read to end the workers; the batch's context now keeps the processes it starts."""
    context = workers._WorkerContext()
    with futures.ProcessPoolExecutor(max_workers=2, mp_context=context) as pool:
        pids = set(pool.map(_pid, range(6)))
        assert {p.pid for p in context.started} >= pids and len(context.started) == 2
        assert all(p.is_alive() for p in context.started)
    assert not any(p.is_alive() for p in context.started)
