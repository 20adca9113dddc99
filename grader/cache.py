"""What makes a kept result current: a hash of the submission, a fingerprint of the grader and a hash of
each master's code.

A rerun keeps a student's result when these are unchanged and the seed's fingerprint is the same
(``batch/run.py``, with the grading options: ``model/key.py``); anything that can change a grade must
therefore be in one of them, and nothing that cannot (a master's Markdown) should be.
"""
from __future__ import annotations

import hashlib
import os
from collections.abc import Callable
from pathlib import Path

from . import __version__
from .course.registry import Course
from .errors import KinegradeError
from .layout import Layout, find_notebook, open_regular, submission_files
from .notebooks import code_cells, read_notebook

__all__ = ["submission_hash", "grader_fingerprint", "master_code_hash", "seed_fingerprint"]


def _update_with_file(update: Callable[[bytes], object], path: Path) -> None:
    """Feed the bytes of the regular file ``path`` to ``update`` (a hash's), or that it cannot be read."""
    try:
        with open_regular(path) as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                update(block)
    except OSError:
        update(b"unreadable")


def submission_hash(folder: Path, notebooks: tuple[str, ...]) -> str:
    """sha256 over what decides the submission's grade: each notebook where :func:`find_notebook` finds it
    (a missing one counts as missing; where it was found counts too), and every file a kernel gets from the
    folders those notebooks run in (:func:`submission_files`: helper modules, data files), by name, size and
    bytes, with the names of what was left out. Bounded like the copy itself; no link is followed."""
    digest = hashlib.sha256()
    folders = []
    for name in notebooks:
        path, _ = find_notebook(folder, name, notebooks)
        digest.update(name.encode() + b"\x00")
        if path is None:
            digest.update(b"missing")
            continue
        digest.update(os.fsencode(path.relative_to(folder).as_posix()) + b"\x00")
        if path.is_symlink():  # the loader reads a link that stays in the submission, however deep: so do we
            digest.update(b"link:" + os.fsencode(str(path.readlink())))
            try:
                target = path.resolve(strict=True)
            except (OSError, RuntimeError):  # a loop (RuntimeError before Python 3.13) or a missing target
                digest.update(b"unresolvable")
            else:
                if target.is_relative_to(folder.resolve()):
                    _update_with_file(digest.update, target)
        if path.parent not in folders:
            folders.append(path.parent)
    for where in folders:
        digest.update(b"\x00folder:" + os.fsencode(where.relative_to(folder).as_posix()) + b"\x00")
        kept, left_out = submission_files(where)
        for entry in kept:
            digest.update(b"file:" + os.fsencode(entry.relative) + b"\x00" + str(entry.size).encode() + b"\x00")
            _update_with_file(digest.update, where / entry.relative)
        for entry, reason in left_out:
            digest.update(b"left out:" + os.fsencode(entry.relative) + b"\x00" + reason.encode() + b"\x00")
    return digest.hexdigest()


def grader_fingerprint(layout: Layout, course: Course) -> str:
    """The kit's version plus a hash of everything that decides a grade besides the masters
    (:func:`master_code_hash`): the kit's code, rubrics, course modules, data."""
    digest = hashlib.sha256()
    package = Path(__file__).parent
    # The whole package, subpackages included, named by relative path so that a moved module counts.
    named = [(p.relative_to(package).as_posix(), p) for p in sorted(package.rglob("*.py"))]
    named += course.files
    # every data file at any depth (robots, public checks, the BVH clips in data/bvh/)
    named += [(f"data/{p.relative_to(layout.data).as_posix()}", p) for p in sorted(layout.data.rglob("*"))]
    for name, path in named:
        if path.is_file():
            digest.update(name.encode() + b"\x00" + path.read_bytes())
    return f"{__version__}+{digest.hexdigest()[:12]}"


def master_code_hash(path: Path) -> str:
    """A short hash of the source of the master ``path``'s code cells, in order: all the references are made
    of (``judge/references.py``). Its Markdown cells, outputs and metadata are left out: editing the prose
    regrades nobody. A master that cannot be read hashes as such (grading then fails and says why)."""
    digest = hashlib.sha256()
    try:
        cells = code_cells(read_notebook(path))
    except KinegradeError:
        return "unreadable"
    for _, source in cells:
        digest.update(source.encode("utf-8", "surrogatepass") + b"\x00cell\x00")
    return digest.hexdigest()[:12]


def seed_fingerprint(seed: str, default: str) -> str:
    """What result files say about the seed: a fingerprint, never the secret itself."""
    if seed == default:
        return "default (hidden cases are predictable from the kit's source)"
    return "sha256:" + hashlib.sha256(seed.encode()).hexdigest()[:12]
