"""JSON read for the user's files (plans, flight summaries), within the limits of :mod:`gcs_tau.core.limits`.

Python's ``json`` accepts what JSON does not (``NaN``, ``Infinity``, ``1e400`` read as
infinity), keeps the last of duplicate keys silently, and fails with errors other than ``JSONDecodeError`` on hostile input (an
integer of 5,000 digits, arrays nested 10,000 deep). :func:`parse_json` turns every one of
these into an :class:`~gcs_tau.core.errors.InputError` naming the source (and the line
where it can): nesting and integer sizes are checked before or while parsing, never after.
"""

from __future__ import annotations

import json
import os
import re
from typing import Any

import numpy as np

from gcs_tau.core.errors import InputError, quoted
from gcs_tau.core.fileio import read_text_file
from gcs_tau.core.limits import MAX_INT_DIGITS, MAX_NESTING

_STRING = re.compile(r'"(?:[^"\\]|\\.)*"', re.DOTALL)


class _Refused(Exception):
    """A JSON value the reader refuses (non-finite number, integer too long)."""


def _parse_int(text: str) -> int:
    if len(text.lstrip("-")) > MAX_INT_DIGITS:
        raise _Refused(f"an integer of {len(text.lstrip('-'))} digits (at most {MAX_INT_DIGITS})")
    return int(text)


def _parse_float(text: str) -> float:
    value = float(text)
    if value in (float("inf"), float("-inf")):
        raise _Refused(f"{quoted(text)} is out of the range of a double (a finite number is expected)")
    return value


def _parse_constant(name: str) -> Any:
    raise _Refused(f"{name} is not a JSON number (finite numbers only)")


def _object(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in pairs:
        if k in out:
            raise _Refused(f"duplicate key {quoted(k)} in an object (JSON keeps the last one silently)")
        out[k] = v
    return out


def nesting_depth(text: str) -> int:
    """Deepest nesting of ``[`` / ``{`` in the JSON ``text`` (strings skipped); linear time."""
    bare = _STRING.sub('""', text).encode("utf-8", "surrogatepass")
    deepest = level = 0
    chunk = 1 << 20
    for i in range(0, len(bare), chunk):
        b = np.frombuffer(bare, dtype=np.uint8, count=min(chunk, len(bare) - i), offset=i)
        step = ((b == ord("[")) | (b == ord("{"))).astype(np.int32) - ((b == ord("]")) | (b == ord("}")))
        run = np.cumsum(step) + level
        deepest = max(deepest, int(run.max(initial=level)))
        level = int(run[-1]) if len(run) else level
    return deepest


def parse_json(text: str, source: str) -> Any:
    """The JSON document of ``text``; ``InputError`` naming ``source`` for anything not
    plain JSON within the limits (nesting, integer digits, finite numbers, unique keys)."""
    depth = nesting_depth(text)
    if depth > MAX_NESTING:
        raise InputError(f"{source}: lists/objects nested {depth} deep; at most {MAX_NESTING} levels")
    try:
        return json.loads(text, parse_int=_parse_int, parse_float=_parse_float, parse_constant=_parse_constant,
                          object_pairs_hook=_object)
    except json.JSONDecodeError as err:
        raise InputError(f"{source}: not valid JSON at line {err.lineno}, column {err.colno}: {err.msg}") from None
    except _Refused as err:
        raise InputError(f"{source}: not valid JSON: {err}") from None
    except RecursionError:  # pragma: no cover - the nesting check comes first
        raise InputError(f"{source}: lists/objects nested too deep") from None


def read_json_file(path: str | os.PathLike[str], what: str, max_bytes: int) -> tuple[str, Any]:
    """``(text, document)`` of the ``what`` JSON file at ``path`` (:func:`read_text_file`, :func:`parse_json`)."""
    text = read_text_file(path, what, max_bytes)
    return text, parse_json(text, str(path))
