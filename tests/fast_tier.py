"""The fast tier is honest: a test not marked ``slow`` that starts a kernel or a process fails, saying what
it started (a pytest plugin, loaded by conftest.py; tests/test_fast_tier.py proves it).

While such a test runs (its setup, call and teardown, session fixtures it is the first to ask for
included) every kernel launch (jupyter_client's local provisioner, which every kernel of the kit goes
through) and every multiprocessing process start (a batch's worker pool) is noted, and the phase's
report is failed with the notes. Nothing is blocked: the work goes on, so a session fixture made for
the wrong test is still right for the next. Tests whose subject is not the kernel grade through the
in-process runner (``helpers.run_in_process``) and with ``--jobs 1`` instead.
"""
from __future__ import annotations

import functools
from collections.abc import Callable, Iterator
from multiprocessing.process import BaseProcess
from typing import Any

import pytest
from jupyter_client.provisioning.local_provisioner import LocalProvisioner

#: What the test running now started (cleared as each of its phases is reported).
_started: list[str] = []

#: (owner, attribute, what it starts): the seams every kernel and every worker process goes through.
SEAMS: tuple[tuple[Any, str, str], ...] = (
    (LocalProvisioner, "launch_kernel", "a kernel"),
    (BaseProcess, "start", "a process (a worker pool's, or multiprocessing's)"),
)


def _noting(what: str, real: Callable[..., Any]) -> Callable[..., Any]:
    @functools.wraps(real)
    def noted(*args: Any, **kwargs: Any) -> Any:
        _started.append(what)
        return real(*args, **kwargs)
    return noted


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item: pytest.Item, nextitem: pytest.Item | None) -> Iterator[None]:
    if item.get_closest_marker("slow"):
        yield
        return
    with pytest.MonkeyPatch.context() as patch:
        for owner, name, what in SEAMS:
            patch.setattr(owner, name, _noting(what, getattr(owner, name)))
        yield
    _started.clear()


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo[None]) -> Iterator[None]:
    outcome = yield
    if not _started:
        return
    report = outcome.get_result()
    started = ", ".join(f"{what} ({_started.count(what)}x)" for what in dict.fromkeys(_started))
    _started.clear()
    if not report.passed:  # already failed or skipped: the failure it has says more
        return
    report.outcome = "failed"
    report.longrepr = (f"{item.nodeid} is not marked slow but its {call.when} started {started}: mark it "
                       f"@pytest.mark.slow, or grade with the in-process runner (helpers.run_in_process) and "
                       f"--jobs 1 (docs/development.md, 'The fast tier')")
