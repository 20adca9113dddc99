"""The library panel: code from transforms3d, pyquaternion, pytransform3d, transformations (Gohlke's, which
ROS tf copies) and bvh, pasted into the notebooks as students do (tests/library_panel.py), judged
independently of the kit (tests/panel_judge.py) and graded by the kit for 20 student ids.

Every function the judge calls correct gets full marks for every id, every one it calls wrong loses
points for every id, except the rows tests/data/library_panel.toml marks ``known``: there the kit is
known to disagree today, and the test holds it to today's behaviour until the issue named fixes it
(then the row's ``known`` goes, and the test says so). A changed verdict fails, and so does a stale
table in docs/audit.md.

The 20 ids are judged in this process (the pasted code is PyPI's, trusted): the same notebook's
definitions, cases and comparisons as in a kernel, which one test checks by grading every panel
notebook for one id with ``kinegrade grade`` through the sandboxed kernel.
"""
from __future__ import annotations

import importlib
import json
import re
from importlib import metadata

import nbformat
import numpy as np
import pytest
from library_panel import (
    BEGIN,
    DOCS,
    END,
    LIBRARIES,
    PANEL,
    PASTED,
    ROOT,
    STUDENTS,
    Adapter,
    adapters_of,
    docs_table,
    panel_notebook,
    recorded,
)
from panel_judge import checks_for, judge
from pasted import PasteError, paste, rename

from grader.cli import main
from grader.engine.kernel_env import find_kernel_env
from grader.grade import GradingContext, GradingOptions, grade_in_process
from grader.judge.references import definitions_only

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

SEED = "library-panel"
IDS = 20
VERSIONS, VERDICTS = recorded()


def ids(library: str) -> tuple[str, ...]:
    """The panel's student ids for ``library``: the first is also graded through the kernel."""
    return tuple(f"{library}-{i:02d}" for i in range(IDS))


def namespace(nb: nbformat.NotebookNode, where: str) -> dict:
    """The namespace a kernel builds from a panel notebook: the pasted cell run whole (its constants are
    assignments), the imports and definitions of every other cell."""
    found: dict = {"__name__": "kinegrade_panel"}
    for index, cell in enumerate(nb.cells):
        if cell.cell_type == "code":
            pasted = cell.source.startswith(PASTED)
            exec(compile(cell.source, f"{where} {index}", "exec") if pasted else definitions_only(cell.source, where), found)
    return found


@pytest.fixture(scope="module")
def students() -> dict[tuple[str, str], tuple[nbformat.NotebookNode, dict]]:
    """(library, notebook) -> (the panel notebook, its namespace)."""
    made = {}
    for library, notebook in STUDENTS:
        nb = panel_notebook(library, notebook)
        made[library, notebook] = nb, namespace(nb, f"{library}/{notebook}")
    return made


@pytest.fixture(scope="module")
def ctx(layout, sandbox, course) -> GradingContext:
    return GradingContext(course, GradingOptions(layout, sandbox, seed=SEED))


def _id(adapter: Adapter) -> str:
    return f"{adapter.library}-{adapter.function}"


def test_the_libraries_are_pinned_test_dependencies_at_the_recorded_versions():
    extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["optional-dependencies"]
    for library in LIBRARIES:
        assert f"{library}=={VERSIONS[library]}" in extras["test"], f"pin {library} in the test extra"
        assert metadata.version(library) == VERSIONS[library], "reinstall: make install"
        assert not any(re.match(rf"{library}\b", r) for r in extras["kernel"])


@pytest.mark.slow  # seconds of computing: make test-fast leaves it out
def test_the_libraries_are_not_in_the_students_kernel():
    """A graded notebook cannot import them: the panel pastes their code instead."""
    assert not set(LIBRARIES.values()) & find_kernel_env().modules


def test_every_panel_function_has_one_recorded_verdict():
    assert sorted((a.library, a.function) for a in PANEL) == sorted(VERDICTS)
    for verdict in VERDICTS.values():
        if verdict.known:  # a correct function the kit fails is unfair; a wrong one it passes, a gap
            assert verdict.known.startswith("kit unfair" if verdict.correct else "known gap"), verdict


@pytest.mark.slow  # seconds of computing: make test-fast leaves it out
def test_panel_notebooks_hold_the_pasted_code_and_import_no_library(students):
    for (library, notebook), (nb, functions) in students.items():
        pasted = [c.source for c in nb.cells if c.source.startswith(f"{PASTED} {library} {VERSIONS[library]} ")]
        assert len(pasted) == 1
        code = "\n".join(c.source for c in nb.cells if c.cell_type == "code")
        assert not re.search(rf"^\s*(import|from)\s+{LIBRARIES[library]}\b", code, flags=re.M)
        for adapter in adapters_of(library, notebook):  # each graded function calls the pasted code
            code = functions[adapter.function].__code__
            called = {n for c in (code, *(k for k in code.co_consts if hasattr(k, "co_names"))) for n in c.co_names}
            assert called & {functions_named(pasted[0], u) for u in adapter.uses}, adapter.function


def functions_named(pasted: str, use: str) -> str:
    """The name under which the pasted code binds ``use``'s object ("module:name" or "module:Class.member")."""
    name = use.partition(":")[2].partition(".")[0]
    renamed = re.search(rf"\b{name} as (\w+)", pasted.partition("\n")[0])
    return renamed.group(1) if renamed else name


@pytest.mark.parametrize("adapter", PANEL, ids=_id)
def test_the_independent_verdict_is_as_recorded(students, rubrics, adapter: Adapter):
    rubric = next(f for f in rubrics[adapter.notebook].functions if f.name == adapter.function)
    failures = judge(students[adapter.library, adapter.notebook][1][adapter.function],
                     checks_for(adapter.function, rubric.tol, rubric.angle_tol))
    verdict = VERDICTS[adapter.library, adapter.function]
    if verdict.correct:
        assert not failures, f"the judge now calls it wrong: {failures[:5]}"
    else:
        assert failures, "the judge now calls it correct: record the new verdict"


def _kit_verdicts(ctx: GradingContext, students, library: str, notebook: str) -> dict[str, set[bool]]:
    """Per function of the panel student, the set of 'full marks?' over the 20 ids."""
    functions = students[library, notebook][1]
    only = tuple(a.function for a in adapters_of(library, notebook))
    verdicts: dict[str, set[bool]] = {}
    for student in ids(library):
        for result in grade_in_process(ctx, student, functions, notebook, only):
            verdicts.setdefault(result.name, set()).add(result.score == result.max_score)
    return verdicts


@pytest.mark.slow  # 14 panel notebooks x 20 ids, judged in this process
@pytest.mark.parametrize("library,notebook", STUDENTS, ids=[f"{lib}-{nb}" for lib, nb in STUDENTS])
def test_the_kit_grades_every_panel_function_as_recorded_for_every_id(ctx, students, library, notebook):
    verdicts = _kit_verdicts(ctx, students, library, notebook)
    wrong = {}
    for name, got in verdicts.items():
        verdict = VERDICTS[library, name]
        if got != {verdict.full_marks}:
            today = "full marks for some ids only" if len(got) > 1 else "full marks" if got == {True} else "loses points"
            wanted = "full marks" if verdict.full_marks else "loses points"
            known = (f"; recorded as {verdict.known!r}: if that issue has landed, delete the row's `known`"
                     if verdict.known else "")
            wrong[name] = f"{today}, recorded: {wanted} for every id{known}"
    assert not wrong, f"{library}/{notebook}: the kit's grades are not as recorded: {wrong}"


@pytest.mark.slow
def test_the_panel_graded_through_the_sandboxed_kernel_gets_its_in_process_grades(tmp_path, ctx, students, sandbox_option):
    """One `kinegrade grade` run over every panel notebook (one folder per library, its first id): each
    function's score is the in-process one, so the 20 ids judged in process stand for kernel runs."""
    submissions = tmp_path / "panel"
    for (library, notebook), (nb, _) in students.items():
        folder = submissions / ids(library)[0]
        folder.mkdir(parents=True, exist_ok=True)
        nbformat.write(nb, folder / f"{notebook}.ipynb")
    out = tmp_path / "grades"
    assert main(["grade", str(submissions), "--out", str(out), "--jobs", "2", "--seed", SEED, *sandbox_option]) == 0
    for library in dict.fromkeys(library for library, _ in STUDENTS):
        student = ids(library)[0]
        data = json.loads((out / student / "result.json").read_text())["extra_data"]["kinegrade"]
        assert data["sandbox"] == sandbox_option[1]
        kernel = {(nb["name"], f["name"]): f["score"] for nb in data["notebooks"] for f in nb["functions"]}
        ran = {nb["name"]: nb["status"] for nb in data["notebooks"]}
        for (lib, notebook), (_, functions) in students.items():
            if lib != library:
                continue
            assert ran[notebook] == "graded", (student, notebook, ran[notebook])
            only = tuple(a.function for a in adapters_of(lib, notebook))
            for result in grade_in_process(ctx, student, functions, notebook, only):
                assert kernel[notebook, result.name] == pytest.approx(result.score), (student, notebook, result.name)


def test_the_docs_table_is_the_recorded_panel():
    text = DOCS.read_text(encoding="utf-8")
    start, end = text.index(BEGIN), text.index(END) + len(END)
    assert text[start:end] == docs_table(), "the table is stale: python tests/library_panel.py"



# --- the pasting itself -------------------------------------------------------------------------------

def _run(source: str) -> dict:
    found: dict = {}
    exec(source, found)
    return found


@pytest.mark.parametrize("use,call", [
    ("transforms3d.quaternions:quat2mat", lambda f, r: f(r.normal(size=4))),
    ("transforms3d.euler:mat2euler", lambda f, r: f(np.linalg.qr(r.normal(size=(3, 3)))[0], "rzxy")),
    ("pytransform3d.rotations:quaternion_slerp", lambda f, r: f(r.normal(size=4), r.normal(size=4), 0.3, True)),
    # the installed one is compiled (transformations' C module): the pasted Python must agree with it
    ("transformations.transformations:quaternion_slerp", lambda f, r: f(r.normal(size=4), r.normal(size=4), 0.3)),
    ("transformations.transformations:euler_from_matrix", lambda f, r: f(np.linalg.qr(r.normal(size=(4, 4)))[0], "syxz")),
])
def test_pasted_code_computes_what_the_installed_library_computes(use, call):
    module, _, name = use.partition(":")
    pasted = _run(paste([use]).source)[name]
    installed = getattr(importlib.import_module(module), name)
    for seed in range(5):
        np.testing.assert_allclose(call(pasted, np.random.default_rng(seed)), call(installed, np.random.default_rng(seed)),
                                   rtol=1e-12, atol=1e-12)


def test_names_the_notebook_binds_are_renamed_throughout_the_pasted_code():
    pasted = paste(["pytransform3d.transformations:invert_transform"], frozenset({"invert_transform", "check_transform"}))
    assert pasted.names == {"pytransform3d.transformations:invert_transform": "pytransform3d_invert_transform"}
    assert pasted.renamed == {"invert_transform": "pytransform3d_invert_transform",
                              "check_transform": "pytransform3d_check_transform"}
    assert "def invert_transform(" not in pasted.source and "def check_transform(" not in pasted.source
    assert "pytransform3d_check_transform(A2B" in pasted.source
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = np.linalg.qr(np.random.default_rng(0).normal(size=(3, 3)))[0] @ np.diag([1, 1, -1]), [1, 2, 3]
    T[:3, :3] *= np.sign(np.linalg.det(T[:3, :3]))
    np.testing.assert_allclose(_run(pasted.source)["pytransform3d_invert_transform"](T), np.linalg.inv(T), atol=1e-12)


def test_what_the_students_kernel_lacks_is_refused(tmp_path, monkeypatch):
    (tmp_path / "panel_probe").mkdir()
    (tmp_path / "panel_probe" / "__init__.py").write_text(
        "import scipy\n\n\ndef uses_scipy(x):\n    return scipy.linalg.norm(x)\n\n\n"
        "def uses_nothing_bound(x):\n    return nowhere(x)\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    importlib.invalidate_caches()
    with pytest.raises(PasteError, match="which the students' kernel lacks"):
        paste(["panel_probe:uses_scipy"])
    with pytest.raises(PasteError, match="loads 'nowhere', bound nowhere"):
        paste(["panel_probe:uses_nothing_bound"])


def test_a_rename_renames_global_names_only_and_refuses_one_that_is_also_local():
    assert (rename("x = y.norm + norm(1, norm=2)  # norm\n", {"norm": "lib_norm"})
            == "x = y.norm + lib_norm(1, norm=2)  # norm\n")
    with pytest.raises(PasteError, match="also a local name"):
        rename("def f(norm):\n    return norm\n", {"norm": "lib_norm"})
