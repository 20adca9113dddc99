"""Where the kit's folders are: one explicit value passed around, never a global."""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

__all__ = ["Layout"]


@dataclass(frozen=True)
class Layout:
    """The kit's folders below one root (the repository checkout)."""

    root: Path
    #: The course data folder, when it is not ``assignments/data`` (a student's copy keeps it beside
    #: the notebooks).
    data_dir: Path | None = None

    @classmethod
    def discover(cls, root: str | os.PathLike | None = None) -> Layout:
        """The layout at ``root``, else ``$KINEGRADE_ROOT``, else the checkout holding this package."""
        chosen = root or os.environ.get("KINEGRADE_ROOT") or Path(__file__).resolve().parent.parent
        return cls(Path(chosen).resolve())

    @property
    def solutions(self) -> Path:
        return self.root / "solutions"

    @property
    def assignments(self) -> Path:
        return self.root / "assignments"

    @property
    def data(self) -> Path:
        return self.data_dir or self.assignments / "data"

    @property
    def examples(self) -> Path:
        return self.root / "examples" / "submissions"

    def solution(self, notebook: str) -> Path:
        return self.solutions / f"{notebook}.ipynb"

    def assignment(self, notebook: str) -> Path:
        return self.assignments / f"{notebook}.ipynb"
