"""Stage 3: call the student's functions inside their kernel and bring the outputs back as data.

After the notebook ran, the grader sends one fixed harness cell per graded function. The cell's
code is this module's ``_KERNEL_SOURCE`` with three values filled in by ``repr``: the function
name, the cases as a JSON string, and a random token made for this run. Nothing from the
student's notebook is ever pasted into it. The cell calls the function once per case, catches each
case's exception, and publishes the encoded outputs as ``display_data`` under the MIME type
``application/x.kinegrade.<token>``. The grader reads only that MIME type, only from its own harness
cells, and decodes the JSON with bounds (:func:`decode_outputs`); all judging happens in the
grader's process. Output printed by student code, even if it imitates the channel, is never read.

What comes back is decided per function by its *codec* (a course module's ``CODECS`` names it):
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
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..judge.boundary import Boundary, Stage
from ..judge.cases import Case

__all__ = ["clean_traceback", "Raised", "Opaque", "Missing", "new_token", "harness_source", "mime_type", "decode_outputs",
           "encode_value", "MAX_ELEMENTS", "send_order", "restore_order", "call_in_process", "CODECS", "MAX_TEXT",
           "MAX_ITEMS", "MAX_DATA_DEPTH", "MAX_MESSAGE_BYTES", "MAX_DIMENSIONS", "MAX_DIGITS"]

#: Largest number of floats accepted in one case's output.
MAX_ELEMENTS = 200_000
#: The codecs a function's outputs may travel with (see the module docstring).
CODECS = ("numbers", "data")
#: Bounds of the ``"data"`` codec: characters of one string, items of one list or dict, nesting depth.
MAX_TEXT, MAX_ITEMS, MAX_DATA_DEPTH = 10_000, 10_000, 6
#: Bounds on one harness message as the grader decodes it: its size in bytes (far above what the course's
#: answers need, and small enough that parsing it stays well inside the grader's memory), the number of
#: dimensions of an array, and the digits of a whole number (a longer one is out of range, not parsed).
MAX_MESSAGE_BYTES = 16 * 2**20
MAX_DIMENSIONS = 8
MAX_DIGITS = 20


@dataclass(frozen=True)
class Raised:
    """The student's function raised: exception name, message, traceback tail."""

    ename: str
    evalue: str
    traceback: str = ""
    value_error: bool = False


@dataclass(frozen=True)
class Opaque:
    """A returned value that is not numbers (e.g. a string), or could not be encoded."""

    description: str


@dataclass(frozen=True)
class Missing:
    """No output arrived for this case (the function is not defined, or the kernel stopped)."""

    reason: str


_CELL_FILE = re.compile(r"/tmp/ipykernel_\d+/\d+\.py")


def clean_traceback(text: str) -> str:
    """A traceback with ipykernel's per-process cell file names replaced by ``<cell>``."""
    return _CELL_FILE.sub("<cell>", text)


def new_token() -> str:
    return secrets.token_hex(16)


def mime_type(token: str) -> str:
    return f"application/x.kinegrade.{token}"


def encode_value(value: Any) -> Any:
    """JSON form of a case argument: arrays become ``{"__ndarray__": nested lists}``; values with a
    ``to_json()`` (a kinematic tree) are sent as that data."""
    if hasattr(value, "to_json"):
        return encode_value(value.to_json())
    if isinstance(value, np.ndarray):
        return {"__ndarray__": value.tolist()}
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (list, tuple)):
        return [encode_value(v) for v in value]
    if isinstance(value, dict):
        return {k: encode_value(v) for k, v in value.items()}
    return value


# The value codec: the same text runs in the student's kernel (inside the tokened harness function)
# and, for trusted code judged in the grader's process (audit, fairness), in the grader.
_CODEC_SOURCE = r'''
def decode(v):
    if isinstance(v, dict) and "__ndarray__" in v:
        return numpy.array(v["__ndarray__"], dtype=float)
    if isinstance(v, dict):
        return {k: decode(x) for k, x in v.items()}
    if isinstance(v, list):
        return [decode(x) for x in v]
    return v

def encode(value, max_elements, depth=0, rich=False):
    if depth > (MAX_DATA_DEPTH if rich else 3):
        return {"t": "opaque", "d": "nested too deeply"}
    if value is None:
        return {"t": "none"}
    if isinstance(value, (bool, numpy.bool_)):
        return {"t": "bool", "v": bool(value)}
    if isinstance(value, tuple):
        return {"t": "tuple", "items": [encode(v, max_elements, depth + 1, rich) for v in value[:8]], "n": len(value)}
    if rich and isinstance(value, (str, dict, list)):
        if len(value) > (MAX_TEXT if isinstance(value, str) else MAX_ITEMS):
            return {"t": "opaque", "d": f"a {type(value).__name__} of {len(value)} items, far more than expected"}
        if isinstance(value, str):
            return {"t": "str", "v": str(value)}
        if isinstance(value, dict):
            if not all(isinstance(k, str) for k in value):
                return {"t": "opaque", "d": "a dict with keys that are not strings"}
            return {"t": "dict", "items": {str(k): encode(v, max_elements, depth + 1, rich) for k, v in value.items()}}
        # a list that numpy reads as numbers is an array (below), as with the numbers codec; an empty list
        # stays a list (an End Site's channels)
        try:
            numpy.asarray(value, dtype=float)
            numbers = bool(value)
        except Exception:
            numbers = False
        if not numbers:
            return {"t": "list", "items": [encode(v, max_elements, depth + 1, rich) for v in value]}
    if isinstance(value, (str, bytes, dict, set)):
        return {"t": "opaque", "d": type(value).__name__}
    try:
        array = numpy.asarray(value, dtype=float)
    except Exception as exc:
        return {"t": "opaque", "d": f"{type(value).__name__} (not convertible to numbers: {type(exc).__name__})"}
    if array.size > max_elements:
        return {"t": "opaque", "d": f"an array of {array.size} numbers, far more than expected"}
    if isinstance(value, list) and any(isinstance(v, tuple) for v in value):
        return {"t": "opaque", "d": "list of tuples"}
    data = [x if math.isfinite(x) else repr(x) for x in array.reshape(-1).tolist()]
    return {"t": "array", "shape": list(array.shape), "data": data, "type": type(value).__name__}
'''

# The code below runs in the student's kernel. Every name it binds lives inside the function, whose
# own name carries the token, so student code cannot pre-define or shadow it.
_KERNEL_SOURCE = r'''
def __kinegrade_harness_TOKEN(function_name, cases_json, mime, max_elements, rich):
    import json, math, sys, traceback
    import numpy
    from IPython.display import publish_display_data
    MAX_TEXT, MAX_ITEMS, MAX_DATA_DEPTH = BOUNDS
CODEC
    function = get_ipython().user_ns.get(function_name)
    if not callable(function):
        publish_display_data({mime: json.dumps({"function": function_name, "missing": True})})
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
            tb = traceback.format_exception(type(exc), exc, exc.__traceback__.tb_next)
            results.append({"raised": {"ename": type(exc).__name__, "evalue": str(exc)[:500],
                                       "traceback": "".join(tb[-3:])[-2000:],
                                       "value_error": isinstance(exc, ValueError)}})
    publish_display_data({mime: json.dumps({"function": function_name, "results": results})})
'''.replace("CODEC", textwrap.indent(_CODEC_SOURCE, "    ")).replace("BOUNDS", repr((MAX_TEXT, MAX_ITEMS, MAX_DATA_DEPTH)))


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


def harness_source(function: str, cases: list[Case], token: str, codec: str = "numbers") -> str:
    """The harness cell for one function's cases, its outputs encoded with ``codec`` (one of :data:`CODECS`)."""
    payload = json.dumps([{"args": encode_value(list(c.args)), "kwargs": encode_value(c.kwargs)} for c in cases])
    name = f"__kinegrade_harness_{token}"
    return (_KERNEL_SOURCE.replace("TOKEN", token)
            + f"{name}({function!r}, {payload!r}, {mime_type(token)!r}, {MAX_ELEMENTS}, {_rich(codec)})\n"
            + f"del {name}\n")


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
            return [Missing(f"the notebook does not define a function named {function}: was it renamed, "
                            f"deleted, or defined in a cell that failed?")] * n_cases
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


@functools.lru_cache(maxsize=1)
def _codec() -> dict[str, Any]:
    codec: dict[str, Any] = {"numpy": np, "math": math, "MAX_TEXT": MAX_TEXT, "MAX_ITEMS": MAX_ITEMS,
                             "MAX_DATA_DEPTH": MAX_DATA_DEPTH}
    exec(_CODEC_SOURCE, codec)
    return codec


def call_in_process(function: Callable[..., Any], cases: list[Case], time_limit: float,
                    codec: str = "numbers") -> list[Any]:
    """What the harness would bring back for ``cases``, computed in the grader's own process.

    Only for trusted code (the masters, their mutants, the kit's own test functions): the values go
    through the same codec and JSON as in the kernel, so they are judged exactly as a student's are.
    Past ``time_limit`` seconds for all cases (main thread only), every case is :class:`Missing`.
    """
    rich = _rich(codec)
    codec_functions = _codec()
    results = []
    main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGALRM, _alarm) if main else None
    try:
        if main:
            signal.setitimer(signal.ITIMER_REAL, time_limit)
        for case in cases:
            sent = json.loads(json.dumps({"args": encode_value(list(case.args)), "kwargs": encode_value(case.kwargs)}))
            try:
                with np.errstate(all="ignore"):
                    value = function(*codec_functions["decode"](sent["args"]), **codec_functions["decode"](sent["kwargs"]))
                item = {"ok": codec_functions["encode"](value, MAX_ELEMENTS, 0, rich)}
            except _OutOfTime:
                raise
            except Exception as exc:  # trusted code: everything it raises is a case outcome
                item = {"raised": {"ename": type(exc).__name__, "evalue": str(exc)[:500], "traceback": "",
                                   "value_error": isinstance(exc, ValueError)}}
            results.append(_decode_result(json.loads(json.dumps(item)), rich))
    except _OutOfTime:
        return [Missing(f"ran past its time limit of {time_limit:g} s on its test cases")] * len(cases)
    finally:
        if main:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, previous)
    return results
