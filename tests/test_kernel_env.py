"""The students' kernel environment: made by `make install` (`kinegrade kernel-env`) from the `kernel` extra, at
the grader's versions, with nothing of the grader's; `grade` refuses to run without it (or with a stale one) and
says how to make it."""
from __future__ import annotations

import importlib.metadata as metadata
import json
import shutil

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

from grader.cli import main
from grader.engine.kernel_env import MARKER, find_kernel_env, kernel_requirements, pinned_versions

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib


@pytest.fixture(scope="module")
def env():
    return find_kernel_env()


def installed(env) -> dict[str, str]:
    site = [str(p) for p in env.prefix.glob("lib*/python*/site-packages")]
    return {canonicalize_name(d.metadata["Name"]): d.version for d in metadata.distributions(path=site)}


def test_the_kernel_packages_are_listed_once_in_pyproject(layout):
    listed = tomllib.loads((layout.root / "pyproject.toml").read_text())["project"]["optional-dependencies"]["kernel"]
    assert {Requirement(r).name for r in listed} == {"numpy", "matplotlib", "ipykernel"}
    assert [str(r) for r in kernel_requirements()] == listed


def test_the_kernel_environment_holds_the_kernel_packages_at_the_graders_versions_and_nothing_of_the_graders(env):
    there = installed(env)
    assert {"numpy", "matplotlib", "ipykernel"} <= set(there)
    for name in ("numpy", "matplotlib", "ipykernel", "ipython", "pyzmq"):
        assert there[name] == metadata.version(name), name
    assert not set(there) & {"scipy", "pin", "cmeel", "example-robot-data", "kinegrade", "nbclient", "pytest", "pip"}
    assert not env.modules & {"scipy", "pinocchio", "eigenpy", "example_robot_data", "grader", "nbclient", "pip"}
    assert env.python.is_relative_to(env.prefix)


def test_grade_without_a_kernel_environment_says_exactly_how_to_make_it(tmp_path, layout, capsys, monkeypatch,
                                                                          sandbox_option):
    monkeypatch.setenv("KINEGRADE_KERNEL_ENV", str(tmp_path / "nowhere"))
    out = tmp_path / "out"
    code = main(["grade", str(layout.examples / "ada_complete"), "--out", str(out), *sandbox_option])
    err = capsys.readouterr().err
    assert code == 1 and "Traceback" not in err
    assert f"there is no kernel environment at {tmp_path / 'nowhere'}: make it with `kinegrade kernel-env`" in err
    assert "`make install`" in err
    assert not list(out.glob("*/result.json"))


@pytest.mark.slow  # seconds of computing: make test-fast leaves it out
def test_a_kernel_environment_of_other_versions_is_refused(tmp_path, env, layout, capsys, monkeypatch, sandbox_option):
    stale = tmp_path / "stale"
    shutil.copytree(env.prefix, stale, symlinks=True)
    marker = json.loads((stale / MARKER).read_text())
    marker["versions"]["numpy"] = "1.0.0"
    (stale / MARKER).write_text(json.dumps(marker))
    monkeypatch.setenv("KINEGRADE_KERNEL_ENV", str(stale))
    code = main(["grade", str(layout.examples / "ada_complete"), "--out", str(tmp_path / "out"), *sandbox_option])
    err = capsys.readouterr().err
    assert code == 1
    assert f"numpy 1.0.0 there, {pinned_versions()['numpy']} here" in err and "`kinegrade kernel-env`" in err


def test_kernel_env_check_says_whether_it_matches(env, capsys, monkeypatch, tmp_path):
    assert main(["kernel-env", "--check"]) == 0
    assert f"the kernel environment at {env.prefix} matches" in capsys.readouterr().out
    monkeypatch.setenv("KINEGRADE_KERNEL_ENV", str(tmp_path / "nowhere"))
    assert main(["kernel-env", "--check"]) == 1
    assert "there is no kernel environment" in capsys.readouterr().err


def _top_modules_by_path_objects(distributions) -> frozenset[str]:
    """The top-level names as importlib's path objects give them (``dist.files``): the reference for the fast
    reading of RECORD."""
    names = set()
    for dist in distributions:
        for file in dist.files or ():
            parts = file.parts
            if "site-packages" in parts[:-1]:  # a path object again only for what is stripped: one per file costs seconds
                file = type(file)(*parts[len(parts) - parts[::-1].index("site-packages"):])
                parts = file.parts
            if not parts:
                continue
            top = parts[0] if len(parts) > 1 else file.name.split(".")[0]
            if top.isidentifier() and top != "__pycache__" and (len(parts) > 1 or file.suffix in (".py", ".so", ".pyd")):
                names.add(top)
    return frozenset(names)


def test_top_modules_read_from_record_are_those_of_the_installed_files(env):
    """Over every distribution of the grader's environment and the kernel's (quoted paths, cmeel's nested
    site-packages, scripts outside the package folders): the same names as from ``dist.files``."""
    from grader.engine.kernel_env import top_modules

    site = [str(p) for p in env.prefix.glob("lib*/python*/site-packages")]
    for dists in (list(metadata.distributions()), list(metadata.distributions(path=site))):
        assert len(dists) > 3
        # the reference once per distribution (path objects for every file take seconds): the names of all of
        # them together are the union of each one's
        references = {dist: _top_modules_by_path_objects([dist]) for dist in dists}
        for dist, reference in references.items():  # one by one, so that a difference names its distribution
            assert top_modules([dist]) == reference, dist.metadata["Name"]
        assert top_modules(dists) == frozenset().union(*references.values())
