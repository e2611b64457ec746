"""Reading and writing a vehicle's parameters over a :class:`~gcs_tau.mavlink.link.VehicleLink`
(PARAM_REQUEST_READ / PARAM_SET, answered by PARAM_VALUE).

Integer parameters travel in the float ``param_value`` field differently on the two
autopilots: ArduPilot casts the value (``PARAM_ENCODE_C_CAST``), PX4 copies its bytes
(``PARAM_ENCODE_BYTEWISE``); :func:`encode` / :func:`decode` do both. A request is resent
(at most ``attempts`` times, every ``timeout`` wall seconds) until the PARAM_VALUE naming the
parameter arrives; an unknown name gets no answer on either autopilot, so it ends unanswered.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

from gcs_tau.mavlink.autopilots import AUTOPILOTS
from gcs_tau.mavlink.dialect import mavlink
from gcs_tau.mavlink.link import VehicleLink


@dataclass
class ParamRequest:
    """One parameter read or write waiting for its PARAM_VALUE: ``value`` once answered."""

    name: str
    set_to: float | None
    param_type: int
    timeout: float
    attempts_max: int
    attempts: int = 0
    sent_at: float = 0.0
    value: float | None = None
    answered_type: int | None = None

    @property
    def done(self) -> bool:
        return self.value is not None or (self.attempts >= self.attempts_max and time.monotonic() - self.sent_at >= self.timeout)

    @property
    def ok(self) -> bool:
        """Answered (and, for a write, with the value written, to float precision)."""
        if self.value is None:
            return False
        return self.set_to is None or abs(self.value - self.set_to) <= 1e-6 * max(1.0, abs(self.set_to))


class ParamClient:
    """Parameter reads and writes on one link (a handler on it; call :meth:`service` while waiting)."""

    def __init__(self, link: VehicleLink) -> None:
        self.link = link
        self.pending: dict[str, ParamRequest] = {}
        link.handlers.append(self._on_message)

    def read(self, name: str, *, timeout: float = 1.0, attempts: int = 3) -> ParamRequest:
        """PARAM_REQUEST_READ of ``name`` (by name, index -1)."""
        return self._start(ParamRequest(name, None, mavlink.MAV_PARAM_TYPE_REAL32, timeout, attempts))

    def write(self, name: str, value: float, param_type: int = mavlink.MAV_PARAM_TYPE_REAL32, *,
              timeout: float = 1.0, attempts: int = 3) -> ParamRequest:
        """PARAM_SET of ``name`` to ``value``; done when the vehicle echoes the parameter."""
        return self._start(ParamRequest(name, float(value), param_type, timeout, attempts))

    def _start(self, req: ParamRequest) -> ParamRequest:
        self.pending[req.name] = req
        self._send(req)
        return req

    def _send(self, req: ParamRequest) -> None:
        sysid, compid = self.link.target
        name = req.name.encode("ascii")
        if req.set_to is None:
            msg = self.link.conn.mav.param_request_read_encode(sysid, compid, name, -1)
        else:
            ap = AUTOPILOTS[self.link.state.autopilot or "ardupilot"]
            msg = self.link.conn.mav.param_set_encode(sysid, compid, name, ap.encode_param(req.set_to, req.param_type), req.param_type)
        self.link.send(msg)
        req.attempts += 1
        req.sent_at = time.monotonic()

    def service(self) -> None:
        """Resend the requests whose answer is late."""
        now = time.monotonic()
        for req in self.pending.values():
            if req.value is None and req.attempts < req.attempts_max and now - req.sent_at >= req.timeout:
                self._send(req)

    def all_done(self) -> bool:
        self.service()
        return all(r.done for r in self.pending.values())

    def _on_message(self, _link: VehicleLink, msg: Any) -> None:
        if msg.get_type() != "PARAM_VALUE":
            return
        name = str(msg.param_id).rstrip("\x00")
        req = self.pending.get(name)
        if req is None or req.value is not None:
            return
        ap = AUTOPILOTS[self.link.state.autopilot or "ardupilot"]
        req.answered_type = int(msg.param_type)
        req.value = ap.decode_param(float(msg.param_value), int(msg.param_type))
        self.link.state.params[name] = req.value

    def close(self) -> None:
        """Stop listening on the link."""
        if self._on_message in self.link.handlers:
            self.link.handlers.remove(self._on_message)
