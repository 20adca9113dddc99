"""Kernel cgroups (grader.engine.cgroup): made with their limits, joined before the command runs, the
limits bound every process in them together, removed with whatever runs in them, swept once their
grader is gone. The tests on a real hierarchy run where this process can make cgroups (root, cgroup v1
or a delegating v2); elsewhere they skip with the reason, and fail where cgroups are required (CI)."""
from __future__ import annotations

import errno
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from helpers import cgroups_unusable

from grader.engine import cgroup

MiB = 2**20


@pytest.fixture(scope="module")
def root() -> cgroup.CgroupRoot:
    found, reason = cgroup.detect()
    if found is None:
        cgroups_unusable(reason)
    return found


@pytest.fixture
def made(root):
    made = cgroup.make_cgroup(root, 64 * MiB, 16, 1.0)
    yield made
    cgroup.remove_cgroup(made)


def _run(made: cgroup.KernelCgroup, code: str) -> subprocess.CompletedProcess:
    return subprocess.run(made.wrap([sys.executable, "-c", code]), capture_output=True, text=True, timeout=120)


def test_a_cgroup_has_its_limits(made):
    if made.version == 1:
        memory, pids = made.folder("memory"), made.folder("pids")
        assert int((memory / "memory.limit_in_bytes").read_text()) == 64 * MiB
        assert (pids / "pids.max").read_text().strip() == "16"
    else:
        assert int((made.folders[0] / "memory.max").read_text()) == 64 * MiB
        assert (made.folders[0] / "pids.max").read_text().strip() == "16"
    assert all(folder.name.startswith(f"kinegrade-{os.getpid()}-") for folder in made.folders)
    cpu = made.folder("cpu")
    if cpu is None:
        cgroups_unusable("no cpu controller: kernels get no CPU quota here")
    if made.version == 1:
        assert int((cpu / "cpu.cfs_quota_us").read_text()) == int((cpu / "cpu.cfs_period_us").read_text())  # 1 CPU
        assert int((cpu / "cpu.shares").read_text()) < 1024  # below the default weight
    else:
        assert (cpu / "cpu.max").read_text().split() == ["100000", "100000"]
        assert int((cpu / "cpu.weight").read_text()) < 100


def test_the_cpu_quota_bounds_the_processes_together(root):
    """Four busy processes in a cgroup of half a CPU use at most about half a CPU-second of CPU time a second
    of wall-clock time together (the bound the kernel enforces, not a speed)."""
    if not root.has_cpu:
        cgroups_unusable("no cpu controller: kernels get no CPU quota here")
    made = cgroup.make_cgroup(root, 256 * MiB, 16, 0.5)
    try:
        code = ("import os, time\nfor _ in range(4):\n    if os.fork() == 0:\n        end = time.monotonic() + 2\n"
                "        while time.monotonic() < end:\n            pass\n        os._exit(0)\n"
                "for _ in range(4):\n    os.wait()")
        start, before = time.monotonic(), made.cpu_seconds()
        done = _run(made, code)
        wall, used = time.monotonic() - start, made.cpu_seconds() - before
        assert done.returncode == 0, done.stderr
        # unbounded, 4 busy processes use every core of an idle machine (a busy one gives them less anyway)
        assert used <= 0.5 * wall + 0.25, (used, wall)
    finally:
        cgroup.remove_cgroup(made)


def test_a_quota_over_the_parents_is_left_to_the_parents(root):
    """cgroup v1 refuses a child's quota over its parent's: the kernel's cgroup is made all the same, bounded by
    its parent's quota (a container's --cpus below the rubric's cpus)."""
    if root.version != 1 or not root.has_cpu:
        pytest.skip("cgroup v1 with a cpu controller only: v2 takes a child's cpu.max over its parent's")
    parent = root.cgroup(f"kinegrade-{os.getpid()}-parent")
    for folder in parent.folders:
        folder.mkdir()
    try:
        (parent.folder("cpu") / "cpu.cfs_quota_us").write_text("50000")  # half a CPU
        below = cgroup.CgroupRoot(1, parent.folders, parent.controllers)
        made = cgroup.make_cgroup(below, 64 * MiB, 16, 2.0)
        try:
            assert int((made.folder("cpu") / "cpu.cfs_quota_us").read_text()) == -1
            assert (made.folder("pids") / "pids.max").read_text().strip() == "16"
        finally:
            cgroup.remove_cgroup(made)
    finally:
        cgroup.remove_cgroup(parent)


def test_the_command_runs_inside_it(made):
    done = _run(made, "print(open('/proc/self/cgroup').read())")
    assert done.returncode == 0, done.stderr
    assert done.stdout.count(made.folders[0].name) == len(made.folders)


def test_the_memory_limit_bounds_processes_together(made):
    # two children of 48 MiB each: either fits in 64 MiB, both together do not
    done = _run(made, "import mmap, os, time\nkids = []\nfor _ in range(2):\n    pid = os.fork()\n"
                      "    if pid == 0:\n        m = mmap.mmap(-1, 48 * 2**20)\n"
                      "        m[:] = bytes([1]) * len(m)\n        time.sleep(2)\n        os._exit(0)\n"
                      "    kids.append(pid)\n"
                      "print([os.waitstatus_to_exitcode(os.waitpid(p, 0)[1]) for p in kids])")
    assert done.returncode == 0, done.stderr
    assert "-9" in done.stdout
    assert made.oom_kills() >= 1


def test_shared_memory_counts(made):
    done = _run(made, "import os\nfd = os.memfd_create('m')\nfor _ in range(128):\n    os.write(fd, bytes(2**20))\n"
                      "print('held 128 MiB')")
    assert "held 128 MiB" not in done.stdout
    assert done.returncode != 0


@pytest.mark.slow  # seconds of computing: make test-fast leaves it out
def test_cpu_time_counts_children_nobody_reaped(made):
    # with SIGCHLD ignored the system reaps the children and their CPU times are added to nobody's: the
    # process tree's times miss them, the cgroup's count does not
    code = ("import os, signal, time\nsignal.signal(signal.SIGCHLD, signal.SIG_IGN)\nfor _ in range(6):\n"
            "    if os.fork() == 0:\n        end = time.process_time() + 0.25\n"
            "        while time.process_time() < end:\n            pass\n        os._exit(0)\n"
            "    try:\n        os.waitpid(-1, 0)\n    except ChildProcessError:\n        pass\n"
            "t = os.times()\nprint(t.children_user + t.children_system)")
    before = made.cpu_seconds()
    assert before is not None, "this cgroup does not count CPU time"
    done = _run(made, code)
    assert done.returncode == 0, done.stderr
    assert float(done.stdout) < 0.5  # what the tree's times would show: the children are not in them
    assert made.cpu_seconds() - before >= 1.4


@pytest.mark.slow  # seconds of computing: make test-fast leaves it out
def test_empty_files_in_a_tmpfs_count(made, sandbox_option, tmp_path):
    # an empty file in the kernel's tmpfs takes no page and no --size, but an inode and a dentry of kernel
    # memory (about 1 KiB here): 200,000 of them would be some 200 MiB, past the cgroup's 64 MiB
    if sandbox_option[-1] != "bubblewrap":
        pytest.skip("a tmpfs of its own needs bubblewrap")
    code = (f"import sys\nprint('started', flush=True)\nn = 0\nwhile n < 200_000:\n"
            f"    open(f'{tmp_path}/{{n}}', 'x').close()\n    n += 1\nprint('made', n)")
    # a tmpfs over this test's own folder (not /tmp, which may hold this very interpreter)
    command = ["bwrap", "--ro-bind", "/", "/", "--dev", "/dev", "--tmpfs", str(tmp_path), sys.executable, "-c", code]
    done = subprocess.run(made.wrap(command), capture_output=True, text=True, timeout=120)
    assert "started" in done.stdout, done.stderr
    assert "made" not in done.stdout and done.returncode != 0
    assert made.oom_kills() >= 1


def test_the_task_limit_bounds_processes(made):
    done = _run(made, "import os, time\nfor _ in range(40):\n    if os.fork() == 0:\n        time.sleep(2)\n"
                      "        os._exit(0)\nprint('forked 40')")
    assert "BlockingIOError" in done.stderr
    assert "forked 40" not in done.stdout


def test_removal_kills_what_runs_in_it(root):
    made = cgroup.make_cgroup(root, 64 * MiB, 16, 1.0)
    sleeper = subprocess.Popen(made.wrap(["sleep", "600"]))
    try:
        while not (made.folders[0] / "cgroup.procs").read_text().split():
            pass  # the shell has not joined yet
        assert cgroup.remove_cgroup(made)
        assert sleeper.wait(timeout=30) == -9
        assert not any(folder.exists() for folder in made.folders)
    finally:
        sleeper.kill()


@pytest.mark.xdist_group("leftovers")  # sweeps what every dead grader left: none may die meanwhile
def test_the_sweep_removes_cgroups_of_graders_that_are_gone(root):
    gone = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    dead_pid = int(gone.stdout)
    stale = root.cgroup(f"kinegrade-{dead_pid}-0000")
    for folder in stale.folders:
        folder.mkdir()
    mine = cgroup.make_cgroup(root, 64 * MiB, 16, 1.0)
    try:
        removed = cgroup.sweep(root)
        assert set(stale.folders) <= set(removed)
        assert not any(folder.exists() for folder in stale.folders)
        assert all(folder.exists() for folder in mine.folders)  # its grader (this process) lives
    finally:
        cgroup.remove_cgroup(stale)
        cgroup.remove_cgroup(mine)


# --- cgroup v2, on a folder laid out like one (this machine may have v1 only) ----------------------------


def _v2_tree(tmp_path: Path, controllers: str, delegated: str) -> tuple[Path, Path]:
    mount, own = tmp_path / "cgroup", tmp_path / "self-cgroup"
    (mount / "grader.scope").mkdir(parents=True)
    (mount / "cgroup.controllers").write_text(controllers)
    (mount / "grader.scope" / "cgroup.subtree_control").write_text(delegated)
    own.write_text("0::/grader.scope\n")
    return mount, own


def test_v2_cgroups_go_below_the_graders_own_and_get_its_limits(tmp_path):
    mount, own = _v2_tree(tmp_path, "cpu memory pids io", "memory pids")
    found = cgroup._candidate(mount, cgroup._own_paths(own.read_text()))
    assert found == cgroup.CgroupRoot(2, (mount / "grader.scope",), (("memory", "pids", "cpu"),))
    assert (mount / "grader.scope" / "cgroup.subtree_control").read_text() == "+cpu"  # delegated what was missing
    made = cgroup.make_cgroup(found, 300 * MiB, 68, 1.5)
    (folder,) = made.folders
    assert folder.parent == mount / "grader.scope"
    assert (folder / "memory.max").read_text() == str(300 * MiB)
    assert (folder / "pids.max").read_text() == "68"
    assert (folder / "cpu.max").read_text() == "150000 100000"
    assert int((folder / "cpu.weight").read_text()) < 100  # below the default weight
    assert made.wrap(["bwrap", "x"])[-2:] == ["bwrap", "x"]
    assert str(folder / "cgroup.procs") in made.wrap(["bwrap"])


def test_v2_without_a_cpu_controller_makes_cgroups_without_a_quota(tmp_path):
    mount, own = _v2_tree(tmp_path, "memory pids io", "memory pids")
    found = cgroup._candidate(mount, cgroup._own_paths(own.read_text()))
    assert found == cgroup.CgroupRoot(2, (mount / "grader.scope",), (("memory", "pids"),)) and not found.has_cpu
    (folder,) = cgroup.make_cgroup(found, 300 * MiB, 68, 1.0).folders
    assert (folder / "memory.max").is_file() and not (folder / "cpu.max").exists()


def test_v2_that_refuses_to_delegate_cpu_still_bounds_memory_and_tasks(tmp_path, monkeypatch):
    mount, own = _v2_tree(tmp_path, "cpu memory pids", "memory pids")
    write = Path.write_text

    def refusing(path: Path, text: str, *args, **kwargs) -> int:
        if path.name == "cgroup.subtree_control":
            raise OSError(errno.EBUSY, "Device or resource busy")
        return write(path, text, *args, **kwargs)

    monkeypatch.setattr(Path, "write_text", refusing)
    found = cgroup._candidate(mount, cgroup._own_paths(own.read_text()))
    assert found == cgroup.CgroupRoot(2, (mount / "grader.scope",), (("memory", "pids"),))


def test_v1_cpu_and_cpuacct_mounted_together_are_one_folder(tmp_path):
    mount = tmp_path / "cgroup"
    for name in ("memory", "pids", "cpu,cpuacct"):
        (mount / name).mkdir(parents=True)
        (mount / name / "cgroup.procs").write_text("")
    (mount / "cpu,cpuacct" / "cpu.cfs_quota_us").write_text("-1")
    (mount / "cpu,cpuacct" / "cpuacct.usage").write_text("0")
    for name in ("cpu", "cpuacct"):
        (mount / name).symlink_to("cpu,cpuacct")
    own = cgroup._own_paths("4:memory:/m\n3:pids:/\n2:cpu,cpuacct:/c\n")
    (mount / "memory" / "m").mkdir()
    (mount / "cpu,cpuacct" / "c").mkdir()
    found = cgroup._candidate(mount, own)
    assert found == cgroup.CgroupRoot(1, (mount / "memory" / "m", mount / "pids", mount / "cpu,cpuacct" / "c"),
                                      (("memory",), ("pids",), ("cpu", "cpuacct")))
    made = cgroup.make_cgroup(found, 64 * MiB, 16, 1.5)
    assert (made.folder("cpu") / "cpu.cfs_quota_us").read_text() == "150000" and made.folder("cpuacct") == made.folder("cpu")
    (made.folder("cpuacct") / "cpuacct.usage").write_text("2500000000")
    assert made.cpu_seconds() == 2.5
    assert len(made.wrap(["x"])) == len(["/bin/sh", "-c", "script", "name", "3"]) + 3 + 1  # joins each folder once


def test_v2_without_the_controllers_is_unusable_with_the_reason(tmp_path):
    mount, own = _v2_tree(tmp_path, "cpu io", "")
    assert cgroup.detect(mount, own) == (None, f"cgroup v2 at {mount} lacks the controllers kernels need: memory, pids")


def test_v1_and_v2_paths_of_the_grader_are_read_from_proc():
    text = "12:pids:/a/b\n4:memory:/process_api/x\n3:cpu,cpuacct:/\n0::/user.slice\n"
    assert cgroup._own_paths(text) == {"pids": "/a/b", "memory": "/process_api/x", "cpu": "/", "cpuacct": "/",
                                       "": "/user.slice"}


def test_grade_says_once_when_kernels_have_no_cgroup(tmp_path, monkeypatch, capsys):
    from helpers import run_in_process

    from grader.cli import main

    monkeypatch.setattr(cgroup, "detect", lambda: (None, "no cgroups in this test"))
    (tmp_path / "subs" / "someone").mkdir(parents=True)
    (tmp_path / "subs" / "someone" / "notes.txt").write_text("nothing submitted")
    assert main(["grade", str(tmp_path / "subs"), "--out", str(tmp_path / "out"), "--sandbox", "none", "--jobs", "1"],
                runner=run_in_process) == 0
    said = capsys.readouterr().err
    assert said.count("memory is bounded per process only, not for its whole process tree, and kernels get no "
                      "CPU quota (no cgroups in this test)") == 1


def test_the_cpu_quota_is_the_smallest_on_the_way_up_from_the_graders_cgroup(tmp_path):
    """A container's limit sits on a cgroup above the grader's own (v2 ``cpu.max``; v1 quota over period)."""
    v2 = tmp_path / "v2"
    (v2 / "kubepods" / "pod" / "grader").mkdir(parents=True)
    (v2 / "cpu.max").write_text("max 100000\n")
    (v2 / "kubepods" / "cpu.max").write_text("400000 100000\n")
    (v2 / "kubepods" / "pod" / "cpu.max").write_text("150000 100000\n")
    (v2 / "kubepods" / "pod" / "grader" / "cpu.max").write_text("max 100000\n")
    (tmp_path / "v2.txt").write_text("0::/kubepods/pod/grader\n")
    assert cgroup.cpu_quota(v2, tmp_path / "v2.txt") == 1.5
    (v2 / "kubepods" / "pod" / "cpu.max").write_text("max 100000\n")
    (v2 / "kubepods" / "cpu.max").write_text("max 100000\n")
    assert cgroup.cpu_quota(v2, tmp_path / "v2.txt") is None

    v1 = tmp_path / "v1"
    (v1 / "cpu,cpuacct" / "docker" / "abc").mkdir(parents=True)
    (v1 / "cpu,cpuacct" / "docker" / "abc" / "cpu.cfs_quota_us").write_text("200000\n")
    (v1 / "cpu,cpuacct" / "docker" / "abc" / "cpu.cfs_period_us").write_text("100000\n")
    (v1 / "cpu,cpuacct" / "cpu.cfs_quota_us").write_text("-1\n")
    (v1 / "cpu,cpuacct" / "cpu.cfs_period_us").write_text("100000\n")
    (tmp_path / "v1.txt").write_text("4:memory:/docker/abc\n3:cpu,cpuacct:/docker/abc\n")
    assert cgroup.cpu_quota(v1, tmp_path / "v1.txt") == 2.0
    assert cgroup.cpu_quota(v1, tmp_path / "missing.txt") is None


def test_the_usable_cpus_are_the_affinity_bounded_by_the_quota_rounded_up(monkeypatch):
    """``--jobs``'s default: a process pinned to 3 CPUs in a container allowed 1.5 of them runs 2 workers."""
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1, 2})
    for quota, jobs in ((None, 3), (8.0, 3), (1.5, 2), (1.0, 1), (0.25, 1)):
        monkeypatch.setattr(cgroup, "cpu_quota", lambda q=quota: q)
        assert cgroup.usable_cpus() == jobs, quota
