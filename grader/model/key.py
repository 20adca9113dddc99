"""The result key: everything that decides a result besides the kit's inputs, each field listed once.

A kept result is reused only when its key is the one this run would make: :meth:`ResultKey.diff` says why
not, in the order a change is reported (the submission, the seed, each grading option, the kit). Shards
merge only when their results agree on every field with a ``shard`` label (:func:`shard_fields`). Each
field's metadata says both: ``stale(old, new)`` is the reason phrased after "made ..." (None when the
difference does not matter), ``shard`` the name merge gives the field ("different seeds").
"""
from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

__all__ = ["KeyOptions", "ResultKey", "shard_fields"]

Stale = Callable[[Any, Any], "str | None"]


def _key(stale: Stale, shard: str = "") -> dict[str, Any]:
    """A key field's metadata: its reason when stale, its name for merge (none: shards need not agree on it)."""
    return {"stale": stale, "shard": shard}


def _differs(phrase: str | Callable[[Any], str]) -> Stale:
    """A reason whenever the old value is not the new one: ``phrase``, or ``phrase(old)``."""
    return lambda old, new: None if old == new else (phrase if isinstance(phrase, str) else phrase(old))


def _timeout(old: Any) -> str:
    return f"made with --timeout {old:g}" if isinstance(old, (int, float)) else "made without --timeout"


def _packages(old: Mapping[str, str], new: Mapping[str, str]) -> str | None:
    changed = sorted(k for k in new if old.get(k) != new[k])
    return None if old == new else f"made with other package versions ({', '.join(changed)})"


def _rubrics(old: Mapping[str, str], new: Mapping[str, str]) -> str | None:
    """Only the rubrics of the notebooks graded now count (an old result of fewer notebooks is caught before)."""
    changed = sorted(n for n in new if old.get(n) != new[n])
    return f"made with another rubric for {', '.join(changed)}" if changed else None


def _masters(old: Mapping[str, str], new: Mapping[str, str]) -> str | None:
    """Only the masters of the notebooks graded now count, as for rubrics."""
    changed = sorted(n for n in new if old.get(n) != new[n])
    return f"made with other code in the master of {', '.join(changed)}" if changed else None


def _public_only(old: Any) -> str:
    return "made with --public-only" if old else "made without --public-only"


@dataclass(frozen=True)
class KeyOptions:
    """The grading options of the key: result.json's ``options``."""

    public_only: bool = field(metadata=_key(_differs(_public_only), "--public-only"))
    cell_timeout: float | None = field(metadata=_key(_differs(_timeout), "--timeout"))
    sandbox: str = field(metadata=_key(_differs(lambda old: f"made with --sandbox {old}"), "sandboxes"))
    cases_version: int = field(metadata=_key(_differs("made by another case generator"), "case generators"))
    #: Python's and the judging packages' versions (the kernel computes with them, the grader judges with them).
    packages: Mapping[str, str] = field(metadata=_key(_packages))
    #: A hash of the top-level modules the kernel environment can import (a package added could answer for a student).
    kernel_modules: str = field(metadata=_key(_differs("made with a kernel environment that could import other modules")))
    #: A hash of each graded notebook's effective rubric.
    rubrics: Mapping[str, str] = field(metadata=_key(_rubrics, "rubrics"))
    #: A hash of the code cells of each graded notebook's master, in order (the references are made from them
    #: alone: a master's Markdown, outputs and metadata decide no grade).
    masters: Mapping[str, str] = field(metadata=_key(_masters, "masters"))

    def to_json(self) -> dict[str, Any]:
        values = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        return {name: dict(value) if isinstance(value, Mapping) else value for name, value in values.items()}

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> KeyOptions | None:
        """The options of a result file, or None when it records other options than these (an older kit's)."""
        names = [f.name for f in dataclasses.fields(cls)]
        return cls(**{name: data[name] for name in names}) if set(data) == set(names) else None


def _unrecorded(old: KeyOptions | None, new: KeyOptions | None) -> str | None:
    """An older kit's result records no options (each one is compared when it does)."""
    return None if old is not None else "made without a record of their grading options"


@dataclass(frozen=True)
class ResultKey:
    """Everything that decides a result besides the kit's inputs; ``options`` is None for a result that
    recorded none."""

    submission_hash: str = field(metadata=_key(_differs("made from an earlier submission")))
    #: The seed's fingerprint (never the seed), with the attempt where there is one.
    seed: str = field(metadata=_key(_differs("made with another seed"), "seeds"))
    options: KeyOptions | None = field(metadata=_key(_unrecorded))
    #: The kit's version and fingerprint (its code, rubrics, course modules, data; the masters are ``masters``).
    grader_version: str = field(metadata=_key(_differs(lambda old: f"made by another version of the kit ({old})"),
                                              "grader versions"))

    def diff(self, other: ResultKey) -> list[str]:
        """Why a result with this key is not the one ``other`` makes, phrased after "made ..." (a kept result's
        key first, this run's second); empty when it is."""
        reasons = []
        for f in dataclasses.fields(self):
            old, new = getattr(self, f.name), getattr(other, f.name)
            reason = f.metadata["stale"](old, new)
            if reason:
                reasons.append(reason)
            elif isinstance(old, KeyOptions) and isinstance(new, KeyOptions):
                for g in dataclasses.fields(old):
                    reason = g.metadata["stale"](getattr(old, g.name), getattr(new, g.name))
                    if reason:
                        reasons.append(reason)
        return reasons

    def to_json(self) -> dict[str, Any]:
        """result.json's ``result_key``: the options beside the other fields."""
        return {"submission_hash": self.submission_hash, "seed": self.seed, "grader_version": self.grader_version,
                **(self.options.to_json() if self.options else {})}


def shard_fields() -> Iterator[tuple[str, str]]:
    """(field, what merge calls it) of every key field shards must agree on, in the key's order; an option
    by its name in ``KeyOptions``."""
    for f in (*dataclasses.fields(ResultKey), *dataclasses.fields(KeyOptions)):
        if f.metadata["shard"]:
            yield f.name, f.metadata["shard"]
