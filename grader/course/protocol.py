"""The course-module protocol: what the course module of a notebook declares, typed.

A rubric names its course module (``course_module``: a dotted module name or a ``.py`` file beside the
rubric). The module defines one name, ``NOTEBOOK``, a :class:`NotebookModule`; ``course/registry.py``
checks it when the course is loaded, and the engine and the judge only look its tables up by the
rubric's names. Every table is keyed by graded function name but for ``misconceptions`` (by mistake),
``function_hints`` (by mistake and function), ``comparators`` and ``oracles`` (by the names a rubric's
``compare`` and ``oracle`` may take)::

    NOTEBOOK = NotebookModule(
        cases={"double": CaseGenerator(_double_fixed, _double_random)},   # required, every graded function
        detectors={"double": (from_variants(_wrong_double),)},            # misconception detectors, in order
        misconceptions={"unchanged": "Multiply by 2: ..."},                 # mistake -> hint
        function_hints={("unchanged", "double"): " ..."},                   # what a hint adds for one function
        comparators={"same_label": Comparison(same_label)},               # compare names besides the judge's
        codecs={"label": "data"},                                           # what the outputs travel as
        pictures={"label": _picture},                                       # the picture of a failed case
        independent={"double": lambda case, ctx: 2 * case.args[0]},        # the audit's right answers
        oracles={"pinocchio": CourseOracle(_pin_fk, "fk_tree", "...")},    # expected outputs, not the master's
    )

Conventions of the course: column vectors, active rotations, radians, quaternions ``[w, x, y, z]``.
"""
from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..judge.compare import Comparison
from ..judge.diagnose import Detector
from ..judge.pictures import Picture
from ..kinematics.robots import RobotLibrary
from ..layout import Layout
from ..model.cases import Case

__all__ = ["CaseRow", "CaseContext", "FixedRows", "RandomRows", "CaseGenerator", "Independent", "CourseOracle",
           "NotebookModule", "Comparison", "Detector", "Picture"]


@dataclass(frozen=True)
class CaseRow:
    """One case as a generator makes it: ``function(*args, **kwargs)``, public or hidden, with tags that tell
    cases apart (``gimbal``, ``pi`` ...). A hidden row's label names the kind of case, never its values."""

    label: str
    args: tuple[Any, ...]
    kwargs: Mapping[str, Any] = field(default_factory=dict)
    public: bool = False
    tags: tuple[str, ...] = ()


@dataclass(frozen=True)
class CaseContext:
    """What generators, oracles and independent answers need besides randomness: the robot models, and the
    course data folder whose files cases may be cut from (notebook 05's from the BVH clips in ``bvh/``).
    Grading, release and the audit pass their layout's (``assignments/data``, or ``data/`` beside the notebooks
    in a student's copy); the default is the kit checkout's own."""

    robots: RobotLibrary
    data: Path = field(default_factory=lambda: Layout.discover().data)


#: The fixed rows of a function: its public rows first, then its hidden edge cases, the same for every student.
#: The generator it is given always has the same constant seed (never the grading seed's).
FixedRows = Callable[[np.random.Generator, CaseContext], Iterable[CaseRow]]
#: The random rows of a function, about ``n`` of them (the rubric's ``hidden``), drawn from the grading seed's
#: generator. They are hidden, and tagged ``random`` (first) besides their own tags.
RandomRows = Callable[[np.random.Generator, int, CaseContext], Iterable[CaseRow]]


@dataclass(frozen=True)
class CaseGenerator:
    """The cases of one graded function: its ``fixed`` rows and its ``random`` ones (see
    ``course/cases.py`` for how the two are drawn)."""

    fixed: FixedRows
    random: RandomRows | None = None


#: The right output of a case computed without the master (scipy, Pinocchio, another formula): what the audit
#: judges surviving mutants against. :class:`~grader.model.values.Raised` for input the contract refuses.
Independent = Callable[[Case, CaseContext], Any]


@dataclass(frozen=True)
class CourseOracle:
    """Expected outputs from elsewhere than the master's function (a rubric's ``oracle`` names it)."""

    expected: Callable[[Case, CaseContext], Any]
    #: The comparison its outputs are shaped for: a rubric naming this oracle must compare with it.
    compare: str
    #: What it computes, for the message when a rubric pairs it with another comparison.
    what: str


@dataclass(frozen=True)
class NotebookModule:
    """What a notebook's course module declares as ``NOTEBOOK`` (see the module docstring)."""

    cases: Mapping[str, CaseGenerator]
    detectors: Mapping[str, tuple[Detector, ...]] = field(default_factory=dict)
    #: mistake -> the hint shown to the student (every name a detector returns needs one).
    misconceptions: Mapping[str, str] = field(default_factory=dict)
    #: (mistake, function) -> what the mistake's hint adds when that function is the one tested.
    function_hints: Mapping[tuple[str, str], str] = field(default_factory=dict)
    #: comparisons the rubric's ``compare`` may name besides the built-in ones of ``judge/compare.py``.
    comparators: Mapping[str, Comparison] = field(default_factory=dict)
    #: function -> the harness codec its outputs need (``model.values.CODECS``; default ``"numbers"``).
    codecs: Mapping[str, str] = field(default_factory=dict)
    #: function -> the picture of a failed case, instead of its comparison's.
    pictures: Mapping[str, Picture] = field(default_factory=dict)
    #: function -> its independent answer (``kinegrade audit``); a function without one is not audited densely.
    independent: Mapping[str, Independent] = field(default_factory=dict)
    #: function -> random cases per seed of the audit's dense test, for a function whose every case costs a
    #: solver's run (iterative IK): the default (``audit.DENSE_RANDOM``) would cost minutes per surviving mutant.
    dense: Mapping[str, int] = field(default_factory=dict)
    #: the oracles the rubric's ``oracle`` may name besides ``"reference"`` (the master's function).
    oracles: Mapping[str, CourseOracle] = field(default_factory=dict)
