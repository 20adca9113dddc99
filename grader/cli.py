"""The command line: a thin layer over the API. Exit 0 when the work was done (whatever the
scores), 1 when the grader itself failed (or ``check --strict`` found a failing case), 2 for usage
errors. Every option is checked before any work starts; no Python traceback reaches a user."""
from __future__ import annotations

import argparse
import contextlib
import dataclasses
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any, NoReturn

from . import __version__
from .engine.bwrap_check import SANDBOX_MODES, unknown_mode
from .engine.cgroup import usable_cpus
from .errors import KernelEnvError, KinegradeError, RubricError, SandboxUnavailableError, SolutionError, Terminated, UsageError
from .layout import Layout, closest_notebook, course_name
from .model.status import Status
from .private_parts import overrides_private
from .reports.words import count
from .rubric import HIDDEN_FEEDBACK
from .similarity.settings import DEFAULT_THRESHOLD, Settings

if TYPE_CHECKING:
    from .course.registry import Course
    from .engine.runner import NotebookRunner
    from .grade import GradingContext
    from .model.late import LateInputs

__all__ = ["main", "EXIT_STATUSES"]

#: Exit statuses of every subcommand (the README lists them).
EXIT_STATUSES = {0: "the work was done, whatever the scores",
                 1: "the grader itself failed (a broken rubric or master notebook, a worker that died twice), "
                    "or `check --strict` found a failing case",
                 2: "a usage error: a wrong option, path or argument (nothing was graded)"}

#: Subcommands that need the grading extra (Pinocchio, example-robot-data).
_NEEDS_GRADING_STACK = ("grade", "release", "export-robot", "gradescope-run", "audit")


class _Parser(argparse.ArgumentParser):
    """argparse with usage errors as one line and exit status 2 (argparse's own status, kept)."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: {message} (see `{self.prog} --help`)\n")


class _HelpFormatter(argparse.HelpFormatter):
    """Every option's help says its default: the help's own words, else the value (flags: off)."""

    # argparse's own ArgumentDefaultsHelpFormatter overrides the same method; its methods are not public
    @overrides_private("argparse.HelpFormatter._get_help_string", why="every option's default in its help",
                       called_from=("argparse.HelpFormatter._expand_help",))
    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if not action.option_strings or "(default" in text or "(required)" in text or action.default is argparse.SUPPRESS:
            return text
        if action.nargs == 0 and action.default is False:  # a flag (store_true): off unless given
            return f"{text} (default: off)"
        return f"{text} (default: %(default)s)"


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of seconds, got {text!r}") from None
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"must be more than 0 seconds, got {text}")
    return value


def _at_least_one(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def _at_least_zero(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be 0 (all) or more, got {value}")
    return value


def _share(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number between 0 and 1, got {text!r}") from None
    if not 0 < value <= 1:
        raise argparse.ArgumentTypeError(f"must be more than 0 and at most 1, got {text}")
    return value


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="kinegrade", description="Grade notebooks on 3D rotations and forward kinematics, "
                     "and check your own. Run `kinegrade COMMAND --help` for a command's options.",
                     epilog="Exit status: " + "; ".join(f"{k} = {v}" for k, v in EXIT_STATUSES.items()) + ".")
    parser.add_argument("--version", action="version", version=f"kinegrade {__version__}")
    parser.add_argument("--root", help="the kit's checkout, holding solutions/ and assignments/ (default: "
                                       "$KINEGRADE_ROOT, else the checkout holding this package)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    def command(name: str, summary: str, description: str) -> argparse.ArgumentParser:
        return sub.add_parser(name, help=summary, description=f"{summary[0].upper()}{summary[1:]}. {description}",
                              formatter_class=_HelpFormatter)

    grade = command("grade", "grade a folder of submissions",
                    "Writes result.json, feedback.md and feedback.html per student, gradebook.csv and the class "
                    "report into --out.")
    grade.add_argument("submissions", type=Path, help="SUBMISSIONS/<student>/<notebook>.ipynb, one student folder, "
                                                      "or one notebook")
    grade.add_argument("--out", type=Path, default=Path("grades"), help="output folder (a folder inside SUBMISSIONS "
                                                                        "is never taken for a student)")
    grade.add_argument("--jobs", type=_at_least_one, default=usable_cpus(),
                       help="worker processes, each grading a notebook at a time (default: the CPUs this "
                            "process may use)")
    grade.add_argument("--seed", help="seed for hidden cases (default: $KINEGRADE_SECRET, else a public default)")
    grade.add_argument("--public-only", action="store_true", help="run only the public cases")
    grade.add_argument("--force", action="store_true", help="regrade students whose results are current")
    grade.add_argument("--timeout", type=_positive_float, help="per-cell timeout in seconds (default: the rubric's)")
    _sandbox_option(grade, "auto (default): bubblewrap, and refuse to grade where it cannot be used; "
                           "bubblewrap: the same, said explicitly; none: plain kernels (trusted code only)")
    grade.add_argument("--rubrics", type=Path, help="folder of rubric TOML files, checked before grading starts "
                                                    "(default: the kit's)")
    grade.add_argument("--roster", type=Path, help="roster.csv with the submission times the late policy of "
                                                   "course.toml needs (default: SUBMISSIONS/roster.csv when there is one)")
    grade.add_argument("--shard", help="grade only shard K of N (K/N, 0 <= K < N; auto/N reads K from "
                                       "KINEGRADE_SHARD_INDEX, JOB_COMPLETION_INDEX or SLURM_ARRAY_TASK_ID) "
                                       "(default: every student)")

    merge = command("merge", "combine the output folders of the shards of one class",
                    "Checks that every shard 0..N-1 is there, that no student is in two, and that all were "
                    "graded with one seed and one kit; writes one gradebook and class report.")
    merge.add_argument("sources", type=Path, nargs="+", help="output folders of `kinegrade grade --shard K/N`")
    merge.add_argument("--out", type=Path, required=True, help="the combined output folder (required)")
    merge.add_argument("--allow-partial", action="store_true", help="merge even when some shards are missing")

    check = command("check", "run the public cases on your notebooks",
                    "Prints per function how many public cases passed and, for a failed one, the input, the "
                    "expected and received values and a hint. Needs only the light install.")
    check.add_argument("notebooks", type=Path, nargs="+", help="your notebooks, e.g. 01_rotations.ipynb")
    check.add_argument("--timeout", type=_positive_float, help="per-cell timeout in seconds (default: the rubric's)")
    check.add_argument("--summary", type=Path, help="append a Markdown summary to this file "
                                                    "(in GitHub Actions: $GITHUB_STEP_SUMMARY) (default: none)")
    _sandbox_option(check, "auto (default): bubblewrap where it works, else plain kernels (it is your own "
                           "code); bubblewrap: fail without it; none: plain kernels")
    check.add_argument("--feedback", type=Path, help="the feedback file, every case and value in full (default: "
                                                     "kinegrade-check.md beside the first notebook)")
    check.add_argument("--strict", action="store_true",
                       help="exit 1 when a public case fails or a notebook cannot run (default: exit 0 whenever "
                            "the notebooks were checked, so that a push is not marked red)")

    release = command("release", "write assignments/ (and the example students) from solutions/",
                      "Solution regions become `raise NotImplementedError()`, outputs are cleared. Builds the "
                      "checker's wheel for the students into assignments/kit/ and writes the student workflow "
                      "(.github/workflows/check.yml) and kit/requirements.txt, which install it.")
    release.add_argument("--check", action="store_true", help="write nothing; exit 1 if a generated file is stale")
    release.add_argument("--package-url", help="where you publish the students' wheel (kit/kinegrade-VERSION-py3-none-"
                                               "any.whl), an https:// address of the file or of its folder ending "
                                               "with /: check.yml and kit/requirements.txt install it from there, "
                                               "pinned by its SHA-256 (default: the wheel in the released folder)")

    collect = command("collect", "turn an LMS bulk download (Canvas, Moodle) into SUBMISSIONS/<student>/",
                      "Writes SUBMISSIONS/roster.csv too; files it cannot place are listed.")
    collect.add_argument("archive", type=Path, help="the zip the LMS exported")
    collect.add_argument("--out", type=Path, required=True, help="the submissions folder to write (required)")

    export = command("export", "write the gradebook for an LMS import (Canvas, Moodle), as CSV, or as JSON lines",
                     "Reads the result files in RESULTS. Canvas and Moodle get one column per notebook (named as "
                     "course.toml's [lms.columns] or --column say), scores after the late penalty, the students "
                     "matched to the roster's LMS ids; who does not match is listed and written to "
                     "<out>.report.txt.")
    export.add_argument("results", type=Path, help="the folder `kinegrade grade` wrote")
    export.add_argument("--format", choices=("canvas", "moodle", "csv", "jsonl"), required=True,
                        help="the format (required); csv is the kit's own gradebook")
    export.add_argument("--per-function", action="store_true",
                        help="one column per graded function (csv) or each function's points (jsonl)")
    export.add_argument("--column", action="append", default=[], metavar="NOTEBOOK=NAME",
                        help="the LMS column of a notebook, e.g. '01_rotations=Lab 1: Rotations (1001)' "
                             "(repeatable; default: course.toml's [lms.columns], else the notebook's name)")
    export.add_argument("--roster", type=Path, help="roster.csv from `kinegrade collect` (or written by hand: "
                                                    "student, name, lms_id), for names and LMS ids (default: none)")
    export.add_argument("--strict", action="store_true",
                        help="write nothing and exit 2 when a graded student is not in the roster, a roster student "
                             "has no result, or there is no --roster")
    export.add_argument("--out", type=Path, help="file to write; missing folders are made (default: standard output)")

    zip_ = command("gradescope-zip", "build a Gradescope autograder zip",
                   "Packs the kit, the masters, the rubrics, the course data, the settings below (Gradescope lets "
                   "nobody set the autograder's environment) and $KINEGRADE_SECRET (unless --no-secret).")
    zip_.add_argument("--out", type=Path, default=Path("autograder.zip"), help="the zip to write")
    zip_.add_argument("--no-secret", action="store_true", help="leave $KINEGRADE_SECRET out of the zip")
    zip_.add_argument("--sandbox", choices=SANDBOX_MODES, default="bubblewrap",
                      help="the autograder's sandbox: bubblewrap (or auto) refuses to grade where bubblewrap "
                           "cannot start, and gives the student a score of 0 with a message; none runs student "
                           "code unsandboxed, where it can read the masters and the secret")
    zip_.add_argument("--jobs", type=_at_least_one, default=1,
                      help="worker processes grading a submission's notebooks side by side (give the autograder "
                           "as many CPUs, and memory for as many kernels)")
    zip_.add_argument("--hidden-feedback", choices=HIDDEN_FEEDBACK,
                      help="what failed hidden cases show, for every notebook (default: each rubric's own)")

    gs_run = command("gradescope-run", "grade the submission inside Gradescope's autograder",
                     "Grades AUTOGRADER/submission as `grade` grades one student's folder into "
                     "AUTOGRADER/results/results.json, with the settings the zip was built with.")
    gs_run.add_argument("--autograder", type=Path, default=Path("/autograder"), help="Gradescope's autograder tree")
    gs_run.add_argument("--jobs", type=_at_least_one,
                        help="worker processes (default: the zip's setting)")
    gs_run.add_argument("--sandbox", choices=SANDBOX_MODES, help="the sandbox (default: the zip's setting)")

    report = command("report", "write class_report.html and .md for a folder of results",
                     "Rebuilds the class report from the result files alone.")
    report.add_argument("out", type=Path, help="the folder `kinegrade grade` wrote")

    audit = command("audit", "mutation-test the hidden cases against mutants of the masters",
                    "Writes a report of the mutants of each master function that no hidden case catches.")
    audit.add_argument("--out", type=Path, default=Path("audit.md"), help="the report to write")
    audit.add_argument("--seed", help="seed of the audited student's random cases (default: $KINEGRADE_SECRET, "
                                      "else the public default)")
    audit.add_argument("--function", action="append", default=[],
                       help="audit only this function (repeatable) (default: every graded function)")
    audit.add_argument("--sample", type=_at_least_zero, default=0, help="judge at most N mutants per function, "
                                                                        "every k-th in a fixed order (default: all)")
    audit.add_argument("--public-only", action="store_true",
                       help="report per function the share of the killed mutants that the public cases alone kill "
                            "(what a student's `kinegrade check` catches of what the grade catches)")
    audit.add_argument("--docs", type=Path, action="append", default=[],
                       help="with --public-only and every function: rewrite the generated public-share blocks in "
                            "this Markdown file (repeatable: docs/audit.md's table, README.md's summary), made "
                            "with the public default seed (default: none)")

    similarity = command("similarity", "report pairs of students whose code of a graded function is alike",
                         "Compares each graded function of every student with the others' (and with the files of "
                         "--against) after normalising names, comments, docstrings, layout, strings and the order of "
                         "independent statements; the released skeleton's code is left out. Writes similarity.csv and "
                         "similarity.html (pairs side by side, matched lines marked) into --out. Evidence to read, "
                         "not a verdict.")
    similarity.add_argument("submissions", type=Path, help="SUBMISSIONS/<student>/<notebook>.ipynb, as for grade")
    similarity.add_argument("--out", type=Path, default=Path("similarity"), help="output folder")
    similarity.add_argument("--threshold", type=_share, default=DEFAULT_THRESHOLD,
                            help="report pairs whose score (0-1: the share of both sides' own code that is alike) is "
                                 "at least this")
    similarity.add_argument("--common", type=_at_least_one, default=Settings.common,
                            help="a passage that more than this many students wrote alike is the usual way to write "
                                 "it and does not count between students (it does against --against)")
    similarity.add_argument("--against", type=Path, help="a folder of known public solutions (.py and .ipynb files, "
                                                         "any function names) to compare every student with "
                                                         "(default: none)")

    kernel_env = command("kernel-env", "make the environment students' kernels run from",
                         "A virtual environment with only numpy, matplotlib and ipykernel (the `kernel` extra of "
                         "pyproject.toml) and what they need, at this environment's versions: at "
                         "$KINEGRADE_KERNEL_ENV, else inside this virtual environment, else in your cache folder. "
                         "`grade` needs it; `check` uses it when it exists. Uses pip and a package index.")
    kernel_env.add_argument("--check", action="store_true",
                            help="only check that it exists and matches this environment's versions (exit 1 if not)")

    robot = command("export-robot", "write a robot's kinematic tree as JSON",
                    "In the kit's tree format, from example-robot-data.")
    robot.add_argument("name", help="a robot name, e.g. ur5 (an unknown name lists the known ones)")
    robot.add_argument("--out", type=Path, help="file to write (default: standard output)")
    return parser


def _sandbox_option(parser: argparse.ArgumentParser, help_text: str) -> None:
    parser.add_argument("--sandbox", choices=SANDBOX_MODES, help=f"{help_text} (default: $KINEGRADE_SANDBOX, else auto)")


def _sandbox_mode(args: argparse.Namespace) -> str:
    mode = args.sandbox or os.environ.get("KINEGRADE_SANDBOX", "").strip() or "auto"
    if mode not in SANDBOX_MODES:
        raise UsageError(unknown_mode(mode))
    return mode


def _course(args: argparse.Namespace, layout: Layout) -> Course:
    """The course; a rubric folder given on the command line is checked now (exit 2), before any work."""
    from .course.registry import load_course

    given = getattr(args, "rubrics", None)
    if given is None:
        return load_course(layout)
    if not given.is_dir():
        raise UsageError(f"--rubrics {given}: no such folder (give a folder of <notebook>.toml rubric files)")
    try:
        return load_course(layout, given)
    except RubricError as exc:
        raise UsageError(f"--rubrics {given}: {exc}") from exc


def _context(args: argparse.Namespace, layout: Layout, *, own_code: bool = False,
             **overrides: Any) -> GradingContext:
    """The grading context of a command. ``own_code`` (check): without bubblewrap, plain kernels and one
    quiet line; for students' code (grade), ``auto`` refuses to go on without it."""
    from .engine.kernel_env import default_location, find_kernel_env
    from .engine.sandbox import Sandbox
    from .grade import DEFAULT_SEED, GradingContext, GradingOptions

    course = overrides.pop("course", None) or _course(args, layout)
    sandbox = Sandbox.detect(_sandbox_mode(args), fallback=own_code)
    try:
        sandbox = dataclasses.replace(sandbox, env=find_kernel_env())
        interpreter = ""
    except KernelEnvError:
        if not own_code:
            raise  # grading: never from the grader's own environment
        interpreter = (f"kernels run from this Python, as {default_location()} holds no kernel environment of this "
                       f"kit's versions (`kinegrade kernel-env` makes one)")
    if sandbox.kind == "none" and own_code:
        also = f"; {interpreter}" if interpreter else ""
        print(f"note: running without a sandbox ({sandbox.reason}){also}; fine for checking your own notebooks",
              file=sys.stderr)
    elif interpreter:
        print(f"note: {interpreter}; fine for checking your own notebooks", file=sys.stderr)
    elif sandbox.kind == "none":
        print("warning: kernels run without a sandbox (--sandbox none); student code can read and write "
              "whatever this user can. See docs/threat-model.md.", file=sys.stderr)
    if sandbox.cgroups is None and not own_code:
        print(f"note: each kernel's memory is bounded per process only, not for its whole process tree, and kernels "
              f"get no CPU quota ({sandbox.cgroup_reason}); see docs/threat-model.md", file=sys.stderr)
    elif sandbox.cgroups is not None and not sandbox.cgroups.has_cpu and not own_code:
        print("note: kernels get no CPU quota (their cgroups have no cpu controller); see docs/threat-model.md",
              file=sys.stderr)
    seed = getattr(args, "seed", None) or os.environ.get("KINEGRADE_SECRET") or DEFAULT_SEED
    if getattr(args, "runner", None) is not None:
        overrides["runner"] = args.runner
    return GradingContext(course, GradingOptions(layout, sandbox, seed=seed, cell_timeout=getattr(args, "timeout", None),
                                                 **overrides))


def _output_folder(path: Path, option: str = "--out") -> None:
    if path.exists() and not path.is_dir():
        raise UsageError(f"{option} {path} is a file; give a folder (it is made if missing)")


def _output_file(path: Path | None, option: str = "--out") -> None:
    if path is not None and path.is_dir():
        raise UsageError(f"{option} {path} is a folder; give a file name, e.g. {path / 'out.txt'}")


def _progress(started: float, total_hint: int) -> tuple[Callable[[str, int, int], None], Any]:
    """Progress per graded student: a bar on a terminal that has a size, else one line each."""
    columns = 0
    if sys.stderr.isatty():
        try:
            columns = os.get_terminal_size(sys.stderr.fileno()).columns
        except OSError:
            columns = 0
    bar = None
    if columns > 0:
        from tqdm import tqdm
        bar = tqdm(total=total_hint, unit="student", desc="grading", file=sys.stderr, ncols=min(columns, 100))

    def progress(student: str, done: int, total: int) -> None:
        if bar is not None:
            bar.total = total
            bar.set_postfix_str(student, refresh=False)
            bar.update(1)
            return
        elapsed = time.monotonic() - started
        eta = elapsed / done * (total - done)
        print(f"[{done}/{total}] {student} graded ({elapsed:.0f} s, about {eta:.0f} s left)", file=sys.stderr)

    return progress, bar


def _grade(args: argparse.Namespace, layout: Layout) -> int:
    from .batch import discover, grade_batch, parse_shard, shard_of
    from .grade import DEFAULT_SEED
    from .release import stale_assignments
    from .reports.gradebook import summary_table

    _output_folder(args.out)
    course = _course(args, layout)
    submissions = discover(args.submissions, course.names, exclude=(args.out,))
    shard = None
    if args.shard:
        shard = parse_shard(args.shard, dict(os.environ))
        submissions = [s for s in submissions if shard_of(s.student, shard[1]) == shard[0]]
        print(f"shard {shard[0]}/{shard[1]}: {count(len(submissions), 'student')}", file=sys.stderr)
    late = _late_inputs(args, layout, course)
    ctx = _context(args, layout, course=course, public_only=args.public_only)
    stale = stale_assignments(layout, course)
    if stale:
        print(f"warning: assignments/ is stale against solutions/ ({', '.join(stale)}): students check against "
              f"other notebooks than the masters graded now; run `kinegrade release`", file=sys.stderr)
    if ctx.options.seed == DEFAULT_SEED:
        print("warning: no KINEGRADE_SECRET and no --seed: hidden cases use the public default seed and are "
              "predictable from the kit's source. Set a course secret for real grading.", file=sys.stderr)
    progress, bar = _progress(time.monotonic(), len(submissions))
    ctx.rubrics  # a broken rubric stops the batch before any grading  # noqa: B018
    outcome = grade_batch(ctx, submissions, args.out, jobs=args.jobs, force=args.force, progress=progress, shard=shard,
                          late=late)
    if bar is not None:
        bar.close()
    print(summary_table(outcome.results))
    for reason, students in sorted(outcome.regraded.items()):
        print(f"{count(len(students), 'result')} {'was' if len(students) == 1 else 'were'} {reason}: regraded")
    print(f"\n{len(outcome.graded)} graded, {len(outcome.reused)} unchanged since the last run, sandbox: "
          f"{ctx.options.sandbox.kind}; results in {args.out}/ (gradebook: {args.out / 'gradebook.csv'}, class report: "
          f"{args.out / 'class_report.html'})")
    blank = [r.student for r in outcome.results if Status.BLANK in r.statuses]
    if blank:
        print(f"blank (handed in as released, every function still raising NotImplementedError): {', '.join(blank)}")
    marks = [m for r in outcome.results for m in r.late]
    if marks:
        penalised = [m for m in marks if m.deducted]
        spared = f"; {len(marks) - len(penalised)} more late within the grace period, an extension or excused" if (
            len(marks) > len(penalised)) else ""
        print(f"late: {count(len(penalised), 'notebook')} penalised, {sum(m.deducted for m in penalised):.2f} points "
              f"deducted{spared} (course.toml; the raw scores are kept beside them in the gradebook)")
    for result in outcome.errored:
        failed = ", ".join(nb.name for nb in result.notebooks if nb.status is Status.ERROR)
        print(f"error: the grader failed on {result.student} ({failed}); its traceback is in "
              f"{args.out / result.student / 'grader-error.txt'}", file=sys.stderr)
    if outcome.errored:
        print(f"error: {count(len(outcome.errored), 'student')} {'has' if len(outcome.errored) == 1 else 'have'} status error: "
              f"{', '.join(r.student for r in outcome.errored)}", file=sys.stderr)
    return 1 if outcome.errored else 0


def _late_inputs(args: argparse.Namespace, layout: Layout, course: Course) -> LateInputs | None:
    """The late policy's inputs (course.toml's policy, the roster's submission times, the extensions), or None
    without a policy; checked before any grading (exit 2)."""
    from .course.settings import load_settings, read_extensions
    from .model.late import LateInputs
    from .reports.roster import ROSTER_FILE, read_roster

    roster_path = args.roster
    if roster_path is None:  # beside the student folders (or the student folder) graded
        here = args.submissions if args.submissions.is_dir() else args.submissions.parent
        found = [p / ROSTER_FILE for p in (here, here.parent) if (p / ROSTER_FILE).is_file()]
        roster_path = found[0] if found else None
    elif not roster_path.is_file():
        raise UsageError(f"--roster {roster_path} does not exist (it is the roster.csv `kinegrade collect` wrote)")
    settings = load_settings(layout.course_settings, course.names)
    if settings.late is None:
        return None
    roster = read_roster(roster_path)
    extensions = read_extensions(settings.extensions, course.names)
    if settings.late.deadlines and not any(roster.submitted(s) for s in roster.students):
        print(f"warning: {layout.course_settings.name} sets deadlines, but no roster gives submission times "
              f"(--roster, or roster.csv in the submissions folder from `kinegrade collect`): no late penalty "
              f"applied", file=sys.stderr)
    return LateInputs(settings.late, roster.times(), extensions)


def _check(args: argparse.Namespace, layout: Layout) -> int:
    from dataclasses import replace

    from .grade import grade_notebook
    from .model.results import points
    from .reports.check import CHECK_FEEDBACK, check_feedback, check_lines, summary_markdown
    from .reports.document import plain

    course = _course(args, layout)
    chosen = []
    for path in args.notebooks:
        if not path.is_file():
            raise UsageError(f"{path}: no such file" if not path.exists() else f"{path} is not a file")
        name = course_name(path.name, course.names)
        if name is None:
            raise UsageError(f"{path} is not a course notebook; did you mean {closest_notebook(path.name, course.names)}? "
                             f"(the course notebooks: {', '.join(n + '.ipynb' for n in course.names)})")
        chosen.append((path, name))
    if not layout.data.is_dir():  # a student's copy: the data folder sits beside the notebooks
        layout = replace(layout, data_dir=args.notebooks[0].resolve().parent / "data")
    _student_data(layout, [name for _, name in chosen])
    feedback = args.feedback or args.notebooks[0].parent / CHECK_FEEDBACK
    _output_file(feedback, "--feedback")
    ctx = _context(args, layout, own_code=True, course=course, public_only=True, pictures=False)
    checked = []
    earned = possible = 0.0
    failing = cut = False
    for path, name in chosen:
        folder = _single_notebook_folder(path, name)
        result = grade_notebook(ctx, "student", folder, name)
        print()
        if name != path.stem:
            print(plain(f"{path.name} is checked as {name}.ipynb (the grader looks for that name)"))
        lines, was_cut = check_lines(str(path), result)
        print("\n".join(lines))
        cut = cut or was_cut
        checked.append(result)
        earned, possible = earned + float(points(result.score)), possible + result.max_score
        failing = failing or result.status != Status.GRADED or any(not c.passed for f in result.functions for c in f.cases)
    _write_text(feedback, check_feedback(checked, ctx.options.sandbox.kind, __version__))
    print(f"\n{points(earned)} / {points(possible)} points on the public cases (hidden cases are graded later)")
    print(plain(f"values shown with … are whole in {feedback}" if cut else f"feedback: {feedback}"))
    if args.summary:
        with args.summary.open("a", encoding="utf-8") as f:
            f.write(summary_markdown(checked, points(earned), points(possible)))
    return 1 if args.strict and failing else 0


def _student_data(layout: Layout, notebooks: list[str]) -> None:
    """A student's copy needs the assignments' data/ beside the notebooks (robot trees, clips, the public
    cases' expected outputs); without it, say what to copy (exit 2), never an instructor's command."""
    from .judge.oracle import PUBLIC_EXPECTED, StoredOracle

    copy = "copy the data/ folder of the assignments next to your notebooks"
    if not layout.data.is_dir():
        raise UsageError(f"there is no data/ folder beside your notebooks ({layout.data}): {copy}")
    for name in notebooks:
        if layout.solution(name).exists():
            continue  # the kit's own checkout: the masters are the reference
        try:
            StoredOracle.load(layout.data / PUBLIC_EXPECTED, name)
        except SolutionError:
            raise UsageError(f"{layout.data / PUBLIC_EXPECTED} is missing or holds no public cases of {name}: "
                             f"{copy} (all of it, as released)") from None


def _single_notebook_folder(path: Path, name: str) -> Path:
    """The folder to grade ``path`` in: its own, unless another file there has the course name itself."""
    folder = path.resolve().parent
    exact = folder / f"{name}.ipynb"
    if exact.exists() and exact.resolve() != path.resolve():
        raise UsageError(f"{path} and {exact} are both there; check {exact.name}, or rename one of them")
    return folder


def _release(args: argparse.Namespace, layout: Layout) -> int:
    from .release import build_release, stale_files, write_release
    from .student_kit import KIT_FOLDER, PackageSource, build_wheel, kit_files, wheel_name

    source = PackageSource.parse(args.package_url)
    course = _course(args, layout)
    files = build_release(layout, course)
    kit = layout.assignments / KIT_FOLDER
    if args.check:
        built = kit / wheel_name()
        files.update(kit_files(layout.assignments, source, course.names, built if built.is_file() else None))
        stale = stale_files(files)
        for path in stale:
            print(f"stale: {path.relative_to(layout.root)}", file=sys.stderr)
        if stale:
            print("run `make release` (kinegrade release) and commit the result", file=sys.stderr)
            return 1
        print(f"{count(len(files), 'generated file')} {'is' if len(files) == 1 else 'are'} current")
        return 0
    wheel = build_wheel(layout, kit)
    files.update(kit_files(layout.assignments, source, course.names, wheel))
    written = write_release(files)
    for path in written:
        print(f"wrote {path.relative_to(layout.root)}")
    kept = len(files) - len(written)
    print(f"{count(kept, 'file')} {'was' if kept == 1 else 'were'} already current")
    print(f"built {wheel.relative_to(layout.root)}, the checker students install (the package alone: no "
          f"solutions/, no examples)")
    if source.url:
        print(f"publish {wheel.name} at {source.url}: check.yml and {KIT_FOLDER}/requirements.txt install it from "
              f"there, pinned by its SHA-256 (a wheel built again needs publishing again)")
    return 0


def _collect(args: argparse.Namespace, layout: Layout) -> int:
    from .integrations.lms import collect

    if not args.archive.is_file():
        raise UsageError(f"{args.archive} does not exist; give the zip the LMS exported")
    _output_folder(args.out)
    placed, unplaced = collect(args.archive, args.out, _course(args, layout).names)
    students = sorted({p.student for p in placed})
    print(f"placed {count(len(placed), 'notebook')} of {count(len(students), 'student')} in {args.out}/ "
          f"(names in roster.csv)")
    for item in unplaced:
        print(f"not placed: {item.source}: {item.reason}", file=sys.stderr)
    return 0


def _write_text(path: Path | None, text: str) -> None:
    """Write ``text`` to ``path`` (its folders made), or to standard output."""
    if path is None:
        sys.stdout.write(text)
        return
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
    except OSError as exc:
        raise UsageError(f"cannot write {path}: {exc.strerror}") from exc


def _export(args: argparse.Namespace, layout: Layout) -> int:
    from .course.settings import load_settings
    from .integrations.lms import (
        canvas_csv,
        columns_of,
        jsonl,
        match_roster,
        matching_report,
        moodle_csv,
        per_function_csv,
    )
    from .model.results import notebook_names
    from .reports.gradebook import gradebook_csv
    from .reports.roster import read_roster
    from .reports.store import read_results

    _output_file(args.out)
    if args.roster is not None and not args.roster.is_file():
        raise UsageError(f"--roster {args.roster} does not exist (it is the roster.csv `kinegrade collect` wrote)")
    lms = args.format in ("canvas", "moodle")
    if args.per_function and lms:
        raise UsageError("--per-function is for --format csv or jsonl: an LMS gets one column per notebook, "
                         "its assignment")
    if (args.column or args.strict) and not lms:
        raise UsageError(f"--{'column' if args.column else 'strict'} is for --format canvas or moodle")
    results = read_results(args.results)
    if not lms:
        text = (jsonl(results, per_function=args.per_function) if args.format == "jsonl" else
                per_function_csv(results) if args.per_function else gradebook_csv(results))
        _write_text(args.out, text)
        return 0
    names = notebook_names(results)
    mapping = dict(load_settings(layout.course_settings, _course(args, layout).names).columns)
    for given in args.column:
        notebook, sep, column = given.partition("=")
        if not sep or notebook not in names or not column.strip():
            raise UsageError(f"--column {given!r}: expected NOTEBOOK=NAME with NOTEBOOK one of {', '.join(names)}")
        mapping[notebook] = column.strip()
    columns = columns_of(names, mapping)
    roster = read_roster(args.roster)
    matching = match_roster(results, roster)
    problems = matching_report(matching, f"{args.format} export")
    for line in problems:
        print(line, file=sys.stderr)
    if args.strict and problems:
        raise UsageError("--strict: nothing written (every graded student must match the roster, and the roster "
                         "every graded student)")
    write = canvas_csv if args.format == "canvas" else moodle_csv
    _write_text(args.out, write(results, columns, matching, roster.names()))
    if args.out is not None:
        report = args.out.with_name(args.out.name + ".report.txt")
        _write_text(report, "\n".join(problems or [f"{args.format} export: every graded student matched the roster"])
                    + "\n")
        print(f"wrote {args.out} ({count(len(matching.ids), 'student')}, columns: {', '.join(columns.values())}) "
              f"and {report}", file=sys.stderr)
    return 0


def _gradescope_zip(args: argparse.Namespace, layout: Layout) -> int:
    from .integrations.gradescope import SETTINGS_FILE, AutograderSettings, build_zip

    _output_file(args.out)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    secret = None if args.no_secret else os.environ.get("KINEGRADE_SECRET")
    settings = AutograderSettings(args.sandbox, args.jobs, args.hidden_feedback)
    members = build_zip(layout, _course(args, layout), args.out, secret, settings)
    shown = ", ".join(f"{k} {v}" for k, v in (("sandbox", settings.sandbox), ("jobs", settings.jobs),
                                              ("hidden feedback", settings.hidden_feedback or "each rubric's")))
    print(f"wrote {args.out} ({count(len(members), 'file')}{', with the course secret' if secret else ', no secret'}; "
          f"{SETTINGS_FILE}: {shown}). Upload it as the assignment's autograder; keep it away from students.")
    if not secret:
        print("warning: no KINEGRADE_SECRET: hidden cases will be predictable from the kit's source", file=sys.stderr)
    if settings.sandbox == "none":
        print("warning: --sandbox none: student code will run unsandboxed on Gradescope, where it can read the "
              "masters and the secret in /autograder/source. See docs/threat-model.md.", file=sys.stderr)
    return 0


def _gradescope_run(args: argparse.Namespace, layout: Layout) -> int:
    from .batch import grade_batch, one_student
    from .integrations.gradescope import (
        NOT_STARTED,
        SETTINGS_FILE,
        AutograderSettings,
        attempt_id,
        publish,
        student_id,
        write_not_started,
    )
    from .scratch import scratch_folder

    submission = args.autograder / "submission"
    if not submission.is_dir():
        raise UsageError(f"{submission} does not exist: is --autograder Gradescope's /autograder tree?")
    settings = AutograderSettings.read(layout.root / SETTINGS_FILE)
    args.sandbox = args.sandbox or settings.sandbox  # the zip's choice, never $KINEGRADE_SANDBOX
    try:
        ctx = _context(args, layout, attempt=attempt_id(args.autograder), hidden_feedback=settings.hidden_feedback)
    except SandboxUnavailableError as exc:
        results = write_not_started(args.autograder, str(exc))
        # the reason's first sentence: the fixes the rest suggests (sysctl, AppArmor) are a host's, not a container's
        print(f"kinegrade gradescope-run: error: nothing was graded: the sandbox ({args.sandbox}) could not start "
              f"in this container: {str(exc).split('. ')[0]}. The student was told \"{NOT_STARTED}\" (score 0, in "
              f"{results}). Gradescope's container must allow bubblewrap's namespaces; see docs/integrations.md",
              file=sys.stderr)
        return 1
    # the upload is one student's folder, graded as `grade` grades one (its notebooks may be nested)
    sub = one_student(submission, student_id(args.autograder))
    with scratch_folder() as out:
        outcome = grade_batch(ctx, [sub], out, jobs=args.jobs or settings.jobs, force=True)
        results = publish(out / sub.student / "result.json", args.autograder)
    print(f"wrote {results} (sandbox: {ctx.options.sandbox.kind})")
    if outcome.errored:
        print("error: the grader failed on this submission; results.json says so (status error)", file=sys.stderr)
    return 1 if outcome.errored else 0


def _merge(args: argparse.Namespace, layout: Layout) -> int:
    from .batch import merge
    from .reports.gradebook import summary_table

    _output_folder(args.out)
    for source in args.sources:
        if not source.is_dir():
            raise UsageError(f"{source} is not a folder of grading results")
    results = merge(args.sources, args.out, allow_partial=args.allow_partial)
    print(summary_table(results))
    print(f"\n{count(len(results), 'student')} from {count(len(args.sources), 'folder')} merged into {args.out}/")
    return 0


def _report(args: argparse.Namespace, layout: Layout) -> int:
    from .reports.class_report import write_class_report
    from .reports.gradebook import check_same_rubrics
    from .reports.store import Writer, read_results

    results = read_results(args.out)
    check_same_rubrics(results)
    writer = Writer(args.out)
    write_class_report(writer, results)
    writer.close()
    print(f"wrote {args.out / 'class_report.html'} and class_report.md ({count(len(results), 'student')})")
    return 0


def _audit(args: argparse.Namespace, layout: Layout) -> int:
    from .audit import audit, audit_markdown, audit_table, public_blocks, public_markdown, public_table, write_public_blocks
    from .engine.sandbox import Sandbox
    from .grade import DEFAULT_SEED, GradingContext, GradingOptions

    _output_file(args.out)
    if args.docs and args.seed:
        raise UsageError("--docs writes the shipped table, made with the public default seed: leave out --seed")
    seed = DEFAULT_SEED if args.docs else args.seed or os.environ.get("KINEGRADE_SECRET") or DEFAULT_SEED
    ctx = GradingContext(_course(args, layout), GradingOptions(layout, Sandbox.detect("none"), seed=seed))
    known = {f.name for r in ctx.rubrics.values() for f in r.functions}
    unknown = sorted(set(args.function) - known)
    if unknown:
        raise UsageError(f"--function {', '.join(unknown)}: not a graded function; graded: {', '.join(sorted(known))}")
    if args.docs and not (args.public_only and not args.function and not args.sample):
        raise UsageError("--docs writes the public-share table of every function: give --public-only, "
                         "without --function or --sample")
    for docs in args.docs:  # before the audit's minutes, not after
        if not docs.is_file():
            raise UsageError(f"--docs {docs}: no such file")
        try:
            public_blocks(docs.read_text(encoding="utf-8"))
        except UsageError as e:
            raise UsageError(f"--docs {docs}: {e}") from None
    results = audit(ctx, only=args.function, sample=args.sample)
    if not args.public_only:
        print(audit_table(results))
        _write_text(args.out, audit_markdown(results))
    else:
        print(public_table(results))
        _write_text(args.out, audit_markdown(results) + "\n## What the public cases alone kill\n\n"
                    + public_markdown(results) + "\n")
        for docs in args.docs:
            _write_text(docs, write_public_blocks(docs.read_text(encoding="utf-8"), results))
            print(f"\nrewrote the public-share blocks in {docs}")
    print(f"\nwrote {args.out}")
    return 0


def _similarity(args: argparse.Namespace, layout: Layout) -> int:
    from .batch import discover
    from .similarity.compare import Graded, compare_class
    from .similarity.report import write_report

    _output_folder(args.out)
    if args.against is not None and not args.against.is_dir():
        raise UsageError(f"--against {args.against} is not a folder (give a folder of .py or .ipynb files)")
    course = _course(args, layout)
    graded = [Graded(n.name, tuple(f.name for f in n.rubric.functions), layout.assignment(n.name))
              for n in course.notebooks]
    for g in graded:
        if not g.skeleton.is_file():
            raise UsageError(f"{g.skeleton} does not exist: the released skeleton, whose code is left out of "
                             f"the comparison; run `kinegrade release`")
    submissions = discover(args.submissions, course.names, exclude=(args.out,))
    findings = compare_class(submissions, graded, Settings(threshold=args.threshold, common=args.common),
                             against=args.against)
    csv_path, html_path = write_report(findings, args.out)
    students = sum(not m.b.public for m in findings.matches)
    print(f"{count(students, 'pair')} of students and {count(len(findings.matches) - students, 'match', 'matches')} with public "
          f"solutions at a score of {args.threshold:g} or more; wrote {csv_path} and {html_path} (evidence to read, "
          f"not a verdict)")
    if findings.notes:
        print(f"{count(len(findings.notes), 'note')} on what was skipped (unreadable notebooks, cells that do not "
              f"parse, functions not found): listed at the end of {html_path}", file=sys.stderr)
    return 0


def _kernel_env(args: argparse.Namespace, layout: Layout) -> int:
    from .engine.kernel_env import create_kernel_env, default_location, find_kernel_env, pinned_versions

    if args.check:
        env = find_kernel_env()
        print(f"the kernel environment at {env.prefix} matches this environment's versions")
        return 0
    print(f"making the kernel environment at {default_location()} (pip, about a minute) ...", file=sys.stderr)
    env = create_kernel_env()
    versions = pinned_versions()
    shown = ", ".join(f"{name} {versions[name]}" for name in ("numpy", "matplotlib", "ipykernel") if name in versions)
    print(f"made the kernel environment at {env.prefix} ({shown}; {len(env.modules)} top-level modules)")
    return 0


def _export_robot(args: argparse.Namespace, layout: Layout) -> int:
    from .kinematics.robots import RobotLibrary, known_robots
    from .release import export_robot

    _output_file(args.out)
    known = known_robots()
    if args.name not in known:
        raise UsageError(f"unknown robot {args.name!r}; known robots: {', '.join(known)}")
    _write_text(args.out, export_robot(args.name, RobotLibrary()))
    return 0


def _require_grading_stack(command: str) -> None:
    from .kinematics.robots import GRADE_EXTRA, missing_grading_stack

    missing = missing_grading_stack()
    if missing:
        raise UsageError(f"this command needs the grading extra ({', '.join(missing)} {'is' if len(missing) == 1 else 'are'} "
                         f"not installed): {GRADE_EXTRA}. Students need only `kinegrade check`.")


def main(argv: list[str] | None = None, *, runner: NotebookRunner | None = None) -> int:
    """The command line. ``runner`` (a test seam, like ``grade_batch``'s ``worker_setup``) replaces the
    kernel that runs each notebook (:mod:`grader.engine.runner`); the ``kinegrade`` command never does."""
    parser = _parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version, or a usage error argparse printed
        return int(exc.code or 0)
    args.runner = runner
    if args.command is None:
        parser.print_help(sys.stderr)
        return 2
    commands = {"grade": _grade, "check": _check, "release": _release, "report": _report, "merge": _merge,
                "collect": _collect, "export": _export, "gradescope-zip": _gradescope_zip,
                "gradescope-run": _gradescope_run, "export-robot": _export_robot, "audit": _audit,
                "kernel-env": _kernel_env, "similarity": _similarity}
    try:
        if args.root is not None and not Path(args.root).is_dir():
            raise UsageError(f"--root {args.root} is not a folder")
        layout = Layout.discover(args.root)
        if args.command in _NEEDS_GRADING_STACK:
            _require_grading_stack(args.command)
        with _sigterm_as_interrupt():
            return commands[args.command](args, layout)
    except UsageError as exc:
        print(f"kinegrade {args.command}: {exc}", file=sys.stderr)
        return 2
    except KinegradeError as exc:
        print(f"kinegrade {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt as exc:
        execute = sys.modules.get("grader.engine.execute")
        if execute is not None:  # a second interrupt may have cut a kernel's shutdown short
            execute.kill_live_kernels()
        if argv is None:  # the process's own command line: every process under it is the grader's
            _kill_descendants()
        how = "terminated (SIGTERM)" if isinstance(exc, Terminated) else "interrupted"
        kept = (": every result already written is complete and is kept; run the same command again to grade "
                "the rest and write the gradebook") if args.command in ("grade", "gradescope-run") else ""
        print(f"kinegrade {args.command}: {how}{kept}", file=sys.stderr)
        return 143 if isinstance(exc, Terminated) else 130


#: multiprocessing's own helpers, children of the grader: they end by themselves once it has gone, and killing the
#: resource tracker before the grader's shared memory is released makes a new one, which reports each release
#: as a traceback.
_MULTIPROCESSING_HELPERS = ("multiprocessing.resource_tracker", "multiprocessing.forkserver")


def _kill_descendants() -> None:
    """SIGKILL every process under this one but multiprocessing's helpers: a stopped ``kinegrade`` leaves none
    (workers, kernels, sandboxes), whatever the stop cut short (a kernel is noted as live once its start
    returns: one whose start the stop interrupted is in no list)."""
    import psutil

    from .engine.cpu import kill_all, process_tree

    own = psutil.Process()
    helpers = set()
    for child in own.children():
        with contextlib.suppress(psutil.Error):
            if any(name in " ".join(child.cmdline()) for name in _MULTIPROCESSING_HELPERS):
                helpers.add(child.pid)
    kill_all([p for p in process_tree(own)[1:] if p.pid not in helpers])


@contextlib.contextmanager
def _sigterm_as_interrupt() -> Iterator[None]:
    """SIGTERM raises :class:`Terminated` (a KeyboardInterrupt): the process stops as on Ctrl-C, shutting
    its kernels down and ending its workers, instead of dying where it stands. Main thread only (where
    Python runs signal handlers)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def terminated(_signum: int, _frame: object) -> NoReturn:
        raise Terminated()

    previous = signal.signal(signal.SIGTERM, terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)
