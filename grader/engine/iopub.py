"""What the kernel sends on iopub, made safe before nbclient and nbformat see it.

The kernel is the student's: a message may carry anything JSON can (dicts under non-JSON MIME types,
lists where strings belong, lone surrogates, nesting thousands deep, metadata of any shape), and a
student can send messages of their own. :func:`sanitize_message` rebuilds each message from an
allowlist, field by field: only the message types a notebook run needs, only well-formed MIME
bundles, only strings where strings belong, JSON only under JSON MIME types (application/json,
application/*+json) and only so deep, no metadata, no display ids. Whatever does not fit is dropped with a note.
Every string keeps only what UTF-8 can encode (lone surrogates become U+FFFD), so nothing the kernel
sent can break a writer later. :func:`sanitize_reply` does the same for the shell's execute reply. Pure functions.
"""
from __future__ import annotations

import re
from typing import Any

__all__ = ["sanitize_message", "sanitize_reply", "parent_id", "clean_text", "MAX_JSON_DEPTH"]

#: Deepest nesting kept in a JSON output; deeper ones are dropped.
MAX_JSON_DEPTH = 20
_MIME = re.compile(r"[A-Za-z0-9][\w.+-]{0,63}/[A-Za-z0-9][\w.+-]{0,127}")
_JSON_MIME = re.compile(r"application/(.*\+)?json")
_SURROGATE = re.compile(r"[\ud800-\udfff]")
_OUTPUTS = ("stream", "display_data", "execute_result", "error")
_CONTROL = ("status", "execute_input", "clear_output")


def clean_text(value: Any) -> str | None:
    """``value`` if it is a string, with lone surrogates (not encodable as UTF-8) replaced; else None."""
    if not isinstance(value, str):
        return None
    return _SURROGATE.sub("\ufffd", value)


def _clean_json(value: Any, depth: int = 0) -> tuple[bool, Any]:
    """(ok, value) for a JSON value: strings cleaned, keys strings, at most MAX_JSON_DEPTH deep."""
    if depth > MAX_JSON_DEPTH:
        return False, None
    if value is None or isinstance(value, (bool, int, float)):
        return True, value
    if isinstance(value, str):
        return True, clean_text(value)
    if isinstance(value, list):
        items = [_clean_json(v, depth + 1) for v in value]
        return all(ok for ok, _ in items), [v for _, v in items]
    if isinstance(value, dict):
        pairs = {k: _clean_json(v, depth + 1) for k, v in value.items()}
        return (all(isinstance(k, str) for k in value) and all(ok for ok, _ in pairs.values()),
                {clean_text(k): v for k, (_, v) in pairs.items() if isinstance(k, str)})
    return False, None


def _is_json_mime(mime: str) -> bool:
    return _JSON_MIME.fullmatch(mime) is not None  # nbformat's own rule for JSON-valued MIME types


#: MIME types a note may name; any other is the kernel's own string, which could carry data out.
_NAMED_MIMES = frozenset({"text/plain", "text/html", "text/markdown", "text/latex", "image/png", "image/jpeg",
                          "image/svg+xml", "application/json", "application/javascript", "application/pdf"})


def _named(mime: str) -> str:
    return mime if mime in _NAMED_MIMES else "a MIME type of its own"


def _clean_bundle(data: Any, dropped: list[str]) -> dict[str, Any]:
    if not isinstance(data, dict):
        dropped.append(f"an output whose data is {type(data).__name__}, not a MIME bundle")
        return {}
    bundle = {}
    for mime, value in data.items():
        if not isinstance(mime, str) or not _MIME.fullmatch(mime):
            dropped.append("an output under a malformed MIME type")
            continue
        if _is_json_mime(mime):
            ok, value = _clean_json(value)
            if not ok:
                dropped.append(f"JSON under {_named(mime)} that is not plain JSON or nested over {MAX_JSON_DEPTH} deep")
                continue
        elif isinstance(value, list) and all(isinstance(v, str) for v in value):
            value = clean_text("".join(value))
        elif isinstance(value, str):
            value = clean_text(value)
        else:
            dropped.append(f"{type(value).__name__} under {_named(mime)}, where only text belongs")
            continue
        bundle[mime] = value
    return bundle


def _count(value: Any) -> int | None:
    return value if isinstance(value, int) and not isinstance(value, bool) and 0 <= value < 2**31 else None


def _content(kind: str, content: dict[str, Any], dropped: list[str]) -> dict[str, Any] | None:
    if kind == "status":
        state = clean_text(content.get("execution_state"))
        return {"execution_state": state} if state else None
    if kind == "execute_input":
        return {"execution_count": _count(content.get("execution_count"))}
    if kind == "clear_output":
        return {"wait": content.get("wait") is True}
    if kind == "stream":
        text = clean_text(content.get("text"))
        if text is None:
            dropped.append("a stream output without text")
            return None
        return {"name": "stderr" if content.get("name") == "stderr" else "stdout", "text": text}
    if kind == "error":
        traceback = content.get("traceback")
        lines = [clean_text(line) or "" for line in traceback] if isinstance(traceback, list) else []
        return {"ename": clean_text(content.get("ename")) or "Error",
                "evalue": clean_text(content.get("evalue")) or "", "traceback": lines}
    # display_data, execute_result: metadata and display ids are dropped (nothing here reads them)
    out: dict[str, Any] = {"data": _clean_bundle(content.get("data"), dropped), "metadata": {}}
    if kind == "execute_result":
        out["execution_count"] = _count(content.get("execution_count"))
    return out


def sanitize_message(msg: Any) -> tuple[dict[str, Any] | None, list[str]]:
    """A rebuilt message that nbclient can process and nbformat will accept, or None when nothing of
    it is kept; plus notes on what was dropped."""
    dropped: list[str] = []
    if not isinstance(msg, dict):
        return None, ["a message that is not a JSON object"]
    header: dict[str, Any] = msg["header"] if isinstance(msg.get("header"), dict) else {}
    parent: dict[str, Any] = msg["parent_header"] if isinstance(msg.get("parent_header"), dict) else {}
    kind = msg.get("msg_type", header.get("msg_type"))
    if kind not in _OUTPUTS + _CONTROL:
        return None, []  # comms, widgets, display updates: a graded run needs none of them
    content = msg.get("content")
    if not isinstance(content, dict):
        return None, [f"a {kind} message without content"]
    clean = _content(kind, content, dropped)
    if clean is None:
        return None, dropped
    parent_id = parent.get("msg_id")
    return ({"msg_type": kind, "header": {"msg_type": kind, "msg_id": clean_text(header.get("msg_id")) or ""},
             "parent_header": {"msg_id": parent_id if isinstance(parent_id, str) else None},
             "metadata": {}, "content": clean, "buffers": []}, dropped)


def parent_id(msg: Any) -> str | None:
    """The id of the request ``msg`` answers, or None when it names none (or not as a string)."""
    parent = msg.get("parent_header") if isinstance(msg, dict) else None
    value = parent.get("msg_id") if isinstance(parent, dict) else None
    return value if isinstance(value, str) else None


def sanitize_reply(msg: Any, msg_id: str) -> dict[str, Any]:
    """The execute reply to request ``msg_id`` as nbclient reads it: only its status (``ok``, ``error``
    or ``aborted``; anything else counts as ``error``) and its execution count."""
    content = msg.get("content") if isinstance(msg, dict) else None
    content = content if isinstance(content, dict) else {}
    status = content.get("status")
    return {"msg_type": "execute_reply", "header": {"msg_type": "execute_reply"}, "parent_header": {"msg_id": msg_id},
            "metadata": {}, "content": {"status": status if status in ("ok", "error", "aborted") else "error",
                                        "execution_count": _count(content.get("execution_count"))}}
