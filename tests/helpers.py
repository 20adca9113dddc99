"""Helpers shared by the tests."""
from __future__ import annotations

import json
from pathlib import Path


def without_timing(result: str | Path | dict) -> dict:
    """A result.json (text, path or data) minus its wall-clock fields, the only ones that differ
    between two runs of the same grading."""
    if isinstance(result, Path):
        result = result.read_text()
    data = json.loads(result) if isinstance(result, str) else json.loads(json.dumps(result))
    data.pop("execution_time")
    data["extra_data"]["kinegrade"].pop("execution_time")
    for nb in data["extra_data"]["kinegrade"]["notebooks"]:
        nb.pop("seconds")
    return data
