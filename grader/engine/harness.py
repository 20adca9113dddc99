"""Stage 3: call the student's functions inside their kernel and bring the outputs back as data.

After the notebook ran, the grader sends one fixed harness cell per graded function and phase. The
first of a run defines a function named with a random token made for this run, whose body is the source
of the kernel-side modules (``kernel_side/codec.py``, ``kernel_side/harness_cell.py``: real modules, linted
and typed); every harness cell calls it with values filled in by ``repr``: the function name, the cases as
a JSON string, and the MIME type. (Defined once: IPython tokenises every cell's text in pure Python, and
6.6 KB of code in each of some ninety cells cost seconds of the kernel's time. A student's function that
replaces the definition while it runs only answers for its own notebook's later functions, which its code
answers for anyway.) Nothing from the student's notebook is ever pasted into a harness cell. The
function calls the graded function once per case, catches each
case's exception, and publishes the encoded outputs as ``display_data`` under the MIME type
``application/x.kinegrade.<token>``. The grader reads only that MIME type, only from its own harness
cells, and decodes the JSON with bounds (:func:`decode_outputs`); all judging happens in the
grader's process. Output printed by student code, even if it imitates the channel, is never read.

What comes back is decided per function by its *codec* (its course module's ``codecs`` name it):
``"numbers"`` (the default) carries numbers, arrays, bools, None and tuples of them; ``"data"`` also
strings, dicts with string keys and lists of any of these (a parsed file's names and channels), each
bounded (:data:`MAX_TEXT`, :data:`MAX_ITEMS`, :data:`MAX_DATA_DEPTH`). Anything else comes back as
:class:`Opaque`.
"""
from __future__ import annotations

import functools
import json
import math
import re
import secrets
import signal
import textwrap
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ..boundary import Boundary, Stage
from ..model.cases import Case
from ..model.values import CODECS, Missing, Opaque, Raised, encode_value
from . import kernel_side
from .kernel_side import codec as kernel_codec
from .kernel_side.codec import MAX_DATA_DEPTH, MAX_ITEMS, MAX_TEXT

__all__ = ["clean_traceback", "new_token", "harness_source", "mime_type", "decode_outputs", "missing_function",
           "MAX_ELEMENTS", "send_order", "restore_order", "call_in_process", "MAX_TEXT",
           "MAX_ITEMS", "MAX_DATA_DEPTH", "MAX_MESSAGE_BYTES", "MAX_DIMENSIONS", "MAX_DIGITS"]

#: Largest number of floats accepted in one case's output.
MAX_ELEMENTS = 200_000
#: Bounds on one harness message as the grader decodes it: its size in bytes (far above what the course's
#: answers need, and small enough that parsing it stays well inside the grader's memory), the number of
#: dimensions of an array, and the digits of a whole number (a longer one is out of range, not parsed).
MAX_MESSAGE_BYTES = 16 * 2**20
MAX_DIMENSIONS = 8
MAX_DIGITS = 20


_CELL_FILE = re.compile(r"/tmp/ipykernel_\d+/\d+\.py")


def clean_traceback(text: str) -> str:
    """A traceback with ipykernel's per-process cell file names replaced by ``<cell>``."""
    return _CELL_FILE.sub("<cell>", text)


def new_token() -> str:
    return secrets.token_hex(16)


def mime_type(token: str) -> str:
    return f"application/x.kinegrade.{token}"


#: The kernel-side modules pasted into the harness function, in order (see ``kernel_side/__init__.py``).
_KERNEL_SIDE = ("codec.py", "harness_cell.py")


@functools.cache
def _kernel_side_source() -> str:
    """The kernel-side modules' source, indented as the body of the harness function."""
    folder = Path(kernel_side.__file__).parent
    return "".join(textwrap.indent((folder / name).read_text(encoding="utf-8"), "    ") + "\n" for name in _KERNEL_SIDE)


def send_order(n: int) -> list[int]:
    """A fresh random order (from ``secrets``, not the grading seed) to send ``n`` cases in, so that a
    case's position in the calls identifies nothing across runs."""
    order = list(range(n))
    secrets.SystemRandom().shuffle(order)
    return order


def restore_order(values: list[Any], order: list[int]) -> list[Any]:
    """Values received in ``order`` (see :func:`send_order`) back in the cases' own order."""
    restored: list[Any] = [None] * len(order)
    for value, index in zip(values, order):
        restored[index] = value
    return restored


def harness_source(function: str, cases: list[Case], token: str, codec: str = "numbers", *, define: bool = True) -> str:
    """The harness cell for one function's cases, its outputs encoded with ``codec`` (one of :data:`CODECS`):
    one call, with data only (the function's name, the cases as JSON, the MIME type), of the function named
    with ``token`` whose body is the kernel-side modules; with ``define`` (a run's first harness cell) the cell
    defines that function first."""
    payload = json.dumps([{"args": encode_value(list(c.args)), "kwargs": encode_value(c.kwargs)} for c in cases])
    name = f"__kinegrade_harness_{token}"
    definition = (f"def {name}(function_name, cases_json, mime, max_elements, rich):\n"
                  + _kernel_side_source()
                  + "    run_cases(function_name, cases_json, mime, max_elements, rich, decode, encode)\n\n\n")
    return ((definition if define else "")
            + f"{name}({function!r}, {payload!r}, {mime_type(token)!r}, {MAX_ELEMENTS}, {_rich(codec)})\n")


def _rich(codec: str) -> bool:
    """Whether ``codec`` carries strings, dicts and lists (an unknown codec is the grader's own mistake)."""
    if codec not in CODECS:
        raise ValueError(f"unknown harness codec {codec!r}; known: {', '.join(CODECS)}")
    return codec == "data"


def _decode_data(kind: str, item: dict[str, Any], depth: int) -> Any:
    """A string, dict or list of the ``"data"`` codec, within its bounds; anything else is :class:`Opaque`."""
    value = item.get("v") if kind == "str" else item.get("items")
    if kind == "str":
        return value if isinstance(value, str) and len(value) <= MAX_TEXT else Opaque("malformed string")
    if depth > MAX_DATA_DEPTH or not isinstance(value, dict if kind == "dict" else list) or len(value) > MAX_ITEMS:
        return Opaque(f"malformed {kind}")
    if isinstance(value, dict):
        return {str(k): _decode_value(v, True, depth + 1) for k, v in value.items()}
    return [_decode_value(v, True, depth + 1) for v in value]


class _OutOfRange(float):
    """A whole number too long to be parsed (more than ``MAX_DIGITS`` digits): kept as its sign's infinity."""


def _bounded_int(text: str) -> int | float:
    if len(text.lstrip("-")) > MAX_DIGITS:
        return _OutOfRange("-inf" if text.startswith("-") else "inf")
    return int(text)


def _parse(text: Any) -> Any:
    """A harness message's JSON, parsed within the bounds above; ValueError for anything outside them."""
    if not isinstance(text, str):
        raise ValueError("not text")
    if len(text) > MAX_MESSAGE_BYTES:
        raise ValueError(f"over {MAX_MESSAGE_BYTES // 2**20} MiB")
    return json.loads(text, parse_int=_bounded_int)


def _decode_value(item: Any, rich: bool = False, depth: int = 0) -> Any:
    if not isinstance(item, dict):
        return Opaque("malformed output")
    kind = item.get("t")
    if kind == "none":
        return None
    if kind == "bool":
        return bool(item.get("v"))
    if rich and kind in ("str", "dict", "list"):
        return _decode_data(kind, item, depth)
    if kind == "tuple":
        items = item.get("items")
        if depth > MAX_DATA_DEPTH:
            return Opaque("tuples nested too deeply")
        if not isinstance(items, list) or item.get("n") != len(items):
            return Opaque(f"a tuple of {str(item.get('n'))[:20]} items")
        return tuple(_decode_value(v, rich, depth + 1) for v in items)
    if kind == "array":
        shape, data = item.get("shape"), item.get("data")
        if (not isinstance(shape, list) or len(shape) > MAX_DIMENSIONS
                or not all(isinstance(s, int) and not isinstance(s, bool) and 0 <= s <= MAX_ELEMENTS
                           for s in shape)
                or not isinstance(data, list) or len(data) > MAX_ELEMENTS or math.prod(shape) != len(data)):
            return Opaque("malformed array")
        if any(isinstance(x, _OutOfRange) for x in data):
            return Opaque(f"an array holding a whole number of more than {MAX_DIGITS} digits")
        try:
            values = [float(x) for x in data]  # "nan", "inf" arrive as strings
        except (TypeError, ValueError, OverflowError):
            return Opaque("malformed array")
        array = np.array(values, dtype=float).reshape(shape)
        return array[()] if array.ndim == 0 and item.get("type") in ("float", "int", "float64") else array
    if kind == "opaque":
        return Opaque(str(item.get("d"))[:200])
    return Opaque("malformed output")


def decode_outputs(outputs: list[dict[str, Any]], token: str, function: str, n_cases: int,
                   codec: str = "numbers", boundary: Boundary | None = None) -> list[Any]:
    """The per-case values (or :class:`Raised` / :class:`Missing`) from one harness cell's outputs; strings,
    dicts and lists only when ``codec`` is ``"data"``. A case whose value fails to decode in a way the
    bounds did not foresee is a malformed output, its fault noted in ``boundary``."""
    rich = _rich(codec)
    boundary = boundary or Boundary()
    mime = mime_type(token)
    for output in outputs:
        if output.get("output_type") != "display_data" or mime not in output.get("data", {}):
            continue
        try:
            message = _parse(output["data"][mime])
        except (ValueError, RecursionError) as exc:
            return [Missing(f"the harness output was corrupted ({str(exc)[:80]})")] * n_cases
        if not isinstance(message, dict) or message.get("function") != function:
            continue
        if message.get("missing"):
            return [missing_function(function)] * n_cases
        results = message.get("results")
        if not isinstance(results, list) or len(results) != n_cases:
            return [Missing("the harness output was incomplete")] * n_cases
        # which of them are public is not known here (they arrive in send order): no exception class is named
        return [boundary.guard(Stage.DECODE, function, False, functools.partial(_decode_result, result, rich),
                               lambda: Opaque("malformed output")) for result in results]
    return [Missing("no result came back from the kernel")] * n_cases


def _decode_result(result: Any, rich: bool = False) -> Any:
    if isinstance(result, dict) and isinstance(result.get("raised"), dict):
        r = result["raised"]
        return Raised(str(r.get("ename"))[:100], str(r.get("evalue"))[:500],
                      clean_traceback(str(r.get("traceback"))[:2000]), bool(r.get("value_error")))
    if isinstance(result, dict) and "ok" in result:
        return _decode_value(result["ok"], rich)
    return Opaque("malformed output")


class _OutOfTime(Exception):
    pass


def _alarm(signum: int, frame: Any) -> None:
    raise _OutOfTime()


def missing_function(function: str) -> Missing:
    """The output of every case of a graded function the notebook does not define."""
    return Missing(f"the notebook does not define a function named {function}: was it renamed, deleted, or "
                   f"defined in a cell that failed?")


def call_in_process(function: Callable[..., Any], cases: list[Case], time_limit: float,
                    codec: str = "numbers", *, cpu: bool = False) -> list[Any]:
    """What the harness would bring back for ``cases``, computed in the grader's own process.

    Only for trusted code (the masters, their mutants, the kit's own test functions): the values go
    through the same codec and JSON as in the kernel, so they are judged exactly as a student's are.
    Past ``time_limit`` seconds for all cases (main thread only), every case is :class:`Missing`: seconds of
    the wall clock, or with ``cpu`` of this process's CPU time (as a grade's harness cells are limited).
    """
    timer, alarm = (signal.ITIMER_PROF, signal.SIGPROF) if cpu else (signal.ITIMER_REAL, signal.SIGALRM)
    rich = _rich(codec)
    results = []
    main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(alarm, _alarm) if main else None
    try:
        if main:
            signal.setitimer(timer, time_limit)
        for case in cases:
            sent = json.loads(json.dumps({"args": encode_value(list(case.args)), "kwargs": encode_value(case.kwargs)}))
            try:
                with np.errstate(all="ignore"):
                    value = function(*kernel_codec.decode(sent["args"]), **kernel_codec.decode(sent["kwargs"]))
                item = {"ok": kernel_codec.encode(value, MAX_ELEMENTS, 0, rich)}
            except _OutOfTime:
                raise
            except Exception as exc:  # trusted code: everything it raises is a case outcome
                item = {"raised": {"ename": type(exc).__name__, "evalue": str(exc)[:500], "traceback": "",
                                   "value_error": isinstance(exc, ValueError)}}
            results.append(_decode_result(json.loads(json.dumps(item)), rich))
    except _OutOfTime:
        return [Missing(f"ran past its time limit of {time_limit:g} s{' of CPU' if cpu else ''} on its test cases")] * len(cases)
    finally:
        if main:
            signal.setitimer(timer, 0)
            signal.signal(alarm, previous)
    return results
