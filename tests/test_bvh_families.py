"""Notebook 04's hidden families for the BVH files people have (issue 23 items 3 and 4), and public cases with
teeth (issue 24 item 1).

The text styles are pure transforms of clean clips (``bvh_variant``): what a file says is unchanged, which
the kit's own BVH reader (grader/course/bvh_independent.py) and PyPI's ``bvh`` both confirm. Each new
family kills a mutant of the masters, or a bug of real code (tests/bvh_real_bugs.py), that none of the
function's other cases kill. The public cases alone kill every classic single mistake that any case kills.
"""
from __future__ import annotations

import numpy as np
import pytest
from bvh import Bvh
from bvh_real_bugs import BUGS, PUBLIC_RULES
from family_kills import kill_matrix, kills_only_by

from grader.course.bvh_independent import INDEPENDENT
from grader.course.character_animation import TEXT_STYLES, bvh_text, bvh_variant, random_motion, random_skeleton
from grader.grade import GradingContext, GradingOptions
from grader.model.cases import Case
from grader.model.values import Raised

NOTEBOOK = "04_character_animation"
#: The layouts of channels files have besides six root channels and three rotations per joint.
LAYOUTS = ("positions_after", "root_rotations_only", "few_rotations", "two_end_sites")
#: Every family this work added, by tag; the cases without any of these tags are the old ones.
FAMILIES = (*TEXT_STYLES, *LAYOUTS, "near", "list")


def read(text: str):
    return INDEPENDENT["parse_bvh"](Case("", (text,)), None)


def clean_clips(seed: int) -> list[str]:
    rng = np.random.default_rng(seed)
    clips = []
    for kwargs in ({}, {"root": "positions last", "positions_below_root": True, "positions_after": True},
                   {"root": "rotations only", "rotation_counts": (1, 2)}, {"end_sites": 2}, {"chain": True}):
        skeleton = random_skeleton(rng, int(rng.integers(3, 9)), **kwargs)
        clips.append(bvh_text(skeleton, random_motion(rng, skeleton, int(rng.integers(0, 4))), float(rng.uniform(0.005, 0.05))))
    return clips


@pytest.mark.parametrize("style", TEXT_STYLES)
def test_each_text_style_says_what_the_clean_clip_says(style):
    """The independent reader reads the same skeleton, motion and frame time from a clip in every style (names
    prefixed for the namespaced style), and the text really is written differently."""
    for seed in range(4):
        for clip in clean_clips(seed):
            styled = bvh_variant(clip, style)
            assert styled != clip
            (skeleton, motion, dt), (skeleton_s, motion_s, dt_s) = read(clip), read(styled)
            names = [f"mixamorig:{n}" for n in skeleton["names"]] if style == "namespaced names" else skeleton["names"]
            assert skeleton_s["names"] == names and skeleton_s["parents"] == skeleton["parents"]
            assert skeleton_s["channels"] == skeleton["channels"]
            assert np.array_equal(skeleton_s["offsets"], skeleton["offsets"])
            assert np.array_equal(motion_s, motion) and dt_s == dt


@pytest.mark.parametrize("style", [s for s in TEXT_STYLES if s != "no final newline"])
def test_pypi_bvh_reads_every_style_as_the_independent_reader_does(style):
    """A second reader, PyPI's ``bvh`` (it needs a final newline: see the library panel), agrees on the
    motion, the frame time, the joints' names, channels and offsets."""
    for seed in range(2):
        for clip in clean_clips(seed):
            styled = bvh_variant(clip, style)
            skeleton, motion, dt = read(styled)
            mocap = Bvh(styled)
            assert mocap.frame_time == pytest.approx(dt, abs=1e-12) and mocap.nframes == len(motion)
            assert np.allclose(np.array(mocap.frames, dtype=float).reshape(motion.shape), motion, atol=0, rtol=1e-15)
            joints = [n for n, c in zip(skeleton["names"], skeleton["channels"]) if c or n in mocap.get_joints_names()]
            assert mocap.get_joints_names() == joints
            for name in joints:
                j = skeleton["names"].index(name)
                assert mocap.joint_channels(name) == skeleton["channels"][j]
                assert np.allclose(mocap.joint_offset(name), skeleton["offsets"][j], atol=0, rtol=1e-15)


def test_a_joint_with_two_end_sites_names_them_with_suffixes():
    skeleton = random_skeleton(np.random.default_rng(3), 4, end_sites=2)
    read_back = read(bvh_text(skeleton, np.zeros((0, sum(map(len, skeleton["channels"])))), 0.01))[0]
    sites = [j for j, c in enumerate(read_back["channels"]) if not c]
    parent_of = [read_back["parents"][j] for j in sites]
    parent = next(p for p in parent_of if parent_of.count(p) == 2)
    ends = [read_back["names"][j] for j in sites if read_back["parents"][j] == parent]
    assert ends == [read_back["names"][parent] + "_end", read_back["names"][parent] + "_end2"]


def test_malformed_text_is_refused_by_the_independent_reader():
    clip = clean_clips(0)[0]
    assert isinstance(read(clip[: len(clip) // 3]), Raised)
    assert isinstance(read(clip.rsplit("\n", 2)[0]), Raised)


@pytest.fixture(scope="module")
def matrices(course, layout, sandbox):
    """function -> (its cases, what each mutant and each real bug of tests/bvh_real_bugs.py fails)."""
    ctx = GradingContext(course, GradingOptions(layout, sandbox, seed="audit"))
    functions = [f.name for f in ctx.rubrics[NOTEBOOK].functions]
    return {function: kill_matrix(ctx, NOTEBOOK, function, {
        f"{what} ({f})": source for bugs in BUGS.values() for f, what, source in bugs if f == function})
        for function in sorted(functions)}


def _family_kills(matrices, family: str) -> dict[str, list[str]]:
    """function -> what (a mutant or a real bug) fails a case of ``family`` and none of the function's old fixed
    cases (random cases catch some bugs for some seeds only: a family makes it every seed)."""
    found = {}
    for function, (cases, matrix) in matrices.items():
        mine = frozenset(i for i, c in enumerate(cases) if family in c.tags)
        if mine:
            old = frozenset(i for i, c in enumerate(cases) if not set(c.tags) & {*FAMILIES, "random"})
            found[function] = kills_only_by(cases, matrix, mine, old)
    return found


@pytest.mark.slow  # every mutant of eight functions on all their cases, in this process (about 100 s)
@pytest.mark.xdist_group("bvh_matrices")  # one process makes the module's ``matrices`` for both tests
@pytest.mark.parametrize("family", FAMILIES)
def test_each_new_family_kills_what_no_old_case_kills(matrices, family):
    kills = _family_kills(matrices, family)
    assert kills, f"no function has a case of the family {family!r}"
    for function, what, _ in BUGS.get(family, ()):
        assert f"{what} ({function})" in kills[function], f"{family!r} lets {what} through in {function}"
    assert any(kills.values()), f"the family {family!r} kills nothing the old cases miss: {kills}"


@pytest.mark.parametrize("student", ["audit", "s01", "s02"])
@pytest.mark.parametrize("bug", BUGS["few_rotations"], ids=[f"{what} ({f})" for f, what, _ in BUGS["few_rotations"]])
def test_a_short_joints_bug_is_wrong_by_the_independent_reader_and_only_on_its_family(course, layout, sandbox, bug,
                                                                                    student):
    """The verdict on the real bugs of joints with one or two rotation channels is the independent answers'
    (scipy's ``from_euler`` in listed order, FK composed of scipy rotations), not the masters': each fails
    the family's cases (its public one, which check shows, and its hidden one) and no other case of the function,
    for every student (the public toy's one-channel arm is the last joint, and three-channel joints turn the same
    in either reading)."""
    function, what, source = bug
    ctx = GradingContext(course, GradingOptions(layout, sandbox, seed="audit"))
    cases, (kills,) = kill_matrix(ctx, NOTEBOOK, function, {what: source}, student, mutants=False, independent=True)
    assert kills.failed, f"{what} passes every case of {function}"
    assert all("few_rotations" in cases[i].tags for i in kills.failed), [cases[i].label for i in kills.failed]
    assert {cases[i].public for i in kills.failed} == {True, False}, "the family's public and hidden case both fail it"


#: The classic single mistakes (issue 24): an operand swap, a reversed product, a transpose, a sign flip.
CLASSIC_OPERATORS = ("swapped arguments", "swapped product", "transpose", "sign flip")
#: The least share of the killed mutants that the public cases alone kill, for every function.
PUBLIC_TARGET = 0.9


@pytest.mark.slow  # shares the matrices above
@pytest.mark.xdist_group("bvh_matrices")
@pytest.mark.parametrize("function", ["parse_bvh", "channel_rotation", "fk_frame", "fk_clip", "wxyz_to_xyzw", "retarget",
                                      "local_pose", "blend_poses", "resample"])
def test_the_public_cases_kill_every_classic_mistake_the_full_cases_kill(matrices, function):
    """What `kinegrade check` runs predicts the grade: each classic mutant that fails any case fails a public
    case, and the public cases kill at least 90% of all killed mutants."""
    cases, matrix = matrices[function]
    public = frozenset(i for i, c in enumerate(cases) if c.public)
    killed = [k for k in matrix if k.operator and k.failed]
    missed = [k.name for k in killed if k.operator in CLASSIC_OPERATORS and not k.failed & public]
    assert not missed, f"{function}: only hidden cases kill {missed}"
    share = sum(bool(k.failed & public) for k in killed) / len(killed)
    assert share >= PUBLIC_TARGET, f"{function}: the public cases kill {share:.0%} of the killed mutants"


@pytest.mark.parametrize("rule", PUBLIC_RULES, ids=[what for _, what, _ in PUBLIC_RULES])
def test_every_rule_a_hidden_case_checks_is_shown_by_a_public_case(course, layout, sandbox, rule):
    """End Site orientation, the clamp at the clip's end and a one-frame clip, Frames: 0 and malformed text:
    code that breaks the rule fails a public case, so `kinegrade check` says so."""
    function, what, source = rule
    ctx = GradingContext(course, GradingOptions(layout, sandbox, seed="audit"))
    cases, matrix = kill_matrix(ctx, NOTEBOOK, function, {what: source}, mutants=False)
    failed = next(k.failed for k in matrix if k.name == what)
    assert any(cases[i].public for i in failed), f"{what}: no public case fails; hidden ones: {sorted(failed)}"
