"""Zip archives someone else made (an LMS bulk download, a zip inside a student's submission), read within
limits: never more members, nor more bytes per member or in all, than a :class:`Budget` allows (however
much a member's header claims: reading stops one byte past the limit); never a link, an encrypted member,
or a path that leaves the folder it is unpacked into (absolute, ``..``, a drive letter, a backslash).
"""
from __future__ import annotations

import os
import stat
import zipfile
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath

__all__ = ["ArchiveLimits", "Budget", "member_problem", "safe_path", "read_member", "unpack", "Unpacked"]


@dataclass(frozen=True)
class ArchiveLimits:
    """What one archive (or several, sharing a :class:`Budget`) may hold."""

    member_bytes: int
    total_bytes: int
    members: int


@dataclass
class Budget:
    """What is left of ``limits`` as members are taken."""

    limits: ArchiveLimits
    taken: int = 0
    total: int = 0

    def take(self, info: zipfile.ZipInfo) -> str:
        """"" when ``info`` fits (and it is counted), else why not."""
        if self.taken >= self.limits.members:
            return f"past the limit of {self.limits.members} files"
        if info.file_size > self.limits.member_bytes:
            return f"larger than the limit of {self.limits.member_bytes // 2**20} MB per file"
        if self.total + info.file_size > self.limits.total_bytes:
            return f"over the limit of {self.limits.total_bytes // 2**20} MB in all"
        self.taken += 1
        self.total += info.file_size
        return ""


def member_problem(info: zipfile.ZipInfo) -> str:
    """Why a member is never read ("" when it may be): a link (a zip keeps its mode in the high bits of
    ``external_attr``), anything but a regular file, or an encrypted member."""
    mode = info.external_attr >> 16
    if stat.S_ISLNK(mode):
        return "a symbolic link"
    if mode and stat.S_IFMT(mode) and not stat.S_ISREG(mode) and not stat.S_ISDIR(mode):
        return "a special file"
    if info.flag_bits & 0x1:
        return "encrypted"
    return ""


def safe_path(name: str) -> PurePosixPath | None:
    """A member's name as a relative path that stays inside the folder it is unpacked into; None when it
    would not (absolute, ``..``, a drive letter, a backslash, a NUL) or names no file."""
    if "\\" in name or "\0" in name or name.startswith("/") or (len(name) > 1 and name[1] == ":"):
        return None
    parts = [p for p in PurePosixPath(name).parts if p not in ("", ".")]
    if not parts or ".." in parts:
        return None
    return PurePosixPath(*parts)


def read_member(archive: zipfile.ZipFile, info: zipfile.ZipInfo, limit: int) -> bytes:
    """The member's bytes, at most ``limit`` of them: ValueError when there are more (a header that lies
    about the size), when it is damaged or when it cannot be decompressed."""
    try:
        with archive.open(info) as f:
            data = f.read(limit + 1)
    except (zipfile.BadZipFile, zipfile.LargeZipFile, NotImplementedError, RuntimeError, OSError, EOFError) as exc:
        raise ValueError(f"cannot be read ({exc})") from exc
    if len(data) > limit:
        raise ValueError(f"larger than the limit of {limit // 2**20} MB per file")
    return data


@dataclass
class Unpacked:
    """What :func:`unpack` wrote (relative paths) and what it left out, each with why."""

    written: list[str] = field(default_factory=list)
    left_out: list[tuple[str, str]] = field(default_factory=list)


def unpack(archive_path: Path, dest: Path, budget: Budget, skip: tuple[str, ...] = ()) -> Unpacked:
    """Unpack the zip at ``archive_path`` into the new folder ``dest`` within ``budget``: only regular files,
    at safe paths, files only (a member whose folder is a file already is left out); members below a
    folder named in ``skip`` (archive junk such as ``__MACOSX``) are passed over. ValueError when the
    archive itself cannot be read."""
    try:
        archive = zipfile.ZipFile(archive_path)
    except (OSError, zipfile.BadZipFile, zipfile.LargeZipFile) as exc:
        raise ValueError(f"not a readable zip archive ({exc})") from exc
    done = Unpacked()
    dest.mkdir()
    with archive:
        for info in archive.infolist():
            if info.is_dir():
                continue
            path = safe_path(info.filename)
            if path is not None and any(part in skip for part in path.parts):
                continue
            reason = ("a path outside the archive's folder" if path is None else member_problem(info)
                      or budget.take(info))
            if not reason:
                assert path is not None
                target = dest.joinpath(*path.parts)
                try:
                    data = read_member(archive, info, budget.limits.member_bytes)
                    target.parent.mkdir(parents=True, exist_ok=True)
                    # O_EXCL and no link followed: a second member of the same name does not overwrite the first
                    fd = os.open(target, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0), 0o644)
                    with os.fdopen(fd, "wb") as f:
                        f.write(data)
                except ValueError as exc:
                    reason = str(exc)
                except OSError as exc:
                    reason = f"cannot be written ({exc.strerror or exc})"
                else:
                    done.written.append(path.as_posix())
                    continue
            done.left_out.append((info.filename, reason))
    return done
