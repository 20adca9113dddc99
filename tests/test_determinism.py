"""The same commit gives the same answer: under the ``ci`` profile (``make test``, ``.ci/run``) a hypothesis
test draws the same examples on every run, and no example database carries one run's failures into the next."""
from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st


def _drawn() -> list[object]:
    seen: list[object] = []

    @settings(settings.get_profile("ci"), max_examples=30)
    @given(st.lists(st.binary(max_size=8)), st.floats(allow_nan=True))
    def collect(names, number):
        seen.append((names, repr(number)))

    collect()
    return seen


def test_the_ci_profile_draws_the_same_examples_every_run():
    first = _drawn()
    assert len(first) >= 30 and first == _drawn()
    ci = settings.get_profile("ci")
    assert ci.derandomize and ci.database is None and ci.deadline is None
