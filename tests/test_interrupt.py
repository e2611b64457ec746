"""The operator's signals (gcs_tau.flight.interrupt, commands/_signals.py), without sending any: the handlers
installed are called directly, so the test runner is never signalled (sitl_tests/test_fly_signals.py sends real ones)."""

from __future__ import annotations

import argparse
import contextlib
import json
import signal
import socket
import threading

import pytest

from gcs_tau.commands._signals import interruptible
from gcs_tau.flight.interrupt import (
    SIGNALS,
    OperatorInterrupt,
    deferred_signals,
    hold_signals,
    interrupt_reason,
    operator_signals,
    signal_label,
)


def test_the_reason_names_the_signal_and_ctrl_c_keeps_its_words():
    assert OperatorInterrupt(signal.SIGTERM).reason == "operator interrupt (SIGTERM)"
    assert OperatorInterrupt(signal.SIGHUP).reason == "operator interrupt (SIGHUP)"
    assert OperatorInterrupt(signal.SIGINT).reason == "operator interrupt (Ctrl-C)"
    assert interrupt_reason(KeyboardInterrupt()) == "operator interrupt (Ctrl-C)"  # Python's own SIGINT handler
    assert isinstance(OperatorInterrupt(signal.SIGTERM), KeyboardInterrupt)
    assert signal_label(signal.SIGHUP) == "SIGHUP"


@pytest.fixture(autouse=True)
def hup_not_ignored():
    """SIGHUP at its default for every test here, as in a terminal (a suite started under ``nohup`` inherits it ignored)."""
    old = signal.signal(signal.SIGHUP, signal.SIG_DFL)
    yield
    signal.signal(signal.SIGHUP, old)


def test_the_first_signal_interrupts_later_ones_are_only_said_and_the_handlers_come_back(capsys):
    before = {sig: signal.getsignal(sig) for sig in SIGNALS}
    with operator_signals():
        handler = signal.getsignal(signal.SIGTERM)
        assert all(signal.getsignal(sig) is handler for sig in SIGNALS)  # SIGINT too, whatever it was
        with pytest.raises(OperatorInterrupt) as err:
            handler(signal.SIGTERM, None)
        assert err.value.signum == signal.SIGTERM
        handler(signal.SIGINT, None)  # a second one: said, not raised
        handler(signal.SIGHUP, None)
    assert {sig: signal.getsignal(sig) for sig in SIGNALS} == before
    said = capsys.readouterr().err.splitlines()
    assert len(said) == 2 and all("not cut short" in line and "stopping already (SIGTERM)" in line for line in said), said
    assert said[0].startswith("gcs-tau: Ctrl-C:") and said[1].startswith("gcs-tau: SIGHUP:")


def test_an_ignored_sighup_stays_ignored_as_nohup_asked_and_an_ignored_sigint_does_not():
    old_hup, old_int = signal.signal(signal.SIGHUP, signal.SIG_IGN), signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        with operator_signals():
            assert signal.getsignal(signal.SIGHUP) == signal.SIG_IGN
            assert callable(signal.getsignal(signal.SIGINT))
        assert signal.getsignal(signal.SIGINT) == signal.SIG_IGN
    finally:
        signal.signal(signal.SIGHUP, old_hup)
        signal.signal(signal.SIGINT, old_int)


def test_outside_the_main_thread_nothing_is_installed():
    seen: list[object] = []

    def worker() -> None:
        with operator_signals(), hold_signals(print):
            seen.append(signal.getsignal(signal.SIGTERM))

    before = signal.getsignal(signal.SIGTERM)
    th = threading.Thread(target=worker)
    th.start()
    th.join(10)
    assert seen == [before]


def test_held_signals_are_only_said_and_a_callback_replaces_the_interrupt():
    said: list[str] = []
    stops: list[int] = []
    with operator_signals(stops.append):
        signal.getsignal(signal.SIGHUP)(signal.SIGHUP, None)
        with hold_signals(said.append):
            for sig in SIGNALS:
                signal.getsignal(sig)(sig, None)
    assert said == ["Ctrl-C", "SIGTERM", "SIGHUP"] and stops == [signal.SIGHUP]


def test_deferred_signals_are_noted_then_the_first_is_handed_to_the_handler_in_place():
    with operator_signals():
        with deferred_signals() as held:
            for sig in (signal.SIGTERM, signal.SIGINT):
                signal.getsignal(sig)(sig, None)  # noted, not raised
        assert held.signals == [signal.SIGTERM, signal.SIGINT]
        with pytest.raises(OperatorInterrupt) as err:
            held.deliver()
        assert err.value.signum == signal.SIGTERM
    with deferred_signals() as nothing:
        pass
    nothing.deliver()  # nothing held: nothing happens


def test_a_signal_while_the_flight_log_is_set_up_ends_in_a_refusal_log(tmp_path, monkeypatch):
    """The signal arrives just after the log's first events (the moment sitl_tests/test_fly_signals.py's silent
    link waits for): the log is finished as a refusal naming it, never left ``running``."""
    from gcs_tau.cli import main
    from gcs_tau.flight.flight import Flight

    opened = Flight._open

    def open_then_signalled(self, log_dir):
        out = opened(self, log_dir)
        signal.getsignal(signal.SIGTERM)(signal.SIGTERM, None)  # as the kernel would call it, here
        return out

    monkeypatch.setattr(Flight, "_open", open_then_signalled)
    plan = tmp_path / "plan.json"
    assert main(["plan", "missions/paper-5uav.yaml", "-o", str(plan), "-q"]) == 0
    with socket_silent() as url:
        connect = [a for v in range(1, 6) for a in ("--connect", f"uav{v}={url}@{v}")]
        code = main(["fly", str(plan), *connect, "--yes", "--log", str(tmp_path / "log")])
    s = json.loads((tmp_path / "log" / "summary.json").read_text())
    assert code == 1 and s["status"] == "refused"
    assert s["reason"] == "operator interrupt (SIGTERM) before arming: no vehicle was armed"


@contextlib.contextmanager
def socket_silent():
    """A UDP address on loopback that never answers."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as silent:
        silent.bind(("127.0.0.1", 0))
        yield f"udpout:127.0.0.1:{silent.getsockname()[1]}"


def _args(tmp_path, **kw):
    return argparse.Namespace(input="missions/paper-5uav.yaml", log=str(tmp_path / "log"), **kw)


def test_an_interrupt_before_the_flight_leaves_a_refusal_log_naming_it(tmp_path, capsys):
    @interruptible("fly", "input")
    def run(args):
        raise OperatorInterrupt(signal.SIGHUP)  # as the handler raises it while the mission is planned

    assert run(_args(tmp_path)) == 1
    s = json.loads((tmp_path / "log" / "summary.json").read_text())
    assert s["status"] == "refused" and s["reason"] == "operator interrupt (SIGHUP) before arming: no vehicle was armed"
    assert "refused: operator interrupt (SIGHUP)" in capsys.readouterr().err


@pytest.mark.parametrize(("status", "code"), [("completed", 0), ("aborted", 1)])
def test_an_interrupt_after_the_flight_log_was_written_keeps_the_flight_and_its_exit_code(status, code, tmp_path):
    (tmp_path / "log").mkdir()
    (tmp_path / "log" / "summary.json").write_text(json.dumps({"format": "gcs-tau-flight", "status": status}))

    @interruptible("fly", "input")
    def run(args):
        raise OperatorInterrupt(signal.SIGTERM)

    assert run(_args(tmp_path)) == code
    assert json.loads((tmp_path / "log" / "summary.json").read_text())["status"] == status  # not overwritten
