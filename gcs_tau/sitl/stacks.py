"""Real flight stacks as child processes: ArduCopter 4.6 SITL and PX4 1.15 SIH, each with its own
working folder, home and free ports, always stopped at the end.

The stacks live in a folder holding ``start-arducopter``, ``start-px4``, ``arducopter/`` and
``px4/`` (see that folder's README): ``GCS_TAU_SITL_DIR``, else ``../shared/sitl`` beside the
project. :func:`sitl_dir` finds it and :func:`missing_reason` says why it cannot be used.

Each vehicle is started with its launcher, exactly as an operator would:

- **ArduCopter** ``start-arducopter INSTANCE SYSID LAT,LON,ALT,HEADING WORKDIR``: MAVLink on TCP
  ``5760 + 10 * INSTANCE`` (and SERIAL1/2 on ``+2``/``+3``), RC input on UDP ``5501 + 10 * INSTANCE``.
  An instance is used only when all four ports are free. ArduCopter SITL runs only while a
  client is connected to that port: it waits for the first one before it boots, and stops
  again, its clock too, whenever the client leaves ("Waiting for connection", measured: no
  CPU used while it waits). :meth:`StackFleet.hold` keeps a client connected (reading and
  discarding what it sends) so that the vehicle boots and keeps time while no ground
  station is connected; :meth:`StackFleet.let_go` leaves the port to the ground station.
- **PX4 SIH** ``start-px4 INSTANCE LAT LON WORKDIR`` (sysid ``INSTANCE + 1``, instances 0-9):
  it binds UDP 18570, 14580, 14280, 13030 and 19450 (+ INSTANCE) and sends its offboard
  link to ``127.0.0.1:14540 + INSTANCE``, where the ground station listens
  (``udpin:127.0.0.1:PORT``); its ground truth (``HIL_STATE_QUATERNION``) goes to
  ``19410 + INSTANCE``. The instance is used only when those ports are free. PX4's flight
  logger is stopped once it runs (a flight log of ~10-160 MB per flight is not what the
  tests are about; nothing of the flight changes).

An instance is also claimed (a lock file in :data:`CLAIMS_DIR`) before its ports are checked, and
kept until its stack is removed: fleets starting at once in several processes (parallel test
workers, two ``gcs-tau sitl``) never pick the same instance, nor one whose stack is power-cycling.

If the folder's ``px4/bin/px4-*`` client commands are not executable (a copy that turned
the build's symlinks into text files: the startup script then fails on every ``param``),
a folder of symlinks to ``px4/bin/px4`` is made in the fleet's temporary folder and put on
``PATH``; the launcher itself and the read-only stack folder are used unchanged.

Every process is started in its own session with ``PR_SET_PDEATHSIG`` = SIGKILL, so it
dies with the process that started it even when that one is killed (each from one long-lived
thread: the signal follows the thread that started a child); :meth:`StackFleet.close`
stops each (SIGTERM to its process group, SIGKILL after 5 s) and removes its folder.
"""

from __future__ import annotations

import contextlib
import ctypes
import fcntl
import os
import queue
import random
import shutil
import signal
import socket
import subprocess
import tempfile
import threading
import time
from collections.abc import Iterable, Sequence
from concurrent.futures import Future
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

StackKind = Literal["arducopter", "px4"]

SITL_ENV = "GCS_TAU_SITL_DIR"
PX4_GROUND_ALT = 32.34
"""m AMSL: PX4 SIH's ground altitude (``SIH_LOC_H0``); the launcher sets only LAT/LON."""
PX4_INSTANCES = range(10)
"""PX4 instances gcs-tau uses: above 9 every instance shares offboard port 14549 (``px4-rc.mavlink``)."""
ARDUCOPTER_INSTANCES = range(10, 100)
ARDUCOPTER_EXTRA_PARAMS = {"SCR_ENABLE": 1}
"""Set at every ArduCopter's boot (an extra parameter file): Lua scripting on, so that a flight can
play its plan on board (``fly --playback onboard``, docs/onboard.md); a streamed flight does not notice.
The default heap (SCR_HEAP_SIZE) holds the player and a plan of a few dozen legs."""
"""ArduCopter instances gcs-tau picks from (ports 5860-6753 TCP, 5601-6491 UDP)."""
PX4_NICE = -5
"""Scheduling priority (nice) of every thread of a booted PX4 SIH, when the user may raise it
(:meth:`StackFleet.raise_priority`)."""
STOP_GRACE = 5.0
"""s between SIGTERM and SIGKILL when a stack is stopped."""


class StackError(Exception):
    """A stack could not be started (no free instance, it exited, ...)."""


def sitl_dir(project_root: str | os.PathLike[str] | None = None) -> Path:
    """The folder of the real stacks: ``$GCS_TAU_SITL_DIR``, else ``PROJECT/../shared/sitl``, else
    the first ``shared/sitl`` further up (a git worktree below the checkout, ``work/wt/NAME``,
    finds the checkout's ``work/shared/sitl``); ``PROJECT/../shared/sitl`` when there is none."""
    env = os.environ.get(SITL_ENV, "").strip()
    if env:
        return Path(env)
    root = (Path(project_root) if project_root is not None else Path(__file__).resolve().parents[2]).resolve()
    for up in root.parents:
        if (up / "shared" / "sitl").is_dir():
            return up / "shared" / "sitl"
    return root.parent / "shared" / "sitl"


def missing_reason(folder: Path, kinds: Iterable[StackKind] = ("arducopter", "px4")) -> str | None:
    """Why the stacks in ``folder`` cannot be started, or None when they can."""
    need = {"arducopter": ("start-arducopter", "arducopter/arducopter", "arducopter/copter.parm"),
            "px4": ("start-px4", "px4/bin/px4", "px4/etc/init.d-posix/rcS")}
    if not folder.is_dir():
        return f"no real flight stacks: {folder} does not exist (set {SITL_ENV} to the folder holding start-arducopter and start-px4)"
    for kind in kinds:
        for rel in need[kind]:
            p = folder / rel
            if not p.exists():
                return f"no real flight stacks: {p} is missing ({SITL_ENV}={folder})"
            runnable = rel.startswith("start-") or rel.endswith(("arducopter", "bin/px4"))
            if runnable and not os.access(p, os.X_OK):
                return f"no real flight stacks: {p} is not executable"
    return None


# --------------------------------------------------------------------------- ports


def _free(port: int, kind: int) -> bool:
    s = socket.socket(socket.AF_INET, kind)
    try:
        if kind == socket.SOCK_STREAM:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # a TIME_WAIT is not a user
        s.bind(("0.0.0.0", port))
        return True
    except OSError:
        return False
    finally:
        s.close()


def arducopter_ports(instance: int) -> dict[str, int]:
    """The ports ArduCopter instance ``instance`` binds: MAVLink TCP (SERIAL0-2) and RC input UDP."""
    base = 5760 + 10 * instance
    return {"mavlink": base, "serial1": base + 2, "serial2": base + 3, "rc_in": 5501 + 10 * instance}


def px4_ports(instance: int) -> dict[str, int]:
    """The UDP ports PX4 instance ``instance`` binds, and those it sends to (offboard, truth)."""
    i = instance
    return {"gcs_local": 18570 + i, "offboard_local": 14580 + i, "payload_local": 14280 + i,
            "gimbal_local": 13030 + i, "sih_local": 19450 + i, "offboard": 14540 + i, "truth": 19410 + i}


CLAIMS_DIR = Path(tempfile.gettempdir()) / "gcs-tau-sitl-claims"
"""Lock files of the instances in use (``KIND-INSTANCE.lock``): one :class:`StackFleet` holds each
instance it started from launch to removal, across power-cycles (while a stack restarts its ports are
free, yet its instance is not), and the kernel drops a dead process's claims."""


def _claim(kind: StackKind, instance: int) -> int | None:
    """An exclusive claim on ``instance`` of ``kind`` (an open, flock-ed file descriptor), or None when
    another fleet, in this process or another, holds it. -1 when no claim can be made here (the folder
    not writable): then the free ports alone decide, as before claims existed."""
    try:
        CLAIMS_DIR.mkdir(mode=0o777, exist_ok=True)
        fd = os.open(CLAIMS_DIR / f"{kind}-{instance}.lock", os.O_CREAT | os.O_RDWR, 0o666)
    except OSError:
        return -1
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        return None
    return fd


def _release(fd: int | None) -> None:
    if fd is not None and fd >= 0:
        with contextlib.suppress(OSError):
            os.close(fd)  # closing the descriptor drops its flock


def _ports_free(kind: StackKind, instance: int) -> bool:
    if kind == "arducopter":
        p = arducopter_ports(instance)
        return all(_free(p[k], socket.SOCK_STREAM) for k in ("mavlink", "serial1", "serial2")) and _free(p["rc_in"], socket.SOCK_DGRAM)
    return all(_free(port, socket.SOCK_DGRAM) for port in px4_ports(instance).values())


# --------------------------------------------------------------------------- processes


def _drain(sock: socket.socket) -> None:
    """Read and discard until the connection is closed (either end)."""
    with contextlib.suppress(OSError):
        while sock.recv(4096):
            pass


def _die_with_parent() -> None:  # pragma: no cover - runs in the child between fork and exec
    """preexec_fn: SIGKILL this child when the process that started it dies (Linux)."""
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG


class _Spawner:
    """Starts the stacks' processes from one long-lived thread. ``PR_SET_PDEATHSIG`` fires when the
    *thread* that started a child ends, not the process: a stack started from a short-lived thread
    (one that restarts a vehicle while others are landed at once) would be killed with it."""

    def __init__(self) -> None:
        self._jobs: queue.Queue[tuple[list[str], dict[str, Any], Future[subprocess.Popen[bytes]]]] = queue.Queue()
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()

    def popen(self, cmd: list[str], **kw: Any) -> subprocess.Popen[bytes]:
        with self._lock:
            if self._thread is None or not self._thread.is_alive():
                self._thread = threading.Thread(target=self._run, name="stack-spawner", daemon=True)
                self._thread.start()
        done: Future[subprocess.Popen[bytes]] = Future()
        self._jobs.put((cmd, kw, done))
        return done.result(timeout=60.0)

    def _run(self) -> None:
        while True:
            cmd, kw, done = self._jobs.get()
            try:
                done.set_result(subprocess.Popen(cmd, **kw))
            except BaseException as err:  # handed to the caller
                done.set_exception(err)


_SPAWNER = _Spawner()


@dataclass(frozen=True)
class StackSpawn:
    """One real vehicle to start: ``name``, stack ``kind``, where it stands (``lat``/``lon`` deg,
    ``alt`` m AMSL: ArduCopter's home altitude; PX4 SIH always stands at :data:`PX4_GROUND_ALT`)
    and its heading (deg, ArduCopter only)."""

    name: str
    kind: StackKind
    lat: float
    lon: float
    alt: float = PX4_GROUND_ALT
    heading_deg: float = 0.0


@dataclass
class RealStack:
    """One running stack: its spawn, instance, sysid, working folder, process and the
    pymavlink ``connection`` a ground station uses; ``started`` the monotonic time it was started."""

    spawn: StackSpawn
    instance: int
    sysid: int
    workdir: Path
    proc: subprocess.Popen[bytes]
    connection: str
    ports: dict[str, int]
    started: float
    output: Path
    stopped: bool = False

    @property
    def name(self) -> str:
        return self.spawn.name

    @property
    def kind(self) -> StackKind:
        return self.spawn.kind

    @property
    def autopilot(self) -> str:
        """``ardupilot`` or ``px4`` (what gcs-tau's HEARTBEAT detection says)."""
        return "ardupilot" if self.kind == "arducopter" else "px4"

    def alive(self) -> bool:
        return self.proc.poll() is None

    def output_tail(self, lines: int = 15) -> str:
        """The last lines the stack printed (for error messages)."""
        try:
            text = self.output.read_text(errors="replace").splitlines()
        except OSError:
            return ""
        return "\n".join(text[-lines:])

    def kill(self) -> None:
        """SIGKILL the stack's process group at once (a crash, as a test injects it)."""
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(self.proc.pid, signal.SIGKILL)
        with contextlib.suppress(subprocess.TimeoutExpired):
            self.proc.wait(timeout=STOP_GRACE)

    def stop(self) -> None:
        """SIGTERM its process group, SIGKILL after :data:`STOP_GRACE` s; idempotent."""
        if self.stopped:
            return
        self.stopped = True
        if self.proc.poll() is None:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(self.proc.pid, signal.SIGTERM)
            try:
                self.proc.wait(timeout=STOP_GRACE)
            except subprocess.TimeoutExpired:
                self.kill()
        # the process group may hold helpers (PX4's startup shell) after the leader exited
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(self.proc.pid, signal.SIGKILL)


@dataclass
class StackFleet:
    """Starts and stops real stacks (a context manager; :meth:`close` stops all of them).

    ``folder`` the stacks' folder (:func:`sitl_dir`), ``tmp`` where working folders go
    (a new temporary folder by default). :meth:`start` starts vehicles at once and returns
    without waiting for them to boot."""

    folder: Path
    tmp: Path | None = None
    stacks: list[RealStack] = field(default_factory=list)
    _own_tmp: bool = False
    _shadow: Path | None = None
    _rng: random.Random = field(default_factory=random.SystemRandom)
    _held: dict[str, tuple[socket.socket, threading.Thread]] = field(default_factory=dict)
    _claims: dict[tuple[str, int], int] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.folder = Path(self.folder)
        if self.tmp is None:
            self.tmp = Path(tempfile.mkdtemp(prefix="gcs-tau-stacks-"))
            self._own_tmp = True

    def __enter__(self) -> StackFleet:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ---- starting

    def start(self, spawns: Sequence[StackSpawn], *, hold: bool = True) -> list[RealStack]:
        """Start one stack per spawn (each its own free instance, sysid and folder).

        ``hold``: :meth:`hold` every ArduCopter, so that it boots now (it waits for its first
        TCP client otherwise). Returns the new stacks (also in :attr:`stacks`)."""
        used_sysids = {s.sysid for s in self.stacks}
        out = []
        for sp in spawns:
            out.append(self._start_one(sp, used_sysids))
            used_sysids.add(out[-1].sysid)
        if hold:
            for st in out:
                if st.kind == "arducopter":
                    self.hold(st)
        return out

    def _start_one(self, sp: StackSpawn, used_sysids: set[int]) -> RealStack:
        kind = sp.kind
        pool = list(PX4_INSTANCES if kind == "px4" else ARDUCOPTER_INSTANCES)
        self._rng.shuffle(pool)
        taken = {s.instance for s in self.stacks if s.kind == kind}
        for instance in pool:
            if instance in taken:
                continue
            sysid = instance + 1 if kind == "px4" else self._ardupilot_sysid(used_sysids)
            if kind == "px4" and sysid in used_sysids:
                continue
            fd = _claim(kind, instance)
            if fd is None:
                continue
            if not _ports_free(kind, instance):
                _release(fd)
                continue
            self._claims[(kind, instance)] = fd
            st = self._launch(sp, instance, sysid)
            self.stacks.append(st)
            return st
        raise StackError(f"{sp.name}: no free {kind} instance (every instance's ports are in use)")

    def _launch(self, sp: StackSpawn, instance: int, sysid: int) -> RealStack:
        """Start the launcher of ``sp`` as ``instance`` with ``sysid`` in a new working folder."""
        assert self.tmp is not None
        kind = sp.kind
        workdir = Path(tempfile.mkdtemp(prefix=f"{kind}-{sp.name}-", dir=self.tmp))
        output = workdir / "stack-output.txt"
        env = dict(os.environ)
        if kind == "arducopter":
            extra = workdir / "extra.parm"
            extra.write_text("".join(f"{k} {v}\n" for k, v in ARDUCOPTER_EXTRA_PARAMS.items()), encoding="ascii")
            (workdir / "work" / "scripts").mkdir(parents=True)
            cmd = [str(self.folder / "start-arducopter"), str(instance), str(sysid),
                   f"{sp.lat:.7f},{sp.lon:.7f},{sp.alt:.2f},{sp.heading_deg:g}", str(workdir / "work"), str(extra)]
            ports = arducopter_ports(instance)
            url = f"tcp:127.0.0.1:{ports['mavlink']}"
        else:
            cmd = [str(self.folder / "start-px4"), str(instance), f"{sp.lat:.7f}", f"{sp.lon:.7f}", str(workdir / "work")]
            ports = px4_ports(instance)
            url = f"udpin:127.0.0.1:{ports['offboard']}"
            shadow = self._px4_client_dir()
            if shadow is not None:
                env["PATH"] = f"{shadow}{os.pathsep}{env.get('PATH', '')}"
        with open(output, "wb") as fh:
            proc = _SPAWNER.popen(cmd, stdin=subprocess.DEVNULL, stdout=fh, stderr=subprocess.STDOUT, env=env,
                                  start_new_session=True, preexec_fn=_die_with_parent)
        return RealStack(sp, instance, sysid, workdir, proc, url, ports, time.monotonic(), output)

    def restart(self, st: RealStack, spawn: StackSpawn | None = None, timeout: float = 10.0) -> RealStack:
        """Power-cycle one stack: stop it and start it again as the same instance (same ports,
        connection and sysid), booting afresh in a new working folder (the old one is removed);
        ``st`` is updated in place, so whoever holds it keeps a valid handle. What a vehicle in
        flight termination it does not leave needs. An ArduCopter is waited for until
        it accepts a client, and held again when it was held; a PX4 gets its logger stopped and
        its priority raised once its startup script ran. ``spawn``: start it elsewhere (same name
        and kind; default where it was started). Does not wait for the vehicle to become ready.
        :class:`StackError` when its ports stay taken ``timeout`` s after it stopped."""
        if spawn is not None and (spawn.name, spawn.kind) != (st.name, st.kind):
            raise ValueError(f"{st.name}: a restart keeps the stack's name and kind, not {spawn.name} ({spawn.kind})")
        held = self.held(st)
        self.let_go([st])
        st.stop()
        shutil.rmtree(st.workdir, ignore_errors=True)
        deadline = time.monotonic() + timeout
        while not _ports_free(st.kind, st.instance):
            if time.monotonic() >= deadline:
                raise StackError(f"{st.name}: the ports of instance {st.instance} are still in use {timeout:g} s after it stopped")
            time.sleep(0.1)
        if spawn is not None:
            st.spawn = spawn
        new = self._launch(st.spawn, st.instance, st.sysid)
        for name in ("workdir", "proc", "connection", "ports", "started", "output"):
            setattr(st, name, getattr(new, name))
        st.stopped = False
        if st.kind == "px4":
            self.quiet_px4_logger(st)
            self.raise_priority(st)
        else:
            self.hold(st)  # waits until it accepts a client
            if not held:
                self.let_go([st])
        return st

    def _ardupilot_sysid(self, used: set[int]) -> int:
        for sysid in range(11, 250):
            if sysid not in used:
                return sysid
        raise StackError("no free system id")

    def _px4_client_dir(self) -> Path | None:
        """A folder of ``px4-*`` symlinks to ``px4/bin/px4`` when the stack's own are not executable."""
        bindir = self.folder / "px4" / "bin"
        probe = bindir / "px4-param"
        if probe.exists() and os.access(probe, os.X_OK):
            return None
        if self._shadow is None:
            assert self.tmp is not None
            shadow = self.tmp / "px4-clients"
            shadow.mkdir(exist_ok=True)
            for entry in bindir.iterdir():
                if entry.name.startswith("px4-") and not entry.name.endswith(".sh"):
                    link = shadow / entry.name
                    if not link.exists():
                        link.symlink_to(bindir / "px4")
            self._shadow = shadow
        return self._shadow

    def px4_command(self, st: RealStack, *args: str, timeout: float = 10.0) -> subprocess.CompletedProcess[str]:
        """Run a PX4 shell command on a running PX4 stack (``px4-<module> --instance N ARGS``)."""
        if st.kind != "px4":
            raise ValueError(f"{st.name} is not a PX4 stack")
        shadow = self._px4_client_dir()
        exe = (shadow if shadow is not None else self.folder / "px4" / "bin") / f"px4-{args[0]}"
        return subprocess.run([str(exe), "--instance", str(st.instance), *args[1:]], capture_output=True, text=True,
                              timeout=timeout, cwd=st.workdir, check=False)

    def hold(self, st: RealStack, timeout: float = 20.0) -> None:
        """Keep a client connected to an ArduCopter stack's MAVLink port (SERIAL0) until
        :meth:`let_go`, reading and discarding what it sends: it runs (boots, keeps its clock)
        while no ground station is connected. A no-op for PX4 and for a stack already held."""
        if st.kind != "arducopter" or st.name in self._held:
            return
        deadline = time.monotonic() + timeout
        while True:
            if not st.alive():
                raise StackError(f"{st.name}: ArduCopter exited at start:\n{st.output_tail()}")
            try:
                sock = socket.create_connection(("127.0.0.1", st.ports["mavlink"]), timeout=1.0)
                break
            except OSError:
                if time.monotonic() >= deadline:
                    raise StackError(f"{st.name}: nobody accepts on TCP {st.ports['mavlink']} after {timeout:g} s:\n"
                                     f"{st.output_tail()}") from None
                time.sleep(0.1)
        sock.settimeout(None)
        reader = threading.Thread(target=_drain, args=(sock,), name=f"hold-{st.name}", daemon=True)
        reader.start()
        self._held[st.name] = (sock, reader)

    def let_go(self, stacks: Iterable[RealStack] | None = None) -> None:
        """Close the :meth:`hold` connection of ``stacks`` (default: every held stack), leaving
        their MAVLink port to a ground station (an ArduCopter stack stops until one connects)."""
        names = set(self._held) if stacks is None else {st.name for st in stacks} & set(self._held)
        for name in names:
            sock, reader = self._held.pop(name)
            with contextlib.suppress(OSError):
                sock.shutdown(socket.SHUT_RDWR)
            sock.close()
            reader.join(2.0)

    def held(self, st: RealStack) -> bool:
        """True while :meth:`hold` keeps ``st``'s port."""
        return st.name in self._held

    def quiet_px4_logger(self, st: RealStack, timeout: float = 30.0) -> bool:
        """Stop PX4's flight logger once its startup finished (True when stopped)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and st.alive():
            if "Startup script returned" in st.output_tail(200):
                r = self.px4_command(st, "logger", "stop")
                return r.returncode == 0
            time.sleep(0.2)
        return False

    def raise_priority(self, st: RealStack) -> bool:
        """Run every thread of a booted PX4 SIH at :data:`PX4_NICE` when the user may (root);
        True when set. SIH simulates the vehicle's sensors inside the autopilot's process:
        starved by other processes, they time out, and PX4 declares flight termination and
        disarms in flight (measured beside two CPU hogs: "BARO #0 failed: TIMEOUT!", "Disarmed
        by lockdown"), where a real vehicle's sensors do not depend on the ground station's
        machine. Called after the startup script, whose many client processes keep their
        normal priority, and again before each use (threads started since get it too)."""
        if st.kind != "px4" or not st.alive():
            return False
        raised = False
        try:
            tasks = list(Path(f"/proc/{st.proc.pid}/task").iterdir())
        except OSError:
            return False
        for task in tasks:
            try:
                os.setpriority(os.PRIO_PROCESS, int(task.name), PX4_NICE)
                raised = True
            except ProcessLookupError:  # a thread that ended meanwhile (PX4 runs one per client command)
                continue
            except OSError:  # not permitted: the user may not raise priorities
                return False
        return raised

    # ---- stopping

    def remove(self, st: RealStack) -> None:
        """Stop one stack and remove its folder."""
        self.let_go([st])
        st.stop()
        shutil.rmtree(st.workdir, ignore_errors=True)
        if st in self.stacks:
            self.stacks.remove(st)
            _release(self._claims.pop((st.kind, st.instance), None))

    def close(self) -> None:
        """Stop every stack (also those that died) and remove the temporary folders."""
        self.let_go()
        for st in list(self.stacks):
            st.stop()
        for st in list(self.stacks):
            shutil.rmtree(st.workdir, ignore_errors=True)
        self.stacks.clear()
        for fd in self._claims.values():
            _release(fd)
        self._claims.clear()
        if self._own_tmp and self.tmp is not None:
            shutil.rmtree(self.tmp, ignore_errors=True)
