"""Real flight stacks on one link: three ArduCopter 4.6 SITL behind one MAVProxy (its three
``--master`` links, one ``--out``), flown by gcs-tau through that single connection, each vehicle
told apart by its sysid (issue 25).

MAVProxy runs with ``--streamrate -1``: by default it asks its first vehicle for every stream at
4 Hz (REQUEST_DATA_STREAM), which resets the 10 Hz position stream gcs-tau asked for to 4 Hz and
adds ~2 kB/s of streams nobody reads (measured: that vehicle's downlink 4.3 kB/s against 2.5 kB/s
for the other two, its position 4 Hz and 210 ms late, and the flight aborted at 0.52 m)."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from flyhelp import fly_cli
from realfleet import AC_RMS
from realflight import flight_figures
from test_fly_forward import free_udp_port

from gcs_tau.flight.log import read_summary
from gcs_tau.mavlink.tlog import tlog_messages
from gcs_tau.sitl.ring import AC_TOLERANCE, ring_mission

pytestmark = [pytest.mark.timeout(420), pytest.mark.xdist_group("real-stacks")]
MAVPROXY = Path(sys.executable).parent / "mavproxy.py"


@pytest.mark.skipif(shutil.which(str(MAVPROXY)) is None and not MAVPROXY.exists(), reason="mavproxy.py is not installed (pip install mavproxy)")
def test_three_ardupilot_sitl_behind_one_mavproxy_fly_through_one_connection(ardupilot_fleet, tmp_path, real_figures):
    vehicles = ardupilot_fleet.vehicles
    port = free_udp_port()
    url = f"udpin:127.0.0.1:{port}"
    masters = [a for v in vehicles for a in ("--master", v.stack.connection)]
    router = subprocess.Popen([sys.executable, str(MAVPROXY), *masters, "--out", f"udp:127.0.0.1:{port}", "--daemon",
                               "--non-interactive", "--streamrate", "-1", "--state-basedir", str(tmp_path / "mavproxy")],
                              stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=tmp_path)
    log = tmp_path / "log"
    try:
        mission = ring_mission(tmp_path / "ac-shared.yaml", "ac-shared", vehicles, tolerance=AC_TOLERANCE)
        args = [a for v in vehicles for a in ("--connect", f"{v.id}={url}@{v.stack.sysid}")]
        code = fly_cli("fly", str(mission), *args, "--yes", "--end", "land", "--log", str(log))
    finally:
        router.terminate()
        try:
            router.wait(timeout=10)
        except subprocess.TimeoutExpired:
            router.kill()
            router.wait()
    fig = flight_figures(log)
    real_figures("3 ArduCopter SITL behind one MAVProxy, one connection", fig)
    s = read_summary(log)
    assert code == 0, s["reason"]
    (link,) = s["links"].values()
    assert link["vehicles"] == [v.id for v in vehicles]
    for v in vehicles:
        f = fig["vehicles"][v.id]
        assert f["rms"] <= AC_RMS and f["max"] <= AC_TOLERANCE, (v.id, f)
        assert {m.get_srcSystem() for m in tlog_messages(log / f"{v.id}.tlog")} <= {v.stack.sysid, 255}, v.id
        assert s["vehicles"][v.id]["traffic"]["mission"]["up_Bps"] > 0
