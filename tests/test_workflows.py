"""The CI and cluster examples are valid and call the kit the way its command line expects."""
from __future__ import annotations

import importlib.metadata
import re
import shlex

import pytest
import yaml
from helpers import NOTEBOOKS

from grader.cli import _parser

FILES = [".github/workflows/grade-class.yml", "assignments/.github/workflows/check.yml",
         "examples/cluster/kubernetes-indexed-job.yaml", "examples/cluster/slurm-array.sbatch"]
PLACEHOLDERS = [(r"\$\{\{\s*matrix\.shard\s*\}\}", "0"), (r"\$\{\{\s*strategy\.job-total\s*\}\}", "4"),
                (r"\$\{\{[^}]*\}\}", "placeholder"),
                (r"\$\(JOB_COMPLETION_INDEX\)", "0"), (r"\$SLURM_ARRAY_TASK_ID", "0"),
                (r"\$SLURM_CPUS_PER_TASK", "2"), (r"\$SLURM_ARRAY_TASK_COUNT", "4"), (r"\$grades", "grades"),
                (r"\$\{[A-Z_]+:-([^}]*)\}", r"\1"), (r'"\$@"', ""), (r"\$GITHUB_STEP_SUMMARY", "summary.md"),
                (r"\$jobid", "1")]


def commands(text: str) -> list[list[str]]:
    """Every `kinegrade ...` invocation in a file, with CI placeholders filled in."""
    found = []
    for line in text.replace("\\\n", " ").splitlines():
        match = re.search(r"(?:\.venv/bin/)?kinegrade (grade|merge|check|collect|export|report)\s[^`\n]*", line)
        if match:  # prose mentions such as `kinegrade collect` have backticks and are skipped
            command = match.group(0)
            for pattern, value in PLACEHOLDERS:
                command = re.sub(pattern, value, command)
            if command.count('"') % 2:  # the closing quote of an enclosing --wrap "..."
                command = command[: command.rindex('"')]
            found.append(shlex.split(command)[1:])
    return found


@pytest.mark.parametrize("path", FILES)
def test_every_kinegrade_command_parses(layout, path):
    found = commands((layout.root / path).read_text())
    assert found, f"{path} should run kinegrade"
    for argv in found:
        args = _parser().parse_args(argv)  # SystemExit (a failed test) on any unknown option
        assert args.command in ("grade", "merge", "check")


def test_github_matrix_shards_and_merge(layout):
    workflow = yaml.safe_load((layout.root / ".github/workflows/grade-class.yml").read_text())
    jobs = workflow["jobs"]
    shards = jobs["grade"]["strategy"]["matrix"]["shard"]
    assert shards == list(range(len(shards)))
    text = (layout.root / ".github/workflows/grade-class.yml").read_text()
    assert "--shard ${{ matrix.shard }}/${{ strategy.job-total }}" in text
    assert jobs["merge"]["needs"] == "grade"
    merge = next(s["run"] for s in jobs["merge"]["steps"] if "merge" in str(s.get("run", "")))
    assert "merge grades-* " in merge


def test_student_workflow_writes_the_job_summary(layout):
    workflow = yaml.safe_load((layout.root / "assignments/.github/workflows/check.yml").read_text())
    assert "push" in workflow[True]  # YAML reads the key `on` as True
    steps = workflow["jobs"]["check"]["steps"]
    assert any("--summary \"$GITHUB_STEP_SUMMARY\"" in str(s.get("run", "")) for s in steps)
    (check,) = [str(s["run"]) for s in steps if "kinegrade check" in str(s.get("run", ""))]
    assert [w for w in check.split() if w.endswith(".ipynb")] == [f"{name}.ipynb" for name in NOTEBOOKS]


def test_kubernetes_indexed_job(layout):
    grade, merge = yaml.safe_load_all((layout.root / "examples/cluster/kubernetes-indexed-job.yaml").read_text())
    assert grade["kind"] == merge["kind"] == "Job"
    spec = grade["spec"]
    assert spec["completionMode"] == "Indexed" and spec["completions"] == spec["parallelism"]
    args = " ".join(spec["template"]["spec"]["containers"][0]["args"])
    assert f"--shard auto/{spec['completions']}" in args and "$(JOB_COMPLETION_INDEX)" in args
    merged = " ".join(merge["spec"]["template"]["spec"]["containers"][0]["args"])
    assert all(f"shard-{k}" in merged for k in range(spec["completions"]))


def test_slurm_array(layout):
    text = (layout.root / "examples/cluster/slurm-array.sbatch").read_text()
    low, high = map(int, re.search(r"#SBATCH --array=(\d+)-(\d+)", text).groups())
    assert low == 0 and '--shard "auto/$SLURM_ARRAY_TASK_COUNT"' in text  # N follows the array's size
    merge = next(line for line in text.splitlines() if "--dependency=afterok" in line)
    assert all(f"shard-{k}" in merge for k in range(high + 1))


def test_student_workflow_installs_the_released_wheel_with_nothing_to_edit(layout):
    """The workflow `release` writes installs the checker from the wheel in the student's repository: no
    placeholder, no line to edit, never the kit's own repository (which holds solutions/)."""
    text = (layout.root / "assignments/.github/workflows/check.yml").read_text()
    workflow = yaml.safe_load(text)
    assert "COURSE" not in text and "INSTRUCTOR" not in text and "git+" not in text
    assert workflow["env"]["KINEGRADE_PACKAGE"] == "./kit/kinegrade-{}-py3-none-any.whl".format(
        importlib.metadata.version("kinegrade"))
    runs = " ".join(str(s.get("run", "")) for s in workflow["jobs"]["check"]["steps"])
    assert 'pip install --quiet "$KINEGRADE_PACKAGE"' in runs
    assert "bubblewrap" not in runs and "[grade]" not in runs  # a student's check needs neither


def _userns_lines(steps: list[dict]) -> list[str]:
    """The lines of ``steps``' scripts that lift Ubuntu's AppArmor restriction on user namespaces."""
    return [line.strip() for s in steps for line in str(s.get("run", "")).splitlines() if "apparmor" in line]


def test_the_kits_own_ci_is_dot_ci_run_as_root_and_nothing_else(layout):
    """ci.yml runs .ci/run, whole and as root, after lifting the AppArmor restriction the way the shipped
    class workflow does; no step of its own runs a test or lint command, so the two cannot drift."""
    workflow = yaml.safe_load((layout.root / ".github/workflows/ci.yml").read_text())
    assert {"push", "pull_request"} <= set(workflow[True])  # YAML reads the key `on` as True
    (job,) = workflow["jobs"].values()
    steps = job["steps"]
    runs = [str(s["run"]) for s in steps if "run" in s]
    (ci_run,) = [i for i, s in enumerate(steps) if ".ci/run" in str(s.get("run", ""))]
    assert shlex.split(steps[ci_run]["run"]) == ["sudo", "env", "PATH=$PATH", ".ci/run"]  # this job's Python, as root
    assert ci_run == len(steps) - 1, "the run is .ci/run's; nothing comes after it"
    for run in runs:
        assert not re.search(r"\b(make|pytest|ruff|mypy|kinegrade|pip)\b", run), f"ci.yml runs its own {run!r}"
    class_steps = yaml.safe_load((layout.root / ".github/workflows/grade-class.yml").read_text())["jobs"]["grade"]["steps"]
    lift = _userns_lines(class_steps)
    assert lift and _userns_lines(steps[:ci_run]) == lift


def test_dot_ci_run_installs_the_tools_and_runs_lint_and_the_whole_suite_with_nothing_skipped(layout):
    path = layout.root / ".ci/run"
    assert path.stat().st_mode & 0o111, ".ci/run must be executable"
    lines = [line.strip() for line in path.read_text().splitlines()]
    for tool in ("bubblewrap", "chromium", "slurm-wlm", "munge"):
        assert any(f"need+=({tool})" in line for line in lines), tool
    assert lines.index("make lint") < lines.index("make test")
    exported = next(line for line in lines if line.startswith("export KINEGRADE_REQUIRE_"))
    for name in ("SANDBOX", "BROWSER", "SLURM", "CGROUPS"):
        assert f"KINEGRADE_REQUIRE_{name}=1" in exported, name
