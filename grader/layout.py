"""Where the kit's folders are: one explicit value passed around, never a global."""
from __future__ import annotations

import difflib
import importlib.util
import os
import re
import stat
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

__all__ = ["Layout", "course_name", "closest_notebook", "find_notebook", "stray_notebooks", "SKIPPED_FOLDERS",
           "Entry", "walk", "printable", "submission_files", "open_regular", "MAX_DEPTH", "MAX_ENTRIES", "MAX_SUBMISSION_BYTES",
           "MAX_SUBMISSION_FILES", "packed_code", "NOT_SUBMITTED", "RELEASED_KIT_MARKER",
           "CHECK_FEEDBACK"]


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

    @property
    def course_settings(self) -> Path:
        """``course.toml``: the term's settings (late policy, LMS columns); optional."""
        return self.root / "course.toml"

    def solution(self, notebook: str) -> Path:
        return self.solutions / f"{notebook}.ipynb"

    def assignment(self, notebook: str) -> Path:
        return self.assignments / f"{notebook}.ipynb"


#: A browser's or file manager's copy suffix: "name (1)", "name-1", "name copy", "name - Copy".
_COPY_SUFFIX = re.compile(r"(\s*\(\d+\)|-\d+|\s*-?\s*copy(\s*\d+)?)+$", re.IGNORECASE)
#: Folders never searched for notebooks: archive junk, checkpoints, caches.
SKIPPED_FOLDERS = ("__MACOSX", ".ipynb_checkpoints", "__pycache__")
_MAX_DEPTH = 4
#: How deep the grader looks into a submission folder, and how many entries it visits at most.
MAX_DEPTH = 16
MAX_ENTRIES = 5000
#: What of a submission folder reaches the kernel: at most this many regular files, of this many bytes in all.
MAX_SUBMISSION_FILES = 500
MAX_SUBMISSION_BYTES = 50 * 2**20


def printable(name: str) -> str:
    """``name`` as it can be shown on one line of any report: itself when it is valid UTF-8 text without
    control characters (a newline), else ``repr`` of its bytes (``b'caf\\xe9.py'``) or of the text."""
    try:
        name.encode("utf-8")
    except UnicodeEncodeError:  # bytes that are not UTF-8 come from the file system as lone surrogates
        return repr(os.fsencode(name))
    return name if name.isprintable() else repr(name)


@dataclass(frozen=True)
class Entry:
    """One thing below a walked folder, as ``lstat`` sees it (links are never followed)."""

    #: The path below the walked folder, as the file system names it (may hold lone surrogates).
    relative: str
    #: "file", "folder", "link", "special" (a FIFO, socket or device: never opened), or "skipped" (a folder
    #: deeper than the limit, or an entry past the limit on their number, or one that could not be read).
    kind: str
    size: int = 0
    #: Why a "skipped" entry was not visited.
    reason: str = ""

    @property
    def shown(self) -> str:
        """The relative path for reports (see :func:`printable`)."""
        return printable(self.relative)


def walk(folder: Path, *, max_depth: int = MAX_DEPTH, max_entries: int = MAX_ENTRIES,
         skip: tuple[str, ...] = (), skip_environments: bool = False) -> Iterator[Entry]:
    """Everything below ``folder``, breadth first and sorted per folder, without recursion and without
    following a link; folders named in ``skip`` are not entered, nor with ``skip_environments`` a virtual
    environment (a folder holding ``pyvenv.cfg``) or the released ``kit/`` (see :data:`RELEASED_KIT_MARKER`).
    A folder deeper than ``max_depth`` is one "skipped" entry, and so is the first entry past ``max_entries``
    (the walk ends there)."""
    pending: deque[tuple[str, int]] = deque([("", 0)])
    seen = 0
    while pending:
        relative, depth = pending.popleft()
        try:
            with os.scandir(folder / relative if relative else folder) as listing:
                found = sorted(listing, key=lambda e: e.name)
        except OSError as exc:
            if relative:
                yield Entry(relative, "skipped", reason=f"cannot be listed ({exc.strerror or exc})")
            continue
        for item in found:
            seen += 1
            path = f"{relative}/{item.name}" if relative else item.name
            if seen > max_entries:
                yield Entry(path, "skipped", reason=f"past the limit of {max_entries} files and folders")
                return
            try:
                info = item.stat(follow_symlinks=False)
            except OSError as exc:
                yield Entry(path, "skipped", reason=f"cannot be read ({exc.strerror or exc})")
                continue
            if stat.S_ISLNK(info.st_mode):
                yield Entry(path, "link")
            elif stat.S_ISDIR(info.st_mode):
                if item.name in skip or (skip_environments and _environment(Path(item.path))):
                    continue
                if depth + 1 >= max_depth:
                    yield Entry(path, "skipped", reason=f"nested deeper than {max_depth} folders")
                    continue
                yield Entry(path, "folder")
                pending.append((path, depth + 1))
            elif stat.S_ISREG(info.st_mode):
                yield Entry(path, "file", info.st_size)
            else:
                yield Entry(path, "special")


def open_regular(path: Path) -> BinaryIO:
    """``path`` opened for reading only if it is a regular file: never following a link, never waiting on
    a FIFO (or a device) that took the file's place; OSError otherwise."""
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NONBLOCK", 0)
                 | getattr(os, "O_CLOEXEC", 0) | getattr(os, "O_BINARY", 0))
    if not stat.S_ISREG(os.fstat(fd).st_mode):
        os.close(fd)
        raise OSError(f"{printable(path.name)} is not a regular file")
    return os.fdopen(fd, "rb")


#: The first bytes of machine code and of archives: what a submission's own files may not be, since Python
#: loads a compiled library (ctypes, an extension module) or imports from an archive (zipimport) as easily
#: as from source, and a library brought that way is the library the course does not allow.
_MAGIC = ((b"\x7fELF", "compiled code (an ELF file)"),
          (b"\xfe\xed\xfa\xce", "compiled code (Mach-O)"), (b"\xfe\xed\xfa\xcf", "compiled code (Mach-O)"),
          (b"\xce\xfa\xed\xfe", "compiled code (Mach-O)"), (b"\xcf\xfa\xed\xfe", "compiled code (Mach-O)"),
          (b"\xca\xfe\xba\xbe", "compiled code (a universal binary)"), (b"\0asm", "compiled code (WebAssembly)"),
          (b"PK\x03\x04", "an archive (zip)"), (b"\x1f\x8b", "an archive (gzip)"),
          (b"\xfd7zXZ\x00", "an archive (xz)"), (b"7z\xbc\xaf\x27\x1c", "an archive (7z)"),
          (b"\x28\xb5\x2f\xfd", "an archive (zstd)"), (importlib.util.MAGIC_NUMBER, "Python bytecode"))
#: Compiled code found anywhere in a file (after a line of text, say): an ELF header's identification
#: (class, byte order, version: no text or data file holds it by chance) and 64-bit Mach-O's.
_EMBEDDED = re.compile(rb"\x7fELF[\x01\x02][\x01\x02]\x01|\xcf\xfa\xed\xfe[\x07\x0c]\x00\x00\x01")
#: A zip is read from its end (its central directory), so data before it does not hide it: zipimport and a
#: zipapp's shebang line both rely on that. The end record lies in a file's last 64 KiB and 22 bytes.
_ZIP_END, _ZIP_TAIL = b"PK\x05\x06", 65_557
_BZIP2 = re.compile(rb"BZh[1-9]1AY&SY")


def packed_code(data: bytes, name: str) -> str | None:
    """What a submission file is when it holds compiled code, bytecode or an archive, by its bytes and its
    name, else None: such files are not given to the kernel. (Compiled code written out as text, base64
    say, is not told apart from text.)"""
    for magic, what in _MAGIC:
        if data.startswith(magic):
            return what
    if data[257:262] == b"ustar":
        return "an archive (tar)"
    if _BZIP2.match(data):  # "BZh" alone starts some text
        return "an archive (bzip2)"
    if data.startswith(b"MZ") and len(data) >= 64:  # a Windows executable: "MZ" alone starts some text too
        offset = int.from_bytes(data[60:64], "little")
        if data[offset:offset + 4] == b"PE\0\0":
            return "compiled code (a Windows executable)"
    if _ZIP_END in data[-_ZIP_TAIL:]:
        return "an archive (zip, after other data)"
    if _EMBEDDED.search(data):
        return "compiled code (inside other data)"
    if name.lower().endswith((".pyc", ".pyo", ".pyd", ".pyz", ".so", ".dylib", ".dll", ".whl", ".egg")):
        return "compiled code or an archive, by its name"
    return None


#: Folders never part of what a kernel gets: version control.
NOT_SUBMITTED = (".git", ".hg", ".svn")
#: The feedback file ``kinegrade check`` writes beside the notebooks: the checker's output, not the student's work.
CHECK_FEEDBACK = "kinegrade-check.md"
#: The first line of the released ``kit/requirements.txt``: the folder it is in is the course's, not the student's.
RELEASED_KIT_MARKER = "# kinegrade: what students install the checker from (written by `kinegrade release`)"


def _environment(folder: Path) -> bool:
    """Whether ``folder`` is a virtual environment (it holds ``pyvenv.cfg``) or the released ``kit/``."""
    if (folder / "pyvenv.cfg").is_file():
        return True
    try:
        with open_regular(folder / "requirements.txt") as f:
            return f.read(len(RELEASED_KIT_MARKER.encode())).decode("utf-8", "replace") == RELEASED_KIT_MARKER
    except OSError:
        return False


def submission_files(folder: Path) -> tuple[list[Entry], list[tuple[Entry, str]]]:
    """What of ``folder`` a kernel gets: its regular files within the limits above, in walk order (not in
    :data:`NOT_SUBMITTED` folders, virtual environments or the released ``kit/``, nor :data:`CHECK_FEEDBACK`);
    and everything left out (links, FIFOs, devices, folders too deep, files past the limits), each with why."""
    kept: list[Entry] = []
    left_out: list[tuple[Entry, str]] = []
    total = 0
    # a student's repository checked where it stands: its version control, virtual environment and the released
    # kit/ are no code of the submission (the README makes .venv beside the notebooks), and would crowd out what is
    for entry in walk(folder, skip=NOT_SUBMITTED, skip_environments=True):
        if entry.kind == "folder" or entry.relative == CHECK_FEEDBACK:
            continue
        if entry.kind == "link":
            left_out.append((entry, "a symbolic link; not copied"))
        elif entry.kind == "special":
            left_out.append((entry, "a special file (a FIFO, socket or device); not copied"))
        elif entry.kind == "skipped":
            left_out.append((entry, f"{entry.reason}; not copied"))
        elif total + entry.size > MAX_SUBMISSION_BYTES or len(kept) >= MAX_SUBMISSION_FILES:
            left_out.append((entry, "over the size limit of the submission; not copied"))
        else:
            kept.append(entry)
            total += entry.size
    return kept, left_out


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
                return path, f"{printable(path.name)} was graded as {notebook}.ipynb (rename it to {notebook}.ipynb)"
            return path, f"{printable(rel)} was found in a subfolder and graded as {notebook}.ipynb"
    return None, ""


def stray_notebooks(folder: Path, used: set[Path], notebooks: tuple[str, ...]) -> list[str]:
    """Notes on the notebook files in ``folder`` that were not graded, each naming the closest course notebook."""
    notes = []
    for path in _candidates(folder):
        if path in used or course_name(path.name, notebooks) is not None:
            continue
        rel = path.relative_to(folder).as_posix()
        notes.append(f"{printable(rel)} is not part of the course and was not graded (did you mean "
                     f"{closest_notebook(path.name, notebooks)}? The course notebooks are "
                     f"{', '.join(n + '.ipynb' for n in notebooks)})")
    return notes
