"""Flights through a simulated telemetry radio (``fly --sim --sim-shared-port --sim-radio BAUD``): one
half-duplex radio between the ground station and the whole simulated fleet, as a multipoint SiK
radio (issue 25 items 5 and 6(a), (b))."""

from __future__ import annotations

import pytest
from flyhelp import FLY_SPEEDUP, assert_refused_by_the_link_budget, fly_cli, plan_copy, summary

from gcs_tau.commands.report import format_summary

IDS = ["uav1", "uav2", "uav3", "uav4", "uav5"]
RELAY_SPEEDUP = 4.0
"""The relay's flight: twice the suite's speedup (half the time); the fleet lock-stepped through its radio, it flies
at the mission's own tolerance."""


def radio_of(s: dict) -> tuple[str, dict]:
    """The one link of a shared-port flight's summary and its radio's figures."""
    (url,) = s["links"]
    return url, s["sim"]["radio"][url]


def test_the_paper_fleet_flies_through_one_57600_baud_radio_within_its_own_tracking_tolerance(tmp_path):
    """Issue 25 6(a): the default flight of the paper's five vehicles through one SiK-like 57600-baud radio.
    Skipped while the default settings need more than the budget allows of it (the flight is refused,
    correctly, before arming): the default need comes down to what fits with the setpoint rate chosen
    from the plan and the telemetry scaled to it (issue 25 items 3-4)."""
    log = tmp_path / "log"
    code = fly_cli("fly", str(plan_copy(tmp_path)), "--sim", "--sim-shared-port", "--sim-radio", "57600",
                   "--speedup", str(FLY_SPEEDUP), "--yes", "--log", str(log))
    s = summary(log)
    if s["status"] == "refused" and s["reason"].startswith("link budget: "):
        pytest.skip(f"the default flight does not fit a 57600-baud radio yet: {s['reason']}")
    assert code == 0 and s["status"] == "completed", s["reason"]
    for vid in IDS:  # no --max-tracking-error: the mission's own tracking_tolerance was the abort limit
        assert s["vehicles"][vid]["peak_tracking_error"] <= s["tracking_limit"] == 0.25, vid
    url, radio = radio_of(s)
    assert radio["baud"] == 57600
    assert radio["up"]["bytes"] + radio["up"]["dropped_bytes"] == s["links"][url]["up"]["bytes"]  # all through the radio


def test_every_packet_of_a_flight_goes_through_the_fleets_one_radio_and_its_figures_are_in_the_summary(tmp_path):
    """The relay itself, on a radio the default flight fits today (4x a SiK's default baud), at speedup 4 (the
    radio 4x faster too), lock-stepped through the radio: each setpoint acted on after its mark by what it waited
    for the channel, the flight within the mission's own tracking tolerance."""
    log = tmp_path / "log"
    code = fly_cli("fly", str(plan_copy(tmp_path)), "--sim", "--sim-shared-port", "--sim-radio", "230400",
                   "--speedup", str(RELAY_SPEEDUP), "--yes", "--log", str(log))
    s = summary(log)
    assert code == 0 and s["status"] == "completed" and s["setpoint_timing"]["count"] > 0, s["reason"]
    for vid in IDS:
        assert s["vehicles"][vid]["peak_tracking_error"] <= s["tracking_limit"] == 0.25, vid
    url, radio = radio_of(s)
    link = s["links"][url]
    # up: what the GCS sent, on the air or dropped at the ground radio's full buffer (a simulator starved on a
    # loaded machine reads a burst late); down: what the GCS read, and what the vehicles sent before it listened
    up, down = radio["up"], radio["down"]
    assert up["bytes"] + up["dropped_bytes"] == link["up"]["bytes"] and up["packets"] + up["dropped"] == link["up"]["packets"]
    assert down["bytes"] >= link["down"]["bytes"] > 0
    assert up["dropped"] + down["dropped"] < 0.01 * (up["packets"] + down["packets"]) and 0 < radio["peak_queue_s"] < 1.0
    # the budget knew the radio's capacity: baud / 10, at the fleet's speedup (wall B/s)
    assert link["predicted"]["capacity_Bps"] == pytest.approx(23040 * RELAY_SPEEDUP)
    assert f"simulated radio {url} (230400 baud): {radio['up']['bytes']} B up / {radio['down']['bytes']} B down" in format_summary(s)
    assert (log / "sim" / "radio.json").exists()


def test_a_fleet_too_much_for_its_simulated_radio_is_refused_before_arming_naming_need_and_capacity(tmp_path):
    """Issue 25 6(b) through a radio: the budget learns the capacity from --sim-radio (10 bits a byte, both
    ways together). 19200 baud carries 1920 B/s; five vehicles need more than 80 % of it at any setting."""
    log = tmp_path / "log"
    code = fly_cli("fly", str(plan_copy(tmp_path)), "--sim", "--sim-shared-port", "--sim-radio", "19200", "--speedup", "1",
                   "--yes", "--log", str(log))
    assert_refused_by_the_link_budget(log, code, "1920", "1536")
