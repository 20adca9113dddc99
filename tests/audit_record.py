"""The recorded audit: the mutation audit of every notebook, made here once and kept in
tests/data/audit_record.json with the digest of the sources it is a function of (``grader.audit.source_digest``),
so that a test run reads it instead of judging every mutant again (05's iterative solvers judge each of their
mutants by runs of IK, some 20 minutes of CPU; 01-04 took 145 s of every ``make test``). tests/test_audit.py holds
the record to the audit's targets, fails when a notebook's record is stale or lacks a mutant, and judges a sample
of the mutants of every function again to show that the record is what the audit finds.

``python tests/audit_record.py`` (``make audit-record``) audits every mutant of every notebook with the default
seed, writes the record and rewrites the generated tables of docs/audit.md and README.md from it (the mutation
scores and the public shares); ``--notebook NAME`` (repeatable) audits only those notebooks and keeps the others'
record; ``--tables`` rewrites the tables only, from the record. ``--jobs N`` audits on N processes, one function
per task.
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


def _context(only: tuple[str, ...]):  # type: ignore[no-untyped-def]
    from grader.course.registry import load_course
    from grader.engine.sandbox import Sandbox
    from grader.grade import DEFAULT_SEED, GradingContext, GradingOptions
    from grader.layout import Layout

    layout = Layout.discover(ROOT)
    course = load_course(layout)
    return GradingContext(course, GradingOptions(layout, Sandbox.detect("none"), seed=DEFAULT_SEED, only=only))


def recorded_results(ctx=None) -> list:  # type: ignore[no-untyped-def]
    """Every notebook's audit, read back from the record, in the course's order."""
    from grader.audit import from_record
    from grader.errors import UsageError

    ctx = ctx or _context(())
    data = json.loads(RECORD.read_text(encoding="utf-8"))
    missing = [n for n in ctx.course.names if n not in data["notebooks"]]
    if missing:
        raise UsageError(f"{RECORD.name} has no audit of {', '.join(missing)}: make audit-record")
    return [r for notebook in ctx.course.names for r in from_record(ctx, data, notebook)]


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
    parser.add_argument("--tables", action="store_true", help="rewrite the tables only, from the record")
    parser.add_argument("--notebook", action="append", default=[], metavar="NAME",
                        help="audit only this notebook (repeatable) and keep the record of the others")
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1,
                        help="processes, one function per task (default: the machine's cores)")
    args = parser.parse_args(argv)
    if args.jobs < 1:
        parser.error(f"--jobs must be 1 or more, got {args.jobs}")
    warnings.simplefilter("ignore")
    ctx = _context(())
    unknown = sorted(set(args.notebook) - set(ctx.course.names))
    if unknown:
        parser.error(f"--notebook {unknown[0]}: not a notebook of the course ({', '.join(ctx.course.names)})")
    if not args.tables:
        chosen = [n for n in ctx.course.names if not args.notebook or n in args.notebook]
        # the last notebooks first: their functions are the longest tasks (05's solvers)
        functions = [(n, f.name) for n in reversed(chosen) for f in ctx.rubrics[n].functions]
        results = audit_functions(functions, args.jobs)
        order = {n: i for i, n in enumerate(ctx.course.names)}
        results.sort(key=lambda r: order[r.notebook])
        print(audit_table(results))
        kept = json.loads(RECORD.read_text(encoding="utf-8"))["notebooks"] if args.notebook and RECORD.is_file() else {}
        notebooks = {**kept, **record(ctx, results)["notebooks"]}
        data = {"notebooks": {n: notebooks[n] for n in ctx.course.names if n in notebooks}}
        RECORD.write_text(json.dumps(data, indent=1, ensure_ascii=False) + "\n", encoding="utf-8")
        print(f"wrote {RECORD.relative_to(ROOT)} ({', '.join(chosen)})")
    write_tables(recorded_results(ctx))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
