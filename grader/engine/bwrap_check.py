"""Whether bubblewrap can be used here, and the refusal ``grade`` gives when it cannot: standard library only.

``make grade`` runs this file with the system's Python before it installs anything (the grading stack is about
900 MB), so that a machine without a usable bubblewrap hears the same message as ``kinegrade grade`` gives, at
once: ``python3 grader/engine/bwrap_check.py MODE`` exits 0 when grading can go on with ``MODE`` (one of
:data:`SANDBOX_MODES`), 1 with the refusal, 2 for an unknown mode. :mod:`.sandbox` probes with the kernel's
own bubblewrap command and words its refusal with :func:`refusal`.
"""
from __future__ import annotations

import re
import shutil
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

__all__ = ["SANDBOX_MODES", "installed_problem", "run_problem", "refusal", "unknown_mode", "preflight"]

#: ``auto``: bubblewrap where it works (``grade`` refuses to go on without it); ``bubblewrap``: fail
#: before grading when it cannot be used; ``none``: plain kernels, on request only.
SANDBOX_MODES = ("auto", "bubblewrap", "none")
_APPARMOR_USERNS = Path("/proc/sys/kernel/apparmor_restrict_unprivileged_userns")
_USERNS_REFUSED = re.compile(r"uid map|user namespace|new namespace|unshare|Operation not permitted", re.I)


def installed_problem() -> str | None:
    """None when a recent enough bubblewrap is installed; else what is wrong and how to fix it."""
    if not sys.platform.startswith("linux"):
        return "bubblewrap exists only on Linux"
    if shutil.which("bwrap") is None:
        return ("bubblewrap (bwrap) is not installed: install it (Debian or Ubuntu: sudo apt-get install "
                "bubblewrap; Fedora: sudo dnf install bubblewrap)")
    try:
        usage = subprocess.run(["bwrap", "--help"], capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.TimeoutExpired) as exc:
        return f"bubblewrap is installed but failed to start: {exc}"
    if usage.returncode == 0 and "--size" not in usage.stdout:
        return ("bubblewrap is too old: it has no --size for the kernel's size-limited /tmp (version 0.6 or "
                "later has it); install a newer bubblewrap")
    return None


def run_problem(command: Sequence[str]) -> str | None:
    """None when ``command`` (a bubblewrap command running Python that prints ``ok``) works; else what is
    wrong and how to fix it: user namespaces blocked (AppArmor on Ubuntu 23.10+), or another failure."""
    try:
        done = subprocess.run(list(command), capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.TimeoutExpired) as exc:
        return f"bubblewrap is installed but failed to start: {exc}"
    if done.returncode == 0 and done.stdout.strip() == "ok":
        return None
    said = done.stderr.strip()[:300] or f"exit status {done.returncode}"
    if _USERNS_REFUSED.search(said):
        restricted = ""
        try:
            if _APPARMOR_USERNS.read_text().strip() == "1":
                restricted = " (kernel.apparmor_restrict_unprivileged_userns is 1 here)"
        except OSError:
            pass
        return (f"bubblewrap is installed but may not create user namespaces{restricted}: {said}. On Ubuntu "
                f"23.10 and later AppArmor blocks them: allow them with `sudo sysctl -w "
                f"kernel.apparmor_restrict_unprivileged_userns=0`, or load the bwrap-userns-restrict profile "
                f"(sudo cp /usr/share/apparmor/extra-profiles/bwrap-userns-restrict /etc/apparmor.d/ && "
                f"sudo apparmor_parser -r /etc/apparmor.d/bwrap-userns-restrict)")
    return f"bubblewrap is installed but cannot create a sandbox here: {said}"


def refusal(problem: str) -> str:
    """What ``grade`` says when it will not grade students' code because bubblewrap cannot be used."""
    return (f"{problem}. Without a sandbox, student code runs with your user's rights (it can read solutions/ "
            f"and other students' work); if you trust this code, grade with --sandbox none "
            f"(or KINEGRADE_SANDBOX=none).")


def unknown_mode(mode: str) -> str:
    """What ``grade`` says of a sandbox mode it does not know (from ``KINEGRADE_SANDBOX``)."""
    return f"KINEGRADE_SANDBOX={mode!r}: expected one of {', '.join(SANDBOX_MODES)}"


def _preflight_command() -> list[str]:
    """The namespaces and mounts a kernel's sandbox needs, around this Python (the system's: nothing is
    installed yet when ``make grade`` asks)."""
    import os

    user_ns = [] if os.geteuid() == 0 else ["--unshare-user"]
    return ["bwrap", *user_ns, "--unshare-pid", "--unshare-net", "--unshare-ipc", "--unshare-uts",
            "--unshare-cgroup-try", "--die-with-parent", "--new-session", "--ro-bind", "/", "/",
            "--proc", "/proc", "--dev", "/dev", "--perms", "1777", "--size", str(2**20), "--tmpfs", "/tmp",
            sys.executable, "-c", "print('ok')"]


def preflight(mode: str) -> tuple[int, str]:
    """``make grade``'s check before installing: (exit status, message) for grading with ``mode``."""
    if mode not in SANDBOX_MODES:
        return 2, f"kinegrade grade: {unknown_mode(mode)}"
    if mode == "none":
        return 0, ""
    problem = installed_problem() or run_problem(_preflight_command())
    return (0, "") if problem is None else (1, f"kinegrade grade: error: {refusal(problem)}")


if __name__ == "__main__":
    status, message = preflight(sys.argv[1].strip() if len(sys.argv) > 1 else "auto")
    if message:
        print(message, file=sys.stderr)
    sys.exit(status)
