"""Small words for messages: plurals said right ("1 student", "2 students")."""
from __future__ import annotations

__all__ = ["plural", "count"]


def plural(n: int, word: str, many: str | None = None) -> str:
    """``word`` for one, ``many`` (default: ``word + "s"``) otherwise."""
    return word if n == 1 else (many or word + "s")


def count(n: int, word: str, many: str | None = None) -> str:
    """``"1 student"``, ``"3 students"``."""
    return f"{n} {plural(n, word, many)}"
