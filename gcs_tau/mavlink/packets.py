"""SET_POSITION_TARGET_LOCAL_NED for a whole fleet in one go: the fast path of a setpoint tick.

pymavlink builds one message object per packet and packs it field by field through generic code
(about 15 us a packet here, more than the ``sendto`` itself). A tick sends the same message to
every vehicle, so :func:`local_ned_payloads` packs every vehicle's payload with one numpy
structured-array assignment, and :func:`send_payload` frames one payload (MAVLink 2 header, CRC,
the signature when the link signs) exactly as pymavlink's ``MAVLink.send`` does -- the same bytes,
the same sequence number, signing timestamp and counters on the connection -- and writes it.
"""

from __future__ import annotations

import hashlib
import struct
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


def _crc(data: bytes) -> int:
    """CRC-16/MCRF4XX of ``data``, pymavlink's own (its ``fastcrc`` function when it has one, else its ``x25crc``)."""
    if _MCRF4XX is not None:
        return int(_MCRF4XX(data, 0xFFFF))
    return int(mavlink.x25crc(data).crc)


def local_ned_payloads(time_boot_ms: int, rows: NDArray[np.float64], ahead: NDArray[np.float64], masks: NDArray[np.int64],
                       targets: NDArray[np.int64]) -> bytes:
    """The SET_POSITION_TARGET_LOCAL_NED payloads (MAV_FRAME_LOCAL_NED, :data:`LOCAL_NED_PAYLOAD` each,
    concatenated) of ``m`` setpoints: ``rows`` (m, 10) LOCAL_NED position (m), velocity (m/s), acceleration
    (m/s^2) and yaw (rad), each moved ``ahead`` (m,) vehicle s along its own kinematics where that is > 0 (as
    :func:`gcs_tau.mavlink.messages.local_ned_message` does, the same float operations in the same order);
    ``masks`` (m,) type_mask; ``targets`` (m, 2) target system and component."""
    p, v, a = rows[:, 0:3], rows[:, 3:6], rows[:, 6:9]
    moved = ahead > 0.0
    if moved.any():
        h = np.where(moved, ahead, 0.0)[:, None]
        p = np.where(moved[:, None], p + v * h + 0.5 * a * h * h, p)
        v = np.where(moved[:, None], v + a * h, v)
    out = np.zeros(len(rows), LOCAL_NED_PAYLOAD)
    out["time_boot_ms"] = int(time_boot_ms) & 0xFFFFFFFF
    for j, name in enumerate(("x", "y", "z")):
        out[name] = p[:, j]
        out["v" + name] = v[:, j]
        out["af" + name] = a[:, j]
    out["yaw"] = rows[:, 9]
    out["type_mask"] = masks
    out["target_system"] = targets[:, 0]
    out["target_component"] = targets[:, 1]
    out["coordinate_frame"] = mavlink.MAV_FRAME_LOCAL_NED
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
    if signed:
        buf += _SIGN_STAMP.pack(signing.link_id, signing.timestamp)[:7]
        buf += hashlib.sha256(signing.secret_key + buf).digest()[:6]
        signing.timestamp += 1
    return bytes(buf)


def send_payload(conn: Any, msg_id: int, crc_extra: int, payload: bytes) -> bytes:
    """Frame ``payload`` (:func:`frame`) on pymavlink connection ``conn`` and write it, as ``conn.mav.send`` does
    (sequence number and packet/byte totals counted on after the write); the packet sent."""
    mav = conn.mav
    buf = frame(mav, msg_id, crc_extra, payload)
    mav.file.write(buf)
    mav.seq = (mav.seq + 1) % 256
    mav.total_packets_sent += 1
    mav.total_bytes_sent += len(buf)
    return buf
