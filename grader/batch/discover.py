"""Discovery and naming: the student folders of a class, and the names reports and output folders show."""
from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass
from pathlib import Path

from ..errors import UsageError
from ..layout import SKIPPED_FOLDERS, closest_notebook, course_name, printable
from .shards import SHARD_FILE

__all__ = ["Submission", "discover", "one_student", "student_name", "OUTPUT_FILES", "MAX_NAME_BYTES"]


@dataclass(frozen=True)
class Submission:
    """One student's folder; ``only`` names the notebooks to grade when not all of the course's; ``notes``
    say what was done to the folder before grading (a zip unpacked: ``batch/unpack.py``)."""

    student: str
    folder: Path
    only: tuple[str, ...] | None = None
    notes: tuple[str, ...] = ()


#: The output folder's own files, beside the students' folders.
OUTPUT_FILES = ("gradebook.csv", "class_report.md", "class_report.html", SHARD_FILE)


#: The longest student name (in UTF-8 bytes) the output folder is named by: a file name may have 255.
MAX_NAME_BYTES = 120


def student_name(folder: str) -> str:
    """The student a folder holds, as reports show it (:func:`~grader.layout.printable`) and as the output
    folder names its files: a folder named like one of :data:`OUTPUT_FILES` (in any case, for file systems
    that ignore it) is shown quoted, so that its results never take the place of the gradebook; a name
    longer than :data:`MAX_NAME_BYTES` (a repr of control characters is four times the name) is cut, with
    a hash of the whole name to keep it apart from others."""
    shown = printable(folder)
    if shown.casefold() in {name.casefold() for name in OUTPUT_FILES}:
        shown = repr(shown)
    return _name_with_hash(shown, folder) if len(shown.encode()) > MAX_NAME_BYTES else shown


def _name_with_hash(shown: str, folder: str) -> str:
    """``shown`` cut to fit :data:`MAX_NAME_BYTES` with a hash of the folder's whole name after it."""
    digest = hashlib.sha256(os.fsencode(folder)).hexdigest()[:12]
    return shown.encode()[:MAX_NAME_BYTES - 16].decode(errors="ignore") + f"...{digest}"


def one_student(folder: Path, name: str) -> Submission:
    """``folder`` as one student's submission named ``name`` (shown as :func:`student_name` shows it), however
    its notebooks are nested: how ``discover`` takes a folder holding notebooks, and how ``gradescope-run``
    takes Gradescope's upload (whose student comes from its metadata, not from the folder's name)."""
    return Submission(student_name(name), folder)


def discover(path: Path, notebooks: tuple[str, ...], *, exclude: tuple[Path, ...] = ()) -> list[Submission]:
    """Submissions under ``path``: a folder of student folders, one student folder, or one notebook
    (one of the course's ``notebooks``). Folders in ``exclude`` (the output folder, when it lies
    inside), hidden folders (staging) and folders holding grading results are never students.

    ``path`` is the instructor's and may be a link; below it nothing is resolved: a student "folder" that
    is a symbolic link stays one (and is refused when graded). A student is named by the folder's name as
    reports can show it (:func:`~grader.layout.printable`: a name that is not UTF-8 by the repr of its bytes).
    """
    if not path.exists():
        raise UsageError(f"{path} does not exist. Give a folder of student folders "
                         f"(SUBMISSIONS/<student>/<notebook>.ipynb), one student folder, or one notebook.")
    if path.is_file():
        name = course_name(path.name, notebooks)
        if name is None:
            raise UsageError(f"{printable(path.name)} is not one of the course notebooks "
                             f"({', '.join(n + '.ipynb' for n in notebooks)}); "
                             f"did you mean {closest_notebook(path.name, notebooks)}?")
        folder = path.resolve().parent
        return [Submission(student_name(folder.name), folder, (name,))]
    root = path.resolve()
    if any(p.suffix.lower() == ".ipynb" and p.is_file() for p in root.iterdir()):  # a folder so named is a student
        return [one_student(root, root.name)]
    skip = {os.path.realpath(p) for p in exclude}
    students = sorted(p for p in root.iterdir() if (p.is_symlink() or p.is_dir()) and not p.name.startswith(".")
                      and p.name not in SKIPPED_FOLDERS and os.path.realpath(p) not in skip
                      and not (p / "gradebook.csv").is_file())
    if not students:
        raise UsageError(f"no submissions found in {path}: expected {path}/<student>/<notebook>.ipynb")
    found: dict[str, Path] = {}
    for p in students:
        shown = student_name(p.name)
        if shown in found:  # another folder is shown alike ('a\nb' and the repr typed out): keep them apart
            shown = _name_with_hash(shown, p.name)
        if shown in found:  # a folder named like another's name with its hash: made to collide
            raise UsageError(f"{path} holds two student folders shown as {shown} ({os.fsencode(found[shown].name)!r} "
                             f"and {os.fsencode(p.name)!r}); rename one of them")
        found[shown] = p
    return [Submission(student, folder) for student, folder in found.items()]
