"""What `check` says predicts the grade, for every bug the kit knows: each classic mistake (tests/mistakes.py),
each buggy implementation of real code (tests/real_bugs.py) and each real BVH reader's or FK's bug
(tests/bvh_real_bugs.py) loses points in the grade (test_fairness, test_bvh_families), and so must fail a public
case: a student who has it hears so from check, not first from the grade.

Judged in this process on the public cases alone (`grade --public-only`, which test_check_predicts_grade shows
check equals), the bugs being the kit's own trusted code.
"""
from __future__ import annotations

import pytest
from bvh_real_bugs import BUGS
from mistakes import MISTAKES
from real_bugs import BUGGY
from test_fairness import functions_of

from grader.grade import GradingContext, GradingOptions, grade_in_process

pytestmark = pytest.mark.slow  # seconds of computing (notebook 05's solvers on their public targets)

KNOWN = ([(m[0], m[1], m[2], m[3]) for m in MISTAKES]
         + [(v.name, v.notebook, v.function, v.source) for v in BUGGY]
         + [(f"{family}: {what} ({function})", "04_character_animation", function, cell)
            for family, rows in BUGS.items() for function, what, cell in rows])


@pytest.fixture(scope="module")
def public(layout, sandbox, course):
    return GradingContext(course, GradingOptions(layout, sandbox, seed="check-fails-known-bugs", public_only=True))


@pytest.mark.parametrize("name,notebook,function,edit", KNOWN, ids=[k[0] for k in KNOWN])
def test_check_fails_each_known_bug_that_the_grade_fails(public, layout, name, notebook, function, edit):
    (result,) = grade_in_process(public, "student", functions_of(layout, "ada_complete", notebook, edit), notebook,
                                 (function,))
    assert result.score < result.max_score, (
        f"{name}: check passes all {len(result.cases)} public cases of {function}, yet the grade takes points for it:"
        " add a public case of the kind of hidden case it fails")


def test_the_master_passes_every_public_case_it_is_checked_by(public, layout):
    """The reference (ada's complete notebooks) keeps full marks on the public cases the bugs fail."""
    for notebook in sorted({k[1] for k in KNOWN}):
        for result in grade_in_process(public, "student", functions_of(layout, "ada_complete", notebook), notebook):
            assert result.score == result.max_score, (notebook, result.name,
                                                      [c.label for c in result.cases if not c.passed])
