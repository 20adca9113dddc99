"""Zips someone else made, read within limits (grader/archive.py), as `collect` reads a bulk download and as
a batch unpacks a zip left in a submission (grader/batch/unpack.py)."""
from __future__ import annotations

import os
import stat
import zipfile
from pathlib import Path

import pytest
from helpers import NOTEBOOKS, scaled
from hypothesis import given
from hypothesis import strategies as st

from grader.archive import ArchiveLimits, Budget, safe_path, unpack
from grader.batch.discover import Submission
from grader.batch.unpack import ZIP_LIMITS, staged
from grader.cache import submission_hash
from grader.layout import find_notebook

SMALL = ArchiveLimits(member_bytes=1000, total_bytes=1500, members=3)


def _zip(path: Path, members: dict[str, bytes], links: dict[str, str] | None = None) -> Path:
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        for name, data in members.items():
            archive.writestr(name, data)
        for name, target in (links or {}).items():
            info = zipfile.ZipInfo(name)
            info.external_attr = (stat.S_IFLNK | 0o777) << 16
            archive.writestr(info, target)
    return path


def _tree(folder: Path) -> set[str]:
    return {p.relative_to(folder).as_posix() for p in folder.rglob("*")}


def test_unpack_keeps_safe_members_and_says_why_it_left_out_the_others(tmp_path):
    archive = _zip(tmp_path / "a.zip", {"nb/01.ipynb": b"{}", "../../escape.txt": b"x", "/etc/abs.txt": b"x",
                                        "C:/win.txt": b"x", "dir\\back.txt": b"x", "big.bin": b"0" * 1001},
                   links={"nb/link": "/etc/passwd"})
    done = unpack(archive, tmp_path / "out", Budget(SMALL))
    assert done.written == ["nb/01.ipynb"]
    reasons = dict(done.left_out)
    assert reasons["../../escape.txt"] == reasons["/etc/abs.txt"] == reasons["C:/win.txt"] == \
        reasons["dir\\back.txt"] == "a path outside the archive's folder"
    assert reasons["nb/link"] == "a symbolic link"
    assert reasons["big.bin"].startswith("larger than the limit")
    assert _tree(tmp_path / "out") == {"nb", "nb/01.ipynb"}
    assert not (tmp_path.parent / "escape.txt").exists()


def test_a_budget_counts_members_and_bytes_across_archives(tmp_path):
    budget = Budget(SMALL)
    first = unpack(_zip(tmp_path / "a.zip", {"a": b"1" * 900, "b": b"2"}), tmp_path / "a", budget)
    second = unpack(_zip(tmp_path / "b.zip", {"c": b"3" * 700, "d": b"4", "e": b"5"}), tmp_path / "b", budget)
    assert first.written == ["a", "b"] and second.written == ["d"]
    assert dict(second.left_out) == {"c": "over the limit of 0 MB in all", "e": "past the limit of 3 files"}


def test_a_header_that_understates_a_member_stops_the_read(tmp_path):
    """A bomb whose local and central headers claim a small size: reading stops at the claim (zipfile)
    or one byte past the limit, and the member is left out, never written in full."""
    path = _zip(tmp_path / "bomb.zip", {"zeros": b"\0" * 200_000})
    data = bytearray(path.read_bytes())
    size = (200_000).to_bytes(4, "little")
    assert data.count(size) == 2  # the local header's and the central directory's uncompressed size
    data[:] = data.replace(size, (10).to_bytes(4, "little"))
    path.write_bytes(bytes(data))
    done = unpack(path, tmp_path / "out", Budget(ArchiveLimits(10**6, 10**6, 10)))
    assert done.written == [] and dict(done.left_out)["zeros"].startswith("cannot be read")
    assert not (tmp_path / "out" / "zeros").exists()


def test_a_damaged_archive_is_a_value_error(tmp_path):
    (tmp_path / "x.zip").write_bytes(b"PK\x03\x04 not really")
    with pytest.raises(ValueError, match="not a readable zip archive"):
        unpack(tmp_path / "x.zip", tmp_path / "out", Budget(SMALL))


@scaled(200)
@given(st.lists(st.sampled_from(["a", "b", "..", ".", "", "/", "\\", "C:", "c:", "\0", "é", " "]), max_size=8))
def test_a_safe_path_never_leaves_its_folder(parts):
    name = "/".join(parts)
    path = safe_path(name)
    if path is not None:
        root = Path("/unpacked/here")
        assert os.path.normpath(root.joinpath(*path.parts)).startswith(str(root) + "/")
        assert ".." not in path.parts and not path.is_absolute()


def _student(tmp_path: Path, layout, zipped: list[str], loose: tuple[str, ...] = ()) -> Path:
    folder = tmp_path / "students" / "zoe"
    folder.mkdir(parents=True)
    for name in loose:
        (folder / f"{name}.ipynb").write_bytes(layout.assignment(name).read_bytes())
    members = {f"work/{n}.ipynb": layout.assignment(n).read_bytes() for n in zipped}
    _zip(folder / "work.zip", {**members, "work/mymath.py": b"X = 1\n", "../../../pwned.txt": b"x"})
    return folder


def test_a_folder_missing_a_notebook_is_staged_with_its_zip_unpacked(tmp_path, layout):
    folder = _student(tmp_path, layout, list(NOTEBOOKS[1:]), loose=NOTEBOOKS[:1])
    before = _tree(folder)
    with staged(Submission("zoe", folder), NOTEBOOKS) as sub:
        assert sub.folder != folder and not sub.folder.is_relative_to(folder)
        for name in NOTEBOOKS:
            found, _ = find_notebook(sub.folder, name, NOTEBOOKS)
            assert found is not None, name
        assert found.parent.name == "work" and (found.parent / "mymath.py").read_bytes() == b"X = 1\n"
        assert sub.notes[0].startswith(f"work.zip was unpacked into work/ ({len(NOTEBOOKS[1:]) + 1} files) and graded from there")
        assert "work.zip: ../../../pwned.txt was left out: a path outside the archive's folder" in sub.notes
        view = sub.folder
        changed = submission_hash(view, NOTEBOOKS)
    assert not view.exists()  # removed with the block
    assert _tree(folder) == before and submission_hash(folder, NOTEBOOKS) != changed
    assert not (tmp_path / "pwned.txt").exists()


def test_a_complete_folder_or_one_without_a_zip_is_graded_as_it_is(tmp_path, layout):
    folder = _student(tmp_path, layout, ["01_rotations"], loose=NOTEBOOKS)
    with staged(Submission("zoe", folder), NOTEBOOKS) as sub:
        assert sub == Submission("zoe", folder)
    (folder / "work.zip").unlink()
    (folder / f"{NOTEBOOKS[0]}.ipynb").unlink()
    with staged(Submission("zoe", folder), NOTEBOOKS) as sub:
        assert sub == Submission("zoe", folder)


def test_a_zip_that_cannot_be_read_is_named_in_the_notes(tmp_path):
    folder = tmp_path / "zoe"
    folder.mkdir()
    (folder / "notebooks.zip").write_bytes(b"not a zip")
    with staged(Submission("zoe", folder), NOTEBOOKS) as sub:
        assert sub.notes == ("notebooks.zip was not unpacked: not a readable zip archive (File is not a zip file); "
                             "upload the notebooks themselves",)


def test_the_zips_of_one_submission_share_the_submissions_limits(tmp_path):
    folder = tmp_path / "zoe"
    folder.mkdir()
    _zip(folder / "many.zip", {f"f{i}.txt": b"x" for i in range(ZIP_LIMITS.members + 7)})
    with staged(Submission("zoe", folder), NOTEBOOKS) as sub:
        assert f"many.zip was unpacked into many/ ({ZIP_LIMITS.members} files)" in sub.notes[0]
        assert sub.notes[-1] == "many.zip: 2 more files were left out"  # five named, the rest counted
        assert len(list((sub.folder / "many").iterdir())) == ZIP_LIMITS.members


def test_a_staged_folder_hashes_alike_on_every_run(tmp_path, layout):
    """A kept result of a student with a zip is current on the next run: the staged copy's path differs,
    its hash does not."""
    folder = _student(tmp_path, layout, list(NOTEBOOKS))
    hashes, notes = [], []
    for _ in range(2):
        with staged(Submission("zoe", folder), NOTEBOOKS) as sub:
            hashes.append(submission_hash(sub.folder, NOTEBOOKS))
            notes.append(sub.notes)
    assert hashes[0] == hashes[1] and notes[0] == notes[1]
