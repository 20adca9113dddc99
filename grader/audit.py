"""``kinegrade audit``: how strong are the hidden cases? Mutation testing of the masters.

Each graded function of each master notebook is mutated, with the private helpers (``_name``) it
calls (``judge.mutants``: one small mistake per mutant). A mutant is judged exactly as a student
would be, with the grader's comparison on the public and hidden cases of one student (in this
process: masters and their mutants are trusted): *killed* when any case fails. A survivor is judged
again on a dense independent test (many random inputs of every kind, and the edge families if the cases did not hold them,
expected values from scipy's ``Rotation``, Pinocchio and other formulas: each course module's ``independent``):
if it passes that too it is counted *equivalent* (it computes the right thing), otherwise it is a
*gap* in the hidden cases. The mutation score of a function is killed / (killed + gaps).

A killed mutant is also marked *public* when a public case kills it, i.e. when the student's
``kinegrade check`` would catch the same mistake: the public share of a function (``--public-only``) is
the share of its killed mutants that the public cases alone kill.
"""
from __future__ import annotations

import ast
import hashlib
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path
from typing import Any

import nbformat
import numpy as np

from .course.cases import generate_cases
from .course.protocol import CaseContext
from .course.registry import CourseModule
from .engine.harness import call_in_process
from .errors import UsageError
from .grade import GradingContext
from .judge.compare import judge
from .judge.mutants import Mutant, function_def, mutants_of
from .judge.references import trusted_namespace
from .model.cases import Case
from .model.values import Missing
from .notebooks import code_cells, read_notebook
from .rubric import FunctionRubric

__all__ = ["Verdict", "MutantOutcome", "FunctionAudit", "audit", "audit_table", "audit_markdown", "public_table",
           "public_markdown", "public_summary_markdown", "public_blocks", "write_public_blocks", "replace_block",
           "CLASSIC_OPERATORS", "PUBLIC_TARGET", "PUBLIC_BEGIN", "PUBLIC_END", "SUMMARY_BEGIN", "SUMMARY_END",
           "DENSE_SEEDS", "DENSE_RANDOM", "audit_sources", "source_digest", "record", "from_record",
           "score_markdown", "SCORE_BEGIN", "SCORE_END"]

#: The dense test: this many random cases from each of these generator seeds (a course module's ``dense`` may say
#: fewer), with the edge families where the audited cases did not hold them (``--public-only``).
DENSE_SEEDS = (101, 202, 303)
DENSE_RANDOM = 60
#: The mutation operators of the classic single mistakes (an operand swap, a transpose, a sign flip, a
#: reversed product): every one of them that any case kills must be killed by a public case.
CLASSIC_OPERATORS = ("swapped arguments", "swapped product", "transpose", "sign flip")
#: The least public share of every function: what the public cases alone kill of what all cases kill.
PUBLIC_TARGET = 0.9
#: The markers of the generated public-share table in a Markdown file (docs/audit.md).
PUBLIC_BEGIN = "<!-- public audit: begin (kinegrade audit --public-only --docs docs/audit.md writes it) -->"
PUBLIC_END = "<!-- public audit: end -->"
#: The markers of the generated mutation-score table (docs/audit.md).
SCORE_BEGIN = "<!-- mutation audit: begin (make audit-record writes it) -->"
SCORE_END = "<!-- mutation audit: end -->"
#: The markers of the generated per-notebook summary of that table (README.md).
SUMMARY_BEGIN = "<!-- public audit summary: begin (kinegrade audit --public-only --docs README.md writes it) -->"
SUMMARY_END = "<!-- public audit summary: end -->"


class Verdict(str, Enum):
    """What the audit made of one mutant."""

    KILLED = "killed"          # a public or hidden case fails
    EQUIVALENT = "equivalent"  # survives the cases and the dense independent test: it computes the right thing
    GAP = "gap"                # survives the cases but fails the dense test: the hidden cases miss it

    def __str__(self) -> str:
        return self.value


@dataclass(frozen=True)
class MutantOutcome:
    mutant: Mutant
    status: Verdict
    #: The case that killed it (a hidden case's label), or for a gap the dense case it fails.
    case: str = ""
    message: str = ""
    #: Killed by a public case: the student's check catches the mistake.
    public: bool = False

    @property
    def classic(self) -> bool:
        return self.mutant.operator in CLASSIC_OPERATORS


@dataclass(frozen=True)
class FunctionAudit:
    notebook: str
    function: str
    outcomes: tuple[MutantOutcome, ...] = field(default_factory=tuple)

    def count(self, status: Verdict) -> int:
        return sum(o.status == status for o in self.outcomes)

    @property
    def score(self) -> float:
        """Share of the non-equivalent mutants that the cases kill (1.0 when there are none)."""
        relevant = self.count(Verdict.KILLED) + self.count(Verdict.GAP)
        return self.count(Verdict.KILLED) / relevant if relevant else 1.0

    @property
    def gaps(self) -> list[MutantOutcome]:
        return [o for o in self.outcomes if o.status is Verdict.GAP]

    @property
    def killed(self) -> list[MutantOutcome]:
        return [o for o in self.outcomes if o.status is Verdict.KILLED]

    @property
    def public_share(self) -> float:
        """Share of the killed mutants that a public case kills (1.0 when none is killed)."""
        killed = self.killed
        return sum(o.public for o in killed) / len(killed) if killed else 1.0

    @property
    def hidden_only(self) -> list[MutantOutcome]:
        """Killed mutants that only hidden cases kill: mistakes the student's check lets through."""
        return [o for o in self.killed if not o.public]


def _sources(nb: nbformat.NotebookNode) -> dict[str, str]:
    """Cell source that defines each top-level function of a notebook."""
    found = {}
    for _, source in code_cells(nb):
        try:
            tree = ast.parse(source)
        except SyntaxError:
            continue
        for node in tree.body:
            if isinstance(node, ast.FunctionDef):
                found[node.name] = source
    return found


def _helpers(sources: dict[str, str], name: str) -> list[str]:
    """The notebook's private functions (``_name``) that ``name`` calls, directly or through each other:
    a master may split a graded function into steps, and their mistakes are the function's."""
    found: list[str] = []
    todo = [name]
    while todo:
        current = todo.pop()
        for node in ast.walk(function_def(sources[current], current)):
            if isinstance(node, ast.Name) and node.id.startswith("_") and node.id in sources and node.id != name \
                    and node.id not in found:
                found.append(node.id)
                todo.append(node.id)
    return sorted(found)


def _first_failure(function: Callable[..., Any], rubric: FunctionRubric, module: CourseModule, cases: list[Case],
                   expected: list[Any], budget: float) -> tuple[str, str] | None:
    """(label, message) of the first case ``function`` fails, or None. The cases are judged one at a time (a
    mutant is done at its first failing case) under ``budget`` CPU seconds for all of them together, as a
    grade's harness cell runs a function's public or its hidden cases under the rubric's ``timeout``: past it
    the cell fails, whatever the machine's load."""
    codec = module.codecs.get(rubric.name, "numbers")
    left = budget
    for case, exp in zip(cases, expected):
        started = time.process_time()
        got = call_in_process(function, [case], left, codec, cpu=True)[0] if left > 0 else None
        left -= time.process_time() - started
        if got is None or isinstance(got, Missing):
            return case.label, f"ran past the grade's {budget:g} s of CPU for these cases"
        verdict = judge(case, exp, got, rubric, module.comparators)
        if not verdict.passed:
            return case.label, verdict.message
    return None


def _killed(mutant: Mutant, function: Callable[..., Any], rubric: FunctionRubric, module: CourseModule,
            cases: list[Case], expected: list[Any]) -> MutantOutcome | None:
    """The outcome of a mutant that a case kills, the public cases tried first (a check runs only those), or None:
    the public and the hidden cases each get the rubric's CPU ``timeout``, as in a grade's two harness cells."""
    for public in (True, False):
        chosen = [(c, e) for c, e in zip(cases, expected) if c.public == public]
        failed = _first_failure(function, rubric, module, [c for c, _ in chosen], [e for _, e in chosen], rubric.timeout)
        if failed:
            return MutantOutcome(mutant, Verdict.KILLED, *failed, public=public)
    return None


def _dense(ctx: GradingContext, notebook: str, name: str) -> tuple[list[Case], list[Any]]:
    """The dense test of ``name``: its random cases from every dense seed, with the course module's independent
    answers."""
    module = ctx.course.module(notebook)
    answer = module.independent.get(name)
    if answer is None:
        raise UsageError(f"the course module {module.name} has no independent answer for {name}, which the dense test "
                         f"of its surviving mutants needs: give it one in its NOTEBOOK's independent")
    case_ctx = CaseContext(ctx.robots, ctx.options.layout.data)
    random = module.dense.get(name, DENSE_RANDOM)
    # the fixed rows (the edge families) are the same for every seed: once, and not at all when the audited cases
    # held them (a survivor has passed them)
    fixed = generate_cases(module.cases[name], 0, np.random.default_rng(DENSE_SEEDS[0]), case_ctx)
    cases = list(fixed) if ctx.options.public_only else []
    cases += [c for seed in DENSE_SEEDS
              for c in generate_cases(module.cases[name], random, np.random.default_rng(seed), case_ctx)[len(fixed):]]
    return cases, [answer(c, case_ctx) for c in cases]


def audit(ctx: GradingContext, *, student: str = "audit", only: Iterable[str] = (),
          sample: int = 0) -> list[FunctionAudit]:
    """Audit every graded function (or those named in ``only``) of the masters; ``sample`` > 0 keeps
    every k-th mutant of a function so that at most ``sample`` are judged (deterministic)."""
    wanted = set(only)
    results = []
    for notebook in ctx.notebooks:
        rubric = ctx.rubrics[notebook]
        nb = read_notebook(ctx.options.layout.solution(notebook))
        namespace = trusted_namespace(nb, notebook, f"kinegrade_audit_{notebook}")
        sources = _sources(nb)
        cases = ctx.cases(student, rubric)
        oracle = ctx.oracle(notebook)
        module = ctx.course.module(notebook)
        for frub in rubric.functions:
            if wanted and frub.name not in wanted:
                continue
            helpers = _helpers(sources, frub.name)
            mutants = [m for name in (frub.name, *helpers) for m in mutants_of(sources[name], name)]
            # the function and its helpers are defined again beside each mutant, so that calls reach it
            originals = "\n\n".join(ast.unparse(function_def(sources[name], name)) for name in (frub.name, *helpers))
            if sample and len(mutants) > sample:
                step = -(-len(mutants) // sample)
                mutants = mutants[::step]
            expected = oracle.expected(frub, cases[frub.name])
            dense: tuple[list[Case], list[Any]] | None = None
            outcomes = []
            for mutant in mutants:
                space = dict(namespace)
                exec(compile(originals, f"<{frub.name}>", "exec"), space)  # the trusted master's own code
                try:
                    exec(compile(mutant.source, f"<mutant {mutant.function} #{mutant.index}>", "exec"), space)
                except SyntaxError as exc:  # a mutant that does not compile cannot be submitted, nor checked
                    outcomes.append(MutantOutcome(mutant, Verdict.KILLED, "compile", str(exc), public=True))
                    continue
                killed = _killed(mutant, space[frub.name], frub, module, cases[frub.name], expected)
                if killed:
                    outcomes.append(killed)
                    continue
                dense = dense or _dense(ctx, notebook, frub.name)
                # each dense case alone under the CPU a grade gives a harness cell of cases
                gap = next(filter(None, (_first_failure(space[frub.name], frub, module, [c], [e], frub.timeout)
                                         for c, e in zip(*dense))), None)
                outcomes.append(MutantOutcome(mutant, Verdict.GAP, *gap) if gap else MutantOutcome(mutant, Verdict.EQUIVALENT))
            results.append(FunctionAudit(notebook, frub.name, tuple(outcomes)))
    return results


def _rows(results: list[FunctionAudit]) -> list[list[str]]:
    return [[r.notebook, r.function, str(len(r.outcomes)), str(r.count(Verdict.KILLED)), str(r.count(Verdict.EQUIVALENT)),
             str(r.count(Verdict.GAP)), f"{100 * r.score:.1f}%"] for r in results]


_HEADERS = ["notebook", "function", "mutants", "killed", "equivalent", "gaps", "score"]


def _totals(results: list[FunctionAudit]) -> str:
    killed = sum(r.count(Verdict.KILLED) for r in results)
    gaps = sum(r.count(Verdict.GAP) for r in results)
    total = sum(len(r.outcomes) for r in results)
    score = killed / (killed + gaps) if killed + gaps else 1.0
    worst = min(results, key=lambda r: r.score) if results else None
    text = (f"{total} mutants of {len(results)} functions: {killed} killed, "
            f"{sum(r.count(Verdict.EQUIVALENT) for r in results)} equivalent, {gaps} gaps; "
            f"mutation score {100 * score:.1f}%")
    return text + (f" (lowest: {worst.function} {100 * worst.score:.1f}%)" if worst else "")


def _within(result: FunctionAudit, outcome: MutantOutcome) -> str:
    return f" (in {outcome.mutant.function})" if outcome.mutant.function != result.function else ""


def audit_table(results: list[FunctionAudit]) -> str:
    """The per-function table for the terminal, with the totals and the surviving gaps."""
    rows = _rows(results)
    widths = [max(len(h), *(len(row[i]) for row in rows)) if rows else len(h) for i, h in enumerate(_HEADERS)]
    lines = ["  ".join(h.ljust(w) for h, w in zip(_HEADERS, widths)), "  ".join("-" * w for w in widths)]
    lines += ["  ".join(c.ljust(w) for c, w in zip(row, widths)) for row in rows]
    lines += ["", _totals(results)]
    for r in results:
        for o in r.gaps:
            lines.append(f"gap: {r.function}{_within(r, o)} line {o.mutant.line} ({o.mutant.operator}): {o.mutant.change}")
    return "\n".join(lines)


def _score_lines(results: list[FunctionAudit]) -> list[str]:
    return [_totals(results) + ".", "", "| " + " | ".join(_HEADERS) + " |", "|" + "---|" * 2 + "---:|" * 5,
            *("| " + " | ".join([row[0], f"`{row[1]}`", *row[2:]]) + " |" for row in _rows(results))]


def score_markdown(results: list[FunctionAudit]) -> str:
    """The mutation-score table in Markdown (docs/audit.md's), between the markers ``replace_block`` finds."""
    return "\n".join([SCORE_BEGIN, "", *_score_lines(results), "", SCORE_END])


def audit_markdown(results: list[FunctionAudit]) -> str:
    """audit.md: the table, the totals, and every surviving non-equivalent mutant with the dense case it fails."""
    out = ["# Mutation audit of the hidden cases", "", *_score_lines(results)]
    gaps = [(r, o) for r in results for o in r.gaps]
    out += ["", "## Surviving non-equivalent mutants (gaps in the cases)", ""]
    if not gaps:
        out.append("None: every mutant that the cases let through computes the right answer on the dense test.")
    for r, o in gaps:
        out.append(f"- `{r.function}`{_within(r, o)} line {o.mutant.line}, {o.mutant.operator}: `{o.mutant.change}`; "
                   f"fails the dense case {o.case!r}: {o.message}")
    out += ["", "## Equivalent mutants (right on the dense test too; for review)", ""]
    out += [f"- `{r.function}`{_within(r, o)} line {o.mutant.line}, {o.mutant.operator}: `{o.mutant.change}`"
            for r in results for o in r.outcomes if o.status is Verdict.EQUIVALENT]
    return "\n".join(out) + "\n"


# --- the public share: what a student's check catches of what the grade catches ---------------------

_PUBLIC_HEADERS = ["notebook", "function", "killed", "killed publicly", "public share", "classic", "classic publicly"]


def _public_rows(results: list[FunctionAudit]) -> list[list[str]]:
    rows = []
    for r in results:
        classic = [o for o in r.killed if o.classic]
        rows.append([r.notebook, r.function, str(len(r.killed)), str(len(r.killed) - len(r.hidden_only)),
                     f"{100 * r.public_share:.1f}%", str(len(classic)), str(sum(o.public for o in classic))])
    return rows


def _public_totals(results: list[FunctionAudit]) -> str:
    killed = sum(len(r.killed) for r in results)
    public = sum(len(r.killed) - len(r.hidden_only) for r in results)
    below = [r.function for r in results if r.public_share < PUBLIC_TARGET]
    classic = [o for r in results for o in r.hidden_only if o.classic]
    text = (f"The public cases alone kill {public} of the {killed} mutants that all cases kill "
            f"({100 * public / killed if killed else 100.0:.1f}%)")
    text += f"; below {100 * PUBLIC_TARGET:.0f}%: {', '.join(below)}" if below else \
        f"; every function at {100 * PUBLIC_TARGET:.0f}% or more"
    return text + (f"; {len(classic)} classic mistakes caught by hidden cases only" if classic else
                   "; every classic mistake (operand swap, transpose, sign flip, reversed product) caught publicly")


def public_table(results: list[FunctionAudit]) -> str:
    """The public-share table for the terminal, with the classic mistakes only hidden cases catch."""
    rows = _public_rows(results)
    widths = [max(len(h), *(len(row[i]) for row in rows)) if rows else len(h) for i, h in enumerate(_PUBLIC_HEADERS)]
    lines = ["  ".join(h.ljust(w) for h, w in zip(_PUBLIC_HEADERS, widths)), "  ".join("-" * w for w in widths)]
    lines += ["  ".join(c.ljust(w) for c, w in zip(row, widths)) for row in rows]
    lines += ["", _public_totals(results)]
    for r in results:
        for o in r.hidden_only:
            mark = "classic, " if o.classic else ""
            lines.append(f"hidden only: {r.function}{_within(r, o)} line {o.mutant.line} ({mark}{o.mutant.operator}): "
                         f"{o.mutant.change}; killed by {o.case!r}")
    return "\n".join(lines)


def public_markdown(results: list[FunctionAudit]) -> str:
    """The public-share table in Markdown, between the markers that ``replace_block`` finds."""
    out = [PUBLIC_BEGIN, "", _public_totals(results) + ".", "",
           "| " + " | ".join(_PUBLIC_HEADERS) + " |", "|" + "---|" * 2 + "---:|" * 5]
    out += ["| " + " | ".join([row[0], f"`{row[1]}`", *row[2:]]) + " |" for row in _public_rows(results)]
    return "\n".join([*out, "", PUBLIC_END])


def public_summary_markdown(results: list[FunctionAudit]) -> str:
    """The public-share table summed per notebook (the README's), between the summary markers."""
    out = [SUMMARY_BEGIN, "", "| notebook | functions | killed | killed publicly | public share | lowest function "
           "| classic mistakes caught publicly |", "|---|" + "---:|" * 4 + "---|---:|"]
    for notebook in dict.fromkeys(r.notebook for r in results):
        mine = [r for r in results if r.notebook == notebook]
        killed = sum(len(r.killed) for r in mine)
        public = sum(len(r.killed) - len(r.hidden_only) for r in mine)
        lowest = min(mine, key=lambda r: r.public_share)
        classic = [o for r in mine for o in r.killed if o.classic]
        out.append(f"| {notebook} | {len(mine)} | {killed} | {public} | {100 * public / killed if killed else 100.0:.1f}% "
                   f"| `{lowest.function}` {100 * lowest.public_share:.1f}% | {sum(o.public for o in classic)} of "
                   f"{len(classic)} |")
    return "\n".join([*out, "", SUMMARY_END])


def public_blocks(text: str) -> list[tuple[str, str, Callable[[list[FunctionAudit]], str]]]:
    """The generated public-share blocks ``text`` holds: the table (docs/audit.md), the per-notebook summary
    (README.md), as (begin, end, writer); a file with neither is a usage error."""
    blocks: tuple[tuple[str, str, Callable[[list[FunctionAudit]], str]], ...] = (
        (PUBLIC_BEGIN, PUBLIC_END, public_markdown), (SUMMARY_BEGIN, SUMMARY_END, public_summary_markdown))
    held = [(begin, end, make) for begin, end, make in blocks if begin in text and end in text]
    if not held:
        raise UsageError(f"the file has no generated table to replace: it needs the lines {PUBLIC_BEGIN!r} and "
                         f"{PUBLIC_END!r}, or {SUMMARY_BEGIN!r} and {SUMMARY_END!r}")
    return held


def write_public_blocks(text: str, results: list[FunctionAudit]) -> str:
    """``text`` with each generated public-share block it holds rewritten from ``results``."""
    for begin, end, make in public_blocks(text):
        text = replace_block(text, make(results), begin, end)
    return text


def replace_block(text: str, block: str, begin: str = PUBLIC_BEGIN, end: str = PUBLIC_END) -> str:
    """``text`` with the part from ``begin`` to ``end`` (both included) replaced by ``block``."""
    if begin not in text or end not in text:
        raise UsageError(f"the file has no generated table to replace: it needs the lines {begin!r} and {end!r}")
    start, stop = text.index(begin), text.index(end) + len(end)
    return text[:start] + block + text[stop:]


# --- a recorded audit: for a notebook whose audit takes too long to run with every test run -------------

#: The kit's files every audit's verdicts depend on, besides a notebook's master, rubric and course module.
_KIT_SOURCES = ("audit.py", "judge/mutants.py", "judge/compare.py", "course/cases.py", "engine/harness.py")


def audit_sources(ctx: GradingContext, notebook: str) -> list[Path]:
    """The files the audit of ``notebook`` is a function of: its master, its rubric, its course module and the
    course modules it imports (``from .x import``), and the kit's mutator, comparisons and audit."""
    module = ctx.course.module(notebook)
    kit = Path(__file__).parent
    imported = {kit / "course" / f"{node.module}.py" for node in ast.walk(ast.parse(module.path.read_text(encoding="utf-8")))
                if isinstance(node, ast.ImportFrom) and node.level == 1 and node.module}
    return [ctx.options.layout.solution(notebook), ctx.course.rubrics_dir / f"{notebook}.toml", module.path,
            *sorted(p for p in imported if p.is_file()), *(kit / name for name in _KIT_SOURCES)]


def source_digest(ctx: GradingContext, notebook: str) -> str:
    """sha256 of :func:`audit_sources` (names and contents): a recorded audit with another digest is stale."""
    digest = hashlib.sha256()
    for path in audit_sources(ctx, notebook):
        digest.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()


def record(ctx: GradingContext, results: list[FunctionAudit]) -> dict[str, Any]:
    """The JSON record of ``results`` (an audit with the default seed): per notebook the digest of its sources,
    per function every mutant's index, change and outcome."""
    notebooks: dict[str, Any] = {}
    for r in results:
        entry = notebooks.setdefault(r.notebook, {"digest": source_digest(ctx, r.notebook), "functions": {}})
        entry["functions"][r.function] = [{"mutant": o.mutant.index, "in": o.mutant.function, "change": o.mutant.change,
                                           "status": o.status.value, "case": o.case, "message": o.message,
                                           "public": o.public} for o in r.outcomes]
    return {"notebooks": notebooks}


def from_record(ctx: GradingContext, recorded: dict[str, Any], notebook: str) -> list[FunctionAudit]:
    """The audit of ``notebook`` as :func:`record` kept it, its mutants made again from the master (a record whose
    mutants are not the master's is stale: a :class:`UsageError`)."""
    sources = _sources(read_notebook(ctx.options.layout.solution(notebook)))
    results = []
    for function, outcomes in recorded["notebooks"][notebook]["functions"].items():
        made = {(m.function, m.index): m for name in (function, *_helpers(sources, function))
                for m in mutants_of(sources[name], name)}
        found = []
        for o in outcomes:
            mutant = made.get((o["in"], o["mutant"]))
            if mutant is None or mutant.change != o["change"]:
                raise UsageError(f"the recorded audit of {notebook} is stale: {function}'s mutant {o['in']} "
                                 f"#{o['mutant']} is not {o['change']!r} now")
            found.append(MutantOutcome(mutant, Verdict(o["status"]), o["case"], o["message"], o["public"]))
        results.append(FunctionAudit(notebook, function, tuple(found)))
    return results
