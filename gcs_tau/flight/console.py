"""What the operator sees during a flight: event lines and a live status line."""

from __future__ import annotations

import math
import sys
import time
from typing import TextIO


class Console:
    """Progress display and event lines on a text stream (stderr by default).

    On a terminal the status line is redrawn in place; otherwise a status line is
    printed every ``every`` wall seconds."""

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
        if self._live:
            self.stream.write("\r\033[K")
            self._live = False
        self.stream.write(text + "\n")
        self.stream.flush()

    def status(self, text: str, force: bool = False) -> None:
        """Show the status line (redrawn at most every 0.2 s on a terminal, every ``every`` s otherwise)."""
        if self.quiet:
            return
        now = time.monotonic()
        if self.tty:
            if force or now - self._last >= 0.2:
                self.stream.write("\r\033[K" + text)
                self.stream.flush()
                self._live = True
                self._last = now
        elif force or now - self._last >= self.every:
            self.stream.write(text + "\n")
            self.stream.flush()
            self._last = now

    def done(self) -> None:
        """End the live status line, if one is shown."""
        if self._live:
            self.stream.write("\n")
            self.stream.flush()
            self._live = False
