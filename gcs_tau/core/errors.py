"""Error types shared by every module.

``InputError`` is raised for bad user input (mission YAML, plan files, connection
strings, command-line values, malformed MAVLink traffic). The CLI prints its message
and exits with code 2, without a traceback.
"""

from __future__ import annotations


class InputError(Exception):
    """Bad user input. ``str(err)`` names the field/line and what was expected."""


class FlightAborted(Exception):
    """A flight was aborted; ``reason`` says why."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason
