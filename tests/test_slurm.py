"""The shipped SLURM job array, run on a real SLURM cluster: its merged gradebook equals one unsharded run.

`.ci/run` starts a one-node cluster (`.ci/slurm-up`) and sets KINEGRADE_REQUIRE_SLURM=1, so that in CI
this test fails rather than skips when SLURM is not there.
"""
from __future__ import annotations

import os
import shutil
import subprocess

import pytest
from helpers import EXAMPLES_SEED, SMALL_CLASS, small_class, without_timing

pytestmark = [pytest.mark.slurm, pytest.mark.slow, pytest.mark.xdist_group("slurm")]

SEED = EXAMPLES_SEED  # the shared graded_small_class is the unsharded run
SHARDS = 2
#: Bounds the whole array and the merge job: the small example class takes well under a minute per shard.
WAIT_S = 900
# Each task asks for one CPU (the shipped script asks for 2) so that both shards run at once on a
# 2-CPU machine; --time bounds a task that hangs.
TASK_OPTIONS = ["--cpus-per-task=1", "--mem=1G", "--time=10"]


def slurm_unavailable() -> str | None:
    """Why no SLURM job can run here, or None when a controller answers and a node is idle."""
    if shutil.which("sbatch") is None or shutil.which("sinfo") is None:
        return "sbatch not found (install slurm-wlm and munge, then start a cluster with `sudo .ci/slurm-up`)"
    try:
        probe = subprocess.run(["sinfo", "--noheader", "--format=%t"], capture_output=True, text=True, timeout=30)
    except subprocess.TimeoutExpired:
        return "sinfo did not answer within 30 s"
    if probe.returncode != 0:
        return f"no SLURM controller answers: {probe.stderr.strip()} (start one with `sudo .ci/slurm-up`)"
    states = probe.stdout.split()
    if not {"idle", "mix"} & set(states):
        return f"no SLURM node takes jobs (node states: {', '.join(states) or 'none'})"
    return None


@pytest.fixture(scope="module")
def slurm():
    reason = slurm_unavailable()
    if reason:
        if os.environ.get("KINEGRADE_REQUIRE_SLURM"):
            pytest.fail(f"KINEGRADE_REQUIRE_SLURM is set but SLURM is unusable: {reason}")
        print(f"skipping the SLURM test: {reason}")
        pytest.skip(reason)


def sbatch(args: list[str], cwd, env: dict[str, str]) -> str:
    run = subprocess.run(["sbatch", "--parsable", *args], cwd=cwd, env=env, capture_output=True, text=True,
                         timeout=60)
    assert run.returncode == 0, f"sbatch {' '.join(args)} failed: {run.stderr}"
    return run.stdout.strip().split(";")[0]


def logs(folder) -> str:
    return "\n".join(f"--- {p.name}\n{p.read_text(errors='replace')[-3000:]}" for p in sorted(folder.glob("*.log")))


def test_slurm_array_merged_equals_one_unsharded_run(slurm, layout, tmp_path, graded_small_class):
    """The array grades the small example class (``helpers.SMALL_CLASS``): three students in two shards (ada and
    ben in shard 0, carla in 1), so that each shard grades someone and the merge joins two real parts, which is
    what the property needs; the unsharded run is ``graded_small_class``."""
    grades, log_dir = tmp_path / "slurm", tmp_path / "logs"
    log_dir.mkdir()
    submissions = small_class(layout.examples, tmp_path / "submissions")
    env = dict(os.environ, KINEGRADE_SECRET=SEED, SUBMISSIONS=str(submissions), GRADES=str(grades))
    # The commands the script's header gives, from the checkout (wherever it is), with a bounded timeout.
    array = sbatch([f"--array=0-{SHARDS - 1}", *TASK_OPTIONS, f"--output={log_dir}/array-%A_%a.log",
                    "examples/cluster/slurm-array.sbatch"], layout.root, env)
    shards = " ".join(str(grades / f"shard-{k}") for k in range(SHARDS))
    merge = [f"--dependency=afterok:{array}", "--kill-on-invalid-dep=yes", *TASK_OPTIONS, "--wait",
             f"--output={log_dir}/merge-%j.log", "--wrap", f".venv/bin/kinegrade merge {shards} --out {grades}/class"]
    try:
        waited = subprocess.run(["sbatch", *merge], cwd=layout.root, env=env, capture_output=True, text=True,
                                timeout=WAIT_S)
    except subprocess.TimeoutExpired:
        subprocess.run(["scancel", array], check=False)
        pytest.fail(f"the SLURM jobs did not finish within {WAIT_S} s\n{logs(log_dir)}")
    assert waited.returncode == 0, f"the merge job failed or never ran: {waited.stderr}\n{logs(log_dir)}"

    whole = graded_small_class
    merged = grades / "class"
    students = sorted(SMALL_CLASS)
    assert sorted(p.parent.name for p in merged.glob("*/result.json")) == students
    for k in range(SHARDS):  # every shard graded someone: the split was real
        assert list((grades / f"shard-{k}").glob("*/result.json"))
    assert (merged / "gradebook.csv").read_text() == (whole / "gradebook.csv").read_text()
    assert (merged / "class_report.md").read_text() == (whole / "class_report.md").read_text()
    for student in students:
        result = without_timing(merged / student / "result.json")
        assert result == without_timing(whole / student / "result.json")
        if os.environ.get("KINEGRADE_REQUIRE_SANDBOX"):  # the jobs' user could use bubblewrap
            assert result["extra_data"]["kinegrade"]["sandbox"] == "bubblewrap"
        assert (merged / student / "feedback.md").read_text() == (whole / student / "feedback.md").read_text()
