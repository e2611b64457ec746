"""`gcs-tau view` and `fly --view` without a browser: a flight log replayed at any time, the live source's events,
the read-only server, its token."""

from __future__ import annotations

import json
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from planhelp import straight_plan

from gcs_tau import cli
from gcs_tau.core.errors import InputError
from gcs_tau.flight.log import FlightLog
from gcs_tau.planning.planfile import plan_text
from gcs_tau.view.live import LiveState
from gcs_tau.view.replay import LogReplay, ReplaySource
from gcs_tau.view.server import ViewServer, is_loopback, parse_bind, token_for
from gcs_tau.view.state import planned_positions

OFFSET = np.array([0.0, 0.2, 0.0])


@pytest.fixture
def logdir(tmp_path: Path) -> Path:
    """A small flight log written with the flight's own log writer: every vehicle 0.2 m north of its
    plan, sampled every 0.5 s from -2 s to 12 s, aborted at t = 10 s (uav3 lost its telemetry at 6 s)."""
    plan = straight_plan()
    root = tmp_path / "log"
    with FlightLog(root, list(plan.trajectories)) as log:
        log.write_plan_text(plan_text(plan))
        log.event("start")
        log.mission_time = -1.0
        log.event("holding start", vehicle="uav1")
        log.mission_time = 0.0
        log.event("mission start")
        for t in np.arange(-2.0, 12.01, 0.5):
            for vid, tr in plan.trajectories.items():
                if vid == "uav3" and t > 6.0:
                    continue
                p = tr.state(np.array([max(t, 0.0)]))[0][0] + OFFSET
                log.track(vid, [t, *p, 0.0, 0.0, 0.0, "GUIDED" if t >= -1.0 else "STABILIZE", 1])
        log.mission_time = 10.0
        log.event("abort", reason="tracking error of uav2 is 0.6 m (limit 0.5 m)")
        log.write_summary({"status": "aborted", "abort_reason": "tracking error of uav2 is 0.6 m (limit 0.5 m)",
                           "tracking_limit": 0.5})
    return root


def test_the_replay_shows_each_vehicle_at_any_time(logdir: Path) -> None:
    r = LogReplay(logdir)
    plan = straight_plan()
    assert r.t_span == (-2.0, 12.0)
    s = r.state_at(5.2)
    assert [v["id"] for v in s["vehicles"]] == list(plan.trajectories)
    for v in s["vehicles"]:
        tr = plan.trajectories[v["id"]]
        # reported: the last sample at or before t (5.0 s), as it was logged; planned: the plan at t
        assert np.allclose(v["reported"], tr.state(np.array([5.0]))[0][0] + OFFSET, atol=1e-3)
        assert np.allclose(v["planned"], tr.state(np.array([5.2]))[0][0], atol=1e-3)
        expect = np.linalg.norm(tr.state(np.array([5.0]))[0][0] + OFFSET - tr.state(np.array([5.2]))[0][0])
        assert v["tracking_error"] == pytest.approx(expect, abs=1e-3)
        assert v["mode"] == "GUIDED" and v["armed"] is True and v["phase"] == "mission"
    assert s["abort_reason"] is None and s["status"] == "replaying"
    assert s["min_separation"]["value"] == pytest.approx(s["planned_min_separation"]["value"], abs=0.5)
    # before the start: the phase from the events, no tracking error yet, no event from the future
    early = r.state_at(-0.5)
    v1 = early["vehicles"][0]
    assert v1["phase"] == "holding start" and v1["tracking_error"] is None
    assert not any("mission start" in e for e in early["events"])
    assert r.state_at(-3.0)["vehicles"][0]["reported"] is None  # before its first telemetry
    late = r.state_at(11.0)
    assert "uav2 is 0.6 m" in late["abort_reason"]
    assert np.allclose(late["vehicles"][2]["reported"], r.state_at(6.0)["vehicles"][2]["reported"])  # uav3: its last report
    assert r.state_at(12.0)["status"] == "aborted"


def test_the_replay_moves_at_its_speed_and_holds_the_end(logdir: Path) -> None:
    now = [100.0]
    src = ReplaySource(LogReplay(logdir), speed=4.0, clock=lambda: now[0])
    assert src.now() == -2.0
    now[0] += 1.0
    assert src.now() == pytest.approx(2.0)
    assert src.snapshot()["t"] == pytest.approx(2.0)
    now[0] += 100.0
    assert src.now() == 12.0
    assert src.layout()["speed"] == 4.0 and src.layout()["ids"] == list(straight_plan().trajectories)
    with pytest.raises(InputError, match="--speed"):
        ReplaySource(LogReplay(logdir), speed=0.0)
    later = ReplaySource(LogReplay(logdir), speed=1.0, start=3.0, clock=lambda: now[0])
    assert later.now() == 3.0
    assert ReplaySource(LogReplay(logdir), start=-50.0, clock=lambda: now[0]).now() == -2.0  # not before the log
    with pytest.raises(InputError, match="--start"):
        ReplaySource(LogReplay(logdir), start=13.0)


def test_bind_addresses() -> None:
    assert parse_bind("8080") == ("127.0.0.1", 8080)
    assert parse_bind("0.0.0.0:0") == ("0.0.0.0", 0)
    assert parse_bind("[::1]:9000") == ("::1", 9000)
    for bad in ("x", "127.0.0.1:99999", "host:", ""):
        with pytest.raises(InputError, match="--port"):
            parse_bind(bad)
    assert is_loopback("127.0.0.1") and is_loopback("::1") and is_loopback("localhost") and is_loopback("127.1.2.3")
    assert not is_loopback("0.0.0.0") and not is_loopback("192.168.1.2") and not is_loopback("example.org")


def _get(url: str) -> tuple[int, bytes]:
    try:
        with urllib.request.urlopen(url, timeout=10) as r:
            return r.status, r.read()
    except urllib.error.HTTPError as err:
        return err.code, err.read()


def test_the_server_serves_the_page_and_the_state_read_only(logdir: Path) -> None:
    with ViewServer(ReplaySource(LogReplay(logdir), speed=1.0), "127.0.0.1", 0) as server:
        base = server.url
        code, page = _get(base)
        assert code == 200 and b'id="view-drawn"' in page and b"http" not in page.replace(b"http://www.w3.org", b"")
        code, js = _get(base + "plotly.min.js")
        assert code == 200 and len(js) > 1_000_000
        code, body = _get(base + "layout.json")
        assert code == 200 and json.loads(body)["ids"] == ["uav1", "uav2", "uav3", "uav4", "uav5"]
        code, body = _get(base + "state.json")
        assert code == 200 and len(json.loads(body)["vehicles"]) == 5
        assert _get(base + "nothing")[0] == 404
        req = urllib.request.Request(base + "state.json", data=b"{}", method="POST")
        with pytest.raises(urllib.error.HTTPError) as err:
            urllib.request.urlopen(req, timeout=10)
        assert err.value.code == 501  # read-only: nothing but GET


def test_a_token_guards_every_route(logdir: Path) -> None:
    with ViewServer(ReplaySource(LogReplay(logdir)), "127.0.0.1", 0, token="s3cret") as server:
        port = server.address[1]
        assert server.url == f"http://127.0.0.1:{port}/?token=s3cret"
        for path in ("", "state.json", "layout.json", "plotly.min.js"):
            assert _get(f"http://127.0.0.1:{port}/{path}")[0] == 403
            assert _get(f"http://127.0.0.1:{port}/{path}?token=wrong")[0] == 403
            assert _get(f"http://127.0.0.1:{port}/{path}?token=s3cret")[0] == 200


def test_view_command_refuses_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["view", str(tmp_path)]) == 2
    assert "not a flight log folder" in capsys.readouterr().err
    assert cli.main(["view", str(tmp_path), "--port", "99999"]) == 2
    assert "--port" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        cli.main(["view", str(tmp_path), "--speed", "nan"])
    assert e.value.code == 2


def test_a_damaged_log_is_bad_input(logdir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (logdir / "summary.json").write_text('{"status": "aborted", "status": "completed"}')
    assert cli.main(["view", str(logdir), "--port", "0"]) == 2
    assert "summary.json" in capsys.readouterr().err
    (logdir / "summary.json").write_text("{}")
    (logdir / "track" / "uav1.csv").write_text("t,x,y,z,vx,vy,vz,mode,armed\n0.0,1.0,oops,3,0,0,0,GUIDED,1\n")
    assert cli.main(["view", str(logdir), "--port", "0", "--start", "500"]) == 2
    assert "uav1.csv: line 2: column y" in capsys.readouterr().err


def test_a_server_bound_elsewhere_than_loopback_needs_a_token() -> None:
    for host in ("0.0.0.0", "192.168.1.2", "::"):
        token = token_for(host)
        assert token is not None and len(token) >= 16 and token != token_for(host)  # fresh each time
    assert token_for("127.0.0.1") is None and token_for("::1") is None and token_for("localhost") is None
    with ViewServer.for_address(LiveState(straight_plan(), (-3.0, 12.0)), "127.0.0.1", 0) as server:
        assert server.token is None and _get(server.url + "state.json")[0] == 200


def test_the_live_source_shows_the_flight_before_its_first_status_and_its_abort_in_the_events() -> None:
    plan = straight_plan()
    live = LiveState(plan, (-3.0, 12.0), tracking_limit=0.5)
    layout = live.layout()
    assert layout["ids"] == list(plan.trajectories) and layout["source"] == "live" and layout["tracking_limit"] == 0.5
    snap = live.snapshot()
    assert snap["status"] == "connecting" and snap["abort_reason"] is None and snap["events"] == []
    starts = [tr.state(np.array([tr.t_start]))[0][0] for tr in plan.trajectories.values()]
    assert np.allclose([v["planned"] for v in snap["vehicles"]], starts)  # ENU: display = mission frame
    assert all(v["reported"] is None for v in snap["vehicles"])
    live.event("mission start", None, 0.0, {})
    live.event("abort", None, 4.5, {"reason": "separation 0.8 m between uav1 and uav2 below safe_distance 1 m"})
    with ViewServer(live, "127.0.0.1", 0, token="s3cret") as server:
        assert _get(server.url.replace("s3cret", "wrong") + "")[0] == 403
        port = server.address[1]
        code, body = _get(f"http://127.0.0.1:{port}/state.json?token=s3cret")
    state = json.loads(body)
    assert code == 200 and state["status"] == "aborted"
    assert state["abort_reason"] == "separation 0.8 m between uav1 and uav2 below safe_distance 1 m"
    assert state["events"][-1].endswith("fleet: abort (reason=separation 0.8 m between uav1 and uav2 below safe_distance 1 m)")
    assert "+4.50 s" in state["events"][-1]


def test_the_live_source_keeps_the_plan_where_it_is_at_any_time() -> None:
    plan = straight_plan()
    live = LiveState(plan, (-3.0, 12.0))
    for t in (-5.0, 0.0, 0.37, 3.21, 7.5, 1e3):
        assert np.allclose(live.planned_at(t), planned_positions(plan, t), atol=0.01)
