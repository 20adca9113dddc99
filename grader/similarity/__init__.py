"""``kinegrade similarity``: pairs of students whose code of one graded function is alike beyond chance.

``fingerprints`` normalises a function's code and fingerprints it, ``compare`` finds the pairs (and the
matches with public solutions), ``report`` writes similarity.csv and similarity.html. Only the CLI
imports this package.
"""
from __future__ import annotations

__all__ = ["DEFAULT_THRESHOLD"]

#: The score at or above which a pair is reported (docs/similarity.md says how it was chosen); here, with
#: no imports, so that the command line can show it without loading the package.
DEFAULT_THRESHOLD = 0.6
