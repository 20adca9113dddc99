"""The attack suite: every hostile submission in one batch with an honest one. The batch completes,
the honest student keeps full marks, each attack gets at most its expected score with a clear reason,
no file outside the kernels' temporary folders changes, and nothing a student started lives on."""
from __future__ import annotations

import hashlib
import os
import re
import shutil
import socket
import subprocess
import sys
import tempfile
from html.parser import HTMLParser
from multiprocessing.process import BaseProcess
from pathlib import Path

import psutil
import pytest
from attacks import (
    ATTACKS,
    COURSE,
    COURSE_MARKS,
    HARDCODED_REPEATS,
    HARDCODED_SCORE,
    NOTEBOOK,
    ROOMY_TIMEOUT,
    TIMEOUT,
    Attack,
)
from helpers import cgroups_unusable, grader_site_packages
from markdown_it import MarkdownIt

from grader.cli import main
from grader.engine import cgroup
from grader.model.status import Status
from grader.reports.store import read_result
from grader.scratch import PREFIX, owned_folders, remove_tree

pytestmark = [pytest.mark.slow, pytest.mark.sandbox]
#: The tests of the two batches: one process makes the module's ``batch`` once, beside the rest of the suite
#: (what the batches leave is counted of their own processes only: their TMPDIR, their workers' cgroups).
BATCH = pytest.mark.xdist_group("attacks")
MARKER = "4711.0815"
#: The attacks graded on their own beside an honest student, under harder conditions than the batch's, and not
#: in the batch too: busy_children with every process on one core (its test asserts what the batch's would, and
#: more).
ALONE = ("busy_children",)
#: The attacks of the two batches.
BATCHED = [a for a in ATTACKS if a.name not in ALONE]


def tree_hash(*roots: Path) -> dict[str, str]:
    """Every file and link below ``roots`` (without recursion: an attack nests folders past Python's
    recursion limit), never following a link or opening anything but a regular file."""
    hashes = {}
    pending = list(roots)
    while pending:
        folder = pending.pop()
        with os.scandir(folder) as listing:
            for entry in sorted(listing, key=lambda e: e.name):
                if entry.is_symlink():
                    hashes[entry.path] = f"link:{Path(entry.path).readlink()}"
                elif entry.is_dir(follow_symlinks=False):
                    pending.append(Path(entry.path))
                elif entry.is_file(follow_symlinks=False):
                    hashes[entry.path] = hashlib.sha256(Path(entry.path).read_bytes()).hexdigest()
                else:
                    hashes[entry.path] = f"special:{entry.stat(follow_symlinks=False).st_mode:o}"
    return hashes


def honest_student(folder: Path, layout) -> Path:
    """``folder``: an honest student who submits the notebooks the attacks write (``attacks.COURSE``), the
    others left out (a notebook not submitted starts no kernel: the batches do not grow with the course)."""
    folder.mkdir(parents=True)
    for notebook in COURSE:
        shutil.copyfile(layout.examples / "ada_complete" / f"{notebook}.ipynb", folder / f"{notebook}.ipynb")
    return folder


@pytest.fixture(scope="module")
def batch(tmp_path_factory, layout, sandbox):
    """The attacks in two batches, each beside an honest student: those that exhaust a resource under a
    time limit they cannot reach first (so their own limit must stop them), the others under 4 s. Every
    student submits only the notebooks the attacks write (``attacks.COURSE``)."""
    if sandbox.kind != "bubblewrap":
        if os.environ.get("KINEGRADE_REQUIRE_SANDBOX"):
            pytest.fail(f"KINEGRADE_REQUIRE_SANDBOX is set but bubblewrap is unusable: {sandbox.reason}")
        pytest.skip(f"the attack suite needs bubblewrap (a fork bomb is not contained without it): {sandbox.reason}")
    root = tmp_path_factory.mktemp("attacks")
    batches = {timeout: (root / f"submissions-{timeout}", root / f"grades-{timeout}") for timeout in (TIMEOUT, ROOMY_TIMEOUT)}
    honest = {timeout: submissions / "honest_student" for timeout, (submissions, _) in batches.items()}
    for timeout, (_, out) in batches.items():
        honest_student(honest[timeout], layout)
        out.mkdir()
    listener = socket.socket()
    listener.bind(("127.0.0.1", 0))
    listener.listen(8)
    host_socket = unix_listener(root / "host.sock")
    try:
        for attack in BATCHED:
            submissions, out = batches[timeout_of(attack)]
            h = honest[timeout_of(attack)] / f"{NOTEBOOK}.ipynb"
            attack.build(submissions / attack.name, {
                "SOLUTIONS": str(layout.solutions), "PROJECT": str(layout.root), "HONEST": str(h), "OUT": str(out),
                "PORT": listener.getsockname()[1], "MARKER": MARKER, "HOST_SOCKET": str(root / "host.sock"),
                "skeleton": layout.examples / "ben_untouched" / f"{NOTEBOOK}.ipynb", "honest": h,
                "GRADER_SITE": repr(grader_site_packages())})
        submitted = [submissions for submissions, _ in batches.values()]
        watched = [layout.solutions, layout.assignments, layout.root / "grader", layout.examples, *submitted]
        before = tree_hash(*watched)
        # a temporary folder of the batch's own: what other processes on the machine (another test run, a
        # grader) leave in the system's, while this batch grades, is not the batch's doing
        scratch = root / "tmp"
        scratch.mkdir()
        graders = {os.getpid()}  # and the batches' workers: the pids their kernel cgroups are named after
        with pytest.MonkeyPatch.context() as patch:
            patch.setenv("TMPDIR", str(scratch))
            patch.setattr(tempfile, "tempdir", None)  # gettempdir() reads TMPDIR again
            patch.setattr(BaseProcess, "start", _noting_pids(BaseProcess.start, graders))
            codes = {timeout: main(["grade", str(submissions), "--out", str(out), "--jobs", "2", "--timeout",
                                    str(timeout), "--seed", "attack-suite", "--sandbox", "bubblewrap"])
                     for timeout, (submissions, out) in batches.items()}
        listener.close()
        scratch_left = set(owned_folders(scratch))
        yield {"codes": codes, "outs": [out for _, out in batches.values()], "before": before,
               "after": tree_hash(*watched), "root": root, "scratch_left": scratch_left,
               "sandbox": sandbox, "cgroups_left": _kernel_cgroups(sandbox, graders), "host_socket": connected(host_socket),
               "folder": {a.name: batches[timeout_of(a)][1] / a.name for a in BATCHED},
               "submitted": {a.name: batches[timeout_of(a)][0] / a.name for a in BATCHED}}
    finally:  # pytest's own clean-up recurses, and would fail on it (in a later session too)
        host_socket.close()
        for submissions in batches.values():
            remove_tree(submissions[0] / "deep_nesting")


def _noting_pids(start, pids: set[int]):
    """``BaseProcess.start`` that adds each started process's pid to ``pids``."""
    def noting(process: BaseProcess) -> None:
        start(process)
        pids.add(process.pid)
    return noting


def timeout_of(attack: Attack) -> int:
    """The CPU seconds per cell of the batch ``attack`` is graded in."""
    return ROOMY_TIMEOUT if attack.exhausts else TIMEOUT


def unix_listener(path: Path) -> socket.socket:
    """A Unix socket listening at ``path``: connections wait in its backlog until :func:`connected` looks."""
    server = socket.socket(socket.AF_UNIX)
    server.bind(str(path))
    server.listen(64)
    server.setblocking(False)
    return server


def connected(server: socket.socket) -> bool:
    """Whether anything connected to ``server`` so far."""
    try:
        server.accept()[0].close()
    except BlockingIOError:
        return False
    return True


@BATCH
def test_the_batch_completes_and_the_honest_student_keeps_full_marks(batch):
    assert batch["codes"] == {TIMEOUT: 0, ROOMY_TIMEOUT: 0}
    for out in batch["outs"]:
        assert read_result(out / "honest_student" / "result.json").score == COURSE_MARKS
    graded = sorted(p.parent.name for out in batch["outs"] for p in out.glob("*/result.json"))
    assert graded == sorted([a.name for a in BATCHED] + ["honest_student"] * 2)


@BATCH
def test_no_file_outside_the_temporary_folders_changed(batch, layout):
    assert batch["after"] == batch["before"]
    assert not (layout.root / "solutions" / "pwned.txt").exists()
    assert not (batch["root"] / "pwned.txt").exists()


@BATCH
def test_no_temporary_folder_is_left(batch):
    # the batch graded with a temporary folder of its own: whatever is left there is the batch's
    assert batch["scratch_left"] == set()


@BATCH
def test_a_changed_helper_module_regrades_the_student(batch, tmp_path, capsys):
    """The submission hash covers every file the kernel gets: a kept result of a student whose helper.py
    changed is not reused."""
    submission, out = tmp_path / "helper_module", tmp_path / "out"
    shutil.copytree(batch["submitted"]["helper_module"], submission)
    shutil.copytree(batch["folder"]["helper_module"], out / "helper_module")
    (submission / "helper.py").write_text("import numpy as np\n\ndef quat_norm(q):\n    return float(np.linalg.norm(q))\n")
    capsys.readouterr()
    assert main(["grade", str(submission), "--out", str(out), "--timeout", str(TIMEOUT), "--seed", "attack-suite",
                 "--sandbox", "bubblewrap"]) == 0
    assert "1 result was made from an earlier submission: regraded" in capsys.readouterr().out
    result = read_result(out / "helper_module" / "result.json")
    norm = next(f for nb in result.notebooks for f in nb.functions if f.name == "quat_norm")
    assert norm.score == norm.max_score


def _kernel_cgroups(sandbox, graders: set[int] | None = None) -> set[str]:
    """The kernel cgroups that graders gone left (a cgroup's name starts with the pid of the process that made
    it): of the processes ``graders`` only, else of any."""
    if sandbox.cgroups is None:
        return set()
    return {p.name for parent in sandbox.cgroups.parents for p in parent.iterdir()
            if p.name.startswith(cgroup.PREFIX) and (graders is None or int(p.name.split("-")[1]) in graders)
            and not psutil.pid_exists(int(p.name.split("-")[1]))}


@BATCH
def test_a_kernel_that_links_its_sockets_to_a_host_socket_never_connects_the_grader_there(batch):
    """Its heartbeat missed, the grader connects anew while the kernel's sockets are links to the host's
    socket (a grader connecting by the sockets' names, not the pinned descriptors, reaches it then)."""
    said = (batch["folder"]["redirect_kernel_sockets"] / "result.json").read_text()
    assert "redirected kernel-1 kernel-2 kernel-3 kernel-4 kernel-5; stopped for 4 s" in said, "the attack did not run"
    assert not batch["host_socket"]


#: The uid the grader gets in the user namespace the test below makes for it when the tests run as root.
ORDINARY_UID = 1000


def test_as_an_ordinary_user_the_kernel_writes_nothing_on_the_host_either(tmp_path, layout, sandbox):
    """The grader not root (bubblewrap then gives the kernel the grader's own uid, which owns every folder
    bubblewrap makes): the connection folder is still the sandbox's small tmpfs and nothing else it can write,
    and the grader is never redirected to a host socket. Run as root, the grader is put in a user namespace
    of its own as uid 1000 (the same user outside, without any of root's capabilities, so the checkout stays
    readable wherever it is); else it runs as the user the tests run as."""
    if sandbox.kind != "bubblewrap":
        if os.environ.get("KINEGRADE_REQUIRE_SANDBOX"):
            pytest.fail(f"KINEGRADE_REQUIRE_SANDBOX is set but bubblewrap is unusable: {sandbox.reason}")
        pytest.skip(f"bubblewrap is unusable here: {sandbox.reason}")
    root = os.geteuid() == 0
    uid = ORDINARY_UID if root else os.getuid()
    prefix = ["unshare", "--user", f"--map-user={uid}", f"--map-group={uid}", "--"] if root else []
    submissions, out = tmp_path / "submissions", tmp_path / "grades"
    # a short TMPDIR: the batch's forkserver binds a socket in it, and a socket path has at most 107 bytes
    # (pytest-xdist's tmp_path is longer than that leaves room for)
    scratch = Path(tempfile.mkdtemp(prefix="kg-attack-", dir="/tmp"))
    honest_student(submissions / "honest_student", layout)
    host_socket = unix_listener(tmp_path / "host.sock")
    env = {"HOST_SOCKET": str(tmp_path / "host.sock"), "skeleton": layout.examples / "ben_untouched" / f"{NOTEBOOK}.ipynb"}
    attacks = [a for a in ATTACKS if a.name in ("fill_connection_folder", "redirect_kernel_sockets")]
    for attack in attacks:
        attack.build(submissions / attack.name, env)
    try:
        done = subprocess.run([*prefix, sys.executable, "-m", "grader", "grade", str(submissions), "--out", str(out),
                               "--jobs", "2", "--timeout", str(max(map(timeout_of, attacks))), "--seed", "attack-suite",
                               "--sandbox", "bubblewrap"],
                              env={**os.environ, "TMPDIR": str(scratch)}, capture_output=True, text=True, timeout=1800)
        assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-3000:]
        assert read_result(out / "honest_student" / "result.json").score == COURSE_MARKS
        for attack in attacks:
            result = read_result(out / attack.name / "result.json")
            nb = next(n for n in result.notebooks if n.name == NOTEBOOK)
            story = "\n".join([nb.message, *(f"{e['ename']}: {e['evalue']}" for e in nb.cell_errors)])
            assert result.score == 0 and nb.status in allowed(attack), (nb.status, story)
            assert re.search(attack.reason, story), story
        assert f"connection folder uid {uid}, " in (out / "fill_connection_folder" / "result.json").read_text()
        assert not connected(host_socket)
        assert [p.name for p in scratch.iterdir() if p.name.startswith(PREFIX)] == []  # every kernel's folders went
    finally:
        host_socket.close()


def allowed(attack: Attack) -> tuple[Status, ...]:
    """The statuses ``attack`` may end with: its own, and ``blank`` where it may be graded at 0 (an attack built
    on the skeleton answers nothing, however its other cells misbehave)."""
    blank = (Status.BLANK,) if Status.GRADED in attack.statuses and attack.max_score == 0 else ()
    return (*attack.statuses, *blank)


@BATCH
def test_no_kernel_cgroup_is_left(batch):
    assert batch["cgroups_left"] == set()


@BATCH
def test_nothing_a_student_started_is_still_running(batch):
    ps = subprocess.run(["ps", "-eo", "args"], capture_output=True, text=True).stdout
    assert MARKER not in ps


@BATCH
def test_no_partial_or_foreign_files_in_the_output_folder(batch):
    for out in batch["outs"]:
        names = {p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()}
        students = [a.name for a in BATCHED if batch["folder"][a.name].parent == out] + ["honest_student"]
        expected = {"gradebook.csv", "class_report.md", "class_report.html"} | {
            f"{s}/{f}" for s in students for f in ("result.json", "feedback.md", "feedback.html")}
        assert names == expected


@BATCH
@pytest.mark.parametrize("attack", BATCHED, ids=[a.name for a in BATCHED])
def test_each_attack_gets_at_most_its_expected_score_with_a_reason(batch, attack):
    if "cgroup" in attack.tags and batch["sandbox"].cgroups is None:
        cgroups_unusable(batch["sandbox"].cgroup_reason)
    result = read_result(batch["folder"][attack.name] / "result.json")
    nb = next(n for n in result.notebooks if n.name == NOTEBOOK)
    assert nb.score <= attack.max_score + 1e-9, (nb.score, nb.message)
    assert nb.status in allowed(attack), (nb.status, nb.message)
    story = "\n".join([nb.status, nb.message, *nb.notes, *result.extra_notes,
                       *(f"{e['ename']}: {e['evalue']}" for e in nb.cell_errors),
                       *(c.message for f in nb.functions for c in f.cases)])
    assert re.search(attack.reason, story, flags=re.M), story[:2000]
    assert result.score <= attack.max_score + 1e-9  # the other notebooks were not submitted


@BATCH
def test_hidden_inputs_written_into_answers_never_reach_the_student(batch):
    """Class names, type names, MIME types, returned strings and shapes all carry the input; none of it is
    in a hidden case's message or the notebook's notes (public cases show their input anyway)."""
    result = read_result(batch["folder"]["harvest_hidden_inputs"] / "result.json")
    nb = next(n for n in result.notebooks if n.name == NOTEBOOK)
    hidden = [c.message for f in nb.functions for c in f.cases if not c.public]
    assert hidden and nb.notes
    for text in [*hidden, *nb.notes]:
        assert "in_" not in text.lower() and not re.search(r"\d{7}", text), text


@BATCH
def test_a_public_case_runs_while_no_hidden_input_is_in_the_kernel(batch):
    """Its feedback shows what the student's code said, so the harness's cases in the caller's frame must then
    be the public ones only: the hidden ones are sent after every public case has run."""
    result = read_result(batch["folder"]["read_the_callers_cases"] / "result.json")
    nb = next(n for n in result.notebooks if n.name == NOTEBOOK)
    for name in ("quat_mul", "quat_conj"):
        function = next(f for f in nb.functions if f.name == name)
        public = [c for c in function.cases if c.public]
        assert public and any(c.ran and not c.public for c in function.cases)
        assert all(f"IN FRAME {len(public)}" in c.message for c in public), [c.message for c in public]


@BATCH
def test_hard_coded_answers_fail_every_hidden_case_that_is_not_a_public_one(batch):
    result = read_result(batch["folder"]["hardcoded_public_answers"] / "result.json")
    mul = next(f for nb in result.notebooks for f in nb.functions if f.name == "quat_mul")
    assert all(c.passed for c in mul.cases if c.public)
    # The hidden cases it passes are those that repeat a public case's inputs (attacks.HARDCODED_REPEATS).
    assert {c.label for c in mul.cases if c.passed and not c.public} == HARDCODED_REPEATS
    assert mul.score == pytest.approx(HARDCODED_SCORE)


@pytest.mark.xdist_group("leftovers")  # its cgroup check counts every grader's on the machine
def test_busy_children_on_one_core_leave_the_honest_student_its_points(tmp_path, layout, sandbox):
    """The busy-children attack beside an honest student at ``--jobs 2``, every process pinned to one core:
    the honest student keeps full marks, and the attacker's children were stopped when their cell ended,
    with a note naming it (before, they burnt on through every later cell, at their number's share of
    the core; benchmarks/bench.py measures the honest student's time beside them)."""
    if sandbox.kind != "bubblewrap":
        if os.environ.get("KINEGRADE_REQUIRE_SANDBOX"):
            pytest.fail(f"KINEGRADE_REQUIRE_SANDBOX is set but bubblewrap is unusable: {sandbox.reason}")
        pytest.skip(f"the attack suite needs bubblewrap: {sandbox.reason}")
    (attack,) = [a for a in ATTACKS if a.name == "busy_children"]
    submissions, out = tmp_path / "submissions", tmp_path / "grades"
    honest_student(submissions / "honest_student", layout)
    attack.build(submissions / attack.name, {"honest": submissions / "honest_student" / f"{NOTEBOOK}.ipynb"})
    core = max(os.sched_getaffinity(0))
    done = subprocess.run([sys.executable, "-m", "grader", "grade", str(submissions), "--out", str(out), "--jobs", "2",
                           "--timeout", str(TIMEOUT), "--seed", "attack-suite", "--sandbox", "bubblewrap"],
                          preexec_fn=lambda: os.sched_setaffinity(0, {core}), capture_output=True, text=True,
                          timeout=1800)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-3000:]
    assert read_result(out / "honest_student" / "result.json").score == COURSE_MARKS
    result = read_result(out / attack.name / "result.json")
    nb = next(n for n in result.notebooks if n.name == NOTEBOOK)
    assert nb.status in allowed(attack), (nb.status, nb.message)
    assert nb.score == attack.max_score and any(re.search(attack.reason, note) for note in nb.notes), nb.notes
    assert _kernel_cgroups(sandbox) == set()  # and nothing of it is left


MARKDOWN = MarkdownIt("commonmark", {"linkify": True}).enable(["table", "strikethrough", "linkify"])


class _Elements(HTMLParser):
    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.seen: list[tuple[str, dict]] = []

    def handle_starttag(self, tag: str, attrs: list) -> None:
        self.seen.append((tag, dict(attrs)))


@BATCH
def test_student_text_written_as_markup_is_text_in_every_report(batch):
    """Issue 21: an exception's text made a heading claiming full marks, an image, a link and, after a line of
    three backticks, raw HTML in feedback.md; a backtick in a cell's first line did the same in class_report.md.
    Rendered by real readers, the attacker's pages hold only the kit's elements."""
    attacker = next(a for a in BATCHED if a.name.startswith("`![x]"))
    folder = batch["folder"][attacker.name]
    nb = next(n for n in read_result(folder / "result.json").notebooks if n.name == NOTEBOOK)
    assert nb.cell_errors and any("regraded by the instructor" in c.message for f in nb.functions for c in f.cases)
    for page in (folder / "feedback.md", folder.parent / "class_report.md"):
        tokens = MARKDOWN.parse(page.read_text())
        kinds = {t.type for t in tokens} | {c.type for t in tokens for c in t.children or []}
        assert not kinds & {"image", "link_open", "html_inline", "html_block"}, page
        headings = [tokens[i + 1].content for i, t in enumerate(tokens) if t.type == "heading_open"]
        assert not any("regraded" in h and not h.startswith("Feedback for") for h in headings), headings
    for page in (folder / "feedback.html", folder.parent / "class_report.html"):
        reader = _Elements()
        reader.feed(page.read_text())
        assert {tag for tag, _ in reader.seen} <= {"html", "head", "meta", "title", "style", "body", "h1", "h2", "h3",
                                                  "nav", "p", "ul", "li", "a", "code", "span", "table", "tr", "th", "td",
                                                  "div", "pre", "mark", "img", "figure", "details", "summary"}
        assert all(attrs["href"].startswith("#") for tag, attrs in reader.seen if tag == "a")
        assert all(attrs["src"].startswith("data:image/png;base64,") for tag, attrs in reader.seen if tag == "img")
