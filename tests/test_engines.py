"""The GitHub Actions matrix and the Kubernetes Indexed Job, run locally: each shard's own command as the
engine would run it (its expressions filled in, its index variable set, its volume or artifacts), then
the merge, and the merged class equals one unsharded run. (The SLURM array runs on SLURM: test_slurm.py.)"""
from __future__ import annotations

import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest
import yaml
from helpers import made_once, shared_folder, without_timing

from grader.batch import shard_of
from grader.cli import main

pytestmark = pytest.mark.slow

SEED = "engines-test"
SOURCES = ("ada_complete", "ben_untouched", "carla_buggy", "dan_invalid")
#: The students of ``quick_class`` (name: the example whose 02_quaternions they submit): each example once, and one
#: more, so that every shard of four gets one (by its name's hash: ``shard_of``) and one gets two.
STUDENTS = {**{source: source for source in SOURCES}, "ben_untouched_again": "ben_untouched"}


@pytest.fixture(scope="module")
def quick_class(tmp_path_factory, layout) -> Path:
    """:data:`STUDENTS` with only 02_quaternions: every shard of four gets some."""
    assert {shard_of(student, 4) for student in STUDENTS} == set(range(4))
    root = tmp_path_factory.mktemp("class")
    for student, source in STUDENTS.items():
        (root / student).mkdir()
        shutil.copyfile(layout.examples / source / "02_quaternions.ipynb", root / student / "02_quaternions.ipynb")
    return root


@pytest.fixture(scope="module")
def unsharded(tmp_path_factory, quick_class, sandbox_option) -> Path:
    """The class graded in one run, made once per run (``made_once``): the two engines' tests may run in
    either of xdist's processes."""
    def grade(out: Path) -> Path:
        assert main(["grade", str(quick_class), "--out", str(out), "--seed", SEED, "--jobs", "2", *sandbox_option]) == 0
        return out
    return made_once(shared_folder(tmp_path_factory, "engines-unsharded"), grade)


def assert_same_class(merged: Path, whole: Path) -> None:
    students = sorted(p.parent.name for p in whole.glob("*/result.json"))
    assert sorted(p.parent.name for p in merged.glob("*/result.json")) == students
    assert (merged / "gradebook.csv").read_text() == (whole / "gradebook.csv").read_text()
    assert (merged / "class_report.md").read_text() == (whole / "class_report.md").read_text()
    for student in students:
        assert without_timing(merged / student / "result.json") == without_timing(whole / student / "result.json")
        assert (merged / student / "feedback.md").read_text() == (whole / student / "feedback.md").read_text()


def shell(command: str, cwd: Path, env: dict[str, str], layout) -> None:
    """Run a step's script the way the engine's shell does, the kit's venv first on PATH."""
    env = dict(os.environ, **env, PATH=f"{layout.root / '.venv' / 'bin'}{os.pathsep}{os.environ['PATH']}")
    run = subprocess.run(["bash", "-e", "-c", command], cwd=cwd, env=env, capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, f"{command}\nfailed with {run.returncode}:\n{run.stderr[-3000:]}"


def github_expressions(text: str, context: dict[str, str]) -> str:
    """Fill in `${{ name }}` as GitHub does before the step's shell starts; an unknown name is an error."""
    def value(match: re.Match) -> str:
        name = match.group(1).strip()
        assert name in context, f"the test does not know the expression ${{{{ {name} }}}}"
        return context[name]
    return re.sub(r"\$\{\{([^}]*)\}\}", value, text)


def test_github_matrix_shards_then_merge(layout, quick_class, unsharded, tmp_path):
    workflow = yaml.safe_load((layout.root / ".github/workflows/grade-class.yml").read_text())
    grade, merge = workflow["jobs"]["grade"], workflow["jobs"]["merge"]
    shards = grade["strategy"]["matrix"]["shard"]
    merge_runner = tmp_path / "merge-runner"
    merge_runner.mkdir()
    (merge_runner / ".venv").symlink_to(layout.root / ".venv")  # the merge job's own `make install`
    for shard in shards:
        runner = tmp_path / f"runner-{shard}"  # each matrix job is a fresh checkout on its own runner
        runner.mkdir()
        (runner / ".venv").symlink_to(layout.root / ".venv")
        context = {"matrix.shard": str(shard), "strategy.job-total": str(len(shards)),
                   "inputs.submissions": str(quick_class),
                   "secrets.KINEGRADE_SECRET": SEED}
        for step in grade["steps"]:
            if "kinegrade" in step.get("run", ""):
                env = {k: github_expressions(str(v), context) for k, v in step.get("env", {}).items()}
                shell(github_expressions(step["run"], context), runner, env, layout)
            elif step.get("uses", "").startswith("actions/upload-artifact"):
                name, path = (github_expressions(step["with"][k], context) for k in ("name", "path"))
                # download-artifact with a pattern puts each artifact in a folder named after it
                shutil.copytree(runner / path, merge_runner / name)
        assert list((runner / f"grades-{shard}").glob("*/result.json")), f"shard {shard} graded no one"
    for step in merge["steps"]:
        if "kinegrade merge" in step.get("run", ""):
            shell(step["run"], merge_runner, {}, layout)
    assert_same_class(merge_runner / "grades", unsharded)


def kubernetes_args(container: dict, env: dict[str, str]) -> str:
    """The container's command line after Kubernetes expands `$(VAR)` from the container's variables."""
    assert container["command"] == ["/bin/sh", "-c"]
    return re.sub(r"\$\(([A-Za-z_][A-Za-z0-9_]*)\)", lambda m: env[m.group(1)], " ".join(container["args"]))


def test_kubernetes_indexed_job_then_merge(layout, quick_class, unsharded, tmp_path):
    grade, merge = yaml.safe_load_all((layout.root / "examples/cluster/kubernetes-indexed-job.yaml").read_text())
    (mount,) = grade["spec"]["template"]["spec"]["containers"][0]["volumeMounts"]
    volume = tmp_path / "volume"  # the shared volume, mounted at the same path in every pod
    shutil.copytree(quick_class, volume / "submissions")

    def pod(spec: dict, env: dict[str, str]) -> None:
        container = spec["template"]["spec"]["containers"][0]
        assert container["volumeMounts"] == [mount]
        secrets = {e["name"]: SEED for e in container.get("env", []) if "secretKeyRef" in e.get("valueFrom", {})}
        command = kubernetes_args(container, {**env, **secrets}).replace(mount["mountPath"], str(volume))
        shell(command, tmp_path, {**env, **secrets}, layout)

    completions = grade["spec"]["completions"]
    for index in range(completions):  # the Job controller sets JOB_COMPLETION_INDEX in each pod
        pod(grade["spec"], {"JOB_COMPLETION_INDEX": str(index)})
    pod(merge["spec"], {})
    graded = {p.parent.name: int(p.parent.parent.name.removeprefix("shard-"))
              for p in (volume / "grades").glob("shard-*/*/result.json")}
    assert graded == {s: shard_of(s, completions) for s in graded} and set(graded.values()) == set(range(completions))
    assert_same_class(volume / "grades" / "class", unsharded)
