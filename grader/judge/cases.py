"""Test cases: the inputs each graded function is called with, made by the course's generators.

Each notebook's course module (``course/registry.py``) holds one generator per graded function; a
generator yields ``(label, args, kwargs, public, tags)`` rows. Public cases are fixed (``kinegrade
check`` runs them). Hidden cases are drawn from a ``numpy.random.Generator`` made from the grading
seed, plus fixed edge cases. Tags (``gimbal``, ``pi``, ``flip`` ...) let feedback and tests tell
cases apart.
"""
from __future__ import annotations

import hashlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import RobotModelError
from ..kinematics.robots import RobotLibrary
from ..model.cases import Case

__all__ = ["CaseContext", "Row", "CaseGenerator", "generate_cases", "case_seed", "CASES_VERSION"]

#: Raise it whenever a generator's output changes for the same seed (in any course module): kept
#: results then count as stale.
CASES_VERSION = 1


@dataclass
class CaseContext:
    """What generators need besides randomness: robot models for FK cases."""

    robots: RobotLibrary


#: What a generator yields: (label, args, kwargs, public, tags).
Row = tuple[str, tuple[Any, ...], dict[str, Any], bool, tuple[str, ...]]
#: A case generator: (rng, number of random hidden cases, context) -> rows.
CaseGenerator = Callable[[np.random.Generator, int, CaseContext], Iterator[Row]]


def case_seed(seed: int | str, student: str, notebook: str, attempt: str = "") -> int:
    """A 64-bit seed for the random cases from the course seed (or secret), the student id, the notebook
    and, where the LMS names one (Gradescope's submission id), the attempt."""
    text = f"{seed}\x00{student}\x00{notebook}" + (f"\x00{attempt}" if attempt else "")
    digest = hashlib.sha256(text.encode()).digest()
    return int.from_bytes(digest[:8], "little")


#: The generator every student's fixed cases (public cases and edge families) are drawn from.
FIXED_SEED = 20260101


def generate_cases(generator: CaseGenerator, hidden: int, rng: np.random.Generator, ctx: CaseContext,
                   *, public_only: bool = False) -> list[Case]:
    """The cases of one function: its public cases first, then (unless ``public_only``) the hidden ones.

    Rows tagged ``random`` come from ``rng`` (the grading seed's); every other row, public or an edge
    case, comes from a run of the same generator on a generator with a constant seed, so it is the
    same for every student: the seed decides only the random part.

    Generators yield their public cases first; ``public_only`` stops at the first hidden one, so that a
    student's check never builds hidden inputs (robots only the grader has).
    """
    def rows(seeded: np.random.Generator) -> list[Row]:
        found: list[Row] = []
        produced = iter(generator(seeded, hidden, ctx))
        while True:
            try:
                row = next(produced)
            except StopIteration:
                return found
            except RobotModelError:
                if public_only and found:  # building the first hidden row needed the grading extra
                    return found
                raise
            if public_only and not row[3]:
                return found
            found.append(row)

    fixed = [row for row in rows(np.random.default_rng(FIXED_SEED)) if "random" not in row[4]]
    drawn = [] if public_only else [row for row in rows(rng) if "random" in row[4]]
    return [Case(label, tuple(args), dict(kwargs), public, tuple(tags))
            for label, args, kwargs, public, tags in fixed + drawn if public or not public_only]
