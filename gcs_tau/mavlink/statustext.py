"""STATUSTEXT texts joined: MAVLink 2 sends a text longer than 50 characters as several
STATUSTEXTs with one nonzero ``id`` and ``chunk_seq`` 0, 1, ...; the last chunk is shorter than 50
characters (or ends with a NUL). ``id`` 0 is a text of one message."""

from __future__ import annotations

from typing import Any

CHUNK = 50
"""Characters of one STATUSTEXT's ``text``."""


class StatusTexts:
    """Whole texts of one vehicle, in arrival order (``texts``); a handler on its link."""

    def __init__(self, link: Any) -> None:
        self.link = link
        self.texts: list[str] = []
        self._parts: dict[int, dict[int, str]] = {}
        link.handlers.append(self._on_message)

    def close(self) -> None:
        """Stop listening on the link."""
        if self._on_message in self.link.handlers:
            self.link.handlers.remove(self._on_message)

    def _on_message(self, _link: Any, msg: Any) -> None:
        if msg.get_type() != "STATUSTEXT":
            return
        raw = msg.text if isinstance(msg.text, str) else bytes(msg.text).decode("ascii", "replace")
        text = raw.split("\x00", 1)[0]
        tid = int(getattr(msg, "id", 0) or 0)
        if tid == 0:
            self.texts.append(text)
            return
        parts = self._parts.setdefault(tid, {})
        parts[int(getattr(msg, "chunk_seq", 0))] = text
        if len(text) < CHUNK or "\x00" in raw:
            n = max(parts) + 1
            self.texts.append("".join(parts.get(i, "") for i in range(n)))
            del self._parts[tid]
