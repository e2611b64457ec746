"""Operator signals: SIGINT (Ctrl-C), SIGTERM and SIGHUP stop a flight as an operator interrupt.

Rules (``docs/architecture.md``, "Signals"):

- :func:`operator_signals` installs one handler for the three signals while a command runs, in
  the main thread only (elsewhere it changes nothing), whatever SIGINT's inherited disposition (a
  shell starts background jobs with SIGINT ignored, and Python then never raises
  KeyboardInterrupt); a SIGHUP already ignored (``nohup``) stays ignored. The handlers found are
  restored on exit.
- The first signal raises :class:`OperatorInterrupt` (a ``KeyboardInterrupt``, so every path that
  handles Ctrl-C handles it); every later one is only said on stderr: the abort (or refusal) the
  first one started is carried out and logged, never cut short. SIGKILL cannot be caught.
- :func:`hold_signals` keeps the three signals from interrupting a block (the abort) at all.
- :func:`deferred_signals` holds them back while a flight sets its log up, and delivers the first at once after.
- The reason logged is :func:`interrupt_reason`: ``operator interrupt (Ctrl-C)`` for SIGINT,
  ``operator interrupt (SIGTERM)`` / ``(SIGHUP)`` for the others.
"""

from __future__ import annotations

import contextlib
import signal
import sys
import threading
from collections.abc import Callable, Iterator, Mapping
from types import FrameType
from typing import Any

SIGNALS: tuple[signal.Signals, ...] = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
"""The signals that stop a flight as an operator interrupt."""


def signal_label(signum: int) -> str:
    """How a signal is named to the operator: ``Ctrl-C`` for SIGINT, else its name (``SIGTERM``)."""
    return "Ctrl-C" if signum == signal.SIGINT else signal.Signals(signum).name


class OperatorInterrupt(KeyboardInterrupt):
    """The operator stopped the command with ``signum`` (SIGINT, SIGTERM or SIGHUP)."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal_label(signum))
        self.signum = int(signum)

    @property
    def reason(self) -> str:
        """``operator interrupt (SIGTERM)``: the reason a flight log gives."""
        return f"operator interrupt ({signal_label(self.signum)})"


def interrupt_reason(err: BaseException) -> str:
    """The logged reason of a KeyboardInterrupt: its signal for an :class:`OperatorInterrupt`, Ctrl-C otherwise
    (Python's own SIGINT handler)."""
    return err.reason if isinstance(err, OperatorInterrupt) else f"operator interrupt ({signal_label(signal.SIGINT)})"


def _in_main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


def _say(text: str) -> None:
    with contextlib.suppress(OSError, ValueError):  # stderr gone (the terminal closed): nothing to say it on
        print(text, file=sys.stderr, flush=True)


@contextlib.contextmanager
def _handlers(handler: Callable[[int, FrameType | None], Any], *, keep_ignored_hup: bool) -> Iterator[None]:
    """``handler`` for :data:`SIGNALS` while inside (main thread only), the previous handlers restored after."""
    if not _in_main_thread():
        yield
        return
    previous: dict[signal.Signals, Any] = {}
    try:
        for sig in SIGNALS:
            if keep_ignored_hup and sig == signal.SIGHUP and signal.getsignal(sig) == signal.SIG_IGN:
                continue  # nohup: the operator asked for the command to outlive its terminal
            previous[sig] = signal.signal(sig, handler)
        yield
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old if old is not None else signal.SIG_DFL)


@contextlib.contextmanager
def operator_signals(on_signal: Callable[[int], None] | None = None) -> Iterator[None]:
    """While inside, SIGINT, SIGTERM and SIGHUP call ``on_signal(signum)``; by default the first
    raises :class:`OperatorInterrupt` and later ones are only said on stderr (see the module's rules)."""
    fired: list[int] = []

    def handler(signum: int, _frame: FrameType | None) -> None:
        if on_signal is not None:
            on_signal(signum)
            return
        if fired:
            _say(f"gcs-tau: {signal_label(signum)}: stopping already ({signal_label(fired[0])}), not cut short: "
                 "the abort under way is finished first, every vehicle commanded and confirmed, then the log is closed")
            return
        fired.append(signum)
        raise OperatorInterrupt(signum)

    with _handlers(handler, keep_ignored_hup=True):
        yield


@contextlib.contextmanager
def hold_signals(say: Callable[[str], None]) -> Iterator[None]:
    """While inside, SIGINT, SIGTERM and SIGHUP only call ``say(label)`` (main thread only): a block that
    must not be cut short (the abort). The previous handlers are restored after."""
    with _handlers(lambda signum, _frame: say(signal_label(signum)), keep_ignored_hup=True):
        yield


class Deferred:
    """The signals :func:`deferred_signals` held back, in order of arrival."""

    def __init__(self) -> None:
        self.signals: list[int] = []

    def deliver(self) -> None:
        """Hand the first held signal, now, to the handler in place (an :func:`operator_signals` handler raises
        :class:`OperatorInterrupt`); the others are dropped, as a second signal is. One held at its default
        disposition is raised again (it ends the process, as it would have)."""
        if not self.signals:
            return
        signum = self.signals[0]
        handler = signal.getsignal(signum)
        if callable(handler):
            handler(signum, None)
        elif handler == signal.SIG_DFL:
            signal.raise_signal(signum)


@contextlib.contextmanager
def deferred_signals() -> Iterator[Deferred]:
    """While inside, SIGINT, SIGTERM and SIGHUP are only noted (main thread only); :meth:`Deferred.deliver`
    raises the first afterwards where the caller can handle it: a flight's log set up whole before a signal
    counts (the log opened, then the signal, is a refusal, never a log left ``running``)."""
    held = Deferred()
    with _handlers(lambda signum, _frame: held.signals.append(signum), keep_ignored_hup=True):
        yield held


def anything_armed(ready: Mapping[str, Any]) -> bool:
    """Whether the flight armed (or took off with) any of its ``ready`` vehicles
    (:class:`gcs_tau.flight.vehicle.ReadyVehicle`): an interrupt before that is a refusal, after it an abort."""
    return any(v.armed_by_us or v.took_off for v in ready.values())
