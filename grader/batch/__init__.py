"""A class of submissions: discover student folders (``discover``), grade them (``run``), split a class into
shards and merge their outputs (``shards``)."""
from __future__ import annotations

from .discover import Submission, discover, one_student, student_name
from .run import BatchOutcome, grade_batch, stale_reason
from .shards import SHARD_FILE, ShardLabel, merge, parse_shard, shard_of

__all__ = ["Submission", "BatchOutcome", "discover", "one_student", "student_name", "grade_batch", "stale_reason", "shard_of",
           "parse_shard", "merge", "ShardLabel", "SHARD_FILE"]
