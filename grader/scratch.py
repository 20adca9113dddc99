"""The grader's temporary folders: made with its own prefix, removed however they were left.

Each kernel's folders live in one temporary folder named ``kinegrade-<pid>-...`` after the process
that made it. It is removed in a ``finally`` when the notebook is done; a process that died before
that (a killed worker) leaves it behind, and the next batch's :func:`sweep` removes every such folder
whose owner is gone. Removal never recurses and never follows a link, so a folder a kernel nested a
hundred thousand deep, or one it made unreadable, goes too.
"""
from __future__ import annotations

import contextlib
import os
import re
import stat
import tempfile
from collections.abc import Iterator
from pathlib import Path

__all__ = ["PREFIX", "scratch_folder", "remove_tree", "sweep", "owned_folders", "owner_alive"]

PREFIX = "kinegrade-"
_OWNED = re.compile(rf"^{PREFIX}(\d+)-")


@contextlib.contextmanager
def scratch_folder() -> Iterator[Path]:
    """A new temporary folder of this process, removed when the block ends, whatever ends it."""
    folder = Path(tempfile.mkdtemp(prefix=f"{PREFIX}{os.getpid()}-"))
    try:
        yield folder
    finally:
        remove_tree(folder)


def remove_tree(root: Path) -> None:
    """Remove ``root`` and everything below it, however deep, without recursion or following links.

    Each folder's subfolders are first moved up to ``root`` itself, so that no path ever gets longer
    than two names below it and no stack grows with the depth; folders without write or search
    permission are given it first (a kernel may have taken it away). What cannot be removed stays.
    """
    try:
        if stat.S_ISLNK(root.lstat().st_mode) or not root.is_dir():
            root.unlink()
            return
    except OSError:
        return
    pending, moved = [root], 0
    while pending:
        folder = pending.pop()
        with contextlib.suppress(OSError):
            folder.chmod(0o700)
        try:
            with os.scandir(folder) as listing:
                entries = list(listing)
        except OSError:
            continue
        for entry in entries:
            with contextlib.suppress(OSError):
                if not entry.is_dir(follow_symlinks=False):
                    Path(entry.path).unlink()
                elif folder == root:
                    pending.append(Path(entry.path))
                else:  # up beside the others: its own subfolders are then two names below root, not deeper
                    moved += 1
                    Path(entry.path).rename(root / f".moved-{moved}")
                    pending.append(root / f".moved-{moved}")
        if folder != root:
            with contextlib.suppress(OSError):
                folder.rmdir()
    with contextlib.suppress(OSError):
        root.rmdir()


def owner_alive(pid: int, folder: Path) -> bool:
    """Whether the process that made ``folder`` still runs: a process with its pid that started before
    the folder last changed (a pid reused by a newer process is not its owner)."""
    import psutil  # here: the command line imports this module to build its parser (--help needs no psutil)

    try:
        return psutil.Process(pid).create_time() <= folder.stat().st_mtime + 1
    except (psutil.Error, OSError):
        return False


def owned_folders(where: Path | None = None) -> list[tuple[Path, int]]:
    """The grader's temporary folders in ``where`` (the system's temporary folder), with their owner's pid:
    only folders of this user. Another user may make a folder of that name in a shared ``/tmp``, and swap
    what is in it for links while a root grader removes it."""
    where = Path(where or tempfile.gettempdir())
    uid = os.geteuid() if hasattr(os, "geteuid") else None
    found = []
    with contextlib.suppress(OSError), os.scandir(where) as listing:
        for entry in listing:
            match = _OWNED.match(entry.name)
            with contextlib.suppress(OSError):
                if match and entry.is_dir(follow_symlinks=False) and (
                        uid is None or entry.stat(follow_symlinks=False).st_uid == uid):
                    found.append((Path(entry.path), int(match.group(1))))
    return sorted(found)


def sweep(where: Path | None = None) -> list[Path]:
    """Remove the grader's temporary folders whose owner process is gone; returns what was removed."""
    removed = []
    for folder, pid in owned_folders(where):
        if not owner_alive(pid, folder):
            remove_tree(folder)
            removed.append(folder)
    return removed
