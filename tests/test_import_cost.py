"""The command line imports what a command uses, when it uses it: ``import grader.cli`` and ``kinegrade --help``
load none of the libraries of grading (nbformat and its validator's jsonschema, packaging, psutil, numpy, scipy,
matplotlib, Pinocchio, nbclient, jupyter_client), each of which costs tens to hundreds of milliseconds of every
command-line start (docs/development.md, "Import cost")."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap

import pytest

#: Libraries that a bare ``import grader.cli`` or ``--help`` has no use for (top-level module names).
HEAVY = ("nbformat", "jsonschema", "fastjsonschema", "packaging", "psutil", "numpy", "scipy", "matplotlib", "PIL",
         "pinocchio", "example_robot_data", "nbclient", "jupyter_client", "zmq", "tornado", "IPython", "tqdm",
         "markdown_it")

#: In a fresh interpreter: the top-level modules loaded after ``import grader.cli``, after ``--help``, and after
#: importing the engine's executor (which uses nbformat, nbclient, ...: the probe must see them).
PROBE = textwrap.dedent('''
    import contextlib, io, json, sys

    def loaded():
        return sorted({m.partition(".")[0] for m in sys.modules})

    import grader.cli
    seen = {"import": loaded()}
    with contextlib.redirect_stdout(io.StringIO()) as out:
        code = grader.cli.main(["--help"])
    assert code == 0 and "usage: kinegrade" in out.getvalue(), (code, out.getvalue()[:200])
    seen["help"] = loaded()
    import grader.engine.execute
    seen["engine"] = loaded()
    print(json.dumps(seen))
''')


@pytest.fixture(scope="module")
def loaded() -> dict[str, list[str]]:
    done = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("after", ["import", "help"])
def test_the_command_line_loads_no_grading_library_before_a_command_needs_it(loaded, after):
    assert "grader" in loaded[after]
    assert sorted(set(HEAVY) & set(loaded[after])) == []


def test_the_probe_sees_a_library_that_is_imported(loaded):
    """The check above can fail: once the engine's executor is imported, the probe lists its libraries."""
    assert {"nbformat", "jsonschema", "nbclient", "jupyter_client", "packaging", "psutil"} <= set(loaded["engine"])


#: Run in a student's copy: ``kinegrade check`` up to its kernel's launch, which prints what is loaded by then and
#: ends the process (no kernel starts).
CHECK_PROBE = textwrap.dedent('''
    import json, os, sys
    from jupyter_client.provisioning.local_provisioner import LocalProvisioner

    async def launched(self, cmd, **kwargs):
        print(json.dumps(sorted({m.partition(".")[0] for m in sys.modules})), flush=True)
        os._exit(0)

    LocalProvisioner.launch_kernel = launched
    import grader.cli
    sys.exit(grader.cli.main(["check", sys.argv[1]]))
''')


@pytest.mark.slow  # runs `check` (bubblewrap's probe too) up to its kernel's launch
def test_a_students_check_loads_no_plotting_or_grading_stack_before_its_kernel_starts(tmp_path, layout):
    """In a student's copy (the notebook and the course's data/, no solutions/), ``check`` judges by the stored
    public outputs: nothing it loads before its kernel starts is a library it does not use then."""
    shutil.copy(layout.examples / "ada_complete" / "01_rotations.ipynb", tmp_path)
    shutil.copytree(layout.data, tmp_path / "data")
    done = subprocess.run([sys.executable, "-c", CHECK_PROBE, str(tmp_path / "01_rotations.ipynb")], cwd=tmp_path,
                          env={**os.environ, "KINEGRADE_ROOT": str(tmp_path)}, capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0 and done.stdout.strip(), done.stderr
    loaded = set(json.loads(done.stdout.strip().splitlines()[-1]))
    assert {"grader", "numpy", "nbformat", "nbclient", "jupyter_client", "IPython"} <= loaded  # what it uses
    assert sorted(loaded & {"matplotlib", "PIL", "scipy", "pinocchio", "example_robot_data", "tqdm",
                            "markdown_it"}) == []
