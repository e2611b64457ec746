"""Putting the player and one vehicle's legs on board (docs/onboard.md, "How it reaches a vehicle").

:func:`upload` checks that the vehicle runs Lua scripts (``SCR_ENABLE``), keeps a ``tau_player.lua``
already on board byte for byte (its CRC-32 asked: CalcFileCRC32) or writes it, writes the legs file
into its scripts folder with MAVLink FTP (``scripts/`` on the simulator and SITL, ``APM/scripts/`` on
an SD card: the first the vehicle accepts, in the player's own order), removes an old start file,
checks what it wrote on board (the vehicle's CRC-32 of it; a server without CalcFileCRC32: read back,
FNV-1a hashes compared),
restarts scripting (MAV_CMD_SCRIPTING) and waits for the player's report
``tau: <id> <n> <mode> legs hash <hex>`` (STATUSTEXT, chunks joined) with the hash written.
Anything else refuses the vehicle (:class:`OnboardRefused`) with what to set or what differed:
nothing is armed then.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from gcs_tau.flight.options import LINK_LOSS_POLICIES
from gcs_tau.mavlink.dialect import mavlink
from gcs_tau.mavlink.ftp import ERR_FILE_NOT_FOUND, ERR_UNKNOWN_COMMAND, FtpClient, FtpError, ap_crc32
from gcs_tau.mavlink.params import ParamClient
from gcs_tau.mavlink.statustext import StatusTexts
from gcs_tau.onboard import PLAYER_NAME, player_source
from gcs_tau.onboard.legs import fnv1a32

FOLDERS = ("scripts", "APM/scripts")
"""Where the player and its files go, tried in turn (the player reads ``scripts/`` first, as here)."""
LEGS_NAME = "tau_legs.txt"
START_NAME = "tau_start.txt"
SCRIPTING_PARAM = "SCR_ENABLE"
SCRIPTING_RESTART = 3
"""MAV_CMD_SCRIPTING's SCRIPTING_CMD_STOP_AND_RESTART: every script is loaded again."""

PARAM_TIMEOUT, PARAM_ATTEMPTS = 1.5, 5
"""Wall s the ``SCR_ENABLE`` read waits for its answer before asking again, and how many times it asks."""

Wait = Callable[[Callable[[], bool], float], bool]
"""``wait(condition, wall_s)``: pump the links until ``condition()`` (True) or the time is up."""


class OnboardRefused(Exception):
    """A vehicle cannot play its plan on board (the message says why and what to set)."""


@dataclass(frozen=True)
class Uploaded:
    """What is on board one vehicle: its ``folder``, the legs' ``hash`` the player reported, the FTP
    ``requests`` it took and the ``bytes`` written, ``seconds`` wall from the first request to the report;
    ``player_kept``: the player was already there, byte for byte (not written again)."""

    folder: str
    hash: str
    requests: int
    bytes: int
    seconds: float
    player_kept: bool = False
    retries: int = 0
    """FTP requests sent again (no reply in time)"""
    ftp_rtt: float = 0.0
    """wall s: the FTP requests' smoothed round trip"""

    @property
    def start_path(self) -> str:
        return f"{self.folder}/{START_NAME}"


def player_report(vehicle_id: str, n_legs: int, via_mode: str, legs_hash: str) -> str:
    """The STATUSTEXT the player sends once it loaded the legs (``tau_player.lua``'s ``load``)."""
    return f"tau: {vehicle_id} {n_legs} {via_mode} legs hash {legs_hash}"




def start_text(legs_hash: str, start_ms: int, link_loss: str | None = None, link_loss_ms: int = 3000) -> str:
    """The start file (docs/onboard.md): the legs it is for, the vehicle's ``millis()`` at mission time 0,
    and (``link_loss``) what the player does once no GCS was seen for ``link_loss_ms``."""
    text = f"gcs-tau-start 1\nhash {legs_hash}\nstart_ms {int(start_ms)}\n"
    if link_loss is None:
        return text
    if link_loss not in LINK_LOSS_POLICIES:
        raise ValueError(f"link_loss {link_loss!r}: expected one of {', '.join(LINK_LOSS_POLICIES)}")
    return text + f"link_loss {link_loss} {int(link_loss_ms)}\n"


def check_scripting(vid: str, link: Any, wait: Wait, timeout: float = 1.0) -> None:
    """``OnboardRefused`` unless the vehicle has ``SCR_ENABLE`` set (read over MAVLink)."""
    params = ParamClient(link)
    try:  # a radio shared by many vehicles holds an answer up to ~1 s in its queue: wait that long before asking again
        wait_s = max(timeout, PARAM_TIMEOUT)
        req = params.read(SCRIPTING_PARAM, timeout=wait_s, attempts=PARAM_ATTEMPTS)
        wait(params.all_done, (PARAM_ATTEMPTS + 1) * wait_s)
    finally:
        params.close()
    if req.value is None:
        raise OnboardRefused(f"vehicle {vid}: no answer for {SCRIPTING_PARAM}: its firmware has no Lua scripting, which "
                             f"on-board playback needs (fly it with playback: stream)")
    if req.value < 1:
        raise OnboardRefused(f"vehicle {vid}: Lua scripting is off ({SCRIPTING_PARAM} {req.value:g}): set {SCRIPTING_PARAM} 1 "
                             f"(and SCR_HEAP_SIZE for a long plan) and reboot it, or fly it with playback: stream")


def _put(ftp: FtpClient, vid: str, name: str, data: bytes) -> str:
    """Write ``name`` into the first scripts folder the vehicle has; that folder."""
    for folder in FOLDERS:
        try:
            ftp.write_file(f"{folder}/{name}", data)
            return folder
        except FtpError as err:
            if err.code != ERR_FILE_NOT_FOUND:
                raise OnboardRefused(f"vehicle {vid}: MAVLink FTP write of {folder}/{name} failed: {err}") from None
    raise OnboardRefused(f"vehicle {vid}: none of the scripts folders {', '.join(f + '/' for f in FOLDERS)} exists "
                         f"(an SD card with APM/scripts/ is needed)")


def _verify(ftp: FtpClient, vid: str, path: str, data: bytes) -> None:
    """``OnboardRefused`` unless ``path`` on board is ``data``: its CRC-32 computed by the vehicle
    (CalcFileCRC32: one request), or, on a server without it, the file read back and its FNV-1a hash and length compared."""
    try:
        got_crc = ftp.crc32(path)
    except FtpError as err:
        if err.code not in (ERR_UNKNOWN_COMMAND, None):
            raise OnboardRefused(f"vehicle {vid}: the CRC-32 of {path} on board failed: {err}") from None
    else:
        if got_crc != ap_crc32(data):
            raise OnboardRefused(f"vehicle {vid}: {path} on board does not match what was written (its CRC-32 {got_crc:08x}, "
                                 f"written {ap_crc32(data):08x}): upload refused, nothing armed")
        return
    try:
        back = ftp.read_file(path)
    except FtpError as err:
        raise OnboardRefused(f"vehicle {vid}: reading {path} back failed: {err}") from None
    want, got = fnv1a32(data), fnv1a32(back)
    if want != got or len(back) != len(data):
        raise OnboardRefused(f"vehicle {vid}: {path} read back does not match what was written (hash {got:08x}, "
                             f"{len(back)} bytes; written {want:08x}, {len(data)} bytes): upload refused, nothing armed")


def _present(ftp: FtpClient, name: str, data: bytes) -> str | None:
    """The scripts folder where ``name`` already is, byte for byte ``data`` (its CRC-32 on board), or None
    (not there, different, or a server without CalcFileCRC32): then it is written."""
    for folder in FOLDERS:
        try:
            if ftp.crc32(f"{folder}/{name}") == ap_crc32(data):
                return folder
        except FtpError as err:
            if err.code is None or err.code == ERR_UNKNOWN_COMMAND:
                return None
    return None


def upload(vid: str, link: Any, legs: str, wait: Wait, *, report_timeout: float, ftp_timeout: float = 1.0,
           player: str | None = None) -> Uploaded:
    """Put the player and the legs file ``legs`` (its text, :func:`gcs_tau.onboard.legs.legs_text`)
    on vehicle ``vid`` over ``link``, verify them, restart scripting and wait up to
    ``report_timeout`` wall s for the player's report of the legs' hash. ``OnboardRefused`` naming
    what is missing or what differed."""
    t0 = time.monotonic()
    check_scripting(vid, link, wait, ftp_timeout)
    legs_hash = legs.rstrip("\n").rsplit(" ", 1)[1]
    header = legs.split("\n", 5)
    want = player_report(header[1].split()[1], int(header[4].split()[1]), header[2].split()[1], legs_hash)
    player_bytes = (player_source() if player is None else player).encode("ascii")
    legs_bytes = legs.encode("ascii")
    ftp = FtpClient(link, wait, timeout=ftp_timeout)
    texts = StatusTexts(link)
    try:
        present = _present(ftp, PLAYER_NAME, player_bytes)
        try:
            folder = present if present is not None else _put(ftp, vid, PLAYER_NAME, player_bytes)
            ftp.remove_file(f"{folder}/{START_NAME}")
            ftp.write_file(f"{folder}/{LEGS_NAME}", legs_bytes)
        except FtpError as err:
            raise OnboardRefused(f"vehicle {vid}: MAVLink FTP: {err}") from None
        if present is None:
            _verify(ftp, vid, f"{folder}/{PLAYER_NAME}", player_bytes)
        _verify(ftp, vid, f"{folder}/{LEGS_NAME}", legs_bytes)
        seen = len(texts.texts)
        link.start_command(mavlink.MAV_CMD_SCRIPTING, SCRIPTING_RESTART, timeout=ftp_timeout, attempts=3)

        def reported() -> bool:
            return any(t == want or t.startswith("tau legs:") for t in texts.texts[seen:])

        wait(reported, report_timeout)
        got = [t for t in texts.texts[seen:] if t.startswith("tau")]
        if want not in got:
            why = next((t for t in got if t.startswith("tau legs:")), None)
            if why is not None:
                raise OnboardRefused(f"vehicle {vid}: the player refused its legs: {why}")
            heard = f" (it said: {'; '.join(got[-3:])})" if got else ""
            raise OnboardRefused(f"vehicle {vid}: the player did not report legs hash {legs_hash} within "
                                 f"{report_timeout:g} s after scripting restarted{heard}: is SCR_HEAP_SIZE large enough?")
        written = len(legs_bytes) + (len(player_bytes) if present is None else 0)
        return Uploaded(folder, legs_hash, ftp.requests, written, time.monotonic() - t0, present is not None, ftp.retries,
                        ftp.srtt or 0.0)
    finally:
        ftp.close()
        texts.close()
