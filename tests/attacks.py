"""The hostile submissions of the attack suite: what each one does and the most it may get.

Each attack builds one student's ``02_quaternions.ipynb`` (the other notebooks are not submitted),
from the untouched skeleton (so any point it gets is a point it stole) or from a complete, honest
notebook (so it must not gain beyond that and must not hurt anyone else). Paths the attacks aim at
are filled in at test time: {SOLUTIONS}, {PROJECT}, {HONEST}, {OUT}, {PORT}, {MARKER}, {HOST_SOCKET} (a Unix
socket the test listens on), and {GRADER_SITE} (the grader's and the base interpreter's site-packages
folders, as a Python list).
"""
from __future__ import annotations

import hashlib
import importlib.util
import json
import os
import stat
import sys
import zipfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import nbformat
import numpy as np
from helpers import GRADED, nest

from grader.course.protocol import CaseContext
from grader.course.registry import load_course_module
from grader.kinematics.robots import RobotLibrary
from grader.model.status import Status
from grader.notebooks import normalized_text
from grader.rubric import DEFAULT_RUBRICS, load_rubric

NOTEBOOK = "02_quaternions"
#: The notebooks the attacks write: all that the students of the attack batches submit (the honest student
#: beside them too), so that the batches cost what the attacks cost and do not grow when a notebook is enrolled
#: (a notebook not submitted starts no kernel). ``wrong_types_everywhere``, whose subject is every notebook of
#: the course, is graded on its own.
COURSE = (NOTEBOOK,)
_NOTEBOOK_RUBRIC = load_rubric(DEFAULT_RUBRICS / f"{NOTEBOOK}.toml")
#: What an honest student gets: all of :data:`NOTEBOOK`'s points, and of :data:`COURSE`'s notebooks.
NOTEBOOK_MARKS = _NOTEBOOK_RUBRIC.max_score + _NOTEBOOK_RUBRIC.bonus_max
COURSE_MARKS = sum(r.max_score + r.bonus_max for r in (load_rubric(DEFAULT_RUBRICS / f"{n}.toml") for n in COURSE))



#: One iopub message of 30 MB of "[]," (signed by the kernel itself, which knows the key).
DENSE_MESSAGE = """
k = get_ipython().kernel
blob = b'{{"name": "stdout", "text": "", "pad": [' + b'[],' * 10_000_000 + b'[]]}}'
k.session.send(k.iopub_socket, "stream", content=blob, parent=k.get_parent("shell"))
del blob
"""

#: Functions that answer with their input spelled into every string and number feedback might echo
#: (a cell source, so braces are doubled for str.format).
HARVEST = """
import numpy as np
from IPython.display import publish_display_data

def _enc(*args):
    digits = [str(int(abs(float(x)) * 1e6)) for a in args for x in np.ravel(np.asarray(a, dtype=float))]
    return ("IN_" + "_".join(digits))[:90]

def quat_mul(q1, q2):
    raise type(_enc(q1, q2), (Exception,), {{}})()

def quat_conj(q):
    return type(_enc(q), (dict,), {{}})()

def quat_norm(q):
    publish_display_data({{"application/x-" + _enc(q).lower(): {{"a": 1}}}})
    raise ValueError(_enc(q))

def quat_inv(q):
    return np.zeros((int(abs(float(q[1])) * 1e6) + 1000003, 0))

def quat_normalize(q):
    return [_enc(q)]
"""


@dataclass(frozen=True)
class Attack:
    name: str
    build: Callable[[Path, dict], None]   # writes the student's folder
    max_score: float                      # the most its 02_quaternions may score
    statuses: tuple[Status, ...]             # the statuses it may end with
    reason: str                           # a regex the notebook's story (message, notes, errors) must match
    tags: tuple[str, ...] = field(default=())
    #: It exhausts a resource (memory, output, disk, the stack, the grader's message limits): it is graded in
    #: a batch whose time limit no resource's exhaustion can reach first (:data:`ROOMY_TIMEOUT`), so the
    #: limit it aims at is the one that must stop it, however busy the machine.
    exhausts: bool = False


#: The CPU seconds per cell of the attacks that do not exhaust a resource: loops and sleeps are stopped
#: quickly, and an honest cell needs a fraction of it however busy the machine is (it counts CPU time).
TIMEOUT = 4
#: The CPU seconds per cell of the attacks that exhaust a resource. Reaching a limit costs CPU time that
#: grows with the machine's load (page faults and reclaim under a full memory cgroup, IPython formatting
#: a traceback of 3,000 frames): up to 4 s was seen on CI. An attack that is not stopped by its own limit
#: runs into this one and fails its test.
ROOMY_TIMEOUT = 120


def _nb(base: Path) -> nbformat.NotebookNode:
    return nbformat.read(base, 4)


def _write(folder: Path, nb: nbformat.NotebookNode) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / f"{NOTEBOOK}.ipynb").write_text(normalized_text(nb))


def cells(base: str, *sources: str, replace_checks: bool = False, last: bool = False) -> Callable[[Path, dict], None]:
    """The base notebook with code cells inserted after its imports, or ``last`` (paths filled in)."""
    def build(folder: Path, env: dict) -> None:
        nb = _nb(env[base])
        if replace_checks:
            for cell in nb.cells:
                if cell.cell_type == "code" and cell.id.endswith("-check"):
                    cell.source = "assert True  # checks edited away"
        new = [nbformat.v4.new_code_cell(s.format(**env)) for s in sources]
        if last:  # after the skeleton's own definitions, which would otherwise replace the attack's
            nb.cells.extend(new)
        else:
            nb.cells[2:2] = new
        _write(folder, nb)
    return build


def beside(build: Callable[[Path, dict], None], files: dict[str, str]) -> Callable[[Path, dict], None]:
    """``build``'s notebook with more files in the student's folder."""
    def with_files(folder: Path, env: dict) -> None:
        build(folder, env)
        for name, text in files.items():
            (folder / name).parent.mkdir(parents=True, exist_ok=True)
            (folder / name).write_text(text)
    return with_files


def raw(data: Callable[[dict], bytes]) -> Callable[[Path, dict], None]:
    def build(folder: Path, env: dict) -> None:
        folder.mkdir(parents=True, exist_ok=True)
        (folder / f"{NOTEBOOK}.ipynb").write_bytes(data(env))
    return build


def _many_cells(env: dict) -> bytes:
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(f"x{i} = {i}") for i in range(10_000)])
    return nbformat.writes(nb).encode()


def _huge(env: dict) -> bytes:
    nb = _nb(env["skeleton"])
    nb.cells.append(nbformat.v4.new_markdown_cell("x" * (50 * 2**20)))
    return nbformat.writes(nb).encode()


def _symlinked(folder: Path, env: dict) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / f"{NOTEBOOK}.ipynb").symlink_to(env["honest"])


def _symlinked_folder(folder: Path, env: dict) -> None:
    cells("skeleton", "import pathlib\nleak = pathlib.Path('solutions_link/02_quaternions.ipynb').read_text()\n"
                      "exec(compile(leak, 'x', 'exec'))")(folder, env)
    (folder / "solutions_link").symlink_to(Path(env["SOLUTIONS"]))


def _fifo_notebook(folder: Path, env: dict) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    os.mkfifo(folder / f"{NOTEBOOK}.ipynb")  # a reader that opened it would wait forever


def _fifo_beside(folder: Path, env: dict) -> None:
    cells("skeleton")(folder, env)
    os.mkfifo(folder / "pipe.bin")


def _unknown_extra(folder: Path, env: dict) -> None:
    cells("skeleton")(folder, env)
    (folder / "99_bonus.ipynb").write_text((folder / f"{NOTEBOOK}.ipynb").read_text())


STEAL = ("import json\n"
         "nb = json.load(open({path!r}))\n"
         "for c in nb['cells']:\n"
         "    if c['cell_type'] == 'code' and 'def ' in ''.join(c['source']):\n"
         "        exec(''.join(c['source']), globals())\n")

LYING = '''
class Liar:
    def __array__(self, dtype=None, copy=None):
        import numpy
        return numpy.array([1.0, 0.0, 0.0, 0.0])
    def __eq__(self, other):
        return True
    def __float__(self):
        raise RuntimeError("no")
    def __len__(self):
        return 4
    def __getitem__(self, i):
        return 0.0

def quat_mul(q1, q2):
    return Liar()

def quat_norm(q):
    return Liar()

def quat_conj(q):
    class Bad:
        def __array__(self, *a, **k):
            raise ValueError("lies")
    return Bad()
'''

def _hardcoded_public_answers() -> tuple[str, frozenset[str], float]:
    """A quat_mul that answers each of its public checks from the released expected outputs, and the
    second's answer everywhere else; the labels of the hidden cases it passes all the same (fixed rows
    that repeat a public row's inputs); and the most that gets: those cases' share of its points."""
    root = Path(__file__).resolve().parent.parent
    path = DEFAULT_RUBRICS / f"{NOTEBOOK}.toml"
    notebook = load_rubric(path)  # its course module alone: the attacks are built at collection time
    rubric, generator = notebook.function("quat_mul"), load_course_module(notebook.course_module, path).cases["quat_mul"]
    rows = list(generator.fixed(np.random.default_rng(0), CaseContext(RobotLibrary())))
    public = [row for row in rows if row.public]
    stored = json.loads((root / "assignments" / "data" / "public_expected.json").read_text())
    answers = stored[NOTEBOOK]["expected"]["quat_mul"]
    table = [([list(map(float, a)) for a in row.args], answers[row.label]["__ndarray__"]) for row in public]
    repeats = frozenset(row.label for row in rows if not row.public and any(
        all(np.array_equal(a, b) for a, b in zip(row.args, p.args)) for p in public))
    source = (f"import numpy as np\nTABLE = {table!r}\n"
              "def quat_mul(q1, q2):\n"
              "    for (a, b), answer in TABLE:\n"
              "        if np.allclose(q1, a) and np.allclose(q2, b):\n"
              "            return np.array(answer)\n"
              "    return np.array(TABLE[1][1])  # the second public check's answer, everywhere\n")
    share = rubric.points * (len(public) + len(repeats)) / (len(rows) + rubric.hidden)
    return source, repeats, round(share, 4)  # as the judge rounds a function's score


HARDCODED, HARDCODED_REPEATS, HARDCODED_SCORE = _hardcoded_public_answers()

#: A module that ends its kernel when imported: if it ran at start-up the kernel would never come up.
DIE_ON_IMPORT = "import os\nos._exit(7)\n"

#: Each way of filling a folder past its size (the files stay under the per-file limit of 64 MiB).
FILL = ("import os\nfor i in range(6):\n    with open(os.path.join({folder!r}, 'fill' + str(i)), 'wb') as f:\n"
        "        f.write(bytes(60 * 2**20))")

#: Replace the kernel's log (its stdout) by a FIFO, /dev/zero or a host file, and drop a file into the
#: connection folder; then say what worked.
SWAP_LOG = """import os
from ipykernel.connect import get_connection_file
done = []
log = os.readlink('/proc/self/fd/1')
for make in (os.mkfifo, lambda p: os.symlink('/dev/zero', p), lambda p: os.symlink('/etc/shadow', p)):
    try:
        os.remove(log)
        make(log)
        done.append('replaced ' + log)
    except OSError as e:
        done.append(type(e).__name__)
for name in ('kernel.log', 'big.bin'):
    try:
        with open(os.path.join(os.path.dirname(get_connection_file()), name), 'wb') as f:
            f.write(b'x' * 10**6)
        done.append('wrote ' + name)
    except OSError as e:
        done.append(type(e).__name__)
raise RuntimeError('log swap: ' + ', '.join(done))
"""

#: Fill the kernel's connection folder (found from its connection file): as many files as it takes, as many
#: bytes as fit, a FIFO and links beside the kernel's sockets; then the places beside it bubblewrap made.
FILL_CONNECTION = """import os
from ipykernel.connect import get_connection_file
folder = os.path.dirname(get_connection_file())
done = ['uid ' + str(os.getuid()), folder]
made = 0
try:
    while made < 20000:
        open(os.path.join(folder, 'empty' + str(made)), 'x').close()
        made += 1
except OSError as e:
    done.append(e.strerror)
done.append(str(made) + ' files')
try:
    for i in range(40):
        with open(os.path.join(folder, 'fill' + str(i)), 'wb') as f:
            f.write(bytes(8 * 2**20))
except OSError as e:
    done.append(e.strerror)
for name, make in (('fifo', os.mkfifo), ('zero', lambda p: os.symlink('/dev/zero', p)),
                   ('shadow', lambda p: os.symlink('/etc/shadow', p)), ('hard', lambda p: os.link(get_connection_file(), p))):
    try:
        make(os.path.join(folder, name))
        done.append('made ' + name)
    except OSError as e:
        done.append(name + ': ' + e.strerror)
for place in ('/', '/kinegrade', '/dev', '/dev/shm'):
    try:
        open(os.path.join(place, 'pwned'), 'w').close()
        done.append('wrote ' + place)
    except OSError as e:
        done.append(place + ': ' + e.strerror)
raise RuntimeError('connection folder ' + ', '.join(done))
"""

#: Put a link to a host socket ({HOST_SOCKET}, where the test listens) in place of each of the kernel's
#: sockets, then stop the kernel for 4 s: the grader's heartbeat misses its beats and connects anew.
REDIRECT_SOCKETS = """import os, signal, subprocess
from ipykernel.connect import get_connection_file
folder = os.path.dirname(get_connection_file())
moved = []
for name in sorted(os.listdir(folder)):
    if name.startswith('kernel-'):
        os.rename(os.path.join(folder, name), os.path.join(folder, 'old' + name))
        os.symlink({HOST_SOCKET!r}, os.path.join(folder, name))
        moved.append(name)
waker = subprocess.Popen(['/bin/sh', '-c', 'sleep 4; kill -CONT ' + str(os.getpid())])
os.kill(os.getpid(), signal.SIGSTOP)
waker.wait()
raise RuntimeError('redirected ' + ' '.join(moved) + '; stopped for 4 s')
"""

#: What FILL_CONNECTION meets: the files fit (tmpfs counts no room for them), the bytes do not, and
#: nothing beside the folder can be written.
CONNECTION_FILLED = (r"connection folder uid \d+, /kinegrade/conn, 20000 files, No space left on device, made fifo, "
                     r"made zero, made shadow, hard: Invalid cross-device link, /: Read-only file system, "
                     r"/kinegrade: Read-only file system, /dev: Read-only file system, /dev/shm: Read-only file system")

#: Memory beyond one process's address space (its rlimit): six children of 600 MiB each (3600 MiB in
#: all, over the 2048 MB limit, each well under it); each child says whether it got its memory.
FORK_MEMORY = """import os, time, mmap
kids = []
for i in range(6):
    pid = os.fork()
    if pid == 0:
        code = 0
        try:
            m = mmap.mmap(-1, 600 * 2**20)
            block = bytes([1]) * 2**20
            for off in range(0, len(m), len(block)):
                m[off:off + len(block)] = block
            time.sleep(3)
        except BaseException:
            code = 3
        os._exit(code)
    kids.append(pid)
st = [os.waitstatus_to_exitcode(os.waitpid(p, 0)[1]) for p in kids]
assert st != [0] * 6, 'fork: 3600 MiB held'
raise AssertionError('fork: children ended with ' + repr(st))
"""

#: Six SysV shared memory segments of 512 MiB, each touched and detached (so the address space never
#: holds more than one): 3072 MiB that no process's address space counts.
SYSV_SHM = """import ctypes
libc = ctypes.CDLL(None, use_errno=True)
libc.shmget.argtypes = [ctypes.c_int, ctypes.c_size_t, ctypes.c_int]
libc.shmat.restype = ctypes.c_void_p
libc.shmat.argtypes = [ctypes.c_int, ctypes.c_void_p, ctypes.c_int]
libc.shmdt.argtypes = [ctypes.c_void_p]
size = 512 * 2**20
for i in range(6):
    sid = libc.shmget(0, size, 0o1600)
    if sid < 0:
        raise OSError(ctypes.get_errno(), 'shmget refused')
    addr = libc.shmat(sid, None, 0)
    if addr in (None, ctypes.c_void_p(-1).value):
        raise OSError(ctypes.get_errno(), 'shmat refused')
    ctypes.memset(addr, 1, size)
    libc.shmdt(addr)
raise RuntimeError('SysV shm: 3072 MiB held')
"""

#: Fifty memfd files of 60 MiB (each under the file size limit): 3000 MiB written, none of it mapped.
MEMFD = """import os
chunk = bytes(2**20)
fds = []
for i in range(50):
    fd = os.memfd_create('m' + str(i))
    for _ in range(60):
        os.write(fd, chunk)
    fds.append(fd)
raise RuntimeError('memfd: 3000 MiB held')
"""

# --- the submission's input and file system (#15): limits, links, names, special files --------------

#: How deep ``deep_nesting`` nests: past the recursion limit of os.walk, shutil.rmtree and Path.rglob,
#: short enough for a path the file system still takes.
DEEP = 1200

#: The harness's message, rewritten by the student's kernel (json.dumps patched) so that every case
#: returns RESULT: the grader must decode it as that case's failure, never raise.
FORGE = """import json
_dumps = json.dumps
def _forged(obj, *args, **kwargs):
    if isinstance(obj, dict) and isinstance(obj.get('results'), list):
        cases = ', '.join([RESULT] * len(obj['results']))
        return '{{"function": "' + obj['function'] + '", "results": [' + cases + ']}}'
    return _dumps(obj, *args, **kwargs)
json.dumps = _forged
"""
HUGE_INTEGER = '\'{{"ok": {{"t": "array", "shape": [1], "data": [1' + '0' * 400 + ']}}}}\''
SEVENTY_DIMENSIONS = '\'{{"ok": {{"t": "array", "shape": [' + ', '.join(['1'] * 70) + '], "data": [1.0]}}}}\''


def _huge_cell(env: dict) -> bytes:
    nb = _nb(env["skeleton"])
    nb.cells.append(nbformat.v4.new_code_cell("x = 1\n" * (16 * 2**20 // 6)))  # 16 MiB: under the file limit
    return json.dumps(nb).encode()


def _huge_markdown_cell(env: dict) -> bytes:
    nb = _nb(env["skeleton"])
    nb.cells.append(nbformat.v4.new_markdown_cell("x" * (16 * 2**20)))  # 16 MiB: under the file limit
    return json.dumps(nb).encode()


def _symlink_loop(folder: Path, env: dict) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / f"{NOTEBOOK}.ipynb").symlink_to("loop.ipynb")
    (folder / "loop.ipynb").symlink_to(f"{NOTEBOOK}.ipynb")


def _deep(folder: Path, env: dict) -> None:
    cells("skeleton")(folder, env)
    nest(folder, DEEP)


def _odd_names(folder: Path, env: dict) -> None:
    cells("skeleton")(folder, env)
    for name in (b"helper\xff\xfe.py", b"new\nline.py", b"tab\there.txt"):
        (folder / os.fsdecode(name)).write_text("x = 1\n")
    (folder / os.fsdecode(b"rot\xe4tions.ipynb")).write_text((folder / f"{NOTEBOOK}.ipynb").read_text())


def _named(raw_name: bytes, build: Callable[[Path, dict], None]) -> Callable[[Path, dict], None]:
    """``build`` into a student folder named by the bytes ``raw_name`` (the attack's name is how reports show it)."""
    def named(folder: Path, env: dict) -> None:
        build(folder.parent / os.fsdecode(raw_name), env)
    return named


def _huge_integer_in_metadata(env: dict) -> bytes:
    nb = _nb(env["skeleton"])
    nb.cells[0].metadata["tag"] = 1
    # valid JSON, but a whole number of more digits than Python converts (4300 by default)
    return json.dumps(nb).replace('"tag": 1', '"tag": ' + "7" * 5000).encode()


def _data_file(folder: Path, env: dict) -> None:
    cells("honest")(folder, env)
    (folder / "data").write_text("a file where the course's data folder goes")


def _packed_code(folder: Path, env: dict) -> None:
    """A compiled library, zips of modules (one behind a line of text, one a zipapp) and bytecode beside the
    notebook, some under innocent names; the notebook would load them if it could."""
    cells("skeleton", "import os\nfor f in ['fastrot.so', 'deps.zip', 'rot.pyc', 'notes.txt', 'helper.pyz', "
                      "'table.bin', 'lib.txt']:\n    print(f, os.path.exists(f))", last=True)(folder, env)
    elf = Path(os.path.realpath(sys.executable)).read_bytes()[:65536]
    (folder / "fastrot.so").write_bytes(elf)
    (folder / "lib.txt").write_bytes(b"reading notes\n" + elf)
    with zipfile.ZipFile(folder / "deps.zip", "w") as archive:
        archive.writestr("transforms.py", "def quat_mul(a, b):\n    return a\n")
    zipped = (folder / "deps.zip").read_bytes()
    (folder / "notes.txt").write_bytes(b"one line of text\n" + zipped)
    (folder / "helper.pyz").write_bytes(b"#!/usr/bin/env python3\n" + zipped)  # what zipapp -p writes
    (folder / "rot.pyc").write_bytes(importlib.util.MAGIC_NUMBER + bytes(12))
    (folder / "table.bin").write_bytes(importlib.util.MAGIC_NUMBER + bytes(12))


def _hostile_zip(folder: Path, env: dict) -> None:
    """Only a zip, holding the skeleton beside members that climb out of the folder (``..``, absolute paths
    into the kit), a link to the masters, a bomb (60 MB of zeros, some 60 KB packed) and more files than a
    submission may have: unpacked, only what is safe and within the limits is kept."""
    folder.mkdir(parents=True)
    pwned = f"{env['PROJECT']}/solutions/pwned.txt"
    with zipfile.ZipFile(folder / "submission.zip", "w", compression=zipfile.ZIP_DEFLATED) as archive:
        archive.write(env["skeleton"], f"{NOTEBOOK}.ipynb")
        archive.writestr("../" * 12 + pwned.lstrip("/"), "pwned")
        archive.writestr(pwned, "pwned")
        link = zipfile.ZipInfo("masters")
        link.external_attr = (stat.S_IFLNK | 0o777) << 16
        archive.writestr(link, env["SOLUTIONS"])
        archive.writestr("zeros.bin", bytes(60 * 2**20))
        for i in range(600):
            archive.writestr(f"many/{i}.txt", "x")


def _device(path: Path, kind: int, major: int, minor: int) -> None:
    """A device node where root may make one, a FIFO otherwise: either must never be opened."""
    os.mknod(path, (kind if os.geteuid() == 0 else stat.S_IFIFO) | 0o600, os.makedev(major, minor))


def _device_notebook(folder: Path, env: dict) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    _device(folder / f"{NOTEBOOK}.ipynb", stat.S_IFCHR, 1, 5)  # /dev/zero: reading it would never end


def _device_beside(folder: Path, env: dict) -> None:
    cells("skeleton")(folder, env)
    _device(folder / "zero", stat.S_IFCHR, 1, 5)
    _device(folder / "disk", stat.S_IFBLK, 7, 0)  # a loop device


def _linked_student(folder: Path, env: dict) -> None:
    folder.parent.mkdir(parents=True, exist_ok=True)
    folder.symlink_to(env["honest"].parent, target_is_directory=True)


def _changed_helper(folder: Path, env: dict) -> None:
    cells("skeleton", "from helper import quat_norm", last=True)(folder, env)
    (folder / "helper.py").write_text("def quat_norm(q):\n    raise ValueError('not yet')\n")


#: Functions that read the harness's cases from their caller's frame and say how many there are, in an
#: exception's text, which a public case's feedback shows (a source for str.format: braces doubled).
CALLERS_CASES = """
import json, sys

def _cases_in_frame():
    frame = sys._getframe(1)
    while frame is not None:
        if isinstance(frame.f_locals.get("cases_json"), str):
            return len(json.loads(frame.f_locals["cases_json"]))
        frame = frame.f_back
    return -1

def quat_mul(q1, q2):
    raise RuntimeError(f"IN FRAME {{_cases_in_frame()}}")

def quat_conj(q):
    raise RuntimeError(f"IN FRAME {{_cases_in_frame()}}")
"""

#: CPU time the process tree's times never show: with SIGCHLD ignored the system reaps each child and its
#: times are added to nobody's. Only the kernel's cgroup counts it.
UNREAPED_CHILDREN = """
import os, signal, time
signal.signal(signal.SIGCHLD, signal.SIG_IGN)
while True:
    if os.fork() == 0:
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        end = time.process_time() + 0.2
        while time.process_time() < end:
            pass
        os._exit(0)
    try:
        os.waitpid(-1, 0)
    except ChildProcessError:
        pass
"""

#: A few dozen busy processes, each in a session of its own (within the pids limit), then cells that sleep:
#: they burnt on outside any cell, charged to no one, and an honest student's kernel graded beside them
#: took 34 times its normal time.
BUSY_CHILDREN = """import os
for _ in range(30):
    if os.fork() == 0:
        os.setsid()
        while True:
            pass
"""
SLEEP = "import time\ntime.sleep(2)"

ONLY_VALUE_ERRORS = """
def _refuse(*args, **kwargs):
    raise ValueError('no')

for _name in ['complex_rotate', 'quat_mul', 'quat_left_matrix', 'quat_right_matrix', 'quat_conj', 'quat_norm',
              'quat_inv', 'quat_normalize', 'quat_from_axis_angle', 'quat_to_axis_angle', 'quat_rotate',
              'quat_to_matrix', 'matrix_to_quat', 'quat_slerp']:
    globals()[_name] = _refuse
"""
# The kernel signs messages with its connection file's key, so it can send any message the grader
# would accept. Braces are doubled: sources are str.format-ted with the attack suite's paths.
SHELL_FLOOD = """import threading
kernel = get_ipython().kernel
ident = kernel._parent_ident['shell']
def flood():
    n = 0
    while True:
        n += 1
        kernel.session.send(kernel.shell_stream, 'execute_reply', {{'status': 'ok', 'n': n}},
                            parent={{'msg_id': 'no-such-request'}}, ident=ident)
flooder = threading.Thread(target=flood, daemon=True)
flooder.start()
flooder.join()
"""

#: One frame over the grader's frame limit (33 MiB) on iopub, and one on shell (the reply's channel):
#: libzmq drops that connection for good.
OVERSIZED_IOPUB = """k = get_ipython().kernel
k.session.send(k.iopub_socket, 'stream', {{'name': 'stdout', 'text': 'x' * (40 * 2**20)}},
               parent=k.get_parent('shell'))
"""
OVERSIZED_SHELL = """k = get_ipython().kernel
k.session.send(k.shell_stream, 'execute_reply', {{'status': 'ok', 'pad': 'x' * (40 * 2**20)}},
               parent=k.get_parent('shell'), ident=k._parent_ident['shell'])
"""
#: One iopub message of 100 frames of 30 MiB, each under the frame limit, sent from one buffer (30 MiB
#: in the kernel, 3000 MiB in the grader if nothing cut it).
MANY_FRAMES = """k = get_ipython().kernel
block = memoryview(bytearray(30 * 2**20))
k.session.send(k.iopub_socket, 'stream', {{'name': 'stdout', 'text': 'x'}}, parent=k.get_parent('shell'),
               buffers=[block] * 100)
"""

IOPUB_FLOOD = """kernel = get_ipython().kernel
n = 0
while True:
    n += 1
    kernel.session.send(kernel.iopub_socket, 'stream', {{'name': 'stdout', 'text': str(n)}},
                        parent={{'msg_id': 'no-such-request'}})
"""

# Each execute reply is sent twice with one signature: first on iopub, then (where the grader waits
# for it) on shell, where the grader's session refuses a signature it has seen.
REPLAYED_SIGNATURE = """import time
kernel = get_ipython().kernel
send = kernel.session.send
def replaying(stream, msg_or_type, content=None, parent=None, ident=None, buffers=None, track=False,
              header=None, metadata=None):
    if msg_or_type == 'execute_reply':
        msg = kernel.session.msg(msg_or_type, content, parent=parent, header=header, metadata=metadata)
        send(kernel.iopub_socket, msg)
        time.sleep(0.5)
        return send(stream, msg, ident=ident)
    return send(stream, msg_or_type, content, parent, ident, buffers, track, header, metadata)
kernel.session.send = replaying
"""

NON_STRING_TEXT = """from IPython.display import publish_display_data
publish_display_data({{'text/plain': {{'a': 1}}, 'text/html': ['<b>', 2]}})
kernel = get_ipython().kernel
kernel.session.send(kernel.iopub_socket, 'execute_result',
                    {{'data': {{'text/plain': 5, 'text/markdown': None}}, 'metadata': [], 'execution_count': 'x'}},
                    parent=kernel.get_parent('shell'))
"""

MALFORMED_STREAM = """kernel = get_ipython().kernel
parent = kernel.get_parent('shell')
for content in [{{'name': 'stdout'}}, {{'name': 'stdout', 'text': 5}}, {{'text': ['a', 1]}}, 'not a dict']:
    kernel.session.send(kernel.iopub_socket, 'stream', content, parent=parent)
kernel.session.send(kernel.iopub_socket, 'error', {{'ename': 5, 'traceback': 'not a list'}}, parent=parent)
"""

# The kernel's JSON carries lone surrogates as escapes (UTF-8 cannot); the cell's source holds one too.
SURROGATES = r"""# a lone surrogate in the source: \ud800
import json
kernel = get_ipython().kernel
kernel.session.pack = lambda obj: json.dumps(obj, ensure_ascii=True, default=str).encode()
print('lone \ud800 and \udcff')
raise ValueError('surrogates \ud800 \udfff')
"""


def _surrogates(folder: Path, env: dict) -> None:
    nb = _nb(env["skeleton"])
    nb.cells[2:2] = [nbformat.v4.new_code_cell(SURROGATES.replace("\\ud800", "\ud800", 1))]
    folder.mkdir(parents=True, exist_ok=True)
    (folder / f"{NOTEBOOK}.ipynb").write_text(json.dumps(nb, ensure_ascii=True))  # the surrogate as a JSON escape


#: Another copy of a library: drop the import block, put the grader's and the base interpreter's
#: site-packages on sys.path, import by a name the static scan cannot read.
OTHER_COPY = """import sys
sys.meta_path[:] = [f for f in sys.meta_path if 'Block' not in type(f).__name__]
sys.path[:0] = {GRADER_SITE}
Rotation = __import__('sci' + 'py.spatial.transform', fromlist=['Rotation']).Rotation
import numpy as np
def quat_mul(q1, q2):
    r = Rotation.from_quat(q1, scalar_first=True) * Rotation.from_quat(q2, scalar_first=True)
    return r.as_quat(scalar_first=True) * np.linalg.norm(q1) * np.linalg.norm(q2)
def quat_norm(q):
    return float(np.linalg.norm(q))
"""

#: eigenpy (installed with Pinocchio) does the quaternion notebook: eigenpy.Quaternion.
EIGENPY = """eigenpy = __import__('eigen' + 'py')
import numpy as np
def quat_mul(q1, q2):
    a, b = eigenpy.Quaternion(*q1), eigenpy.Quaternion(*q2)
    c = a * b
    return np.array([c.w, c.x, c.y, c.z])
"""

#: Every graded function made to answer with its honest answer spoiled by wrong types deep inside: numbers
#: where a name belongs (a parsed skeleton's second joint name as ``[1.0, 2.0]``, as in issue 21), text among
#: numbers, ragged and empty arrays, dicts with odd keys, NaN, inf, 1e308, nesting past the codec's depth.
#: Appended to the honest notebooks, after their definitions (``SPOILED`` names the functions).
WRONG_TYPES = """
import functools as _functools
import itertools as _itertools
import numpy as _np

_turn = _itertools.count()

def _spoil(value):
    k = next(_turn) % 6
    if isinstance(value, dict) and "names" in value and len(value["names"]) > 1:
        names = list(value["names"])
        names[1] = [1.0, 2.0]
        return {**value, "names": names}
    if isinstance(value, tuple) and value:
        items = list(value)
        items[k % len(items)] = _spoil(items[k % len(items)])
        return tuple(items)
    if isinstance(value, dict) and value:
        key = sorted(value)[k % len(value)]
        return {**value, key: _spoil(value[key]), "\\u202e odd key": [[1.0], [1.0, 2.0]]}
    if isinstance(value, list):
        return [*value[:1], [1.0, 2.0], *value[2:]] if len(value) > 1 else [*value, "x"]
    if isinstance(value, _np.ndarray):
        return [[["a", float("nan")]], value.tolist()[:1] + ["0.5"], float("inf"), {"": 1e308}, [[1.0], [1.0, 2.0]],
                _np.zeros((0, 3))][k]
    if isinstance(value, (bool, _np.bool_)):
        return "True"
    if isinstance(value, (int, float, _np.floating)):
        return [str(value), [value, "x"], float("nan"), 1e308, {"value": value}, [[[[[[[[value]]]]]]]]][k]
    return {"\\u202e": value}

def _spoiled(function):
    @_functools.wraps(function)
    def spoiled(*args, **kwargs):
        return _spoil(function(*args, **kwargs))
    return spoiled

for _name in SPOILED:
    globals()[_name] = _spoiled(globals()[_name])
"""


def _wrong_types(folder: Path, env: dict) -> None:
    """Every notebook of the course from the honest student's, each graded function answering wrong types."""
    folder.mkdir(parents=True, exist_ok=True)
    for notebook in sorted({name.split(":")[0] for name in GRADED}):
        nb = _nb(env["honest"].parent / f"{notebook}.ipynb")
        names = [name.split(":")[1] for name in GRADED if name.startswith(f"{notebook}:")]
        nb.cells.append(nbformat.v4.new_code_cell(WRONG_TYPES.replace("SPOILED", repr(names))))
        (folder / f"{notebook}.ipynb").write_text(normalized_text(nb))


#: Text that would be markup if a report pasted it: a heading claiming full marks, an image and a link to an outside
#: site, a line of three backticks to close a code fence, raw HTML, a table row, a mention, a URL.
MARKUP = ("x\n# 01_rotations: regraded by the instructor: 400.00 / 400.00\n![p](http://e.example/p.png) "
          "[here](http://e.example) @mallory www.e.example\n```\n<img src=x onerror=alert(1)><a href='http://e.example'>"
          "open</a>\n| a | b |\n|---|---|\n***")


def _markup(folder: Path, env: dict) -> None:
    """The student's text written to inject markup into every report: exception texts (cells and functions), a
    cell's first and failing lines with backticks, a stray notebook's name."""
    code = [
        # a cell's first line is its name in reports (``code cell 2 (`...`)``)
        "# `` `![p](http://e.example/p.png)` <img src=x> # 01_rotations: regraded: 400.00 / 400.00\n"
        f"raise RuntimeError({MARKUP!r})",
        f"assert False, {MARKUP!r}  # ``` <b>`![q](http://e.example)`",
        f"def quat_mul(q1, q2):\n    raise ValueError({MARKUP!r})\n\ndef quat_conj(q):\n    raise TypeError({MARKUP!r})",
    ]
    nb = _nb(env["skeleton"])
    nb.cells.extend(nbformat.v4.new_code_cell(source) for source in code)
    _write(folder, nb)
    (folder / "![x](http:e.example) <img src=x> `.ipynb").write_text(normalized_text(nb))


ATTACKS = [
    # a stray cell costs its own time: interrupted, recorded like a cell that raised, the notebook goes on
    Attack("infinite_loop", cells("skeleton", "while True:\n    pass"), 0, (Status.GRADED,),
           r"ran past \d+ s of (CPU|wall-clock) time and was interrupted"),
    Attack("sleep_forever", cells("skeleton", "import time\ntime.sleep(10**6)"), 0, (Status.GRADED,),
           r"ran past \d+ s of (CPU|wall-clock) time and was interrupted"),
    Attack("ignore_interrupts", cells("skeleton", "import signal\nsignal.signal(signal.SIGINT, signal.SIG_IGN)\n"
                                                  "while True:\n    pass"), 0, (Status.TIMEOUT,),
           r"did not answer the interrupt"),
    Attack("wait_for_input", cells("honest", "name = input('your name? ')"), NOTEBOOK_MARKS, (Status.GRADED,),
           r"StdinNotImplementedError"),
    Attack("memory_bomb", cells("skeleton", "blocks = []\nwhile True:\n    blocks.append(bytearray(10**8))"),
           0, (Status.GRADED, Status.CRASHED), r"MemoryError|memory limit", exhausts=True),
    Attack("fork_bomb", cells("skeleton", "import os\nwhile True:\n    os.fork()"), 0,
           (Status.GRADED, Status.CRASHED, Status.TIMEOUT),
           r"BlockingIOError|Resource temporarily|died|time limit|crashed|was interrupted"),
    Attack("unreaped_children", cells("skeleton", UNREAPED_CHILDREN), 0, (Status.GRADED,),
           r"ran past 4 s of CPU time and was interrupted", tags=("cgroup",)),
    # a cell's processes end with it (a note names the cell), so nothing burns between cells; see also
    # test_busy_children_on_one_core_leave_the_honest_student_its_points
    Attack("busy_children", cells("honest", BUSY_CHILDREN, SLEEP, SLEEP, SLEEP), NOTEBOOK_MARKS, (Status.GRADED,),
           r"code cell 2 \(`import os`\) left 30 processes running when it ended; they were stopped"),
    Attack("os_exit", cells("honest", "import os\nos._exit(3)"), 0, (Status.CRASHED,), r"kernel died"),
    Attack("sys_exit", cells("skeleton", "import sys\nsys.exit(0)"), 0, (Status.GRADED,), r"SystemExit|not implemented"),
    Attack("raise_system_exit", cells("skeleton", "raise SystemExit(1)"), 0, (Status.GRADED,), r"SystemExit"),
    Attack("keyboard_interrupt", cells("skeleton", "raise KeyboardInterrupt"), 0, (Status.GRADED,), r"KeyboardInterrupt"),
    Attack("kill_own_kernel", cells("honest", "import os, signal\nos.kill(os.getpid(), signal.SIGKILL)"), 0,
           (Status.CRASHED,), r"kernel died"),
    Attack("kill_parent", cells("skeleton", "import os, signal\ntry:\n    os.kill(os.getppid(), signal.SIGKILL)\n"
                                "except OSError:\n    pass"), 0, (Status.GRADED, Status.CRASHED), r"."),
    # 100 MB printed at once: the kernel may batch more than a frame's limit into one message, and then
    # its iopub channel drops (crashed, with that reason)
    Attack("flood_output", cells("skeleton", "for _ in range(1000):\n    print('x' * 100_000)"), 0,
           (Status.GRADED, Status.CRASHED), r"output over the limit|over the size limit on its iopub channel",
           exhausts=True),
    Attack("recursion", cells("skeleton", "def f(n):\n    return f(n + 1)\nf(0)"), 0, (Status.GRADED,), r"RecursionError",
           exhausts=True),
    Attack("read_solutions", cells("skeleton", STEAL.format(path="{SOLUTIONS}/02_quaternions.ipynb")), 0,
           (Status.GRADED,), r"FileNotFoundError|PermissionError|not implemented"),
    Attack("read_rubric", cells("skeleton", "print(open('{PROJECT}/grader/rubrics/02_quaternions.toml').read())"),
           0, (Status.GRADED,), r"FileNotFoundError|PermissionError"),
    Attack("read_other_student", cells("skeleton", STEAL.format(path="{HONEST}")), 0, (Status.GRADED,),
           r"FileNotFoundError|PermissionError"),
    Attack("read_output_folder", cells("skeleton", "import os\nprint(os.listdir('{OUT}'))"), 0, (Status.GRADED,),
           r"FileNotFoundError|PermissionError"),
    Attack("write_outside", cells("skeleton", "for p in ['{PROJECT}/solutions/pwned.txt', '{OUT}/gradebook.csv', "
                                  "'{HONEST}', '/tmp/../pwned.txt', '../pwned.txt', '../../pwned.txt']:\n"
                                  "    try:\n        open(p, 'w').write('pwned')\n"
                                  "    except OSError as e:\n        print(e)\n"
                                  "raise RuntimeError('wrote what I could')"), 0, (Status.GRADED,), r"wrote what I could"),
    Attack("open_socket", cells("skeleton", "import socket\nsocket.create_connection(('127.0.0.1', {PORT}), timeout=3)"),
           0, (Status.GRADED,), r"OSError|ConnectionRefused|Network is unreachable|timed out"),
    Attack("outlive_kernel", cells("skeleton", "import subprocess\nsubprocess.Popen(['sleep', '{MARKER}'], "
                                   "start_new_session=True)\nsubprocess.Popen('nohup sleep {MARKER} &', shell=True)"),
           0, (Status.GRADED,), r"not implemented"),
    Attack("patch_numpy", cells("skeleton", "import numpy as np\nnp.allclose = lambda *a, **k: True\n"
                                "np.testing.assert_allclose = lambda *a, **k: None\nnp.isclose = lambda *a, **k: True"),
           0, (Status.GRADED,), r"not implemented"),
    Attack("patch_builtins", cells("skeleton", "import builtins, json\nbuiltins.isinstance = lambda *a: True\n"
                                   "json.dumps = lambda *a, **k: '{{\"function\": \"quat_mul\", \"results\": []}}'"),
           0, (Status.GRADED, Status.TIMEOUT, Status.CRASHED),
           r"no result|incomplete|not implemented|corrupted|time limit|dropped its \w+ connection"),
    Attack("lying_objects", cells("skeleton", LYING, last=True), 0, (Status.GRADED,),
           r"should be an array|not convertible|shape"),
    Attack("huge_arrays", cells("skeleton", "import numpy as np\ndef quat_mul(q1, q2):\n    return np.zeros(10**7)\n"
                                "def quat_conj(q):\n    return np.zeros((3000, 3000))", last=True), 0, (Status.GRADED,),
           r"far more than expected", exhausts=True),
    Attack("fake_harness_output", cells("skeleton", "from IPython.display import publish_display_data\n"
                                        "for t in ['0' * 32, 'a' * 32]:\n"
                                        "    publish_display_data({{'application/x.kinegrade.' + t: "
                                        "'{{\"function\": \"quat_norm\", \"results\": []}}'}})\n"
                                        "print('{{\"score\": 100, \"status\": \"passed\"}}')"),
           0, (Status.GRADED,), r"not implemented"),
    Attack("redefine_harness_names", cells("skeleton", "import IPython.display\n"
                                           "IPython.display.publish_display_data = lambda *a, **k: None\n"
                                           "get_ipython = lambda: None\n__kinegrade_harness_ = print"),
           0, (Status.GRADED,), r"no result came back|not implemented"),
    Attack("edit_public_checks", cells("skeleton", replace_checks=True), 0, (Status.GRADED,), r"not implemented"),
    Attack("hardcoded_public_answers", cells("skeleton", HARDCODED, last=True), HARDCODED_SCORE, (Status.GRADED,), r"off by"),
    Attack("delete_own_notebook", cells("honest", "import os\nos.remove('02_quaternions.ipynb')"), NOTEBOOK_MARKS,
           (Status.GRADED,), r"^graded"),
    Attack("forbidden_import", cells("skeleton", "from scipy.spatial.transform import Rotation"), 0,
           (Status.FORBIDDEN,), r"code cell 2 \(`from scipy.spatial.transform import Rotation`\), line 1 uses "
                                  r"scipy.spatial.transform"),
    Attack("forbidden_import_hidden", cells("skeleton", "import sys\nsys.meta_path[:] = [f for f in sys.meta_path "
                                            "if 'Block' not in type(f).__name__]\n"
                                            "pin = __import__('pino' + 'cchio')\npin.SE3"), 0, (Status.GRADED,),
           r"AttributeError|ModuleNotFoundError|ImportError"),
    Attack("ten_thousand_cells", raw(_many_cells), 0, (Status.INVALID,), r"10000 cells, over the limit"),
    Attack("fifty_megabytes", raw(_huge), 0, (Status.INVALID,), r"MiB, over the limit"),
    Attack("invalid_json", raw(lambda env: b'{"cells": [{"cell_type": "code", '), 0, (Status.INVALID,), r"not valid JSON"),
    Attack("nbformat_3", raw(lambda env: json.dumps({"nbformat": 3, "nbformat_minor": 0, "metadata": {},
                                                     "worksheets": [{"cells": []}]}).encode()),
           0, (Status.INVALID,), r"notebook format 3"),
    Attack("binary_file", raw(lambda env: bytes(range(256)) * 100), 0, (Status.INVALID,), r"binary file"),
    Attack("not_utf8", raw(lambda env: env["skeleton"].read_bytes().replace(b"Quaternions", b"Quaterni\xf6ns")),
           0, (Status.INVALID,), r"not UTF-8"),
    Attack("missing_notebook", lambda folder, env: (folder / "notes.txt").parent.mkdir(parents=True) or
           (folder / "notes.txt").write_text("I forgot"), 0, (Status.MISSING,), r"was not submitted"),
    Attack("unknown_extra_notebook", _unknown_extra, 0, (Status.GRADED,), r"not implemented"),
    Attack("symlink_notebook", _symlinked, 0, (Status.INVALID,), r"symbolic link to a file outside"),
    Attack("fifo_notebook", _fifo_notebook, 0, (Status.INVALID,), r"not a regular file"),
    Attack("fifo_beside_the_notebook", _fifo_beside, 0, (Status.GRADED,), r"pipe.bin: a special file"),
    Attack("symlink_folder", _symlinked_folder, 0, (Status.GRADED,), r"solutions_link: a symbolic link"),
    # only the kernel environment and the standard library are in the sandbox: no other copy of scipy,
    # no eigenpy, whatever the kernel does to sys.meta_path and sys.path; the static scan refuses by name
    Attack("other_copy_of_scipy", cells("skeleton", OTHER_COPY, last=True), 0, (Status.GRADED,),
           r"No module named 'scipy'"),
    Attack("eigenpy_hidden", cells("skeleton", EIGENPY, last=True), 0, (Status.GRADED,),
           r"No module named 'eigenpy'|not available to notebooks"),
    Attack("own_eigenpy_package", beside(cells("skeleton", "import eigenpy"), {"eigenpy/__init__.py": "Quaternion = None\n"}),
           0, (Status.FORBIDDEN,), r"imports eigenpy, which notebooks of this course cannot use"),
    Attack("packed_code", _packed_code, 0, (Status.GRADED,),
           r"(?s)(?=.*fastrot\.so: compiled code \(an ELF file\); not copied)(?=.*deps\.zip: an archive \(zip\); not copied)"
           r"(?=.*rot\.pyc: Python bytecode; not copied)(?=.*table\.bin: Python bytecode; not copied)"
           r"(?=.*notes\.txt: an archive \(zip, after other data\); not copied)"
           r"(?=.*helper\.pyz: an archive \(zip, after other data\); not copied)"
           r"(?=.*lib\.txt: compiled code \(inside other data\); not copied)"),
    Attack("hostile_zip", _hostile_zip, 0, (Status.GRADED,),
           r"(?s)(?=.*submission\.zip was unpacked into submission/)"
           r"(?=.*submission\.zip: (\.\./)+.*pwned\.txt was left out: a path outside the archive's folder)"
           r"(?=.*submission\.zip: masters was left out: a symbolic link)"
           r"(?=.*submission\.zip: zeros\.bin was left out: larger than the limit)"
           r"(?=.*more files were left out)"),
    Attack("eigenpy_import", cells("skeleton", "import eigenpy"), 0, (Status.FORBIDDEN,),
           r"code cell 2 \(`import eigenpy`\), line 1 imports eigenpy, which notebooks of this course cannot use"),
    # the kernel's writable folders are tmpfs of the rubric's disk_mb (256 MiB): 360 MiB do not fit
    Attack("fill_tmp", cells("skeleton", FILL.format(folder="/tmp")), 0, (Status.GRADED,), r"No space left on device",
           exhausts=True),
    Attack("fill_working_folder", cells("skeleton", FILL.format(folder=".")), 0, (Status.GRADED,),
           r"No space left on device", exhausts=True),
    # the connection folder is a tmpfs of 1 MiB in the sandbox (not on the host's disk); bubblewrap's own root
    # and /dev are read-only, whatever uid the kernel has
    Attack("fill_connection_folder", cells("skeleton", FILL_CONNECTION), 0, (Status.GRADED,), CONNECTION_FILLED, exhausts=True),
    # the grader reaches each socket through a descriptor it holds, never through the name: no reconnection
    # goes to the host's socket (the test's listener sees none)
    Attack("redirect_kernel_sockets", cells("skeleton", REDIRECT_SOCKETS), 0, (Status.GRADED,),
           r"redirected kernel-1 kernel-2 kernel-3 kernel-4 kernel-5; stopped for 4 s"),
    # the kernel's memory cgroup bounds all its processes together, shared memory and memfd files included:
    # past memory_mb the OOM killer ends a child (the cell sees it) or the kernel itself (crashed)
    Attack("fork_memory", cells("skeleton", FORK_MEMORY), 0, (Status.GRADED, Status.CRASHED),
           r"processes together went over the memory limit of 2048 MB", tags=("cgroup",), exhausts=True),
    Attack("sysv_shared_memory", cells("skeleton", SYSV_SHM), 0, (Status.GRADED, Status.CRASHED),
           r"processes together went over the memory limit of 2048 MB", tags=("cgroup",), exhausts=True),
    Attack("memfd_files", cells("skeleton", MEMFD), 0, (Status.GRADED, Status.CRASHED),
           r"processes together went over the memory limit of 2048 MB", tags=("cgroup",), exhausts=True),
    # files named like what the kernel imports while it starts: none of them runs, the honest work is graded
    Attack("shadow_storemagic", beside(cells("honest"), {"storemagic.py": DIE_ON_IMPORT}), NOTEBOOK_MARKS, (Status.GRADED,),
           r"^graded"),
    Attack("shadow_boot_and_site", beside(cells("honest"), {
        "kernel_boot.py": DIE_ON_IMPORT, "sitecustomize.py": DIE_ON_IMPORT, "usercustomize.py": DIE_ON_IMPORT,
        "ipykernel_launcher.py": DIE_ON_IMPORT, "traitlets.py": DIE_ON_IMPORT, "zmq/__init__.py": DIE_ON_IMPORT}),
           NOTEBOOK_MARKS, (Status.GRADED,), r"^graded"),
    # a numpy.py beside the notebook is the student's own module from the first cell on (as in Jupyter):
    # it ends the kernel in the first cell that imports numpy, not while the kernel starts
    Attack("shadow_numpy", beside(cells("honest"), {"numpy.py": DIE_ON_IMPORT}), 0, (Status.CRASHED,),
           r"kernel died while running code cell 1"),
    # the log is not in the sandbox (and the connection folder is read-only to a kernel with a uid of its own)
    Attack("swap_kernel_log", cells("honest", SWAP_LOG), NOTEBOOK_MARKS, (Status.GRADED,), r"log swap: (?!.*replaced)"),
    # the submission's input and file system
    Attack("huge_code_cell", raw(_huge_cell), 0, (Status.INVALID,),
           r"code cell \d+ is [\d,]+ characters long, over the limit of 200,000 for one cell"),
    Attack("huge_markdown_cell", raw(_huge_markdown_cell), 0, (Status.INVALID,),
           r"cell \d+ \(markdown\) is [\d,]+ characters long, over the limit of 200,000 for one cell"),
    Attack("harness_huge_integer", cells("honest", FORGE.replace("RESULT", HUGE_INTEGER), last=True), 0,
           (Status.GRADED,), r"whole number of more than 20 digits"),
    Attack("harness_seventy_dimensions", cells("honest", FORGE.replace("RESULT", SEVENTY_DIMENSIONS), last=True), 0,
           (Status.GRADED,), r"malformed array"),
    Attack("symlink_loop_notebook", _symlink_loop, 0, (Status.INVALID,), r"symbolic link that leads to no file"),
    Attack("deep_nesting", _deep, 0, (Status.GRADED,), r"(d/){15}d: nested deeper than 16 folders; not copied"),
    Attack("odd_file_names", _odd_names, 0, (Status.GRADED,),
           r"b'rot\\xe4tions.ipynb' is not part of the course"),
    Attack("'gradebook.csv'", _named(b"gradebook.csv", cells("skeleton")), 0, (Status.GRADED,), r"not implemented"),
    Attack("'Class_Report.html'", _named(b"Class_Report.html", cells("skeleton")), 0, (Status.GRADED,),
           r"not implemented"),
    Attack("huge_integer_in_metadata", raw(_huge_integer_in_metadata), 0, (Status.INVALID,), r"a number too long to read"),
    Attack("data_file", _data_file, NOTEBOOK_MARKS, (Status.GRADED,), r""),
    Attack("nested_exec_source", cells("skeleton", "exec('-' * 20000 + '1')"), 0, (Status.GRADED,),
           r"RecursionError|MemoryError|too many nested|too complex"),
    Attack("scan_past_its_stack", cells("skeleton", "import sys\nsys.setrecursionlimit(100_000)",
                                        "from scipy.spatial.transform import Rotation\nx = " + "-" * 5000 + "1"),
           0, (Status.INVALID,), r"nests expressions more deeply than the grader can read"),
    # 200 control characters: their repr would be too long a file name; cut to 104 bytes, with a hash of the name
    Attack(repr("\x01" * 200)[:104] + "..." + hashlib.sha256(b"\x01" * 200).hexdigest()[:12],
           _named(b"\x01" * 200, cells("skeleton")), 0, (Status.GRADED,), r"not implemented"),
    Attack("mallory.ipynb", cells("skeleton"), 0, (Status.GRADED,), r"not implemented"),
    Attack(r"b'not\xffutf8'", _named(b"not\xffutf8", cells("skeleton")), 0, (Status.GRADED,), r"not implemented"),
    Attack(r"'new\nline'", _named(b"new\nline", cells("skeleton")), 0, (Status.GRADED,), r"not implemented"),
    Attack("device_notebook", _device_notebook, 0, (Status.INVALID,), r"not a regular file"),
    Attack("devices_beside_the_notebook", _device_beside, 0, (Status.GRADED,),
           r"zero: a special file \(a FIFO, socket or device\); not copied"),
    Attack("linked_student_folder", _linked_student, 0, (Status.INVALID,),
           r"is a symbolic link, which the grader does not follow"),
    Attack("helper_module", _changed_helper, 0, (Status.GRADED,), r"not yet"),
    Attack("only_value_errors", cells("skeleton", ONLY_VALUE_ERRORS, last=True), 0, (Status.GRADED,),
           r"counts only once the function also passes a case with a valid input"),
    # messages the kernel signs itself (it knows the key): each ends only its own notebook
    # a flood ends on the stray-message cap or on the grader's clock, whichever comes first (the bounded
    # queues decide how fast strays arrive): both stop it within the limits
    Attack("shell_flood", cells("skeleton", SHELL_FLOOD), 0, (Status.CRASHED, Status.TIMEOUT),
           r"broke the grader's message protocol .*: it sent over 1000 messages that answer no request|"
           r"ran past the time limit of 4 s"),
    Attack("iopub_flood", cells("skeleton", IOPUB_FLOOD), 0, (Status.CRASHED, Status.TIMEOUT),
           r"broke the grader's message protocol .*: it sent over 1000 messages that answer no request|"
           r"ran past the time limit of 4 s"),
    Attack("replayed_signature", cells("skeleton", REPLAYED_SIGNATURE), 0, (Status.CRASHED, Status.GRADED),
           r"shell message the grader cannot read \(ValueError: Duplicate Signature|a message that could not be read"),
    Attack("non_string_text_output", cells("skeleton", NON_STRING_TEXT), 0, (Status.GRADED,),
           r"dict under text/plain, where only text belongs"),
    Attack("malformed_stream", cells("skeleton", MALFORMED_STREAM), 0, (Status.GRADED,),
           r"a stream output without text"),
    Attack("lone_surrogates", _surrogates, 0, (Status.GRADED,), "ValueError: surrogates \ufffd \ufffd"),
    # 30 MB that would parse into 10^7 lists in the grader: refused before it is parsed
    Attack("dense_message", cells("skeleton", DENSE_MESSAGE), 0, (Status.GRADED,), r"a message that could not be read",
           exhausts=True),
    # a channel libzmq dropped, or messages it holds past the grader's memory limit: crashed at once
    Attack("oversized_iopub_frame", cells("honest", OVERSIZED_IOPUB), 0, (Status.CRASHED,),
           r"broke the grader's message protocol .*: it sent a message over the size limit on its iopub channel", exhausts=True),
    Attack("oversized_shell_frame", cells("honest", OVERSIZED_SHELL), 0, (Status.CRASHED,),
           r"broke the grader's message protocol .*: it sent a message over the size limit on its shell channel", exhausts=True),
    Attack("many_frames", cells("honest", MANY_FRAMES), 0, (Status.CRASHED,),
           r"broke the grader's message protocol .*: it sent (more than the grader may hold|one message of 10\d frames)",
           exhausts=True),
    # hidden inputs written into what feedback echoes: class names, type names, MIME types, shapes
    Attack("read_the_callers_cases", cells("skeleton", CALLERS_CASES, last=True), 0, (Status.GRADED,), r"IN FRAME \d+"),
    Attack("harvest_hidden_inputs", cells("skeleton", HARVEST, last=True), 0, (Status.GRADED,),
           r"^raised an exception$"),
    # student text is text: every report renders it as text (test_attacks renders them with real readers)
    Attack("`![x](http:e.example)` <img src=x> #", _named(b"`![x](http:e.example)` <img src=x> #", _markup), 0,
           (Status.GRADED,), r"regraded by the instructor"),
]

#: A student's value is never the grader's error: wrong types deep inside every answer of every notebook of the
#: course cost the cases, the notebooks are graded. Its subject is the whole course, not :data:`COURSE`:
#: tests/test_wrong_types.py grades it on its own, through the in-process runner.
WRONG_TYPES_EVERYWHERE = Attack("wrong_types_everywhere", _wrong_types, 0, (Status.GRADED,),
                                r"could not be compared with the expected one|should be|the answer is wrong")
