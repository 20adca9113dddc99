"""What one kernel gets: its folders, the uid it runs as, its rlimits, and the boot script's configuration.

``prepare_kernel`` makes the folders of one kernel (a private copy of the submission with the
course's data, and a connection folder), chooses its uid and limits, and returns the
:class:`KernelLaunch` that ``sandbox.py`` turns into a command and ``execute.py`` runs. The kernel's
log lives beside those folders, where the kernel cannot reach it, and is read back only through
:func:`read_log_tail` (never following a link, never blocking, a bounded tail).
:class:`KernelConfig` is the one configuration object of the boot script (``kernel_boot.py``,
which cannot import this package): its JSON form is the schema documented there, and a test
keeps the two in agreement.
"""
from __future__ import annotations

import errno
import functools
import hashlib
import json
import os
import shutil
import stat
import tempfile
from collections.abc import Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from ..layout import MAX_SUBMISSION_BYTES, open_regular, packed_code, submission_files
from ..rubric import NotebookRubric
from ..scratch import remove_tree
from .cgroup import KernelCgroup
from .policy import import_policy

if TYPE_CHECKING:
    from .sandbox import Sandbox

__all__ = ["KernelConfig", "KernelLaunch", "WorkspaceNote", "prepare_workspace", "copy_workspace", "workspace_digest",
           "prepare_kernel", "kernel_rlimits", "read_log_tail", "lease_uid", "UID_RANGE"]

#: The uids kernels run as when the grader is root: one per grader process, reserved by a lock file.
UID_RANGE = range(60000, 65000)
#: Where the kernel finds the submission's copy under bubblewrap (read-only; the boot script copies it).
WORKSPACE_INSIDE = "/kinegrade/submission"


@dataclass(frozen=True)
class KernelConfig:
    """The boot script's configuration (see ``kernel_boot.CONFIG_KEYS`` for the meaning of each field)."""

    #: rlimits by the boot script's names: memory_bytes, cpu_seconds, processes, file_bytes, open_files.
    limits: dict[str, int] = field(default_factory=dict)
    #: The uid to drop to when the kernel starts as root; None keeps the uid.
    uid: int | None = None
    #: Modules (and their submodules) the in-kernel import block refuses.
    forbidden: tuple[str, ...] = ()
    #: Top-level modules it lets through besides the standard library (see ``policy.ImportPolicy``).
    allowed: tuple[str, ...] = ()
    #: True inside bubblewrap's PID namespace, where the parent-process watchdog must go.
    pid_namespace: bool = False
    #: The folder the boot script copies into the kernel's (tmpfs) working folder; None: it runs in place.
    workspace: str | None = None
    #: Dotted names inside allowed modules the boot script replaces, when their module loads, by a refusal.
    forbidden_names: tuple[str, ...] = ()

    def to_json(self) -> str:
        data = asdict(self)
        data["forbidden"], data["allowed"] = list(self.forbidden), sorted(self.allowed)
        data["forbidden_names"] = list(self.forbidden_names)
        return json.dumps(data, sort_keys=True)


@dataclass(frozen=True)
class KernelLaunch:
    """What one kernel needs: its working folder, its connection folder and its boot configuration."""

    workdir: Path
    conn_dir: Path
    config: KernelConfig = field(default_factory=KernelConfig)
    #: The size of each of the kernel's tmpfs folders under bubblewrap (its /tmp, its working folder).
    disk_bytes: int = 256 * 2**20
    #: The memory cgroup the kernel's whole process tree runs in (None: its rlimits alone bound it).
    cgroup: KernelCgroup | None = None
    #: The :func:`workspace_digest` of the submission files copied into ``workdir`` (empty: not recorded).
    contents: str = ""

    @property
    def log_path(self) -> Path:
        """The kernel's stdout and stderr: beside its folders, never inside what the kernel can write."""
        return self.conn_dir.parent / "kernel.log"

    @property
    def home(self) -> Path:
        """The kernel's home folder without bubblewrap (its IPython and matplotlib settings): empty, beside its
        folders. (Under bubblewrap it is the sandbox's own /tmp.)"""
        return self.conn_dir.parent / "home"

    @property
    def connection_file(self) -> Path:
        """The kernel's connection file, written by the grader (under bubblewrap the kernel sees it
        read-only in a tmpfs of its own, where it makes its sockets; else its sockets are made beside it)."""
        return self.conn_dir / "kernel.json"


@dataclass(frozen=True)
class WorkspaceNote:
    """Something left out while copying a submission folder (a symlink, a huge file)."""

    path: str
    reason: str


def _workspace_files(source: Path) -> Iterator[tuple[str, bytes | None, str]]:
    """What a kernel gets of the submission folder ``source``, in a fixed order: (shown name, content, reason)
    per file; content None for what is left out, with the reason. See :func:`prepare_workspace`."""
    kept, left_out = submission_files(source)
    for entry, reason in left_out:
        yield entry.shown, None, reason
    for entry in kept:
        try:
            with open_regular(source / entry.relative) as f:
                content = f.read(MAX_SUBMISSION_BYTES + 1)  # what submission_files kept is within it
        except OSError as exc:
            yield entry.shown, None, f"cannot be read ({exc.strerror or exc}); not copied"
            continue
        packed = packed_code(content, entry.relative)
        if packed:
            yield entry.shown, None, f"{packed}; not copied: a submission holds source code"
        else:
            yield entry.relative, content, ""


def _digest_of(files: Iterator[tuple[str, bytes | None, str]], seen: list[tuple[str, bytes | None, str]]) -> str:
    digest = hashlib.sha256()
    for name, content, reason in files:
        seen.append((name, content, reason))
        digest.update(os.fsencode(name) + b"\x00" + reason.encode() + b"\x00")
        if content is not None:
            digest.update(len(content).to_bytes(8, "big") + content)
    return digest.hexdigest()


def workspace_digest(source: Path) -> str:
    """sha256 of what :func:`prepare_workspace` would copy of ``source`` now (names, bytes, what it leaves
    out): a kernel whose workspace was copied with another digest has files other than the submission's."""
    return _digest_of(_workspace_files(source), [])


def prepare_workspace(source: Path, data: Path, target: Path) -> list[WorkspaceNote]:
    """Copy the regular files of a submission folder into ``target``, then the course's ``data/``; returns
    notes on what was left out.

    What is copied is :func:`~grader.layout.submission_files`: no link is followed or copied, no FIFO or
    device opened, nothing deeper or larger than its limits, so nothing outside the submission gets in;
    and of those, no compiled code, bytecode or archive (:func:`~grader.layout.packed_code`).
    """
    return copy_workspace(source, data, target)[0]


def copy_workspace(source: Path, data: Path, target: Path) -> tuple[list[WorkspaceNote], str]:
    """:func:`prepare_workspace`, and the :func:`workspace_digest` of what it copied (each file read once:
    the digest is of the very bytes copied)."""
    files: list[tuple[str, bytes | None, str]] = []
    digest = _digest_of(_workspace_files(source), files)
    notes = [WorkspaceNote(name, reason) for name, content, reason in files if content is None]
    target.mkdir(parents=True, exist_ok=True)
    for name, content, _ in files:
        if content is None:
            continue
        destination = target / name
        try:
            destination.parent.mkdir(parents=True, exist_ok=True)
            with destination.open("xb") as out:
                out.write(content)
        except OSError as exc:
            notes.append(WorkspaceNote(name, f"cannot be written ({exc.strerror or exc}); not copied"))
    if data.is_dir():
        remove_tree(target / "data")  # the course's data takes its place, whatever the student put there
        shutil.copytree(data, target / "data", symlinks=False)
    return notes, digest


def read_log_tail(path: Path, limit: int = 1500) -> str:
    """The last ``limit`` bytes of the kernel's log, decoded; empty when it is not a regular file.

    Opened with ``O_NOFOLLOW | O_NONBLOCK`` and checked with ``fstat``: a symlink (to ``/dev/zero``, to a
    host file) or a FIFO in its place gives nothing, at once, instead of a hang, a flood or a leak.
    """
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except OSError:
        return ""
    with os.fdopen(fd, "rb") as log:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            return ""
        log.seek(max(0, info.st_size - limit))
        return log.read(limit).decode(errors="replace")


def _tasks_alive(uid: int) -> bool:
    return _tasks_of(uid) > 0


def _has_account(uid: int) -> bool:
    """Whether ``uid`` is a user of this machine (a service's: its files must not become a kernel's)."""
    import pwd  # POSIX only, as is lease_uid

    try:
        pwd.getpwuid(uid)
    except KeyError:
        return False
    return True


def lease_uid(lock_dir: Path, start: int) -> tuple[int, int]:
    """A uid of :data:`UID_RANGE` that no other kernel uses: ``(uid, fd)``, the uid reserved for as long
    as ``fd`` (an ``flock`` on ``lock_dir/<uid>.lock``) stays open. Tried from ``start`` on; a uid with
    live processes (a leftover of a killed run) or an account of this machine is skipped."""
    import fcntl  # POSIX only, as is a root grader with uids to hand out

    lock_dir.mkdir(mode=0o700, exist_ok=True)
    info = os.lstat(lock_dir)
    if not stat.S_ISDIR(info.st_mode) or info.st_uid != os.geteuid() or info.st_mode & 0o022:
        raise OSError(errno.EPERM, f"{lock_dir} is not a private folder of this user; remove it")
    count = len(UID_RANGE)
    for step in range(count):
        uid = UID_RANGE[(start + step) % count]
        fd = os.open(lock_dir / f"{uid}.lock", os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, 0o600)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            continue
        if _tasks_alive(uid) or _has_account(uid):
            os.close(fd)
            continue
        return uid, fd
    raise OSError(errno.EAGAIN, f"all {count} kernel uids are in use")


#: Where root graders reserve kernel uids: a folder only root may write (in a shared /tmp, another user
#: could make the lock folder first and stop all grading); else the temporary folder.
_UID_LOCKS = Path("/run/kinegrade-uids")


@functools.cache
def _worker_uid(pid: int, slot: int) -> int:
    """This process's kernel uid of ``slot``. A grader process runs at most two kernels at a time (the
    notebook's, and the next one's started ahead: slot 0 and 1, never the same), so it keeps one uid per
    slot for its life (the locks go with the process): no two of its kernels share a uid, whose process
    limit (RLIMIT_NPROC) counts every task of the uid. Keyed by pid, so a forked worker takes its own."""
    usable = _UID_LOCKS.parent.is_dir() and os.access(_UID_LOCKS.parent, os.W_OK)
    return lease_uid(_UID_LOCKS if usable else Path(tempfile.gettempdir()) / "kinegrade-uids", pid + slot)[0]


def _kernel_uid(sandbox: Sandbox, slot: int) -> int | None:
    """As root under bubblewrap, kernels run as an unprivileged uid of their own (one per worker and slot)."""
    if sandbox.kind == "bubblewrap" and hasattr(os, "geteuid") and os.geteuid() == 0:
        return _worker_uid(os.getpid(), slot)
    return None


def _tasks_of(uid: int) -> int:
    """Threads and processes whose real uid is ``uid``: what RLIMIT_NPROC counts."""
    count = 0
    for status in Path("/proc").glob("[0-9]*/status"):
        try:
            fields = dict(line.split(":", 1) for line in status.read_text().splitlines() if ":" in line)
        except OSError:
            continue
        if int(fields.get("Uid", "-1").split()[0]) == uid:
            count += int(fields.get("Threads", "1"))
    return count


def kernel_rlimits(rubric: NotebookRubric, uid: int | None) -> dict[str, int]:
    """The kernel's rlimits. RLIMIT_NPROC counts every task of the kernel's real uid, so a kernel that
    keeps the grader's uid gets the budget on top of what that user already runs."""
    limits = rubric.limits.rlimits()
    if uid is None and hasattr(os, "geteuid") and os.geteuid() != 0:  # no rlimits on Windows at all
        limits["processes"] += _tasks_of(os.getuid())
    return limits


def prepare_kernel(sandbox: Sandbox, rubric: NotebookRubric, submission: Path, data: Path,
                   root: Path, cgroup: KernelCgroup | None = None, slot: int = 0) -> tuple[KernelLaunch, list[str]]:
    """The folders of one kernel under ``root``: a private copy of ``submission`` with the course ``data``
    and a connection folder (the connection file's; under bubblewrap the kernel's sockets are not there);
    returns the launch (in ``cgroup``, when given) and notes on what was left out. ``slot`` (0 or 1): which of
    the process's two kernel uids it runs as; two kernels alive at once take different slots."""
    work, conn = root / "work", root / "conn"
    conn.mkdir(parents=True)
    (root / "home").mkdir()
    copied, contents = copy_workspace(submission, data, work)
    notes = [f"{n.path}: {n.reason}" for n in copied]
    uid = _kernel_uid(sandbox, slot)
    boxed = sandbox.kind == "bubblewrap"
    policy = import_policy(sandbox.env, rubric.forbidden_imports, submission, rubric.forbidden_names)
    config = KernelConfig(kernel_rlimits(rubric, uid), uid, policy.forbidden, tuple(policy.allowed), boxed,
                          WORKSPACE_INSIDE if boxed else None, policy.names)
    return KernelLaunch(work, conn, config, rubric.limits.disk_mb * 2**20, cgroup, contents), notes
