"""What the operator sees during a flight: event lines and a live status line."""

from __future__ import annotations

import math
import sys
import time
from typing import TextIO


class Console:
    """Progress display and event lines on a text stream (stderr by default).

    On a terminal the status line is redrawn in place; otherwise a status line is
    printed every ``every`` wall seconds. A stream that fails (the terminal or ``| tee``
    gone after a Ctrl-C) silences the console instead of stopping the flight: the events
    still reach the flight log."""

    def __init__(self, stream: TextIO | None = None, every: float = 2.0, quiet: bool = False) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.every = every
        self.quiet = quiet
        self._last = -math.inf
        self._live = False

    def line(self, text: str) -> None:
        """Print one line (clearing the status line first)."""
        if self.quiet:
            return
        self._write(("\r\033[K" if self._live else "") + text + "\n")
        self._live = False

    def status(self, text: str, force: bool = False) -> None:
        """Show the status line (redrawn at most every 0.2 s on a terminal, every ``every`` s otherwise)."""
        if self.quiet:
            return
        now = time.monotonic()
        if self.tty:
            if force or now - self._last >= 0.2:
                self._write("\r\033[K" + text)
                self._live = True
                self._last = now
        elif force or now - self._last >= self.every:
            self._write(text + "\n")
            self._last = now

    def done(self) -> None:
        """End the live status line, if one is shown."""
        if self._live:
            self._write("\n")
            self._live = False

    def _write(self, text: str) -> None:
        if self.quiet:
            return
        try:
            self.stream.write(text)
            self.stream.flush()
        except (OSError, ValueError):  # a closed pipe or file: nobody reads it any more
            self.quiet = True
