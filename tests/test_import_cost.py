"""The command line imports what a command uses, when it uses it: ``import grader.cli`` and ``kinegrade --help``
load none of the libraries of grading (nbformat and its validator's jsonschema, packaging, psutil, numpy, scipy,
matplotlib, Pinocchio, nbclient, jupyter_client), each of which costs tens to hundreds of milliseconds of a
student's ``kinegrade check`` (docs/development.md, "Import cost")."""
from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import pytest

#: Libraries that a bare ``import grader.cli`` or ``--help`` has no use for (top-level module names).
HEAVY = ("nbformat", "jsonschema", "fastjsonschema", "packaging", "psutil", "numpy", "scipy", "matplotlib", "PIL", "pinocchio",
         "example_robot_data", "nbclient", "jupyter_client", "zmq", "tornado", "IPython", "tqdm", "markdown_it")

PROBE = textwrap.dedent('''
    import contextlib, io, json, sys
    import grader.cli
    loaded = {"import": sorted({m.partition(".")[0] for m in sys.modules})}
    with contextlib.redirect_stdout(io.StringIO()) as out:
        code = grader.cli.main(["--help"])
    assert code == 0 and "usage: kinegrade" in out.getvalue(), (code, out.getvalue()[:200])
    loaded["help"] = sorted({m.partition(".")[0] for m in sys.modules})
    print(json.dumps(loaded))
''')


@pytest.fixture(scope="module")
def loaded() -> dict[str, list[str]]:
    """The top-level modules loaded in a fresh interpreter after ``import grader.cli``, then after ``--help``."""
    done = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("after", ["import", "help"])
def test_the_command_line_loads_no_grading_library_before_a_command_needs_it(loaded, after):
    assert "grader" in loaded[after]
    assert sorted(set(HEAVY) & set(loaded[after])) == []


def test_the_probe_sees_a_library_that_is_imported(loaded):
    """The probe's check can fail: the same interpreter, importing the grader's notebook reader's library,
    lists it."""
    done = subprocess.run([sys.executable, "-c", "import sys, grader.cli, grader.engine.execute; "
                           "import json; print(json.dumps(sorted({m.partition('.')[0] for m in sys.modules})))"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert {"nbformat", "jsonschema", "nbclient", "jupyter_client", "packaging"} <= set(json.loads(done.stdout))
