"""Loading and validating submitted notebooks: every bad file gets a specific, actionable message."""
from __future__ import annotations

import json
import os
import re

import nbformat
import pytest
from helpers import scaled
from hypothesis import HealthCheck, given
from hypothesis import strategies as st

from grader.errors import NotebookInvalidError, NotebookMissingError, SubmissionError
from grader.notebooks import LoaderLimits, cell_name, failing_line, parse_notebook, read_notebook


def good_bytes(layout) -> bytes:
    return (layout.examples / "ada_complete" / "01_rotations.ipynb").read_bytes()


def test_reads_a_good_notebook(layout):
    nb = read_notebook(layout.examples / "ada_complete" / "01_rotations.ipynb")
    assert nb.nbformat == 4 and len(nb.cells) > 10


@pytest.mark.parametrize("raw,pattern", [
    (b'{"cells": [', r"not valid JSON: .* line 1, column"),
    (b"", r"the file is empty"),
    (b"  \n", r"the file is empty"),
    (b'{"cells": "abc', r"not valid JSON: Unterminated string starting at line 1, column 11"),
    (b"\x89PNG\r\n\x1a\n\x00\x00", "binary file"),
    (b'{"cells": [], "text": "caf\xe9"}', r"not UTF-8 text: byte 26 is 0xe9"),
    (b"[1, 2, 3]", "JSON but not a notebook"),
    (json.dumps({"nbformat": 3, "nbformat_minor": 0, "worksheets": [], "metadata": {}}).encode(),
     "notebook format 3.*save it to convert"),
    (json.dumps({"nbformat": 4, "nbformat_minor": 5, "metadata": {}, "cells": [{"cell_type": "code"}]}).encode(),
     "does not follow the notebook format"),
    # found by the mutation test: nbformat itself asserts on this
    (json.dumps({"nbformat": 4, "nbformat_minor": None, "metadata": {}, "cells": []}).encode(),
     "no valid nbformat_minor"),
])
def test_bad_files_get_specific_messages(raw, pattern):
    with pytest.raises(NotebookInvalidError, match=pattern):
        parse_notebook(raw, "01_rotations.ipynb")


def test_too_big_and_too_many_cells(tmp_path, layout):
    big = tmp_path / "01_rotations.ipynb"
    big.write_bytes(good_bytes(layout) + b" " * 2000)
    with pytest.raises(NotebookInvalidError, match="MiB, over the limit"):
        read_notebook(big, tmp_path, LoaderLimits(max_bytes=1000))
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell("x = 1") for _ in range(30)])
    with pytest.raises(NotebookInvalidError, match="30 cells, over the limit of 20"):
        parse_notebook(nbformat.writes(nb).encode(), "x.ipynb", LoaderLimits(max_cells=20))


def test_missing_notebook(tmp_path):
    with pytest.raises(NotebookMissingError, match=r"01_rotations\.ipynb was not submitted"):
        read_notebook(tmp_path / "01_rotations.ipynb", tmp_path)


def test_symlink_out_of_the_submission_is_refused(tmp_path, layout):
    folder = tmp_path / "student"
    folder.mkdir()
    (folder / "01_rotations.ipynb").symlink_to(layout.solution("01_rotations"))
    with pytest.raises(NotebookInvalidError, match="symbolic link to a file outside"):
        read_notebook(folder / "01_rotations.ipynb", folder)


def test_directory_named_like_a_notebook(tmp_path):
    (tmp_path / "01_rotations.ipynb").mkdir()
    with pytest.raises(NotebookInvalidError, match="not a regular file"):
        read_notebook(tmp_path / "01_rotations.ipynb", tmp_path)


def _mutations():
    leaf = st.one_of(st.none(), st.booleans(), st.integers(-5, 5), st.text(max_size=5), st.floats(allow_nan=False))
    value = st.recursive(leaf, lambda inner: st.one_of(st.lists(inner, max_size=3),
                                                      st.dictionaries(st.text(max_size=6), inner, max_size=3)),
                         max_leaves=8)
    return st.lists(st.tuples(st.integers(0, 10_000), value, st.sampled_from(["replace", "delete", "insert"])),
                    min_size=1, max_size=4)


def _mutate(data, edits):
    """Apply random edits at random places of the notebook's JSON tree."""
    for position, value, action in edits:
        containers, stack = [], [data]
        while stack:
            node = stack.pop()
            if isinstance(node, (dict, list)):
                containers.append(node)
                stack.extend(node.values() if isinstance(node, dict) else node)
        target = containers[position % len(containers)]
        if isinstance(target, dict) and target:
            key = sorted(target)[position % len(target)]
            if action == "delete":
                del target[key]
            else:
                target[key] = value
        elif isinstance(target, list):
            if action == "insert" or not target:
                target.insert(position % (len(target) + 1), value)
            elif action == "delete":
                del target[position % len(target)]
            else:
                target[position % len(target)] = value
    return data


@pytest.mark.slow  # seconds of computing: make test-fast leaves it out
@scaled(150, suppress_health_check=[HealthCheck.too_slow])
@given(edits=_mutations(), cut=st.one_of(st.none(), st.integers(0, 5000)))
def test_mutated_notebooks_give_a_clean_error_or_a_notebook(layout, edits, cut):
    data = _mutate(json.loads(good_bytes(layout)), edits)
    raw = json.dumps(data).encode()
    if cut is not None:
        raw = raw[:cut]
    try:
        nb = parse_notebook(raw, "01_rotations.ipynb")
    except SubmissionError as exc:
        assert "01_rotations.ipynb" in str(exc)
    else:
        assert all(isinstance(c.source, str) for c in nb.cells if c.get("cell_type") == "code")


def test_cells_are_named_as_jupyter_shows_them():
    nb = nbformat.v4.new_notebook(cells=[
        nbformat.v4.new_markdown_cell("# Rotations"),
        nbformat.v4.new_code_cell("import numpy as np", execution_count=3),
        nbformat.v4.new_markdown_cell("R_y"),
        nbformat.v4.new_code_cell("\n\ndef rot_y(angle):\n    pass"),
        nbformat.v4.new_code_cell(""),
    ])
    assert cell_name(nb, 1) == "code cell 1, In [3] (`import numpy as np`)"
    assert cell_name(nb, 3) == "code cell 2 (`def rot_y(angle):`)"  # index 3 over all cells, 2nd code cell
    assert cell_name(nb, 4) == "code cell 3 (empty)"
    assert cell_name(nb, 2) == "cell 3"
    assert cell_name(nb, 9) == "the grader's test cell"


@pytest.mark.parametrize("traceback,line", [
    ("Traceback (most recent call last):\n\n  Cell In[3], line 3\n    assert np.allclose(R, I)   # z\n\nAssertionError\n",
     "assert np.allclose(R, I)   # z"),
    ('Traceback (most recent call last):\n  File "<cell>", line 2, in <module>\n    x = f()\n'
     '  File "<cell>", line 7, in f\n    return 1 / 0\nZeroDivisionError: division by zero\n', "return 1 / 0"),
    ("Traceback (most recent call last):\n  Cell In[1], line 1\nAssertionError\n", ""),
    ("", ""),
])
def test_the_failing_line_of_a_traceback(traceback, line):
    assert failing_line(traceback) == line


def test_a_symlink_loop_is_invalid_not_a_crash(tmp_path):
    (tmp_path / "01_rotations.ipynb").symlink_to(tmp_path / "other.ipynb")
    (tmp_path / "other.ipynb").symlink_to(tmp_path / "01_rotations.ipynb")
    with pytest.raises(NotebookInvalidError, match="symbolic link that leads to no file"):
        read_notebook(tmp_path / "01_rotations.ipynb", tmp_path)
    (tmp_path / "self.ipynb").symlink_to("self.ipynb")
    with pytest.raises(NotebookInvalidError, match="symbolic link that leads to no file"):
        read_notebook(tmp_path / "self.ipynb", tmp_path)


def test_a_link_inside_the_submission_is_read(tmp_path, layout):
    (tmp_path / "real.ipynb").write_bytes(good_bytes(layout))
    (tmp_path / "01_rotations.ipynb").symlink_to("real.ipynb")
    assert len(read_notebook(tmp_path / "01_rotations.ipynb", tmp_path).cells) > 10


def test_a_fifo_is_never_opened(tmp_path):
    os.mkfifo(tmp_path / "01_rotations.ipynb")  # opening it for reading without O_NONBLOCK would wait forever
    with pytest.raises(NotebookInvalidError, match="not a regular file"):
        read_notebook(tmp_path / "01_rotations.ipynb", tmp_path)
    (tmp_path / "02_quaternions.ipynb").symlink_to(tmp_path / "01_rotations.ipynb")
    with pytest.raises(NotebookInvalidError, match="not a regular file"):
        read_notebook(tmp_path / "02_quaternions.ipynb", tmp_path)


def test_a_device_is_refused_without_being_read(tmp_path):
    (tmp_path / "01_rotations.ipynb").symlink_to("/dev/zero")
    with pytest.raises(NotebookInvalidError, match="outside the submission"):
        read_notebook(tmp_path / "01_rotations.ipynb", tmp_path)


def test_a_code_cell_over_the_length_limit_is_invalid_before_it_is_parsed():
    cells = [nbformat.v4.new_markdown_cell("m" * 500), nbformat.v4.new_code_cell("x = 1"),
             nbformat.v4.new_code_cell("y = 2\n" * 100)]
    raw = nbformat.writes(nbformat.v4.new_notebook(cells=cells)).encode()
    with pytest.raises(NotebookInvalidError, match=r"x\.ipynb: code cell 2 is 600 characters long, over the limit "
                                                   r"of 599 for one cell\. Split it into smaller cells"):
        parse_notebook(raw, "x.ipynb", LoaderLimits(max_cell_chars=599))
    assert len(parse_notebook(raw, "x.ipynb", LoaderLimits(max_cell_chars=600)).cells) == 3  # markdown is not counted


def test_the_rubric_sets_the_notebook_and_cell_limits(tmp_path):
    from grader.rubric import KernelLimits

    limits = LoaderLimits.of(KernelLimits(notebook_mb=3, cell_chars=1234))
    assert (limits.max_bytes, limits.max_cell_chars) == (3 * 2**20, 1234)
    assert LoaderLimits() == LoaderLimits.of(KernelLimits())
    assert (LoaderLimits().max_bytes, LoaderLimits().max_cell_chars) == (20 * 2**20, 200_000)


@pytest.mark.parametrize("cell, where", [
    (nbformat.v4.new_markdown_cell("m" * 601), "cell 2 (markdown) is 601 characters long"),
    (nbformat.v4.new_raw_cell(["r" * 300, "r" * 301]), "cell 2 (raw) is 601 characters long"),
    (nbformat.v4.new_markdown_cell("fine", metadata={"tags": ["t" * 600]}), "the metadata of cell 2 (markdown) is over 600"),
    (nbformat.v4.new_code_cell("x = 1", metadata={"extension": {"blob": "b" * 600}}), "the metadata of code cell 2 is over 600"),
])
def test_a_cell_of_any_type_with_source_or_metadata_over_the_length_limit_is_invalid(cell, where):
    cells = [nbformat.v4.new_code_cell("x = 1"), cell]
    raw = json.dumps(nbformat.v4.new_notebook(cells=cells)).encode()
    with pytest.raises(NotebookInvalidError, match=rf"^x\.ipynb: {re.escape(where)}"):
        parse_notebook(raw, "x.ipynb", LoaderLimits(max_cell_chars=600))


def test_attachments_count_only_in_the_files_size():
    """A pasted image is data the grader never parses: a large one is no reason to refuse the notebook."""
    image = {"image/png": "i" * 5000}
    cells = [nbformat.v4.new_markdown_cell("![x](attachment:x.png)", attachments={"x.png": image})]
    raw = json.dumps(nbformat.v4.new_notebook(cells=cells)).encode()
    assert parse_notebook(raw, "x.ipynb", LoaderLimits(max_cell_chars=600)).cells[0].attachments == {"x.png": image}
