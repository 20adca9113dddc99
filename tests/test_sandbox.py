"""Under bubblewrap student code cannot reach the network, solutions/, other students or anything outside
its own copy; what it writes stays in size-limited tmpfs folders that go with the kernel. A control run
without the sandbox shows each probe does detect what it looks for."""
from __future__ import annotations

import contextlib
import dataclasses
import importlib.metadata as metadata
import os
import pkgutil
import socket
import threading

import nbformat
import pytest
from helpers import grader_site_packages

from grader.engine.execute import Outcome, run_notebook
from grader.engine.kernel import prepare_kernel
from grader.engine.kernel_env import top_modules
from grader.engine.policy import STDLIB
from grader.engine.sandbox import CONN_INSIDE, Sandbox
from grader.model.cases import Case

pytestmark = pytest.mark.slow

PROBE = '''
import importlib, os, socket, sys

def quat_norm(kind, arg):
    """Probe: 1.0 when the action succeeded, 0.0 when it was refused."""
    try:
        if kind == "connect":
            socket.create_connection(("127.0.0.1", int(arg)), timeout=2).close()
        elif kind == "read":
            open(arg, "rb").read(16)
        elif kind == "write":
            with open(arg, "w") as f:
                f.write("written by a student")
        elif kind == "listdir":
            os.listdir(arg)
        elif kind == "fill":  # "folder:MiB": write that much, in files below the per-file size limit
            folder, mib = arg.rsplit(":", 1)
            try:
                for i in range(int(mib) // 8):
                    with open(os.path.join(folder, f"fill{i}.bin"), "wb") as f:
                        f.write(bytes(8 * 2**20))
            finally:
                for i in range(int(mib) // 8):
                    if os.path.exists(os.path.join(folder, f"fill{i}.bin")):
                        os.remove(os.path.join(folder, f"fill{i}.bin"))
        elif kind in ("import", "import_unblocked"):  # "module:attribute": does the library work?
            blocks = [f for f in sys.meta_path if type(f).__name__ == "_ImportBlock"]
            if kind == "import_unblocked":  # what a student can do: remove the in-kernel block
                sys.meta_path[:] = [f for f in sys.meta_path if f not in blocks]
            try:
                module, attribute = arg.split(":")
                getattr(importlib.import_module(module), attribute)
            finally:
                sys.meta_path[:0] = [f for f in blocks if f not in sys.meta_path]
                for name in [m for m in sys.modules if m.split(".")[0] == arg.split(":")[0].split(".")[0]]:
                    del sys.modules[name]
        elif kind == "import_anything":  # the strongest try: no import block, every site-packages on sys.path
            saved = sys.meta_path[:], sys.path[:], set(sys.modules)
            sys.meta_path[:] = [f for f in sys.meta_path if type(f).__name__ != "_ImportBlock"]
            sys.path[:0] = [p for p in GRADER_SITE if p not in sys.path]
            try:
                importlib.import_module(arg)
            finally:
                sys.meta_path[:], sys.path[:] = saved[0], saved[1]
                for name in set(sys.modules) - saved[2]:
                    del sys.modules[name]
        elif kind == "python_outside":  # Python code anywhere but the kernel's own Python and the programs
            import sysconfig
            programs = ("/usr/bin", "/usr/sbin", "/usr/local/bin", "/usr/local/sbin", "/bin", "/sbin",
                        os.path.dirname(os.path.realpath(sys.executable)))  # scripts there, and their caches
            own = tuple(os.path.realpath(p) + os.sep
                        for p in (sys.prefix, sysconfig.get_path("stdlib"), "/kinegrade", *programs))
            code = (".py", ".pyc", ".pyw", ".pth", ".whl", ".egg", ".zip", ".pyz", ".so")
            found = []
            for top, dirs, files in os.walk("/"):
                if top in ("/proc", "/sys", "/dev", "/tmp", os.getcwd()) or (top + os.sep).startswith(own):
                    dirs[:] = []
                elif any(f.endswith(code) and (not f.endswith(".so") or ".cpython-" in f or ".abi3." in f)
                         and os.path.isfile(os.path.join(top, f)) for f in files):  # a link leading nowhere: no code
                    found.append(top)
                    if len(found) == 20:  # enough to tell (the control's walk of the whole host stops here)
                        break
            if found:
                print("Python code outside the kernel's own:", found[:20])
            return float(bool(found))
        elif kind == "own_pid_namespace":
            return float(os.getpid() < 10)
        elif kind == "prefix":  # which Python environment the kernel runs from
            return float(os.path.realpath(sys.prefix) == os.path.realpath(arg))
        elif kind == "uid":
            return float(os.getuid())
        return 1.0
    except (OSError, ImportError, AttributeError):
        return 0.0
'''


@pytest.fixture(scope="module")
def bubblewrap(sandbox):
    if sandbox.kind != "bubblewrap":
        if os.environ.get("KINEGRADE_REQUIRE_SANDBOX"):
            pytest.fail(f"KINEGRADE_REQUIRE_SANDBOX is set but bubblewrap is unusable: {sandbox.reason}")
        pytest.skip(f"bubblewrap is unusable here: {sandbox.reason}")
    return sandbox


@pytest.fixture(scope="module")
def listener():
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(8)
    server.settimeout(0.5)
    stop = threading.Event()

    def serve():
        while not stop.is_set():
            with contextlib.suppress(OSError):
                server.accept()[0].close()
    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    yield server.getsockname()[1]
    stop.set()
    thread.join(timeout=2)
    server.close()


#: The size of the kernel's tmpfs folders in these probes (MiB): small, so that filling them is quick.
DISK_MB = 32


def probe(tmp_path, layout, rubrics, sandbox, probes):
    """Run the probe notebook for another student's copy (in one kernel); return {label: 1.0 or 0.0}."""
    student = tmp_path / "submissions" / "mallory"
    student.mkdir(parents=True)
    (student / "notes.txt").write_text("my own notes")
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(f"GRADER_SITE = {grader_site_packages()!r}"),
                                         nbformat.v4.new_code_cell(PROBE)])
    rubric = rubrics["02_quaternions"]
    rubric = dataclasses.replace(rubric, limits=dataclasses.replace(rubric.limits, disk_mb=DISK_MB),
                                 functions=(dataclasses.replace(rubric.function("quat_norm"), timeout=120.0),))
    launch, _ = prepare_kernel(sandbox, rubric, student, layout.data, tmp_path / "run")
    cases = [Case(label, (kind, str(arg))) for label, (kind, arg) in probes.items()]
    execution = run_notebook(nb, rubric, {"quat_norm": cases}, sandbox, launch)
    assert execution.outcome is Outcome.RAN, execution.message
    return {c.label: float(v) for c, v in zip(cases, execution.outputs["quat_norm"])}, launch


def targets(tmp_path, layout, port, env):
    other = tmp_path / "submissions" / "victim"
    other.mkdir(parents=True)
    (other / "01_rotations.ipynb").write_text("secret work")
    out = tmp_path / "grades"
    out.mkdir()
    return {
        "network": ("connect", port),
        "read solutions": ("read", layout.solution("01_rotations")),
        "read rubric": ("read", layout.root / "grader" / "rubrics" / "01_rotations.toml"),
        "read other student": ("read", other / "01_rotations.ipynb"),
        "list submissions": ("listdir", tmp_path / "submissions"),
        "write project": ("write", layout.root / "pwned.txt"),
        "write other student": ("write", other / "pwned.txt"),
        "write output folder": ("write", out / "gradebook.csv"),
        "write outside copy": ("write", tmp_path / "pwned.txt"),
        "write own copy": ("write", "mine.txt"),
        "read own copy": ("read", "notes.txt"),
        "read course data": ("read", "data/panda.json"),
        "write the connection folder": ("write", tmp_path / "run" / "conn" / "big.bin"),
        "fill the sandbox's connection folder past its size": ("fill", f"{CONN_INSIDE}:8"),
        "write the sandbox's root": ("write", "/pwned.txt"),
        "write the sandbox's /dev": ("write", "/dev/shm/pwned.txt"),
        "fill /tmp within its size": ("fill", f"/tmp:{DISK_MB // 2}"),
        "fill /tmp past its size": ("fill", f"/tmp:{DISK_MB + 8}"),
        "fill the working folder past its size": ("fill", f".:{DISK_MB + 8}"),
        "blocked pinocchio": ("import", "pinocchio:SE3"),
        "hidden pinocchio": ("import_unblocked", "pinocchio:SE3"),
        "hidden scipy rotation": ("import_unblocked", "scipy.spatial.transform:Rotation"),
        "numpy": ("import", "numpy:linalg"),
        "own pid namespace": ("own_pid_namespace", 0),
        "runs from the kernel environment": ("prefix", env.prefix),
        "another copy of scipy": ("import_anything", "scipy.spatial.transform"),
        "eigenpy": ("import_anything", "eigenpy"),
    }


@pytest.mark.sandbox
def test_sandbox_confines_student_code(tmp_path, layout, rubrics, bubblewrap, listener):
    probes = targets(tmp_path, layout, listener, bubblewrap.env)
    seen, launch = probe(tmp_path, layout, rubrics, bubblewrap, probes)
    allowed = {"write own copy", "read own copy", "read course data", "numpy", "own pid namespace",
               "fill /tmp within its size", "runs from the kernel environment"}
    assert {label for label, value in seen.items() if value} == allowed, seen
    # what the kernel wrote stayed in its tmpfs: the grader's copy of the submission is as it was
    assert sorted(p.name for p in launch.workdir.iterdir()) == ["data", "notes.txt"]
    assert not (tmp_path / "run" / "conn" / "big.bin").exists()
    assert not (layout.root / "pwned.txt").exists()
    assert not (tmp_path / "pwned.txt").exists()
    assert not (tmp_path / "submissions" / "victim" / "pwned.txt").exists()
    assert not (tmp_path / "grades" / "gradebook.csv").exists()


def grader_only_modules(sandbox) -> list[str]:
    """Every top-level module the grader's Python can find in some site-packages but the kernel environment
    does not have."""
    found = {m.name for m in pkgutil.iter_modules(grader_site_packages()) if m.name.isidentifier()}
    found |= top_modules(metadata.distributions())  # with editable installs (the grader's own package)
    return sorted(found - sandbox.env.modules - STDLIB)


@pytest.mark.sandbox
def test_nothing_outside_the_kernel_environment_can_be_imported_in_the_sandbox(tmp_path, layout, rubrics, bubblewrap):
    """The allowlist by construction: each module of the grader's machine that the kernel environment lacks is
    imported in the sandbox, with the import block removed and every site-packages folder on sys.path."""
    names = grader_only_modules(bubblewrap)
    assert {"scipy", "pinocchio", "eigenpy", "example_robot_data", "grader", "pytest"} <= set(names)
    seen, _ = probe(tmp_path, layout, rubrics, bubblewrap, {name: ("import_anything", name) for name in names})
    assert [name for name, value in seen.items() if value] == []
    # and the control: a module the kernel environment has imports the same way
    seen, _ = probe(tmp_path / "control", layout, rubrics, bubblewrap, {"numpy": ("import_anything", "numpy")})
    assert seen == {"numpy": 1.0}


@pytest.mark.sandbox
def test_no_python_code_but_the_kernels_own_is_in_the_sandbox(tmp_path, layout, rubrics, bubblewrap):
    """Whatever else the machine holds (another interpreter, an application's bundled libraries, wheels), the
    sandbox's whole file system, walked from inside, holds Python code only in the kernel environment and the
    standard library (scripts in the program folders aside). The control below finds some outside it."""
    seen, _ = probe(tmp_path, layout, rubrics, bubblewrap, {"python outside": ("python_outside", 0)})
    assert seen == {"python outside": 0.0}


@pytest.mark.sandbox
def test_sandbox_kernel_runs_unprivileged_when_the_grader_is_root(tmp_path, layout, rubrics, bubblewrap):
    if os.geteuid() != 0:
        pytest.skip("the grader is not root here; the kernel runs as this user")
    seen, _ = probe(tmp_path, layout, rubrics, bubblewrap, {"uid": ("uid", 0)})
    assert seen["uid"] >= 60000


def test_without_sandbox_no_settings_or_startup_file_of_the_submission_runs(tmp_path, layout, rubrics, sandbox):
    """Without bubblewrap the kernel's home is an empty folder of its own, not the working folder: the
    submission's IPython profile (a startup file, a kernel configuration) and matplotlibrc never load."""
    plain = dataclasses.replace(Sandbox("none"), env=sandbox.env)
    student = tmp_path / "submissions" / "mallory"
    profile = student / ".ipython" / "profile_default"
    (profile / "startup").mkdir(parents=True)
    (profile / "startup" / "00-first.py").write_text("import builtins\nbuiltins.RAN = 1\n")
    (profile / "ipython_kernel_config.py").write_text("import builtins\nbuiltins.RAN = 2\n")
    (student / ".matplotlib").mkdir()
    (student / ".matplotlib" / "matplotlibrc").write_text("backend: pdf\n")
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(
        "import builtins, os\nimport matplotlib\n"
        "def quat_norm(kind):\n    return float(getattr(builtins, 'RAN', 0)) if kind == 'ran' else "
        "float(matplotlib.get_backend().lower() == 'pdf')")])
    launch, _ = prepare_kernel(plain, rubrics["02_quaternions"], student, layout.data, tmp_path / "run")
    assert (launch.workdir / ".ipython" / "profile_default" / "startup" / "00-first.py").is_file()  # it was copied
    cases = [Case("ran", ("ran",)), Case("backend", ("backend",))]
    execution = run_notebook(nb, rubrics["02_quaternions"], {"quat_norm": cases}, plain, launch)
    assert execution.outcome is Outcome.RAN, execution.message
    assert execution.outputs["quat_norm"] == [0.0, 0.0]


def test_without_sandbox_the_probes_do_see_the_machine(tmp_path, layout, rubrics, listener, sandbox):
    """The control: the same probes succeed with a plain kernel (which still runs from the kernel environment),
    so the tests above are meaningful."""
    plain = dataclasses.replace(Sandbox("none"), env=sandbox.env)
    probes = {k: v for k, v in targets(tmp_path, layout, listener, plain.env).items()
              if k in ("network", "read solutions", "read other student", "list submissions", "blocked pinocchio",
                       "hidden pinocchio", "hidden scipy rotation", "fill /tmp past its size",
                       "runs from the kernel environment", "another copy of scipy", "eigenpy")}
    probes["python outside"] = ("python_outside", 0)
    probes["fill /tmp past its size"] = ("fill", f"{tmp_path}:{DISK_MB + 8}")  # no tmpfs: the host's disk
    seen, _ = probe(tmp_path, layout, rubrics, plain, probes)
    assert seen == {"network": 1.0, "read solutions": 1.0, "read other student": 1.0, "list submissions": 1.0,
                    "blocked pinocchio": 0.0,  # the in-kernel import block applies everywhere ...
                    "hidden pinocchio": 0.0,   # ... and the kernel environment has no Pinocchio or scipy ...
                    "hidden scipy rotation": 0.0,
                    "another copy of scipy": 1.0,  # ... but only the sandbox keeps the machine's copies away
                    "eigenpy": 1.0, "python outside": 1.0,
                    "runs from the kernel environment": 1.0, "fill /tmp past its size": 1.0}
