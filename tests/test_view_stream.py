"""The fleet view's push (``/events``, server-sent events) without a browser: a raw loopback client reads the
stream, reconnects, and, reading slowly, gets the newest snapshot rather than a backlog."""

from __future__ import annotations

import json
import socket
import time
from collections.abc import Iterator
from typing import Any

import pytest

from gcs_tau.view import stream
from gcs_tau.view.server import ViewServer

READ_TIMEOUT_S = 10.0
"""Wall s a client waits for the next bytes of the stream before the test fails."""


class Counter:
    """A source whose snapshot is whatever the test set (``n``), padded with ``pad`` bytes."""

    def __init__(self, pad: int = 0) -> None:
        self.n, self.pad, self.looks = 1, "x" * pad, 0

    def layout(self) -> dict[str, Any]:
        return {"ids": []}

    def snapshot(self) -> dict[str, Any]:
        self.looks += 1
        return {"n": self.n, "pad": self.pad}


class Client:
    """A raw HTTP client of ``/events`` (``rcvbuf``: its socket's receive buffer, None: the system's)."""

    def __init__(self, port: int, query: str = "", rcvbuf: int | None = None) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        if rcvbuf is not None:
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
        self.sock.settimeout(READ_TIMEOUT_S)
        self.sock.connect(("127.0.0.1", port))
        self.sock.sendall(f"GET /events{query} HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n".encode())
        self.buf, self.retry = b"", None
        head = self._until(b"\r\n\r\n").decode()
        self.status = int(head.split()[1])
        self.headers = head.lower()

    def _until(self, end: bytes) -> bytes:
        while end not in self.buf:
            chunk = self.sock.recv(1 << 16)
            if not chunk:
                raise EOFError
            self.buf += chunk
        part, self.buf = self.buf.split(end, 1)
        return part

    def events(self) -> Iterator[dict[str, Any]]:
        """The data of each event, in order (comments skipped; a ``retry:`` field kept in :attr:`retry`)."""
        while True:
            block = self._until(b"\n\n").decode()
            self.retry = next((int(line[7:]) for line in block.split("\n") if line.startswith("retry: ")), self.retry)
            data = [line[6:] for line in block.split("\n") if line.startswith("data: ")]
            if data:
                yield json.loads("\n".join(data))

    def close(self) -> None:
        self.sock.close()


@pytest.fixture
def fast(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(stream, "STREAM_PERIOD", 0.01)


def test_the_stream_pushes_each_new_snapshot_once_and_ends_with_the_server(fast: None) -> None:
    source = Counter()
    with ViewServer(source, "127.0.0.1", 0) as server:
        client = Client(server.address[1])
        assert client.status == 200 and "content-type: text/event-stream" in client.headers
        events = client.events()
        assert next(events)["n"] == 1
        looked = source.looks
        while source.looks < looked + 5:  # several looks at an unchanged source: nothing sent
            time.sleep(0.01)
        source.n = 2
        assert next(events)["n"] == 2  # the next event is the change, not a repeat of n = 1
    with pytest.raises(EOFError):  # the server stopped: the stream ended
        next(events)
    client.close()


def test_a_page_that_reconnects_gets_the_current_snapshot_at_once_and_needs_the_token(fast: None) -> None:
    source = Counter()
    with ViewServer(source, "127.0.0.1", 0, token="s3cret") as server:
        port = server.address[1]
        assert Client(port).status == 403 and Client(port, "?token=wrong").status == 403
        first = Client(port, "?token=s3cret")
        assert next(first.events())["n"] == 1
        assert first.retry == stream.RETRY_MS  # how long the browser waits before it reconnects
        first.close()  # the connection breaks; the browser's EventSource connects again
        source.n = 7
        again = Client(port, "?token=s3cret")
        assert next(again.events())["n"] == 7
        again.close()


def test_a_slow_reader_gets_the_newest_snapshot_not_a_backlog(fast: None) -> None:
    source = Counter(pad=200_000)  # an event larger than the socket buffers on both ends
    with ViewServer(source, "127.0.0.1", 0) as server:
        client = Client(server.address[1], rcvbuf=16 * 1024)
        events = client.events()
        assert next(events)["n"] == 1
        for n in range(2, 22):  # the reader reads nothing while the source moves on 20 times
            source.n = n
            looked = source.looks
            deadline = time.monotonic() + 0.02
            while source.looks == looked and time.monotonic() < deadline:
                time.sleep(0.005)
        source.n = 1000
        seen = []
        for _ in range(10):
            seen.append(next(events)["n"])
            if seen[-1] == 1000:
                break
        client.close()
    assert seen[-1] == 1000  # the newest came
    assert len(seen) <= 3, seen  # after at most the one or two stale events the buffers held
