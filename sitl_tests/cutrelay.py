"""A TCP relay between ``gcs-tau fly`` and one ArduCopter SITL's port that drops every byte for a
while but keeps both TCP ends open (not a test module): ArduCopter SITL stops its clock whenever its
client leaves, so a cut link must stay connected. Loopback only; bounded; closed by the test."""

from __future__ import annotations

import contextlib
import json
import socket
import threading
import time
from pathlib import Path


class CutRelay:
    """Listens on a free loopback port (:attr:`url`), relays one client to ``127.0.0.1:target``;
    between :meth:`cut` and its end every byte read either way is dropped (counted in ``dropped``)."""

    def __init__(self, target: int) -> None:
        self.target = target
        self.server = socket.create_server(("127.0.0.1", 0))
        self.port = self.server.getsockname()[1]
        self.cut_from = self.cut_until = 0.0
        self.dropped = 0
        self.stopped = threading.Event()
        self._socks: list[socket.socket] = []
        self._threads = [threading.Thread(target=self._accept, daemon=True)]
        self._threads[0].start()

    @property
    def url(self) -> str:
        return f"tcp:127.0.0.1:{self.port}"

    def cut(self, after: float, seconds: float) -> None:
        """Drop every byte from ``after`` s from now, for ``seconds``."""
        self.cut_from = time.monotonic() + after
        self.cut_until = self.cut_from + seconds

    def _accept(self) -> None:
        self.server.settimeout(0.5)
        while not self.stopped.is_set():
            try:
                client, _ = self.server.accept()
            except OSError:
                continue
            vehicle = socket.create_connection(("127.0.0.1", self.target), timeout=10)
            self._socks += [client, vehicle]
            for a, b in ((client, vehicle), (vehicle, client)):
                t = threading.Thread(target=self._pump, args=(a, b), daemon=True)
                t.start()
                self._threads.append(t)
            return

    def _pump(self, src: socket.socket, dst: socket.socket) -> None:
        src.settimeout(0.5)
        while not self.stopped.is_set():
            try:
                data = src.recv(65536)
            except TimeoutError:
                continue
            except OSError:
                return
            if not data:
                return
            now = time.monotonic()
            if self.cut_from <= now < self.cut_until:
                self.dropped += len(data)
                continue
            with contextlib.suppress(OSError):
                dst.sendall(data)

    def close(self) -> None:
        self.stopped.set()
        for s in [self.server, *self._socks]:
            with contextlib.suppress(OSError):
                s.close()
        for t in self._threads:
            t.join(timeout=2)


def cut_after_mission_start(relay: CutRelay, log: Path, after: float, seconds: float, timeout: float = 400.0) -> threading.Thread:
    """Watch ``log/events.jsonl`` and cut ``relay`` ``after`` s after the event "mission start", for ``seconds``."""
    def watch() -> None:
        end = time.monotonic() + timeout
        while time.monotonic() < end and not relay.stopped.is_set():
            with contextlib.suppress(OSError, ValueError):
                for line in (log / "events.jsonl").read_text().splitlines():
                    if json.loads(line).get("event") == "mission start":
                        relay.cut(after, seconds)
                        return
            time.sleep(0.05)

    t = threading.Thread(target=watch, daemon=True)
    t.start()
    return t
