"""What the command line costs before any command works: ``import grader.cli`` (grader.cli's cumulative time
under ``python -X importtime``, ms) and a whole ``python -m grader --help`` process (wall-clock s), medians
of ``--rounds`` alternating runs (A B A B) over the checkouts given, and the libraries each one loads.

    .venv/bin/python benchmarks/import_cost.py [--rounds 10] [NAME=CHECKOUT ...]

Each checkout's ``grader`` is imported from that folder (its working directory comes first on ``sys.path``); by
default, this checkout. A figure, not a verdict: it varies with the machine's load (docs/development.md).
"""
from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PROBE = ("import json, sys, grader.cli; print(json.dumps([grader.cli.__file__, "
         "sorted({m.partition('.')[0] for m in sys.modules} - set(sys.stdlib_module_names))]))")


def measure(checkout: Path) -> tuple[float, float, list[str]]:
    """(import ms, --help process s, third-party top-level modules after the import) of one run in ``checkout``."""
    done = subprocess.run([sys.executable, "-X", "importtime", "-c", PROBE], cwd=checkout, capture_output=True,
                          text=True, check=True)
    where, loaded = json.loads(done.stdout)
    if not Path(where).is_relative_to(checkout):
        raise SystemExit(f"import_cost: {checkout} imported the grader from {where}")
    cumulative = next(line for line in reversed(done.stderr.splitlines()) if line.endswith("| grader.cli"))
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "grader", "--help"], cwd=checkout, capture_output=True, check=True)
    return int(cumulative.split("|")[1]) / 1000, time.perf_counter() - start, loaded


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rounds", type=int, default=10)
    parser.add_argument("checkouts", nargs="*", metavar="NAME=CHECKOUT")
    args = parser.parse_args()
    checkouts = {name: Path(path).resolve() for name, _, path in (c.partition("=") for c in args.checkouts)} or {
        "this checkout": ROOT}
    runs: dict[str, list[tuple[float, float, list[str]]]] = {name: [] for name in checkouts}
    for _ in range(args.rounds):
        for name, checkout in checkouts.items():
            runs[name].append(measure(checkout))
    for name, got in runs.items():
        imports, helps = [r[0] for r in got], [r[1] for r in got]
        others = [m for m in got[-1][2] if not m.startswith(("grader", "_", "cmeel"))]
        print(f"{name}: import grader.cli {statistics.median(imports):.0f} ms ({min(imports):.0f}-{max(imports):.0f}); "
              f"`python -m grader --help` {statistics.median(helps):.2f} s ({min(helps):.2f}-{max(helps):.2f}); "
              f"libraries loaded by the import: {', '.join(others) or 'none'}")


if __name__ == "__main__":
    main()
