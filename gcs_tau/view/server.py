"""The fleet view's web server: the standard library's ``http.server`` in a daemon thread, read-only.

Routes (GET only; anything else is refused by ``http.server`` with 501): ``/`` the page,
``/plotly.min.js`` plotly's JavaScript from the installed package (nothing from the
network), ``/layout.json`` and ``/state.json`` the source's
:meth:`~gcs_tau.view.state.ViewState.layout` and :meth:`~gcs_tau.view.state.ViewState.snapshot`
(once; for tools and tests), ``/events`` the snapshots pushed as server-sent events
(:mod:`gcs_tau.view.stream`: what the page reads, one long-lived answer per open page).
The page commands nothing: no route changes anything anywhere.

Bound to a loopback address it answers anyone on this machine; bound to any other address
it needs ``?token=TOKEN`` on every request (403 otherwise; the token is printed on the
console with the address, and the page passes it on to its JSON requests).
"""

from __future__ import annotations

import ipaddress
import json
import secrets
import socket
import threading
from functools import cache
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any
from urllib.parse import parse_qs, urlsplit

from gcs_tau.core.errors import InputError
from gcs_tau.view.page import page_html
from gcs_tau.view.state import ViewState
from gcs_tau.view.stream import stream

DEFAULT_HOST = "127.0.0.1"


def is_loopback(host: str) -> bool:
    """True for ``localhost`` and loopback addresses (127.0.0.0/8, ::1)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def parse_bind(text: str, option: str = "--port") -> tuple[str, int]:
    """``[HOST:]PORT`` -> (host, port); host 127.0.0.1 when omitted, ``[::1]:PORT`` for IPv6; port 0
    picks a free one. ``InputError`` naming ``option`` otherwise."""
    host, sep, port = text.rpartition(":")
    if not sep:
        host, port = DEFAULT_HOST, text
    host = host.strip("[]") or DEFAULT_HOST
    if not port.isdigit() or not 0 <= int(port) <= 65535:
        raise InputError(f"{option}: expected [HOST:]PORT with PORT 0-65535, got {text!r}")
    return host, int(port)


def token_for(host: str) -> str | None:
    """The token a server bound to ``host`` requires: None on a loopback address, a fresh random one elsewhere."""
    return None if is_loopback(host) else secrets.token_urlsafe(16)


def listen(host: str, port: int) -> socket.socket:
    """A socket listening on ``host:port`` (port 0: a free one; IPv6 for a host with a ``:``); ``OSError``
    when it cannot. The fly command makes it in the flight's process and hands it to the view's process."""
    sock = socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET, socket.SOCK_STREAM)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as http.server does
        sock.bind((host, port))
        sock.listen(64)
    except BaseException:
        sock.close()
        raise
    return sock


def view_url(host: str, port: int, token: str | None) -> str:
    """The page's address on ``host:port`` (with ``token`` when one is needed)."""
    shown = f"[{host}]" if ":" in host else host
    return f"http://{shown}:{port}/" + (f"?token={token}" if token else "")


@cache
def _plotly_js() -> bytes:
    from plotly.offline import get_plotlyjs

    return str(get_plotlyjs()).encode("utf-8")


class ViewServer:
    """Serve ``source`` on ``host:port`` (port 0: a free one), or on the listening socket ``sock`` when
    given, from a daemon thread until :meth:`stop`.

    ``token`` is required on every request when given; :func:`ViewServer.for_address`
    makes one for a non-loopback address. Use as a context manager or call :meth:`stop`."""

    def __init__(self, source: ViewState, host: str = DEFAULT_HOST, port: int = 0, token: str | None = None,
                 sock: socket.socket | None = None) -> None:
        self.source, self.token = source, token
        self.stopping = threading.Event()
        """Set by :meth:`stop`: the open event streams end."""
        server = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, format: str, *args: Any) -> None:
                pass  # quiet: the console belongs to the command

            def do_GET(self) -> None:
                server._answer(self)

        self.httpd = ThreadingHTTPServer((host, port), Handler, bind_and_activate=False)
        self.httpd.socket.close()
        self.httpd.socket = listen(host, port) if sock is None else sock
        self.httpd.server_address = self.httpd.socket.getsockname()
        self.httpd.daemon_threads = True
        self.thread = threading.Thread(target=self.httpd.serve_forever, kwargs={"poll_interval": 0.2},
                                       name="gcs-tau-view", daemon=True)

    @classmethod
    def for_address(cls, source: ViewState, host: str, port: int) -> ViewServer:
        """A server on ``host:port``, with :func:`token_for` ``host``."""
        return cls(source, host, port, token_for(host))

    @property
    def address(self) -> tuple[str, int]:
        host, port = self.httpd.server_address[:2]
        return str(host), int(port)

    @property
    def url(self) -> str:
        """The page's address (with the token when one is needed)."""
        return view_url(*self.address, self.token)

    def start(self) -> ViewServer:
        self.thread.start()
        return self

    def stop(self) -> None:
        """Stop serving, end the event streams and close the socket (waits for the serving thread)."""
        self.stopping.set()
        if self.thread.is_alive():
            self.httpd.shutdown()
            self.thread.join(timeout=5.0)
        self.httpd.server_close()

    def __enter__(self) -> ViewServer:
        return self.start()

    def __exit__(self, *exc: Any) -> None:
        self.stop()

    def _answer(self, h: BaseHTTPRequestHandler) -> None:
        parts = urlsplit(h.path)
        if self.token is not None:
            given = parse_qs(parts.query).get("token", [""])[0]
            if not secrets.compare_digest(given.encode(), self.token.encode()):
                self._send(h, 403, "text/plain; charset=utf-8", b"403: this view needs the token printed on the console\n")
                return
        try:
            if parts.path == "/":
                self._send(h, 200, "text/html; charset=utf-8", page_html().encode("utf-8"))
            elif parts.path == "/plotly.min.js":
                self._send(h, 200, "application/javascript; charset=utf-8", _plotly_js(), cache=True)
            elif parts.path == "/layout.json":
                self._send(h, 200, "application/json", json.dumps(self.source.layout(), allow_nan=False).encode())
            elif parts.path == "/state.json":
                self._send(h, 200, "application/json", json.dumps(self.source.snapshot(), allow_nan=False).encode())
            elif parts.path == "/events":
                stream(h, self.source.snapshot, self.stopping)
            else:
                self._send(h, 404, "text/plain; charset=utf-8", b"404: not here\n")
        except (BrokenPipeError, ConnectionResetError, TimeoutError):
            pass  # the page went away mid-answer

    @staticmethod
    def _send(h: BaseHTTPRequestHandler, code: int, kind: str, body: bytes, cache: bool = False) -> None:
        h.send_response(code)
        h.send_header("Content-Type", kind)
        h.send_header("Content-Length", str(len(body)))
        h.send_header("Cache-Control", "max-age=3600" if cache else "no-store")
        h.send_header("X-Content-Type-Options", "nosniff")
        h.end_headers()
        h.wfile.write(body)
