"""Benchmark: the notebook-04 reference's vectorised FK of a 400-frame clip, against a loop over frames.

Run from the checkout: ``.venv/bin/python benchmarks/bench_bvh.py [--frames 400] [--repeat 5]``.
The clip is walk60 repeated to ``--frames`` frames; times are medians of ``--repeat`` runs.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from grader.judge.references import load_references  # noqa: E402
from grader.layout import Layout  # noqa: E402
from grader.rubric import FunctionRubric, NotebookRubric  # noqa: E402


def median_time(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=400)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    layout = Layout.discover(ROOT)
    names = ("parse_bvh", "fk_frame", "fk_clip")
    rubric = NotebookRubric("04_character_animation", "", tuple(FunctionRubric(n, 1.0, "array") for n in names))
    refs = load_references(layout, rubric).functions
    skeleton, motion, _ = refs["parse_bvh"]((layout.data / "bvh" / "walk60.bvh").read_text())
    clip = np.resize(motion, (args.frames, motion.shape[1]))
    vectorised = median_time(lambda: refs["fk_clip"](skeleton, clip), args.repeat)
    looped = median_time(lambda: [refs["fk_frame"](skeleton, frame) for frame in clip], args.repeat)
    print(f"{args.frames} frames x {len(skeleton['names'])} joints: fk_clip {vectorised * 1e3:.1f} ms, "
          f"fk_frame in a loop {looped * 1e3:.1f} ms ({looped / vectorised:.0f}x)")


if __name__ == "__main__":
    main()
