"""MAVLink 2 signing, shared by the GCS links and the simulated vehicles.

The secret is derived from the user's passphrase as MAVProxy, QGroundControl and
Mission Planner derive it, so one passphrase works across all of them. The GCS side
signs through pymavlink's ``mavfile.setup_signing``; a bare ``MAVLink`` encoder (the
simulated vehicle's) is signed with :func:`sign_encoder`.
"""

from __future__ import annotations

import hashlib
import time
from collections.abc import Callable

from gcs_tau.core.errors import InputError
from gcs_tau.mavlink.dialect import mavlink

MIN_PASSPHRASE_CHARS = 8
"""The shortest signing passphrase accepted."""
SIGNING_EPOCH = 1420070400
"""2015-01-01 00:00 UTC (UNIX s): MAVLink signing timestamps count 10 us units since then."""


def signing_key_bytes(key: str | bytes) -> bytes:
    """The 32-byte MAVLink 2 signing secret for a user's key.

    A passphrase is hashed with SHA-256 of its UTF-8 bytes, the convention of MAVProxy
    (``signing setup PASSPHRASE``), QGroundControl and Mission Planner, so the same
    passphrase gives the same secret there, in gcs-tau and in the simulated fleet.
    ``bytes`` of length 32 are used as they are (a raw secret). An empty passphrase, or one
    shorter than :data:`MIN_PASSPHRASE_CHARS`, is an ``InputError``: it would sign with a key
    anyone can guess.
    """
    if isinstance(key, (bytes, bytearray)):
        if len(key) != 32:
            raise InputError(f"signing key: a raw secret must be 32 bytes, got {len(key)}")
        return bytes(key)
    text = str(key)
    if not text.strip():
        raise InputError("signing key: empty passphrase (leave the option out to fly unsigned)")
    if len(text) < MIN_PASSPHRASE_CHARS:
        raise InputError(f"signing key: a passphrase of {len(text)} characters is too weak; use at least {MIN_PASSPHRASE_CHARS}")
    return hashlib.sha256(text.encode("utf-8")).digest()


def signing_timestamp(wall: float | None = None) -> int:
    """MAVLink signing timestamp (10 us units since :data:`SIGNING_EPOCH`) of UNIX time ``wall`` (s, default now)."""
    return int(((time.time() if wall is None else wall) - SIGNING_EPOCH) * 1e5)


def sign_encoder(
    mav: mavlink.MAVLink, key: str | bytes, allow_unsigned: Callable[[mavlink.MAVLink, int], bool], link_id: int = 0
) -> None:
    """Sign everything ``mav`` sends with ``key`` and check what it parses.

    Unsigned or wrongly signed packets are passed to ``allow_unsigned(mav, msg_id)``;
    the packet is accepted when it returns True.
    """
    mav.signing.secret_key = signing_key_bytes(key)
    mav.signing.sign_outgoing = True
    mav.signing.link_id = link_id
    mav.signing.timestamp = signing_timestamp()
    mav.signing.allow_unsigned_callback = allow_unsigned
