"""Helpers shared by the tests."""
from __future__ import annotations

import json
import os
import site
import sys
from pathlib import Path

from hypothesis import settings

from grader.course.registry import load_course
from grader.layout import Layout

#: How the shared ``graded_examples`` fixture grades examples/submissions; a test that grades the
#: examples again with these arguments must get the same files. The rubrics' own cell time limit
#: applies (no --timeout).
EXAMPLES_SEED = "examples-test"
EXAMPLES_ARGS = ("--jobs", "2", "--seed", EXAMPLES_SEED)
_COURSE = load_course(Layout.discover(Path(__file__).resolve().parent.parent))
#: The kit's course notebooks (from its rubrics), for parametrizing tests at collection time.
NOTEBOOKS = _COURSE.names
#: Every graded function of the course, as ``notebook:function``.
GRADED = [f"{n.name}:{f.name}" for n in _COURSE.notebooks for f in n.rubric.functions]
#: Every graded function's case generator, from the course modules.
GENERATORS = {name: generator for n in _COURSE.notebooks for name, generator in n.module.cases.items()}


#: Hypothesis profiles (registered in conftest.py, chosen by $HYPOTHESIS_PROFILE): ``ci``, the default of
#: ``make test`` and ``.ci/run``, draws the same examples on every run (the same commit gives the same
#: answer); ``deep`` (``make test-deep``) draws ten times as many, at random, and keeps what failed in
#: .hypothesis/ to replay. A failing example found there is pinned with ``@example`` on its test.
PROFILE = os.environ.get("HYPOTHESIS_PROFILE", "ci")
_EXAMPLES_FACTOR = {"ci": 1, "deep": 10}


def scaled(examples: int, **kwargs) -> settings:
    """A test's hypothesis settings: ``examples`` examples under the ``ci`` profile, more under ``deep``;
    ``kwargs`` are further settings (``suppress_health_check``, ...)."""
    return settings(max_examples=examples * _EXAMPLES_FACTOR.get(PROFILE, 1), **kwargs)


def rendered_text(markdown: str | Path) -> str:
    """What a reader sees of a Markdown page (a file or its text): rendered by a CommonMark renderer
    (markdown-it-py), its text with whitespace collapsed. Student text in the kit's Markdown is escaped;
    tests look for words the way people read them."""
    import html
    import re

    from markdown_it import MarkdownIt

    source = markdown.read_text() if isinstance(markdown, Path) else markdown
    page = MarkdownIt("commonmark").enable("table").render(source)
    code = re.sub(r"</?code>", "`", page)  # code keeps its backticks, as in the source
    return " ".join(html.unescape(re.sub(r"<[^>]+>", " ", code)).split())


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
        nb.pop("stages", None)
    return data


def grader_site_packages() -> list[str]:
    """Every folder the grader's machine imports Python packages from: the grader's own ``sys.path`` (its
    environment, with what .pth files add, such as Pinocchio's cmeel prefix), the base interpreter's and the
    system's site-packages (where other copies of scipy and eigenpy are). The checkout itself is left out."""
    root = Path(__file__).resolve().parent.parent
    found = {*sys.path, *site.getsitepackages(), *site.getsitepackages([sys.base_prefix])}
    for prefix in ("/usr", "/usr/local", sys.base_prefix):
        found.update(str(p) for p in Path(prefix).glob("lib*/python3*/*-packages"))
    stdlib = Path(sys.base_prefix, "lib", f"python{sys.version_info[0]}.{sys.version_info[1]}").resolve()
    return sorted(p for p in found if p and Path(p).is_dir() and Path(p).resolve() not in (root, root / "tests", stdlib))


def cgroups_unusable(reason: str) -> None:
    """Skip a test that needs kernel cgroups, with ``reason``; fail it instead where they must work:
    KINEGRADE_REQUIRE_CGROUPS set, or CI as root on Linux (`.ci/run` runs where they do)."""
    import os

    import pytest

    required = os.environ.get("KINEGRADE_REQUIRE_CGROUPS") or (
        os.environ.get("CI") == "true" and sys.platform.startswith("linux") and os.geteuid() == 0)
    if required:
        pytest.fail(f"kernel cgroups are required here but unusable: {reason}")
    pytest.skip(f"kernel cgroups are unusable here: {reason}")


def nest(folder: Path, depth: int) -> Path:
    """``depth`` folders named ``d`` below ``folder`` (made relative to each other: no long paths)."""
    here = Path.cwd()
    os.chdir(folder)
    try:
        for _ in range(depth):
            Path("d").mkdir()
            os.chdir("d")
        Path("deep.txt").write_text("bottom")
    finally:
        os.chdir(here)
    return folder
