"""One simulated vehicle's UDP socket on loopback, with the link faults applied in both directions.

The socket binds ``HOST:PORT`` and answers whoever sends to it (its *peers*, the most
recent :data:`MAX_PEERS`), plus fixed ``out`` addresses it sends to from the start.
Faults: each packet is lost with probability ``loss``, delayed by ``latency_ms`` (wall
clock: it is the network), and from sim time ``drop_link_at`` on the vehicle is silent
and deaf.

With ``shared`` (:class:`SharedSocket`, ``gcs-tau sim --shared-port``) every vehicle of the fleet
sends from one socket and one peer table (a WiFi swarm all talking to the GCS's one port); the
shared socket reads each datagram once and hands it to the vehicles it targets
(:meth:`SharedSocket.receive`), each applying its own faults (:meth:`UdpTransport.incoming`).

With a ``radio`` (:class:`gcs_tau.sim.radio.Radio`, ``gcs-tau sim --radio BAUD``) every packet both
ways goes through it: offered once as it is sent (downlink) or read (uplink), held until the radio
delivers it, dropped when the radio drops it. A shared socket has one radio for the fleet (a
multipoint ground radio on one air channel); a vehicle with a socket of its own has a radio of
its own (a radio pair per vehicle). The radio comes before the vehicle's own loss and latency.
"""

from __future__ import annotations

import functools
import heapq
import socket
import time
from collections.abc import Callable

import numpy as np

from gcs_tau.mavlink.dialect import mavlink
from gcs_tau.sim.radio import Radio

MAX_PEERS = 8
"""Most recent peers served (a real UDP link keeps answering its peer; old ones are dropped past this)."""

Address = tuple[str, int]


class RadioUplink:
    """The datagrams a GCS sent, on the air of a radio until it delivers them (wall ``wall()`` times).

    The engine loop looks at it every iteration (:meth:`due`); datagrams read together after a longer
    gap (the simulator was not scheduled: a loaded machine) reached the socket during that gap, so they
    are offered to the radio spread evenly over it, not all at once: a starved simulator does not fill
    the ground radio's buffer with a burst the real radio would have drained as it came. Each is handed on
    with the radio s it waited for the channel (:attr:`gcs_tau.sim.radio.Radio.last_wait`): a lock-stepped
    vehicle acts on a setpoint that long after its mark (:mod:`gcs_tau.mavlink.lockstep`)."""

    def __init__(self, radio: Radio, wall: Callable[[], float]) -> None:
        self.radio = radio
        self.wall = wall
        self._held: list[tuple[float, int, Address, bytes, float]] = []
        self._seq = 0
        self._looked: float | None = None
        """wall s the loop last looked (read or flushed)"""

    def hold(self, batch: list[tuple[Address, bytes]]) -> None:
        """Offer the datagrams read now (in the order read) to the radio: each held until it arrives, or
        dropped as the radio says."""
        now = self.wall()
        gap = 0.0 if self._looked is None else max(0.0, now - self._looked)
        n = len(batch)
        for k, (addr, data) in enumerate(batch):
            at = self.radio.offer(len(data), now - gap * (n - 1 - k) / n, "up")
            if at is not None:
                self._seq += 1
                heapq.heappush(self._held, (at, self._seq, addr, data, self.radio.last_wait))
        self._looked = now

    def due(self) -> list[tuple[Address, bytes, float]]:
        """The datagrams that have arrived by now, in order (and no longer held), each with the radio s it
        waited for the channel."""
        now, out = self.wall(), []
        self._looked = now
        while self._held and self._held[0][0] <= now:
            _t, _s, addr, data, wait = heapq.heappop(self._held)
            out.append((addr, data, wait))
        return out

    @property
    def next(self) -> float | None:
        """Wall time of the next arrival (None: nothing on the air)."""
        return self._held[0][0] if self._held else None


class SharedSocket:
    """One UDP socket and peer table for a whole simulated fleet (its vehicles' transports attach)."""

    def __init__(self, host: str = "127.0.0.1", port: int = 0, radio: Radio | None = None,
                 wall: Callable[[], float] = time.monotonic) -> None:
        self.sock = _bind(host, port)
        self.radio = radio
        """the fleet's one radio between it and the GCS (None: none)"""
        self.uplink = RadioUplink(radio, wall) if radio is not None else None
        self.host, self.port = self.sock.getsockname()[:2]
        self.peers: dict[Address, float] = {}
        self.transports: dict[int, UdpTransport] = {}
        """sysid -> the vehicle's transport"""
        self._parser = mavlink.MAVLink(None)
        self._parser.robust_parsing = True
        self.closed = False

    def targets(self, data: bytes) -> list[int]:
        """System ids a datagram is for: the ``target_system`` of its messages, every vehicle for a
        broadcast (0, none, or unparsable: each vehicle's own parser then judges it)."""
        try:
            msgs = self._parser.parse_buffer(data) or []
        except Exception:  # malformed: let the vehicles' parsers drop it
            msgs = []
        out: set[int] = set()
        for m in msgs:
            t = getattr(m, "target_system", 0) if m.get_type() != "BAD_DATA" else 0
            if not t:
                return list(self.transports)
            out.add(int(t))
        return sorted(out) if out else list(self.transports)

    def receive(self, now: float, deliver: Callable[[int, bytes], None]) -> None:
        """Read every datagram waiting; ``deliver(sysid, data)`` for each vehicle it targets (faults applied;
        through the radio first, if any: then :meth:`flush_radio` delivers it when it arrives)."""
        _receive(self.sock, self.uplink, lambda addr, data: self._dispatch(addr, data, now, deliver))

    def flush_radio(self, now: float, deliver: Callable[[int, bytes], None]) -> float | None:
        """Hand on the datagrams the radio has delivered by now (sim time ``now``); the wall time of the next (or None)."""
        if self.uplink is None:
            return None
        for addr, data, wait in self.uplink.due():
            self._dispatch(addr, data, now, deliver, wait)
        return self.uplink.next

    def _dispatch(self, addr: Address, data: bytes, now: float, deliver: Callable[[int, bytes], None], wait: float = 0.0) -> None:
        for sysid in self.targets(data):
            t = self.transports.get(sysid)
            if t is not None:
                t.incoming(addr, data, now, functools.partial(deliver, sysid), wait)

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            self.sock.close()


def _read_all(sock: socket.socket) -> list[tuple[Address, bytes]]:
    """Every datagram waiting on ``sock`` (non-blocking), with its sender, in the order they came."""
    out: list[tuple[Address, bytes]] = []
    while True:
        try:
            data, addr = sock.recvfrom(65535)
        except OSError:  # BlockingIOError: nothing more waiting
            return out
        out.append((addr, data))


def _receive(sock: socket.socket, uplink: RadioUplink | None, handle: Callable[[Address, bytes], None]) -> None:
    """Every datagram waiting on ``sock``: onto the radio's air (``uplink``), else to ``handle`` at once."""
    batch = _read_all(sock)
    if uplink is not None:
        uplink.hold(batch)
        return
    for addr, data in batch:
        handle(addr, data)


def _bind(host: str, port: int) -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
    sock.bind((host, port))
    sock.setblocking(False)
    return sock


class UdpTransport:
    """A vehicle's UDP socket with loss, latency and drop-off.

    ``rng`` draws the losses (the endpoint shares it, so that a seed fixes every random
    draw of one vehicle); ``wall`` is the clock of the latency queues (s). ``shared`` (with this
    vehicle's ``sysid``): send from the fleet's one socket instead of a socket of its own (and through
    its radio, if it has one). ``radio``: this vehicle's own radio (a socket of its own only).
    """

    def __init__(
        self,
        *,
        host: str = "127.0.0.1",
        port: int = 0,
        out: tuple[Address, ...] = (),
        loss: float = 0.0,
        latency_ms: float = 0.0,
        drop_link_at: float | None = None,
        rng: np.random.Generator,
        wall: Callable[[], float] = time.monotonic,
        shared: SharedSocket | None = None,
        sysid: int = 0,
        radio: Radio | None = None,
    ) -> None:
        if shared is not None and radio is not None:
            raise ValueError("a vehicle on the fleet's shared socket uses the fleet's radio, not one of its own")
        self.shared = shared
        self.radio = shared.radio if shared is not None else radio
        if shared is None:
            self.sock = _bind(host, port)
            self.peers: dict[Address, float] = {}
            """peer address -> wall time of its last packet (the fleet's, on a shared socket)"""
        else:
            self.sock = shared.sock
            self.peers = shared.peers
            shared.transports[sysid] = self
        self.host, self.port = self.sock.getsockname()[:2]
        self.out = tuple(out)
        self.loss = float(loss)
        self.latency = float(latency_ms) / 1000.0
        self.drop_link_at = drop_link_at
        self.rng = rng
        self.wall = wall
        self._delayed_out: list[tuple[float, int, Address, bytes, float]] = []
        self._delayed_in: list[tuple[float, int, Address, bytes, float]] = []
        self.uplink = RadioUplink(radio, wall) if radio is not None and shared is None else None
        """the datagrams from the GCS on this vehicle's own radio (the fleet's radio: :attr:`SharedSocket.uplink`)"""
        self._seq = 0
        self.radio_wait = 0.0
        """radio s the datagram being handed on now waited for the radio's channel (0: none, or no radio)"""
        self.stats = {"rx_packets": 0, "tx_packets": 0, "rx_dropped": 0, "tx_dropped": 0}

    def dropped(self, now: float) -> bool:
        """True once sim time ``now`` reached ``drop_link_at``."""
        return self.drop_link_at is not None and now >= self.drop_link_at

    def _lost(self) -> bool:
        return self.loss > 0.0 and bool(self.rng.random() < self.loss)

    def _delay(self, queue: list[tuple[float, int, Address, bytes, float]], addr: Address, data: bytes, at: float | None = None,
               wait: float = 0.0) -> bool:
        """Queue ``data`` (which waited ``wait`` radio s for a radio's channel) until wall ``at`` (the radio's
        delivery, None: now) plus ``latency``; False (deliver now) when that is now."""
        if self.latency <= 0.0 and at is None:
            return False
        self._seq += 1
        heapq.heappush(queue, ((self.wall() if at is None else at) + self.latency, self._seq, addr, data, wait))
        return True

    def send(self, buf: bytes, now: float) -> None:
        """Send one packet to every peer and ``out`` address (sim time ``now``), faults applied (the radio
        carries it once, whatever the number of peers)."""
        if self.dropped(now):
            return
        at = None
        if self.radio is not None:
            at = self.radio.offer(len(buf), self.wall(), "down")
            if at is None:
                return
        for addr in [*self.peers, *self.out]:
            if self._lost():
                self.stats["tx_dropped"] += 1
            elif not self._delay(self._delayed_out, addr, buf, at):
                self._sendto(buf, addr)

    def _sendto(self, buf: bytes, addr: Address) -> None:
        try:
            self.sock.sendto(buf, addr)
            self.stats["tx_packets"] += 1
        except OSError:
            pass  # peer gone (ECONNREFUSED on loopback): a radio link would drop it too

    def receive(self, now: float, deliver: Callable[[bytes], None]) -> None:
        """Read every datagram waiting (non-blocking) at sim time ``now``; ``deliver`` those not lost or delayed."""
        _receive(self.sock, self.uplink, lambda addr, data: self.incoming(addr, data, now, deliver))

    def incoming(self, addr: Address, data: bytes, now: float, deliver: Callable[[bytes], None], wait: float = 0.0) -> None:
        """One datagram from ``addr`` for this vehicle at sim time ``now`` (``wait`` radio s it waited for a radio's
        channel): lost, delayed or delivered."""
        self.stats["rx_packets"] += 1
        if self.dropped(now) or self._lost():
            self.stats["rx_dropped"] += 1
        elif not self._delay(self._delayed_in, addr, data, wait=wait):
            self._arrive(addr, data, deliver, wait)

    def flush_delayed(self, deliver: Callable[[bytes], None], now: float | None = None) -> float | None:
        """Send and ``deliver`` the delayed packets that are due (and hand on what this vehicle's radio
        delivered, at sim time ``now``); the wall time of the next one (or None)."""
        now_wall = self.wall()
        for addr, data, wait in self.uplink.due() if self.uplink is not None else ():
            self.incoming(addr, data, 0.0 if now is None else now, deliver, wait)
        while self._delayed_out and self._delayed_out[0][0] <= now_wall:
            _t, _s, addr, buf, _w = heapq.heappop(self._delayed_out)
            self._sendto(buf, addr)
        while self._delayed_in and self._delayed_in[0][0] <= now_wall:
            _t, _s, addr, data, wait = heapq.heappop(self._delayed_in)
            self._arrive(addr, data, deliver, wait)
        nxt = [q[0][0] for q in (self._delayed_out, self._delayed_in) if q]
        if self.uplink is not None and self.uplink.next is not None:
            nxt.append(self.uplink.next)
        return min(nxt) if nxt else None

    def _arrive(self, addr: Address, data: bytes, deliver: Callable[[bytes], None], wait: float = 0.0) -> None:
        if addr not in self.peers and len(self.peers) >= MAX_PEERS:
            del self.peers[min(self.peers, key=self.peers.__getitem__)]
        self.peers[addr] = self.wall()
        self.radio_wait = wait
        try:
            deliver(data)
        finally:
            self.radio_wait = 0.0

    @property
    def queued(self) -> tuple[int, int]:
        """(outbound, inbound) packets waiting in the latency queues."""
        return len(self._delayed_out), len(self._delayed_in)

    def close(self) -> None:
        """Close the socket (a shared one: :meth:`SharedSocket.close`, once for the fleet)."""
        if self.shared is None:
            self.sock.close()
        else:
            self.shared.close()
