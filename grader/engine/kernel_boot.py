"""Kernel boot: the first code that runs in a student's kernel process, before ipykernel.

Run as ``python -I -B kernel_boot.py CONFIG_JSON -f CONNECTION_FILE``. It must not import the grader
package (the sandbox does not show it). In order it: copies the submission into the working folder
(under bubblewrap, a size-limited tmpfs), sets resource limits, drops root privileges to the given uid,
installs the import block (modules refused by name; forbidden names inside allowed modules replaced
when those load), removes what would make ipykernel exit inside a PID namespace, and starts ipykernel.
``-I`` keeps the working folder (and this script's folder) off ``sys.path`` while the kernel starts,
so a submission file named like a module ipykernel, IPython or this script imports
(``storemagic.py``, ``numpy.py``, ``sitecustomize.py``) cannot run then; the working folder joins
``sys.path`` just before the first cell runs, where IPython would put it, so a student's own helper
modules import as in Jupyter. The grader never trusts anything this process says about scores;
the limits and the import block only make cheating and accidents harder.

CONFIG_JSON is one JSON object with exactly the keys of ``CONFIG_KEYS`` (the grader writes it from
``grader.engine.kernel.KernelConfig``; a test keeps the two in agreement)::

    limits         {name: value}, names from LIMITS: memory_bytes, cpu_seconds, processes,
                   file_bytes, open_files (each applied as both soft and hard limit)
    uid            the uid to drop to when started as root, or null to keep the uid
    forbidden      module names the import block refuses, with their submodules
    allowed        top-level module names the import block lets through besides the standard
                   library (the kernel environment's and the student's own); every other is refused
    pid_namespace  true inside bubblewrap's PID namespace (the parent watchdog is removed)
    workspace      a folder whose contents are copied into the working folder first, or null
    forbidden_names  dotted names inside allowed modules (``mpl_toolkits.mplot3d.axes3d._Quaternion``),
                   each replaced, when its module loads, by an object that raises the policy's message
"""
from __future__ import annotations

import gc
import json
import os
import pkgutil
import shutil
import sys
import sysconfig
from collections.abc import Iterable, Sequence
from importlib.machinery import ModuleSpec
from pathlib import Path
from typing import Any

try:
    import resource
except ImportError:  # Windows: no rlimits (a student's own machine, checking their own code)
    resource = None  # type: ignore[assignment]

CONFIG_KEYS = ("limits", "uid", "forbidden", "allowed", "pid_namespace", "workspace", "forbidden_names")
LIMIT_NAMES = ("memory_bytes", "cpu_seconds", "processes", "file_bytes", "open_files")
LIMITS = {} if resource is None else dict(zip(LIMIT_NAMES, (
    resource.RLIMIT_AS, resource.RLIMIT_CPU, resource.RLIMIT_NPROC, resource.RLIMIT_FSIZE, resource.RLIMIT_NOFILE)))


def read_config(text: str) -> dict[str, Any]:
    """The configuration object, checked against the schema above; anything else stops the kernel."""
    config = json.loads(text)
    if not isinstance(config, dict) or sorted(config) != sorted(CONFIG_KEYS):
        raise SystemExit(f"kinegrade kernel_boot: the configuration needs exactly {', '.join(CONFIG_KEYS)}")
    unknown = set(config["limits"]) - set(LIMIT_NAMES)
    if unknown:
        raise SystemExit(f"kinegrade kernel_boot: unknown limits {', '.join(sorted(unknown))}")
    return config


def _set_limits(limits: dict[str, Any]) -> None:
    if resource is None:
        return
    for key, value in limits.items():
        if value:
            resource.setrlimit(LIMITS[key], (int(value), int(value)))


def _fill_workspace(source: str | None, uid: int | None) -> None:
    """Copy the submission into the working folder, owned by the kernel's uid (the copy counts against
    the folder's size limit, like everything the kernel writes there)."""
    if source is None:
        return
    shutil.copytree(source, ".", dirs_exist_ok=True)
    if uid is not None and os.getuid() == 0:
        for path in [Path(), *Path().rglob("*")]:
            os.lchown(path, uid, uid)


def _drop_privileges(uid: int | None) -> None:
    if uid is not None and os.getuid() == 0:
        os.setgroups([])
        os.setgid(uid)
        os.setuid(uid)


def stdlib_modules() -> frozenset[str]:
    """The standard library's top-level modules: the names Python lists, and what its folders hold
    (such as the platform's ``_sysconfigdata_*``, which the list leaves out)."""
    folders = {sysconfig.get_path("stdlib"), sysconfig.get_path("platstdlib")}
    folders |= {str(Path(f, "lib-dynload")) for f in set(folders)}
    found = {m.name for m in pkgutil.iter_modules(sorted(folders))}
    return frozenset(sys.stdlib_module_names) | frozenset(sys.builtin_module_names) | found


class _Refusal:
    """The loader of a module the policy refuses: importing it raises, with the policy's message."""

    def __init__(self, message: str) -> None:
        self.message = message

    def create_module(self, spec: ModuleSpec) -> None:
        raise ModuleNotFoundError(self.message, name=spec.name)

    def exec_module(self, module: Any) -> None:  # never reached: create_module raised
        raise ModuleNotFoundError(self.message, name=module.__name__)


class _ImportBlock:
    """A meta path finder refusing every module outside the allowlist (the standard library and
    ``allowed``, by top-level name) and the forbidden modules with their submodules.

    A refused module that exists gets a spec whose loader raises the policy's message; one that does
    not exist stays not found, so ``importlib.util.find_spec`` probes (IPython's, matplotlib's) still
    answer None instead of raising.
    """

    def __init__(self, forbidden: Iterable[str], allowed: Iterable[str]) -> None:
        self.forbidden = tuple(forbidden)
        self.allowed = frozenset(allowed) | stdlib_modules()

    def _refuses(self, fullname: str) -> str | None:
        for name in self.forbidden:
            if fullname == name or fullname.startswith(name + "."):
                return f"kinegrade: importing {fullname!r} is not allowed in this assignment; write the function with numpy"
        if fullname.partition(".")[0] not in self.allowed:
            return (f"kinegrade: {fullname!r} is not available to notebooks of this course (the kernel has "
                    f"Python's standard library, numpy and matplotlib, and your own .py files)")
        return None

    def find_spec(self, fullname: str, path: Sequence[str] | None = None, target: Any = None) -> ModuleSpec | None:
        message = self._refuses(fullname)
        if message is None:
            return None
        for finder in sys.meta_path:
            if finder is not self and hasattr(finder, "find_spec") and finder.find_spec(fullname, path, target):
                return ModuleSpec(fullname, _Refusal(message))  # type: ignore[arg-type]  # a loader by protocol
        return None


class _Refused:
    """What a forbidden name becomes: calling it raises ImportError with the policy's message, and so does
    subclassing it; reading an attribute of it raises AttributeError with the same message. It holds nothing
    of what it replaced, so nothing in the kernel leads back to that."""

    __slots__ = ("_message",)

    def __init__(self, message: str) -> None:
        object.__setattr__(self, "_message", message)

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        raise ImportError(self._message)

    def __getattr__(self, name: str) -> Any:
        raise AttributeError(self._message)

    def __mro_entries__(self, bases: tuple[Any, ...]) -> tuple[Any, ...]:
        raise ImportError(self._message)

    def __repr__(self) -> str:
        return f"<{self._message}>"


class _NameBlock:
    """A meta path finder that lets the modules holding forbidden names load as they would, then replaces
    each name in them by a :class:`_Refused` (by wrapping the loader another finder found: a module is
    patched however it is imported, and again when it is reloaded).

    A name ``a.b.c.Name`` is replaced when any module on its way (``a``, ``a.b``, ``a.b.c``) has loaded
    and the name can be reached from it by attributes: for ``a.b.c.Name`` that is when ``a.b.c`` loads
    (a method ``a.b.Class.method`` when ``a.b`` does); modules loaded before it was installed are patched
    at once."""

    def __init__(self, names: Iterable[str]) -> None:
        self.names = tuple(names)
        self.modules = frozenset(name.rsplit(".", k)[0] for name in self.names for k in range(1, name.count(".") + 1))
        for module in list(sys.modules.values()):
            self.patch(module)

    def find_spec(self, fullname: str, path: Sequence[str] | None = None, target: Any = None) -> ModuleSpec | None:
        if fullname not in self.modules:
            return None
        for finder in sys.meta_path:
            # the import block asks every other finder whether a module it refuses exists: not it again
            if finder is self or isinstance(finder, _ImportBlock) or not hasattr(finder, "find_spec"):
                continue
            spec = finder.find_spec(fullname, path, target)
            if spec is not None:
                if spec.loader is not None and not isinstance(spec.loader, _Patching):
                    spec.loader = _Patching(spec.loader, self)  # type: ignore[assignment]  # a loader by protocol
                return spec
        return None

    def patch(self, module: Any) -> None:
        """Replace every forbidden name reachable from ``module`` by attributes (those of modules not
        loaded yet are replaced when those load)."""
        prefix = f"{getattr(module, '__name__', '')}."
        replaced = False
        for name in self.names:
            if not name.startswith(prefix):
                continue
            *path, last = name[len(prefix):].split(".")
            owner = module
            for part in path:
                owner = getattr(owner, part, None)
            if owner is not None and isinstance(getattr(owner, last, None), _Refused):
                continue
            if owner is not None and hasattr(owner, last):
                try:
                    setattr(owner, last, _Refused(f"kinegrade: {name} is not allowed in this assignment; write the "
                                                  f"function with numpy"))
                except (AttributeError, TypeError) as exc:  # a built-in type's attribute: said in the kernel's log
                    print(f"kinegrade kernel_boot: {name} cannot be replaced ({exc})", file=sys.stderr)
                    continue
                replaced = True
        if replaced:  # a class left only in a reference cycle of its own would still be in object.__subclasses__()
            gc.collect()


class _Patching:
    """A loader that runs another and then replaces the module's forbidden names."""

    def __init__(self, loader: Any, block: _NameBlock) -> None:
        self._loader, self._block = loader, block

    def create_module(self, spec: ModuleSpec) -> Any:
        return self._loader.create_module(spec) if hasattr(self._loader, "create_module") else None

    def exec_module(self, module: Any) -> None:
        self._loader.exec_module(module)
        self._block.patch(module)

    def __getattr__(self, name: str) -> Any:  # is_package, get_source, get_resource_reader, ...
        return getattr(self._loader, name)


def _working_folder_importable_from_the_first_cell(shell: Any) -> None:
    """Put the working folder on ``sys.path`` (before site-packages, as IPython does without ``-I``)
    when the first cell is about to run."""
    def add(*_: Any) -> None:
        shell.events.unregister("pre_run_cell", add)
        if "" not in sys.path:
            site = [i for i, p in enumerate(sys.path) if Path(p).name in ("site-packages", "dist-packages")]
            sys.path.insert(site[0] if site else 0, "")
    shell.events.register("pre_run_cell", add)


def _cell_hash(data: str, seed: int) -> int:
    """The 32-bit name of a cell's text (ipykernel's ``murmur2_x86`` slot): CRC-32, seeded."""
    import zlib

    return zlib.crc32(data.encode("utf-8", "surrogatepass"), seed)


def main(argv: list[str]) -> None:
    config = read_config(argv[1])
    _fill_workspace(config["workspace"], config["uid"])
    _set_limits(config["limits"])
    _drop_privileges(config["uid"])
    sys.meta_path.insert(0, _ImportBlock(config["forbidden"], config["allowed"]))
    if config["forbidden_names"]:
        sys.meta_path.insert(1, _NameBlock(config["forbidden_names"]))
    if config["pid_namespace"]:
        # The grader's pid means nothing in a private PID namespace (ipykernel would see ppid 1 and
        # exit); the namespace itself ends the kernel with its parent. Outside one, keep the watchdog.
        os.environ.pop("JPY_PARENT_PID", None)
    from ipykernel import compiler, kernelapp

    # ipykernel names each cell's file by a pure-Python murmur2 of its text, a list item per byte: a second or
    # so of a grading's harness cells (their cases are in their text). A C hash names them as uniquely.
    compiler.murmur2_x86 = _cell_hash

    # Plain tracebacks: IPython's default context formatting of a deep stack (a RecursionError, or a
    # MemoryError in a loop) takes seconds of the cell's time limit, and more on a busy machine.
    app = kernelapp.IPKernelApp.instance()
    # ignore_cwd: the same for IPython on Python 3.10, where -I does not set sys.flags.safe_path
    app.initialize([*argv[2:], "--InteractiveShell.xmode=Plain", "--IPKernelApp.ignore_cwd=True"])  # type: ignore[no-untyped-call]
    _working_folder_importable_from_the_first_cell(app.shell)
    app.start()  # type: ignore[no-untyped-call]


if __name__ == "__main__":
    main(sys.argv)
