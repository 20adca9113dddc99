"""The course as data: which notebooks are graded, their functions, and where their course code lives.

A course is a folder of rubrics (``grader/rubrics/`` or ``--rubrics DIR``, one ``<notebook>.toml``
each) and the masters in ``solutions/``. Each rubric names its *course module* with
``course_module``: a dotted module name (``"grader.course.rotations"``) or a ``.py`` file relative to
the rubric's folder (``"tiny.py"``). A course module holds the course knowledge of its notebook,
keyed by graded function name::

    CASES: dict[str, CaseGenerator]          # required: one generator per graded function
    DETECTORS: dict[str, tuple[Detector]]    # optional: misconception detectors, tried in order
    MISCONCEPTIONS: dict[str, str]           # optional: name -> hint, for every name a detector returns
    COMPARATORS: dict[str, Comparator]       # optional: comparisons the rubric's `compare` may name,
                                             #   besides the built-in ones of judge/compare.py
    FORBIDDEN_NAMES: tuple[str, ...]         # optional: names inside allowed libraries that would do a
                                             #   graded function's work; the rubric's `forbidden_names`
                                             #   replaces them (this kit's: course/forbidden.py)
    CODECS: dict[str, str]                   # optional: function -> the harness codec its outputs need
                                             #   (engine/harness.py CODECS; default "numbers")
    PICTURES: dict[str, Picture]             # optional: function -> the picture of a failed case
                                             #   (reports/pictures.py Picture), instead of the built-in one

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
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..engine.harness import CODECS
from ..errors import RubricError, SolutionError
from ..layout import Layout
from ..rubric import DEFAULT_RUBRICS, NotebookRubric, comparisons, dotted_names, load_rubric
from .masters import master_functions

__all__ = ["CourseModule", "CourseNotebook", "Course", "load_course", "load_course_module"]


@dataclass(frozen=True)
class CourseModule:
    """The course code of one notebook: case generators, misconception detectors and hints by name;
    the comparators it adds, the harness codec and the failure picture of some functions."""

    name: str
    path: Path
    cases: Mapping[str, Any]
    detectors: Mapping[str, tuple[Any, ...]]
    hints: Mapping[str, str]
    comparators: Mapping[str, Any]
    codecs: Mapping[str, str]
    pictures: Mapping[str, Any]
    #: (mistake, function) -> what a mistake's hint adds when that function is the one tested.
    function_hints: Mapping[tuple[str, str], str]
    #: The default of its rubric's ``forbidden_names``.
    forbidden_names: tuple[str, ...] = ()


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

        def course_comparisons(spec: str, path: Path = path, modules: dict[str, CourseModule] = modules
                               ) -> tuple[str, ...]:
            modules[spec] = load_course_module(spec, path)
            return tuple(modules[spec].comparators)

        def course_forbidden_names(spec: str, modules: dict[str, CourseModule] = modules) -> tuple[str, ...]:
            return modules[spec].forbidden_names  # loaded by course_comparisons, called first

        rubric = load_rubric(path, course_comparisons, course_forbidden_names)
        if rubric.notebook != path.stem:
            raise RubricError(f"{path}: notebook = {rubric.notebook!r} but the file is for {path.stem!r}; "
                              f"name the file <notebook>.toml")
        module = modules[rubric.course_module]
        missing = [f.name for f in rubric.functions if f.name not in module.cases]
        if missing:
            raise RubricError(f"{path}: the course module {module.name} has no case generator for "
                              f"{', '.join(missing)}; add them to its CASES")
        graded = {f.name for f in rubric.functions}
        for table in ("CODECS", "PICTURES"):
            strays = sorted(set(getattr(module, table.lower())) - graded)
            if strays:
                raise RubricError(f"{path}: the course module {module.name} has {table} for "
                                  f"{', '.join(strays)}, which the rubric does not grade")
        master = solutions / f"{rubric.notebook}.ipynb"
        if master.is_file():
            _check_master(master, rubric, path)
        notebooks.append(CourseNotebook(rubric, module))
    return Course(rubrics_dir, solutions, tuple(notebooks))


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
    cases = getattr(module, "CASES", None)
    detectors = getattr(module, "DETECTORS", {})
    hints = getattr(module, "MISCONCEPTIONS", {})
    if not isinstance(cases, dict) or not all(callable(g) for g in cases.values()):
        raise RubricError(f"{where}: the module needs CASES, a dict of function name -> case generator")
    if not isinstance(detectors, dict) or not all(
            isinstance(d, tuple) and all(callable(x) for x in d) for d in detectors.values()):
        raise RubricError(f"{where}: DETECTORS must be a dict of function name -> tuple of detectors")
    if not isinstance(hints, dict) or not all(isinstance(h, str) for h in hints.values()):
        raise RubricError(f"{where}: MISCONCEPTIONS must be a dict of misconception name -> hint")
    comparators = _callables(module, "COMPARATORS", "comparison name -> comparator", where)
    clashes = sorted(set(comparators) & set(comparisons()))
    if clashes:
        raise RubricError(f"{where}: COMPARATORS redefines the built-in comparison {', '.join(map(repr, clashes))}; "
                          f"give the course's own comparator another name")
    codecs = getattr(module, "CODECS", {})
    if not isinstance(codecs, dict) or not all(c in CODECS for c in codecs.values()):
        raise RubricError(f"{where}: CODECS must be a dict of function name -> one of "
                          f"{', '.join(map(repr, CODECS))}, got {codecs!r}"[:400])
    pictures = _callables(module, "PICTURES", "function name -> picture", where)
    function_hints = getattr(module, "FUNCTION_HINTS", {})
    if not isinstance(function_hints, dict) or not all(
            isinstance(k, tuple) and len(k) == 2 and k[0] in hints and isinstance(k[1], str) and isinstance(v, str)
            for k, v in function_hints.items()):
        raise RubricError(f"{where}: FUNCTION_HINTS must be a dict of (misconception named in MISCONCEPTIONS, "
                          f"function name) -> what its hint adds for that function")
    forbidden_names = getattr(module, "FORBIDDEN_NAMES", ())
    wanted = dotted_names(forbidden_names)
    if wanted:
        raise RubricError(f"{where}: FORBIDDEN_NAMES must be {wanted}, got {forbidden_names!r}"[:400])
    def frozen(table: dict) -> Mapping[Any, Any]:
        return types.MappingProxyType(dict(table))

    return CourseModule(spec, path, frozen(cases), frozen(detectors), frozen(hints), frozen(comparators), frozen(codecs),
                        frozen(pictures), frozen(function_hints), tuple(forbidden_names))


def _callables(module: types.ModuleType, table: str, what: str, where: str) -> dict[str, Any]:
    """The module's optional ``table``: a dict of names (strings) to callables."""
    value = getattr(module, table, {})
    if not isinstance(value, dict) or not all(isinstance(k, str) and callable(v) for k, v in value.items()):
        raise RubricError(f"{where}: {table} must be a dict of {what} (a function)")
    return value
