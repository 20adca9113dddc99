"""Oracles: where expected outputs come from.

``LiveOracle`` calls the trusted references from ``solutions/`` in the grader's process, or, where the
rubric's ``oracle`` names one, the course module's oracle (Pinocchio's FK for ``oracle = "pinocchio"``).
``StoredOracle`` reads the expected outputs of the public cases that ``kinegrade release`` exports to
``assignments/data/public_expected.json``, so that ``kinegrade check`` works in a student's copy, which
has no ``solutions/``.
"""
from __future__ import annotations

import copy
import json
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from ..errors import SolutionError
from ..kinematics.tree import KinematicTree
from ..model.cases import Case
from ..model.values import Raised, encode_value
from ..rubric import FunctionRubric
from .references import References

__all__ = ["Oracle", "LiveOracle", "StoredOracle", "encode_expected", "decode_expected", "PUBLIC_EXPECTED"]

PUBLIC_EXPECTED = "public_expected.json"


class Oracle(Protocol):
    def expected(self, rubric: FunctionRubric, cases: list[Case]) -> list[Any]: ...

    def signature(self, name: str) -> str: ...


@dataclass(frozen=True)
class LiveOracle:
    """The master's functions, and the course module's oracles by name (each ready to call on a case)."""

    refs: References
    oracles: Mapping[str, Callable[[Case], Any]] = field(default_factory=dict)

    def expected(self, rubric: FunctionRubric, cases: list[Case]) -> list[Any]:
        """The oracle's output for each case (:class:`Raised` where the reference refuses the input with
        ``ValueError``); :class:`SolutionError` when it raises anything else."""
        outputs: list[Any] = []
        for case in cases:
            if rubric.oracle != "reference":
                outputs.append(self.oracles[rubric.oracle](case))
                continue
            args = [a.to_json() if isinstance(a, KinematicTree) else a for a in case.args]  # as students get it
            try:
                outputs.append(self.refs[rubric.name](*copy.deepcopy(args), **copy.deepcopy(case.kwargs)))
            except ValueError as exc:  # the reference's own validation, e.g. a zero axis
                outputs.append(Raised(type(exc).__name__, str(exc), value_error=True))
            except Exception as exc:  # anything else is a broken reference: the grader's error, not a case
                raise SolutionError(f"the reference {rubric.name} raised {type(exc).__name__} on the case "
                                    f"{case.label!r}: {exc}") from exc
        return outputs

    def signature(self, name: str) -> str:
        return self.refs.signature(name)


def encode_expected(value: Any) -> Any:
    if isinstance(value, Raised):
        return {"__raises__": value.ename, "value_error": value.value_error}
    if isinstance(value, tuple):
        return {"__tuple__": [encode_expected(v) for v in value]}
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    return encode_value(np.asarray(value) if isinstance(value, (np.ndarray, np.generic)) else value)


def decode_expected(value: Any) -> Any:
    if isinstance(value, dict) and "__raises__" in value:
        return Raised(value["__raises__"], "", value_error=bool(value.get("value_error")))
    if isinstance(value, dict) and "__tuple__" in value:
        return tuple(decode_expected(v) for v in value["__tuple__"])
    if isinstance(value, dict) and "__ndarray__" in value:
        array = np.array(value["__ndarray__"], dtype=float)
        return array.reshape(value["shape"]) if "shape" in value else array
    if isinstance(value, dict):  # e.g. a parsed file's skeleton, arrays inside
        return {k: decode_expected(v) for k, v in value.items()}
    if isinstance(value, list):
        return [decode_expected(v) for v in value]
    return value


@dataclass(frozen=True)
class StoredOracle:
    """Public cases' expected outputs by function and case label, and the functions' signatures."""

    table: dict[str, dict[str, Any]]
    signatures: dict[str, str]

    @classmethod
    def load(cls, path: Path, notebook: str) -> StoredOracle:
        try:
            data = json.loads(path.read_text(encoding="utf-8"))[notebook]
        except (OSError, ValueError, KeyError) as exc:
            raise SolutionError(f"no reference for {notebook}: neither solutions/{notebook}.ipynb nor the public "
                                f"expectations in {path} are there ({exc}). A student's copy: copy the data/ folder of the "
                                f"assignments next to the notebooks; the kit's checkout: run `kinegrade release`.") from exc
        return cls(data["expected"], data["signatures"])

    def expected(self, rubric: FunctionRubric, cases: list[Case]) -> list[Any]:
        known = self.table.get(rubric.name, {})
        missing = [c.label for c in cases if c.label not in known]
        if missing:
            raise SolutionError(f"{PUBLIC_EXPECTED} has no expected output for {rubric.name}: {missing}; "
                                f"it was released with another version of the kit: copy the data/ folder of the assignments "
                                f"released with this one (instructors: run `kinegrade release`)")
        return [decode_expected(known[c.label]) for c in cases]

    def signature(self, name: str) -> str:
        return self.signatures.get(name, name)
