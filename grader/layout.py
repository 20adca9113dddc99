"""Where the kit's folders are: one explicit value passed around, never a global."""
from __future__ import annotations

import difflib
import os
import re
from dataclasses import dataclass
from pathlib import Path

__all__ = ["Layout", "course_name", "closest_notebook", "find_notebook", "stray_notebooks", "SKIPPED_FOLDERS"]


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


#: A browser's or file manager's copy suffix: "name (1)", "name-1", "name copy", "name - Copy".
_COPY_SUFFIX = re.compile(r"(\s*\(\d+\)|-\d+|\s*-?\s*copy(\s*\d+)?)+$", re.IGNORECASE)
#: Folders never searched for notebooks: archive junk, checkpoints, caches.
SKIPPED_FOLDERS = ("__MACOSX", ".ipynb_checkpoints", "__pycache__")
_MAX_DEPTH = 4


def course_name(filename: str, notebooks: tuple[str, ...]) -> str | None:
    """The course notebook a file name stands for: the exact name, or the same name in another case
    and/or with a copy suffix ("02_quaternions (1).ipynb", "03_Forward_Kinematics.ipynb"); else None."""
    stem, dot, suffix = filename.rpartition(".")
    if not dot or suffix.lower() != "ipynb":
        return None
    if stem in notebooks:
        return stem
    bare = _COPY_SUFFIX.sub("", stem).strip().lower()
    return next((n for n in notebooks if n.lower() == bare), None)


def closest_notebook(filename: str, notebooks: tuple[str, ...]) -> str:
    """The course notebook whose name is nearest to ``filename`` (for "did you mean")."""
    stem = _COPY_SUFFIX.sub("", filename.rpartition(".")[0] or filename).lower()
    scored = [(difflib.SequenceMatcher(None, stem, n.lower()).ratio()
               + (0.5 if n.lower().split("_", 1)[-1] in stem or stem in n.lower() else 0.0), n) for n in notebooks]
    return max(scored)[1] + ".ipynb"


def _candidates(folder: Path) -> list[Path]:
    """Notebook files below ``folder`` (not following symbolic links to folders), shallowest first."""
    found = []
    for here, dirs, files in os.walk(folder, followlinks=False):
        depth = len(Path(here).relative_to(folder).parts)
        dirs[:] = sorted(d for d in dirs if not d.startswith(".") and d not in SKIPPED_FOLDERS
                         and depth < _MAX_DEPTH)
        found += [Path(here) / f for f in sorted(files) if f.lower().endswith(".ipynb")]
    return sorted(found, key=lambda p: (len(p.relative_to(folder).parts), str(p)))


def find_notebook(folder: Path, notebook: str, notebooks: tuple[str, ...]) -> tuple[Path | None, str]:
    """Where ``notebook`` is in a student's folder, and a note when it is not at ``folder/<notebook>.ipynb``:
    under another spelling of its name, or in a nested folder (the usual zip). None when it is not there."""
    exact = folder / f"{notebook}.ipynb"
    if exact.is_file() or exact.is_symlink():
        return exact, ""
    for path in _candidates(folder):
        if course_name(path.name, notebooks) == notebook:
            rel = path.relative_to(folder).as_posix()
            if rel == path.name:
                return path, f"{path.name} was graded as {notebook}.ipynb (rename it to {notebook}.ipynb)"
            return path, f"{rel} was found in a subfolder and graded as {notebook}.ipynb"
    return None, ""


def stray_notebooks(folder: Path, used: set[Path], notebooks: tuple[str, ...]) -> list[str]:
    """Notes on the notebook files in ``folder`` that were not graded, each naming the closest course notebook."""
    notes = []
    for path in _candidates(folder):
        if path in used or course_name(path.name, notebooks) is not None:
            continue
        rel = path.relative_to(folder).as_posix()
        notes.append(f"{rel} is not part of the course and was not graded (did you mean "
                     f"{closest_notebook(path.name, notebooks)}? The course notebooks are "
                     f"{', '.join(n + '.ipynb' for n in notebooks)})")
    return notes
