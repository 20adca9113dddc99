"""The recorded audit: notebooks whose mutation audit takes too long for every test run (05's iterative solvers
judge each mutant by runs of IK: some 20 minutes of CPU), audited once here and kept in
tests/data/audit_record.json with the digest of the sources it is a function of (``grader.audit.source_digest``).
tests/test_audit.py holds the record to the same targets as the live audit of the other notebooks, fails when
the record is stale, and judges a sample of its mutants again to show that it is what the audit says.

``python tests/audit_record.py`` (``make audit-record``) audits the recorded notebooks with the default seed,
writes the record, then audits the others and rewrites the generated tables of docs/audit.md and README.md
from all of them (the mutation scores and the public shares); ``--tables`` rewrites the tables only, from the
record and a live audit of the others.
"""
from __future__ import annotations

import json
import sys
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RECORD = ROOT / "tests" / "data" / "audit_record.json"
#: The notebooks audited here rather than in each test run.
RECORDED = ("05_inverse_kinematics",)
#: Functions audited on a sample of their mutants (every k-th, at most this many: ``kinegrade audit --sample``):
#: every case of theirs is a solver's run (CCD about 0.15 s, DLS about 0.5 s of CPU), so that all their mutants
#: (163 and 155) take some 15 and 25 minutes of CPU: a full record is owed where a machine can spare them.
SAMPLE = {"ccd_ik": 40, "jacobian_ik": 30}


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


def main(argv: list[str]) -> int:
    from grader.audit import audit, audit_table, record

    warnings.simplefilter("ignore")
    if "--tables" not in argv:
        ctx = _context(RECORDED)
        functions = [f.name for n in RECORDED for f in ctx.rubrics[n].functions]
        results = audit(ctx, only=[f for f in functions if f not in SAMPLE])
        for function, sample in SAMPLE.items():
            results += audit(ctx, only=[function], sample=sample)
        results.sort(key=lambda r: functions.index(r.function))
        print(audit_table(results))
        RECORD.write_text(json.dumps(record(ctx, results), indent=1, ensure_ascii=False) + "\n", encoding="utf-8")
        print(f"wrote {RECORD.relative_to(ROOT)}")
    ctx = _context(())
    live = audit(_context(tuple(n for n in ctx.course.names if n not in RECORDED)))
    recorded = recorded_results()
    order = {n: i for i, n in enumerate(ctx.course.names)}
    write_tables(sorted(live + recorded, key=lambda r: order[r.notebook]))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
