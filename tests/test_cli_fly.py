"""``gcs-tau fly``: bad vehicle and flight options are refused (exit 2) before any planning or connection."""

from __future__ import annotations

import pytest

from gcs_tau.cli import main
from gcs_tau.flight.log import read_summary


def test_cli_refuses_bad_flight_options_before_planning(capsys):
    assert main(["fly", "missions/paper-5uav.yaml", "--yes"]) == 2
    assert "exactly one of --connect" in capsys.readouterr().err
    assert main(["fly", "missions/paper-5uav.yaml", "--sim", "--connect", "uav1=udpin:0.0.0.0:14550", "--yes"]) == 2
    assert "got --connect, --sim" in capsys.readouterr().err
    assert main(["fly", "missions/paper-5uav.yaml", "--connect", "uav1=udpin:0.0.0.0:14550", "--speedup", "4", "--yes"]) == 2
    assert main(["fly", "missions/paper-5uav.yaml", "--sim", "--drag-feed-forward", "1", "--yes"]) == 2  # no airframe drag there
    assert "--speedup: only with --sim" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:  # argparse: usage, the option and what it takes
        main(["fly", "missions/paper-5uav.yaml", "--sim", "--rate", "80", "--yes"])
    assert exc.value.code == 2 and "--rate: expected a finite number >= 1 and <= 50, got '80'" in capsys.readouterr().err
    assert main(["fly", "missions/paper-5uav.yaml", "--connect", "uav1=udpin:nowhere", "--yes"]) == 2
    assert "'udpin:nowhere' is not a valid connection string" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        main(["fly", "missions/paper-5uav.yaml", "--sim", "--wait-ready", "-1", "--yes"])
    assert exc.value.code == 2 and "--wait-ready: expected a finite number >= 0 and <= 3600, got '-1'" in capsys.readouterr().err
    assert main(["fly", "missions/paper-5uav.yaml", "--sim", "--view", "127.0.0.1:http", "--yes"]) == 2  # before planning
    assert "--view: expected [HOST:]PORT with PORT 0-65535, got '127.0.0.1:http'" in capsys.readouterr().err


def test_a_mission_leaving_no_tracking_tolerance_is_never_flown(tmp_path, capsys):
    # PAZ 2 m, safe_distance 1 m: plans are 1 m apart at least, nothing is left for tracking errors
    m = tmp_path / "tight.yaml"
    m.write_text("name: tight\norigin: {lat: 47.4, lon: 8.5, alt: 400.0}\narrival_time: 10.0\nlimits: {vmax: 5.0, amax: 2.0}\n"
                 "paz: {diameter: 2.0, height: 2.0}\nsafe_distance: 1.0\n"
                 "vehicles:\n  - {id: a, start: [0, 0, 3], goal: [5, 0, 3]}\n")
    log = tmp_path / "log"
    assert main(["fly", str(m), "--sim", "--yes", "--log", str(log)]) == 1
    assert "tracking_tolerance is 0 m" in capsys.readouterr().err
    summary = read_summary(log)  # a refused flight leaves its log, with nothing connected
    assert summary["status"] == "refused" and "tracking_tolerance is 0 m" in summary["reason"] and not (log / "track").exists()
