"""A grading process that is stopped (SIGTERM from a cluster or a container, Ctrl-C on a terminal) stops
soon, leaves no process behind, and records nothing it did not finish: every result it wrote is the one
an undisturbed run writes (a notebook cut off by the stop is never recorded as the student's crash),
and the same command run again grades the rest."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import psutil
import pytest
from helpers import EXAMPLES_SEED, small_class, without_timing

pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("leftovers")]

#: How long the test waits for a first result, and then for the stopped process to end: bounds against
#: a hang, far above what either takes.
FIRST_RESULT_S, STOPPED_S = 600, 120
@pytest.mark.parametrize(("jobs", "how"), [(1, "SIGTERM"), (2, "SIGTERM"), (2, "Ctrl-C")])
def test_a_stopped_batch_ends_at_once_and_keeps_only_whole_results(jobs, how, tmp_path, layout, sandbox_option,
                                                                  graded_small_class):
    """The batch is the small example class (``helpers.SMALL_CLASS``): stopped after its first result it is
    stopped mid-batch at either --jobs, and its undisturbed run is ``graded_small_class``."""
    out = tmp_path / "out"
    submissions = small_class(layout.examples, tmp_path / "submissions")
    argv = [sys.executable, "-m", "grader", "grade", str(submissions), "--out", str(out), "--jobs", str(jobs),
            "--seed", EXAMPLES_SEED, *sandbox_option]
    # a process group of its own and Ctrl-C's default action, as a terminal gives them (a shell starts a background
    # job, e.g. this test run, with SIGINT ignored, and an ignored signal stays ignored in every child)
    grading = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
                               preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    waited = time.monotonic()
    while not list(out.glob("*/result.json")) and grading.poll() is None:
        assert time.monotonic() - waited < FIRST_RESULT_S, "no student was graded"
        time.sleep(0.2)
    assert grading.poll() is None, "the batch finished before it could be stopped"
    started = psutil.Process(grading.pid).children(recursive=True)  # workers, kernels, sandboxes
    if how == "Ctrl-C":  # the terminal sends SIGINT to the whole foreground process group
        os.killpg(grading.pid, signal.SIGINT)
    else:  # a cluster or a container stopping sends SIGTERM to the grader
        grading.send_signal(signal.SIGTERM)
    _, err = grading.communicate(timeout=STOPPED_S)

    assert grading.returncode == (130 if how == "Ctrl-C" else 143), err[-3000:]
    said = "interrupted" if how == "Ctrl-C" else "terminated (SIGTERM)"
    assert f"kinegrade grade: {said}: every result already written is complete" in err
    assert "Traceback" not in err and "Task exception" not in err, err[-3000:]
    _, alive = psutil.wait_procs(started, timeout=10)
    assert alive == [], [p.cmdline() for p in alive]
    written = sorted(p.parent.name for p in out.glob("*/result.json"))
    students = len([d for d in submissions.iterdir() if d.is_dir()])
    assert written and len(written) < students  # stopped mid-batch
    for student in written:
        assert without_timing(out / student / "result.json") == without_timing(
            graded_small_class / student / "result.json"), student

    if how == "SIGTERM":  # the same command again grades the others and keeps what was done
        again = subprocess.run(argv, capture_output=True, text=True, timeout=1800)
        assert again.returncode == 0, again.stderr[-3000:]
        assert f"{students - len(written)} graded, {len(written)} unchanged since the last run" in again.stdout
        assert (out / "gradebook.csv").read_bytes() == (graded_small_class / "gradebook.csv").read_bytes()


def test_a_batch_killed_outright_leaves_no_worker_grading_for_nobody(tmp_path, layout, sandbox_option):
    """SIGKILL gives the batch's process no chance to end its workers (children of the fork server): each
    worker sees its batch gone, ends its kernel and exits, and the fork server and resource tracker go too."""
    out = tmp_path / "out"
    grading = subprocess.Popen([sys.executable, "-m", "grader", "grade", str(layout.examples), "--out", str(out),
                                "--jobs", "2", "--seed", EXAMPLES_SEED, *sandbox_option],
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    waited = time.monotonic()
    while len([p for p in psutil.Process(grading.pid).children(recursive=True)
               if "ipykernel" in " ".join(p.cmdline()) or p.name() == "bwrap"]) < 2 and grading.poll() is None:
        assert time.monotonic() - waited < FIRST_RESULT_S, "the workers started no kernels"
        time.sleep(0.2)
    started = psutil.Process(grading.pid).children(recursive=True)
    grading.kill()  # and not reaped yet: a dead batch that is a zombie is gone all the same
    _, alive = psutil.wait_procs(started, timeout=30)
    assert alive == [], [p.cmdline() for p in alive]
    grading.wait()


#: A ``kinegrade grade`` process that has a child no list of the grader's holds (as a kernel whose start the stop
#: cut short) when its command is stopped; it prints the child's pid first.
STRAY = '''
import subprocess, sys
import grader.cli
from grader.errors import Terminated

stray = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(300)"], stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL)
print(stray.pid, flush=True)

def stopped(args, layout):
    raise Terminated()

grader.cli._grade = stopped
sys.argv = ["kinegrade", "grade", sys.argv[1]]
sys.exit(grader.cli.main())
'''


def test_a_stopped_command_leaves_no_process_that_no_list_held(tmp_path):
    """The stop's last step kills every process under the command's own: what the kernels' and workers' own
    shutdowns cannot name (a launch cut short) does not live on, orphaned, after the grader has gone."""
    done = subprocess.run([sys.executable, "-c", STRAY, str(tmp_path)], capture_output=True, text=True, timeout=120)
    assert done.returncode == 143, done.stderr[-3000:]
    assert "kinegrade grade: terminated (SIGTERM)" in done.stderr and "Traceback" not in done.stderr
    pid = int(done.stdout.split()[0])
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and psutil.pid_exists(pid) and psutil.Process(pid).status() != psutil.STATUS_ZOMBIE:
        time.sleep(0.1)
    alive = psutil.pid_exists(pid) and psutil.Process(pid).status() != psutil.STATUS_ZOMBIE
    if alive:
        psutil.Process(pid).kill()
    assert not alive, "the child lives on"
