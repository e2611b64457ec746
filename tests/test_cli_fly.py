"""``gcs-tau fly``: bad vehicle and flight options are refused (exit 2) before any planning or connection."""

from __future__ import annotations

import pytest

from gcs_tau.cli import main


def test_cli_refuses_bad_flight_options_before_planning(capsys):
    assert main(["fly", "missions/paper-5uav.yaml", "--yes"]) == 2
    assert "exactly one of --connect" in capsys.readouterr().err
    assert main(["fly", "missions/paper-5uav.yaml", "--sim", "--connect", "uav1=udpin:0.0.0.0:14550", "--yes"]) == 2
    assert "got --connect, --sim" in capsys.readouterr().err
    assert main(["fly", "missions/paper-5uav.yaml", "--connect", "uav1=udpin:0.0.0.0:14550", "--speedup", "4", "--yes"]) == 2
    assert "--speedup: only with --sim" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:  # argparse: usage, the option and what it takes
        main(["fly", "missions/paper-5uav.yaml", "--sim", "--rate", "80", "--yes"])
    assert exc.value.code == 2 and "--rate: expected a finite number >= 1 and <= 50, got '80'" in capsys.readouterr().err
    assert main(["fly", "missions/paper-5uav.yaml", "--connect", "uav1=udpin:nowhere", "--yes"]) == 2
    assert "'udpin:nowhere' is not a valid connection string" in capsys.readouterr().err
