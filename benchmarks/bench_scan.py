"""Benchmark: CPU seconds of the static import scan (``find_forbidden_imports``), the code before a change against this
checkout's, alternately.

Run from the checkout: ``.venv/bin/python benchmarks/bench_scan.py [--before COMMIT] [--rounds 2]``. The code
before is ``git archive COMMIT grader`` in a temporary folder. Each round runs one fresh process per version
(before, then after), which scans each notebook once, as a grading worker or ``kinegrade check`` does, and
reports the process CPU time (user + system) of each call, IPython's transformation of the cells included. The
verdicts of both versions are compared: the figures count only if they are the same. Notebooks: ada's five, the
largest the rubric allows (the grader's memory test builds it), the same with every cell's text different, and
one cell of chains of attributes 2,900 long (the longest Python parses).
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tarfile
import tempfile
import textwrap
from io import BytesIO
from pathlib import Path

import nbformat

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))

from test_grader_memory import largest_allowed  # noqa: E402

#: The last commit whose scan walked each tree twice with a generator (the figures in benchmarks/README.md).
BEFORE = "11310c4"

MEASURE = textwrap.dedent('''
    import json, resource, sys
    from pathlib import Path
    import nbformat
    from grader.course.defaults import FORBIDDEN_IMPORTS, FORBIDDEN_NAMES
    from grader.engine.policy import find_forbidden_imports, import_policy

    def cpu():
        usage = resource.getrusage(resource.RUSAGE_SELF)
        return usage.ru_utime + usage.ru_stime

    out = {}
    for path in map(Path, sys.argv[1:]):
        nb = nbformat.read(path, 4)
        policy = import_policy(None, FORBIDDEN_IMPORTS, path.parent, FORBIDDEN_NAMES)
        start = cpu()
        found = find_forbidden_imports(nb, policy)
        out[path.name] = [cpu() - start, sorted(map(repr, found))]
    print(json.dumps(out))
''')


def notebooks(folder: Path) -> dict[str, list[Path]]:
    """The benchmark's rows: a name and the notebooks it scans, written into ``folder``."""
    ada = sorted((ROOT / "examples" / "submissions" / "ada_complete").glob("*.ipynb"))
    honest = nbformat.read(ROOT / "examples" / "submissions" / "ada_complete" / "02_quaternions.ipynb", 4)
    largest = largest_allowed(honest)
    (folder / "largest.ipynb").write_bytes(largest)
    varied = json.loads(largest)
    for index, cell in enumerate(varied["cells"]):  # each cell's text its own, of the same length
        if cell["cell_type"] == "code" and "x = 1\nx = 1\n" in cell["source"]:
            cell["source"] = cell["source"].replace("x = 1\nx = 1\n", f"x{index:06d} = 1\n", 1)
    (folder / "largest_varied.ipynb").write_text(json.dumps(varied))
    chains = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell("\n".join(["x" + ".a" * 2900] * 30))])
    nbformat.write(chains, folder / "chains.ipynb")
    return {"ada_complete, its 5 notebooks": ada, "ada_complete/05 alone": [p for p in ada if p.name.startswith("05")],
            "the largest allowed notebook (memory test)": [folder / "largest.ipynb"],
            "the same, every cell's text different": [folder / "largest_varied.ipynb"],
            "one cell of 30 chains of 2,900 attributes": [folder / "chains.ipynb"]}


def scan(checkout: Path, paths: list[Path]) -> dict[str, list]:
    done = subprocess.run([sys.executable, "-c", MEASURE, *map(str, paths)], capture_output=True, text=True,
                          env={**os.environ, "PYTHONPATH": str(checkout)}, cwd=checkout, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--before", default=BEFORE, help="the commit of the code before (default %(default)s)")
    parser.add_argument("--rounds", type=int, default=2)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        before = Path(tmp) / "before"
        before.mkdir()
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", args.before, "grader"], capture_output=True,
                                 check=True).stdout
        with tarfile.open(fileobj=BytesIO(archive)) as tar:
            tar.extractall(before, filter="data")
        rows = notebooks(Path(tmp))
        paths = [p for ps in rows.values() for p in ps]
        figures: dict[str, dict[str, list[float]]] = {"before": {}, "after": {}}
        verdicts: dict[str, dict[str, list]] = {"before": {}, "after": {}}
        for _ in range(args.rounds):
            for version, checkout in (("before", before), ("after", ROOT)):
                for name, (cpu, found) in scan(checkout, paths).items():
                    figures[version].setdefault(name, []).append(cpu)
                    verdicts[version][name] = found
    same = verdicts["before"] == verdicts["after"]
    load = os.getloadavg()[0]
    print(f"`benchmarks/bench_scan.py --rounds {args.rounds}`, before = {args.before}; CPU seconds of one scan in a "
          f"fresh process (median, min-max of {args.rounds}); the same verdicts before and after: "
          f"{'yes' if same else 'NO'}; load average {load:.2f} at the end.\n")
    print("| notebooks | before | after | before / after |\n|---|---:|---:|---:|")
    for row, row_paths in rows.items():
        totals = {v: [sum(figures[v][p.name][r] for p in row_paths) for r in range(args.rounds)] for v in figures}
        med = {v: statistics.median(totals[v]) for v in totals}
        spread = {v: f"{min(totals[v]):.2f}-{max(totals[v]):.2f}" for v in totals}
        print(f"| {row} | {med['before']:.2f} s ({spread['before']}) | {med['after']:.2f} s ({spread['after']}) | "
              f"{med['before'] / max(med['after'], 1e-9):.1f} x |")
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    print(f"\n(all the benchmark's processes: {children.ru_utime + children.ru_stime:.0f} s of CPU)")
    if not same:
        sys.exit(1)


if __name__ == "__main__":
    main()
