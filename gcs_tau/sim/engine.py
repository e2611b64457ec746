"""The simulation engine: one process, one loop, every vehicle of a fleet.

``SimEngine`` owns the vectorised dynamics, one autopilot model and one MAVLink
endpoint per vehicle. Its loop keeps the sim clock at ``speedup`` x wall time: it steps
the physics at ``physics_hz`` (sim time), runs the autopilots' timers, sends the
telemetry that is due, and between steps waits on every socket at once (``selectors``)
for commands and setpoints. ``gcs-tau sim`` and ``SimFleet`` both run this engine. With
``lockstep`` (``fly --sim``) the clock never passes the ground station's stream: it stands at the
latest horizon of the vehicles being streamed until the next one comes (:mod:`gcs_tau.mavlink.lockstep`).
"""

from __future__ import annotations

import csv
import io
import json
import selectors
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gcs_tau.core import geo
from gcs_tau.core.fileio import atomic_write_text
from gcs_tau.mavlink.lockstep import LOCKSTEP_WAIT
from gcs_tau.sim.autopilot.ardupilot import ArduCopter
from gcs_tau.sim.autopilot.base import AutopilotModel
from gcs_tau.sim.autopilot.px4 import PX4
from gcs_tau.sim.dynamics import DynamicsParams, FleetDynamics
from gcs_tau.sim.endpoint import VehicleEndpoint
from gcs_tau.sim.radio import DEFAULT_BUFFER, Radio
from gcs_tau.sim.transport import SharedSocket

AUTOPILOT_MODELS: dict[str, type[AutopilotModel]] = {"ardupilot": ArduCopter, "px4": PX4}
"""The model simulating each autopilot name a spawn can ask for."""

MAX_CATCHUP_WALL = 0.5
"""Wall s the engine catches up after it was not scheduled (a loaded machine); its clock pauses beyond."""
CLOCK_FILE = "clock.json"
"""The record folder's file of :meth:`SimEngine.clock_stats`."""
LINKS_FILE = "links.json"
"""The record folder's file of :meth:`SimEngine.link_stats`."""
RADIO_FILE = "radio.json"
"""The record folder's file of :meth:`SimEngine.radio_stats` (with a radio only)."""


@dataclass(frozen=True)
class VehicleSpawn:
    """Where and how one simulated vehicle starts.

    ``lat``/``lon`` degrees, ``alt`` ground altitude AMSL (m): the vehicle sits on the
    ground there and uses it as its home and EKF origin. ``drop_link_at``: sim seconds
    after start when the vehicle falls silent (and deaf) on its link.
    """

    name: str
    sysid: int
    lat: float
    lon: float
    alt: float
    autopilot: str = "ardupilot"
    heading_deg: float = 0.0
    refuse_arm: bool = False
    refuse_arm_times: int = 0
    """Refuse this many arming attempts first, as ``refuse_arm`` does (PX4: TEMPORARILY_REJECTED), then arm."""
    drop_link_at: float | None = None
    mute_streams_at: float | None = None
    """Sim seconds after start from which the vehicle sends only its HEARTBEAT (and answers commands):
    its telemetry streams, positions included, stop while its link stays up."""
    params: tuple[tuple[str, float], ...] = ()
    """Parameters set before it starts, over its defaults (``(("DISARM_DELAY", 2),)``); an unknown name is a ``ValueError``."""
    corrupt_ftp: bool = False
    """A fault: every file written over MAVLink FTP has one byte changed (ArduPilot only; :mod:`gcs_tau.sim.ftp`)."""
    link_cut: tuple[float, float] | None = None
    """A fault: ``(mission s after its on-board start, seconds)``, the link silent and deaf then, restored after (ArduPilot only)."""
    player_installed: bool = False
    """The tau player is in its scripts folder from the start, as on an SD card of an earlier flight (ArduPilot only)."""

    def __post_init__(self) -> None:
        if self.autopilot not in AUTOPILOT_MODELS:
            raise ValueError(f"{self.name}: autopilot must be one of {sorted(AUTOPILOT_MODELS)}, got {self.autopilot!r}")
        if not 1 <= int(self.sysid) <= 255:
            raise ValueError(f"{self.name}: sysid must be 1-255, got {self.sysid}")


@dataclass(frozen=True)
class SimVehicleInfo:
    """What a GCS needs to reach one simulated vehicle."""

    name: str
    sysid: int
    autopilot: str
    connection: str
    mavsdk_url: str


@dataclass(frozen=True)
class SimConfig:
    """Engine options (times in sim seconds unless stated; ``latency_ms`` is wall-clock)."""

    speedup: float = 1.0
    loss: float = 0.0
    latency_ms: float = 0.0
    seed: int = 0
    signing_key: str | None = None
    record_dir: str | None = None
    physics_hz: float = 100.0
    host: str = "127.0.0.1"
    base_port: int = 0
    out_base_port: int | None = None
    wind: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gust_sigma: float = 0.0
    pos_noise: float = 0.0
    ready_time: float = 1.0
    record_hz: float = 50.0
    shared_port: bool = False
    """Every vehicle on one UDP socket (``base_port``, else a free one), distinct sysids: a WiFi
    swarm talking to one GCS port; incoming datagrams go to the vehicles they target."""
    calibrated: bool = False
    """Each personality as the real stack measured (``docs/simulator.md``): its boot-to-ready
    sequence (``ready_time`` then unused), its position estimate's slow wander, its drag."""
    radio_baud: int | None = None
    """A half-duplex radio of this serial baud between the GCS and the fleet (:mod:`gcs_tau.sim.radio`):
    the fleet's one radio with ``shared_port``, else one per vehicle's link; None: no radio."""
    radio_buffer: int = DEFAULT_BUFFER
    """Bytes each end of a radio queues before it drops."""
    radio_latency_ms: float = 0.0
    """Sim ms a radio adds to every packet after its airtime."""
    radio_loss: float = 0.0
    """Probability a packet on a radio's air is lost."""
    lockstep: bool = False
    """The clock never passes the GCS's setpoint stream: each setpoint is acted on at its mark (``time_boot_ms``),
    and the clock stands at the latest horizon of the vehicles being streamed, at most
    :data:`gcs_tau.mavlink.lockstep.LOCKSTEP_WAIT` wall s at one (:mod:`gcs_tau.mavlink.lockstep`); off, it
    keeps ``speedup`` x wall time whatever the GCS does and ``time_boot_ms`` means nothing to it."""

    def __post_init__(self) -> None:
        if not self.speedup > 0:
            raise ValueError(f"speedup must be > 0, got {self.speedup}")
        if not 0.0 <= self.loss < 1.0:
            raise ValueError(f"loss must be within [0, 1), got {self.loss}")
        if self.latency_ms < 0:
            raise ValueError(f"latency_ms must be >= 0, got {self.latency_ms}")
        if not 50.0 <= self.physics_hz <= 1000.0:
            raise ValueError(f"physics_hz must be within 50-1000, got {self.physics_hz}")
        if self.radio_baud is not None:
            self.radio(0)  # its own checks (baud, buffer, latency, loss)

    def radio(self, k: int) -> Radio:
        """The ``k``-th radio of the fleet (seeded from ``seed`` and ``k``), at the fleet's speedup."""
        if self.radio_baud is None:
            raise ValueError("no radio_baud: the fleet has no radio")
        return Radio(int(self.radio_baud), int(self.radio_buffer), self.radio_latency_ms / 1000.0, float(self.radio_loss),
                     speedup=self.speedup, seed=self.seed * 1000 + k)


@dataclass
class _Recorder:
    """True-state samples kept in memory and written as one CSV per vehicle on close."""

    every: int
    rows: list[tuple] = field(default_factory=list)
    count: int = 0


class _SharedReceiver:
    """Reads the fleet's shared socket for the engine loop (the ``receive()`` an endpoint has)."""

    def __init__(self, shared: SharedSocket, endpoints: Sequence[VehicleEndpoint]) -> None:
        self.shared = shared
        self.by_sysid = {ep.sysid: ep for ep in endpoints}

    def receive(self) -> None:
        self.shared.receive(self._now(), self._deliver)

    def flush_radio(self) -> float | None:
        """Hand on what the fleet's radio delivered; the wall time of its next delivery (or None)."""
        return self.shared.flush_radio(self._now(), self._deliver) if self.shared.radio is not None else None

    def _now(self) -> float:
        return next(iter(self.by_sysid.values())).now

    def _deliver(self, sysid: int, data: bytes) -> None:
        self.by_sysid[sysid].datagram(data)


class SimEngine:
    """All vehicles of a simulated fleet, their endpoints and the real-time loop."""

    def __init__(self, spawns: Sequence[VehicleSpawn], config: SimConfig | None = None) -> None:
        cfg = config or SimConfig()
        if not spawns:
            raise ValueError("a simulated fleet needs at least one vehicle")
        names = [s.name for s in spawns]
        sysids = [s.sysid for s in spawns]
        if len(set(names)) != len(names) or len(set(sysids)) != len(sysids):
            raise ValueError("vehicle names and sysids must be unique")
        self.cfg = cfg
        self.spawns = list(spawns)
        rng = np.random.default_rng(cfg.seed)
        n = len(spawns)
        params = DynamicsParams(tilt_max=np.radians(30.0), gust_sigma=cfg.gust_sigma, mean_wind=cfg.wind)
        self.dyn = FleetDynamics(n, params, rng=np.random.default_rng(rng.integers(2**63)))
        self.autopilots: list[AutopilotModel] = []
        self.endpoints: list[VehicleEndpoint] = []
        self.t = 0.0
        self.dt = 1.0 / cfg.physics_hz
        self.steps = 0
        self.overruns = 0
        self.longest_late = 0.0
        """Wall s: the most the loop woke up behind its schedule (a loaded machine); see :data:`MAX_CATCHUP_WALL`."""
        self.held = 0.0
        """Wall s the clock stood at the GCS's stream's horizon (``lockstep``)."""
        self.holds = 0
        """Times it began to stand there."""
        self.dropped_horizons = 0
        """Times it waited :data:`gcs_tau.mavlink.lockstep.LOCKSTEP_WAIT` at a horizon and then ran free."""
        self._held_since: float | None = None
        self._t0_wall = time.monotonic()
        self.shared: SharedSocket | None = None
        try:
            if cfg.shared_port:
                self.shared = SharedSocket(cfg.host, cfg.base_port, radio=cfg.radio(0) if cfg.radio_baud is not None else None)
            for i, s in enumerate(spawns):
                cls = AUTOPILOT_MODELS[s.autopilot]
                ap = cls(i, self.dyn, int(s.sysid), (float(s.lat), float(s.lon), float(s.alt)),
                         heading=np.radians(s.heading_deg), refuse_arm=s.refuse_arm, refuse_arm_times=int(s.refuse_arm_times), ready_time=cfg.ready_time,
                         calibrated=cfg.calibrated)
                for name, value in s.params:
                    if name not in ap.params:
                        raise ValueError(f"{s.name}: the simulated {s.autopilot} has no parameter {name!r}")
                    ap.params[name] = float(value)
                self.autopilots.append(ap)
                port = cfg.base_port + i if cfg.base_port and self.shared is None else 0
                out = ((cfg.host, cfg.out_base_port + (0 if self.shared else i)),) if cfg.out_base_port else ()
                ep = VehicleEndpoint(ap, self.dyn, host=cfg.host, port=port, out=out, signing_key=cfg.signing_key,
                                     loss=cfg.loss, latency_ms=cfg.latency_ms, drop_link_at=s.drop_link_at, mute_streams_at=s.mute_streams_at,
                                     rng=np.random.default_rng(rng.integers(2**63)), pos_noise=cfg.pos_noise,
                                     shared=self.shared, corrupt_ftp=s.corrupt_ftp, player_installed=s.player_installed,
                                     link_cut=None if s.link_cut is None else (float(s.link_cut[0]), float(s.link_cut[1])),
                                     radio=cfg.radio(i) if cfg.radio_baud is not None and self.shared is None else None,
                                     lockstep=cfg.lockstep)
                self.endpoints.append(ep)
        except BaseException:
            self.close(write_record=False)
            raise
        self.selector = selectors.DefaultSelector()
        self._shared_rx = _SharedReceiver(self.shared, self.endpoints) if self.shared is not None else None
        if self.shared is not None:
            self.selector.register(self.shared.sock, selectors.EVENT_READ, self._shared_rx)
        else:
            for ep in self.endpoints:
                self.selector.register(ep.transport.sock, selectors.EVENT_READ, ep)
        rec_every = max(1, round(cfg.physics_hz / cfg.record_hz))
        self.recorder = _Recorder(rec_every) if cfg.record_dir else None
        self._closed = False

    @property
    def vehicles(self) -> list[SimVehicleInfo]:
        return [SimVehicleInfo(s.name, s.sysid, s.autopilot, ep.connection, ep.mavsdk_url)
                for s, ep in zip(self.spawns, self.endpoints, strict=True)]

    # ------------------------------------------------------------------ stepping
    def step(self) -> None:
        """One physics step of every vehicle (first what each does on its own clock: a lock-stepped stream's setpoints
        acted on at their marks, its on-board player), then the autopilots' timers and the record."""
        for ep in self.endpoints:
            ep.before_step(self.t)
        self.dyn.step(self.dt)
        self.t += self.dt
        self.steps += 1
        for ap in self.autopilots:
            ap.update(self.t, self.dt)
        if self.recorder is not None:
            self.recorder.count += 1
            if self.recorder.count % self.recorder.every == 0:
                self._sample()

    def _sample(self) -> None:
        """The fleet's true state now into the record, one row at sim time ``t``: a row already taken at ``t``
        (the step's) is replaced, so the record's times increase and its row at ``t`` is the state the commands
        received since the step left (a disarm read after the last step and before the stop is in the record)."""
        rec = self.recorder
        if rec is None:
            return
        d = self.dyn
        row = (self.t, d.p.copy(), d.v.copy(), d.a.copy(), d.roll.copy(), d.pitch.copy(), d.yaw.copy(),
               np.array([ap.armed for ap in self.autopilots]), [ap.mode for ap in self.autopilots])
        if rec.rows and rec.rows[-1][0] == self.t:
            rec.rows[-1] = row
        else:
            rec.rows.append(row)

    def service(self) -> None:
        """Send what every vehicle has due at the current sim time."""
        for ep in self.endpoints:
            ep.service(self.t)

    def horizon(self) -> float | None:
        """Sim s the clock may reach (``lockstep``): the latest horizon of the vehicles being streamed (armed,
        following setpoints, link up), None when no vehicle is (the clock runs free)."""
        if not self.cfg.lockstep:
            return None
        live = [ep.stream.horizon for ep, ap in zip(self.endpoints, self.autopilots, strict=True)
                if ep.stream is not None and ep.stream.horizon is not None and ap.armed and ap.ctl == "track"
                and not ep.transport.dropped(self.t)]
        return max(live) if live else None

    def _hold(self, now_wall: float, target: float) -> float | None:
        """Where the clock stands (sim s) at wall ``now_wall`` when ``target`` passes the stream's horizon,
        else None; a horizon waited at for :data:`LOCKSTEP_WAIT` is dropped (the stream stopped)."""
        hold = self.horizon()
        if hold is not None and target > hold:  # read what came meanwhile first: a starved engine's next setpoint may be waiting
            for key, _ev in self.selector.select(0.0):
                key.data.receive()
            self._flush()  # and what a radio delivered meanwhile
            hold = self.horizon()
        if hold is None or target <= hold:
            if self._held_since is not None:
                self.held += now_wall - self._held_since
                self._held_since = None
            return None
        if self._held_since is None:
            self._held_since = now_wall
            self.holds += 1
        elif now_wall - self._held_since > LOCKSTEP_WAIT:
            for ep in self.endpoints:
                if ep.stream is not None:
                    ep.stream.horizon = None
            self.dropped_horizons += 1
            self.held += now_wall - self._held_since
            self._held_since = None
            return None
        return max(hold, self.t)

    def _flush(self) -> list[float]:
        """Hand on what the latency queues and the radios delivered by now; the wall times of their next deliveries."""
        dues = [ep.flush_delayed() for ep in self.endpoints]
        if self._shared_rx is not None:
            dues.append(self._shared_rx.flush_radio())
        return [d for d in dues if d is not None]

    def run(self, stop: Callable[[], bool], duration: float | None = None, poll: Callable[[], None] | None = None) -> None:
        """Run in real time (x ``speedup``) until ``stop()`` is true or ``duration`` sim seconds passed.

        ``poll`` is called once per loop iteration (control channel of the fleet process).
        """
        speed = self.cfg.speedup
        wall0 = time.monotonic() - self.t / speed
        self._t0_wall = wall0
        self.service()
        while not stop():
            if duration is not None and self.t >= duration:
                return
            now_wall = time.monotonic()
            late = now_wall - (wall0 + (self.t + self.dt) / speed)
            self.longest_late = max(self.longest_late, late)
            if now_wall - (wall0 + self.t / speed) > MAX_CATCHUP_WALL:
                # starved for longer than a scheduling hiccup: the sim clock pauses (re-anchored) rather than
                # run a long burst; a shorter delay is caught up, so the vehicles' clock keeps wall time x speedup
                self.overruns += 1
                wall0 = now_wall - MAX_CATCHUP_WALL - self.t / speed
            target = (now_wall - wall0) * speed
            hold = self._hold(now_wall, target)
            if hold is not None:  # the clock stands at the stream's horizon until the GCS's next setpoint
                wall0 = now_wall - hold / speed
                target = hold
            stepped = 0
            while self.t + self.dt <= target + 1e-12:
                self.step()
                stepped += 1
            if stepped:
                self.service()  # what is due now, stamped now: telemetry is never sent late with an old stamp
            next_step_wall = wall0 + (self.t + self.dt) / speed
            timeout = next_step_wall - time.monotonic()
            if self._held_since is not None:  # woken by the next setpoint, else when the wait ends (poll kept going)
                timeout = min(0.05, self._held_since + LOCKSTEP_WAIT - time.monotonic())
            for due in self._flush():
                timeout = min(timeout, due - time.monotonic())
            for key, _ev in self.selector.select(max(0.0, timeout)):
                key.data.receive()
            if poll is not None:
                poll()

    # ------------------------------------------------------------------ reporting
    def stats(self) -> dict:
        """Per-vehicle state and counters (JSON-serialisable)."""
        out = []
        for s, ap, ep in zip(self.spawns, self.autopilots, self.endpoints, strict=True):
            i = ap.i
            lat, lon, alt = ap.local_to_global(self.dyn.p[i])
            out.append({
                "name": s.name, "sysid": s.sysid, "autopilot": s.autopilot, "mode": ap.mode, "armed": ap.armed,
                "landed": bool(self.dyn.landed[i]), "ned": [float(x) for x in self.dyn.p[i]],
                "vel": [float(x) for x in self.dyn.v[i]], "yaw": float(self.dyn.yaw[i]),
                "lat": lat, "lon": lon, "alt": alt, "rejected_signing": dict(ep.rejected),
                "counts": dict(ap.counts), "link": ep.stats, "peers": len(ep.transport.peers),
                "link_dropped": ep.transport.dropped(ep.now),
            })
        return {**self.clock_stats(), "vehicles": out, "radio": self.radio_stats()}

    @property
    def radios(self) -> dict[str, Radio]:
        """The fleet's radios by the link they are on (``udpout:HOST:PORT`` as the GCS connects to it)."""
        if self.shared is not None:
            return {} if self.shared.radio is None else {self.endpoints[0].connection: self.shared.radio}
        return {ep.connection: ep.transport.radio for ep in self.endpoints if ep.transport.radio is not None}

    def radio_stats(self) -> dict[str, dict]:
        """Per link with a radio: :meth:`gcs_tau.sim.radio.Radio.figures` until now (bytes and packets each
        way, drops, losses, the queue delay in sim s, mean rates); empty without a radio."""
        now = time.monotonic()
        return {url: r.figures(now) for url, r in self.radios.items()}

    def clock_stats(self) -> dict[str, float]:
        """The sim clock against the wall clock: sim ``t`` (s), ``steps``, ``overruns`` (times the clock
        paused after a starvation longer than :data:`MAX_CATCHUP_WALL`), ``longest_late`` (wall s the loop
        woke up behind its schedule at most), ``wall`` (s since the loop started), ``speedup``; with ``lockstep``
        also ``held`` (wall s the clock stood at the GCS's stream), ``holds`` (times) and ``dropped_horizons``
        (waits of :data:`gcs_tau.mavlink.lockstep.LOCKSTEP_WAIT` after which it ran free)."""
        out = {"t": self.t, "steps": self.steps, "overruns": self.overruns, "longest_late": self.longest_late,
               "wall": time.monotonic() - self._t0_wall, "speedup": self.cfg.speedup}
        if self.cfg.lockstep:
            held = self.held + (time.monotonic() - self._held_since if self._held_since is not None else 0.0)
            out.update(held=held, holds=self.holds, dropped_horizons=self.dropped_horizons)
        return out

    def link_stats(self) -> dict[str, dict]:
        """Per vehicle name: its link's packet counters (``rx_packets``, ``rx_dropped`` lost on the way
        in, ``tx_packets``, ``tx_dropped``, ``handler_errors``, ...), the last handler error, and the
        commands it received (sim time, MAV_CMD, confirmation, the MAV_RESULT it answered)."""
        return {s.name: {"link": ep.stats, "last_handler_error": ep.last_handler_error, "commands": list(ep.commands)}
                for s, ep in zip(self.spawns, self.endpoints, strict=True)}

    def write_record(self) -> list[Path]:
        """Write ``<record_dir>/<name>.csv`` per vehicle (true state), :data:`CLOCK_FILE`
        (:meth:`clock_stats`) and :data:`LINKS_FILE` (:meth:`link_stats`); returns the paths."""
        if self.recorder is None or self.cfg.record_dir is None:
            return []
        rows = self.recorder.rows
        folder = Path(self.cfg.record_dir)
        paths = []
        if not rows:
            t = np.zeros(0)
        else:
            t = np.array([r[0] for r in rows])
        for ap in self.autopilots:
            i = ap.i
            buf = io.StringIO()
            w = csv.writer(buf, lineterminator="\n")
            w.writerow(["t", "north", "east", "down", "vn", "ve", "vd", "an", "ae", "ad", "roll", "pitch", "yaw",
                        "lat", "lon", "alt", "armed", "mode"])
            if rows:
                p = np.array([r[1][i] for r in rows])
                v = np.array([r[2][i] for r in rows])
                a = np.array([r[3][i] for r in rows])
                lat, lon, alt = geo.local_to_geodetic(p, ap.ekf_origin, "ned")
                for k in range(len(rows)):
                    w.writerow([f"{t[k]:.4f}", *(f"{x:.4f}" for x in p[k]), *(f"{x:.4f}" for x in v[k]),
                                *(f"{x:.4f}" for x in a[k]), f"{rows[k][4][i]:.5f}", f"{rows[k][5][i]:.5f}",
                                f"{rows[k][6][i]:.5f}", f"{lat[k]:.9f}", f"{lon[k]:.9f}", f"{alt[k]:.4f}",
                                int(rows[k][7][i]), rows[k][8][i]])
            path = folder / f"{self.spawns[i].name}.csv"
            atomic_write_text(path, buf.getvalue())
            paths.append(path)
        path = folder / CLOCK_FILE
        atomic_write_text(path, json.dumps(self.clock_stats(), indent=1) + "\n")
        paths.append(path)
        path = folder / LINKS_FILE
        atomic_write_text(path, json.dumps(self.link_stats(), indent=1) + "\n")
        paths.append(path)
        if self.radios:
            path = folder / RADIO_FILE
            atomic_write_text(path, json.dumps(self.radio_stats(), indent=1) + "\n")
            paths.append(path)
        return paths

    def close(self, write_record: bool = True) -> None:
        """Close every socket (and write the record); safe to call twice."""
        if getattr(self, "_closed", False):
            return
        self._closed = True
        try:
            if write_record and getattr(self, "recorder", None) is not None:
                self._sample()  # the record ends with the state the fleet stopped in, not the last step's sample
                self.write_record()
        finally:
            sel = getattr(self, "selector", None)
            if sel is not None:
                sel.close()
            for ep in self.endpoints:
                ep.close()
