"""MAVLink FTP (FILE_TRANSFER_PROTOCOL): the payload's layout, and a small client over a :class:`VehicleLink`.

The payload (251 bytes, little-endian; MAVLink's *File Transfer Protocol* page and ArduPilot's
``GCS_FTP.cpp``): ``seq`` u16, ``session`` u8, ``opcode`` u8, ``size`` u8 (bytes of ``data``
used), ``req_opcode`` u8 (in a reply: the request's opcode), ``burst_complete`` u8, padding u8,
``offset`` u32, ``data`` 239 bytes. A reply carries the request's ``seq`` + 1; a request sent
again with the same ``seq`` gets the same reply (the server keeps its last one), so a lost
reply is retried safely. A Nack's ``data[0]`` is an error code (:data:`ERRORS`).

:class:`FtpClient` does one request at a time and waits for its reply by pumping the links
(the hub's ``wait_until``), so the rest of the fleet's traffic is handled meanwhile. It uses the
operations ArduPilot's server and gcs-tau's simulated one both implement: ResetSessions,
OpenFileRO, ReadFile, CreateFile, WriteFile, TerminateSession, RemoveFile, ListDirectory,
CalcFileCRC32 (the file's :func:`ap_crc32` computed by the vehicle: one request tells whether a
file on board is what would be written, without reading it over the link).
"""

from __future__ import annotations

import struct
import time
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from gcs_tau.mavlink.dialect import mavlink

DATA_MAX = 239
"""Bytes of ``data`` in one payload."""
_HEAD = struct.Struct("<HBBBBBxI")

OP_NONE, OP_TERMINATE, OP_RESET, OP_LIST, OP_OPEN_RO, OP_READ, OP_CREATE, OP_WRITE, OP_REMOVE = 0, 1, 2, 3, 4, 5, 6, 7, 8
OP_CRC32 = 14
"""CalcFileCRC32: the path in ``data``; the Ack's ``data`` is the file's :func:`ap_crc32`, 4 bytes little-endian."""
OP_ACK, OP_NACK = 128, 129
ERR_FAIL, ERR_EOF, ERR_UNKNOWN_COMMAND, ERR_FILE_NOT_FOUND = 1, 6, 7, 10
ERRORS = {0: "none", 1: "failed", 2: "failed (errno)", 3: "invalid data size", 4: "invalid session", 5: "no sessions available",
          6: "end of file", 7: "unknown command", 8: "file exists", 9: "file protected", 10: "file not found"}


def ap_crc32(data: bytes) -> int:
    """The CRC-32 ArduPilot's FTP server returns for a file (``AP_Math``'s ``crc_crc32(0, ...)``: the reflected
    IEEE polynomial 0xEDB88320 started at 0, no final XOR; zlib's CRC-32 starts at and XORs with 0xFFFFFFFF)."""
    return zlib.crc32(data, 0xFFFFFFFF) ^ 0xFFFFFFFF


@dataclass(frozen=True)
class FtpPacket:
    """One FILE_TRANSFER_PROTOCOL payload, decoded."""

    seq: int
    session: int
    opcode: int
    size: int
    req_opcode: int
    burst_complete: int
    offset: int
    data: bytes

    def pack(self) -> bytes:
        """The 251-byte payload (``data`` padded with zeros)."""
        if len(self.data) > DATA_MAX:
            raise ValueError(f"FTP data of {len(self.data)} bytes; at most {DATA_MAX}")
        return _HEAD.pack(self.seq & 0xFFFF, self.session, self.opcode, self.size, self.req_opcode, self.burst_complete,
                          self.offset) + self.data.ljust(DATA_MAX, b"\0")

    @classmethod
    def unpack(cls, payload: bytes | list[int]) -> FtpPacket:
        raw = bytes(payload).ljust(_HEAD.size + DATA_MAX, b"\0")
        seq, session, opcode, size, req, burst, offset = _HEAD.unpack_from(raw)
        return cls(seq, session, opcode, size, req, burst, offset, raw[_HEAD.size:_HEAD.size + min(size, DATA_MAX)])

    def error(self) -> str:
        """A Nack's reason in words (its error code, errno when given)."""
        code = self.data[0] if self.data else 0
        text = ERRORS.get(code, f"error {code}")
        return f"{text} {self.data[1]}" if code == 2 and len(self.data) > 1 else text


def ftp_message(pkt: FtpPacket, target: tuple[int, int]) -> Any:
    """The FILE_TRANSFER_PROTOCOL message carrying ``pkt`` to ``target`` (sysid, compid)."""
    return mavlink.MAVLink_file_transfer_protocol_message(0, target[0], target[1], list(pkt.pack()))


class FtpError(Exception):
    """An FTP request was refused (``code``: the Nack's error code) or not answered (``code`` None)."""

    def __init__(self, message: str, code: int | None = None) -> None:
        super().__init__(message)
        self.code = code


class FtpClient:
    """MAVLink FTP to one vehicle over ``link`` (a :class:`gcs_tau.mavlink.link.VehicleLink`).

    ``wait(condition, wall_s)`` pumps the links until ``condition()`` or the time is up (the
    hub's ``wait_until``). Each request waits for its reply and is sent ``attempts`` times at most
    (same ``seq``: the server answers a repeat with its last reply). The wait is ``timeout`` wall s
    (``rtt``: a round trip measured before on this link, taken as the first measurement),
    or longer on a link whose replies take longer: the smoothed round trip of the requests answered at
    the first try plus four times its mean deviation (TCP's retransmission timer, RFC 6298), so that
    a slow shared radio, whose queue holds a reply for a few tenths of a second, is not asked twice.
    """

    def __init__(self, link: Any, wait: Callable[[Callable[[], bool], float], bool], *,
                 timeout: float = 1.0, attempts: int = 5, rtt: float | None = None) -> None:
        self.link = link
        self.wait = wait
        self.timeout = timeout
        self.attempts = attempts
        self._seq = 0
        self._reply: FtpPacket | None = None
        self.requests = 0
        """requests sent (retries included)"""
        self.retries = 0
        """requests sent again (no reply within the wait)"""
        self.srtt: float | None = None
        """wall s: the smoothed round trip of the requests answered at their first try"""
        self._rttvar = 0.0
        if rtt:  # a round trip measured before on this link (an earlier client's ``srtt``)
            self._measured(rtt)
        link.handlers.append(self._on_message)

    def close(self) -> None:
        """Stop listening on the link."""
        if self._on_message in self.link.handlers:
            self.link.handlers.remove(self._on_message)

    def _on_message(self, _link: Any, msg: Any) -> None:
        if msg.get_type() != "FILE_TRANSFER_PROTOCOL":
            return
        pkt = FtpPacket.unpack(msg.payload)
        if pkt.seq == (self._seq + 1) & 0xFFFF and pkt.opcode in (OP_ACK, OP_NACK):
            self._reply = pkt

    @property
    def wait_s(self) -> float:
        """Wall s a request waits for its reply before it is sent again."""
        if self.srtt is None:
            return self.timeout
        return max(self.timeout, self.srtt + 4.0 * self._rttvar)

    def _measured(self, rtt: float) -> None:
        if self.srtt is None:
            self.srtt, self._rttvar = rtt, rtt / 2.0
            return
        self._rttvar = 0.75 * self._rttvar + 0.25 * abs(self.srtt - rtt)
        self.srtt = 0.875 * self.srtt + 0.125 * rtt

    def request(self, opcode: int, *, session: int = 0, offset: int = 0, data: bytes = b"", size: int | None = None) -> FtpPacket:
        """Send one request and return its Ack; ``FtpError`` on a Nack or no answer."""
        self._seq = (self._seq + 2) & 0xFFFF
        pkt = FtpPacket(self._seq, session, opcode, len(data) if size is None else size, 0, 0, offset, data)
        self._reply = None
        for attempt in range(self.attempts):
            self.link.send(ftp_message(pkt, self.link.target))
            self.requests += 1
            self.retries += attempt > 0
            sent = time.monotonic()
            if self.wait(lambda: self._reply is not None, self.wait_s):
                if attempt == 0:
                    self._measured(time.monotonic() - sent)
                break
        reply = self._reply
        if reply is None:
            raise FtpError(f"no FTP answer from vehicle {self.link.name} to opcode {opcode} after {self.attempts} tries "
                           f"(is MAVLink FTP on? ArduPilot: FTP is not disabled in BRD_OPTIONS)")
        if reply.opcode == OP_NACK:
            raise FtpError(reply.error(), reply.data[0] if reply.data else 0)
        return reply

    # ------------------------------------------------------------------ files

    def _open(self, opcode: int, path: str) -> FtpPacket:
        """A session on ``path`` (sessions reset first). A server that took a repeated open for a
        new one (its reply was late) answers Fail, the file being open: reset and open once more."""
        self.request(OP_RESET)
        try:
            return self.request(opcode, data=path.encode("ascii"))
        except FtpError as err:
            if err.code != ERR_FAIL:
                raise
        self.request(OP_RESET)
        return self.request(opcode, data=path.encode("ascii"))

    def write_file(self, path: str, data: bytes) -> None:
        """Create (or truncate) ``path`` and write ``data`` into it."""
        opened = self._open(OP_CREATE, path)
        try:
            for off in range(0, len(data), DATA_MAX):
                self.request(OP_WRITE, session=opened.session, offset=off, data=data[off:off + DATA_MAX])
        finally:
            self.request(OP_TERMINATE, session=opened.session)

    def read_file(self, path: str) -> bytes:
        """The whole content of ``path``."""
        opened = self._open(OP_OPEN_RO, path)
        size = struct.unpack_from("<I", opened.data.ljust(4, b"\0"))[0]
        out = bytearray()
        try:
            while len(out) < size:
                try:
                    got = self.request(OP_READ, session=opened.session, offset=len(out), size=DATA_MAX)
                except FtpError as err:
                    if err.code == ERR_EOF:
                        break
                    raise
                if not got.data:
                    break
                out += got.data
        finally:
            self.request(OP_TERMINATE, session=opened.session)
        return bytes(out)

    def crc32(self, path: str) -> int:
        """The vehicle's :func:`ap_crc32` of ``path`` (CalcFileCRC32); ``FtpError`` on a Nack (ArduCopter 4.6
        SITL: a missing file is ``file not found``; a server without the operation: ``unknown command``)."""
        got = self.request(OP_CRC32, data=path.encode("ascii"))
        if got.size < 4:
            raise FtpError(f"CalcFileCRC32 of {path}: {got.size} bytes in the answer, 4 expected", ERR_FAIL)
        return int(struct.unpack_from("<I", got.data.ljust(4, b"\0"))[0])

    def remove_file(self, path: str, missing_ok: bool = True) -> None:
        """Remove ``path`` (a file not there is fine with ``missing_ok``)."""
        try:
            self.request(OP_REMOVE, data=path.encode("ascii"))
        except FtpError as err:
            if not (missing_ok and err.code == ERR_FILE_NOT_FOUND):
                raise
