"""Benchmark: the cost of grading against the targets of issue 25, with a verdict for each.

Run from the checkout: ``.venv/bin/python benchmarks/bench.py`` (``make bench``; ``--quick`` for a short
development run that prints and writes nothing). Every figure is a whole process (or, for (3), a kernel)
on this machine; configurations that are compared run alternately (A B A B ...) in one run, so that a
change in the machine's load hits both, and a ratio is the ratio of the medians with the range of the
paired (same round) ratios. Targets:
  (1) one complete submission, ``kinegrade grade <student> --jobs 1``, against a plain nbclient process
      executing the same notebooks one after the other: <= 1.0 x;
  (2) the same submission at the default ``--jobs`` (the machine's cores) against plain nbclient running
      the same notebooks in as many parallel processes: <= 1.0 x;
  (3) a sandboxed kernel (its folders, cgroup, bubblewrap, boot script) ready to run its first cell against
      a plain ``ipykernel`` of the same interpreter: <= 1.2 x;
  (4) a mixed class (complete, buggy, untouched, one in ten timing out): ``--jobs 2`` >= 1.9 x ``--jobs 1``,
      and a timing-out student costs its timeout once (``--class-size 200``: the full-size class, once);
  (5) a student's ``kinegrade check`` of one notebook against plain nbclient executing it: <= 1.2 x;
  (6) peak RSS of a process grading students the way a worker does: <= 400 MB (kernels apart).
Then where a warm worker's time goes (wall time per stage, and cProfile's busiest functions), and, with
``--fair-share`` alone, an honest notebook's share of one core beside a student who starts busy processes.
Writes the figures, with the machine, the versions and the date, between the markers in benchmarks/README.md.
"""
from __future__ import annotations

import argparse
import asyncio
import contextlib
import dataclasses
import datetime
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

# Standard library only up here: `--plain` children must not pay for importing the grader.
ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "benchmarks" / "README.md"
MARKERS = {"main": ("<!-- bench:begin (written by benchmarks/bench.py; do not edit by hand) -->",
                    "<!-- bench:end -->"),
           "class": ("<!-- bench-class:begin (written by benchmarks/bench.py --class-size; do not edit by hand) -->",
                     "<!-- bench-class:end -->")}
#: One in ten times out, as in a real class; it sits mid-decade so that no sample ends on it.
PATTERN = ("ada_complete", "carla_buggy", "ben_untouched", "ada_complete", "eve_loops",
           "carla_buggy", "ben_untouched", "ada_complete", "carla_buggy", "ben_untouched")
KINDS = {"ada_complete": "complete", "carla_buggy": "buggy", "ben_untouched": "untouched", "eve_loops": "timing-out"}
#: ``--quick``'s class: one student of each kind, the timing-out one included.
QUICK_CLASS = ("ada_complete", "carla_buggy", "eve_loops", "ben_untouched")
SEED = "bench"
#: (rounds of (1), (2), (5); rounds of (3); rounds of (4); class size of (4)): the default run and --quick's.
#: (4) runs once in the default run: a round of its class of ten (the mix of the 200) takes some four minutes
#: idle, and the whole run must stay within BUDGET_MINUTES; ``--class-size 200`` is its full-size check.
DEFAULTS = {"rounds": 3, "kernel_rounds": 6, "class_rounds": 1, "students": 10}
QUICK = {"rounds": 1, "kernel_rounds": 3, "class_rounds": 1, "students": len(QUICK_CLASS)}
#: How long the default run may take on an idle 2-core machine.
BUDGET_MINUTES = 12
CELL_TIMEOUT = 10  # seconds: what the timing-out student waits out, per --timeout
CHECKED = "01_rotations"  # the notebook of (5)


def cores() -> int:
    """The cores this process may use: what ``kinegrade grade`` takes as its default ``--jobs``."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def plain_execute(folder: Path, part: int = 0, parts: int = 1) -> None:
    """The floor: nbclient executing notebooks of ``folder`` one after the other, as a bare process would
    (``part`` of ``parts``: every ``parts``-th notebook from the ``part``-th, in name order)."""
    import nbformat
    from jupyter_client.manager import KernelManager
    from nbclient import NotebookClient

    for k, path in enumerate(sorted(folder.glob("*.ipynb"))[part::parts]):
        nb = nbformat.read(path, 4)
        # the ipc transport, as the grader's kernels use: no TCP port, no "without encryption" warning
        km = KernelManager(transport="ipc", ip=str(folder / f".kernel-{part}-{k}"))
        NotebookClient(nb, km=km, timeout=120, resources={"metadata": {"path": str(folder)}}).execute()


def say(text: str) -> None:
    """Progress on stderr, so that a long run shows where it is."""
    print(f"[{time.strftime('%H:%M:%S')}] {text}", file=sys.stderr, flush=True)


def _cpu_group() -> Path | None:
    """A fresh cgroup to count one run's CPU time in (cgroup v1's ``cpuacct``, which only counts, else a v2
    folder), or None where this process cannot make one (not root). The grader makes its kernels' cgroups
    below its own, so the count holds the process, its kernels and their sandboxes, alive or gone."""
    for parent, counter in ((Path("/sys/fs/cgroup/cpuacct"), "cpuacct.usage"), (Path("/sys/fs/cgroup"), "cpu.stat")):
        if not (parent / "cgroup.procs").is_file():
            continue
        folder = parent / f"bench-{os.getpid()}-{time.monotonic_ns()}"
        try:
            folder.mkdir()
        except OSError:
            continue
        if (folder / counter).is_file():
            return folder
        folder.rmdir()
    return None


def _cpu_seconds(folder: Path) -> float:
    if (folder / "cpuacct.usage").is_file():
        return int((folder / "cpuacct.usage").read_text()) / 1e9
    stat = dict(line.split() for line in (folder / "cpu.stat").read_text().splitlines())
    return int(stat["usage_usec"]) / 1e6


def _join(folder: Path) -> None:  # in the child, before exec: it and everything it starts count there
    (folder / "cgroup.procs").write_text(str(os.getpid()))


def timed(*argvs: list[str]) -> tuple[float, float]:
    """Wall time of the processes ``argvs`` started together, until the last has ended, and the CPU seconds
    they and their descendants used (counted in a cgroup of their own; else the reaped children's times,
    which miss a kernel no one waited for)."""
    import functools
    import resource

    group = _cpu_group()
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    children = [subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=ROOT,
                                 preexec_fn=functools.partial(_join, group) if group else None)
                for argv in argvs]
    codes = [child.wait() for child in children]
    wall = time.perf_counter() - start
    if group is not None:
        cpu = _cpu_seconds(group)
        # a kernel's cgroup its grader could not remove in time (a loaded machine) is removed once it is empty;
        # one still holding a process is left, and this group with it
        for child in [c for c in group.iterdir() if c.is_dir()]:
            with contextlib.suppress(OSError):
                child.rmdir()
        with contextlib.suppress(OSError):
            group.rmdir()
    else:
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = sum(getattr(after, f) - getattr(before, f) for f in ("ru_utime", "ru_stime"))
    if any(codes):
        raise SystemExit(f"bench: {' '.join(argvs[codes.index(next(c for c in codes if c))])} failed")
    return wall, cpu


def alternate(configs: dict[str, list[list[str]]], rounds: int, before=None,
              cpu: dict[str, list[float]] | None = None) -> dict[str, list[float]]:
    """Wall times of each configuration (processes started together), run A B A B ... for ``rounds`` rounds;
    their CPU seconds into ``cpu`` when given."""
    times: dict[str, list[float]] = {name: [] for name in configs}
    for round_ in range(rounds):
        for name, argvs in configs.items():
            if before:
                before(name)
            wall, seconds = timed(*argvs)
            times[name].append(wall)
            if cpu is not None:
                cpu.setdefault(name, []).append(seconds)
            say(f"round {round_ + 1}/{rounds} {name}: {wall:.1f} s, {seconds:.1f} s of CPU")
    return times


def in_checkout(checkout: Path, argv: list[str]) -> list[str]:
    """``argv`` (a ``python -m grader`` command) run from another checkout of the kit: its ``grader`` package
    is the one imported (the current folder comes first on ``sys.path``), with this environment's packages."""
    return ["/bin/sh", "-c", 'cd "$0" && exec "$@"', str(checkout), *argv]


def compile_bytecode(*checkouts: Path) -> None:
    """The bytecode of each checkout's grader, as an installed kit has it (pip compiles a wheel's modules):
    where PYTHONDONTWRITEBYTECODE is set, every `kinegrade` process would otherwise compile the grader anew
    (some 0.1 s of CPU each), which plain nbclient, installed and compiled, never pays."""
    import compileall

    for checkout in checkouts:
        compileall.compile_dir(checkout / "grader", quiet=1)


def spread(values: list[float]) -> str:
    return f"{min(values):.2f}-{max(values):.2f}" if len(values) > 1 else "one run"


def ratio(times: dict[str, list[float]], a: str, b: str) -> dict:
    """``a`` over ``b``: the ratio of the medians, and the ratios of the same rounds."""
    return {"ratio": statistics.median(times[a]) / statistics.median(times[b]),
            "paired": [x / y for x, y in zip(times[a], times[b])]}


def grade_argv(path: Path, out: Path, jobs: int, *extra: str) -> list[str]:
    return [sys.executable, "-m", "grader", "grade", str(path), "--out", str(out), "--jobs", str(jobs),
            "--force", "--seed", SEED, *extra]


def make_class(root: Path, students: int, pattern: tuple[str, ...] = PATTERN) -> dict[str, str]:
    """``students`` copies of the example students in ``pattern``'s mix; returns student -> kind."""
    examples = ROOT / "examples" / "submissions"
    kinds = {}
    for i in range(students):
        source = pattern[i % len(pattern)]
        shutil.copytree(examples / source, root / f"student_{i:03d}")
        kinds[f"student_{i:03d}"] = KINDS[source]
    return kinds


def read_class(out: Path) -> dict[str, dict]:
    return {p.parent.name: json.loads(p.read_text()) for p in sorted(out.glob("*/result.json"))}


# ------------------------------------------------------------------------------------------ (1), (2)
def single_submission(tmp: Path, rounds: int) -> dict:
    """(1) and (2): one complete submission, graded and plainly executed, serially and on every core."""
    student = ROOT / "examples" / "submissions" / "ada_complete"
    plain_dir = tmp / "plain"
    jobs = cores()

    def fresh_copy(name: str) -> None:  # each plain run starts from the submission and the course data
        if name.startswith("plain"):
            shutil.rmtree(plain_dir, ignore_errors=True)
            shutil.copytree(student, plain_dir)
            shutil.copytree(ROOT / "assignments" / "data", plain_dir / "data")

    plain = [sys.executable, __file__, "--plain", str(plain_dir)]
    configs = {"plain_serial": [plain],
               "grade_jobs1": [grade_argv(student, tmp / "single1", 1)],
               "plain_parallel": [[*plain, "--part", str(k), str(jobs)] for k in range(jobs)],
               "grade_default": [grade_argv(student, tmp / "single", jobs)]}
    fresh_copy("plain")
    for name in ("plain_serial", "grade_jobs1"):  # warm the file cache and the bytecode (the others read the same)
        timed(*configs[name])
    cpu: dict[str, list[float]] = {}
    times = alternate(configs, rounds, before=fresh_copy, cpu=cpu)
    imports = [timed([sys.executable, "-c", "import grader.grade, grader.batch"])[0] for _ in range(3)]
    return {"times": times, "cpu": cpu, "jobs": jobs, "imports_s": statistics.median(imports),
            "notebooks": len(list(student.glob("*.ipynb"))),
            "serial": ratio(times, "grade_jobs1", "plain_serial"),
            "parallel": ratio(times, "grade_default", "plain_parallel")}


def compare(tmp: Path, baseline: Path, rounds: int, targets: tuple[str, ...] = ("1", "5")) -> str:
    """(1) and (5) by this checkout and by ``baseline`` (another checkout of the kit: the code before a change),
    alternating with plain nbclient (plain, before, after, plain, before, after ...): wall and CPU seconds, and
    each ratio from the same rounds. Printed only."""
    student = ROOT / "examples" / "submissions" / "ada_complete"
    plain_dir, folder, kit = tmp / "plain", tmp / "student", tmp / "kit"
    kit.mkdir()
    folder.mkdir()
    shutil.copy(student / f"{CHECKED}.ipynb", folder)
    shutil.copytree(ROOT / "assignments" / "data", folder / "data")
    check = [sys.executable, "-m", "grader", "--root", str(kit), "check", str(folder / f"{CHECKED}.ipynb")]
    configs = {"(1) plain": [[sys.executable, __file__, "--plain", str(plain_dir)]],
               "(1) before": [in_checkout(baseline, grade_argv(student, tmp / "before", 1))],
               "(1) after": [grade_argv(student, tmp / "after", 1)],
               "(5) plain": [[sys.executable, __file__, "--plain", str(folder)]],
               "(5) before": [in_checkout(baseline, check)], "(5) after": [check]}
    configs = {name: argvs for name, argvs in configs.items() if name[1:name.index(")")] in targets}

    def fresh_copy(name: str) -> None:
        if name == "(1) plain":
            shutil.rmtree(plain_dir, ignore_errors=True)
            shutil.copytree(student, plain_dir)
            shutil.copytree(ROOT / "assignments" / "data", plain_dir / "data")

    compile_bytecode(ROOT, baseline)
    for name, argvs in configs.items():  # warm the file cache
        fresh_copy(name)
        timed(*argvs)
    cpu: dict[str, list[float]] = {}
    times = alternate(configs, rounds, before=fresh_copy, cpu=cpu)
    lines = [f"{baseline} (before) against {ROOT} (after), {rounds} rounds, alternating", "",
             "| | wall (median, range) | CPU seconds, the process and its kernels (median, range) |", "|---|---|---|"]
    lines += [f"| {name} | {_median(times[name])} | {_median(cpu[name])} |" for name in configs]
    lines += ["", "| ratio (paired by round) | wall | CPU |", "|---|---|---|"]
    for target in (f"({t})" for t in targets):
        for a, b in (("before", "plain"), ("after", "plain"), ("after", "before")):
            wall, counted = ratio(times, f"{target} {a}", f"{target} {b}"), ratio(cpu, f"{target} {a}", f"{target} {b}")
            lines.append(f"| {target} {a} / {b} | {wall['ratio']:.2f} ({spread(wall['paired'])}) | "
                         f"{counted['ratio']:.2f} ({spread(counted['paired'])}) |")
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------------- (3)
async def _plain_kernel_ready(python: str, folder: Path) -> float:
    """Seconds until a plain ipykernel of ``python`` answers (ready for its first cell); it is then shut down."""
    from jupyter_client.manager import AsyncKernelManager

    start = time.perf_counter()
    km = AsyncKernelManager(transport="ipc", ip=str(folder / ".kernel"),
                            kernel_cmd=[python, "-m", "ipykernel_launcher", "-f", "{connection_file}"])
    await km.start_kernel(cwd=str(folder))
    kc = km.client()
    kc.start_channels()
    try:
        await kc.wait_for_ready(timeout=60)
        return time.perf_counter() - start
    finally:
        kc.stop_channels()
        await km.shutdown_kernel(now=True)


def _sandboxed_kernel_ready(folder: Path) -> float:
    """Seconds from the call of the grader's runner until its kernel is ready for the first cell (the
    kernel's folders, cgroup, sandbox, boot script and ipykernel), on a notebook of one empty cell."""
    import nbformat

    from grader.boundary import Boundary
    from grader.engine import execute, runner

    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell("pass")])
    ready: list[float] = []
    original = execute._Run.kernel_ready

    def kernel_ready(self) -> None:
        ready.append(time.perf_counter())
        original(self)

    execute._Run.kernel_ready = kernel_ready  # type: ignore[method-assign]
    try:
        start = time.perf_counter()
        runner.run_in_kernel(nb, _RUBRIC, {}, _SANDBOX, folder, ROOT / "assignments" / "data", {}, Boundary())
    finally:
        execute._Run.kernel_ready = original  # type: ignore[method-assign]
    return ready[0] - start


_RUBRIC = _SANDBOX = None


def kernel_start(tmp: Path, rounds: int) -> dict:
    """(3): a sandboxed kernel and a plain ipykernel of the kernel environment, started alternately."""
    global _RUBRIC, _SANDBOX
    sys.path.insert(0, str(ROOT))
    from grader.course.registry import load_course
    from grader.engine.kernel_env import find_kernel_env
    from grader.engine.sandbox import Sandbox
    from grader.layout import Layout

    env = find_kernel_env()
    _SANDBOX = dataclasses.replace(Sandbox.detect("auto", fallback=True), env=env)
    _RUBRIC = load_course(Layout.discover(ROOT)).notebooks[0].rubric
    folder = tmp / "kernel"
    folder.mkdir()
    times: dict[str, list[float]] = {"plain": [], "sandboxed": []}
    for round_ in range(rounds + 1):  # the first round warms the file cache: not counted
        plain = asyncio.run(_plain_kernel_ready(str(env.python), folder))
        boxed = _sandboxed_kernel_ready(folder)
        if round_:
            times["plain"].append(plain)
            times["sandboxed"].append(boxed)
            say(f"round {round_}/{rounds} kernel ready: plain {plain:.2f} s, sandboxed ({_SANDBOX.kind}) {boxed:.2f} s")
    return {"times": times, "kind": _SANDBOX.kind, **ratio(times, "sandboxed", "plain")}


# ---------------------------------------------------------------------------------------------- (4)
def batch(tmp: Path, students: int, rounds: int, pattern: tuple[str, ...] = PATTERN) -> dict:
    kinds = make_class(tmp / "class", students, pattern)
    configs = {f"jobs{j}": [grade_argv(tmp / "class", tmp / f"out{j}", j, "--timeout", str(CELL_TIMEOUT))]
               for j in (1, 2)}
    times = alternate(configs, rounds)
    return {"students": students, "kinds": kinds, "times": times, **ratio(times, "jobs1", "jobs2"),
            "results": {j: read_class(tmp / f"out{j}") for j in (1, 2)},
            "bytes_per_student": sum(p.stat().st_size for p in (tmp / "out2").glob("*/*")) / students}


# ---------------------------------------------------------------------------------------------- (5)
def check_one(tmp: Path, rounds: int) -> dict:
    """(5): ``kinegrade check`` of one notebook in a student's folder against plain nbclient executing it. The
    check is a student's: ``--root`` an empty kit (a pip-installed one has no ``solutions/``), so the public cases'
    expectations come from ``data/public_expected.json``, as on a student's laptop, not from the masters."""
    folder, kit = tmp / "student", tmp / "kit"
    folder.mkdir()
    kit.mkdir()
    shutil.copy(ROOT / "examples" / "submissions" / "ada_complete" / f"{CHECKED}.ipynb", folder)
    shutil.copytree(ROOT / "assignments" / "data", folder / "data")
    configs = {"plain": [[sys.executable, __file__, "--plain", str(folder)]],
               "check": [[sys.executable, "-m", "grader", "--root", str(kit), "check", str(folder / f"{CHECKED}.ipynb")]]}
    for argvs in configs.values():
        timed(*argvs)
    cpu: dict[str, list[float]] = {}
    times = alternate(configs, rounds, cpu=cpu)
    return {"times": times, "cpu": cpu, **ratio(times, "check", "plain")}


# ------------------------------------------------------------ (4) what the result files say about timeouts
def _waited_out_a_limit(nb: dict) -> bool:
    """A notebook that ran into a time limit: stopped (status timeout), or graded with a stray cell
    interrupted at its limit (as the timing-out students' endless loop is)."""
    return nb["status"] == "timeout" or any("was interrupted" in e.get("evalue", "") for e in nb.get("cell_errors", ()))


def _worst_timeout(results: dict, kinds: dict) -> tuple[int, str, float, float] | None:
    """From one run's result files, of the notebooks that waited out a limit: how many, and the one whose
    seconds beyond the timeout exceed most the median complete run of that notebook, as
    (count, notebook, seconds beyond the timeout, median complete run); None when none did."""
    seconds: dict[str, list[float]] = {}
    overheads = []
    for student, result in results.items():
        for nb in result["extra_data"]["kinegrade"]["notebooks"]:
            if kinds[student] == "complete":
                seconds.setdefault(nb["name"], []).append(nb["seconds"])
            elif _waited_out_a_limit(nb):
                overheads.append((nb["name"], nb["seconds"] - CELL_TIMEOUT))
    if not overheads:
        return None
    normal = {name: statistics.median(values) for name, values in seconds.items()}
    name, beyond = max(overheads, key=lambda o: o[1] - normal[o[0]])
    return len(overheads), name, beyond, normal[name]


def timeout_figures(run: dict) -> dict:
    """What the last runs of (2) say about timing-out students (from their result files).

    The cost beyond the timeout is judged on the ``--jobs 1`` run, a worker alone: the limit is CPU
    time, which on cores shared with another worker and its kernel takes longer in wall time whatever
    the grader does; the ``--jobs 2`` figure is shown beside it.
    """
    results, kinds = run["results"], run["kinds"]
    wall1, wall2 = run["times"]["jobs1"][-1], run["times"]["jobs2"][-1]
    busy1 = sum(r["execution_time"] for r in results[1].values())
    busy2 = [r["execution_time"] for r in results[2].values()]
    fixed = max(0.0, wall1 - busy1)  # the process's own start and the gradebook: no student in it
    count, notebook, beyond, normal = _worst_timeout(results[1], kinds) or (0, None, None, None)
    _, _, beyond2, normal2 = _worst_timeout(results[2], kinds) or (0, None, None, None)
    # Greedy scheduling (a free worker takes the next student) bounds the wall time by the work shared
    # out plus one student's tail: a worker idling while another waits out a timeout breaks the bound.
    bound = sum(busy2) / 2 + max(busy2) / 2 + fixed
    return {"timed_out": count, "overhead_s": beyond, "normal_s": normal, "notebook": notebook,
            "overhead2_s": beyond2, "normal2_s": normal2,
            "wall2_s": wall2, "bound_s": bound, "busy2_s": sum(busy2), "fixed_s": fixed}


# ---------------------------------------------------------------------------------------------- (6)
RSS_CODE = """
import resource, sys
from dataclasses import replace
from grader.engine.kernel_env import find_kernel_env
from grader.engine.sandbox import Sandbox
from grader.course.registry import load_course
from grader.grade import GradingContext, GradingOptions, grade_student
from grader.layout import Layout
layout = Layout.discover(sys.argv[1])
sandbox = replace(Sandbox.detect("auto", fallback=True), env=find_kernel_env())
ctx = GradingContext(load_course(layout), GradingOptions(layout, sandbox, seed="bench", cell_timeout=float(sys.argv[2])))
for student in sys.argv[3:]:
    grade_student(ctx, student, layout.examples / student)
print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)
"""


def peak_rss() -> dict:
    # One student of each kind but the timing-out one: waiting out a loop allocates nothing.
    students = [s for s in dict.fromkeys(PATTERN) if KINDS[s] != "timing-out"]
    argv = [sys.executable, "-c", RSS_CODE, str(ROOT), str(CELL_TIMEOUT), *students]
    own, kernels = subprocess.run(argv, capture_output=True, text=True, check=True, cwd=ROOT).stdout.split()[-2:]
    return {"worker_mb": int(own) / 1024, "kernel_mb": int(kernels) / 1024}


# ---------------------------------------------------- where the time goes (a warm worker, per stage)
#: (stage, module, attribute): wall time spent in each while one worker grades a student.
STAGES = (
    ("load and validate the notebook", "grader.grade", "read_notebook"),
    ("import scan", "grader.grade", "check_imports"),
    ("hidden cases", "grader.grade", "GradingContext.cases"),
    ("private copy, kernel folders", "grader.engine.runner", "prepare_kernel"),
    ("run the notebook (all below)", "grader.engine.runner", "run_notebook"),
    ("  kernel start: process (in the run, or ahead)", "nbclient.client", "NotebookClient.async_start_new_kernel"),
    ("  of which started ahead, beside the notebook before", "grader.engine.runner", "start_kernel"),
    ("  kernel start: until ready", "nbclient.client", "NotebookClient.async_start_new_kernel_client"),
    ("  the student's cells", "grader.engine.execute", "_Run.cells"),
    ("  harness cells", "grader.engine.execute", "_Run.harness"),
    ("  kernel shutdown", "grader.engine.execute", "_ensure_stopped"),
    ("expected outputs (references, Pinocchio)", "grader.judge.oracle", "LiveOracle.expected"),
    ("scoring and misconceptions", "grader.grade", "score_function"),
    ("pictures of failures (PNG)", "grader.grade", "picture_of_failure"),
    ("feedback and result files", "grader.reports.store", "Writer.write_student"),
)


def _timer(fn, totals: dict, stage: str):
    import functools
    import inspect

    if inspect.iscoroutinefunction(fn):
        @functools.wraps(fn)
        async def timed_async(*args, **kwargs):
            start = time.perf_counter()
            try:
                return await fn(*args, **kwargs)
            finally:
                totals[stage] = totals.get(stage, 0.0) + time.perf_counter() - start
        return timed_async

    @functools.wraps(fn)
    def timed_sync(*args, **kwargs):
        start = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            totals[stage] = totals.get(stage, 0.0) + time.perf_counter() - start
    return timed_sync


def profile(tmp: Path) -> dict:
    """Stage times of one worker grading a complete and a buggy student, then cProfile on the buggy one."""
    import cProfile
    import importlib
    import pstats

    sys.path.insert(0, str(ROOT))
    from grader.course.registry import load_course
    from grader.engine.kernel_env import find_kernel_env
    from grader.engine.sandbox import Sandbox
    from grader.grade import GradingContext, GradingOptions, grade_student
    from grader.layout import Layout
    from grader.reports.store import Writer

    layout = Layout.discover(ROOT)
    # as `kinegrade grade` runs its kernels: from the kernel environment, never the grader's interpreter
    sandbox = dataclasses.replace(Sandbox.detect("auto", fallback=True), env=find_kernel_env())
    ctx = GradingContext(load_course(layout), GradingOptions(layout, sandbox, seed=SEED))
    writer = Writer(tmp / "profile")

    def grade(student: str) -> None:
        writer.write_student(grade_student(ctx, student, layout.examples / student))

    grade("ada_complete")  # the worker's first student loads references and robots: not per student
    missing, patched = [], []
    stages: dict[str, dict[str, float]] = {}
    for student in ("ada_complete", "carla_buggy"):
        totals: dict[str, float] = {}
        for stage, module, attribute in STAGES:
            owner_name, _, name = attribute.rpartition(".")
            owner = importlib.import_module(module)
            if owner_name:
                owner = getattr(owner, owner_name, None)
            if owner is None or not hasattr(owner, name):
                missing.append(f"{module}.{attribute}")
                continue
            original = getattr(owner, name)
            setattr(owner, name, _timer(original, totals, stage))
            patched.append((owner, name, original))
        start = time.perf_counter()
        try:
            grade(student)
        finally:
            for owner, name, original in reversed(patched):
                setattr(owner, name, original)
            patched.clear()
        totals["total"] = time.perf_counter() - start
        stages[KINDS[student]] = totals
    profiler = cProfile.Profile()
    profiler.runcall(grade, "carla_buggy")
    stats = pstats.Stats(profiler)
    busiest = sorted(stats.stats.items(), key=lambda item: item[1][2], reverse=True)[:10]
    top = [(f"{_short(path)}:{line} {name}", tottime, cumtime)
           for (path, line, name), (_, _, tottime, cumtime, _) in busiest]
    return {"stages": stages, "missing": sorted(set(missing)), "top": top, "sandbox": sandbox.kind}


def _short(path: str) -> str:
    for marker in ("site-packages/", str(ROOT) + "/"):
        if marker in path:
            return path.split(marker, 1)[1]
    return path


# ------------------------------------------------------------------------------------- fair share
FAIR_NOTEBOOK = "02_quaternions"
#: The attacker's cells after the skeleton's imports: 30 busy processes in sessions of their own, then sleeps
#: that outlast the honest student's notebook (tests/attacks.py grades the same attack as busy_children).
BUSY_CHILDREN = ("import os\nfor _ in range(30):\n    if os.fork() == 0:\n        os.setsid()\n"
                 "        while True:\n            pass",) + ("import time\ntime.sleep(2)",) * 10


def _pinned(core: int):
    def pin() -> None:  # in the child before it execs: the grader, its workers and their kernels share one core
        os.sched_setaffinity(0, {core})
    return pin


def fair_share(tmp: Path, rounds: int) -> dict:
    """(6): the honest notebook's own seconds (result.json) alone, beside an honest copy, beside the attacker."""
    import nbformat

    examples = ROOT / "examples" / "submissions"
    honest = examples / "ada_complete" / f"{FAIR_NOTEBOOK}.ipynb"
    attacker = nbformat.read(examples / "ben_untouched" / f"{FAIR_NOTEBOOK}.ipynb", 4)
    attacker.cells[2:2] = [nbformat.v4.new_code_cell(source) for source in BUSY_CHILDREN]
    classes = {"alone": {"honest": None}, "beside_honest": {"honest": None, "other_honest": None},
               "beside_attacker": {"honest": None, "attacker": attacker}}
    for name, students in classes.items():
        for student, nb in students.items():
            (tmp / name / student).mkdir(parents=True)
            target = tmp / name / student / honest.name
            if nb is None:
                shutil.copy(honest, target)
            else:
                nbformat.write(nb, target)
    core = max(os.sched_getaffinity(0))
    seconds: dict[str, list[float]] = {name: [] for name in classes}
    for round_ in range(rounds):
        for name in classes:
            out = tmp / f"out-{name}"
            subprocess.run(grade_argv(tmp / name, out, 2, "--timeout", str(CELL_TIMEOUT)), check=True,
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=ROOT, preexec_fn=_pinned(core))
            result = json.loads((out / "honest" / "result.json").read_text())
            (nb,) = [n for n in result["extra_data"]["kinegrade"]["notebooks"] if n["name"] == FAIR_NOTEBOOK]
            seconds[name].append(nb["seconds"])
            say(f"round {round_ + 1}/{rounds} {name}: the honest notebook took {nb['seconds']:.1f} s")
    alone = statistics.median(seconds["alone"])
    return {"seconds": seconds, "core": core, "ratio": statistics.median(seconds["beside_attacker"]) / alone,
            "honest_ratio": statistics.median(seconds["beside_honest"]) / alone}


def fair_share_rows(fair: dict) -> list[str]:
    t = fair["seconds"]
    return [
        f"| (6) an honest `{FAIR_NOTEBOOK}` alone, `--jobs 2`, every process on core {fair['core']} | "
        f"{statistics.median(t['alone']):.2f} s ({spread(t['alone'])}) | | |",
        f"| (6) the same beside another honest student | {statistics.median(t['beside_honest']):.2f} s "
        f"({spread(t['beside_honest'])}), {fair['honest_ratio']:.2f} x alone | | |",
        f"| (6) the same beside a student whose cell starts 30 busy processes, then sleeps | "
        f"{statistics.median(t['beside_attacker']):.2f} s ({spread(t['beside_attacker'])}) | | |",
        f"| (6) beside the attacker / alone | {fair['ratio']:.2f} | <= 1.5 | {verdict(fair['ratio'] <= 1.5)} |"]


# ------------------------------------------------------------------------------------------- report
def machine() -> dict:
    import importlib.metadata as metadata

    model = next((line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines()
                  if line.startswith("model name")), platform.processor() or "unknown CPU")
    memory = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30
    try:
        bwrap = subprocess.run(["bwrap", "--version"], capture_output=True, text=True).stdout.split()[-1]
    except (OSError, IndexError):
        bwrap = "not installed"
    versions = {name: metadata.version(package) for name, package in
                (("kinegrade", "kinegrade"), ("nbclient", "nbclient"), ("jupyter_client", "jupyter_client"),
                 ("ipykernel", "ipykernel"), ("Pinocchio", "pin"), ("numpy", "numpy"), ("matplotlib", "matplotlib"))}
    try:
        commit = subprocess.run(["git", "describe", "--always", "--dirty"], capture_output=True, text=True,
                                cwd=ROOT, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        commit = "unknown"
    versions["kinegrade"] += f" (commit {commit})"
    return {"date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
            "machine": f"{platform.machine()}, {os.cpu_count()} CPUs ({model}), {memory:.0f} GiB, "
                       f"{platform.system()} {platform.release()}",
            "versions": f"Python {platform.python_version()}, bubblewrap {bwrap}, "
                        + ", ".join(f"{k} {v}" for k, v in versions.items()),
            "load": os.getloadavg(), "started": time.monotonic()}


def verdict(met: bool) -> str:
    return "**met**" if met else "**not met**"


def _median(values: list[float]) -> str:
    return f"{statistics.median(values):.2f} s ({spread(values)})"


def _cpu(run: dict, name: str) -> str:
    """The CPU seconds of a configuration's runs (the process, its kernels and their sandboxes)."""
    return f"; CPU {statistics.median(run['cpu'][name]):.2f} s ({spread(run['cpu'][name])})"


def _ratio_row(label: str, r: dict, target: str, met: bool) -> str:
    return f"| {label} | {r['ratio']:.2f} (paired runs {spread(r['paired'])}) | {target} | {verdict(met)} |"


def report(info: dict, plan: dict, single: dict, kernel: dict, run: dict, timeouts: dict, check: dict, rss: dict,
           prof: dict) -> str:
    s, b, k, c = single["times"], run["times"], kernel["times"], check["times"]
    n, jobs = run["students"], single["jobs"]
    per1, per2 = statistics.median(b["jobs1"]) / n, statistics.median(b["jobs2"]) / n
    mix = ", ".join(f"{list(run['kinds'].values()).count(kind)} {kind}" for kind in KINDS.values())
    minutes = (time.monotonic() - info["started"]) / 60
    default = plan == DEFAULTS
    lines = [
        f"Recorded {info['date']} by `benchmarks/bench.py` ({', '.join(f'{k} {v}' for k, v in plan.items())}).",
        f"Machine: {info['machine']}; load average {info['load'][0]:.2f} at the start, "
        f"{os.getloadavg()[0]:.2f} at the end.",
        f"Versions: {info['versions']}.",
        "",
        "| | measured (median, min-max of the runs) | target | verdict |",
        "|---|---|---|---|",
        f"| (0) this run of the benchmark | {minutes:.1f} min | <= {BUDGET_MINUTES} min (`make bench`) | "
        f"{verdict(minutes <= BUDGET_MINUTES) if default else 'not the default run'} |",
        f"| (1) plain nbclient process, the {single['notebooks']} notebooks of a complete submission one after "
        f"the other | {_median(s['plain_serial'])}{_cpu(single, 'plain_serial')} | | |",
        f"| (1) `kinegrade grade <student> --jobs 1` process | {_median(s['grade_jobs1'])}"
        f"{_cpu(single, 'grade_jobs1')} | | |",
        _ratio_row("(1) grading / plain execution, one core's work", single["serial"], "<= 1.0",
                   single["serial"]["ratio"] <= 1.0),
        f"| (2) plain nbclient, the same notebooks in {jobs} parallel processes | {_median(s['plain_parallel'])} | | |",
        f"| (2) `kinegrade grade <student>` process at the default `--jobs {jobs}` | {_median(s['grade_default'])} "
        f"| | |",
        _ratio_row(f"(2) grading / plain execution, {jobs} cores' work", single["parallel"], "<= 1.0",
                   single["parallel"]["ratio"] <= 1.0),
        f"| (3) a plain ipykernel of the kernel environment, ready for its first cell | {_median(k['plain'])} | | |",
        f"| (3) the grader's kernel ({kernel['kind']}: folders, cgroup, boot script), ready for its first cell "
        f"| {_median(k['sandboxed'])} | | |",
        _ratio_row("(3) sandboxed / plain kernel start", kernel, "<= 1.2", kernel["ratio"] <= 1.2),
        f"| (4) {n} students ({mix}), `--jobs 1` | {statistics.median(b['jobs1']):.1f} s ({spread(b['jobs1'])}), "
        f"{per1:.2f} s per student | | |",
        f"| (4) the same, `--jobs 2` | {statistics.median(b['jobs2']):.1f} s ({spread(b['jobs2'])}), "
        f"{per2:.2f} s per student | | |",
        _ratio_row("(4) speed-up `--jobs 2` over `--jobs 1`", run, ">= 1.9", run["ratio"] >= 1.9),
        f"| (4) a class of 200, extrapolated (seconds per student x 200; `--class-size 200` measures it) | "
        f"`--jobs 1` {per1 * 200 / 60:.1f} min, `--jobs 2` {per2 * 200 / 60:.1f} min | | |",
    ]
    if timeouts["timed_out"]:
        once = timeouts["overhead_s"] <= timeouts["normal_s"]
        lines.append(
            f"| (4) a timed-out notebook beyond its {CELL_TIMEOUT} s timeout (worst of {timeouts['timed_out']}), "
            f"`--jobs 1` | {timeouts['overhead_s']:.2f} s; a complete run of `{timeouts['notebook']}` takes "
            f"{timeouts['normal_s']:.2f} s | its timeout once: no more than a normal run on top | {verdict(once)} |")
        if timeouts["overhead2_s"] is not None:
            lines.append(
                f"| (4) the same in the `--jobs 2` run (the CPU-time limit takes longer on shared cores) | "
                f"{timeouts['overhead2_s']:.2f} s beyond; a complete run {timeouts['normal2_s']:.2f} s | | |")
        idle = timeouts["wall2_s"] <= timeouts["bound_s"]
        lines.append(
            f"| (4) `--jobs 2` wall time against greedy scheduling | {timeouts['wall2_s']:.1f} s; bound "
            f"{timeouts['bound_s']:.1f} s (work {timeouts['busy2_s']:.1f} s / 2 + longest student / 2 + "
            f"{timeouts['fixed_s']:.1f} s start) | no worker idles while another waits | {verdict(idle)} |")
    lines += [
        f"| (5) plain nbclient process executing `{CHECKED}` | {_median(c['plain'])}{_cpu(check, 'plain')} | | |",
        f"| (5) `kinegrade check {CHECKED}.ipynb` process | {_median(c['check'])}{_cpu(check, 'check')} | | |",
        _ratio_row("(5) check / plain execution", check, "<= 1.2", check["ratio"] <= 1.2),
        f"| (6) peak RSS of a grading worker | {rss['worker_mb']:.0f} MB (largest kernel {rss['kernel_mb']:.0f} MB) "
        f"| <= 400 MB | {verdict(rss['worker_mb'] <= 400)} |",
        "",
        f"Where one worker's time goes (`python -c \"import grader.grade\"` alone takes {single['imports_s']:.2f} s "
        f"in a new process):",
        "",
        *stage_rows(prof)]
    return "\n".join(lines)


def stage_rows(prof: dict) -> list[str]:
    """The table of stages and the cProfile table of a worker (from :func:`profile`)."""
    lines = [f"A warm worker (sandbox {prof['sandbox']}), wall time per stage:", "",
             "| stage | complete student | buggy student |", "|---|---:|---:|"]
    complete, buggy = prof["stages"]["complete"], prof["stages"]["buggy"]
    for stage, _, _ in STAGES:
        if stage in complete or stage in buggy:
            lines.append(f"| {stage} | {complete.get(stage, 0):.3f} s | {buggy.get(stage, 0):.3f} s |")
    lines.append(f"| **grading the student** | {complete['total']:.3f} s | {buggy['total']:.3f} s |")
    if prof["missing"]:
        lines.append(f"\nNot measured (not found in this version of the kit): {', '.join(prof['missing'])}.")
    lines += ["", "cProfile of the worker grading the buggy student, the 10 functions with the most time of their "
              "own (waiting for the kernel shows as the event loop's `poll`):", "",
              "| function | own time | with callees |", "|---|---:|---:|"]
    lines += [f"| `{name}` | {own:.3f} s | {cumulative:.3f} s |" for name, own, cumulative in prof["top"]]
    return lines


def class_report(info: dict, kinds: dict[str, str], times: dict[int, float], timeouts: dict | None) -> str:
    size = len(kinds)
    mix = ", ".join(f"{n} {kind}" for kind, n in sorted(Counter(kinds.values()).items(), key=lambda kv: -kv[1]))
    speed_up = times[1] / times[2]
    lines = [
        f"Recorded {info['date']} by `benchmarks/bench.py --class-size {size}` (one run per configuration, "
        f"`--timeout {CELL_TIMEOUT}`).",
        f"Machine: {info['machine']}; load average {info['load'][0]:.2f} at the start, "
        f"{os.getloadavg()[0]:.2f} at the end.", f"Versions: {info['versions']}.",
        f"The class: {size} students ({mix}).", "",
        "| | measured | target | verdict |", "|---|---:|---|---|",
        *(f"| {size} students, `--jobs {j}`: wall time, per student | {t / 60:.1f} min, {t / size:.2f} s | | |"
          for j, t in times.items()),
        f"| (4) speed-up `--jobs 2` over `--jobs 1` | {speed_up:.2f} | >= 1.9 | {verdict(speed_up >= 1.9)} |"]
    if timeouts and timeouts["timed_out"]:
        once = timeouts["overhead_s"] <= timeouts["normal_s"]
        lines.append(f"| (4) a timed-out notebook beyond its {CELL_TIMEOUT} s timeout (worst of "
                     f"{timeouts['timed_out']}), `--jobs 1` | {timeouts['overhead_s']:.2f} s; a complete run "
                     f"{timeouts['normal_s']:.2f} s | its timeout once | {verdict(once)} |")
    return "\n".join(lines)


def write_block(kind: str, text: str) -> None:
    begin, end = MARKERS[kind]
    readme = README.read_text()
    if begin not in readme or end not in readme:
        raise SystemExit(f"bench: {README} has no {begin} ... {end} block to write the figures into")
    head, rest = readme.split(begin, 1)
    tail = rest.split(end, 1)[1]
    staged = README.with_suffix(".md.tmp")
    staged.write_text(f"{head}{begin}\n{text}\n{end}{tail}")
    staged.replace(README)
    print(f"\nwritten to {README.relative_to(ROOT)}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, help=f"alternations of (1), (2) and (5) (default {DEFAULTS['rounds']})")
    parser.add_argument("--students", type=int, help=f"size of the class in (4) (default {DEFAULTS['students']})")
    parser.add_argument("--quick", action="store_true",
                        help=f"a few minutes: {QUICK['rounds']} round, a class of {QUICK['students']}; print, write nothing")
    parser.add_argument("--class-size", type=int, help="only grade one class of this size per --jobs, once")
    parser.add_argument("--fair-share", action="store_true", help="only the fair share of a core, --rounds times "
                                                                  "(default 3); print, write nothing")
    parser.add_argument("--stages", action="store_true", help="only where a warm worker's time goes (a minute); "
                                                              "print, write nothing")
    parser.add_argument("--compare", type=Path, metavar="CHECKOUT",
                        help="only (1) and (5), by this checkout and by CHECKOUT (the kit before a change: "
                             "`git archive <commit> | tar -x -C CHECKOUT`), alternating, wall and CPU; print, write nothing")
    parser.add_argument("--targets", default="1,5", help="with --compare: which of (1) and (5), e.g. 5")
    parser.add_argument("--plain", type=Path, help=argparse.SUPPRESS)  # the child process of (1), (2), (5)
    parser.add_argument("--part", type=int, nargs=2, default=(0, 1), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.plain:
        plain_execute(args.plain, *args.part)
        return 0
    plan = dict(QUICK if args.quick else DEFAULTS)
    plan.update({k: v for k, v in (("rounds", args.rounds), ("students", args.students)) if v})
    info = machine()
    compile_bytecode(ROOT)
    print(f"{info['date']}\n{info['machine']}\n{info['versions']}\nload average {info['load'][0]:.2f}\n")
    with tempfile.TemporaryDirectory(prefix="kinegrade-bench-") as tmp_name:
        tmp = Path(tmp_name)
        if args.fair_share:
            say("an honest notebook on one core: alone, beside an honest student, beside an attacker")
            print("\n".join(fair_share_rows(fair_share(tmp, args.rounds or 3))))
            return 0
        if args.compare:
            say(f"{args.targets}: plain nbclient, {args.compare} and this checkout")
            print(compare(tmp, args.compare.resolve(), args.rounds or 3, tuple(args.targets.split(","))))
            return 0
        if args.stages:
            say("where a worker's time goes")
            print("\n".join(stage_rows(profile(tmp))))
            return 0
        if args.class_size:
            say(f"a class of {args.class_size}, --jobs 1 then --jobs 2")
            run = batch(tmp, args.class_size, 1)
            text = class_report(info, run["kinds"], {j: t[0] for j, t in ((1, run["times"]["jobs1"]),
                                                                          (2, run["times"]["jobs2"]))},
                                timeout_figures(run))
            print(text)
            write_block("class", text)
            return 0
        say("(1), (2) one submission: plain execution and grading as processes, on one core and on all")
        single = single_submission(tmp, plan["rounds"])
        say("(3) kernel start: plain ipykernel and the grader's sandboxed kernel")
        kernel = kernel_start(tmp, plan["kernel_rounds"])
        say(f"(4) a class of {plan['students']}, --jobs 1 and --jobs 2")
        run = batch(tmp, plan["students"], plan["class_rounds"], QUICK_CLASS if args.quick else PATTERN)
        say(f"(5) check of {CHECKED} against plain execution")
        check = check_one(tmp, plan["rounds"] + 1)
        say("(6) peak RSS of a worker")
        rss = peak_rss()
        say("where a worker's time goes")
        prof = profile(tmp)
    text = report(info, plan, single, kernel, run, timeout_figures(run), check, rss, prof)
    print(text)
    if not args.quick:
        write_block("main", text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
