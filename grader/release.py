"""Release: write the student notebooks, their data and the example submissions from the masters.

Everything this module writes is generated: ``build_release`` computes every file's text from
``solutions/`` and example-robot-data, ``write_release`` writes it, ``stale_files`` says which files
on disk differ (``kinegrade release --check``).
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import nbformat
import numpy as np

from .course.cases import generate_cases
from .course.masters import BEGIN, graded_functions, strip_solutions
from .course.protocol import CaseContext
from .course.registry import Course, course_oracles
from .course.robot_sets import STUDENT_ROBOTS
from .errors import KinegradeError
from .judge.oracle import PUBLIC_EXPECTED, LiveOracle, encode_expected
from .judge.references import load_references
from .kinematics.robots import RobotLibrary, pin_fk
from .kinematics.tree import random_configuration
from .layout import Layout
from .notebooks import clear_outputs, normalized_text, read_notebook

__all__ = ["release_notebook", "export_robot", "fk_checks",
           "build_release", "write_release", "stale_files", "stale_assignments", "COMPLETE_STUDENT", "UNTOUCHED_STUDENT",
           "LATE_STUDENT"]

#: Example students generated from the masters (the others under examples/ are written by hand). The late
#: student hands in the masters too, one of them after its deadline (examples/submissions/roster.csv).
COMPLETE_STUDENT, UNTOUCHED_STUDENT, LATE_STUDENT = "ada_complete", "ben_untouched", "fay_late"
_FK_CHECK_SEED = 20261214


def release_notebook(master: nbformat.NotebookNode) -> nbformat.NotebookNode:
    """The student version of a master notebook: solutions stripped, outputs cleared, ids kept.

    Every solution region is stripped, also in exercises that define no graded function (private
    helpers, a line to complete); each cell that defines graded functions carries
    ``metadata.kinegrade.functions``.
    """
    nb = clear_outputs(master)
    for cell in nb.cells:
        if cell.cell_type != "code" or BEGIN not in cell.source:
            continue
        names = graded_functions(cell.source)
        cell.source = strip_solutions(cell.source)
        if names:
            cell.metadata["kinegrade"] = {"functions": names}
    return nb


def _rounded(value: Any, ndigits: int) -> Any:
    """JSON data with floats rounded, so that files stay byte-stable across library versions."""
    if isinstance(value, float):
        return round(value, ndigits) + 0.0  # + 0.0 turns -0.0 into 0.0
    if isinstance(value, dict):
        return {k: _rounded(v, ndigits) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_rounded(v, ndigits) for v in value]
    return value


def _json_text(data: Any) -> str:
    return json.dumps(data, indent=1, sort_keys=True, ensure_ascii=False) + "\n"


def export_robot(name: str, library: RobotLibrary) -> str:
    """The JSON text of a robot's kinematic tree (``kinegrade export-robot``)."""
    return _json_text(_rounded(library.tree(name).to_json(), 12))


def fk_checks(library: RobotLibrary, robots: tuple[str, ...] = STUDENT_ROBOTS) -> list[dict[str, Any]]:
    """Expected joint placements (Pinocchio's ``oMi[1:]``) at one seeded configuration per robot."""
    rng = np.random.default_rng(_FK_CHECK_SEED)
    checks = []
    for name in robots:
        tree = library.tree(name)
        q = random_configuration(tree, rng)
        rotations, translations = pin_fk(library.model(name), q)
        checks.append({"robot": name, "q": q.tolist(), "rotations": rotations.tolist(),
                       "translations": translations.tolist()})
    return _rounded(checks, 10)


def build_release(layout: Layout, course: Course, library: RobotLibrary | None = None) -> dict[Path, str]:
    """Every generated file and its text: assignments, their data, the generated example students."""
    library = library or RobotLibrary()
    files: dict[Path, str] = {}
    for name in course.names:
        master = read_notebook(layout.solution(name))
        released = normalized_text(release_notebook(master))
        files[layout.assignment(name)] = released
        files[layout.examples / UNTOUCHED_STUDENT / f"{name}.ipynb"] = released
        for student in (COMPLETE_STUDENT, LATE_STUDENT):
            files[layout.examples / student / f"{name}.ipynb"] = normalized_text(clear_outputs(master))
    for robot in STUDENT_ROBOTS:
        files[layout.data / f"{robot}.json"] = export_robot(robot, library)
    files[layout.data / "fk_checks.json"] = _json_text(fk_checks(library))
    files[layout.data / PUBLIC_EXPECTED] = _json_text(public_expectations(layout, course, library))
    return files


def public_expectations(layout: Layout, course: Course, library: RobotLibrary) -> dict:
    """Expected outputs of every public case, by notebook, function and case label; and signatures.

    ``kinegrade check`` uses them where ``solutions/`` is absent (a student's copy)."""
    exported = {}
    ctx = CaseContext(library, layout.data)
    for notebook in course.notebooks:
        name, rubric = notebook.name, notebook.rubric
        oracle = LiveOracle(load_references(layout, rubric), course_oracles(notebook.module, ctx))
        expected, signatures = {}, {}
        for function in rubric.functions:
            cases = generate_cases(notebook.module.cases[function.name], 0, np.random.default_rng(0), ctx,
                                   public_only=True)
            outputs = oracle.expected(function, cases)
            expected[function.name] = {c.label: encode_expected(v) for c, v in zip(cases, outputs)}
            signatures[function.name] = oracle.signature(function.name)
        exported[name] = {"expected": _rounded(expected, 12), "signatures": signatures}
    return exported


def write_release(files: dict[Path, str]) -> list[Path]:
    """Write the files that differ from disk; returns those written."""
    written = []
    for path, text in files.items():
        if not path.exists() or path.read_text(encoding="utf-8") != text:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text, encoding="utf-8")
            written.append(path)
    return written


def stale_files(files: dict[Path, str]) -> list[Path]:
    """Generated files that are missing or differ from what ``build_release`` makes."""
    return [p for p, text in files.items() if not p.exists() or p.read_text(encoding="utf-8") != text]



def stale_assignments(layout: Layout, course: Course) -> list[str]:
    """The notebooks whose file in ``assignments/`` is missing or is not what ``release`` makes of its master
    now (students would check against another notebook than the one graded); none without ``solutions/``.
    Only the notebooks: cheap enough for every ``grade``, unlike :func:`build_release`."""
    stale = []
    for name in course.names:
        master, released = layout.solution(name), layout.assignment(name)
        if not master.is_file():
            continue
        try:
            text = normalized_text(release_notebook(read_notebook(master)))
            current = released.is_file() and released.read_text(encoding="utf-8") == text
        except (KinegradeError, OSError, UnicodeDecodeError):  # an unreadable master fails grading, which says so
            continue
        if not current:
            stale.append(name)
    return stale
