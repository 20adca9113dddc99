"""The output caps, in-process: nbclient's output handler of the kit's client keeps what fits under the
per-cell and total caps and adds one note where it cuts. (test_limits.py shows a kernel's flood cut.)"""
from __future__ import annotations

import dataclasses

import nbformat
from jupyter_client.manager import AsyncKernelManager

from grader.engine.client import GuardedClient


def stream(text: str) -> dict:
    return {"msg_type": "stream", "header": {"msg_type": "stream"}, "parent_header": {"msg_id": "m"},
            "content": {"name": "stdout", "text": text}}


def test_capped_client_keeps_what_fits_and_notes_the_cut_once_per_cell(rubrics):
    """Each message of 400 characters is 430 bytes as JSON: two fit under a cell cap of 1000, and the
    total cap of 2500 is passed by the sixth message kept."""
    limits = dataclasses.replace(rubrics["02_quaternions"].limits, output_bytes_per_cell=1000, output_bytes=2500)
    client = GuardedClient(nbformat.v4.new_notebook(), AsyncKernelManager(), limits)
    client.clear_before_next_output = False  # as nbclient sets it when a cell starts
    cells: list[list] = [[], [], []]
    for index, letters in ((0, "abcd"), (1, "ef"), (2, "ghi")):
        for letter in letters:
            client.output(cells[index], stream(letter * 400), None, index)
    texts = [[out.text for out in outs] for outs in cells]
    note = "[kinegrade: output truncated: over the output limit]\n"
    assert texts[0] == ["a" * 400, "b" * 400, note]  # c over the cell cap; d adds no second note
    assert texts[1] == ["e" * 400, "f" * 400]
    assert texts[2] == ["g" * 400, note]  # h passes the total cap of 2500
    assert client.truncated
