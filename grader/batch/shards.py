"""Shards: which students a job of a split class grades, the label each shard's output folder carries, and
the merge of shard outputs into one output folder (refused when shards overlap, are missing, or were graded
with different options: the result key's fields with a shard label, ``model/key.py``)."""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import UsageError
from ..model.key import shard_fields
from ..model.results import StudentResult
from ..reports.class_report import write_class_report
from ..reports.gradebook import check_same_rubrics, gradebook_csv
from ..reports.store import Writer, read_results
from ..reports.words import count as count_words

__all__ = ["shard_of", "parse_shard", "ShardLabel", "merge", "SHARD_FILE", "SHARD_VARIABLES"]


#: Where a shard index can come from when ``--shard auto/N`` is given, in order.
SHARD_VARIABLES = ("KINEGRADE_SHARD_INDEX", "JOB_COMPLETION_INDEX", "SLURM_ARRAY_TASK_ID")

#: The label of a shard's output folder: which shard it holds (written even when the shard is empty).
SHARD_FILE = "shard.json"


def shard_of(student: str, shards: int) -> int:
    """The shard (0 <= k < shards) a student belongs to: stable as students are added or removed."""
    return int(hashlib.sha256(student.encode()).hexdigest()[:12], 16) % shards


def parse_shard(text: str, environ: dict[str, str]) -> tuple[int, int]:
    """``K/N`` (0 <= K < N) or ``auto/N``, K then read from the environment (Kubernetes Indexed Jobs set
    JOB_COMPLETION_INDEX, SLURM job arrays SLURM_ARRAY_TASK_ID, offset by SLURM_ARRAY_TASK_MIN)."""
    index, _, count = text.partition("/")
    if not count.isdigit() or int(count) < 1:
        raise UsageError(f"--shard {text}: expected K/N with N >= 1, e.g. --shard 0/4 or --shard auto/4")
    if index == "auto":
        variable = next((v for v in SHARD_VARIABLES if environ.get(v, "").strip()), None)
        if variable is None:
            raise UsageError(f"--shard auto/{count}: none of {', '.join(SHARD_VARIABLES)} is set")
        index = environ[variable].strip()
        if variable == "SLURM_ARRAY_TASK_ID" and environ.get("SLURM_ARRAY_TASK_MIN", "").strip().isdigit():
            index = str(int(index) - int(environ["SLURM_ARRAY_TASK_MIN"]))
    if not index.isdigit() or not 0 <= int(index) < int(count):
        raise UsageError(f"--shard {text}: the index must be a whole number from 0 to {int(count) - 1}, got {index!r}")
    return int(index), int(count)


@dataclass(frozen=True)
class ShardLabel:
    """Shard ``index`` of ``count``, graded with ``seed`` (its fingerprint) and ``grader_version``."""

    index: int
    count: int
    seed: str
    grader_version: str
    students: tuple[str, ...] = ()

    def to_json(self) -> str:
        return json.dumps({"shard": f"{self.index}/{self.count}", "index": self.index, "count": self.count,
                           "seed": self.seed, "grader_version": self.grader_version,
                           "students": list(self.students)}, indent=1, sort_keys=True) + "\n"

    @classmethod
    def read(cls, folder: Path) -> ShardLabel | None:
        path = folder / SHARD_FILE
        if not path.is_file():
            return None
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
            label = cls(int(data["index"]), int(data["count"]), str(data["seed"]), str(data["grader_version"]),
                        tuple(map(str, data.get("students", ()))))
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise UsageError(f"{path} is not a kinegrade shard label ({exc}); grade that shard again") from exc
        if not 0 <= label.index < label.count:
            raise UsageError(f"{path} names shard {label.index}/{label.count}, which does not exist")
        return label


def _check_shards(sources: list[Path], labels: list[ShardLabel | None], allow_partial: bool) -> None:
    """Shard folders must be all labelled, of one N, each K once, and (unless allowed) all of 0..N-1."""
    if not any(labels):
        return
    unlabelled = [str(s) for s, label in zip(sources, labels) if label is None]
    if unlabelled:
        raise UsageError(f"{', '.join(unlabelled)} {'has' if len(unlabelled) == 1 else 'have'} no {SHARD_FILE}: "
                         f"not the output of `kinegrade grade --shard K/N`; merge shard outputs only")
    counts = {label.count for label in labels if label}
    if len(counts) > 1:
        raise UsageError(f"the folders come from different splits ({', '.join(f'N = {n}' for n in sorted(counts))}): "
                         f"merge the outputs of one `--shard K/N` run")
    count = counts.pop()
    seen: dict[int, Path] = {}
    for source, label in zip(sources, labels):
        assert label is not None  # every folder is labelled (checked above)
        if label.index in seen:
            raise UsageError(f"shard {label.index}/{count} is both {seen[label.index]} and {source}")
        seen[label.index] = source
    missing = sorted(set(range(count)) - set(seen))
    if missing and not allow_partial:
        raise UsageError(f"{count_words(len(missing), 'shard')} of {count} missing "
                         f"({', '.join(f'{k}/{count}' for k in missing)}): the gradebook would lack those students. "
                         f"Merge every shard, or pass --allow-partial")


def merge(sources: list[Path], out: Path, *, allow_partial: bool = False) -> list[StudentResult]:
    """Combine shard outputs into ``out``; refuses a student graded twice, shards graded differently,
    and (unless ``allow_partial``) a set of shards with one missing."""
    labels = [ShardLabel.read(source) if source.is_dir() else None for source in sources]
    _check_shards(sources, labels, allow_partial)
    owners: dict[str, Path] = {}
    results: list[StudentResult] = []
    for source, shard_label in zip(sources, labels):
        # A shard may be empty (more shards than students in it): labelled, or with only its empty gradebook.
        empty = (source / "gradebook.csv").is_file() and not any(source.glob("*/result.json"))
        for result in read_results(source, strict=shard_label is None and not empty):
            if result.student in owners:
                raise UsageError(f"{result.student} is in both {owners[result.student]} and {source}: the shards "
                                 f"overlap. Merge outputs of one `--shard K/N` run each.")
            owners[result.student] = source
            results.append(result)
    if not results:
        raise UsageError(f"no results in {', '.join(map(str, sources))}: every shard is empty")
    _check_same_key(results, labels)
    check_same_rubrics(results)
    writer = Writer(out)
    for result in results:
        folder = owners[result.student] / result.student
        # result.json last: it marks completion; an errored student may have no feedback pages
        for name in ("grader-error.txt", "feedback.md", "feedback.html", "result.json"):
            if (folder / name).is_file():
                writer.write(f"{result.student}/{name}", (folder / name).read_text(encoding="utf-8"))
    everyone = sorted(results, key=lambda r: r.student)
    writer.write("gradebook.csv", gradebook_csv(everyone))
    write_class_report(writer, everyone)
    writer.close()
    return everyone


def _check_same_key(results: list[StudentResult], labels: list[ShardLabel | None]) -> None:
    """Every result agrees on each field of the result key that merge compares (``model/key.py``); so do the
    shards' labels where they have that field (the seed and the kit: an empty shard has only its label)."""
    for name, what in shard_fields():
        used = {_shown(_key_field(r, name)) for r in results if _key_field(r, name) is not _UNRECORDED}
        used |= {_shown(getattr(label, name)) for label in labels if label is not None and hasattr(label, name)}
        if len(used) > 1:
            raise UsageError(f"the shards were graded with different {what} ({', '.join(sorted(used))}): "
                             f"their results cannot be combined; regrade every shard with the same options and kit")


#: An option of a result that recorded none (one the grader failed on): it says nothing about the options.
_UNRECORDED = object()


def _key_field(result: StudentResult, name: str) -> Any:
    key = result.key
    if hasattr(key, name):
        return getattr(key, name)
    return _UNRECORDED if key.options is None else getattr(key.options, name)


def _shown(value: Any) -> str:
    return value if isinstance(value, str) else json.dumps(value, sort_keys=True)
