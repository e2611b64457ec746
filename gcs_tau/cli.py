"""The ``gcs-tau`` command line: discovers the sub-commands in ``gcs_tau.commands``.

Exit codes: 0 success, 1 the job ran but failed (no collision-free plan, plan
invalid, flight aborted, a file could not be written), 2 bad input (message on stderr,
no traceback), 130 interrupted (Ctrl-C), 141 the output pipe was closed (``| head``).
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import pkgutil
import sys
from collections.abc import Sequence

from gcs_tau import __version__, commands
from gcs_tau.commands._stdio import detach_stdout
from gcs_tau.core.errors import InputError


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The argument parser with every sub-command registered.

    Only ``command`` (the sub-command being run) gets its arguments, so a command imports
    only what it uses (``gcs-tau --help`` lists the commands without building them); with
    ``None`` every sub-command is complete.
    """
    parser = argparse.ArgumentParser(
        prog="gcs-tau",
        description="Plan collision-free 4D trajectories for a UAV fleet (tau-H-PSO) and fly them over MAVLink.",
    )
    parser.add_argument("--version", action="version", version=f"gcs-tau {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
        if info.name.startswith("_"):
            continue  # shared option helpers, not sub-commands
        mod = importlib.import_module(f"{commands.__name__}.{info.name}")
        p = sub.add_parser(mod.NAME, help=mod.HELP, description=mod.HELP)
        if command is None or command == mod.NAME:
            mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def _command_of(argv: Sequence[str]) -> str:
    """The sub-command named in ``argv``: its first word that is not an option ("" if none)."""
    return next((a for a in argv if not a.startswith("-")), "")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the console script; returns the exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(_command_of(argv))
    args = parser.parse_args(argv)
    if getattr(args, "_run", None) is None:
        parser.print_help()
        return 2
    try:
        return int(args._run(args) or 0)
    except InputError as err:
        _say(f"gcs-tau {args.command}: error: {err}")
        return 2
    except KeyboardInterrupt:
        _say(f"gcs-tau {args.command}: interrupted")
        return 130
    except BrokenPipeError:
        # the reader of our output went away (``| head``): stop quietly, and keep the interpreter's
        # final flush of stdout from failing again
        detach_stdout()
        return 141
    except OSError as err:  # the system refused a write (disk full, permission): the job failed, no traceback
        _say(f"gcs-tau {args.command}: error: {err}")
        return 1


def _say(text: str) -> None:
    """One line on stderr, unless stderr is gone too."""
    with contextlib.suppress(OSError):
        print(text, file=sys.stderr)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
