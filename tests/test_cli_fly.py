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


def test_the_simulated_radio_and_calibration_options_are_checked_before_planning(capsys):
    assert main(["fly", "missions/paper-5uav.yaml", "--connect", "uav1=udpin:0.0.0.0:14550", "--sim-radio", "57600", "--yes"]) == 2
    assert "--sim-radio: only with --sim" in capsys.readouterr().err
    assert main(["fly", "missions/paper-5uav.yaml", "--connect", "uav1=udpin:0.0.0.0:14550", "--sim-calibrated", "--yes"]) == 2
    assert "--sim-calibrated: only with --sim" in capsys.readouterr().err
    assert main(["fly", "missions/paper-5uav.yaml", "--sim", "--sim-radio-buffer", "4000", "--yes"]) == 2
    assert "--sim-radio-buffer: only with --sim-radio BAUD" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        main(["fly", "missions/paper-5uav.yaml", "--sim", "--sim-radio", "300", "--yes"])
    assert exc.value.code == 2 and "--sim-radio: expected an integer >= 1200 <= 2000000, got '300'" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        main(["fly", "missions/paper-5uav.yaml", "--sim", "--sim-radio", "57600", "--sim-radio-buffer", "100", "--yes"])
    assert exc.value.code == 2 and "--sim-radio-buffer: expected an integer >= 280" in capsys.readouterr().err


def test_the_simulated_radio_and_calibration_reach_the_simulated_fleets_config():
    import argparse

    from gcs_tau.commands import fly
    from gcs_tau.sim import SimConfig

    p = argparse.ArgumentParser()
    fly.add_arguments(p)
    args = p.parse_args(["m.yaml", "--sim", "--sim-radio", "57600", "--sim-radio-latency", "20", "--sim-radio-loss", "0.01",
                         "--sim-calibrated"])
    config = fly.sim_options(args)["sim_config"]
    assert config == {"calibrated": True, "radio_baud": 57600, "radio_buffer": 1850, "radio_latency_ms": 20.0, "radio_loss": 0.01}
    cfg = SimConfig(speedup=4.0, shared_port=True, **config)
    radio = cfg.radio(0)
    assert (radio.rate, radio.latency, radio.loss) == (4 * 5760.0, 0.02, 0.01)  # 4x faster in wall time, latency in sim s
    assert fly.sim_options(p.parse_args(["m.yaml", "--sim"]))["sim_config"] == {
        "calibrated": False, "radio_baud": None, "radio_buffer": 1850, "radio_latency_ms": 0.0, "radio_loss": 0.0}


def test_gcs_tau_sim_runs_a_calibrated_fleet_behind_one_radio_and_prints_its_figures(capsys):
    assert main(["sim", "--vehicles", "2", "--shared-port", "--radio", "57600", "--calibrated", "--duration", "0.5", "--speedup", "5"]) == 0
    err = capsys.readouterr().err
    assert "2 vehicle(s) on one shared port" in err and ", calibrated;" in err
    assert "# one radio for the fleet: 57600 baud = 5760 B/s both ways together, half duplex, 1850-byte buffer each end" in err
    assert "# radio udpout:127.0.0.1:" in err and " B up / " in err and "peak " in err
    assert main(["sim", "--vehicles", "2", "--radio-latency", "5"]) == 2
    assert "--radio-latency: only with --radio BAUD" in capsys.readouterr().err
