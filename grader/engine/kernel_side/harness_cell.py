"""The harness cell, kernel side: call one graded function on its cases and publish what came back, as data.

Pasted after ``codec`` into the token-named harness function in the student's kernel (see
``kernel_side/__init__.py``), which then calls :func:`run_cases` with the codec's functions. Each case's
exception is caught (but for KeyboardInterrupt: the grader's interrupt of a case past its time) and sent
as data; the outputs are published once, as ``display_data`` under the run's own MIME type.
"""
import json
import traceback
from collections.abc import Callable
from typing import Any

from IPython import get_ipython
from IPython.display import publish_display_data


def run_cases(function_name: str, cases_json: str, mime: str, max_elements: int, rich: bool,
              decode: Callable[[Any], Any], encode: Callable[[Any, int, int, bool], dict[str, Any]]) -> None:
    """Call the notebook's ``function_name`` on each case of ``cases_json`` (``[{"args": [...], "kwargs":
    {...}}]``) and publish ``{"function", "results": [{"ok": encoded} | {"raised": {...}}]}``, or ``{"function",
    "missing": true}`` when the notebook defines no such function."""
    shell = get_ipython()
    function = shell.user_ns.get(function_name) if shell is not None else None
    if not callable(function):
        publish_display_data({mime: json.dumps({"function": function_name, "missing": True})})  # type: ignore[no-untyped-call]
        return
    results = []
    for case in json.loads(cases_json):
        try:
            value = function(*decode(case["args"]), **decode(case["kwargs"]))
            results.append({"ok": encode(value, max_elements, 0, rich)})
        except BaseException as exc:
            if isinstance(exc, KeyboardInterrupt):
                raise
            # from the student's frame on: the harness's own frame would only show its token
            tb = traceback.format_exception(type(exc), exc, exc.__traceback__.tb_next if exc.__traceback__ else None)
            results.append({"raised": {"ename": type(exc).__name__, "evalue": str(exc)[:500],
                                       "traceback": "".join(tb[-3:])[-2000:],
                                       "value_error": isinstance(exc, ValueError)}})
    publish_display_data({mime: json.dumps({"function": function_name, "results": results})})  # type: ignore[no-untyped-call]
