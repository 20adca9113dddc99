"""Benchmark: what grading costs over plain execution, with and without the sandbox, in parallel.

Run from the checkout: ``.venv/bin/python benchmarks/bench.py [--students 40] [--repeat 3]``.
Measures in one run:
  (a) the floor: plain nbclient execution of the three solution notebooks, one after the other;
  (b) grading the same notebooks as one submission, with bubblewrap and without;
  (c) a batch of N submissions with --jobs 1 and --jobs 2 (speed-up);
  (d) peak RSS of one grading worker process (kernels are separate processes, reported apart).
Times are medians of --repeat runs; the ratios are what the targets are about.
"""
from __future__ import annotations

import argparse
import functools
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from grader.batch import discover, grade_batch  # noqa: E402
from grader.engine.sandbox import Sandbox  # noqa: E402
from grader.grade import GradingContext, grade_student  # noqa: E402
from grader.layout import NOTEBOOKS, Layout  # noqa: E402


def median_time(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def plain_execution(layout: Layout) -> None:
    import nbformat
    from nbclient import NotebookClient

    with tempfile.TemporaryDirectory() as tmp:
        shutil.copytree(layout.data, Path(tmp) / "data")
        for name in NOTEBOOKS:
            nb = nbformat.read(layout.solution(name), 4)
            NotebookClient(nb, timeout=120, resources={"metadata": {"path": tmp}}).execute()


def make_class(root: Path, layout: Layout, students: int) -> Path:
    sources = ["ada_complete", "carla_buggy", "ben_untouched"]
    for i in range(students):
        shutil.copytree(layout.examples / sources[i % len(sources)], root / f"student_{i:03d}")
    return root


def worker_peak_rss_mb(layout: Layout) -> tuple[float, float]:
    """Peak RSS of a process that grades three students (its own, and the largest kernel's)."""
    code = (
        "import resource, sys\n"
        f"sys.path.insert(0, {str(ROOT)!r})\n"
        "from pathlib import Path\n"
        "from grader.grade import GradingContext, grade_student\n"
        "from grader.layout import Layout\n"
        "from grader.engine.sandbox import Sandbox\n"
        f"layout = Layout.discover({str(ROOT)!r})\n"
        "ctx = GradingContext(layout, Sandbox.detect(), seed='bench')\n"
        "for s in ['ada_complete', 'carla_buggy', 'ben_untouched']:\n"
        "    grade_student(ctx, s, layout.examples / s)\n"
        "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    return int(out[-2]) / 1024, int(out[-1]) / 1024


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--students", type=int, default=40)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    layout = Layout.discover(ROOT)
    sandbox = Sandbox.detect()
    print(f"machine: {platform.machine()}, {os.cpu_count()} CPUs, Python {platform.python_version()}, "
          f"sandbox available: {sandbox.kind}")

    plain_execution(layout)  # warm the file cache and imports
    floor = median_time(lambda: plain_execution(layout), args.repeat)
    figures = {"floor_s": floor}
    for kind in ("bubblewrap", "none"):
        if kind == "bubblewrap" and sandbox.kind != "bubblewrap":
            continue
        ctx = GradingContext(layout, sandbox if kind == "bubblewrap" else Sandbox("none"), seed="bench")
        grade_student(ctx, "ada_complete", layout.examples / "ada_complete")  # load references and robots once
        figures[f"grade_{kind}_s"] = median_time(
            functools.partial(grade_student, ctx, "ada_complete", layout.examples / "ada_complete"), args.repeat)

    with tempfile.TemporaryDirectory() as tmp:
        submissions = make_class(Path(tmp) / "class", layout, args.students)
        for jobs in (1, 2):
            out = Path(tmp) / f"out{jobs}"
            ctx = GradingContext(layout, sandbox, seed="bench")
            start = time.perf_counter()
            grade_batch(ctx, discover(submissions), out, jobs=jobs, force=True)
            figures[f"batch_jobs{jobs}_s"] = time.perf_counter() - start
    figures["worker_peak_rss_mb"], figures["kernel_peak_rss_mb"] = worker_peak_rss_mb(layout)

    print(f"(a) plain execution of the 3 solution notebooks: {floor:.2f} s")
    for kind in ("bubblewrap", "none"):
        if f"grade_{kind}_s" in figures:
            t = figures[f"grade_{kind}_s"]
            print(f"(b) grading them as one submission, sandbox {kind:10s}: {t:.2f} s   ratio to (a): {t / floor:.2f}")
    speedup = figures["batch_jobs1_s"] / figures["batch_jobs2_s"]
    print(f"(c) {args.students} submissions: --jobs 1 {figures['batch_jobs1_s']:.1f} s, --jobs 2 "
          f"{figures['batch_jobs2_s']:.1f} s   speed-up: {speedup:.2f}")
    print(f"(d) peak RSS of a grading worker: {figures['worker_peak_rss_mb']:.0f} MB "
          f"(largest kernel: {figures['kernel_peak_rss_mb']:.0f} MB)")
    print(json.dumps({k: round(v, 3) for k, v in figures.items()}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
