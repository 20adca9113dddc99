"""The grader's own process stays under 1 GiB on the largest submission the rubric allows: a notebook just
under the size limit, made of code cells just under the cell length limit (before the limit, one huge
cell made the import scan alone take several GiB); and on a kernel that sends one message of many
frames (libzmq would hold all of it in the grader)."""
from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import nbformat
import pytest
from attacks import MANY_FRAMES

from grader.notebooks import LoaderLimits
from grader.rubric import KernelLimits

pytestmark = pytest.mark.slow

NOTEBOOK = "02_quaternions"
GIB = 2**30

MEASURE = textwrap.dedent('''
    import json, sys
    from pathlib import Path
    from grader.course.registry import load_course
    from grader.engine.sandbox import Sandbox
    from grader.grade import GradingContext, GradingOptions, grade_student
    from grader.layout import Layout

    layout = Layout.discover(sys.argv[1])
    sandbox = Sandbox.detect(sys.argv[3], fallback=sys.argv[3] == "auto")
    ctx = GradingContext(load_course(layout), GradingOptions(layout, sandbox, seed="memory", cell_timeout=20,
                                                             only=("02_quaternions",)))
    def peak_kib():
        # this process's own peak: VmHWM is its memory's, begun at its exec; ru_maxrss would be the test process's
        # peak if that was higher when it started this one (Linux keeps it across fork and exec)
        return next(int(line.split()[1]) for line in open("/proc/self/status") if line.startswith("VmHWM:"))

    before = peak_kib()
    result = grade_student(ctx, "largest", Path(sys.argv[2]))
    nb = result.notebooks[0]
    print(json.dumps({"before_kib": before, "peak_kib": peak_kib(),
                      "status": str(nb.status), "score": nb.score, "max_score": nb.max_score, "message": nb.message}))
''')


def largest_allowed(honest: nbformat.NotebookNode) -> bytes:
    """``honest`` with code cells of just under ``cell_chars`` characters appended until the file is just
    under ``notebook_mb``: one statement per line, the costliest source for the import scan, which parses
    the body of a cell magic as Python too; the kernel only writes it to a file (``%%writefile``), so
    that the notebook runs in seconds."""
    limits = KernelLimits()
    line, magic = "x = 1\n", "%%writefile -a bulk.py\n"
    source = magic + line * ((limits.cell_chars - len(magic)) // len(line))
    nb = nbformat.from_dict(json.loads(json.dumps(honest)))
    size = len(json.dumps(nb).encode())
    cell_bytes = len(json.dumps(nbformat.v4.new_code_cell(source)).encode()) + 2
    while size + cell_bytes < limits.notebook_mb * 2**20 - 4096:
        nb.cells.append(nbformat.v4.new_code_cell(source))
        size += cell_bytes
    rest = limits.notebook_mb * 2**20 - 4096 - len(json.dumps(nb).encode()) - 200
    nb.cells.append(nbformat.v4.new_code_cell(magic + line * (rest // len(json.dumps(line)[1:-1]))))
    raw = json.dumps(nb).encode()  # one string per source, not nbformat's list of lines: more code per byte
    assert limits.notebook_mb * 2**20 - 64 * 1024 < len(raw) <= limits.notebook_mb * 2**20
    return raw


def measure(folder: Path, layout, sandbox_option, timeout: float = 600) -> dict:
    """Grade ``folder`` in a process of its own; its result's status and message, and its peak memory."""
    done = subprocess.run([sys.executable, "-c", MEASURE, str(layout.root), str(folder), sandbox_option[1]],
                          capture_output=True, text=True, env={**os.environ, "PYTHONPATH": str(layout.root)},
                          timeout=timeout)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_the_grader_stays_under_one_gib_on_the_largest_allowed_notebook(tmp_path, layout, sandbox_option):
    folder = tmp_path / "largest"
    folder.mkdir()
    (folder / f"{NOTEBOOK}.ipynb").write_bytes(largest_allowed(nbformat.read(
        layout.examples / "ada_complete" / f"{NOTEBOOK}.ipynb", 4)))
    measured = measure(folder, layout, sandbox_option, timeout=1800)
    assert measured["status"] == "graded", measured["message"]
    assert measured["score"] == measured["max_score"]
    assert measured["peak_kib"] * 1024 < GIB, measured  # VmHWM is in KiB


def test_one_cell_over_the_limit_is_invalid_and_never_parsed(tmp_path, layout, sandbox_option):
    """The notebook that took several GiB: one code cell of 16 MiB, refused before the import scan."""
    folder = tmp_path / "huge_cell"
    folder.mkdir()
    nb = nbformat.read(layout.examples / "ada_complete" / f"{NOTEBOOK}.ipynb", 4)
    nb.cells.append(nbformat.v4.new_code_cell("x = 1\n" * (16 * 2**20 // 6)))
    (folder / f"{NOTEBOOK}.ipynb").write_text(json.dumps(nb))
    measured = measure(folder, layout, sandbox_option)
    assert measured["status"] == "invalid"
    assert "characters long, over the limit of 200,000 for one cell" in measured["message"]
    assert measured["peak_kib"] * 1024 < GIB, measured


@pytest.mark.parametrize("where", ["metadata", "output"])
def test_a_notebook_dense_with_json_values_is_refused_before_it_is_parsed(tmp_path, layout, sandbox_option, where):
    """20 MiB of empty objects, in the notebook's metadata or in a saved output: parsed, they took the grader
    to 9 GiB. Refused by their count before anything parses them."""
    folder = tmp_path / "dense"
    folder.mkdir()
    nb = nbformat.read(layout.examples / "ada_complete" / f"{NOTEBOOK}.ipynb", 4)
    pad = "[" + "{}," * ((KernelLimits().notebook_mb * 2**20 - 200_000) // 3) + "{}]"
    if where == "metadata":
        nb.metadata["pad"] = "PAD"
    else:
        nb.cells[2].outputs = [nbformat.v4.new_output("display_data", data={"application/json": {"pad": "PAD"}})]
    (folder / f"{NOTEBOOK}.ipynb").write_text(json.dumps(nb).replace('"PAD"', pad, 1))
    measured = measure(folder, layout, sandbox_option)
    assert measured["status"] == "invalid" and "JSON values" in measured["message"], measured
    assert measured["peak_kib"] * 1024 < GIB, measured


def test_a_notebook_just_under_the_json_value_limit_is_graded_under_one_gib(tmp_path, layout, sandbox_option):
    folder = tmp_path / "dense"
    folder.mkdir()
    nb = nbformat.read(layout.examples / "ada_complete" / f"{NOTEBOOK}.ipynb", 4)
    nb.metadata["pad"] = "PAD"
    raw = json.dumps(nb)
    room = LoaderLimits().max_values - sum(raw.count(c) for c in ",:[{") - 10
    pad = "[" + "{}," * (room // 2 - 2) + "{}]"  # each {} with its comma: two separators
    (folder / f"{NOTEBOOK}.ipynb").write_text(raw.replace('"PAD"', pad, 1))
    measured = measure(folder, layout, sandbox_option)
    assert measured["status"] == "graded", measured["message"]
    assert measured["score"] == measured["max_score"]
    assert measured["peak_kib"] * 1024 < GIB, measured


def test_one_message_of_many_frames_is_cut_before_the_grader_holds_a_gib(tmp_path, layout, sandbox_option):
    """One iopub message of 100 frames of 30 MiB from one buffer (each frame under the frame limit): libzmq
    would hold 3000 MiB of it in the grader before its first frame could be read. The grader's memory
    watch cuts the channel first, and the notebook ends as crashed."""
    folder = tmp_path / "many_frames"
    folder.mkdir()
    nb = nbformat.read(layout.examples / "ada_complete" / f"{NOTEBOOK}.ipynb", 4)
    nb.cells[2:2] = [nbformat.v4.new_code_cell(MANY_FRAMES.format())]
    (folder / f"{NOTEBOOK}.ipynb").write_text(json.dumps(nb))
    measured = measure(folder, layout, sandbox_option)
    assert measured["status"] == "crashed", measured["message"]
    assert re.search(r"it sent (more than the grader may hold|one message of 10\d frames)", measured["message"])
    assert measured["peak_kib"] * 1024 < GIB, measured
