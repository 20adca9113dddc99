"""The fast tier starts no kernel and no process: tests/fast_tier.py fails a test not marked slow that does,
shown here on a test file of its own run by pytest with that plugin alone."""
from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

TESTS = Path(__file__).resolve().parent

CASES = textwrap.dedent('''
    import asyncio
    import contextlib
    import multiprocessing

    import pytest
    from jupyter_client.provisioning.local_provisioner import LocalProvisioner


    def nothing():
        pass


    def start_a_process():
        process = multiprocessing.get_context("fork").Process(target=nothing)
        process.start()
        process.join()


    def start_a_kernel():
        """Through the seam every kernel goes through, with nothing to launch: no kernel really starts."""
        with contextlib.suppress(Exception):
            asyncio.run(LocalProvisioner.launch_kernel(LocalProvisioner.__new__(LocalProvisioner), ["true"]))


    @pytest.fixture(scope="session")
    def pool():
        start_a_process()


    def test_fast_but_starts_a_process():
        start_a_process()


    def test_fast_but_starts_a_kernel():
        start_a_kernel()


    def test_fast_but_its_session_fixture_starts_a_process(pool):
        pass


    @pytest.mark.slow
    def test_slow_may_start_both():
        start_a_process()
        start_a_kernel()


    def test_fast_and_starts_nothing():
        pass


    def test_fast_and_fails_on_its_own():
        start_a_process()
        assert False, "its own failure"
''')


def test_a_fast_test_that_starts_a_kernel_or_a_process_fails_and_says_what(tmp_path):
    (tmp_path / "test_cases.py").write_text(CASES)
    (tmp_path / "pytest.ini").write_text("[pytest]\nmarkers =\n    slow: slow\n")
    # that plugin alone: no other installed plugin is loaded (hypothesis's, xdist's, randomly's: their imports were
    # most of this run's time)
    env = {**os.environ, "COLUMNS": "500", "PYTEST_DISABLE_PLUGIN_AUTOLOAD": "1",
           "PYTHONPATH": os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")])}
    done = subprocess.run([sys.executable, "-m", "pytest", "-p", "fast_tier", "-p", "no:cacheprovider", "-rA", "test_cases.py"],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    out = done.stdout
    assert done.returncode == 1, out
    for test in ("test_fast_but_starts_a_process", "test_fast_but_starts_a_kernel"):
        assert f"FAILED test_cases.py::{test} - test_cases.py::{test} is not marked slow but its call started" in out
    assert "test_fast_but_starts_a_kernel is not marked slow but its call started a kernel (1x)" in out
    assert ("ERROR test_cases.py::test_fast_but_its_session_fixture_starts_a_process - test_cases.py::"
            "test_fast_but_its_session_fixture_starts_a_process is not marked slow but its setup started a process") in out
    assert "PASSED test_cases.py::test_slow_may_start_both" in out
    assert "PASSED test_cases.py::test_fast_and_starts_nothing" in out
    assert "FAILED test_cases.py::test_fast_and_fails_on_its_own - AssertionError: its own failure" in out
    assert "2 passed" in out and "3 failed" in out and "1 error" in out
