"""Benchmark: the cost of grading against its targets, with a verdict for each.

Run from the checkout: ``.venv/bin/python benchmarks/bench.py`` (``make bench``). Configurations that are
compared run alternately (A B A B ...) in one run, so that a change in the machine's load hits both;
each figure is a median with its spread. Measures:
  (1) one complete submission as whole processes: ``kinegrade grade <student>`` against a plain
      nbclient process executing the same notebooks (target: ratio <= 1.0);
  (2) a class of complete, buggy, untouched and timing-out students (one in ten), ``--jobs 1`` against
      ``--jobs 2`` as ``kinegrade grade`` processes: seconds per student, wall time, speed-up (>= 1.8);
  (3) from (2): a timing-out student costs its timeout once, and no worker idles while another waits
      one out;
  (4) peak RSS of a process that grades students, the way a worker does (<= 400 MB; kernels apart);
  (5) a profile of one worker: wall time per stage of grading, and cProfile's busiest functions;
  (6) a fair share of the CPU: an honest student's notebook graded at ``--jobs 2`` on one pinned core beside
      a student whose cell starts 30 busy processes (each in a session of its own) and then sleeps, against
      the same notebook graded alone there (target: ratio <= 1.5), and beside another honest student.
Writes the figures, with the machine, the versions and the date, between the markers in
benchmarks/README.md (``--quick``: fewer runs, printed only; ``--fair-share``: (6) alone, printed only).
``--class-size 200`` grades one class of that size once per ``--jobs`` and writes its own block: the
full-size check of the extrapolation in (2).
"""
from __future__ import annotations

import argparse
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
SEED = "bench"
#: ``make bench``'s rounds of (1) and class size of (2): what fits in its 10 minutes on 2 cores.
DEFAULTS = (4, 10)
CELL_TIMEOUT = 10  # seconds: what the timing-out student waits out, per --timeout


def plain_execute(folder: Path) -> None:
    """The floor: nbclient executing a student's notebooks one after the other, as a bare process would."""
    import nbformat
    from jupyter_client.manager import KernelManager
    from nbclient import NotebookClient

    for k, path in enumerate(sorted(folder.glob("*.ipynb"))):
        nb = nbformat.read(path, 4)
        # the ipc transport, as the grader's kernels use: no TCP port, no "without encryption" warning
        km = KernelManager(transport="ipc", ip=str(folder / f".kernel-{k}"))
        NotebookClient(nb, km=km, timeout=120, resources={"metadata": {"path": str(folder)}}).execute()


def say(text: str) -> None:
    """Progress on stderr, so that a long run shows where it is."""
    print(f"[{time.strftime('%H:%M:%S')}] {text}", file=sys.stderr, flush=True)


def timed(argv: list[str]) -> float:
    start = time.perf_counter()
    subprocess.run(argv, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=ROOT)
    return time.perf_counter() - start


def alternate(configs: dict[str, list[str]], rounds: int, before=None) -> dict[str, list[float]]:
    """Wall times of each configuration's command, run A B A B ... for ``rounds`` rounds."""
    times: dict[str, list[float]] = {name: [] for name in configs}
    for round_ in range(rounds):
        for name, argv in configs.items():
            if before:
                before(name)
            times[name].append(timed(argv))
            say(f"round {round_ + 1}/{rounds} {name}: {times[name][-1]:.1f} s")
    return times


def spread(values: list[float]) -> str:
    return f"{min(values):.2f}-{max(values):.2f}" if len(values) > 1 else "one run"


def grade_argv(path: Path, out: Path, jobs: int, *extra: str) -> list[str]:
    return [sys.executable, "-m", "grader", "grade", str(path), "--out", str(out), "--jobs", str(jobs),
            "--force", "--seed", SEED, *extra]


def make_class(root: Path, students: int) -> dict[str, str]:
    """``students`` copies of the example students in PATTERN's mix; returns student -> kind."""
    examples = ROOT / "examples" / "submissions"
    kinds = {}
    for i in range(students):
        source = PATTERN[i % len(PATTERN)]
        shutil.copytree(examples / source, root / f"student_{i:03d}")
        kinds[f"student_{i:03d}"] = KINDS[source]
    return kinds


def read_class(out: Path) -> dict[str, dict]:
    return {p.parent.name: json.loads(p.read_text()) for p in sorted(out.glob("*/result.json"))}


# ---------------------------------------------------------------------------------------------- (1)
def single_submission(tmp: Path, rounds: int) -> dict:
    student = ROOT / "examples" / "submissions" / "ada_complete"
    plain_dir = tmp / "plain"

    def fresh_copy(name: str) -> None:  # each plain run starts from the submission and the course data
        if name == "plain":
            shutil.rmtree(plain_dir, ignore_errors=True)
            shutil.copytree(student, plain_dir)
            shutil.copytree(ROOT / "assignments" / "data", plain_dir / "data")

    # `grade` as it runs by default (--jobs: the machine's cores, the notebooks side by side), and one at a time
    configs = {"plain": [sys.executable, __file__, "--plain", str(plain_dir)],
               "grade": grade_argv(student, tmp / "single", os.cpu_count() or 1),
               "grade_jobs1": grade_argv(student, tmp / "single1", 1)}
    fresh_copy("plain")
    for argv in configs.values():  # warm the file cache and the bytecode
        timed(argv)
    times = alternate(configs, rounds, before=fresh_copy)
    ratios = [g / p for g, p in zip(times["grade"], times["plain"])]
    imports = [timed([sys.executable, "-c", "import grader.grade, grader.batch"]) for _ in range(3)]
    return {"times": times, "paired_ratios": ratios, "imports_s": statistics.median(imports),
            "notebooks": len(list(student.glob("*.ipynb"))),
            "ratio": statistics.median(times["grade"]) / statistics.median(times["plain"])}


# ---------------------------------------------------------------------------------------- (2), (3)
def batch(tmp: Path, students: int, rounds: int) -> dict:
    kinds = make_class(tmp / "class", students)
    configs = {f"jobs{j}": grade_argv(tmp / "class", tmp / f"out{j}", j, "--timeout", str(CELL_TIMEOUT))
               for j in (1, 2)}
    times = alternate(configs, rounds)
    return {"students": students, "kinds": kinds, "times": times,
            "paired_speedups": [a / b for a, b in zip(times["jobs1"], times["jobs2"])],
            "speedup": statistics.median(times["jobs1"]) / statistics.median(times["jobs2"]),
            "results": {j: read_class(tmp / f"out{j}") for j in (1, 2)},
            "bytes_per_student": sum(p.stat().st_size for p in (tmp / "out2").glob("*/*")) / students}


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


# ---------------------------------------------------------------------------------------------- (4)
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


# ---------------------------------------------------------------------------------------------- (5)
#: (stage, module, attribute): wall time spent in each while one worker grades a student.
STAGES = (
    ("load and validate the notebook", "grader.grade", "read_notebook"),
    ("import scan", "grader.grade", "check_imports"),
    ("hidden cases", "grader.grade", "GradingContext.cases"),
    ("private copy, kernel folders", "grader.engine.runner", "prepare_kernel"),
    ("run the notebook (all below)", "grader.engine.runner", "run_notebook"),
    ("  kernel start: process", "nbclient.client", "NotebookClient.async_start_new_kernel"),
    ("  kernel start: until ready", "nbclient.client", "NotebookClient.async_start_new_kernel_client"),
    ("  the student's cells", "grader.engine.execute", "_Run.cells"),
    ("  harness cells", "grader.engine.execute", "_Run.harness"),
    ("  kernel shutdown", "grader.engine.execute", "_ensure_stopped"),
    ("expected outputs (references, Pinocchio)", "grader.judge.oracle", "LiveOracle.expected"),
    ("scoring and misconceptions", "grader.grade", "score_function"),
    ("pictures of failures (PNG)", "grader.judge.pictures", "picture_of_failure"),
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
    return {"stages": stages, "missing": sorted(set(missing)), "top": top}


def _short(path: str) -> str:
    for marker in ("site-packages/", str(ROOT) + "/"):
        if marker in path:
            return path.split(marker, 1)[1]
    return path


# ---------------------------------------------------------------------------------------------- (6)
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


def report(info: dict, single: dict, run: dict, timeouts: dict, rss: dict, prof: dict, fair: dict, args) -> str:
    s, b = single["times"], run["times"]
    n = run["students"]
    per1, per2 = statistics.median(b["jobs1"]) / n, statistics.median(b["jobs2"]) / n
    mix = ", ".join(f"{list(run['kinds'].values()).count(k)} {k}" for k in KINDS.values())
    minutes = (time.monotonic() - info["started"]) / 60
    lines = [
        f"Recorded {info['date']} by `benchmarks/bench.py --rounds {args.rounds} --students {n}`.",
        f"Machine: {info['machine']}; load average {info['load'][0]:.2f} at the start, "
        f"{os.getloadavg()[0]:.2f} at the end.",
        f"Versions: {info['versions']}.",
        "",
        "| | measured (median, min-max of the runs) | target | verdict |",
        "|---|---|---|---|",
        f"| (0) this run of the benchmark | {minutes:.1f} min | <= 10 min (`make bench`) | "
        f"{verdict(minutes <= 10) if (args.rounds, n) == DEFAULTS else 'not the default run'} |",
        f"| (1) plain nbclient process, the {single['notebooks']} notebooks of a complete submission "
        f"| {statistics.median(s['plain']):.2f} s "
        f"({spread(s['plain'])}) | | |",
        f"| (1) `kinegrade grade` process, the same submission (`--jobs {os.cpu_count() or 1}`, the default) "
        f"| {statistics.median(s['grade']):.2f} s ({spread(s['grade'])}) | | |",
        f"| (1) the same with `--jobs 1` (one notebook at a time) | {statistics.median(s['grade_jobs1']):.2f} s "
        f"({spread(s['grade_jobs1'])}) | | |",
        f"| (1) grading / plain execution | {single['ratio']:.2f} (paired runs {spread(single['paired_ratios'])}) "
        f"| <= 1.0 | {verdict(single['ratio'] <= 1.0)} |",
        f"| (2) {n} students ({mix}), `--jobs 1` | {statistics.median(b['jobs1']):.1f} s ({spread(b['jobs1'])}), "
        f"{per1:.2f} s per student | | |",
        f"| (2) the same, `--jobs 2` | {statistics.median(b['jobs2']):.1f} s ({spread(b['jobs2'])}), "
        f"{per2:.2f} s per student | | |",
        f"| (2) speed-up `--jobs 2` over `--jobs 1` | {run['speedup']:.2f} (paired runs "
        f"{spread(run['paired_speedups'])}) | >= 1.8 | {verdict(run['speedup'] >= 1.8)} |",
        f"| (2) result files per student (result.json, feedback.md, feedback.html) | "
        f"{run['bytes_per_student'] / 1024:.0f} KB on average | | |",
        f"| (2) a class of 200, extrapolated (seconds per student x 200) | `--jobs 1` {per1 * 200 / 60:.1f} min, "
        f"`--jobs 2` {per2 * 200 / 60:.1f} min | | |",
    ]
    if timeouts["timed_out"]:
        once = timeouts["overhead_s"] <= timeouts["normal_s"]
        lines.append(
            f"| (3) a timed-out notebook beyond its {CELL_TIMEOUT} s timeout (worst of {timeouts['timed_out']}), "
            f"`--jobs 1` | {timeouts['overhead_s']:.2f} s; a complete run of `{timeouts['notebook']}` takes "
            f"{timeouts['normal_s']:.2f} s | its timeout once: no more than a normal run on top | {verdict(once)} |")
        if timeouts["overhead2_s"] is not None:
            lines.append(
                f"| (3) the same in the `--jobs 2` run (the CPU-time limit takes longer on shared cores) | "
                f"{timeouts['overhead2_s']:.2f} s beyond; a complete run {timeouts['normal2_s']:.2f} s | | |")
        idle = timeouts["wall2_s"] <= timeouts["bound_s"]
        lines.append(
            f"| (3) `--jobs 2` wall time against greedy scheduling | {timeouts['wall2_s']:.1f} s; bound "
            f"{timeouts['bound_s']:.1f} s (work {timeouts['busy2_s']:.1f} s / 2 + longest student / 2 + "
            f"{timeouts['fixed_s']:.1f} s start) | no worker idles while another waits | {verdict(idle)} |")
    lines += [
        f"| (4) peak RSS of a grading worker | {rss['worker_mb']:.0f} MB (largest kernel {rss['kernel_mb']:.0f} MB) "
        f"| <= 400 MB | {verdict(rss['worker_mb'] <= 400)} |",
        *fair_share_rows(fair),
        "",
        f"(5) Where one worker's time goes (a warm worker, sandbox as detected; `python -c \"import grader.grade\"` "
        f"alone takes {single['imports_s']:.2f} s in a new process):",
        "",
        "| stage | complete student | buggy student |",
        "|---|---:|---:|",
    ]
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
    return "\n".join(lines)


def class_report(info: dict, kinds: dict[str, str], times: dict[int, float]) -> str:
    size = len(kinds)
    mix = ", ".join(f"{n} {kind}" for kind, n in sorted(Counter(kinds.values()).items(), key=lambda kv: -kv[1]))
    speed_up = times[1] / times[2]
    return "\n".join([
        f"Recorded {info['date']} by `benchmarks/bench.py --class-size {size}` (one run per configuration, "
        f"`--timeout {CELL_TIMEOUT}`).",
        f"Machine: {info['machine']}; load average {info['load'][0]:.2f} at the start, "
        f"{os.getloadavg()[0]:.2f} at the end.", f"Versions: {info['versions']}.",
        f"The class: {size} students ({mix}).", "",
        "| | measured | target | verdict |", "|---|---:|---|---|",
        *(f"| {size} students, `--jobs {j}`: wall time, per student | {t / 60:.1f} min, {t / size:.2f} s | | |"
          for j, t in times.items()),
        f"| speed-up `--jobs 2` over `--jobs 1` | {speed_up:.2f} | >= 1.8 | {verdict(speed_up >= 1.8)} |"])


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
    parser.add_argument("--rounds", type=int, help=f"alternations of (1) (default {DEFAULTS[0]}; (2) gets half, at least 2)")
    parser.add_argument("--students", type=int, help=f"size of the class in (2) (default {DEFAULTS[1]})")
    parser.add_argument("--quick", action="store_true", help="by default 2 rounds and 5 students; print, write nothing")
    parser.add_argument("--class-size", type=int, help="only grade one class of this size per --jobs, once")
    parser.add_argument("--fair-share", action="store_true", help="only (6), --rounds times (default 3); print, write nothing")
    parser.add_argument("--plain", type=Path, help=argparse.SUPPRESS)  # the child process of (1)
    args = parser.parse_args()
    if args.plain:
        plain_execute(args.plain)
        return 0
    default_rounds, default_students = (2, 5) if args.quick else DEFAULTS
    fair_rounds = args.rounds or 3
    args.rounds, args.students = args.rounds or default_rounds, args.students or default_students
    info = machine()
    print(f"{info['date']}\n{info['machine']}\n{info['versions']}\nload average {info['load'][0]:.2f}\n")
    with tempfile.TemporaryDirectory(prefix="kinegrade-bench-") as tmp_name:
        tmp = Path(tmp_name)
        if args.fair_share:
            say("(6) an honest notebook on one core: alone, beside an honest student, beside an attacker")
            print("\n".join(fair_share_rows(fair_share(tmp, fair_rounds))))
            return 0
        if args.class_size:
            say(f"a class of {args.class_size}, --jobs 1 then --jobs 2")
            kinds = make_class(tmp / "class", args.class_size)
            times = alternate({j: grade_argv(tmp / "class", tmp / f"out{j}", j, "--timeout", str(CELL_TIMEOUT))
                               for j in (1, 2)}, 1)
            text = class_report(info, kinds, {j: t[0] for j, t in times.items()})
            print(text)
            write_block("class", text)
            return 0
        say("(1) one submission, plain execution and grading as processes")
        single = single_submission(tmp, args.rounds)
        say(f"(2) a class of {args.students}, --jobs 1 and --jobs 2")
        run = batch(tmp, args.students, max(2, args.rounds // 2))
        say("(4) peak RSS of a worker")
        rss = peak_rss()
        say("(5) profile of a worker")
        prof = profile(tmp)
        say("(6) an honest notebook on one core: alone, beside an honest student, beside an attacker")
        fair = fair_share(tmp / "fair", max(2, args.rounds // 2))
    text = report(info, single, run, timeout_figures(run), rss, prof, fair, args)
    print(text)
    if not args.quick:
        write_block("main", text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
