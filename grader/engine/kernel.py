"""What one kernel gets: its folders, the uid it runs as, its rlimits, and the boot script's configuration.

``prepare_kernel`` makes the folders of one kernel (a private copy of the submission with the
course's data, and a connection folder), chooses its uid and limits, and returns the
:class:`KernelLaunch` that ``sandbox.py`` turns into a command and ``execute.py`` runs.
:class:`KernelConfig` is the one configuration object of the boot script (``kernel_boot.py``,
which cannot import this package): its JSON form is the schema documented there, and a test
keeps the two in agreement.
"""
from __future__ import annotations

import json
import os
import shutil
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from ..rubric import NotebookRubric

if TYPE_CHECKING:
    from .sandbox import Sandbox

__all__ = ["KernelConfig", "KernelLaunch", "WorkspaceNote", "prepare_workspace", "prepare_kernel", "kernel_rlimits"]


@dataclass(frozen=True)
class KernelConfig:
    """The boot script's configuration (see ``kernel_boot.CONFIG_KEYS`` for the meaning of each field)."""

    #: rlimits by the boot script's names: memory_bytes, cpu_seconds, processes, file_bytes, open_files.
    limits: dict[str, int] = field(default_factory=dict)
    #: The uid to drop to when the kernel starts as root; None keeps the uid.
    uid: int | None = None
    #: Modules (and their submodules) the in-kernel import block refuses.
    forbidden: tuple[str, ...] = ()
    #: True inside bubblewrap's PID namespace, where the parent-process watchdog must go.
    pid_namespace: bool = False

    def to_json(self) -> str:
        data = asdict(self)
        data["forbidden"] = list(self.forbidden)
        return json.dumps(data, sort_keys=True)


@dataclass(frozen=True)
class KernelLaunch:
    """What one kernel needs: its working folder, its connection folder and its boot configuration."""

    workdir: Path
    conn_dir: Path
    config: KernelConfig = field(default_factory=KernelConfig)


@dataclass(frozen=True)
class WorkspaceNote:
    """Something left out while copying a submission folder (a symlink, a huge file)."""

    path: str
    reason: str


def prepare_workspace(source: Path, data: Path, target: Path, *, max_bytes: int = 50 * 2**20,
                      max_files: int = 500) -> list[WorkspaceNote]:
    """Copy the regular files of a submission folder into ``target``, then the course's ``data/``.

    Symbolic links are never followed or copied, so nothing outside the submission gets in.
    """
    notes, total, count = [], 0, 0
    target.mkdir(parents=True, exist_ok=True)
    for folder, dirs, files in os.walk(source, followlinks=False):
        rel = Path(folder).relative_to(source)
        for name in list(dirs):
            if (Path(folder) / name).is_symlink():
                notes.append(WorkspaceNote(str(rel / name), "a symbolic link; not copied"))
                dirs.remove(name)
        for name in files:
            path = Path(folder) / name
            if path.is_symlink() or not path.is_file():
                notes.append(WorkspaceNote(str(rel / name), "a symbolic link or special file; not copied"))
                continue
            size = path.stat().st_size
            if total + size > max_bytes or count >= max_files:
                notes.append(WorkspaceNote(str(rel / name), "over the size limit of the submission; not copied"))
                continue
            (target / rel).mkdir(parents=True, exist_ok=True)
            try:
                shutil.copyfile(path, target / rel / name)
            except OSError as exc:
                notes.append(WorkspaceNote(str(rel / name), f"cannot be read ({exc.strerror}); not copied"))
                continue
            total, count = total + size, count + 1
    if data.is_dir():
        shutil.rmtree(target / "data", ignore_errors=True)
        shutil.copytree(data, target / "data", symlinks=False)
    return notes


def _kernel_uid(sandbox: Sandbox) -> int | None:
    """As root under bubblewrap, kernels run as an unprivileged uid of their own (one per worker)."""
    if sandbox.kind == "bubblewrap" and hasattr(os, "geteuid") and os.geteuid() == 0:
        return 60000 + os.getpid() % 5000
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


def _chown_tree(root: Path, uid: int) -> None:
    for folder, _, files in os.walk(root):
        os.chown(folder, uid, uid)
        for name in files:
            os.lchown(Path(folder, name), uid, uid)


def prepare_kernel(sandbox: Sandbox, rubric: NotebookRubric, submission: Path, data: Path,
                   root: Path) -> tuple[KernelLaunch, list[str]]:
    """The folders of one kernel under ``root``: a private copy of ``submission`` with the course ``data``
    and a connection folder, owned by the kernel's uid; returns the launch and notes on what was left out."""
    work, conn = root / "work", root / "conn"
    conn.mkdir(parents=True)
    notes = [f"{n.path}: {n.reason}" for n in prepare_workspace(submission, data, work)]
    uid = _kernel_uid(sandbox)
    if uid is not None:
        _chown_tree(work, uid)
        _chown_tree(conn, uid)
    config = KernelConfig(kernel_rlimits(rubric, uid), uid, rubric.forbidden_imports, sandbox.kind == "bubblewrap")
    return KernelLaunch(work, conn, config), notes
