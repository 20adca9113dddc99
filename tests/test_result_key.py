"""A kept result is the right result: its key (submission, seed, kit, and every grading option) is stored
in result.json; a result made differently is regraded and the run says why; a gradebook never mixes
rubrics; merge refuses shards graded differently."""
from __future__ import annotations

import csv
import io
import json
import shutil
from dataclasses import fields, replace
from pathlib import Path

import pytest
from helpers import MAX_TOTAL, run_in_process

from grader.batch import Submission, stale_reason
from grader.cache import submission_hash
from grader.cli import main
from grader.course.registry import load_course
from grader.engine.kernel_env import KernelEnv
from grader.engine.sandbox import Sandbox
from grader.grade import GradingContext, GradingOptions
from grader.layout import Layout
from grader.model.key import KeyOptions, ResultKey
from grader.model.results import NotebookResult, StudentResult
from grader.model.status import Status

NOTEBOOK = "02_quaternions"


@pytest.fixture
def one_student(tmp_path, layout):
    folder = tmp_path / "submissions" / "ada"
    folder.mkdir(parents=True)
    shutil.copyfile(layout.examples / "ada_complete" / f"{NOTEBOOK}.ipynb", folder / f"{NOTEBOOK}.ipynb")
    return folder


def kept(ctx: GradingContext, folder, **changes) -> StudentResult:
    """A kept result for ``folder`` as an earlier run with ``ctx`` changed by ``changes`` made it."""
    earlier = ctx.with_options(**changes)
    notebook = NotebookResult(NOTEBOOK, Status.GRADED, 0.0, ctx.rubrics[NOTEBOOK].max_score)
    return StudentResult("ada", (notebook,), earlier.seed_fingerprint, earlier.options.sandbox.kind,
                         submission_hash(folder, ctx.notebooks), ctx.fingerprint, options=earlier.key_options().to_json())


@pytest.mark.parametrize("changes,reason", [
    ({"public_only": True}, "made with --public-only"),
    ({"cell_timeout": 3.0}, "made with --timeout 3"),
    ({"sandbox": Sandbox("bubblewrap")}, "made with --sandbox bubblewrap"),
    ({"seed": "another"}, "made with another seed"),
])
def test_every_grading_option_is_part_of_the_key(layout, one_student, changes, reason):
    ctx = GradingContext(load_course(layout), GradingOptions(layout, Sandbox("none"), seed="key", only=(NOTEBOOK,)))
    sub = Submission("ada", one_student, only=(NOTEBOOK,))
    assert stale_reason(kept(ctx, one_student, **changes), sub, ctx) == reason
    assert stale_reason(kept(ctx, one_student), sub, ctx) is None


def test_what_the_kernel_environment_can_import_is_part_of_the_key(layout, one_student, tmp_path):
    """A package added to the kernel environment (which could answer for a student) regrades."""
    env = KernelEnv(tmp_path, tmp_path / "bin" / "python", frozenset({"numpy", "matplotlib"}))
    ctx = GradingContext(load_course(layout), GradingOptions(layout, Sandbox("none", env=env), seed="key", only=(NOTEBOOK,)))
    sub = Submission("ada", one_student, only=(NOTEBOOK,))
    added = Sandbox("none", env=replace(env, modules=env.modules | {"fakepkg"}))
    assert stale_reason(kept(ctx, one_student), sub, ctx) is None
    assert stale_reason(kept(ctx, one_student), sub, ctx.with_options(sandbox=added)) == (
        "made with a kernel environment that could import other modules")


def test_a_changed_rubric_or_case_generator_or_missing_key_is_stale(layout, one_student, tmp_path):
    ctx = GradingContext(load_course(layout), GradingOptions(layout, Sandbox("none"), seed="key", only=(NOTEBOOK,)))
    sub = Submission("ada", one_student, only=(NOTEBOOK,))
    old = kept(ctx, one_student)
    assert stale_reason(old, sub, ctx) is None
    rubrics = dict(old.options["rubrics"], **{NOTEBOOK: "0" * 12})
    assert stale_reason(replace(old, options={**old.options, "rubrics": rubrics}), sub, ctx) == (
        f"made with another rubric for {NOTEBOOK}")
    assert stale_reason(replace(old, options={**old.options, "cases_version": 0}), sub, ctx) == (
        "made by another case generator")
    packages = dict(old.options["packages"], numpy="1.26.4")  # e.g. the kernel environment was remade
    assert stale_reason(replace(old, options={**old.options, "packages": packages}), sub, ctx) == (
        "made with other package versions (numpy)")
    assert stale_reason(replace(old, options={**old.options, "kernel_modules": "0" * 12}), sub, ctx) == (
        "made with a kernel environment that could import other modules")
    assert stale_reason(replace(old, options={}), sub, ctx) == "made without a record of their grading options"
    (one_student / f"{NOTEBOOK}.ipynb").write_text("{}")
    assert stale_reason(old, sub, ctx) == "made from an earlier submission"


def test_a_kept_result_of_one_notebook_is_current_for_the_whole_course_run(layout, one_student):
    """A single notebook handed to `grade` is graded with the course's context restricted to it: its result is
    kept by the next such run (it was regraded every time, compared with the rubrics of every notebook)."""
    ctx = GradingContext(load_course(layout), GradingOptions(layout, Sandbox("none"), seed="key"))
    sub = Submission("ada", one_student, only=(NOTEBOOK,))
    assert stale_reason(kept(ctx.restricted(sub.only), one_student), sub, ctx) is None


KEY = ResultKey("f" * 64, "sha256:0123", KeyOptions(False, None, "bubblewrap", 1, {"numpy": "2.0"}, "abc",
                                                     {NOTEBOOK: "123"}, {NOTEBOOK: "789"}), "0.2.0+abc")
CHANGED = {"public_only": True, "cell_timeout": 7.0, "sandbox": "none", "cases_version": 99, "packages": {"numpy": "1.0"},
           "kernel_modules": "def", "rubrics": {NOTEBOOK: "456"}, "masters": {NOTEBOOK: "000"}}


def test_every_field_of_the_key_has_its_own_reason():
    assert KEY.diff(KEY) == []
    reasons = [KEY.diff(replace(KEY, submission_hash="0" * 64)), KEY.diff(replace(KEY, seed="default")),
               KEY.diff(replace(KEY, grader_version="0.1.0"))]
    reasons += [KEY.diff(replace(KEY, options=replace(KEY.options, **{name: value}))) for name, value in CHANGED.items()]
    assert all(len(r) == 1 for r in reasons) and len({r[0] for r in reasons}) == len(reasons)
    assert {f.name for f in fields(KeyOptions)} == set(CHANGED)


def test_the_key_reports_the_submission_first_and_the_kit_last():
    other = ResultKey("0" * 64, "default", replace(KEY.options, public_only=True), "0.1.0")
    assert KEY.diff(other) == ["made from an earlier submission", "made with another seed", "made without --public-only",
                               "made by another version of the kit (0.2.0+abc)"]
    unrecorded = replace(KEY, options=None)
    assert unrecorded.diff(other)[2] == "made without a record of their grading options"


def test_the_key_round_trips_through_result_json():
    options = KEY.options.to_json()
    assert KeyOptions.from_json(json.loads(json.dumps(options))) == KEY.options
    assert KeyOptions.from_json({**options, "colour": 1}) is None and KeyOptions.from_json({}) is None
    assert set(KEY.to_json()) == {"submission_hash", "seed", "grader_version", *options}


def grade(*argv: str) -> int:
    """``kinegrade`` with the in-process runner: these tests are about keys, not kernels."""
    return main(list(argv), runner=run_in_process)


@pytest.fixture(scope="module")
def graded(tmp_path_factory, layout) -> dict[str, Path]:
    """ada's notebook graded in full and public-only, ben's (the same notebook) public-only, once for these
    tests: each copies the one it starts from and changes only what the key holds."""
    root = tmp_path_factory.mktemp("result-key")
    outs = {}
    for student, how in (("ada", "full"), ("ada", "public"), ("ben", "public")):
        folder = root / "submissions" / student
        folder.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(layout.examples / "ada_complete" / f"{NOTEBOOK}.ipynb", folder / f"{NOTEBOOK}.ipynb")
        outs[f"{how}-{student}"] = out = root / f"{how}-{student}"
        assert grade("grade", str(folder), "--out", str(out), "--seed", "key", "--sandbox", "none", "--jobs", "1",
                     *(["--public-only"] if how == "public" else [])) == 0
    outs["submissions"] = root / "submissions"
    return outs


@pytest.mark.slow
def test_a_public_only_result_is_regraded_by_a_full_run(graded, copy_of, capsys):
    out = copy_of(graded["public-ada"])
    common = [str(graded["submissions"] / "ada"), "--out", str(out), "--seed", "key", "--sandbox", "none"]
    first = json.loads((out / "ada" / "result.json").read_text())
    assert first["extra_data"]["result_key"]["public_only"] is True
    capsys.readouterr()
    assert grade("grade", *common) == 0
    printed = capsys.readouterr().out
    assert "1 result was made with --public-only: regraded" in printed and "1 graded, 0 unchanged" in printed
    second = json.loads((out / "ada" / "result.json").read_text())
    key = second["extra_data"]["result_key"]
    assert key["public_only"] is False and key["sandbox"] == "none" and key["cell_timeout"] is None
    assert set(key) == {"submission_hash", "seed", "grader_version", "public_only", "cell_timeout", "sandbox",
                        "rubrics", "cases_version", "packages", "kernel_modules", "masters"}
    assert n_cases(first) < n_cases(second)  # the hidden cases were run this time
    assert grade("grade", *common) == 0
    assert "0 graded, 1 unchanged" in capsys.readouterr().out


def n_cases(data: dict) -> int:
    return sum(len(f["cases"]) for nb in data["extra_data"]["kinegrade"]["notebooks"] for f in nb["functions"])


@pytest.mark.slow
def test_a_gradebook_never_mixes_rubrics(layout, tmp_path, capsys):
    submissions = tmp_path / "submissions"
    for student in ("ada", "ben"):
        (submissions / student).mkdir(parents=True)
        shutil.copyfile(layout.examples / "ada_complete" / f"{NOTEBOOK}.ipynb", submissions / student / f"{NOTEBOOK}.ipynb")
    rubrics = tmp_path / "rubrics"
    shutil.copytree(layout.root / "grader" / "rubrics", rubrics)
    toml = rubrics / f"{NOTEBOOK}.toml"
    text = toml.read_text()
    assert "[functions.quat_mul]\npoints = 10" in text
    toml.write_text(text.replace("[functions.quat_mul]\npoints = 10", "[functions.quat_mul]\npoints = 37"))
    out = tmp_path / "out"
    common = ["--out", str(out), "--seed", "key", "--public-only", "--sandbox", "none", "--jobs", "1"]
    assert grade("grade", str(submissions / "ada"), *common, "--rubrics", str(rubrics)) == 0
    capsys.readouterr()
    # ben alone with the kit's rubric: ada's row (out of 127) cannot share the gradebook
    assert grade("grade", str(submissions / "ben"), *common) == 2
    err = capsys.readouterr().err
    assert "graded with another rubric (ada" in err and "out of 127" in err and "now gives 100" in err
    assert not (out / "ben").exists()
    # both together: ada is regraded with this run's rubric, and the gradebook is one rubric again
    assert grade("grade", str(submissions), *common) == 0
    assert f"1 result was made with another rubric for {NOTEBOOK}: regraded" in capsys.readouterr().out
    rows = list(csv.DictReader(io.StringIO((out / "gradebook.csv").read_text())))
    assert {row["max_total"] for row in rows} == {f"{MAX_TOTAL:.2f}"}  # points shown with two decimals


@pytest.mark.slow  # the shared graded folders take seconds to make
def test_merge_refuses_shards_graded_with_different_options(graded, tmp_path, capsys):
    assert main(["merge", str(graded["full-ada"]), str(graded["public-ben"]), "--out", str(tmp_path / "m")]) == 2
    assert "different --public-only" in capsys.readouterr().err


@pytest.mark.slow
def test_results_made_without_the_sandbox_or_with_another_timeout_are_regraded(graded, copy_of, capsys, sandbox_option):
    if sandbox_option[1] != "bubblewrap":
        pytest.skip("needs bubblewrap to grade with it after grading without")
    out = copy_of(graded["public-ada"])  # graded with --sandbox none and the rubric's timeout
    common = [str(graded["submissions"] / "ada"), "--out", str(out), "--seed", "key", "--public-only"]
    capsys.readouterr()
    assert grade("grade", *common, "--sandbox", "bubblewrap") == 0
    assert "1 result was made with --sandbox none: regraded" in capsys.readouterr().out
    assert json.loads((out / "ada" / "result.json").read_text())["extra_data"]["sandbox"] == "bubblewrap"
    assert grade("grade", *common, "--sandbox", "bubblewrap", "--timeout", "7") == 0
    assert "1 result was made without --timeout: regraded" in capsys.readouterr().out
    assert grade("grade", *common, "--sandbox", "bubblewrap") == 0
    assert "1 result was made with --timeout 7: regraded" in capsys.readouterr().out


# --- the masters: their code decides grades, their Markdown does not ------------------------------------------

MASTER = "04_character_animation"


@pytest.fixture
def kit_copy(tmp_path, layout):
    """A kit whose solutions/ a test may edit: the masters copied, assignments/ (with the data) linked."""
    root = tmp_path / "kit"
    shutil.copytree(layout.solutions, root / "solutions")
    (root / "assignments").symlink_to(layout.assignments)
    return Layout(root)


def _edit_master(layout, cell_type: str, edit) -> None:
    path = layout.solution(MASTER)
    nb = json.loads(path.read_text())
    cell = next(c for c in nb["cells"] if c["cell_type"] == cell_type and "-" in "".join(c["source"])
                and (cell_type != "code" or "def " in "".join(c["source"])))
    cell["source"] = edit("".join(cell["source"]))
    path.write_text(json.dumps(nb, indent=1))


def _current(layout, folder) -> tuple[StudentResult, Submission, GradingContext]:
    """A kept result made with the kit at ``layout`` as it is now, for ``folder``, and what a run needs to judge it."""
    ctx = _rerun(layout)
    notebooks = tuple(NotebookResult(n, Status.GRADED, 0.0, ctx.rubrics[n].max_score) for n in ctx.notebooks)
    old = StudentResult("ada", notebooks, ctx.seed_fingerprint, "none", submission_hash(folder, ctx.notebooks),
                        ctx.fingerprint, options=ctx.key_options().to_json())
    return old, Submission("ada", folder, only=ctx.notebooks), ctx


def _rerun(layout) -> GradingContext:
    """A new run with the kit at ``layout`` (a new process: nothing cached)."""
    return GradingContext(load_course(layout), GradingOptions(layout, Sandbox("none"), seed="key", only=(NOTEBOOK, MASTER)))


def test_a_hyphen_changed_in_a_masters_markdown_regrades_nobody(kit_copy, one_student):
    old, sub, _ = _current(kit_copy, one_student)
    _edit_master(kit_copy, "markdown", lambda text: text.replace("-", "\N{EN DASH}", 1))
    assert stale_reason(old, sub, _rerun(kit_copy)) is None


def test_a_changed_code_cell_of_a_master_regrades_and_says_which(kit_copy, one_student):
    old, sub, _ = _current(kit_copy, one_student)
    _edit_master(kit_copy, "code", lambda text: text + "\n# one line more\n")
    assert stale_reason(old, sub, _rerun(kit_copy)) == f"made with other code in the master of {MASTER}"


def test_a_masters_outputs_and_cell_metadata_decide_nothing(kit_copy, one_student):
    old, sub, _ = _current(kit_copy, one_student)
    path = kit_copy.solution(MASTER)
    nb = json.loads(path.read_text())
    for cell in nb["cells"]:
        cell.setdefault("metadata", {})["collapsed"] = True
        if cell["cell_type"] == "code":
            cell["outputs"], cell["execution_count"] = [{"output_type": "stream", "name": "stdout", "text": "x"}], 3
    path.write_text(json.dumps(nb))
    assert stale_reason(old, sub, _rerun(kit_copy)) is None


def test_assignments_are_stale_when_a_master_changes_at_all(kit_copy):
    from grader.release import stale_assignments

    course = load_course(kit_copy)
    assert stale_assignments(kit_copy, course) == []
    _edit_master(kit_copy, "markdown", lambda text: text.replace("-", "\N{EN DASH}", 1))  # students see the prose
    assert stale_assignments(kit_copy, course) == [MASTER]
