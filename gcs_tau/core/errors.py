"""Error types shared by every module, and how an error message quotes a bad value.

``InputError`` is raised for bad user input (mission YAML, plan files, connection
strings, command-line values, malformed MAVLink traffic). The CLI prints its message
and exits with code 2, without a traceback. :func:`quoted` is what such a message shows
of the value it rejects: a bounded repr, cheap even for a huge or alias-shared structure.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from typing import Any

from gcs_tau.core.limits import MAX_LISTED, MAX_QUOTE_CHARS


class InputError(Exception):
    """Bad user input. ``str(err)`` names the field/line and what was expected."""


class FlightAborted(Exception):
    """A flight was aborted; ``reason`` says why."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


def listed(items: Sequence[str], sep: str = "\n  ", limit: int = MAX_LISTED) -> str:
    """The first ``limit`` of ``items`` joined with ``sep``, and how many more there are: an
    error never lists thousands of problems (a mission of 1,000 vehicles in one spot)."""
    shown = [quoted_text(x) for x in items[:limit]]
    if len(items) > limit:
        shown.append(f"... and {len(items) - limit} more")
    return sep.join(shown)


def quoted_text(text: str, limit: int = 400) -> str:
    """``text`` cut to ``limit`` characters (``...`` marks the cut)."""
    return text if len(text) <= limit else text[:limit] + "..."


def quoted(value: Any, limit: int = MAX_QUOTE_CHARS) -> str:
    """``repr(value)`` cut to about ``limit`` characters (``...`` marks the cut).

    The work is bounded by ``limit``, not by the size of ``value``: containers are walked
    lazily and only as far as the text shown, strings and bytes are cut before their repr,
    and an integer too long to print is described by its size.
    """
    out: list[str] = []
    n = 0
    for piece in _pieces(value, 0):
        out.append(piece)
        n += len(piece)
        if n > limit:
            return "".join(out)[:limit] + "..."
    return "".join(out)


def _pieces(x: Any, depth: int) -> Iterator[str]:
    if depth > 8:
        yield "..."
    elif isinstance(x, str):
        yield repr(x[: MAX_QUOTE_CHARS + 1])
    elif isinstance(x, (bytes, bytearray)):
        yield repr(bytes(x[: MAX_QUOTE_CHARS + 1]))
    elif isinstance(x, bool) or x is None:
        yield repr(x)
    elif isinstance(x, int):
        yield repr(x) if x.bit_length() <= 200 else f"<an integer of about {int(x.bit_length() * 0.30103) + 1} digits>"
    elif isinstance(x, Mapping):
        yield "{"
        for i, (k, v) in enumerate(x.items()):
            if i:
                yield ", "
            yield from _pieces(k, depth + 1)
            yield ": "
            yield from _pieces(v, depth + 1)
        yield "}"
    elif isinstance(x, (list, tuple, set, frozenset)):
        yield "[" if isinstance(x, list) else "("
        for i, v in enumerate(x):
            if i:
                yield ", "
            yield from _pieces(v, depth + 1)
        yield "]" if isinstance(x, list) else ")"
    else:
        yield repr(x)[: MAX_QUOTE_CHARS + 1]
