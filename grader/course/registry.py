"""The course as data: which notebooks are graded, their functions, and where their course code lives.

A course is a folder of rubrics (``grader/rubrics/`` or ``--rubrics DIR``, one ``<notebook>.toml``
each) and the masters in ``solutions/``. Each rubric names its *course module* with
``course_module``: a dotted module name (``"grader.course.rotations"``) or a ``.py`` file relative to
the rubric's folder (``"tiny.py"``). A course module holds the course knowledge of its notebook as
``NOTEBOOK``, a :class:`~grader.course.protocol.NotebookModule` (``course/protocol.py`` documents every
hook; ``docs/course-authoring.md`` the steps of a new notebook), checked here when the course is loaded:
the rubric's ``compare`` and ``oracle`` names against the judge's and the module's, every graded function
with its case generator, no table for a function the rubric does not grade.

The engine and the judge only look these up; adding a notebook means adding its master, its
rubric and its course module, and no edit anywhere else. :func:`load_course` builds the
:class:`Course` once; it travels in the grading context (and to worker processes, where it is
loaded again from the same folders).
"""
from __future__ import annotations

import hashlib
import importlib
import importlib.util
import sys
import types
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import RubricError, SolutionError
from ..judge.compare import COMPARATORS, Comparison
from ..judge.diagnose import Detector
from ..judge.pictures import Picture
from ..layout import Layout
from ..model.cases import Case
from ..model.values import CODECS
from ..rubric import DEFAULT_RUBRICS, Check, NotebookRubric, load_rubric
from .defaults import RUBRIC_DEFAULTS
from .masters import master_functions
from .protocol import CaseContext, CaseGenerator, CourseOracle, Independent, NotebookModule

__all__ = ["CourseModule", "CourseNotebook", "Course", "load_course", "load_course_module", "load_checked_rubric",
           "comparisons", "oracles", "course_oracles", "REFERENCE"]

#: The oracle of every course: the master's function.
REFERENCE = "reference"


@dataclass(frozen=True)
class CourseModule:
    """The course code of one notebook as loaded: its ``NOTEBOOK``'s tables (read-only), under the name the
    rubric gives the module and the file it comes from. ``hints`` are its ``misconceptions``."""

    name: str
    path: Path
    cases: Mapping[str, CaseGenerator]
    detectors: Mapping[str, tuple[Detector, ...]]
    hints: Mapping[str, str]
    comparators: Mapping[str, Comparison]
    codecs: Mapping[str, str]
    pictures: Mapping[str, Picture]
    #: (mistake, function) -> what a mistake's hint adds when that function is the one tested.
    function_hints: Mapping[tuple[str, str], str]
    independent: Mapping[str, Independent]
    oracles: Mapping[str, CourseOracle]
    #: function -> random cases per seed of the audit's dense test (its default where absent).
    dense: Mapping[str, int] = field(default_factory=dict)


@dataclass(frozen=True)
class CourseNotebook:
    """One graded notebook: its rubric (with the graded functions) and its course module."""

    rubric: NotebookRubric
    module: CourseModule

    @property
    def name(self) -> str:
        return self.rubric.notebook


@dataclass(frozen=True)
class Course:
    """Every graded notebook of the course, in file-name order (``01_...``, ``02_...``)."""

    rubrics_dir: Path
    solutions: Path
    notebooks: tuple[CourseNotebook, ...]

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(n.name for n in self.notebooks)

    def notebook(self, name: str) -> CourseNotebook:
        for notebook in self.notebooks:
            if notebook.name == name:
                return notebook
        raise KeyError(name)

    def rubric(self, name: str) -> NotebookRubric:
        return self.notebook(name).rubric

    def module(self, name: str) -> CourseModule:
        return self.notebook(name).module

    @property
    def files(self) -> list[tuple[str, Path]]:
        """(label, path) of every course file that decides a grade: rubrics and course modules."""
        named = [(f"rubrics/{p.name}", p) for p in sorted(self.rubrics_dir.glob("*.toml"))]
        named += [(f"course/{n.module.name}", n.module.path) for n in self.notebooks]
        return named

    def __reduce__(self) -> tuple:
        # Module objects do not pickle: a worker process loads the course again from its folders.
        return _reload, (self.rubrics_dir, self.solutions)


def _reload(rubrics_dir: Path, solutions: Path) -> Course:
    return _load(rubrics_dir, solutions)


def load_course(layout: Layout, rubrics_dir: Path | None = None) -> Course:
    """The course of ``layout``: the rubrics in ``rubrics_dir`` (default: the kit's), checked against
    the masters in ``layout.solutions`` where those exist (a student's copy has none)."""
    return _load((rubrics_dir or DEFAULT_RUBRICS).resolve(), layout.solutions)


def _load(rubrics_dir: Path, solutions: Path) -> Course:
    if not rubrics_dir.is_dir():
        raise RubricError(f"the rubrics folder {rubrics_dir} does not exist; give a folder of "
                          f"<notebook>.toml files with --rubrics")
    paths = sorted(rubrics_dir.glob("*.toml"))
    if not paths:
        raise RubricError(f"no rubrics in {rubrics_dir}: expected one <notebook>.toml per graded notebook")
    notebooks = []
    for path in paths:
        modules: dict[str, CourseModule] = {}

        def module_checks(spec: str, path: Path = path, modules: dict[str, CourseModule] = modules
                          ) -> dict[str, Check]:
            modules[spec] = load_course_module(spec, path)
            return _name_checks(modules[spec])

        rubric = _checked_rubric(path, module_checks, modules.get)
        if rubric.notebook != path.stem:
            raise RubricError(f"{path}: notebook = {rubric.notebook!r} but the file is for {path.stem!r}; "
                              f"name the file <notebook>.toml")
        module = modules[rubric.course_module]
        missing = [f.name for f in rubric.functions if f.name not in module.cases]
        if missing:
            raise RubricError(f"{path}: the course module {module.name} has no case generator for "
                              f"{', '.join(missing)}; add them to its NOTEBOOK's cases")
        graded = {f.name for f in rubric.functions}
        for table in ("codecs", "pictures", "independent"):
            strays = sorted(set(getattr(module, table)) - graded)
            if strays:
                raise RubricError(f"{path}: the course module {module.name} has {table} for "
                                  f"{', '.join(strays)}, which the rubric does not grade")
        master = solutions / f"{rubric.notebook}.ipynb"
        if master.is_file():
            _check_master(master, rubric, path)
        notebooks.append(CourseNotebook(rubric, module))
    return Course(rubrics_dir, solutions, tuple(notebooks))


def comparisons(module: CourseModule | None = None) -> tuple[str, ...]:
    """The names ``compare`` may take: the judge's built-in comparisons, then ``module``'s own."""
    return (*COMPARATORS, *(module.comparators if module else ()))


def oracles(module: CourseModule | None = None) -> tuple[str, ...]:
    """The names ``oracle`` may take: the master's function, then ``module``'s oracles."""
    return (REFERENCE, *(module.oracles if module else ()))


def _name_checks(module: CourseModule | None) -> dict[str, Check]:
    """The checks of ``compare`` and ``oracle``: the built-in names and ``module``'s."""
    added = tuple(module.comparators) if module else ()

    def compare(value: Any) -> str | None:
        if value in comparisons(module):
            return None
        more = "" if module is None else (f"; the course module {module.name} adds {', '.join(map(repr, added))}"
                                          if added else f"; the course module {module.name} adds none (its "
                                                        f"NOTEBOOK's comparators add them)")
        return f"a built-in comparison ({', '.join(map(repr, COMPARATORS))}){more}"

    def oracle(value: Any) -> str | None:
        return None if value in oracles(module) else f"one of {', '.join(map(repr, oracles(module)))}"
    return {"compare": compare, "oracle": oracle}


def _checked_rubric(path: Path, names: Callable[[str], dict[str, Check]],
                    module: Callable[[str], CourseModule | None]) -> NotebookRubric:
    """The rubric at ``path`` with the course's defaults, its names checked by ``names(course_module)``, each
    oracle paired with the comparison its outputs are shaped for (``module(course_module)``'s oracles)."""
    rubric = load_rubric(path, names, RUBRIC_DEFAULTS)
    found = module(rubric.course_module)
    for function in rubric.functions:
        oracle = found.oracles.get(function.oracle) if found else None
        if oracle is not None and function.compare != oracle.compare:
            raise RubricError(f"{path} [functions.{function.name}] oracle: {function.oracle!r} {oracle.what}; it "
                              f"needs compare = {oracle.compare!r}, not {function.compare!r}")
    return rubric


def load_checked_rubric(path: Path, module: CourseModule | None = None) -> NotebookRubric:
    """One rubric file as the course reads it (defaults filled in, ``compare`` and ``oracle`` checked against
    the built-in names and ``module``'s), without importing the course module it names."""
    return _checked_rubric(path, lambda spec: _name_checks(module), lambda spec: module)


def course_oracles(module: CourseModule, ctx: CaseContext) -> dict[str, Callable[[Case], Any]]:
    """The module's oracles by name, each ready to call on a case (``judge/oracle.py``'s ``LiveOracle``)."""
    def bound(oracle: CourseOracle) -> Callable[[Case], Any]:
        return lambda case: oracle.expected(case, ctx)
    return {name: bound(oracle) for name, oracle in module.oracles.items()}


def _check_master(master: Path, rubric: NotebookRubric, path: Path) -> None:
    """The master's graded functions (those with a solution region) and the rubric's must be the same."""
    defined = master_functions(master)
    graded = [f.name for f in rubric.functions]
    unrated = [name for name in defined if name not in graded]
    if unrated:
        raise RubricError(f"{path}: {master.name} has graded functions with no [functions.<name>] table: "
                          f"{', '.join(unrated)}; give each its points and compare")
    absent = [name for name in graded if name not in defined]
    if absent:
        raise SolutionError(f"{master.name} has no solution region defining {', '.join(absent)}, which "
                            f"{path.name} grades; define them between ### BEGIN SOLUTION and ### END SOLUTION")


def load_course_module(spec: str, rubric_path: Path) -> CourseModule:
    """Import the course module a rubric names: a ``.py`` file beside the rubric, or a dotted name."""
    where = f"{rubric_path}: course_module = {spec!r}"
    if spec.endswith(".py"):
        path = (rubric_path.parent / spec).resolve()
        if not path.is_file():
            raise RubricError(f"{where}: {path} does not exist")
        # A private name per file, so that two courses' modules of the same name never meet.
        digest = hashlib.sha256(str(path).encode()).hexdigest()[:12]
        name = f"kinegrade_course_{path.stem}_{digest}"
        module = sys.modules.get(name) or _import_file(name, path, where)
    else:
        try:
            module = importlib.import_module(spec)
        except ImportError as exc:
            raise RubricError(f"{where} cannot be imported: {exc}") from exc
        path = Path(module.__file__ or spec)
    return _course_module(module, spec, path, where)


def _import_file(name: str, path: Path, where: str) -> types.ModuleType:
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise RubricError(f"{where}: {path} cannot be loaded as a Python module")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except Exception as exc:  # the instructor's course code: any failure is a broken course
        del sys.modules[name]
        raise RubricError(f"{where}: importing {path} failed: {type(exc).__name__}: {exc}") from exc
    return module


def _course_module(module: types.ModuleType, spec: str, path: Path, where: str) -> CourseModule:
    declared = getattr(module, "NOTEBOOK", None)
    if not isinstance(declared, NotebookModule):
        old = " (its CASES, DETECTORS, ... tables are an older kit's: gather them in a NotebookModule)" if hasattr(
            module, "CASES") else ""
        raise RubricError(f"{where}: the module needs NOTEBOOK, a grader.course.protocol.NotebookModule of its case "
                          f"generators and hooks{old}; see docs/course-authoring.md")
    _table(declared.cases, where, "cases", "function name -> CaseGenerator", lambda g: isinstance(g, CaseGenerator)
           and callable(g.fixed) and (g.random is None or callable(g.random)))
    _table(declared.detectors, where, "detectors", "function name -> tuple of detectors",
           lambda d: isinstance(d, tuple) and all(callable(x) for x in d))
    _table(declared.misconceptions, where, "misconceptions", "misconception name -> hint", lambda h: isinstance(h, str))
    hints = declared.misconceptions
    if not isinstance(declared.function_hints, Mapping) or not all(
            isinstance(k, tuple) and len(k) == 2 and k[0] in hints and isinstance(k[1], str) and isinstance(v, str)
            for k, v in declared.function_hints.items()):
        raise RubricError(f"{where}: NOTEBOOK's function_hints must map (misconception named in its misconceptions, "
                          f"function name) -> what its hint adds for that function")
    _table(declared.comparators, where, "comparators", "comparison name -> Comparison",
           lambda c: isinstance(c, Comparison) and callable(c.judge))
    clashes = sorted(set(declared.comparators) & set(COMPARATORS))
    if clashes:
        raise RubricError(f"{where}: NOTEBOOK's comparators redefine the built-in comparison "
                          f"{', '.join(map(repr, clashes))}; give the course's own comparison another name")
    if not isinstance(declared.codecs, Mapping) or not all(c in CODECS for c in declared.codecs.values()):
        raise RubricError(f"{where}: NOTEBOOK's codecs must map function name -> one of "
                          f"{', '.join(map(repr, CODECS))}, got {declared.codecs!r}"[:400])
    _table(declared.pictures, where, "pictures", "function name -> picture (a function)", callable)
    _table(declared.independent, where, "independent", "function name -> independent answer (a function)", callable)
    _table(declared.dense, where, "dense", "function name -> random cases per seed (an int, at least 1)",
           lambda n: isinstance(n, int) and not isinstance(n, bool) and n >= 1)
    _table(declared.oracles, where, "oracles", "oracle name -> CourseOracle",
           lambda o: isinstance(o, CourseOracle) and callable(o.expected))
    if REFERENCE in declared.oracles:
        raise RubricError(f"{where}: NOTEBOOK's oracles name one {REFERENCE!r}, the master's function; give it "
                          f"another name")
    return CourseModule(spec, path, *(types.MappingProxyType(dict(table)) for table in (
        declared.cases, declared.detectors, hints, declared.comparators, declared.codecs, declared.pictures,
        declared.function_hints, declared.independent, declared.oracles, declared.dense)))


def _table(value: Any, where: str, table: str, what: str, valid: Callable[[Any], bool]) -> None:
    """A table of ``NOTEBOOK``: names (strings) to what ``valid`` accepts."""
    if not isinstance(value, Mapping) or not all(isinstance(k, str) and valid(v) for k, v in value.items()):
        raise RubricError(f"{where}: NOTEBOOK's {table} must map {what}")
