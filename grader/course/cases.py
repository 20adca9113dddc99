"""Drawing the cases: each graded function's fixed and random rows as the grader runs them.

A function's fixed rows (public cases first, then hidden edge cases) come from its generator's ``fixed`` on a
generator with a constant seed, so they are the same for every student; its random rows come from
``random`` on the grading seed's generator (made by :func:`case_seed` per student and notebook and shared
by the notebook's functions in rubric order). The grading seed decides only the random rows.

The fixed rows are drawn once per process (:class:`_FixedRows`): a batch grades every student, and the
tests every seed, on the same ones, and some cost a clip's frames read and turned into poses.
"""
from __future__ import annotations

import copy
import hashlib
import threading
from collections import OrderedDict
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import RobotModelError, RubricError
from ..model.cases import Case
from .protocol import CaseContext, CaseGenerator, CaseRow

__all__ = ["generate_cases", "case_seed", "CASES_VERSION", "FIXED_SEED"]

#: Raise it whenever a generator's output changes for the same seed (in any course module): kept
#: results then count as stale.
CASES_VERSION = 8

#: The seed of the generator every function's fixed rows are drawn from.
FIXED_SEED = 20260101


def case_seed(seed: int | str, student: str, notebook: str, attempt: str = "") -> int:
    """A 64-bit seed for the random cases from the course seed (or secret), the student id, the notebook
    and, where the LMS names one (Gradescope's submission id), the attempt."""
    text = f"{seed}\x00{student}\x00{notebook}" + (f"\x00{attempt}" if attempt else "")
    digest = hashlib.sha256(text.encode()).digest()
    return int.from_bytes(digest[:8], "little")


def generate_cases(generator: CaseGenerator, hidden: int, rng: np.random.Generator, ctx: CaseContext,
                   *, public_only: bool = False) -> list[Case]:
    """The cases of one function: its fixed rows, then (unless ``public_only``) ``hidden`` random ones from ``rng``.

    ``public_only`` stops at the first hidden fixed row, so that a student's check never builds hidden inputs
    (robots only the grader has). On ``rng`` the fixed part is drawn first too, its rows dropped: a function's
    random rows follow on the grading stream where its fixed rows' draws leave it (as when both came from one
    generator, CASES_VERSION 1), and the next function's follow its own.
    """
    fixed = _FIXED.rows(generator, ctx, public_only)
    if public_only:
        return [_case(row) for row in fixed]
    for _ in generator.fixed(rng, ctx):
        pass
    drawn = [] if generator.random is None else list(generator.random(rng, hidden, ctx))
    for row in drawn:
        if row.public:
            raise RubricError(f"a random row of a case generator is public ({row.label!r}): public rows are fixed rows")
    return [_case(row) for row in fixed] + [_case(row, random=True) for row in drawn]


class _FixedRows:
    """The fixed rows of each generator drawn so far in this process (the last :data:`MAX_KEPT`), each caller
    given a deep copy of its own: nothing one grading does to its cases' values reaches another's.

    A generator's fixed rows are a function of the generator (its course module's code: a module loaded
    again, or a course of other modules, makes other generator objects), the case context (the robot library,
    by identity, and the data folder), ``public_only`` and :data:`FIXED_SEED`; :data:`CASES_VERSION` is in the
    key too. A generator that raised is not kept: the next call raises again."""

    MAX_KEPT = 256

    def __init__(self) -> None:
        self._kept: OrderedDict[tuple[Any, ...], tuple[object, list[CaseRow]]] = OrderedDict()
        self._lock = threading.Lock()

    @staticmethod
    def _key(generator: CaseGenerator, ctx: CaseContext, public_only: bool) -> tuple[Any, ...]:
        # the library itself is held beside the rows, so its id names no other library while they are kept
        return CASES_VERSION, FIXED_SEED, generator, id(ctx.robots), Path(ctx.data), public_only

    def rows(self, generator: CaseGenerator, ctx: CaseContext, public_only: bool) -> list[CaseRow]:
        key = self._key(generator, ctx, public_only)
        with self._lock:
            kept = self._kept.get(key)
            if kept is not None and kept[0] is ctx.robots:
                self._kept.move_to_end(key)
                return copy.deepcopy(kept[1])
        rows = _fixed_rows(generator, np.random.default_rng(FIXED_SEED), ctx, public_only)
        with self._lock:
            self._kept[key] = (ctx.robots, rows)
            while len(self._kept) > self.MAX_KEPT:
                self._kept.popitem(last=False)
        return copy.deepcopy(rows)

    def clear(self) -> None:
        with self._lock:
            self._kept.clear()


#: This process's fixed rows (see :class:`_FixedRows`).
_FIXED = _FixedRows()


def _fixed_rows(generator: CaseGenerator, rng: np.random.Generator, ctx: CaseContext, public_only: bool) -> list[CaseRow]:
    rows: list[CaseRow] = []
    produced = iter(generator.fixed(rng, ctx))
    while True:
        try:
            row = next(produced)
        except StopIteration:
            return rows
        except RobotModelError:
            if public_only and rows:  # building the first hidden row needed the grading extra
                return rows
            raise
        if public_only and not row.public:
            return rows
        if row.public and any(r.label == row.label for r in rows if r.public):
            raise RubricError(f"two public rows of a case generator have the label {row.label!r}: a public case is "
                              f"known by its label (its expected output in the released data), so each needs its own")
        if "random" in row.tags:
            raise RubricError(f"a fixed row of a case generator is tagged random ({row.label!r}): random rows come "
                              f"from its random part, which tags them")
        rows.append(row)


def _case(row: CaseRow, *, random: bool = False) -> Case:
    return Case(row.label, tuple(row.args), dict(row.kwargs), row.public, ("random", *row.tags) if random else tuple(row.tags))

