"""SET_POSITION_TARGET_LOCAL_NED for a whole fleet in one go: the fast path of a setpoint tick.

pymavlink builds one message object per packet and packs it field by field through generic code
(about 15 us a packet here, more than the ``sendto`` itself). A tick sends the same message to
every vehicle, so :func:`local_ned_payloads` packs every vehicle's payload with one numpy
structured-array assignment, and :func:`frame_payloads` frames them all (MAVLink 2 headers by one
more assignment, a CRC and, when the link signs, a signature per packet) exactly as pymavlink's
``MAVLink.send`` would -- the same bytes, the same sequence numbers, signing timestamps and counters
on each encoder -- leaving only the writes to the caller. :func:`frame` frames one payload alike.
"""

from __future__ import annotations

import hashlib
import struct
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gcs_tau.mavlink.dialect import mavlink

LOCAL_NED = mavlink.MAVLink_set_position_target_local_ned_message
"""The pymavlink class whose wire format :data:`LOCAL_NED_PAYLOAD` mirrors."""
LOCAL_NED_PAYLOAD = np.dtype([
    ("time_boot_ms", "<u4"), ("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("vx", "<f4"), ("vy", "<f4"), ("vz", "<f4"),
    ("afx", "<f4"), ("afy", "<f4"), ("afz", "<f4"), ("yaw", "<f4"), ("yaw_rate", "<f4"), ("type_mask", "<u2"),
    ("target_system", "u1"), ("target_component", "u1"), ("coordinate_frame", "u1"),
])
"""One SET_POSITION_TARGET_LOCAL_NED payload as it is on the wire (MAVLink's field order, packed, little-endian)."""
assert LOCAL_NED_PAYLOAD.itemsize == LOCAL_NED.unpacker.size
assert list(LOCAL_NED_PAYLOAD.names or ()) == LOCAL_NED.ordered_fieldnames

_HEADER = struct.Struct("<BBBBBBBHB")
_SIGN_STAMP = struct.Struct("<BQ")
_CRC = struct.Struct("<H")
_MCRF4XX = getattr(mavlink, "mcrf4xx", None)


def _crc(data: bytes | memoryview) -> int:
    """CRC-16/MCRF4XX of ``data``, pymavlink's own (its ``fastcrc`` function when it has one, else its ``x25crc``)."""
    if _MCRF4XX is not None:
        return int(_MCRF4XX(data, 0xFFFF))
    return int(mavlink.x25crc(bytes(data)).crc)


def _signature(signing: Any, packet: bytes) -> bytes:
    """The 13 signature bytes of ``packet`` (header to CRC) on pymavlink's ``signing`` state (link id, 48-bit
    timestamp, SHA-256 of key + packet + both), its timestamp then counted on, as ``MAVLink_message._pack`` signs."""
    stamp = _SIGN_STAMP.pack(signing.link_id, signing.timestamp)[:7]
    signing.timestamp += 1
    return stamp + hashlib.sha256(signing.secret_key + packet + stamp).digest()[:6]


def local_ned_payloads(time_boot_ms: int | NDArray[np.int64], rows: NDArray[np.float64], ahead: NDArray[np.float64],
                       masks: NDArray[np.int64], targets: NDArray[np.int64]) -> bytes:
    """The SET_POSITION_TARGET_LOCAL_NED payloads (MAV_FRAME_LOCAL_NED, :data:`LOCAL_NED_PAYLOAD` each,
    concatenated) of ``m`` setpoints: ``rows`` (m, 10) LOCAL_NED position (m), velocity (m/s), acceleration
    (m/s^2) and yaw (rad), each moved ``ahead`` (m,) vehicle s along its own kinematics where that is > 0 (as
    :func:`gcs_tau.mavlink.messages.local_ned_message` does, the same float operations in the same order);
    ``masks`` (m,) type_mask; ``targets`` (m, 2) target system and component; ``time_boot_ms`` one for all or
    (m,) one each (a lock-stepped fleet's marks, :mod:`gcs_tau.mavlink.lockstep`)."""
    moved = ahead > 0.0
    if moved.any():
        p, v, a = rows[:, 0:3], rows[:, 3:6], rows[:, 6:9]
        h = np.where(moved, ahead, 0.0)[:, None]
        rows = rows.copy()
        rows[:, 0:3] = np.where(moved[:, None], p + v * h + 0.5 * a * h * h, p)
        rows[:, 3:6] = np.where(moved[:, None], v + a * h, v)
    out = np.zeros((len(rows), LOCAL_NED_PAYLOAD.itemsize), np.uint8)  # the wire bytes, field by field
    out[:, 0:4].view("<u4")[:, 0] = np.asarray(time_boot_ms, np.int64) & 0xFFFFFFFF
    out[:, 4:44].view("<f4")[:] = rows  # x .. yaw, rounded to float32 as struct's "f" rounds; yaw_rate stays 0
    out[:, 48:50].view("<u2")[:, 0] = masks
    out[:, 50:52] = targets
    out[:, 52] = mavlink.MAV_FRAME_LOCAL_NED
    return out.tobytes()


def frame(mav: Any, msg_id: int, crc_extra: int, payload: bytes) -> bytes:
    """``payload`` framed as MAVLink 2 by pymavlink's ``MAVLink_message._pack`` on encoder ``mav``: trailing zero
    bytes cut, header with ``mav``'s sequence number and source ids, CRC with ``crc_extra``, and the signature
    (``mav.signing``'s link id and timestamp, the timestamp then counted on) when ``mav`` signs."""
    plen = len(payload)
    while plen > 1 and payload[plen - 1] == 0:
        plen -= 1
    signing = mav.signing
    signed = bool(signing.sign_outgoing)
    buf = bytearray(_HEADER.pack(253, plen, mavlink.MAVLINK_IFLAG_SIGNED if signed else 0, 0, mav.seq, mav.srcSystem,
                                 mav.srcComponent, msg_id & 0xFFFF, msg_id >> 16))
    buf += payload[:plen]
    buf += _CRC.pack(_crc(bytes(buf[1:]) + bytes((crc_extra,))))
    return bytes(buf) + _signature(signing, bytes(buf)) if signed else bytes(buf)


def frame_payloads(mavs: Sequence[Any], msg_id: int, crc_extra: int, payloads: bytes) -> list[bytes]:
    """The packets of ``payloads`` (``len(mavs)`` payloads of equal size, concatenated), payload ``j`` framed on
    encoder ``mavs[j]`` as :func:`frame` frames it, in order (an encoder carrying several vehicles appears once per
    vehicle and numbers them on): the headers built by one numpy assignment, a CRC and (when the encoder signs) a
    signature per packet. Each encoder's sequence number, totals and signing timestamp are counted on as
    ``MAVLink.send`` counts them (the caller writes every packet)."""
    m = len(mavs)
    if m == 0:
        return []
    size = len(payloads) // m
    body = np.frombuffer(payloads, np.uint8).reshape(m, size)
    if size < 2 or not body[:, -1].all():  # a payload ending in zeros is cut to its own length: one by one
        return [_framed_on(mav, msg_id, crc_extra, bytes(body[j])) for j, mav in enumerate(mavs)]
    rows = np.empty((m, 10 + size + 1), np.uint8)
    signed = [bool(mav.signing.sign_outgoing) for mav in mavs]
    rows[:, 0] = 253
    rows[:, 1] = size
    rows[:, 2] = np.where(signed, mavlink.MAVLINK_IFLAG_SIGNED, 0)
    rows[:, 3] = 0
    seqs = []
    for mav in mavs:
        seqs.append(mav.seq)
        mav.seq = (mav.seq + 1) % 256
    rows[:, 4] = seqs
    rows[:, 5] = [mav.srcSystem for mav in mavs]
    rows[:, 6] = [mav.srcComponent for mav in mavs]
    rows[:, 7:10] = np.frombuffer(struct.pack("<I", msg_id)[:3], np.uint8)
    rows[:, 10:10 + size] = body
    rows[:, -1] = crc_extra  # what the CRC covers after the payload; the CRC takes its place in the packet
    blob = memoryview(rows.tobytes())
    width = rows.shape[1]
    crc, pack_crc = _crc, _CRC.pack
    out = []
    for j, mav in enumerate(mavs):
        row = blob[j * width:(j + 1) * width]
        buf = bytes(row[:-1]) + pack_crc(crc(row[1:]))
        if signed[j]:
            buf += _signature(mav.signing, buf)
        mav.total_packets_sent += 1
        mav.total_bytes_sent += len(buf)
        out.append(buf)
    return out


def _framed_on(mav: Any, msg_id: int, crc_extra: int, payload: bytes) -> bytes:
    """:func:`frame`, then the sequence number and totals counted on as ``MAVLink.send`` counts them."""
    buf = frame(mav, msg_id, crc_extra, payload)
    mav.seq = (mav.seq + 1) % 256
    mav.total_packets_sent += 1
    mav.total_bytes_sent += len(buf)
    return buf
