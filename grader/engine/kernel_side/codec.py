"""The value codec, kernel side: a case's arguments decoded from JSON data, a returned value encoded as JSON data.

Pasted into the token-named harness function in the student's kernel (see ``kernel_side/__init__.py``) and
imported by the grader for trusted code, so that both encode alike. Arguments arrive as JSON with arrays as
``{"__ndarray__": nested lists}``. A value leaves as one of ``{"t": "none" | "bool" | "tuple" | "array" |
"opaque"}`` (and, with ``rich``, the ``"data"`` codec's ``"str" | "dict" | "list"``), non-finite numbers as
their ``repr``; ``engine/harness.py`` decodes it with bounds.
"""
import math
from typing import Any

import numpy

#: Bounds of the ``"data"`` codec: characters of one string, items of one list or dict, nesting depth.
MAX_TEXT, MAX_ITEMS, MAX_DATA_DEPTH = 10_000, 10_000, 6


def decode(v: Any) -> Any:
    """A case's argument from its JSON data: ``{"__ndarray__": ...}`` as a float array, containers item by item."""
    if isinstance(v, dict) and "__ndarray__" in v:
        array = numpy.array(v["__ndarray__"], dtype=float)
        return array.reshape(v["shape"]) if "shape" in v else array
    if isinstance(v, dict):
        return {k: decode(x) for k, x in v.items()}
    if isinstance(v, list):
        return [decode(x) for x in v]
    return v


def encode(value: Any, max_elements: int, depth: int = 0, rich: bool = False) -> dict[str, Any]:
    """A returned value as JSON data: at most ``max_elements`` numbers, tuples of at most 8 items, nested at
    most 3 deep (``MAX_DATA_DEPTH`` with ``rich``, which also carries strings, dicts and lists)."""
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
