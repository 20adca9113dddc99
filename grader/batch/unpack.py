"""A zip left packed in a student's folder: graded as if its contents had been uploaded beside it.

When a course notebook is not in a student's folder and the folder holds a ``.zip``, the student is graded
from a staged copy of the folder (in a scratch folder, never in the instructor's submissions) with each zip
unpacked into a folder named after it, within the limits a kernel's copy of a submission has
(``layout.MAX_SUBMISSION_FILES`` and ``MAX_SUBMISSION_BYTES``) and by the same code as ``collect``
(:mod:`grader.archive`: no link, no path out of the folder, no member larger than it says). The notes
say what was unpacked and what was left out; a zip that cannot be read is named in them.
"""
from __future__ import annotations

import contextlib
import os
import shutil
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

from ..archive import ArchiveLimits, Budget, unpack
from ..layout import (
    MAX_SUBMISSION_BYTES,
    MAX_SUBMISSION_FILES,
    SKIPPED_FOLDERS,
    find_notebook,
    open_regular,
    printable,
    walk,
)
from ..scratch import scratch_folder
from .discover import Submission

__all__ = ["staged", "ZIP_LIMITS", "MAX_NOTES"]

#: What the zips of one submission may hold together.
ZIP_LIMITS = ArchiveLimits(MAX_SUBMISSION_BYTES, MAX_SUBMISSION_BYTES, MAX_SUBMISSION_FILES)
#: Members left out of a zip are named up to this many; the rest are counted.
MAX_NOTES = 5


def _zips(folder: Path) -> list[str]:
    """The regular files named ``*.zip`` below ``folder`` (relative paths), as the grader walks it."""
    return [e.relative for e in walk(folder, skip=SKIPPED_FOLDERS) if e.kind == "file" and e.relative.lower().endswith(".zip")]


def _copy(folder: Path, view: Path) -> None:
    """``folder``'s files and links (links as links, never followed) into ``view``, within the limits of a
    kernel's copy; what is past them, and special files (FIFOs, devices), are not copied, as a kernel would
    not get them either (the notes on them are not repeated for a staged folder)."""
    total = files = 0
    for entry in walk(folder):
        target = view / entry.relative
        if entry.kind == "folder":
            target.mkdir()
        elif entry.kind == "link":
            target.symlink_to((folder / entry.relative).readlink())
        elif entry.kind == "file" and total + entry.size <= MAX_SUBMISSION_BYTES and files < MAX_SUBMISSION_FILES:
            with contextlib.suppress(OSError), open_regular(folder / entry.relative) as src, target.open("xb") as dst:
                shutil.copyfileobj(src, dst)
            total, files = total + entry.size, files + 1


def _free_name(view: Path, relative: str) -> Path:
    """Where a zip is unpacked: beside it, in a folder named after it ("work.zip" -> "work/"), or
    "work (unpacked)/" when that name is taken."""
    stem = view / relative[:-4]
    return stem if not os.path.lexists(stem) else stem.with_name(f"{stem.name} (unpacked)")


def _unpack_notes(shown: str, into: str, written: int, left_out: list[tuple[str, str]]) -> list[str]:
    notes = [f"{shown} was unpacked into {into}/ ({written} files) and graded from there; upload the notebooks "
             f"themselves rather than a zip"]
    for name, reason in left_out[:MAX_NOTES]:
        notes.append(f"{shown}: {printable(name)} was left out: {reason}")
    if len(left_out) > MAX_NOTES:
        notes.append(f"{shown}: {len(left_out) - MAX_NOTES} more files were left out")
    return notes


@contextlib.contextmanager
def staged(sub: Submission, notebooks: tuple[str, ...]) -> Iterator[Submission]:
    """``sub`` itself, or, when one of ``notebooks`` is missing from its folder and the folder holds a zip,
    ``sub`` with its folder replaced by a staged copy with the zips unpacked and notes on what was done.
    The copy is removed when the block ends. A link (refused when graded) is never staged."""
    folder = sub.folder
    if folder.is_symlink() or not folder.is_dir():
        yield sub
        return
    zips = _zips(folder)
    if not zips or all(find_notebook(folder, name, notebooks)[0] is not None for name in notebooks):
        yield sub
        return
    with scratch_folder() as tmp:
        view = tmp / "submission"
        view.mkdir()
        _copy(folder, view)
        budget = Budget(ZIP_LIMITS)
        notes: list[str] = []
        for relative in zips:
            shown, into = printable(relative), _free_name(view, relative)
            try:
                done = unpack(folder / relative, into, budget, skip=SKIPPED_FOLDERS)
            except ValueError as exc:
                notes.append(f"{shown} was not unpacked: {exc}; upload the notebooks themselves")
                continue
            notes += _unpack_notes(shown, printable(into.relative_to(view).as_posix()), len(done.written), done.left_out)
        yield replace(sub, folder=view, notes=sub.notes + tuple(notes))
