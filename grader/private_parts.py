"""Other packages' private parts the kit depends on, each declared on the function that uses it.

A few members of nbclient, jupyter_client and the standard library are overridden, called or read by
the kit although their packages do not promise to keep them (a leading underscore, or an attribute
their documentation does not name). An upgrade could change one silently: an override whose base is
renamed is never called again, and the guard it held is gone. So each use is declared on the code
that makes it, with this module's decorators:

- :func:`overrides_private` on a method that overrides one, naming the package's members that call it;
- :func:`uses_private` on a function that calls or reads one.

``tests/test_private_parts.py`` reads every declaration. It checks that each member still exists, with
the parameters the kit's code has (or, for a read, the type of value it expects), that the package's own
code still calls each member the kit overrides, and that the package is pinned in ``pyproject.toml``
to the versions tested. It also walks the kit's classes and source for every override of another
package's private member and every private attribute used, and fails on one not declared.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal, TypeVar

__all__ = ["PrivatePart", "overrides_private", "uses_private", "declared"]

_F = TypeVar("_F", bound=Callable[..., object])
#: The attribute of a function that holds its declarations.
_ATTRIBUTE = "__kinegrade_private_parts__"


@dataclass(frozen=True)
class PrivatePart:
    """One private member of another package and how the kit uses it.

    ``target`` is its dotted path, module first (``"nbclient.client.NotebookClient._async_poll_for_reply"``).
    ``called_from`` (overrides): the package's own members that call it; without those calls the
    override is dead. ``params`` (calls): the parameters after ``self`` the kit passes, by name.
    ``value_types`` (reads): the types of value the kit's code handles.
    """

    target: str
    how: Literal["overrides", "calls", "reads"]
    why: str
    called_from: tuple[str, ...] = ()
    params: tuple[str, ...] = ()
    value_types: tuple[type, ...] = ()

    @property
    def member(self) -> str:
        """The member's own name (the last part of ``target``)."""
        return self.target.rpartition(".")[2]


def _declare(function: _F, part: PrivatePart) -> _F:
    setattr(function, _ATTRIBUTE, (*declared(function), part))
    return function


def overrides_private(target: str, *, called_from: tuple[str, ...], why: str) -> Callable[[_F], _F]:
    """Declare that the decorated method overrides the private member ``target`` (see :class:`PrivatePart`)."""
    return lambda function: _declare(function, PrivatePart(target, "overrides", why, called_from=called_from))


def uses_private(target: str, *, how: Literal["calls", "reads"], why: str, params: tuple[str, ...] = (),
                 value_types: tuple[type, ...] = ()) -> Callable[[_F], _F]:
    """Declare that the decorated function calls or reads the private member ``target``."""
    return lambda function: _declare(function, PrivatePart(target, how, why, params=params, value_types=value_types))


def declared(function: object) -> tuple[PrivatePart, ...]:
    """What ``function`` declared (none for anything else)."""
    parts = getattr(function, _ATTRIBUTE, ())
    return parts if isinstance(parts, tuple) else ()
