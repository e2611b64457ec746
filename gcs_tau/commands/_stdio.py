"""Standard output once its reader is gone (``| head``, a closed ``tee``)."""

from __future__ import annotations

import contextlib
import os
import sys


def detach_stdout() -> None:
    """Point stdout at /dev/null after its reader went away (later writes and the final flush succeed)."""
    with contextlib.suppress(OSError, ValueError):
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
