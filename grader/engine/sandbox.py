"""Stage 2a: where a student's kernel runs: inside bubblewrap where it works, else a plain process.

Under bubblewrap the kernel sees a read-only system and Python, its own PID, network, IPC and UTS
namespaces, and three writable places, each an empty tmpfs of a fixed size, gone with the kernel:
a private ``/tmp`` and its working folder (each of the rubric's ``disk_mb``; the boot script copies
the submission, bound read-only, into the working folder), and :data:`CONN_INSIDE` (of
:data:`CONN_BYTES`), where the kernel makes the sockets it talks to the grader through
(jupyter_client's ``ipc`` transport, so no network is needed) and finds its connection file, bound
read-only. No folder of the host is bound writable, whatever uid the grader has, and bubblewrap's own
root and ``/dev`` (tmpfs without a size, owned by a kernel that keeps the grader's uid) are made
read-only last: nothing the kernel writes reaches the host's disk, and its log is not in the sandbox
at all. The grader reaches the sockets from outside through the sandbox's own root (see
``client.SandboxedKernelManager``).
``solutions/``, the rubric, the output folder and other students' copies are simply not there. Of
Python, the sandbox shows the kernel environment (:mod:`.kernel_env`) and the base interpreter's
standard library: the grader's own environment is not there, and every other site-packages or
dist-packages folder of the system is hidden by an empty mount. (``check`` without a kernel
environment runs the kernel from the grader's interpreter: then that environment is shown, with the
forbidden packages hidden.) When the grader runs as root the kernel drops to an unprivileged uid, so
that the process limit applies to it.
"""
from __future__ import annotations

import functools
import importlib.util
import os
import re
import site
import sys
import sysconfig
from dataclasses import dataclass
from pathlib import Path

from ..errors import SandboxUnavailableError
from . import cgroup
from .bwrap_check import SANDBOX_MODES, installed_problem, refusal, run_problem
from .kernel import WORKSPACE_INSIDE, KernelLaunch
from .kernel_env import KernelEnv

__all__ = ["Sandbox", "BOOT_SCRIPT", "CONN_INSIDE", "CONN_BYTES", "package_dirs", "SANDBOX_MODES", "probe_bubblewrap"]


BOOT_SCRIPT = Path(__file__).with_name("kernel_boot.py")
_BOOT_INSIDE = "/kinegrade/kernel_boot.py"
#: The kernel's connection folder under bubblewrap: a tmpfs of its own (its sockets, its connection file).
CONN_INSIDE = "/kinegrade/conn"
#: Its size: sockets take no room, so this only bounds what a kernel writes there instead.
CONN_BYTES = 2**20
_PASS_ENV = ("LANG", "LC_ALL", "OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE", "TZ")
#: -I: no working folder, script folder, user site or PYTHON* variables at start-up (see kernel_boot);
#: -B: no bytecode written into the submission.
_PYTHON_FLAGS = ("-I", "-B")


def package_dirs(names: tuple[str, ...]) -> list[Path]:
    """Folders of the installed packages among ``names`` (dotted names allowed), found without importing them."""
    found = []
    for name in names:
        top, *rest = name.split(".")
        try:
            spec = importlib.util.find_spec(top)
        except (ImportError, ValueError):
            continue
        if spec is None or not spec.submodule_search_locations:
            continue
        for location in spec.submodule_search_locations:
            path = Path(location, *rest)
            if path.is_dir():
                found.append(path.resolve())
    return found


def probe_bubblewrap() -> str | None:
    """None when bubblewrap can start Python here, with the kernel's own mounts and namespaces; else what is
    wrong and how to fix it: not installed, installed but user namespaces blocked (AppArmor on Ubuntu
    23.10+), or another failure."""
    problem = installed_problem()
    if problem is not None:
        return problem
    launch = KernelLaunch(Path("/"), Path("/"))
    return run_problem([*Sandbox("bubblewrap")._bwrap_args(launch), sys.executable, "-c", "print('ok')"])


def _python_roots(env: KernelEnv | None) -> list[Path]:
    """The Python installation the kernel needs: the kernel environment (else the grader's) and its base
    interpreter.

    Other ``sys.path`` entries (the current folder, a test runner's root) are deliberately left
    out: they may be the project checkout with ``solutions/`` in it.
    """
    prefix, python = (env.prefix, env.python) if env else (Path(sys.prefix), Path(sys.executable))
    roots = {prefix.resolve(), Path(sys.base_prefix).resolve(), Path(os.path.realpath(python)).parent.parent}
    return sorted(roots)


_SHARED_LIBRARY = re.compile(r"lib[^/]*\.so(\.\d+)*$")
#: Files that make a folder a place Python code is imported or run from (zipimport included).
_PYTHON_SUFFIXES = (".py", ".pyc", ".pyw", ".pth", ".whl", ".egg", ".zip", ".pyz", ".abi3.so")


def _holds_python(folder: str, entries: list[os.DirEntry[str]]) -> bool:
    """Whether ``folder`` is a root Python imports from: it holds a module, a ``.pth``, a wheel or a zip, or
    a package (a subfolder with ``__init__.py``)."""
    return any(_python_file(e.name) for e in entries) or any(_is_package(e) for e in entries)


def _python_file(name: str) -> bool:
    return name.endswith(_PYTHON_SUFFIXES) or (".cpython-" in name and name.endswith(".so"))


def _holds_libraries(entries: list[os.DirEntry[str]]) -> bool:
    """Whether a folder holds shared libraries of the system (``libz.so.1``; not Python's extension modules)."""
    return any(_SHARED_LIBRARY.match(e.name) for e in entries)


def _is_folder(entry: os.DirEntry[str]) -> bool:
    try:
        return entry.is_dir(follow_symlinks=False)
    except OSError:
        return False


def _is_file(entry: os.DirEntry[str]) -> bool:
    try:
        return entry.is_file(follow_symlinks=False)
    except OSError:
        return False


def _is_package(entry: os.DirEntry[str]) -> bool:
    try:
        return _is_folder(entry) and Path(entry.path, "__init__.py").exists()
    except OSError:  # a folder this user may not search (the grader need not be root)
        return False


@functools.cache
def _python_trees(tops: tuple[Path, ...], keep: tuple[Path, ...]) -> tuple[Path, ...]:
    """Every folder below ``tops`` that Python code could be imported from, but ``keep`` and what is in them:
    walked without recursion or links, a folder found not entered further (its whole tree goes with it).

    A folder above a kept one is entered but never itself given (hiding it would hide what is kept); nor
    is one of ``tops`` or a folder holding shared libraries (the kernel may need them): of those, the
    files Python could import or run are given one by one (a gdb script beside libstdc++, a zip)."""
    kept = {str(k) for k in keep}
    above = {str(parent) for k in keep for parent in k.parents}
    roots = {str(top) for top in tops}
    found: list[Path] = []
    pending = [str(top) for top in tops]
    while pending:
        folder = pending.pop()
        if folder in kept:
            continue
        try:
            with os.scandir(folder) as listing:
                entries = list(listing)
        except OSError:
            continue
        if folder not in above and _holds_python(folder, entries):
            if folder not in roots and not _holds_libraries(entries):
                found.append(Path(folder))
                continue
            found += [Path(e.path) for e in entries if _python_file(e.name) and _is_file(e)]  # a link: its target
        pending.extend(e.path for e in entries if _is_folder(e))
    return tuple(sorted(found))


def _foreign_python(env: KernelEnv) -> list[Path]:
    """Every folder of the bound system and base interpreter that holds Python code but the kernel
    environment and the standard library: site-packages and dist-packages, another interpreter's library
    (the system's python3, an application's bundled one), an application's own modules (a cloud SDK's
    third-party folder), wheels. Any of them may hold scipy, Pinocchio or eigenpy, or run a Python that does.

    The interpreter's own folders are kept: its standard library (its site-packages still hidden) and the
    folder of its executable; so are the system's program folders (a script there imports from the hidden
    folders, and a notebook's ``!ls`` needs ``/bin/sh``)."""
    found = {Path(p) for p in site.getsitepackages([sys.base_prefix, sys.base_exec_prefix])}
    for root in ("/usr", "/usr/local", sys.base_prefix):
        found.update(Path(root).glob("lib*/python3*/*-packages"))
    own = env.prefix.resolve()
    found = {p.resolve() for p in found
             if p.name in ("site-packages", "dist-packages") and p.is_dir() and not p.resolve().is_relative_to(own)}
    stdlib = {Path(sysconfig.get_path(name)).resolve() for name in ("stdlib", "platstdlib")}
    programs = [Path(p) for p in ("/usr/bin", "/usr/sbin", "/usr/local/bin", "/usr/local/sbin", "/bin", "/sbin")]
    keep = (own, *stdlib, Path(os.path.realpath(env.python)).parent, *programs, *found)
    tops = [Path("/usr"), Path("/etc"), *_python_roots(env)]
    tops += [Path("/", top) for top in ("bin", "sbin", "lib", "lib32", "lib64", "libx32")
             if Path("/", top).is_dir() and not Path("/", top).is_symlink()]
    found.update(_python_trees(tuple(sorted(set(tops))), tuple(sorted(set(keep)))))
    return sorted(found)


@dataclass(frozen=True)
class Sandbox:
    """How kernels are isolated: ``kind`` is ``"bubblewrap"`` or ``"none"``; ``env`` is the environment
    kernels run from (None: the grader's own interpreter, which only ``check`` falls back to)."""

    kind: str
    reason: str = ""
    env: KernelEnv | None = None
    #: Where each kernel gets a memory cgroup of its own (:mod:`.cgroup`); None: rlimits alone, for ``cgroup_reason``.
    cgroups: cgroup.CgroupRoot | None = None
    cgroup_reason: str = ""

    @property
    def python(self) -> Path:
        """The kernel's interpreter."""
        return self.env.python if self.env else Path(sys.executable)

    @classmethod
    def detect(cls, want: str = "auto", *, fallback: bool = False) -> Sandbox:
        """The sandbox for ``want`` (one of :data:`SANDBOX_MODES`). ``bubblewrap`` raises
        :class:`SandboxUnavailableError` when it cannot be used; so does ``auto`` unless ``fallback``
        (then plain kernels, with the reason)."""
        cgroups, cgroup_reason = cgroup.detect()
        if want == "none":
            return cls("none", "disabled on request", None, cgroups, cgroup_reason)
        problem = probe_bubblewrap()
        if problem is None:
            return cls("bubblewrap", "", None, cgroups, cgroup_reason)
        if want == "auto" and fallback:
            return cls("none", problem, None, cgroups, cgroup_reason)
        raise SandboxUnavailableError(refusal(problem))

    def kernel_command(self, launch: KernelLaunch, info_fd: int | None = None) -> list[str]:
        """The full command that starts one kernel (the boot script with its configuration, then ipykernel),
        in the launch's cgroup from its first process on when it has one. Under bubblewrap, ``info_fd``
        is the descriptor bubblewrap writes its JSON ``child-pid`` to (the sandbox's pid 1, as the host
        numbers it)."""
        config = launch.config.to_json()
        if self.kind == "bubblewrap":
            info = ["--info-fd", str(info_fd)] if info_fd is not None else []
            command = [*self._bwrap_args(launch), *info, str(self.python), *_PYTHON_FLAGS, _BOOT_INSIDE, config,
                       "-f", f"{CONN_INSIDE}/{launch.connection_file.name}"]
        else:
            command = [str(self.python), *_PYTHON_FLAGS, str(BOOT_SCRIPT), config, "-f", str(launch.connection_file)]
        return launch.cgroup.wrap(command) if launch.cgroup else command

    def socket_prefix(self, launch: KernelLaunch) -> str:
        """Where the kernel binds its ipc sockets, as the kernel sees it (jupyter_client's ``ip``: each socket
        is ``<prefix>-<port>``): in its own tmpfs under bubblewrap, else in the connection folder."""
        return f"{CONN_INSIDE}/kernel" if self.kind == "bubblewrap" else str(launch.conn_dir / "kernel")

    def environment(self, launch: KernelLaunch) -> dict[str, str]:
        """The kernel's whole environment: nothing of the grader's leaks in."""
        # not the working folder: an .ipython or .matplotlib folder in the submission would run first
        home = "/tmp" if self.kind == "bubblewrap" else str(launch.home)
        env = {k: os.environ[k] for k in _PASS_ENV if k in os.environ}
        env.update({
            "PATH": os.pathsep.join([str(self.python.parent), "/usr/local/bin", "/usr/bin", "/bin"]),
            "HOME": home, "IPYTHONDIR": f"{home}/.ipython", "MPLCONFIGDIR": f"{home}/.matplotlib",
            "MPLBACKEND": "Agg", "PYTHONDONTWRITEBYTECODE": "1", "PYTHONNOUSERSITE": "1",
            "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
        })
        return env

    def _bwrap_args(self, launch: KernelLaunch) -> list[str]:
        # As root no user namespace: the kernel boot script then drops to its own uid, which needs
        # setgroups/setuid (refused inside a user namespace). As a normal user bwrap needs one.
        user_ns = [] if os.geteuid() == 0 else ["--unshare-user"]
        args = ["bwrap", *user_ns, "--unshare-pid", "--unshare-net", "--unshare-ipc", "--unshare-uts",
                "--unshare-cgroup-try", "--die-with-parent", "--new-session", "--ro-bind", "/usr", "/usr"]
        made = {Path("/"), Path("/usr")}

        def parents(target: Path) -> None:
            # bwrap makes missing parents mode 0700; the kernel's unprivileged uid must traverse them
            for parent in reversed(target.parents):
                if parent not in made:
                    args.extend(["--perms", "0755", "--dir", str(parent)])
                    made.add(parent)
            made.add(target)

        def bind(kind: str, source: Path, target: Path | None = None) -> None:
            parents(target or source)
            args.extend([kind, str(source), str(target or source)])

        size = str(launch.disk_bytes)
        # /tmp first: every bind below it (a checkout or venv under /tmp, the kernel's folders) comes after.
        # A tmpfs without --size may take half the host's RAM, which RLIMIT_AS does not count.
        args.extend(["--proc", "/proc", "--dev", "/dev", "--perms", "1777", "--size", size, "--tmpfs", "/tmp"])
        made.update({Path("/proc"), Path("/dev"), Path("/tmp")})
        for top in ("bin", "sbin", "lib", "lib32", "lib64", "libx32", "etc"):
            path = Path("/", top)
            if path.is_symlink():
                args.extend(["--symlink", str(path.readlink()), str(path)])
                made.add(path)
            elif path.is_dir():
                bind("--ro-bind", path)
        for root in _python_roots(self.env):
            bind("--ro-bind", root)
        # the grader's environment is not bound at all; the system's and the base interpreter's own
        # packages are hidden; without a kernel environment (check), the forbidden packages are
        hidden = _foreign_python(self.env) if self.env else package_dirs(launch.config.forbidden)
        for path in hidden:  # a folder under an empty read-only tmpfs, a single file under an empty file
            if path.is_dir():
                args.extend(["--tmpfs", str(path), "--remount-ro", str(path)])
            else:
                args.extend(["--ro-bind", "/dev/null", str(path)])
        if launch.workdir != Path("/"):
            bind("--ro-bind", launch.workdir, Path(WORKSPACE_INSIDE))
            parents(launch.workdir)  # the working folder: the boot script fills it from the copy above
            args.extend(["--perms", "0755", "--size", size, "--tmpfs", str(launch.workdir)])
            # the sockets' folder: 1777, so that a kernel with a uid of its own (the grader is root) can make them
            parents(Path(CONN_INSIDE))
            args.extend(["--perms", "1777", "--size", str(CONN_BYTES), "--tmpfs", CONN_INSIDE])
            bind("--ro-bind", launch.connection_file, Path(CONN_INSIDE, launch.connection_file.name))
            args.extend(["--chdir", str(launch.workdir)])
        bind("--ro-bind", BOOT_SCRIPT, Path(_BOOT_INSIDE))
        # bubblewrap's own tmpfs, its root (with the folders made above) and /dev, have no size: read-only,
        # also to a kernel with the grader's uid, which owns them
        args.extend(["--remount-ro", "/dev", "--remount-ro", "/"])
        return args
