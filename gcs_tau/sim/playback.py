"""The simulated ArduPilot's Lua scripting, as far as the tau player goes (docs/onboard.md).

:class:`SimScripting` keeps the vehicle's files (its :class:`gcs_tau.sim.ftp.SimFtpServer`) and
plays what ``tau_player.lua`` plays, with the same rules and reports, on the sim clock
(``millis()`` = sim ms since boot): with ``SCR_ENABLE`` 1 and ``scripts/tau_player.lua`` present,
a scripting (re)start (MAV_CMD_SCRIPTING) says ``tau: player loaded``; once a second it looks for
``scripts/tau_legs.txt`` (checked by :func:`gcs_tau.onboard.legs.parse_legs`, the Python twin of the
player's parser) and reports ``tau: <id> <n> <mode> legs hash <hex>`` or why it refused the file;
then for ``scripts/tau_start.txt`` (a start for other legs, or read more than 0.5 s late, refused);
from ``start_ms`` on, every 20 ms while GUIDED, the plan's state (``core/trajectory.py``) in the
vehicle's LOCAL_NED (``ned = M x + b``) as position, velocity and acceleration target; it stops for
good when the mode is not GUIDED, and 1 s after the plan's end. Reports longer than 50 characters
go out in chunks (``id``, ``chunk_seq``), as ArduPilot sends them.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from typing import Any

import numpy as np

from gcs_tau.core.errors import InputError
from gcs_tau.mavlink.dialect import mavlink
from gcs_tau.onboard import PLAYER_NAME, player_source
from gcs_tau.onboard.legs import Legs, parse_legs
from gcs_tau.sim.autopilot.base import ACCEPTED, UNSUPPORTED, AutopilotModel, Setpoint
from gcs_tau.sim.ftp import SimFtpServer

FOLDER = "scripts"
GUIDED = 4
PERIOD_MS = 20
POLL_MS = 1000
HOLD_S = 1.0
LATE_MS = 500
CHUNK = 50
_START = re.compile(r"^gcs-tau-start (\d+)\nhash ([0-9a-f]+)\nstart_ms (\d+)\n(?:link_loss (continue|hold|land) (\d+)\n)?$")


class SimScripting:
    """Lua scripting of one simulated ArduPilot: ``ftp`` its files, ``state`` the player's
    (``off``, ``load``, ``wait``, ``play``, ``stopped``), ``commanded`` the targets it sent."""

    def __init__(self, ap: AutopilotModel, mav: Any, *, corrupt_ftp: bool = False, link_cut: tuple[float, float] | None = None,
                 cut_link: Callable[[bool], None] | None = None, player_installed: bool = False) -> None:
        self.ap = ap
        self.mav = mav
        self.ftp = SimFtpServer(corrupt=corrupt_ftp)
        if player_installed:  # an SD card with the player of an earlier flight
            self.ftp.files[f"{FOLDER}/{PLAYER_NAME}"] = player_source().encode("ascii")
        self.state = "off"
        self.legs: Legs | None = None
        self.start_ms: int | None = None
        self.commanded = 0
        self._next = 0.0
        self._said: str | None = None
        self._text_id = 0
        self.gcs_seen: float | None = None
        """sim s of the last GCS HEARTBEAT (ArduPilot's ``gcs:last_seen()``)"""
        self.link_loss, self.link_loss_ms = "continue", 3000
        self._lost_said = False
        self.link_cut = link_cut
        """a fault: (mission s after the start, s) the link is cut (``cut_link(True)``, then ``cut_link(False)``)"""
        self._cut_link = cut_link
        self._cut_state = 0

    # ------------------------------------------------------------------ MAVLink
    def on_ftp(self, msg: Any) -> None:
        """Answer one FILE_TRANSFER_PROTOCOL request."""
        from gcs_tau.mavlink.ftp import FtpPacket

        reply = self.ftp.handle(FtpPacket.unpack(msg.payload))
        if reply is not None:
            self.mav.send(self.mav.file_transfer_protocol_encode(0, msg.get_srcSystem(), msg.get_srcComponent(), list(reply.pack())))

    def heard(self, msg: Any, now: float) -> None:
        """A HEARTBEAT: a GCS's sets :attr:`gcs_seen`."""
        if msg.type == mavlink.MAV_TYPE_GCS:
            self.gcs_seen = now

    def command(self, p: list[float], now: float) -> int:
        """MAV_CMD_SCRIPTING: param1 2 stops every script, 3 stops and starts them again."""
        if self.ap.params.get("SCR_ENABLE", 0.0) < 1:
            return UNSUPPORTED
        cmd = int(p[0])
        if cmd == mavlink.SCRIPTING_CMD_STOP:
            self.state = "off"
        elif cmd == mavlink.SCRIPTING_CMD_STOP_AND_RESTART:
            self._start(now)
        else:
            return UNSUPPORTED
        return ACCEPTED

    def _say(self, severity: int, text: str) -> None:
        if text == self._said:
            return
        self._said = text
        if len(text) <= CHUNK:
            self.mav.send(self.mav.statustext_encode(severity, text.encode("ascii"), 0, 0))
            return
        self._text_id = self._text_id % 65535 + 1
        for seq, i in enumerate(range(0, len(text), CHUNK)):
            self.mav.send(self.mav.statustext_encode(severity, text[i:i + CHUNK].encode("ascii"), self._text_id, seq))

    # ------------------------------------------------------------------ the player
    def _start(self, now: float) -> None:
        self.state, self.legs, self.start_ms, self._said = "off", None, None, None
        if f"{FOLDER}/{PLAYER_NAME}" not in self.ftp.files:
            return
        self._say(6, "tau: player loaded")
        self.state = "load"
        self._next = now + POLL_MS / 1000.0

    def _read(self, name: str) -> str | None:
        data = self.ftp.files.get(f"{FOLDER}/{name}")
        return None if data is None else data.decode("ascii", "replace")

    def service(self, now: float) -> None:
        """Do what the player does at sim time ``now`` (s)."""
        ms = int(now * 1000.0)
        self._fault(ms)
        if self.state in ("off", "stopped") or now < self._next:
            return
        if self.state == "load":
            self._next = now + POLL_MS / 1000.0
            text = self._read("tau_legs.txt")
            if text is None:
                self._say(4, "tau: no legs file yet")
                return
            try:
                legs = parse_legs(text, "tau legs")
            except InputError as err:
                self._say(3, str(err))
                return
            self.legs = legs
            self.state = "wait"
            t = legs.trajectory
            self._say(6, f"tau: {legs.vehicle_id} {len(t.segments)} {t.via_mode} legs hash {legs.hash}")
            return
        assert self.legs is not None
        if self.state == "wait":
            if self.start_ms is None:
                self._next = now + POLL_MS / 1000.0
                m = _START.match(self._read("tau_start.txt") or "")
                if m is None:
                    return
                if m.group(2) != self.legs.hash:
                    self._say(3, f"tau start: for legs {m.group(2)}, but the legs loaded are {self.legs.hash}")
                    return
                start = int(m.group(3))
                if ms - start > LATE_MS:
                    self._say(3, f"tau start: start_ms {start} already past: refused")
                    return
                self.start_ms = start
                if m.group(4) is not None:
                    self.link_loss, self.link_loss_ms = m.group(4), int(m.group(5))
                self._say(6, f"tau: start at {start} ms, hash {self.legs.hash}")
            if ms < self.start_ms:
                self._next = min(now + POLL_MS / 1000.0, self.start_ms / 1000.0)
                return
            self.state = "play"
        self._play(now, ms)

    def _fault(self, ms: int) -> None:
        if self.link_cut is None or self.start_ms is None or self._cut_link is None or self._cut_state == 2:
            return
        t = (ms - self.start_ms) / 1000.0
        if self._cut_state == 0 and t >= self.link_cut[0]:
            self._cut_state = 1
            self._cut_link(True)
        elif self._cut_state == 1 and t >= self.link_cut[0] + self.link_cut[1]:
            self._cut_state = 2
            self._cut_link(False)

    def _play(self, now: float, ms: int) -> None:
        assert self.legs is not None and self.start_ms is not None
        mode = self.ap.custom_mode()
        if mode != GUIDED:
            self._say(6, f"tau: mode {mode} is not GUIDED: stopped")
            self.state = "stopped"
            return
        t = (ms - self.start_ms) / 1000.0
        traj = self.legs.trajectory
        if t > traj.t_end + HOLD_S:
            self._say(6, f"tau: done, hash {self.legs.hash}")
            self.state = "stopped"
            return
        p, v, a = (np.asarray(x, float).reshape(3) for x in traj.state(np.array([t])))
        m, b = self.legs.m, self.legs.b
        lost = None if self.gcs_seen is None else ms - int(self.gcs_seen * 1000.0)
        if lost is not None and lost > self.link_loss_ms:
            if self.link_loss == "land":
                self.ap.request_mode("LAND", now)
                self._say(6, f"tau: no GCS for {lost} ms: landing (link_loss land)")
                self.state = "stopped"
                return
            if self.link_loss == "hold":
                v, a = np.zeros(3), np.zeros(3)
                self.state = "stopped"
                self._say(4, f"tau: no GCS for {lost} ms: holding (link_loss hold)")
            elif not self._lost_said:
                self._lost_said = True
                self._say(4, f"tau: no GCS for {lost} ms: flying the plan on (link_loss continue)")
        elif self._lost_said:
            self._lost_said = False
            self._say(6, "tau: GCS seen again")
        self.ap.setpoint(Setpoint(now, m @ p + b, m @ v, m @ a, None), now)
        self.commanded += 1
        self._next = now + PERIOD_MS / 1000.0
