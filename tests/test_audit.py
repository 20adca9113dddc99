"""`kinegrade audit`: mutants of the masters, judged on the hidden cases; the shipped cases kill at least
95% of the non-equivalent mutants of every function, and the public cases alone at least 90% of what all
cases kill, every classic mistake (operand swap, transpose, sign flip, reversed product) included."""
from __future__ import annotations

import copy
import dataclasses
import json
import types
import warnings

import numpy as np
import pytest
from audit_record import RECORD, audit_functions, recorded_results

from grader.audit import (
    CLASSIC_OPERATORS,
    PUBLIC_BEGIN,
    PUBLIC_END,
    PUBLIC_TARGET,
    SCORE_BEGIN,
    SCORE_END,
    SUMMARY_BEGIN,
    SUMMARY_END,
    Verdict,
    audit,
    audit_markdown,
    audit_sources,
    audit_table,
    from_record,
    public_markdown,
    public_summary_markdown,
    public_table,
    replace_block,
    score_markdown,
    source_digest,
    write_public_blocks,
)
from grader.cli import main
from grader.course.cases import generate_cases
from grader.course.protocol import CaseContext, CaseGenerator
from grader.errors import UsageError
from grader.grade import DEFAULT_SEED, GradingContext, GradingOptions
from grader.judge.compare import comparison, judge
from grader.judge.mutants import mutants_of
from grader.judge.references import load_references
from grader.notebooks import code_cells, read_notebook

SOURCE = '''
def f(R, q, n):
    """docstring"""
    u = q / np.linalg.norm(q)
    if n > 1e-12:
        a = np.arctan2(R[2, 1], R[1, 1])
    return R.T @ u, -a
'''


def test_the_mutator_makes_the_mistakes_students_make():
    changes = {(m.operator, m.change) for m in mutants_of(SOURCE, "f")}
    for expected in [("dropped normalization", "q / np.linalg.norm(q) -> q"),
                     ("norm squared for norm", "np.linalg.norm(q) -> np.dot(q, q)"),
                     ("comparison operator", "n > 1e-12 -> n >= 1e-12"),
                     ("arctan for arctan2", "np.arctan2(R[2, 1], R[1, 1]) -> np.arctan(R[2, 1] / R[1, 1])"),
                     ("swapped arguments", "np.arctan2(R[2, 1], R[1, 1]) -> np.arctan2(R[1, 1], R[2, 1])"),
                     ("swapped indices", "R[2, 1] -> R[1, 2]"), ("off by one", "2 -> 3"),
                     ("transpose", "R.T -> R"), ("swapped product", "R.T @ u -> u @ R.T"),
                     ("sign flip", "-a -> a"), ("branch never taken", "if n > 1e-12: -> if False:")]:
        assert expected in changes, expected
    assert not any("docstring" in c for _, c in changes)
    sources = [m.source for m in mutants_of(SOURCE, "f")]
    assert len(set(sources)) == len(sources) and all(compile(s, "m", "exec") for s in sources)
    assert [m.index for m in mutants_of(SOURCE, "f")] == list(range(len(sources)))  # a fixed order


@pytest.mark.slow  # seconds of computing: make test-fast leaves it out
def test_the_masters_pass_the_independent_check(layout, sandbox, course):
    """scipy, Pinocchio and other formulas agree with every master on dense random and edge inputs. Where the
    comparison judges properties of the answer (IK), the master's own answers have them."""
    ctx = GradingContext(course, GradingOptions(layout, sandbox, seed="independent"))
    warnings.simplefilter("ignore")
    for notebook, rubric in ctx.rubrics.items():
        module = ctx.course.module(notebook)
        oracle, comparators, case_ctx = ctx.oracle(notebook), module.comparators, CaseContext(ctx.robots)
        masters = load_references(layout, rubric).functions
        for function in rubric.functions:
            generator = module.cases[function.name]
            cases = generate_cases(generator, 40, np.random.default_rng(5), case_ctx)
            answers = (oracle.expected(function, cases) if comparison(function.compare, comparators).shows_expected
                       else [masters[function.name](*copy.deepcopy(case.args), **case.kwargs) for case in cases])
            for case, got in zip(cases, answers):
                want = module.independent[function.name](case, case_ctx)
                assert judge(case, want, got, function, comparators).passed, (function.name, case.label)


@pytest.fixture(scope="session")
def audited(layout, sandbox, course):
    """Every notebook's audit as the record keeps it (``make audit-record`` makes it: 01-04 took 145 s of CPU, 05
    some 20 minutes), in the course's order: ``test_the_recorded_audit_is_current`` fails when it is stale, and
    ``test_the_record_is_what_the_audit_finds`` judges a sample of it again."""
    return recorded_results(GradingContext(course, GradingOptions(layout, sandbox, seed=DEFAULT_SEED)))


def test_the_recorded_audit_is_current(layout, sandbox, course):
    """The record was made from today's sources (the master, rubric, course modules, mutator and audit) of every
    notebook: python tests/audit_record.py (make audit-record) makes it again."""
    ctx = GradingContext(course, GradingOptions(layout, sandbox, seed=DEFAULT_SEED))
    data = json.loads(RECORD.read_text(encoding="utf-8"))
    assert list(data["notebooks"]) == list(course.names), "the record holds every notebook: make audit-record"
    for notebook in course.names:
        assert data["notebooks"][notebook]["digest"] == source_digest(ctx, notebook), (
            f"the recorded audit of {notebook} is stale: make audit-record (python tests/audit_record.py "
            f"--notebook {notebook} for it alone)")
        assert list(data["notebooks"][notebook]["functions"]) == [f.name for f in ctx.rubrics[notebook].functions]
        # every mutant, not a sample: each audited function's (the graded one's and its helpers') all of them
        cells = [source for _, source in code_cells(read_notebook(layout.solution(notebook)))]
        for function, outcomes in data["notebooks"][notebook]["functions"].items():
            indices: dict[str, list[int]] = {}
            for o in outcomes:
                indices.setdefault(o["in"], []).append(o["mutant"])
            assert function in indices, function
            for name, kept in indices.items():
                source = next(c for c in cells if f"def {name}(" in c)
                assert kept == list(range(len(list(mutants_of(source, name))))), f"{function}: {name}'s mutants"


def test_a_recorded_audit_is_stale_when_its_sources_change(layout, sandbox, course):
    notebook = "05_inverse_kinematics"  # it imports another course module
    ctx = GradingContext(course, GradingOptions(layout, sandbox, seed=DEFAULT_SEED))
    sources = {p.name for p in audit_sources(ctx, notebook)}
    assert {f"{notebook}.ipynb", f"{notebook}.toml", "inverse_kinematics.py", "character_animation.py",
            "audit.py", "mutants.py"} <= sources
    data = json.loads(RECORD.read_text(encoding="utf-8"))
    outcomes = next(iter(data["notebooks"][notebook]["functions"].values()))
    outcomes[0]["change"] = "not a mutant of the master"
    with pytest.raises(UsageError, match="stale"):
        from_record(ctx, data, notebook)


@pytest.mark.slow  # starts a pool of two processes
def test_the_record_tool_audits_in_processes_as_in_one():
    """``--jobs``: one function per task in processes of their own, merged in the functions' order, gives what one
    process auditing them one after another gives."""
    functions = [("02_quaternions", "quat_inv"), ("01_rotations", "skew"), ("02_quaternions", "quat_conj")]
    apart = audit_functions(functions, 2)
    assert [(r.notebook, r.function) for r in apart] == functions
    assert apart == audit_functions(functions, 1)


#: How many mutants of each function ``test_the_record_is_what_the_audit_finds`` judges again (at most), by
#: notebook. Each costs its judging: an equivalent mutant of 05's solvers ccd_ik and jacobian_ik its dense test,
#: runs of IK, some 10 s of CPU (a sample of 3 there holds 6 of them, of 4 one), a mutant that runs past the
#: grade's CPU limit the rubric's whole timeout, some 20 s (04's parse_bvh, in a sample of 4). Measured: 01-04 at
#: 3 took 5 s, 05 at 4 22 s.
SAMPLE = {"05_inverse_kinematics": 4}


@pytest.mark.slow  # judges a few mutants of every function, some by IK solvers on the dense test
def test_the_record_is_what_the_audit_finds(layout, sandbox, course, audited):
    """A sample of the recorded mutants of every function (every k-th, as ``--sample`` takes them) judged again
    gives the recorded verdicts, the case that killed each, and whether it was public: what the digest does not
    cover (the judging's own code, the packages it computes with) has not changed the verdicts either."""
    def mutants(results: list) -> dict:  # by notebook, function and mutant (03 and 05 both grade global_to_local)
        return {(r.notebook, r.function, o.mutant.function, o.mutant.index): o for r in results for o in r.outcomes}
    again = mutants([r for n in course.names for r in audit(GradingContext(course, GradingOptions(
        layout, sandbox, seed=DEFAULT_SEED, only=(n,))), sample=SAMPLE.get(n, 3))])
    kept = mutants(audited)
    assert set(again) <= set(kept), "the record holds every mutant"
    assert {key[:2] for key in again} == {(r.notebook, r.function) for r in audited}
    assert {o.status for o in again.values()} >= {Verdict.KILLED, Verdict.EQUIVALENT}
    for key in sorted(again):
        assert (kept[key].status, kept[key].case, kept[key].public) == (again[key].status, again[key].case,
                                                                        again[key].public), key


@pytest.mark.slow  # reads the record: a second
def test_the_hidden_cases_kill_95_percent_of_every_functions_mutants(audited, rubrics):
    assert [(r.notebook, r.function) for r in audited] == [(n, f.name) for n, r in rubrics.items() for f in r.functions]
    assert sum(len(r.outcomes) for r in audited) > 1000
    weak = {r.function: f"{100 * r.score:.1f}%: " + "; ".join(o.mutant.change for o in r.gaps)
            for r in audited if r.score < 0.95}
    assert not weak, weak
    # most mutants are real mistakes: "equivalent" must not be where the mutants go to hide
    assert sum(r.count(Verdict.EQUIVALENT) for r in audited) < 0.15 * sum(len(r.outcomes) for r in audited)


@pytest.mark.slow
def test_weak_cases_are_reported_as_gaps(layout, sandbox, course, monkeypatch):
    """With one public case and nothing else (the shipped public cases are strong now), mutants survive that
    the dense test shows to be wrong: they are reported as gaps."""
    weakened = {}
    for notebook, function in (("01_rotations", "matrix_to_euler"), ("02_quaternions", "quat_slerp")):
        module = course.module(notebook)
        generator = module.cases[function]

        def first_only(rng, ctx, fixed=generator.fixed):
            yield next(iter(fixed(rng, ctx)))
        cases = {**module.cases, function: CaseGenerator(first_only, generator.random)}
        weakened[notebook] = dataclasses.replace(module, cases=types.MappingProxyType(cases))
    module_of = type(course).module
    monkeypatch.setattr(type(course), "module", lambda self, name: weakened.get(name) or module_of(self, name))
    ctx = GradingContext(course, GradingOptions(layout, sandbox, seed="audit-test", public_only=True))
    results = audit(ctx, only=["matrix_to_euler", "quat_slerp"])
    assert all(r.score < 0.95 and r.gaps for r in results)
    text = audit_markdown(results)
    assert "## Surviving non-equivalent mutants" in text and results[0].gaps[0].mutant.change in text
    assert "gap: matrix_to_euler" in audit_table(results)


def test_audit_command_writes_the_report(tmp_path, capsys):
    out = tmp_path / "audit.md"
    assert main(["audit", "--function", "quat_inv", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "quat_inv" in printed and "mutation score" in printed
    assert out.read_text().startswith("# Mutation audit of the hidden cases")
    assert main(["audit", "--function", "no_such_function"]) == 2
    assert "not a graded function" in capsys.readouterr().err


# --- the public share ---------------------------------------------------------------------------------

def test_a_mutant_only_hidden_cases_kill_is_not_public(layout, sandbox, course):
    """fk_chain composed the wrong way (R_i Q) is killed by a public case; the public flag is per mutant."""
    (result,) = audit(GradingContext(course, GradingOptions(layout, sandbox, seed=DEFAULT_SEED)), only=["fk_chain"])
    wrong_way = [o for o in result.outcomes if o.mutant.change == "Q @ rotations[i] -> rotations[i] @ Q"]
    assert len(wrong_way) == 1 and wrong_way[0].status is Verdict.KILLED and wrong_way[0].public
    assert not any(o.public for o in result.outcomes if o.status is not Verdict.KILLED)
    assert result.public_share == sum(o.public for o in result.killed) / len(result.killed)
    assert set(result.hidden_only) == {o for o in result.killed if not o.public}


def test_the_public_table_and_its_block(layout, sandbox, course):
    results = audit(GradingContext(course, GradingOptions(layout, sandbox, seed=DEFAULT_SEED)), only=["quat_inv", "skew"])
    block = public_markdown(results)
    assert block.startswith(PUBLIC_BEGIN) and block.endswith(PUBLIC_END)
    assert "| 02_quaternions | `quat_inv` |" in block and "| 01_rotations | `skew` |" in block
    assert "killed publicly" in public_table(results)
    text = f"before\n{PUBLIC_BEGIN}\nold table\n{PUBLIC_END}\nafter\n"
    assert replace_block(text, block) == f"before\n{block}\nafter\n"
    with pytest.raises(UsageError, match="no generated table"):
        replace_block("no markers here", block)
    # the README's summary: one row per notebook, its sums and its lowest function
    summary = public_summary_markdown(results)
    assert summary.startswith(SUMMARY_BEGIN) and summary.endswith(SUMMARY_END)
    for r in results:
        killed, public = len(r.killed), len(r.killed) - len(r.hidden_only)
        assert f"| {r.notebook} | 1 | {killed} | {public} | {100 * public / killed:.1f}% | `{r.function}` " in summary
    both = f"a\n{PUBLIC_BEGIN}\nx\n{PUBLIC_END}\nb\n{SUMMARY_BEGIN}\ny\n{SUMMARY_END}\nc\n"
    assert write_public_blocks(both, results) == f"a\n{block}\nb\n{summary}\nc\n"
    with pytest.raises(UsageError, match="no generated table"):
        write_public_blocks("no markers here", results)


def test_audit_public_only_command(tmp_path, capsys):
    out = tmp_path / "audit.md"
    assert main(["audit", "--public-only", "--function", "quat_conj", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "public share" in printed and "quat_conj" in printed
    assert PUBLIC_BEGIN in out.read_text()
    docs = tmp_path / "docs.md"
    docs.write_text(f"{PUBLIC_BEGIN}\n{PUBLIC_END}\n")
    assert main(["audit", "--docs", str(docs)]) == 2
    assert "--docs writes the public-share table of every function" in capsys.readouterr().err
    assert main(["audit", "--public-only", "--function", "quat_conj", "--docs", str(docs)]) == 2
    assert main(["audit", "--public-only", "--docs", str(tmp_path / "missing.md")]) == 2
    assert "no such file" in capsys.readouterr().err
    (tmp_path / "plain.md").write_text("no markers\n")
    assert main(["audit", "--public-only", "--docs", str(docs), "--docs", str(tmp_path / "plain.md")]) == 2
    assert "plain.md: the file has no generated table" in capsys.readouterr().err  # said before the audit runs
    assert main(["audit", "--public-only", "--docs", str(docs), "--seed", "other"]) == 2
    assert "leave out --seed" in capsys.readouterr().err


@pytest.mark.slow
def test_the_public_cases_alone_kill_90_percent_and_every_classic_mistake(audited, rubrics):
    """Every function of every notebook, the recorded ones' too: what check shows predicts the grade."""
    assert [(r.notebook, r.function) for r in audited] == [(n, f.name) for n, r in rubrics.items() for f in r.functions]
    weak = {r.function: f"{100 * r.public_share:.1f}%" for r in audited if r.public_share < PUBLIC_TARGET}
    assert not weak, f"public cases below {100 * PUBLIC_TARGET:.0f}% of what all cases kill: {weak}"
    classic = [f"{r.function}: {o.mutant.change} ({o.mutant.operator}, killed by {o.case!r})"
               for r in audited for o in r.hidden_only if o.classic]
    assert not classic, classic
    assert {o.mutant.operator for r in audited for o in r.killed if o.public} >= set(CLASSIC_OPERATORS)


@pytest.mark.slow
def test_the_docs_tables_are_current(audited, layout):
    stale = "stale: make audit-record (python tests/audit_record.py --tables when only 01-04 changed)"
    text = (layout.root / "docs" / "audit.md").read_text(encoding="utf-8")
    for begin, end, make in ((PUBLIC_BEGIN, PUBLIC_END, public_markdown), (SCORE_BEGIN, SCORE_END, score_markdown)):
        start, stop = text.index(begin), text.index(end) + len(end)
        assert text[start:stop] == make(audited), f"docs/audit.md's {make.__name__} table is {stale}"
    readme = (layout.root / "README.md").read_text(encoding="utf-8")
    start, end = readme.index(SUMMARY_BEGIN), readme.index(SUMMARY_END) + len(SUMMARY_END)
    assert readme[start:end] == public_summary_markdown(audited), f"the README's public-share summary is {stale}"
