"""A minimal MAVLink FTP server for the simulated ArduPilot: files kept in memory.

It answers what :class:`gcs_tau.mavlink.ftp.FtpClient` (and pymavlink's ``mavftp`` for these
operations) sends, as ArduPilot's ``GCS_FTP.cpp`` does: ResetSessions, OpenFileRO (Ack with the
size), ReadFile, CreateFile (truncates), WriteFile, TerminateSession, RemoveFile, ListDirectory
(``F<name>\\t<size>\\0`` / ``D<name>\\0`` entries from ``offset``), CalcFileCRC32 (the file's
:func:`gcs_tau.mavlink.ftp.ap_crc32`; a missing file FileNotFound, as ArduCopter 4.6 SITL answers). A reply carries the request's
``seq`` + 1, and a repeated request (same ``seq``) gets the last reply again. One file open at a
time. The folders are fixed: ``scripts`` (the simulator's, as SITL's ``WORKDIR/scripts/``) and
``@SYS``; a path in another folder is FileNotFound. ``corrupt``: every file written has one byte
changed (a fault for tests: the read-back differs).
"""

from __future__ import annotations

import struct

from gcs_tau.mavlink.ftp import (
    DATA_MAX,
    ERR_EOF,
    ERR_FAIL,
    ERR_FILE_NOT_FOUND,
    OP_ACK,
    OP_CRC32,
    OP_CREATE,
    OP_LIST,
    OP_NACK,
    OP_OPEN_RO,
    OP_READ,
    OP_REMOVE,
    OP_RESET,
    OP_TERMINATE,
    OP_WRITE,
    FtpPacket,
    ap_crc32,
)

FOLDERS = ("scripts", "@SYS")
ERR_SESSION, ERR_UNKNOWN = 4, 7


class SimFtpServer:
    """One vehicle's files (``files``: path -> bytes) and its FTP session."""

    def __init__(self, *, corrupt: bool = False) -> None:
        self.files: dict[str, bytes] = {}
        self.corrupt = corrupt
        self._open: tuple[str, str] | None = None  # (path, "r"|"w")
        self._session = 0
        self._last: tuple[tuple[int, int, int], FtpPacket] | None = None
        """(the request's seq, session, opcode) and the reply sent to it"""
        self.writes = 0
        """files closed after writing"""

    @staticmethod
    def _path(data: bytes) -> str:
        return data.split(b"\0", 1)[0].decode("ascii", "replace").strip("/")

    def _folder_ok(self, path: str) -> bool:
        return path.rpartition("/")[0] in FOLDERS

    def handle(self, req: FtpPacket) -> FtpPacket | None:
        """The reply to ``req`` (None: an Ack/Nack sent to us, eaten)."""
        if req.opcode in (OP_ACK, OP_NACK):
            return None
        key = (req.seq, req.session, req.opcode)
        if self._last is not None and self._last[0] == key:
            return self._last[1]
        reply = self._answer(req)
        self._last = (key, reply)
        return reply

    def _reply(self, req: FtpPacket, *, ack: bool = True, data: bytes = b"", offset: int = 0, session: int | None = None) -> FtpPacket:
        return FtpPacket((req.seq + 1) & 0xFFFF, req.session if session is None else session, OP_ACK if ack else OP_NACK,
                         len(data), req.opcode, 0, offset, data)

    def _nack(self, req: FtpPacket, code: int) -> FtpPacket:
        return self._reply(req, ack=False, data=bytes([code]))

    def _close(self) -> None:
        if self._open is not None and self._open[1] == "w":
            self.writes += 1
            path = self._open[0]
            data = self.files.get(path, b"")
            if self.corrupt and data:
                i = len(data) // 2
                self.files[path] = data[:i] + bytes([data[i] ^ 0x01]) + data[i + 1:]
        self._open = None

    def _answer(self, req: FtpPacket) -> FtpPacket:
        op = req.opcode
        if op in (OP_RESET, OP_TERMINATE):
            self._close()
            return self._reply(req)
        if op == OP_LIST:
            return self._list(req)
        if op in (OP_OPEN_RO, OP_CREATE):
            if self._open is not None:
                return self._nack(req, ERR_FAIL)
            path = self._path(req.data)
            if not self._folder_ok(path) or (op == OP_OPEN_RO and path not in self.files):
                return self._nack(req, ERR_FILE_NOT_FOUND)
            self._session = (self._session + 1) & 0xFF
            if op == OP_CREATE:
                self.files[path] = b""
                self._open = (path, "w")
                return self._reply(req, session=self._session)
            self._open = (path, "r")
            return self._reply(req, data=struct.pack("<I", len(self.files[path])), session=self._session)
        if op in (OP_READ, OP_WRITE):
            if self._open is None:
                return self._nack(req, ERR_FILE_NOT_FOUND)
            if req.session != self._session:
                return self._nack(req, ERR_SESSION)
            path, mode = self._open
            if (op == OP_READ) != (mode == "r"):
                return self._nack(req, ERR_FAIL)
            data = self.files[path]
            if op == OP_READ:
                chunk = data[req.offset:req.offset + min(req.size, DATA_MAX)]
                return self._reply(req, data=chunk, offset=req.offset) if chunk else self._nack(req, ERR_EOF)
            body = req.data[:req.size]
            self.files[path] = data[:req.offset].ljust(req.offset, b"\0") + body + data[req.offset + len(body):]
            return self._reply(req, offset=req.offset)
        if op == OP_CRC32:
            content = self.files.get(self._path(req.data))
            if content is None:
                return self._nack(req, ERR_FILE_NOT_FOUND)
            return self._reply(req, data=struct.pack("<I", ap_crc32(content)))
        if op == OP_REMOVE:
            path = self._path(req.data)
            if self.files.pop(path, None) is None:
                return self._nack(req, ERR_FILE_NOT_FOUND)
            return self._reply(req)
        return self._nack(req, ERR_UNKNOWN)

    def _list(self, req: FtpPacket) -> FtpPacket:
        folder = self._path(req.data)
        if folder not in FOLDERS:
            return self._nack(req, ERR_FILE_NOT_FOUND)
        names = sorted(p.rpartition("/")[2] for p in self.files if p.rpartition("/")[0] == folder)
        entries = [f"F{n}\t{len(self.files[folder + '/' + n])}\0".encode() for n in names][req.offset:]
        out = b""
        for e in entries:
            if len(out) + len(e) > DATA_MAX:
                break
            out += e
        return self._reply(req, data=out, offset=req.offset) if out else self._nack(req, ERR_EOF)
