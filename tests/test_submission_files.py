"""Whatever a submission folder holds, the grader walks it without recursion and without following links:
symlink loops, folders nested thousands deep, names that are not UTF-8 or hold a newline, FIFOs and
devices, a student "folder" that is a link. Names are reported by their repr; every writer survives
any name; temporary folders go, even those of a worker that died; the submission hash covers every
file the kernel gets."""
from __future__ import annotations

import io
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from helpers import nest, run_in_process, scaled
from hypothesis import HealthCheck, example, given
from hypothesis import strategies as st

from grader.batch import Submission, discover, stale_reason
from grader.cache import submission_hash
from grader.course.registry import load_course
from grader.engine.kernel import prepare_workspace
from grader.engine.sandbox import Sandbox
from grader.errors import UsageError
from grader.grade import GradingContext, GradingOptions
from grader.layout import MAX_DEPTH, MAX_SUBMISSION_FILES, packed_code, printable, stray_notebooks, submission_files, walk
from grader.model.results import NotebookResult, StudentResult
from grader.model.status import Status
from grader.reports.document import csv_rows
from grader.reports.gradebook import gradebook_csv
from grader.reports.store import Writer, read_result
from grader.scratch import PREFIX, owned_folders, remove_tree, scratch_folder, sweep
from grader.student_kit import PackageSource, kit_files, wheel_name

NOTEBOOKS = ("01_rotations", "02_quaternions", "03_forward_kinematics")


def test_printable_names():
    assert printable("nina") == "nina" and printable("José Müller") == "José Müller"
    assert printable(os.fsdecode(b"caf\xe9.py")) == r"b'caf\xe9.py'"
    assert printable("a\nb.py") == r"'a\nb.py'"
    assert printable("tab\there") == r"'tab\there'"


def test_the_walk_follows_no_link_and_opens_no_fifo(tmp_path):
    (tmp_path / "a.py").write_text("x = 1")
    (tmp_path / "loop").symlink_to(tmp_path / "loop")
    (tmp_path / "up").symlink_to(tmp_path)
    (tmp_path / "etc").symlink_to("/etc")
    os.mkfifo(tmp_path / "pipe")
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "b.py").write_text("y = 2")
    kinds = {e.relative: e.kind for e in walk(tmp_path)}
    assert kinds == {"a.py": "file", "loop": "link", "up": "link", "etc": "link", "pipe": "special",
                     "sub": "folder", "sub/b.py": "file"}


@pytest.fixture
def deep_ok(tmp_path):
    """``tmp_path``, emptied by the grader's own removal afterwards (pytest's rmtree recurses and would fail)."""
    yield tmp_path
    for child in tmp_path.iterdir():
        remove_tree(child)


@pytest.mark.slow  # seconds of computing: make test-fast leaves it out
def test_deep_nesting_stops_at_the_limit_without_recursion(deep_ok):
    tmp_path = deep_ok
    nest(tmp_path, 3000)  # os.walk would raise RecursionError long before
    entries = list(walk(tmp_path))
    assert [e.kind for e in entries] == ["folder"] * (MAX_DEPTH - 1) + ["skipped"]
    assert entries[-1].reason == f"nested deeper than {MAX_DEPTH} folders"
    kept, left_out = submission_files(tmp_path)
    assert kept == [] and [reason for _, reason in left_out] == [f"nested deeper than {MAX_DEPTH} folders; not copied"]


def test_the_kernel_copy_leaves_out_links_fifos_and_deep_folders_and_names_them_printably(tmp_path, layout):
    source = tmp_path / "source"
    source.mkdir()
    (source / "helper.py").write_text("x = 1")
    (source / os.fsdecode(b"caf\xe9.py")).write_text("y = 2")
    (source / "new\nline.txt").write_text("z")
    (source / "secret").symlink_to("/etc/hostname")
    os.mkfifo(source / "pipe")
    nest(source, 100)
    notes = prepare_workspace(source, layout.data, tmp_path / "work")
    copied = sorted(p.name for p in (tmp_path / "work").iterdir() if p.is_file())
    assert copied == sorted(["helper.py", os.fsdecode(b"caf\xe9.py"), "new\nline.txt"])
    assert (tmp_path / "work" / os.fsdecode(b"caf\xe9.py")).read_text() == "y = 2"
    said = {n.path: n.reason for n in notes}
    assert said["secret"] == "a symbolic link; not copied"
    assert said["pipe"] == "a special file (a FIFO, socket or device); not copied"
    assert said["/".join(["d"] * MAX_DEPTH)] == f"nested deeper than {MAX_DEPTH} folders; not copied"
    assert all(p.isprintable() for p in said)


def test_a_stray_notebook_with_a_name_that_is_not_utf8_is_named_by_its_bytes(tmp_path):
    (tmp_path / os.fsdecode(b"rot\xe4tions.ipynb")).write_text("{}")
    (tmp_path / "two\nlines.ipynb").write_text("{}")
    notes = stray_notebooks(tmp_path, set(), NOTEBOOKS)
    assert any(n.startswith(r"b'rot\xe4tions.ipynb' is not part of the course") for n in notes)
    assert any(n.startswith(r"'two\nlines.ipynb' is not part of the course") for n in notes)


def test_students_are_named_printably_and_a_linked_student_folder_is_not_resolved(tmp_path):
    root = tmp_path / "class"
    for name in (b"ada", b"b\xe9a", b"new\nline"):
        (root / os.fsdecode(name)).mkdir(parents=True)
    (root / "linked").symlink_to(root / "ada")
    (root / "looped").symlink_to(root / "looped")
    found = {s.student: s.folder for s in discover(root, NOTEBOOKS)}
    assert set(found) == {"ada", r"b'b\xe9a'", r"'new\nline'", "linked", "looped"}
    assert found["linked"] == root / "linked" and found["linked"].is_symlink()
    assert found[r"b'b\xe9a'"] == root / os.fsdecode(b"b\xe9a")


def test_two_folders_shown_alike_are_both_graded_apart(tmp_path):
    # 'a\nb' is shown as its repr, which a second folder may hold typed out; so are 'gradebook.csv' and a
    # folder named with the quotes: the second of each pair is told apart by a hash of its name
    for name in ("a\nb", r"'a\nb'", "gradebook.csv", "'gradebook.csv'"):
        (tmp_path / "class" / name).mkdir(parents=True)
    found = {s.student: s.folder.name for s in discover(tmp_path / "class", NOTEBOOKS)}
    assert sorted(found.values()) == sorted(["a\nb", r"'a\nb'", "gradebook.csv", "'gradebook.csv'"])
    tagged = [shown for shown in found if "..." in shown]
    assert len(tagged) == 2 and all(re.fullmatch(r".+\.\.\.[0-9a-f]{12}", shown) for shown in tagged)


def test_a_submission_path_that_is_a_link_is_the_instructor_s_and_is_followed(tmp_path, layout):
    shutil.copytree(layout.examples / "ada_complete", tmp_path / "ada")
    (tmp_path / "link").symlink_to(tmp_path / "ada")
    (sub,) = discover(tmp_path / "link", NOTEBOOKS)
    assert sub.folder == tmp_path / "ada" and sub.student == "ada"


@pytest.mark.slow  # seconds of computing: make test-fast leaves it out
def test_remove_tree_removes_any_depth_unreadable_folders_and_never_follows_a_link(tmp_path):
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "keep.txt").write_text("keep")
    root = tmp_path / "scratch"
    root.mkdir()
    nest(root, 5000)
    (root / "link").symlink_to(outside)
    (root / "d" / "d" / "outside").symlink_to(outside / "keep.txt")
    os.mkfifo(root / "d" / "fifo")
    (root / "d" / "d").chmod(0)
    remove_tree(root)
    assert not root.exists() and not os.path.lexists(root)
    assert (outside / "keep.txt").read_text() == "keep"


def test_a_scratch_folder_is_removed_however_the_block_ends(tmp_path):
    with pytest.raises(RuntimeError), scratch_folder() as made:
        nest(made, 50)
        raise RuntimeError("the run failed")
    assert not made.exists()
    assert made.name.startswith(f"{PREFIX}{os.getpid()}-")


KILLED_IN_THE_BLOCK = """
import os, signal
from grader.scratch import scratch_folder
with scratch_folder() as folder:
    (folder / "work").mkdir()
    (folder / "work" / "helper.py").write_text("x = 1")
    print(folder, flush=True)
    os.kill(os.getpid(), signal.SIGKILL)  # no finally runs: a worker that died
"""


def test_the_sweep_removes_a_dead_worker_s_folder_and_only_such(tmp_path):
    died = subprocess.run([sys.executable, "-c", KILLED_IN_THE_BLOCK], capture_output=True, text=True,
                          env={**os.environ, "TMPDIR": str(tmp_path)})
    assert died.returncode == -9, died.stderr
    left = Path(died.stdout.strip())
    assert left.parent == tmp_path and (left / "work" / "helper.py").exists()
    mine = tmp_path / f"{PREFIX}{os.getpid()}-running"
    mine.mkdir()
    other = tmp_path / "kinegrade-not-ours"
    other.mkdir()
    assert {p for p, _ in owned_folders(tmp_path)} == {left, mine}
    assert sweep(tmp_path) == [left]
    assert not left.exists() and mine.exists() and other.exists()


def test_a_reused_pid_is_not_the_owner(tmp_path):
    """A folder older than the process that now has its pid belongs to a process that is gone."""
    folder = tmp_path / f"{PREFIX}{os.getppid()}-old"
    folder.mkdir()
    os.utime(folder, (1, 1))  # made in 1970: long before any running process started
    assert sweep(tmp_path) == [folder]


@pytest.fixture(scope="module")
def ctx(layout):
    return GradingContext(load_course(layout), GradingOptions(layout, Sandbox("none"), seed="files"))


def test_a_changed_helper_or_data_file_changes_the_submission_hash(tmp_path, layout):
    folder = tmp_path / "ada"
    shutil.copytree(layout.examples / "ada_complete", folder)
    (folder / "helper.py").write_text("def f():\n    return 1\n")
    (folder / "data").mkdir()
    (folder / "data" / "points.csv").write_text("1,2,3\n")
    hashes = [submission_hash(folder, NOTEBOOKS)]
    (folder / "helper.py").write_text("def f():\n    return 2\n")
    hashes.append(submission_hash(folder, NOTEBOOKS))
    (folder / "data" / "points.csv").write_text("1,2,4\n")
    hashes.append(submission_hash(folder, NOTEBOOKS))
    (folder / "data" / "extra.npy").write_bytes(b"\x93NUMPY")
    hashes.append(submission_hash(folder, NOTEBOOKS))
    (folder / os.fsdecode(b"caf\xe9.py")).write_text("")
    hashes.append(submission_hash(folder, NOTEBOOKS))
    os.mkfifo(folder / "pipe")  # hashed by its name only: never opened
    hashes.append(submission_hash(folder, NOTEBOOKS))
    assert len(set(hashes)) == len(hashes)
    assert submission_hash(folder, NOTEBOOKS) == hashes[-1]  # and stable


def test_a_notebook_linked_from_deep_inside_the_submission_is_hashed_by_its_bytes(tmp_path, layout):
    # the loader follows a link that stays inside the submission however deep; the copy's walk stops at 16
    folder = tmp_path / "mallory"
    folder.mkdir()
    deep = nest(folder, MAX_DEPTH + 1).joinpath(*["d"] * (MAX_DEPTH + 1))
    shutil.copy(layout.assignment("02_quaternions"), deep / "real.ipynb")
    (folder / "02_quaternions.ipynb").symlink_to((deep / "real.ipynb").relative_to(folder))
    before = submission_hash(folder, NOTEBOOKS)
    shutil.copy(layout.examples / "ada_complete" / "02_quaternions.ipynb", deep / "real.ipynb")
    assert submission_hash(folder, NOTEBOOKS) != before


def test_a_submission_changed_while_it_is_graded_is_graded_again_next_time(tmp_path, layout, monkeypatch):
    import grader.grade as grade

    # the in-process runner: the kernel runner would start the first notebook's kernel at once
    ctx = GradingContext(load_course(layout), GradingOptions(layout, Sandbox("none"), seed="files", runner=run_in_process))
    folder = tmp_path / "ada"
    shutil.copytree(layout.examples / "ada_complete", folder)
    before = submission_hash(folder, ctx.notebooks)
    graded = grade.notebook_outcome

    def changed_meanwhile(ctx, student, where, notebook):  # a late upload lands while the grader works
        (where / "helper.py").write_text("x = 1\n")
        return NotebookResult(notebook, Status.MISSING, 0.0, 100.0, "")

    monkeypatch.setattr(grade, "notebook_outcome", changed_meanwhile)
    result = grade.grade_student(ctx, "ada", folder)
    monkeypatch.setattr(grade, "notebook_outcome", graded)
    assert result.submission_hash == before != submission_hash(folder, ctx.notebooks)
    assert stale_reason(result, Submission("ada", folder), ctx) is not None


def test_a_kept_result_is_stale_once_a_helper_changes(tmp_path, layout, ctx):
    folder = tmp_path / "ada"
    shutil.copytree(layout.examples / "ada_complete", folder)
    (folder / "helper.py").write_text("A = 1\n")
    notebooks = tuple(NotebookResult(n, Status.GRADED, 0.0, ctx.rubrics[n].max_score) for n in ctx.notebooks)
    old = StudentResult("ada", notebooks, ctx.seed_fingerprint, "none", submission_hash(folder, ctx.notebooks),
                        ctx.fingerprint, options=ctx.key_options().to_json())
    sub = Submission("ada", folder)
    assert stale_reason(old, sub, ctx) is None
    (folder / "helper.py").write_text("A = 2\n")
    assert stale_reason(old, sub, ctx) == "made from an earlier submission"


names = st.binary(min_size=1, max_size=24).filter(lambda b: b"/" not in b and b"\x00" not in b
                                                  and b not in (b".", b".."))


@pytest.mark.slow  # seconds of computing: make test-fast leaves it out
@scaled(60, suppress_health_check=[HealthCheck.too_slow,
                                                                 HealthCheck.function_scoped_fixture])
@given(st.lists(names, min_size=1, max_size=4, unique=True), st.lists(names, max_size=4, unique=True))
@example(students=[b"+"], files=[])  # the gradebook guards a formula-like name; its reader undoes it
@example(students=[b"=1", b"-", b"@x", b"'+"], files=[b"+"])
def test_any_bytes_names_never_crash_discovery_hashing_or_the_writers(tmp_path_factory, students, files):
    """Arbitrary bytes as student folder names and file names (not UTF-8, newlines, control characters):
    discovery, the copy's notes, the hash and every writer (result.json, feedback, the gradebook) work,
    and every file written is UTF-8 with one gradebook row per student."""
    root = tmp_path_factory.mktemp("names")
    classroom = root / "class"
    classroom.mkdir()
    for student in students:
        folder = classroom / os.fsdecode(student)
        folder.mkdir()
        (folder / "02_quaternions.ipynb").write_text("{}")
        for name in files:
            (folder / os.fsdecode(name)).write_bytes(b"x")
            (folder / os.fsdecode(name + b".ipynb")).write_bytes(b"{}")
    try:
        found = discover(classroom, NOTEBOOKS)
    except UsageError as exc:  # two names shown alike, or all of them hidden: said, not crashed
        assert "two student folders" in str(exc) or "no submissions" in str(exc)
        return
    writer = Writer(root / "out")
    results = []
    for sub in found:
        notes = tuple(f"{e.shown}: {reason}" for e, reason in submission_files(sub.folder)[1])
        notes += tuple(stray_notebooks(sub.folder, set(), NOTEBOOKS))
        notebook = NotebookResult("02_quaternions", Status.INVALID, 0.0, 100.0, "not a notebook", notes=notes)
        result = StudentResult(sub.student, (notebook,), "seed", "none", submission_hash(sub.folder, NOTEBOOKS),
                               "kit", extra_notes=notes)
        writer.write_student(result)
        results.append(result)
        assert read_result(root / "out" / sub.student / "result.json").student == sub.student
    writer.write("gradebook.csv", gradebook_csv(results))
    writer.close()
    for path in (root / "out").rglob("*"):
        if path.is_file():
            path.read_bytes().decode("utf-8")
    rows = csv_rows((root / "out" / "gradebook.csv").read_text(encoding="utf-8"))
    assert sorted(r[0] for r in rows[1:]) == sorted(s.student for s in found)
    assert all("\n" not in s.student and s.student.isprintable() for s in found)
    json.loads((root / "out" / found[0].student / "result.json").read_text(encoding="utf-8"))


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() != 0, reason="giving a folder to another user needs root")
def test_the_sweep_leaves_a_folder_of_another_user_alone(tmp_path):
    # a user of a shared /tmp names a folder like a dead grader's, to swap its contents for links while root
    # removes it
    planted = tmp_path / f"{PREFIX}4999999-planted"
    (planted / "sub").mkdir(parents=True)
    os.chown(planted, 1000, 1000)
    assert owned_folders(tmp_path) == [] and sweep(tmp_path) == []
    assert (planted / "sub").is_dir()


def test_a_batch_starts_by_sweeping_dead_workers_folders(tmp_path, monkeypatch, ctx):
    import tempfile

    from grader.batch import grade_batch

    died = subprocess.run([sys.executable, "-c", KILLED_IN_THE_BLOCK], capture_output=True, text=True,
                          env={**os.environ, "TMPDIR": str(tmp_path)})
    left = Path(died.stdout.strip())
    assert left.exists()
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    grade_batch(ctx, [], tmp_path / "out")
    assert not left.exists()


def test_compiled_code_bytecode_and_archives_are_told_from_source_and_data(tmp_path):
    import importlib.util
    import zipfile

    archive = io.BytesIO()
    with zipfile.ZipFile(archive, "w") as z:
        z.writestr("mod.py", "x = 1\n")
    zipped, elf = archive.getvalue(), Path(os.path.realpath(sys.executable)).read_bytes()
    packed = {"plain.zip": zipped, "app.pyz": b"#!/usr/bin/env python3\n" + zipped, "notes.txt": b"notes\n" + zipped,
              "lib.so": elf, "hidden.txt": b"text first\n" + elf, "mod.bin": importlib.util.MAGIC_NUMBER + bytes(12),
              "x.tar.gz": b"\x1f\x8b\x08" + bytes(20), "mod.pyc": b"anything",
              "a.exe": b"MZ" + bytes(58) + (64).to_bytes(4, "little") + b"PE\0\0" + bytes(64),
              "a.bz2": b"BZh91AY&SY" + bytes(20)}
    plain = {"helper.py": b"import numpy as np\n", "points.csv": b"1,2,3\n", "table.npy": b"\x93NUMPY\x01\x00" + bytes(64),
             "figure.png": b"\x89PNG\r\n\x1a\n" + bytes(64), "notes.md": "caf\u00e9 \x7f".encode(),
             "moments.csv": b"MZ,MX,MY\n1,2,3\n" + bytes(64), "notes.txt": b"BZh is how bzip2 starts\n"}
    assert [name for name, data in packed.items() if not packed_code(data, name)] == []
    assert [name for name, data in plain.items() if packed_code(data, name)] == []


def test_a_students_repository_in_place_gives_the_kernel_its_files_not_its_venv_or_git(tmp_path):
    """The README makes .venv beside the notebooks, the repository has .git and the released kit/ (the wheel):
    none is code of the submission (thousands of files that would crowd out the student's own, an archive noted
    in every feedback); a helper module still goes, and a student's own folder named kit too."""
    (tmp_path / "01_rotations.ipynb").write_text("{}")
    (tmp_path / "mymath.py").write_text("X = 1\n")
    (tmp_path / "kinegrade-check.md").write_text("# what check said\n")  # check's own output
    (tmp_path / "helpers").mkdir()
    (tmp_path / "helpers" / "more.py").write_text("Y = 2\n")
    for venv in (".venv", "env"):  # any name: a virtual environment holds pyvenv.cfg
        (tmp_path / venv / "lib" / "site-packages" / "numpy").mkdir(parents=True)
        (tmp_path / venv / "pyvenv.cfg").write_text("home = /usr/bin\n")
        for k in range(MAX_SUBMISSION_FILES + 5):
            (tmp_path / venv / "lib" / "site-packages" / "numpy" / f"m{k}.py").write_text("")
    (tmp_path / ".git" / "objects").mkdir(parents=True)
    (tmp_path / ".git" / "HEAD").write_text("ref: refs/heads/main\n")
    for path, text in kit_files(tmp_path, PackageSource(), NOTEBOOKS, None).items():  # requirements, check.yml, ...
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    (tmp_path / "kit" / wheel_name()).write_bytes(b"PK\x03\x04 the released wheel")
    kept, left_out = submission_files(tmp_path)
    assert sorted(e.relative for e in kept) == [".github/workflows/check.yml", ".gitignore", "01_rotations.ipynb",
                                                "helpers/more.py", "mymath.py"]
    assert left_out == []
    own = tmp_path.parent / "own"  # a student's own kit/ is the student's
    (own / "kit").mkdir(parents=True)
    (own / "kit" / "requirements.txt").write_text("numpy\n")
    (own / "kit" / "tools.py").write_text("Z = 3\n")
    assert [e.relative for e in submission_files(own)[0]] == ["kit/requirements.txt", "kit/tools.py"]
    hashed = submission_hash(tmp_path, NOTEBOOKS)
    (tmp_path / ".venv" / "lib" / "site-packages" / "numpy" / "m0.py").write_text("changed")
    assert submission_hash(tmp_path, NOTEBOOKS) == hashed  # what the kernel never gets does not regrade
