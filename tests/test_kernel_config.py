"""One kernel configuration: what the launcher writes is exactly what the boot script reads."""
from __future__ import annotations

import ast
import dataclasses
import json
from pathlib import Path

import pytest

from grader.engine import kernel_boot
from grader.engine.kernel import KernelConfig
from grader.rubric import KernelLimits


def test_the_config_object_and_the_boot_scripts_schema_agree():
    assert tuple(f.name for f in dataclasses.fields(KernelConfig)) == kernel_boot.CONFIG_KEYS
    assert set(KernelLimits().rlimits()) == set(kernel_boot.LIMITS)
    for key in kernel_boot.CONFIG_KEYS:  # every key is documented in the boot script's docstring
        assert f"\n    {key} " in kernel_boot.__doc__


def test_the_boot_script_reads_what_the_launcher_writes():
    config = KernelConfig(KernelLimits(memory_mb=512).rlimits(), 60001, ("pinocchio", "scipy.spatial.transform"),
                          ("numpy", "helpers"), True, "/kinegrade/submission", ("mpl_toolkits.mplot3d.axes3d._Quaternion",))
    read = kernel_boot.read_config(config.to_json())
    assert read == {"limits": KernelLimits(memory_mb=512).rlimits(), "uid": 60001,
                    "forbidden": ["pinocchio", "scipy.spatial.transform"], "allowed": ["helpers", "numpy"],
                    "pid_namespace": True,
                    "workspace": "/kinegrade/submission", "forbidden_names": ["mpl_toolkits.mplot3d.axes3d._Quaternion"]}
    assert read["limits"]["memory_bytes"] == 512 * 2**20
    # the CPU rlimit of each process is a backstop at twice the notebook's budget, which the grader enforces
    assert read["limits"]["cpu_seconds"] == 2 * KernelLimits().cpu_seconds


@pytest.mark.parametrize("data,pattern", [
    ({"limits": {}, "uid": None, "forbidden": []},
     "needs exactly limits, uid, forbidden, allowed, pid_namespace, workspace, forbidden_names"),
    ({"limits": {}, "uid": None, "forbidden": [], "allowed": [], "pid_namespace": False, "workspace": None,
      "forbidden_names": [], "extra": 1}, "needs exactly"),
    ({"limits": {"stack_bytes": 1}, "uid": None, "forbidden": [], "allowed": [], "pid_namespace": False,
      "workspace": None, "forbidden_names": []}, "unknown limits stack_bytes"),
])
def test_a_configuration_off_the_schema_stops_the_kernel(data, pattern):
    with pytest.raises(SystemExit, match=pattern):
        kernel_boot.read_config(json.dumps(data))


def test_the_boot_script_imports_nothing_of_the_grader():
    tree = ast.parse(Path(kernel_boot.__file__).read_text(encoding="utf-8"))
    imported = {alias.name.split(".")[0] for node in ast.walk(tree) if isinstance(node, ast.Import) for alias in node.names}
    imported |= {node.module.split(".")[0] for node in ast.walk(tree)
                 if isinstance(node, ast.ImportFrom) and node.module and not node.level}
    assert not any(isinstance(node, ast.ImportFrom) and node.level for node in ast.walk(tree))
    assert "grader" not in imported
    assert imported <= {"__future__", "gc", "json", "os", "pathlib", "pkgutil", "resource", "shutil", "sys",
                        "sysconfig", "collections", "importlib", "zlib",
                        "typing", "ipykernel"}


CELL_NAMES = '''
import ipykernel.compiler as compiler, zlib
text = "x = 1  # " + "é" * 5000
name = compiler.get_file_name(text)
assert name.endswith(f"{zlib.crc32(text.encode(), compiler.get_tmp_hash_seed())}.py"), name
assert compiler.get_file_name(text + " ") != name
'''


@pytest.mark.slow
@pytest.mark.sandbox
def test_the_kernel_names_cells_by_a_c_hash_of_their_text(tmp_path, layout, rubrics, sandbox):
    """ipykernel's pure-Python murmur2 of every cell's text (seconds of a grading's harness cells) is replaced at
    boot by CRC-32: names still differ with the text; the second notebook shows a failing cell is noticed."""
    import nbformat

    from grader.engine.execute import run_notebook
    from grader.engine.kernel import prepare_kernel
    from grader.model.cases import Case

    rubric = rubrics["02_quaternions"]
    errors = []
    for i, source in enumerate((CELL_NAMES, "assert False, 'noticed'")):
        (tmp_path / f"student{i}").mkdir()
        launch, _ = prepare_kernel(sandbox, rubric, tmp_path / f"student{i}", layout.data, tmp_path / f"run{i}")
        nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(source)])
        run = run_notebook(nb, rubric, {"quat_norm": [Case("x", ([3.0, 4.0, 0.0, 0.0],))]}, sandbox, launch)
        errors.append([(e.ename, e.evalue) for e in run.cell_errors])
    assert errors == [[], [("AssertionError", "noticed")]]
