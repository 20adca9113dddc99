"""`kinegrade similarity`: on a class written by hand (tests/similarity_class.py) the copies are flagged and
the honest pairs are not; what copying changes does not change a score; the skeleton's code, short
functions and bad input are left out with a note, never a traceback."""
from __future__ import annotations

import ast
import builtins
import csv
import io
import itertools
import json
import keyword
import os
import re
import subprocess
import sys
import textwrap
import tokenize
from html.parser import HTMLParser
from pathlib import Path

import nbformat
import pytest
import similarity_class as sc
from helpers import scaled
from hypothesis import given
from hypothesis import strategies as st

from grader.cli import main
from grader.similarity.compare import Skeleton, code_of, match
from grader.similarity.fingerprints import Source, parse_document, unit_of, winnow
from grader.similarity.report import CSV_HEADER, VERDICT
from grader.similarity.settings import DEFAULT_THRESHOLD, Settings

SETTINGS = Settings()
NO_SKELETON = Skeleton(frozenset(), {})
GRADED = frozenset(sc.NOTEBOOK_OF)


@pytest.fixture(scope="module")
def built(tmp_path_factory, layout):
    """The class, its public solutions, and `kinegrade similarity` run on them."""
    root = tmp_path_factory.mktemp("similarity")
    submissions, public = sc.write_class(root, layout)
    out = root / "report"
    assert main(["--root", str(layout.root), "similarity", str(submissions), "--against", str(public),
                 "--out", str(out)]) == 0
    return submissions, public, out


def rows(out: Path) -> list[dict[str, str]]:
    with (out / "similarity.csv").open(newline="", encoding="utf-8") as f:
        reader = csv.reader(f)
        assert tuple(next(reader)) == CSV_HEADER
        return [dict(zip(CSV_HEADER, row)) for row in reader]


def flagged(out: Path) -> set[tuple[frozenset[str], str]]:
    return {(frozenset((r["student_a"], r["student_b"])), r["function"]) for r in rows(out)}


EXPECTED = ({(frozenset(pair), function) for pair, functions in sc.COPIES.items() for function in functions}
            | {(frozenset((student, f"public:{file}")), function)
               for student, taken in sc.PUBLIC_COPIES.items() for function, file in taken.items()})


def test_every_copy_is_flagged(built):
    missing = EXPECTED - flagged(built[2])
    assert not missing, f"copies not flagged: {missing}"


def test_no_honest_pair_is_flagged(built):
    extra = flagged(built[2]) - EXPECTED
    assert not extra, f"flagged, but written independently: {extra}"


def _all_scores(built, course, layout):
    """Every compared pair's score (a threshold of almost 0), honest pairs apart from copies."""
    from grader.batch import discover
    from grader.similarity.compare import Graded, compare_class

    submissions, public, _ = built
    graded = [Graded(n.name, tuple(f.name for f in n.rubric.functions), layout.assignment(n.name))
              for n in course.notebooks]
    findings = compare_class(discover(submissions, course.names), graded, Settings(threshold=1e-9), against=public)
    honest, copies = [], []
    for m in findings.matches:
        key = (frozenset((m.a.owner, f"public:{m.b.owner}" if m.b.public else m.b.owner)), m.a.function)
        (copies if key in EXPECTED else honest).append(m.score)
    return honest, copies


@pytest.mark.slow  # seconds of computing: make test-fast leaves it out
def test_the_default_threshold_sits_in_the_gap_between_honest_pairs_and_copies(built, course, layout):
    honest, copies = _all_scores(built, course, layout)
    assert len(honest) > 30, "honest students share some passages: their scores must be measured, not absent"
    assert max(honest) <= DEFAULT_THRESHOLD - 0.15, sorted(honest)[-5:]
    assert min(copies) >= DEFAULT_THRESHOLD + 0.15, sorted(copies)[:5]


def test_a_public_match_names_the_file_and_its_function(built):
    found = {(r["student_a"], r["student_b"], r["function"]): r["matched_lines"] for r in rows(built[2])}
    py = found["mia", "public:rotations_solution.py", "matrix_to_axis_angle"]
    assert "(rotation_to_axis_angle): rotations_solution.py lines" in py
    notebook = found["mia", "public:lab_solution.ipynb", "quat_to_matrix"]
    assert "(quaternion_to_rotation): lab_solution.ipynb, code cell 2 lines" in notebook


def _cell_lines(folder: Path, notebook: str, cell: int) -> list[str]:
    nb = nbformat.read(folder / f"{notebook}.ipynb", as_version=4)
    return [c for c in nb.cells if c.cell_type == "code"][cell - 1].source.splitlines()


def _body_lines(lines: list[str], function: str) -> set[int]:
    """Lines of ``function``'s body after its docstring, as ast (not the code under test) sees them."""
    node = next(n for n in ast.parse("\n".join(lines)).body if isinstance(n, ast.FunctionDef) and n.name == function)
    start = node.body[1].lineno if ast.get_docstring(node) else node.body[0].lineno
    return set(range(start, node.end_lineno + 1))


def _numbers(spans: str) -> set[int]:
    found = set()
    for part in spans.split(", "):
        first, _, last = part.partition("-")
        found.update(range(int(first), int(last or first) + 1))
    return found


def test_matched_lines_are_the_copied_functions_code(built):
    submissions = built[0]
    for row in rows(built[2]):
        if row["student_b"].startswith("public:"):
            continue
        for side in row["matched_lines"].split(" | "):
            student, _, where = side.partition(": ")
            for part in where.split("; "):
                cell, numbers = re.fullmatch(r"code cell (\d+) lines? ([\d, -]+)", part).groups()
                lines = _cell_lines(submissions / student, row["notebook"], int(cell))
                allowed = _body_lines(lines, row["function"])
                assert _numbers(numbers) <= allowed, (row, part)


class _Page(HTMLParser):
    """The parts of similarity.html a reader sees: text, pair headings, and per side the marked lines."""

    def __init__(self) -> None:
        super().__init__()
        self.text: list[str] = []
        self.headings: list[str] = []
        self.sides: list[list[tuple[str, bool]]] = []
        self.tags: list[str] = []
        self.items: list[str] = []
        self.marked = self.in_pre = self.in_h2 = self.in_li = False
        self.scripts = 0

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        self.scripts += tag == "script"
        if tag == "pre":
            self.in_pre = True
            self.sides.append([])
        elif tag == "mark":
            self.marked = True
        elif tag == "h2":
            self.in_h2 = True
            self.headings.append("")
        elif tag == "li":
            self.in_li = True
            self.items.append("")

    def handle_endtag(self, tag):
        if tag == "pre":
            self.in_pre = False
        elif tag == "mark":
            self.marked = False
        elif tag == "h2":
            self.in_h2 = False
        elif tag == "li":
            self.in_li = False

    def handle_data(self, data):
        self.text.append(data)
        if self.in_h2:
            self.headings[-1] += data
        if self.in_li:
            self.items[-1] += data
        if self.in_pre:
            self.sides[-1] += [(line, self.marked) for line in data.splitlines() if line.strip()]


def page(out: Path) -> _Page:
    parsed = _Page()
    parsed.feed((out / "similarity.html").read_text(encoding="utf-8"))
    return parsed


def page_text(out: Path) -> str:
    return "".join(page(out).text)


def listed(out: Path, function: str, notebook: str = "01_rotations") -> list[set[str]]:
    """The students each list item of the page names for ``function``."""
    start = f"{function} ({notebook}): "
    return [set(item[len(start):].split(", ")) for item in page(out).items if item.startswith(start)]


def test_the_page_says_evidence_not_verdict_before_any_pair(built):
    text = page_text(built[2])
    assert VERDICT in text and "evidence to read, not a verdict" in VERDICT
    assert text.index(VERDICT) < text.index("1. ")


def test_the_page_shows_each_pair_side_by_side_by_score_with_marks(built):
    parsed, found = page(built[2]), rows(built[2])
    pairs = [h for h in parsed.headings if re.match(r"\d+\. ", h)]
    assert len(pairs) == len(found) > 0
    scores = [float(r["score"]) for r in found]
    assert scores == sorted(scores, reverse=True)
    for heading, row in zip(pairs, found):
        assert heading.split(" ", 2)[1] == row["function"] and row["student_a"] in heading
    assert len(parsed.sides) == 2 * len(found)
    for side in parsed.sides:
        assert any(marked for _, marked in side), "a side of a pair shows no matched line"


def test_short_functions_are_not_flagged_and_the_page_says_why(built):
    assert not {f for _, f in flagged(built[2])} & {"rot_x", "rot_y", "rot_z", "skew"}
    assert "Short functions are alike by necessity" in page_text(built[2])
    # too short: everyone who wrote it; only the skeleton's code: the two who did not
    assert listed(built[2], "rot_x") == [set(sc.HONEST) | {"kim"}, {"lou", "mia"}]


def test_the_skeletons_own_code_is_never_marked(built):
    """Provided helpers (``_check_order``) sit in every unit that calls them, and are never matched; nor are
    the docstrings the skeleton gives."""
    shown = [(line[6:].strip(), marked) for side in page(built[2]).sides for line, marked in side]  # after the number
    assert any(code.startswith("def _check_order(order):") for code, _ in shown), "the provided helper is shown"
    for code, marked in shown:
        if code.startswith(("def _check_order", "if (not isinstance(order", 'raise ValueError(f"order')):
            assert not marked, code
        assert not (marked and code.startswith('"""')), f"a docstring is marked: {code}"


def test_functions_left_as_released_are_listed_not_compared(built):
    assert not any(f == "matrix_to_euler" for _, f in flagged(built[2]))
    assert "Only the skeleton's code" in page_text(built[2])
    assert listed(built[2], "matrix_to_euler") == [set(sc.HONEST) | {"kim", "lou", "mia"}]


# --- properties of the score -----------------------------------------------------------------------

PREAMBLE = "import numpy as np\nimport math\n"


def unit_code(text: str, function: str, skeleton: Skeleton = NO_SKELETON, owner: str = "x"):
    document = parse_document([Source("cell", PREAMBLE + textwrap.dedent(text))])
    return code_of(owner, "nb", function, document, GRADED, skeleton, SETTINGS)


def local_names(text: str) -> set[str]:
    """Parameters and assigned names of every function in ``text``, and its own functions' names, by ast:
    what a copier renames (never a keyword argument's name, which belongs to the function called)."""
    tree = ast.parse(textwrap.dedent(text))
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.arg):
            names.add(node.arg)
        elif isinstance(node, ast.Name) and not isinstance(node.ctx, ast.Load):
            names.add(node.id)
        elif isinstance(node, ast.FunctionDef) and node.name not in GRADED:
            names.add(node.name)
    keywords = {k.arg for node in ast.walk(tree) if isinstance(node, ast.Call) for k in node.keywords}
    return names - keywords


def renamed(text: str, mapping: dict[str, str]) -> str:
    """``text`` with names replaced by the tokenizer (an attribute after a dot is left alone)."""
    out, previous = [], None
    for token in tokenize.generate_tokens(io.StringIO(textwrap.dedent(text)).readline):
        if token.type == tokenize.NAME and token.string in mapping and previous != ".":
            token = token._replace(string=mapping[token.string])
        out.append(token)
        previous = token.string
    return tokenize.untokenize(out)


def top_level_blocks(text: str) -> list[str]:
    tree = ast.parse(textwrap.dedent(text))
    lines = textwrap.dedent(text).splitlines()
    return ["\n".join(lines[n.lineno - 1:n.end_lineno]) for n in tree.body]


VARIANT_CASES = [(function, i) for function, variants in sc.VARIANTS.items() for i in range(len(variants))]
FRESH = st.text("abcdefghijklmnopqrstuvwxyz_", min_size=2, max_size=8).filter(
    lambda s: not keyword.iskeyword(s) and not s.startswith("__"))


@pytest.mark.slow  # seconds of computing: make test-fast leaves it out
@scaled(60)
@given(case=st.sampled_from(VARIANT_CASES), data=st.data())
def test_renaming_every_name_and_reordering_functions_keeps_the_score_near_1(case, data):
    function, index = case
    original = sc.VARIANTS[function][index]
    names = sorted(local_names(original))
    # builtins by their module: in an imported module __builtins__ is a dict, whose dir() is dict's methods
    taken = {*names, *dir(builtins), "np", "math", "reduce", *GRADED}
    fresh = data.draw(st.lists(FRESH.filter(lambda s: s not in taken), min_size=len(names), max_size=len(names),
                               unique=True))
    copy = renamed(original, dict(zip(names, fresh)))
    blocks = [*top_level_blocks(copy), sc.ROT["rot_x"].strip(), sc.ROT["rot_y"].strip()]  # with other functions
    copy = "\n\n\n".join(data.draw(st.permutations(blocks)))
    a, b = unit_code(original, function), unit_code(copy, function)
    assert match(a, b, SETTINGS.k).score >= 0.98


UNRELATED = [("euler_to_matrix", "quat_mul"), ("matrix_to_axis_angle", "quat_mul"),
             ("euler_to_matrix", "matrix_to_axis_angle"), ("axis_angle_to_matrix", "quat_mul")]


@pytest.mark.slow  # seconds of computing: make test-fast leaves it out
@pytest.mark.parametrize("first,second", UNRELATED)
def test_unrelated_functions_score_low(first, second):
    for x, y in itertools.product(sc.VARIANTS[first], sc.VARIANTS[second]):
        a, b = unit_code(x, first), unit_code(y.replace(f"def {second}(", f"def {first}("), first)
        assert match(a, b, SETTINGS.k).score < 0.3, (x, y)


INDEPENDENT = ["a = np.cos(theta) * 2.0", "b = np.sin(phi) + 1.5", "c = np.linalg.norm(v) ** 2",
               "d = np.outer(v, v) - np.eye(3)", "e = math.atan2(phi, theta) / 3.0", "f = np.cross(v, [1.0, 0.0, 0.0])"]


@scaled(30)
@given(order=st.permutations(range(len(INDEPENDENT))))
def test_independent_statements_in_any_order_score_1(order):
    def function(statements: list[str]) -> str:
        body = "\n".join(f"    {s}" for s in statements)
        return f"def euler_to_matrix(theta, phi, v):\n{body}\n    return a * d + b * c + e * f\n"

    a = unit_code(function(INDEPENDENT), "euler_to_matrix")
    b = unit_code(function([INDEPENDENT[i] for i in order]), "euler_to_matrix")
    assert a.unit.tokens == b.unit.tokens
    assert match(a, b, SETTINGS.k).score == 1.0


def test_dependent_statements_keep_their_order():
    """Moving a line past one it depends on changes what the code does: that is not normalised away."""
    a = unit_code("def f(x):\n    y = x + 1\n    y = y * 2\n    return y\n", "f")
    b = unit_code("def f(x):\n    y = x * 2\n    y = y + 1\n    return y\n", "f")
    assert a.unit.tokens != b.unit.tokens


@pytest.mark.slow  # seconds of computing: make test-fast leaves it out
@scaled(200)
@given(a=st.lists(st.integers(0, 6), max_size=40), b=st.lists(st.integers(0, 6), max_size=40),
       shared=st.lists(st.integers(0, 6), min_size=SETTINGS.window, max_size=3 * SETTINGS.window))
def test_winnowing_keeps_a_fingerprint_of_every_shared_run_of_a_window(a, b, shared):
    first, second = a + shared + b, b + shared + a
    kept_first = {h for h, _ in winnow(first, SETTINGS.window)}
    kept_second = {h for h, _ in winnow(second, SETTINGS.window)}
    assert kept_first & kept_second & set(shared)
    for h, position in winnow(first, SETTINGS.window):
        assert first[position] == h


@scaled(150)
@given(text=st.text(max_size=300) | st.sampled_from(["%matplotlib inline\ndef f(x):\n    return x\n", "def f(:\n",
                                                     "def f(x):\n" + "    " + "(" * 300 + "x" + ")" * 300 + "\n",
                                                     "\x00", "def f(x):\n    return '\ud800'\n", "!ls\n%%time\n"]))
def test_any_cell_text_is_parsed_or_noted(text):
    document = parse_document([Source("code cell 1", text)])
    assert len(document.notes) <= 1
    for name in document.functions:
        try:
            unit = unit_of(document, name, kept=frozenset())
        except RecursionError:
            continue
        assert unit is not None and len(unit.tokens) == len(unit.origins)


def test_a_provided_helper_in_both_units_is_not_counted(layout):
    """matrix_to_euler of two students who wrote it differently, both calling the provided
    ``_first_angle_at_lock``: with the skeleton left out they are apart; counted, the helper makes them alike."""
    from grader.similarity.compare import Graded, read_skeleton

    skeleton_cell = next(c.source for c in sc.skeletons(layout)["01_rotations"].cells
                         if "def _first_angle_at_lock" in c.source)
    helper = "\n".join(top_level_blocks(skeleton_cell)[:1])
    one = helper + """

def matrix_to_euler(R, order):
    if abs(R[0, 2]) > 0.9999999:
        return np.array([_first_angle_at_lock(R, 0, 1, np.pi / 2), np.pi / 2, 0.0])
    return np.array([np.arctan2(-R[1, 2], R[2, 2]), np.arcsin(R[0, 2]), np.arctan2(-R[0, 1], R[0, 0])])
"""
    two = helper + """

def matrix_to_euler(R, order):
    beta = math.asin(max(-1.0, min(1.0, R[0][2])))
    if math.cos(beta) < 1e-7:
        alpha = _first_angle_at_lock(R, 0, 1, beta)
        gamma = 0.0
    else:
        alpha, gamma = math.atan2(-R[1][2], R[2][2]), math.atan2(-R[0][1], R[0][0])
    return np.array([alpha, beta, gamma])
"""
    skeleton = read_skeleton(Graded("01_rotations", tuple(sorted(GRADED)), layout.assignment("01_rotations")), SETTINGS.k)
    apart = match(unit_code(one, "matrix_to_euler", skeleton), unit_code(two, "matrix_to_euler", skeleton), SETTINGS.k)
    counted = match(unit_code(one, "matrix_to_euler"), unit_code(two, "matrix_to_euler"), SETTINGS.k)
    assert apart.score < 0.15 < counted.score
    assert all(line > 6 for _, line in apart.lines_a | apart.lines_b), "a line of the provided helper is marked"


# --- bad input, the example class, determinism ------------------------------------------------------

def _student(folder: Path, layout, code: dict[str, str]) -> None:
    sc.write_student(folder, layout, code)


def test_bad_notebooks_are_skipped_with_a_note_and_the_rest_compared(tmp_path, layout, capsys):
    submissions = tmp_path / "class"
    _student(submissions / "cem", layout, sc.honest_code(2))
    _student(submissions / "kim", layout, sc.kim_code())
    (submissions / "not_json").mkdir()
    (submissions / "not_json" / "01_rotations.ipynb").write_text("{ this is not JSON")
    broken = sc.student_notebooks(layout, sc.honest_code(4))
    cells = [c for c in broken["01_rotations"].cells if c.cell_type == "code"]
    cells[0].source = "import numpy as np\ndef oops(:\n"  # the import cell does not parse
    target = next(c for c in cells if "def euler_to_matrix" in c.source)
    target.source = target.source.replace("def euler_to_matrix(", "def euler_to_matrix_renamed(")
    deep = next(c for c in cells if "def axis_angle_to_matrix" in c.source)
    deep.source += "\n\ndef matrix_to_axis_angle(R):\n    return " + " + ".join(["R"] * 1000) + "\n"
    cells[-1].source = "x = " + " + ".join(["1"] * 5000)  # more than Python's parser takes
    (submissions / "eli").mkdir()
    for name, nb in broken.items():
        nbformat.write(nb, submissions / "eli" / f"{name}.ipynb")
    lone = json.loads((submissions / "cem" / "02_quaternions.ipynb").read_text())  # a lone surrogate, as JSON allows
    cell = next(c for c in lone["cells"] if "def quat_mul" in "".join(c["source"]))
    cell["source"] = "".join(cell["source"]).replace("np.hstack(", "'\ud800' and np.hstack(")
    (submissions / "eli" / "02_quaternions.ipynb").write_text(json.dumps(lone))
    (submissions / "linked").symlink_to(submissions / "cem")
    out = tmp_path / "out"
    assert main(["similarity", str(submissions), "--out", str(out)]) == 0
    captured = capsys.readouterr()
    assert "Traceback" not in captured.out + captured.err
    text = page_text(out)
    for note in ("not_json: 01_rotations.ipynb is not valid JSON", "eli: 01_rotations: code cell 1 does not parse",
                 "eli: 01_rotations: euler_to_matrix is not defined", "matrix_to_axis_angle nests too deeply",
                 f"eli: 01_rotations: code cell {len(cells)} nests too deeply to be read",
                 "eli: 02_quaternions: code cell 4 holds text that is not valid Unicode",
                 "linked: the folder is a symbolic link"):
        assert note in text, note
    assert (frozenset(("cem", "kim")), "euler_to_matrix") in flagged(out)


BAD = [(["{class}", "--threshold", "0"], "--threshold: must be more than 0 and at most 1"),
       (["{class}", "--threshold", "1.5"], "--threshold: must be more than 0 and at most 1"),
       (["{class}", "--threshold", "high"], "--threshold: expected a number between 0 and 1"),
       (["{root}/missing"], "does not exist"),
       (["{class}", "--against", "{root}/file.txt"], "--against"),
       (["{class}", "--against", "{root}/missing"], "--against"),
       (["{class}", "--out", "{root}/file.txt"], "is a file")]


@pytest.mark.parametrize("argv,says", BAD, ids=[" ".join(a) for a, _ in BAD])
def test_bad_arguments_get_one_line_and_exit_2(argv, says, tmp_path, layout, capsys):
    (tmp_path / "file.txt").write_text("not a folder")
    _student(tmp_path / "class" / "ann", layout, sc.honest_code(0))
    argv = [a.format(root=tmp_path, **{"class": tmp_path / "class"}) for a in argv]
    assert main(["similarity", *argv]) == 2
    err = capsys.readouterr().err
    assert says in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "similarity").exists()


@pytest.mark.slow  # seconds of computing: make test-fast leaves it out
def test_the_example_class(tmp_path, layout, capsys):
    out = tmp_path / "out"
    assert main(["similarity", str(layout.examples), "--out", str(out)]) == 0
    assert "Traceback" not in capsys.readouterr().err
    found = rows(out)
    assert found and all("ben_untouched" not in (r["student_a"], r["student_b"]) for r in found)
    text = page_text(out)
    assert "dan_invalid: 01_rotations.ipynb is not valid JSON" in text
    assert {"ben_untouched"} in listed(out, "rot_x")  # only the skeleton's code


@pytest.mark.slow
def test_the_report_is_the_same_in_every_process(built, tmp_path, layout):
    """Fingerprints use BLAKE2b, not Python's hash() (salted per process): the same class gives the same
    report under any PYTHONHASHSEED."""
    submissions, public, out = built
    for seed in ("1", "2"):
        again = tmp_path / seed
        done = subprocess.run([sys.executable, "-m", "grader", "similarity", str(submissions), "--against", str(public),
                               "--out", str(again)], env={**os.environ, "PYTHONHASHSEED": seed},
                              capture_output=True, text=True, cwd=layout.root)
        assert done.returncode == 0, done.stderr
        assert (again / "similarity.csv").read_bytes() == (out / "similarity.csv").read_bytes()
        assert (again / "similarity.html").read_bytes() == (out / "similarity.html").read_bytes()


#: hal's euler_to_matrix with markup in its docstring, a comment and a string: shown as text, never run.
HOSTILE = sc.EULER[7].replace("    _check_order(order)\n", """    \"\"\"</pre><script>document.title = 'owned'</script>\"\"\"
    _check_order(order)  # </pre><img src=x onerror="document.title='owned'">
    label = "</pre></div><script>document.title = 'owned'</script><pre>"
""")


@pytest.mark.slow
def test_students_code_on_the_page_is_text_in_a_browser(tmp_path, layout):
    from test_feedback_page import browse, chromium

    browser = chromium()
    assert "<script>" in HOSTILE and "<img" in HOSTILE
    submissions = tmp_path / "class"
    for name in ("<b>x</b>", "zed"):
        _student(submissions / name, layout, {"euler_to_matrix": HOSTILE})
    out = tmp_path / "out"
    assert main(["similarity", str(submissions), "--out", str(out)]) == 0
    assert len(rows(out)) == 1
    parsed = page(out)
    assert parsed.scripts == 0 and "img" not in parsed.tags and "b" not in parsed.tags
    dom = browse(browser, out / "similarity.html", tmp_path, "--dump-dom")
    assert dom.returncode == 0, dom.stderr[-2000:]
    assert "<title>Similarity report</title>" in dom.stdout and "owned" not in dom.stdout.split("<body>")[0]
    assert "<script>" not in dom.stdout and "<img" not in dom.stdout
    assert "&lt;script&gt;document.title = 'owned'&lt;/script&gt;" in dom.stdout  # shown, as text


@pytest.mark.slow  # seconds of computing: make test-fast leaves it out
def test_a_passage_most_of_a_big_class_wrote_alike_counts_only_against_public_solutions(tmp_path, layout):
    submissions, public, out = tmp_path / "class", tmp_path / "public", tmp_path / "out"
    for n in range(12):  # more than --common (10) students with the same euler_to_matrix
        _student(submissions / f"s{n:02d}", layout, {"euler_to_matrix": sc.EULER[7]})
    public.mkdir()
    (public / "euler.py").write_text("import numpy as np\n" + sc.EULER[7], encoding="utf-8")
    assert main(["similarity", str(submissions), "--out", str(out), "--against", str(public)]) == 0
    found = rows(out)
    assert {r["student_b"] for r in found} == {"public:euler.py"} and len(found) == 12
    assert main(["similarity", str(submissions), "--out", str(out), "--common", "12"]) == 0
    assert len(rows(out)) == 12 * 11 // 2


def _imports(path: Path, module: str) -> set[str]:
    """The grader modules ``path`` (module ``module``) imports, relative imports resolved."""
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = package.rsplit(".", node.level - 1)[0] if node.level else ""
            found.add(".".join(p for p in (base, node.module) if p))
    return {name for name in found if name.startswith("grader")}


def test_only_the_command_line_imports_similarity_and_it_imports_only_layers_below():
    root = Path(__file__).resolve().parent.parent / "grader"
    below = {"grader.layout", "grader.errors", "grader.notebooks", "grader.reports.document"}
    for path in root.rglob("*.py"):
        parts = path.relative_to(root.parent).with_suffix("").parts
        module = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        inside = module.startswith("grader.similarity")
        for name in _imports(path, module):
            if name.startswith("grader.similarity") and not inside:
                assert module == "grader.cli", f"{module} imports {name}"
            if inside and not name.startswith("grader.similarity"):
                assert name in below, f"{module} imports {name}"


@pytest.mark.slow
def test_it_needs_only_the_light_install(tmp_path, layout):
    """Run where the grading extra cannot be imported (as in a student's light install)."""
    blocker = textwrap.dedent(f"""
        import sys
        class Blocked:
            def find_spec(self, name, path=None, target=None):
                if name.partition(".")[0] in ("pinocchio", "example_robot_data", "example_robot_data_loaders", "scipy"):
                    raise ImportError(f"{{name}} is not installed here")
        sys.meta_path.insert(0, Blocked())
        from grader.cli import main
        sys.exit(main(["similarity", {str(layout.examples)!r}, "--out", {str(tmp_path / "out")!r}]))
    """)
    done = subprocess.run([sys.executable, "-c", blocker], capture_output=True, text=True, cwd=layout.root)
    assert done.returncode == 0, done.stderr
    assert rows(tmp_path / "out")
