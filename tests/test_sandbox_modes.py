"""The sandbox never switches off silently: `--sandbox auto|bubblewrap|none` (and KINEGRADE_SANDBOX), a
probe that tells "not installed" from "user namespaces blocked", and `grade` refusing to go on without
bubblewrap unless asked. Each condition is faked with what is on PATH."""
from __future__ import annotations

import json
import os
import shutil

import pytest

from grader.cli import main
from grader.engine.sandbox import Sandbox, probe_bubblewrap
from grader.errors import SandboxUnavailableError

UID_MAP = "bwrap: setting up uid map: Permission denied"


@pytest.fixture
def no_bwrap(tmp_path, monkeypatch):
    """A PATH on which there is no bwrap."""
    empty = tmp_path / "empty-bin"
    empty.mkdir()
    monkeypatch.setenv("PATH", str(empty))


@pytest.fixture
def blocked_bwrap(tmp_path, monkeypatch):
    """A bwrap that fails as Ubuntu's AppArmor makes it fail on GitHub's runners."""
    folder = tmp_path / "fake-bin"
    folder.mkdir()
    fake = folder / "bwrap"
    fake.write_text(f"#!/bin/sh\necho '{UID_MAP}' >&2\nexit 1\n")
    fake.chmod(0o755)
    monkeypatch.setenv("PATH", f"{folder}{os.pathsep}{os.environ['PATH']}")


def test_probe_says_not_installed_and_how_to_install(no_bwrap):
    problem = probe_bubblewrap()
    assert "not installed" in problem and "apt-get install bubblewrap" in problem
    assert "apparmor" not in problem.lower()


def test_probe_says_user_namespaces_are_blocked_and_gives_the_apparmor_fix(blocked_bwrap):
    problem = probe_bubblewrap()
    assert "installed but may not create user namespaces" in problem and UID_MAP in problem
    assert "sudo sysctl -w kernel.apparmor_restrict_unprivileged_userns=0" in problem
    assert "bwrap-userns-restrict" in problem and "not installed" not in problem


@pytest.mark.parametrize("mode", ["auto", "bubblewrap"])
def test_grading_refuses_without_a_working_bubblewrap(blocked_bwrap, mode):
    with pytest.raises(SandboxUnavailableError, match="--sandbox none"):
        Sandbox.detect(mode)


def test_none_is_plain_kernels_on_request_and_check_may_fall_back(blocked_bwrap):
    assert Sandbox.detect("none").kind == "none"
    fallback = Sandbox.detect("auto", fallback=True)
    assert fallback.kind == "none" and UID_MAP in fallback.reason
    with pytest.raises(SandboxUnavailableError):
        Sandbox.detect("bubblewrap", fallback=True)  # asked for by name: never a fallback


def test_grade_refuses_before_grading_with_an_actionable_message(no_bwrap, tmp_path, layout, capsys):
    out = tmp_path / "out"
    code = main(["grade", str(layout.examples / "ada_complete" / "02_quaternions.ipynb"), "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 1 and "not installed" in err and "--sandbox none" in err
    assert not list(out.glob("*/result.json"))


def test_the_environment_variable_chooses_the_mode(blocked_bwrap, tmp_path, layout, capsys, monkeypatch):
    monkeypatch.setenv("KINEGRADE_SANDBOX", "bubblewrap")
    assert main(["grade", str(layout.examples / "ada_complete"), "--out", str(tmp_path / "o")]) == 1
    assert "setting up uid map" in capsys.readouterr().err
    monkeypatch.setenv("KINEGRADE_SANDBOX", "sometimes")
    assert main(["grade", str(layout.examples / "ada_complete"), "--out", str(tmp_path / "o")]) == 2
    assert "KINEGRADE_SANDBOX='sometimes'" in capsys.readouterr().err


@pytest.mark.slow
def test_check_on_your_own_code_falls_back_with_one_quiet_line(no_bwrap, layout, capsys):
    assert main(["check", str(layout.examples / "ada_complete" / "02_quaternions.ipynb")]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert [line for line in err if "sandbox" in line] == [
        "note: running without a sandbox (bubblewrap (bwrap) is not installed: install it (Debian or Ubuntu: "
        "sudo apt-get install bubblewrap; Fedora: sudo dnf install bubblewrap)); fine for checking your own notebooks"]
    assert not any("warning" in line for line in err)


@pytest.mark.slow
def test_result_and_summary_show_the_sandbox_used(tmp_path, layout, capsys, sandbox_option):
    out = tmp_path / "out"
    assert main(["grade", str(layout.examples / "ada_complete" / "02_quaternions.ipynb"), "--out", str(out),
                 *sandbox_option]) == 0
    kind = sandbox_option[1]
    assert f"sandbox: {kind}" in capsys.readouterr().out
    data = json.loads((out / "ada_complete" / "result.json").read_text())
    assert data["extra_data"]["sandbox"] == kind == data["extra_data"]["result_key"]["sandbox"]


def test_the_shipped_workflow_grades_with_bubblewrap_after_the_apparmor_fix(layout):
    text = (layout.root / ".github/workflows/grade-class.yml").read_text()
    assert "sudo sysctl -w kernel.apparmor_restrict_unprivileged_userns=0" in text
    assert text.index("apparmor_restrict_unprivileged_userns=0") < text.index("kinegrade grade")
    assert "--sandbox bubblewrap" in text


def test_fake_binaries_are_really_on_path(blocked_bwrap):
    assert shutil.which("bwrap").endswith("fake-bin/bwrap")
