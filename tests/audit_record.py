"""The recorded audit: notebooks whose mutation audit takes too long for every test run (05's iterative solvers
judge each of their mutants by runs of IK: some 20 minutes of CPU for all of them), audited once here and kept in
tests/data/audit_record.json with the digest of the sources it is a function of (``grader.audit.source_digest``).
tests/test_audit.py holds the record to the same targets as the live audit of the other notebooks, fails when
the record is stale, and judges a sample of its mutants again to show that it is what the audit says.

``python tests/audit_record.py`` (``make audit-record``) audits every mutant of the recorded notebooks with the
default seed, writes the record, audits the other notebooks and rewrites the generated tables of docs/audit.md
and README.md from all of them (the mutation scores and the public shares); ``--tables`` rewrites the tables
only, from the record and a live audit of the others. ``--jobs N`` audits on N processes, one function per task.
"""
from __future__ import annotations

import json
import os
import sys
import time
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RECORD = ROOT / "tests" / "data" / "audit_record.json"
#: The notebooks audited here rather than in each test run.
RECORDED = ("05_inverse_kinematics",)


def _context(only: tuple[str, ...]):  # type: ignore[no-untyped-def]
    from grader.course.registry import load_course
    from grader.engine.sandbox import Sandbox
    from grader.grade import DEFAULT_SEED, GradingContext, GradingOptions
    from grader.layout import Layout

    layout = Layout.discover(ROOT)
    course = load_course(layout)
    return GradingContext(course, GradingOptions(layout, Sandbox.detect("none"), seed=DEFAULT_SEED, only=only))


def recorded_results(ctx=None) -> list:  # type: ignore[no-untyped-def]
    """The recorded notebooks' audits, read back from the record."""
    from grader.audit import from_record

    ctx = ctx or _context(RECORDED)
    data = json.loads(RECORD.read_text(encoding="utf-8"))
    return [r for notebook in RECORDED for r in from_record(ctx, data, notebook)]


def write_tables(results: list) -> None:  # type: ignore[type-arg]
    from grader.audit import SCORE_BEGIN, SCORE_END, replace_block, score_markdown, write_public_blocks

    for path in (ROOT / "docs" / "audit.md", ROOT / "README.md"):
        text = write_public_blocks(path.read_text(encoding="utf-8"), results)
        if SCORE_BEGIN in text:
            text = replace_block(text, score_markdown(results), SCORE_BEGIN, SCORE_END)
        path.write_text(text, encoding="utf-8")
        print(f"rewrote the generated tables of {path.relative_to(ROOT)}")


def _audit_one(notebook: str, function: str) -> list:  # type: ignore[type-arg]
    """One function's audit, in a process of its own (``--jobs``)."""
    from grader.audit import audit

    warnings.simplefilter("ignore")
    started = time.monotonic()
    results = audit(_context((notebook,)), only=[function])
    print(f"audited {notebook} {function}: {sum(len(r.outcomes) for r in results)} mutants in "
          f"{time.monotonic() - started:.0f} s", file=sys.stderr, flush=True)
    return results


def audit_functions(functions: list[tuple[str, str]], jobs: int) -> list:  # type: ignore[type-arg]
    """The audits of (notebook, function) pairs, in their order: one function per task on ``jobs`` processes.
    Each function's audit is a function of its own sources and cases alone, so that the results are a serial
    run's (``jobs`` 1 runs them here, one after another)."""
    if jobs <= 1:
        return [r for notebook, function in functions for r in _audit_one(notebook, function)]
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    # spawn: a fresh interpreter per worker, nothing of this process's threads or imports
    with ProcessPoolExecutor(max_workers=min(jobs, len(functions)), mp_context=multiprocessing.get_context("spawn")) as pool:
        done = pool.map(_audit_one, *zip(*functions))
        return [r for results in done for r in results]


def main(argv: list[str]) -> int:
    import argparse

    from grader.audit import audit_table, record

    parser = argparse.ArgumentParser(prog="tests/audit_record.py", description=__doc__.split("\n\n")[0])
    parser.add_argument("--tables", action="store_true", help="rewrite the tables only, from the record and a live "
                                                                "audit of the other notebooks")
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1,
                        help="processes, one function per task (default: the machine's cores)")
    args = parser.parse_args(argv)
    if args.jobs < 1:
        parser.error(f"--jobs must be 1 or more, got {args.jobs}")
    warnings.simplefilter("ignore")
    ctx = _context(())
    # the recorded notebooks first: their solvers are the longest tasks
    names = [*RECORDED, *(n for n in ctx.course.names if n not in RECORDED)]
    functions = [(n, f.name) for n in names if not (args.tables and n in RECORDED) for f in ctx.rubrics[n].functions]
    results = audit_functions(functions, args.jobs)
    recorded = [r for r in results if r.notebook in RECORDED]
    if not args.tables:
        print(audit_table(recorded))
        RECORD.write_text(json.dumps(record(_context(RECORDED), recorded), indent=1, ensure_ascii=False) + "\n",
                          encoding="utf-8")
        print(f"wrote {RECORD.relative_to(ROOT)}")
    live = [r for r in results if r.notebook not in RECORDED]
    order = {n: i for i, n in enumerate(ctx.course.names)}
    write_tables(sorted(live + recorded_results(), key=lambda r: order[r.notebook]))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
