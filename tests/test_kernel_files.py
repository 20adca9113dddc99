"""What the grader reads back from a kernel, and what kernels share: the kernel's log is read without
following a link, without blocking and only as a bounded tail; each concurrent kernel gets a uid of its
own; the kernel can write only size-limited tmpfs folders, whose size is a validated rubric limit."""
from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from grader.engine import sandbox
from grader.engine.kernel import UID_RANGE, KernelLaunch, lease_uid, read_log_tail
from grader.engine.sandbox import CONN_BYTES, CONN_INSIDE, Sandbox
from grader.errors import RubricError
from grader.rubric import KernelLimits, load_rubric

SECRET = "host-secret-4711"


def test_the_log_tail_is_bounded(tmp_path):
    log = tmp_path / "kernel.log"
    log.write_bytes(b"x" * 10_000 + b"the end")
    assert read_log_tail(log, limit=100) == "x" * 93 + "the end"
    assert read_log_tail(tmp_path / "missing.log") == ""


@pytest.mark.parametrize("replacement", ["fifo", "dev_zero", "host_file", "dangling"])
def test_a_log_replaced_by_a_fifo_or_a_link_gives_nothing_at_once(tmp_path, replacement):
    log = tmp_path / "kernel.log"
    secret = tmp_path / "secret.txt"
    secret.write_text(SECRET)
    if replacement == "fifo":
        os.mkfifo(log)  # an open without O_NONBLOCK would wait for a writer forever
    elif replacement == "dev_zero":
        log.symlink_to("/dev/zero")  # a read to the end would never end
    elif replacement == "host_file":
        log.symlink_to(secret)
    else:
        log.symlink_to(tmp_path / "nowhere")
    # in a child process with a deadline: a hang fails the test instead of stopping the suite
    code = f"from grader.engine.kernel import read_log_tail; print(repr(read_log_tail(__import__('pathlib').Path({str(log)!r}))))"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "''"


def test_the_log_is_outside_every_folder_of_the_kernel(tmp_path):
    launch = KernelLaunch(tmp_path / "work", tmp_path / "conn")
    assert launch.log_path.parent == tmp_path
    assert not launch.log_path.is_relative_to(launch.workdir) and not launch.log_path.is_relative_to(launch.conn_dir)


#: bubblewrap's options by the number of operands they take; one not listed fails the test below, so
#: that a new option is judged there before it is used.
BWRAP_OPERANDS = {"--unshare-user": 0, "--unshare-pid": 0, "--unshare-net": 0, "--unshare-ipc": 0, "--unshare-uts": 0,
                  "--unshare-cgroup-try": 0, "--die-with-parent": 0, "--new-session": 0, "--proc": 1, "--dev": 1,
                  "--tmpfs": 1, "--dir": 1, "--remount-ro": 1, "--chdir": 1, "--perms": 1, "--size": 1, "--ro-bind": 2,
                  "--symlink": 2, "--bind": 2, "--bind-try": 2, "--dev-bind": 2, "--dev-bind-try": 2, "--file": 2,
                  "--bind-data": 2}


@pytest.mark.parametrize("euid", [0, 1000], ids=["root", "not root"])
def test_the_sandbox_binds_no_host_folder_writable_only_tmpfs_of_a_size(tmp_path, monkeypatch, euid):
    """Whatever uid the grader has, the kernel's writable places are tmpfs folders of a size; every host path
    is bound read-only; bubblewrap's own tmpfs folders (its root, /dev) are made read-only last."""
    monkeypatch.setattr(os, "geteuid", lambda: euid)
    launch = KernelLaunch(tmp_path / "run" / "work", tmp_path / "run" / "conn", disk_bytes=64 * 2**20)
    args = Sandbox("bubblewrap")._bwrap_args(launch)
    assert args[0] == "bwrap" and ("--unshare-user" in args) == (euid != 0)
    steps, sized, i = [], None, 1
    while i < len(args):
        option = args[i]
        assert option in BWRAP_OPERANDS, f"{option}: an option this test does not know"
        operands = args[i + 1:i + 1 + BWRAP_OPERANDS[option]]
        i += 1 + len(operands)
        if option == "--size":  # the size of the next mount, which must be a tmpfs
            sized = int(operands[0])
        elif option != "--perms":
            steps.append((option, *operands, sized if option == "--tmpfs" else None))
            sized = None
    options = {step[0] for step in steps}
    assert not options & {"--bind", "--bind-try", "--dev-bind", "--dev-bind-try", "--file", "--bind-data"}
    read_only = {step[1] for step in steps if step[0] == "--remount-ro"}
    tmpfs = {step[1]: step[2] for step in steps if step[0] == "--tmpfs"}
    for folder, size in tmpfs.items():
        assert folder in read_only or (size is not None and size <= launch.disk_bytes), (folder, size)
    assert tmpfs[CONN_INSIDE] == CONN_BYTES and tmpfs["/tmp"] == tmpfs[str(launch.workdir)] == 64 * 2**20
    assert steps[-2:] == [("--remount-ro", "/dev", None), ("--remount-ro", "/", None)]
    # of the grader's folders for this kernel, only the connection file and the submission's copy, read-only
    bound = [step for step in steps if step[0] == "--ro-bind" and Path(step[1]).is_relative_to(tmp_path)]
    assert bound == [("--ro-bind", str(launch.workdir), "/kinegrade/submission", None),
                     ("--ro-bind", str(launch.connection_file), f"{CONN_INSIDE}/kernel.json", None)]


def test_concurrent_leases_get_different_uids_and_a_released_one_is_reused(tmp_path):
    locks = tmp_path / "uids"
    first, fd1 = lease_uid(locks, 0)
    second, fd2 = lease_uid(locks, 0)  # the same start: the first is taken, so the next one
    assert first != second and {first, second} <= set(UID_RANGE)
    os.close(fd1)
    again, fd3 = lease_uid(locks, 0)
    assert again == first
    os.close(fd2)
    os.close(fd3)


def test_a_uid_held_by_another_process_is_not_given_out(tmp_path):
    locks = tmp_path / "uids"
    holder = subprocess.Popen([sys.executable, "-c", textwrap.dedent(f"""
        import sys
        from pathlib import Path
        from grader.engine.kernel import lease_uid
        uid, fd = lease_uid(Path({str(locks)!r}), 7)
        print(uid, flush=True)
        sys.stdin.read()
    """)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        held = int(holder.stdout.readline())
        mine, fd = lease_uid(locks, 7)
        assert mine != held
        os.close(fd)
    finally:
        holder.communicate("", timeout=30)


def test_a_uid_of_an_account_of_the_machine_is_not_given_out(tmp_path, monkeypatch):
    import pwd

    account = UID_RANGE[3]  # as the slurm user's 64030 is on a Debian machine with SLURM
    real = pwd.getpwuid

    def getpwuid(uid):
        if uid == account:
            return real(0)
        raise KeyError(uid)

    monkeypatch.setattr(pwd, "getpwuid", getpwuid)
    uid, fd = lease_uid(tmp_path / "uids", 3)
    os.close(fd)
    assert uid == UID_RANGE[4]


def test_a_lock_folder_others_can_write_is_refused(tmp_path):
    locks = tmp_path / "uids"
    locks.mkdir(mode=0o777)
    locks.chmod(0o777)
    with pytest.raises(OSError, match="not a private folder"):
        lease_uid(locks, 0)


def test_the_disk_limit_is_a_validated_rubric_setting(tmp_path, layout):
    assert KernelLimits().disk_mb == 256
    source = (layout.root / "grader" / "rubrics" / "02_quaternions.toml").read_text()
    for value, ok in (("64", True), ("0", False), ("'big'", False), ("1.5", False)):
        path = tmp_path / "02_quaternions.toml"
        path.write_text(source + f"\n[limits]\ndisk_mb = {value}\n")
        if ok:
            assert load_rubric(path).limits.disk_mb == int(value)
        else:
            with pytest.raises(RubricError, match=r"\[limits\] disk_mb: must be a whole number >= 1"):
                load_rubric(path)


@pytest.mark.slow
@pytest.mark.parametrize("replacement", ["fifo", "dev_zero", "host_file"])
def test_a_kernel_that_swaps_its_log_and_dies_at_start_is_reported_without_a_hang_or_a_leak(
        tmp_path, layout, rubrics, monkeypatch, replacement):
    """Without bubblewrap a kernel can reach its log by /proc/self/fd/1: it swaps it and dies before it is up,
    which makes the grader read the log for the error message."""
    import nbformat

    from grader.engine.execute import run_notebook
    from grader.engine.kernel import prepare_kernel
    from grader.engine.sandbox import Sandbox
    from grader.errors import KernelStartError

    secret = tmp_path / "secret.txt"
    secret.write_text(SECRET)
    target = {"dev_zero": "/dev/zero", "host_file": str(secret)}.get(replacement)
    swap = ("import os, sys\nlog = os.readlink('/proc/self/fd/1')\nos.remove(log)\n"
            + ("os.mkfifo(log)\n" if target is None else f"os.symlink({target!r}, log)\n") + "sys.exit(3)\n")
    monkeypatch.setattr(Sandbox, "kernel_command", lambda self, launch, info_fd=None: [sys.executable, "-c", swap])
    sandbox = Sandbox("none")
    (tmp_path / "sub").mkdir()
    launch, _ = prepare_kernel(sandbox, rubrics["02_quaternions"], tmp_path / "sub", layout.data, tmp_path / "run")
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell("1")])
    with pytest.raises(KernelStartError, match="did not start") as info:
        run_notebook(nb, rubrics["02_quaternions"], {}, sandbox, launch)
    assert SECRET not in str(info.value) and len(str(info.value)) < 3000
    assert launch.log_path.is_symlink() or launch.log_path.is_fifo()  # the swap did happen


def test_every_folder_python_imports_from_is_found_but_the_kept_ones(tmp_path):
    (tmp_path / "usr/lib/app/third_party/six.py").parent.mkdir(parents=True)
    (tmp_path / "usr/lib/app/third_party/six.py").write_text("")
    (tmp_path / "usr/lib/app/third_party/deep/more.py").parent.mkdir()  # inside a found folder: not listed again
    (tmp_path / "usr/lib/app/third_party/deep/more.py").write_text("")
    (tmp_path / "usr/lib/other/pkg").mkdir(parents=True)  # a package, by its __init__.py alone
    (tmp_path / "usr/lib/other/pkg/__init__.py").write_text("")
    (tmp_path / "usr/share/wheels").mkdir(parents=True)
    (tmp_path / "usr/share/wheels/pip-24.0-py3-none-any.whl").write_bytes(b"PK")
    (tmp_path / "usr/lib/ext/_fast.cpython-311-x86_64-linux-gnu.so").parent.mkdir(parents=True)
    (tmp_path / "usr/lib/ext/_fast.cpython-311-x86_64-linux-gnu.so").write_bytes(b"")
    (tmp_path / "usr/lib/x86_64-linux-gnu").mkdir(parents=True)  # shared libraries only: not Python
    (tmp_path / "usr/lib/x86_64-linux-gnu/libz.so.1").write_bytes(b"")
    (tmp_path / "usr/lib/python3.11/encodings").mkdir(parents=True)  # the kernel's standard library: kept
    (tmp_path / "usr/lib/python3.11/os.py").write_text("")
    (tmp_path / "usr/lib/python3.11/encodings/__init__.py").write_text("")
    (tmp_path / "usr/bin").mkdir()  # above nothing kept, but kept itself: a program folder
    (tmp_path / "usr/bin/tool.py").write_text("")
    (tmp_path / "usr/lib/link").symlink_to(tmp_path / "usr/lib/app/third_party")  # links are not followed
    (tmp_path / "opt").mkdir()
    (tmp_path / "opt/loose.py").write_text("")  # above a kept folder: entered, never itself given
    (tmp_path / "opt/env/lib").mkdir(parents=True)
    (tmp_path / "opt/env/lib/mod.py").write_text("")
    (tmp_path / "usr/lib/x86_64-linux-gnu/libstdc++.so.6.0.30-gdb.py").write_text("")  # beside libraries: alone
    (tmp_path / "etc").mkdir()
    (tmp_path / "etc/backup.zip").write_bytes(b"PK")  # a bound folder itself is never hidden: the file is
    (tmp_path / "etc/python3.11").mkdir()
    (tmp_path / "etc/python3.11/sitecustomize.py").write_text("")
    kept = (tmp_path / "usr/lib/python3.11", tmp_path / "usr/bin", tmp_path / "opt/env")
    found = sandbox._python_trees((tmp_path / "usr", tmp_path / "opt", tmp_path / "etc"), kept)
    assert [p.relative_to(tmp_path).as_posix() for p in found] == [
        "etc/backup.zip", "etc/python3.11", "usr/lib/app/third_party", "usr/lib/ext", "usr/lib/other",
        "usr/lib/x86_64-linux-gnu/libstdc++.so.6.0.30-gdb.py", "usr/share/wheels"]
