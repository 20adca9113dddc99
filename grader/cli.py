"""The command line: a thin layer over the API. Exit 0 when the work was done (whatever the
scores), 2 for usage errors, 1 only when the grader itself failed."""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from . import __version__
from .engine.sandbox import SANDBOX_MODES
from .errors import KinegradeError, UsageError
from .layout import Layout
from .status import Status

if TYPE_CHECKING:
    from .course.registry import Course
    from .grade import GradingContext

__all__ = ["main"]


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="kinegrade", description="Autograder for 3D transforms, rotations and FK.")
    parser.add_argument("--version", action="version", version=f"kinegrade {__version__}")
    parser.add_argument("--root", help="the kit's checkout (default: the one holding this package)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    grade = sub.add_parser("grade", help="grade a folder of submissions")
    grade.add_argument("submissions", type=Path,
                       help="SUBMISSIONS/<student>/<notebook>.ipynb, one student folder, or one notebook")
    grade.add_argument("--out", type=Path, default=Path("grades"), help="output folder (default: grades/)")
    grade.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="students graded in parallel (default: CPUs)")
    grade.add_argument("--seed", help="seed for hidden cases (default: $KINEGRADE_SECRET, else a public default)")
    grade.add_argument("--public-only", action="store_true", help="run only the public cases")
    grade.add_argument("--force", action="store_true", help="regrade students whose results are current")
    grade.add_argument("--timeout", type=float, help="per-cell timeout in seconds (default: the rubric's)")
    _sandbox_option(grade, "auto (default): bubblewrap, and refuse to grade where it cannot be used; "
                           "bubblewrap: the same, said explicitly; none: plain kernels (trusted code only)")
    grade.add_argument("--rubrics", type=Path, help="folder of rubric TOML files (default: the kit's)")
    grade.add_argument("--shard", help="grade only shard K of N (K/N, 0 <= K < N; auto/N reads the index from "
                                       "KINEGRADE_SHARD_INDEX, JOB_COMPLETION_INDEX or SLURM_ARRAY_TASK_ID)")

    merge = sub.add_parser("merge", help="combine the output folders of several shards")
    merge.add_argument("sources", type=Path, nargs="+", help="output folders of `kinegrade grade --shard`")
    merge.add_argument("--out", type=Path, required=True, help="the combined output folder")

    check = sub.add_parser("check", help="run the public cases on your notebooks")
    check.add_argument("notebooks", type=Path, nargs="+")
    check.add_argument("--timeout", type=float, help="per-cell timeout in seconds")
    check.add_argument("--summary", type=Path, help="append a Markdown summary to this file "
                                                    "(in GitHub Actions: $GITHUB_STEP_SUMMARY)")
    _sandbox_option(check, "auto (default): bubblewrap where it works, else plain kernels (it is your own "
                           "code); bubblewrap: fail without it; none: plain kernels")

    release = sub.add_parser("release", help="write assignments/ (and examples) from solutions/")
    release.add_argument("--check", action="store_true", help="exit 1 if the generated files are stale")

    collect = sub.add_parser("collect", help="turn an LMS bulk download (Canvas, Moodle) into SUBMISSIONS/<student>/")
    collect.add_argument("archive", type=Path)
    collect.add_argument("--out", type=Path, required=True, help="the submissions folder to write")

    export = sub.add_parser("export", help="the gradebook as a Canvas or Moodle import CSV, or JSON lines")
    export.add_argument("results", type=Path, help="the folder `kinegrade grade` wrote")
    export.add_argument("--format", choices=("canvas", "moodle", "jsonl"), required=True)
    export.add_argument("--assignment", default="Transforms and rotations", help="the assignment's column name")
    export.add_argument("--roster", type=Path, help="roster.csv from `kinegrade collect`, for names")
    export.add_argument("--out", type=Path, help="file to write (default: standard output)")

    zip_ = sub.add_parser("gradescope-zip", help="build a Gradescope autograder zip")
    zip_.add_argument("--out", type=Path, default=Path("autograder.zip"))
    zip_.add_argument("--no-secret", action="store_true", help="leave $KINEGRADE_SECRET out of the zip")

    gs_run = sub.add_parser("gradescope-run", help="(inside Gradescope) grade /autograder/submission")
    gs_run.add_argument("--autograder", type=Path, default=Path("/autograder"))
    _sandbox_option(gs_run, "as for grade")

    report = sub.add_parser("report", help="write class_report.html and .md for a folder of results")
    report.add_argument("out", type=Path, help="the folder `kinegrade grade` wrote")

    audit = sub.add_parser("audit", help="mutation-test the hidden cases against mutants of the masters")
    audit.add_argument("--out", type=Path, default=Path("audit.md"), help="the report to write (default: audit.md)")
    audit.add_argument("--seed", help="seed of the audited student's random cases (default: $KINEGRADE_SECRET, "
                                      "else the public default)")
    audit.add_argument("--function", action="append", default=[], help="audit only this function (repeatable)")
    audit.add_argument("--sample", type=int, default=0, help="judge at most N mutants per function, every k-th "
                                                             "in a fixed order (default: all)")

    robot = sub.add_parser("export-robot", help="write a robot's kinematic tree as JSON")
    robot.add_argument("name", help="an example-robot-data robot, e.g. ur5")
    robot.add_argument("--out", type=Path, help="file to write (default: standard output)")
    return parser


def _sandbox_option(parser: argparse.ArgumentParser, help_text: str) -> None:
    parser.add_argument("--sandbox", choices=SANDBOX_MODES, help=f"{help_text}. Default: $KINEGRADE_SANDBOX, else auto")


def _sandbox_mode(args: argparse.Namespace) -> str:
    mode = args.sandbox or os.environ.get("KINEGRADE_SANDBOX", "").strip() or "auto"
    if mode not in SANDBOX_MODES:
        raise UsageError(f"KINEGRADE_SANDBOX={mode!r}: expected one of {', '.join(SANDBOX_MODES)}")
    return mode


def _course(args: argparse.Namespace, layout: Layout) -> Course:
    from .course.registry import load_course

    return load_course(layout, getattr(args, "rubrics", None))


def _context(args: argparse.Namespace, layout: Layout, *, own_code: bool = False,
             **overrides: Any) -> GradingContext:
    """The grading context of a command. ``own_code`` (check): without bubblewrap, plain kernels and one
    quiet line; for students' code (grade), ``auto`` refuses to go on without it."""
    from .engine.sandbox import Sandbox
    from .grade import DEFAULT_SEED, GradingContext

    course = overrides.pop("course", None) or _course(args, layout)
    sandbox = Sandbox.detect(_sandbox_mode(args), fallback=own_code)
    if sandbox.kind == "none" and own_code:
        print(f"note: running without a sandbox ({sandbox.reason})", file=sys.stderr)
    elif sandbox.kind == "none":
        print("warning: kernels run without a sandbox (--sandbox none); student code can read and write "
              "whatever this user can. See the threat model in README.md.", file=sys.stderr)
    seed = getattr(args, "seed", None) or os.environ.get("KINEGRADE_SECRET") or DEFAULT_SEED
    return GradingContext(layout, sandbox, course, seed=seed, cell_timeout=getattr(args, "timeout", None),
                          **overrides)


def _grade(args: argparse.Namespace, layout: Layout) -> int:
    from .batch import discover, grade_batch
    from .grade import DEFAULT_SEED
    from .reports.feedback import summary_table

    if args.jobs < 1:
        raise UsageError("--jobs must be at least 1")
    course = _course(args, layout)
    submissions = discover(args.submissions, course.names)
    if args.shard:
        from .batch import parse_shard, shard_of
        index, count = parse_shard(args.shard, dict(os.environ))
        submissions = [s for s in submissions if shard_of(s.student, count) == index]
        print(f"shard {index}/{count}: {len(submissions)} students", file=sys.stderr)
    ctx = _context(args, layout, course=course, public_only=args.public_only)
    if ctx.seed == DEFAULT_SEED:
        print("warning: no KINEGRADE_SECRET and no --seed: hidden cases use the public default seed and are "
              "predictable from the kit's source. Set a course secret for real grading.", file=sys.stderr)
    started = time.monotonic()

    bar = None
    if sys.stderr.isatty():
        from tqdm import tqdm
        bar = tqdm(total=0, unit="student", desc="grading", file=sys.stderr)

    def progress(student: str, done: int, total: int) -> None:
        if bar is not None:
            bar.total = total
            bar.set_postfix_str(student, refresh=False)
            bar.update(1)
            return
        elapsed = time.monotonic() - started
        eta = elapsed / done * (total - done)
        print(f"[{done}/{total}] {student} graded ({elapsed:.0f} s, about {eta:.0f} s left)", file=sys.stderr)

    ctx.rubrics  # a broken rubric stops the batch before any grading  # noqa: B018
    outcome = grade_batch(ctx, submissions, args.out, jobs=args.jobs, force=args.force, progress=progress)
    if bar is not None:
        bar.close()
    print(summary_table(outcome.results))
    for reason, students in sorted(outcome.regraded.items()):
        print(f"{len(students)} result{'s were' if len(students) > 1 else ' was'} {reason}: regraded")
    print(f"\n{len(outcome.graded)} graded, {len(outcome.reused)} unchanged since the last run, sandbox: "
          f"{ctx.sandbox.kind}; results in {args.out}/ (gradebook: {args.out / 'gradebook.csv'}, class report: "
          f"{args.out / 'class_report.html'})")
    for result in outcome.errored:
        failed = ", ".join(nb.name for nb in result.notebooks if nb.status is Status.ERROR)
        print(f"error: the grader failed on {result.student} ({failed}); its traceback is in "
              f"{args.out / result.student / 'grader-error.txt'}", file=sys.stderr)
    if outcome.errored:
        print(f"error: {len(outcome.errored)} student(s) have status error: "
              f"{', '.join(r.student for r in outcome.errored)}", file=sys.stderr)
    return 1 if outcome.errored else 0


def _check(args: argparse.Namespace, layout: Layout) -> int:
    from dataclasses import replace

    from .grade import grade_notebook

    course = _course(args, layout)
    for path in args.notebooks:
        if path.suffix != ".ipynb" or path.stem not in course.names:
            raise UsageError(f"{path} is not a course notebook; expected one of "
                             f"{', '.join(n + '.ipynb' for n in course.names)}")
        if not path.is_file():
            raise UsageError(f"{path} does not exist")
    if not layout.data.is_dir():  # a student's copy: the data folder sits beside the notebooks
        layout = replace(layout, data_dir=args.notebooks[0].resolve().parent / "data")
    ctx = _context(args, layout, own_code=True, course=course, public_only=True)
    summary = ["## kinegrade check (public cases)", "", "| notebook | function | public cases | points |",
               "|---|---|---:|---:|"]
    earned = possible = 0.0
    for path in args.notebooks:
        result = grade_notebook(ctx, "student", path.resolve().parent, path.stem)
        print(f"\n{path}: {result.status}" + (f": {result.message}" if result.message else ""))
        for err in result.cell_errors:
            print(f"  cell {err['cell']} raised {err['ename']}: {err['evalue']}")
        for fn in result.functions:
            ok = bool(fn.cases) and fn.passed == len(fn.cases)
            print(f"  {'ok  ' if ok else 'FAIL'} {fn.name:24s} {fn.passed}/{len(fn.cases)} public cases")
            for case in [c for c in fn.cases if not c.passed][:2]:
                print(f"         {case.label}: {case.message}")
                if case.hint:
                    print(f"         hint: {case.hint}")
            summary.append(f"| {path.stem} | `{fn.name}` | {fn.passed}/{len(fn.cases)} {'✅' if ok else '❌'} | "
                           f"{fn.score:.2f} / {fn.max_score:g} |")
            earned, possible = earned + fn.score, possible + fn.max_score
    summary += ["", f"**{earned:.2f} / {possible:g} points on the public cases.** Hidden cases are graded later."]
    print(f"\n{earned:.2f} / {possible:g} points on the public cases (hidden cases are graded later)")
    if args.summary:
        with args.summary.open("a", encoding="utf-8") as f:
            f.write("\n".join(summary) + "\n")
    return 0


def _release(args: argparse.Namespace, layout: Layout) -> int:
    from .course.release import build_release, stale_files, write_release

    files = build_release(layout, _course(args, layout))
    if args.check:
        stale = stale_files(files)
        for path in stale:
            print(f"stale: {path.relative_to(layout.root)}", file=sys.stderr)
        if stale:
            print("run `make release` (kinegrade release) and commit the result", file=sys.stderr)
            return 1
        print(f"{len(files)} generated files are current")
        return 0
    written = write_release(files)
    for path in written:
        print(f"wrote {path.relative_to(layout.root)}")
    print(f"{len(files) - len(written)} files were already current")
    return 0


def _collect(args: argparse.Namespace, layout: Layout) -> int:
    from .integrations.lms import collect

    placed, unplaced = collect(args.archive, args.out, _course(args, layout).names)
    students = sorted({p.student for p in placed})
    print(f"placed {len(placed)} notebooks of {len(students)} students in {args.out}/ (names in roster.csv)")
    for item in unplaced:
        print(f"not placed: {item.source}: {item.reason}", file=sys.stderr)
    return 0


def _export(args: argparse.Namespace, layout: Layout) -> int:
    from .batch import read_results
    from .integrations.lms import canvas_csv, jsonl, moodle_csv, read_roster

    results = read_results(args.results)
    roster = read_roster(args.roster)
    text = {"canvas": lambda: canvas_csv(results, args.assignment, roster),
            "moodle": lambda: moodle_csv(results, args.assignment, roster),
            "jsonl": lambda: jsonl(results)}[args.format]()
    if args.out:
        args.out.write_text(text, encoding="utf-8")
    else:
        sys.stdout.write(text)
    return 0


def _gradescope_zip(args: argparse.Namespace, layout: Layout) -> int:
    from .integrations.gradescope import build_zip

    secret = None if args.no_secret else os.environ.get("KINEGRADE_SECRET")
    members = build_zip(layout, _course(args, layout), args.out, secret)
    print(f"wrote {args.out} ({len(members)} files{', with the course secret' if secret else ', no secret'}). "
          f"Upload it as the assignment's autograder; keep it away from students.")
    if not secret:
        print("warning: no KINEGRADE_SECRET: hidden cases will be predictable from the kit's source", file=sys.stderr)
    return 0


def _gradescope_run(args: argparse.Namespace, layout: Layout) -> int:
    from .batch import discover, grade_batch
    from .integrations.gradescope import attempt_id, run

    ctx = _context(args, layout, attempt=attempt_id(args.autograder))
    errored: list[str] = []

    def grade_folder(folder: Path, out: Path) -> None:
        errored.extend(r.student for r in grade_batch(ctx, discover(folder, ctx.notebooks), out, jobs=1,
                                                      force=True).errored)

    results = run(args.autograder, ctx.notebooks, grade_folder)
    print(f"wrote {results}")
    if errored:
        print("error: the grader failed on this submission; results.json says so (status error)", file=sys.stderr)
    return 1 if errored else 0


def _merge(args: argparse.Namespace, layout: Layout) -> int:
    from .batch import merge
    from .reports.feedback import summary_table

    results = merge(args.sources, args.out)
    print(summary_table(results))
    print(f"\n{len(results)} students from {len(args.sources)} folders merged into {args.out}/")
    return 0


def _report(args: argparse.Namespace, layout: Layout) -> int:
    from .batch import check_same_rubrics, read_results, write_class_report
    from .reports.feedback import Writer

    results = read_results(args.out)
    check_same_rubrics(results)
    write_class_report(Writer(args.out), results)
    print(f"wrote {args.out / 'class_report.html'} and class_report.md ({len(results)} students)")
    return 0


def _audit(args: argparse.Namespace, layout: Layout) -> int:
    from .audit import audit, audit_markdown, audit_table
    from .engine.sandbox import Sandbox
    from .grade import DEFAULT_SEED, GradingContext

    if args.sample < 0:
        raise UsageError("--sample must be 0 (all mutants) or a positive number")
    ctx = GradingContext(layout, Sandbox.detect("none"), _course(args, layout),
                         seed=args.seed or os.environ.get("KINEGRADE_SECRET") or DEFAULT_SEED)
    known = {f.name for r in ctx.rubrics.values() for f in r.functions}
    unknown = sorted(set(args.function) - known)
    if unknown:
        raise UsageError(f"--function {', '.join(unknown)}: not a graded function; graded: {', '.join(sorted(known))}")
    results = audit(ctx, only=args.function, sample=args.sample)
    print(audit_table(results))
    args.out.write_text(audit_markdown(results), encoding="utf-8")
    print(f"\nwrote {args.out}")
    return 0


def _export_robot(args: argparse.Namespace, layout: Layout) -> int:
    from .course.release import export_robot
    from .course.robots import RobotLibrary

    text = export_robot(args.name, RobotLibrary())
    if args.out:
        args.out.write_text(text, encoding="utf-8")
    else:
        sys.stdout.write(text)
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help(sys.stderr)
        return 2
    layout = Layout.discover(args.root)
    commands = {"grade": _grade, "check": _check, "release": _release, "report": _report, "merge": _merge,
                "collect": _collect, "export": _export, "gradescope-zip": _gradescope_zip,
                "gradescope-run": _gradescope_run, "export-robot": _export_robot, "audit": _audit}
    try:
        return commands[args.command](args, layout)
    except UsageError as exc:
        print(f"kinegrade {args.command}: {exc}", file=sys.stderr)
        return 2
    except KinegradeError as exc:
        print(f"kinegrade {args.command}: error: {exc}", file=sys.stderr)
        return 1
