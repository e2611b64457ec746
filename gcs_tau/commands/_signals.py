"""The operator's signals around a flying command (``fly``, ``replay``): see :mod:`gcs_tau.flight.interrupt`.

A signal once the flight runs is the flight's to handle (abort in the air, refusal before arming,
``gcs_tau.flight.flight.Flight.run``). One that comes before (planning, verifying, starting the
simulated fleet) ends the command with a refusal log naming it; one after the flight's log was
written ends it with the flight's exit code.
"""

from __future__ import annotations

import argparse
import functools
import sys
from collections.abc import Callable
from pathlib import Path

Run = Callable[[argparse.Namespace], int]


def interruptible(command: str, source_arg: str) -> Callable[[Run], Run]:
    """Decorate a command's ``run(args)``: SIGINT, SIGTERM and SIGHUP are operator interrupts while it runs
    (:func:`gcs_tau.flight.interrupt.operator_signals`); ``args.<source_arg>`` is the input named in a refusal."""

    def wrap(run: Run) -> Run:
        @functools.wraps(run)
        def guarded(args: argparse.Namespace) -> int:
            from gcs_tau.flight.interrupt import OperatorInterrupt, operator_signals

            with operator_signals():
                try:
                    return run(args)
                except OperatorInterrupt as err:
                    return _interrupted(args, err, command, str(getattr(args, source_arg)))

        return guarded

    return wrap


def _interrupted(args: argparse.Namespace, err: BaseException, command: str, source: str) -> int:
    """Exit code of a command interrupted outside its flight: the flight's, when its log was written
    (the signal came after it), else a refusal log naming the signal (exit 1)."""
    from gcs_tau.commands.fly import refusal
    from gcs_tau.flight.interrupt import interrupt_reason
    from gcs_tau.flight.log import SUMMARY, read_summary

    log = Path(args.log) if getattr(args, "log", None) else None
    if log is not None and (log / SUMMARY).exists():
        status = read_summary(log).get("status")
        print(f"gcs-tau {command}: {interrupt_reason(err)} after the flight ({status}); flight log: {log}", file=sys.stderr)
        return 0 if status == "completed" else 1
    return refusal(args, RuntimeError(f"{interrupt_reason(err)} before arming: no vehicle was armed"),
                   command=command, source=source, mission=None)
