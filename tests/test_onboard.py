"""The on-board player (gcs_tau/onboard/tau_player.lua) in real Lua 5.3 and 5.4 interpreters (lupa)
against core/trajectory.py, and the legs file it reads (gcs_tau/onboard/legs.py)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from lupa import lua53, lua54
from planhelp import pass_parallel_plan

from gcs_tau.core.errors import InputError
from gcs_tau.core.trajectory import Segment, Trajectory
from gcs_tau.flight.setpoints import VehicleFrame
from gcs_tau.onboard import player_source
from gcs_tau.onboard.legs import fnv1a32, legs_text, parse_legs, read_legs, write_legs
from gcs_tau.planning.planner import plan_mission

# ArduCopter 4.6 runs Lua 5.3 (its SITL binary says so); newer ArduPilot moves to 5.4: both are run
RUNTIMES = pytest.mark.parametrize("lua", [lua53, lua54], ids=["lua5.3", "lua5.4"])
ORIGIN = (-35.3632, 149.1652, 584.0)
EKF = (-35.3641, 149.1671, 579.5)  # ~100 m S, ~170 m E and 4.5 m below the mission origin: a real offset

SAMPLER = """
local P, plan, times = ...
local out, res = {}, {}
for i = 1, #times do
  P.state_ned(plan, times[i], out)
  for q = 1, 9 do res[#res + 1] = string.format('%.17g', out[q]) end
end
return table.concat(res, ' ')
"""


def player(lua: Any) -> tuple[Any, Any]:
    """A fresh Lua runtime and the player's pure table (the file run where ArduPilot's globals are absent)."""
    rt = lua.LuaRuntime(unpack_returned_tuples=True)
    return rt, rt.execute(player_source())


def lua_parse(rt: Any, P: Any, text: str) -> tuple[Any, Any]:
    """``(plan, None)`` or ``(None, message)`` from the Lua parser."""
    plan, err = rt.eval("function(P, text) local plan, err = P.parse(text) return plan or false, err or false end")(P, text)
    return (plan or None), (err or None)


def python_ned(traj: Trajectory, vf: VehicleFrame, t: np.ndarray) -> np.ndarray:
    p, v, a = traj.state(t)
    return np.concatenate([vf.to_local_ned(p), vf.vec_to_local_ned(v), vf.vec_to_local_ned(a)], axis=1)


def lua_ned(rt: Any, P: Any, plan: Any, t: np.ndarray) -> np.ndarray:
    text = rt.execute(SAMPLER, P, plan, rt.table_from([float(x) for x in t]))
    return np.array([float(x) for x in text.split()]).reshape(-1, 9)


def frame(mission_frame: str = "enu") -> VehicleFrame:
    return VehicleFrame.build(mission_frame, ORIGIN, EKF)


# ------------------------------------------------------------------ plans to play


@pytest.fixture(scope="module")
def plans() -> dict[str, Trajectory]:
    """Trajectories of every kind the player must fly, each named for what it covers."""
    from gcs_tau.core.missionfile import mission_from_dict

    def mission(T: float, vehicles: list[dict[str, Any]], **fields: Any) -> Any:
        data = {"name": "t", "arrival_time": T, "limits": {"vmax": 5.0, "amax": 2.0}, "paz": {"diameter": 3.0, "height": 3.0},
                "safe_distance": 1.0, "vehicles": vehicles, "planner": {"particles": 20, "iterations": 60, "seed": 3}}
        data.update(fields)
        return mission_from_dict(data)

    # a crosses b's goal: only a delayed start (CR-DST) separates them (tests/test_planner.py's case)
    delay = mission(13.9, [{"id": "a", "start": [2, 10, 10], "goal": [35, 10, 10]},
                           {"id": "b", "start": [32, 20, 10], "goal": [32, 10, 10]}])
    # a head-on swap on one line: only inserted waypoints (CR-IIW) separate them
    swap = mission(20.0, [{"id": "a", "start": [2, 10, 10], "goal": [22, 10, 10]},
                          {"id": "b", "start": [22, 10, 10], "goal": [2, 10, 10]}])
    out: dict[str, Trajectory] = {}
    for name, m, strategy, stage in (("cr-dst tau-h", delay, "tau-h", "cr-dst"), ("cr-iiw tau-h", swap, "tau-h", "cr-iiw"),
                                     ("cr-iiw tau-g", swap, "tau-g", "cr-iiw"), ("cr-iiw tau-j", swap, "tau-j", "cr-iiw")):
        plan = plan_mission(m, strategy=strategy)
        assert plan.solved and plan.stage == stage
        for vid, tr in plan.trajectories.items():
            out[f"{name} {vid}"] = tr
    assert any(tr.t_start > 0 for k, tr in out.items() if k.startswith("cr-dst")), "no delayed start"
    assert all(any(len(tr.segments) > 1 for k, tr in out.items() if k.startswith(s)) for s in ("cr-iiw tau-h", "cr-iiw tau-g", "cr-iiw tau-j"))
    pp = pass_parallel_plan()
    out["pass straight uav1"] = pp.trajectories["uav1"]
    # pass legs with per-axis k, a delayed start, three legs (two overlaps) and a touching joint
    out["pass per-axis"] = Trajectory((
        Segment("tau-h", 1.5, 10.0, (0, 0, 5), (10, 3, 8), (0.9, 0.6, 1.0)),
        Segment("tau-h", 8.0, 8.0, (10, 3, 8), (4, 12, 6), (0.5, 0.8, 0.7)),
        Segment("tau-h", 16.0, 6.0, (4, 12, 6), (4, 20, 2), (0.3, 0.95, 0.45)),
    ), "pass")
    # the most overlap allowed: each leg starts as the one two before it ends (two legs move at all times)
    out["pass chained"] = Trajectory((
        Segment("tau-h", 0.0, 10.0, (0, 0, 5), (8, 0, 5), (0.7, 1.0, 1.0)),
        Segment("tau-h", 5.0, 10.0, (8, 0, 5), (8, 8, 7), (1.0, 0.55, 0.8)),
        Segment("tau-h", 10.0, 10.0, (8, 8, 7), (0, 8, 9), (0.6, 1.0, 0.9)),
        Segment("tau-h", 15.0, 5.0, (0, 8, 9), (0, 0, 5), (1.0, 0.4, 0.65)),
    ), "pass")
    out["stop tau-g per-axis"] = Trajectory((
        Segment("tau-g", 3.0, 7.0, (0, 0, 5), (-6, 2, 9), (0.2, 0.45, 0.33)),
        Segment("tau-g", 10.0, 9.0, (-6, 2, 9), (1, 7, 3), (0.49, 0.05, 0.25)),
    ))
    return out


def times_for(traj: Trajectory, rng: np.random.Generator, n: int = 1000) -> np.ndarray:
    """``n`` random times over the whole flight (and a second either side), plus every leg's ends exactly."""
    ends = [x for s in traj.segments for x in (s.t0, s.t1)]
    return np.concatenate([rng.uniform(-1.0, traj.t_end + 1.0, n), ends, [0.0]])


# ------------------------------------------------------------------ the player against core/trajectory.py


@RUNTIMES
def test_the_player_flies_exactly_the_plans_trajectories(lua, plans):
    rt, P = player(lua)
    vf = frame()
    rng = np.random.default_rng(30)
    worst = np.zeros(3)
    for name, traj in plans.items():
        plan, err = lua_parse(rt, P, legs_text("uav1", traj, vf))
        assert err is None, (name, err)
        t = times_for(traj, rng)
        diff = np.abs(lua_ned(rt, P, plan, t) - python_ned(traj, vf, t))
        per = diff.reshape(-1, 3, 3).max(axis=(0, 2))  # position, velocity, acceleration
        assert per[0] <= 1e-6 and per[1] <= 1e-6 and per[2] <= 1e-6, (name, per)
        worst = np.maximum(worst, per)
    print(f"{lua.__name__}: worst |Lua - Python| in LOCAL_NED: pos {worst[0]:.2e} m, vel {worst[1]:.2e} m/s, acc {worst[2]:.2e} m/s^2")


@RUNTIMES
def test_the_player_holds_at_the_start_before_a_delayed_start_and_at_the_goal_after(lua, plans):
    rt, P = player(lua)
    vf = frame()
    traj = plans["pass per-axis"]
    plan, _ = lua_parse(rt, P, legs_text("uav1", traj, vf))
    got = lua_ned(rt, P, plan, np.array([-5.0, 0.0, 1.0, traj.t_end, traj.t_end + 30.0]))
    start, goal = vf.to_local_ned(traj.start[None, :])[0], vf.to_local_ned(traj.goal[None, :])[0]
    assert np.allclose(got[:3, :3], start, atol=1e-9, rtol=0) and np.all(got[:3, 3:] == 0.0)
    assert np.allclose(got[3:, :3], goal, atol=1e-9, rtol=0) and np.all(got[3:, 3:] == 0.0)


# ------------------------------------------------------------------ the legs file


def test_legs_file_round_trips_bit_for_bit(tmp_path, plans):
    vf = frame("enu")
    for name, traj in plans.items():
        path = tmp_path / "legs.txt"
        h = write_legs(path, "uav-1.a", traj, vf)
        legs = read_legs(path)
        assert legs.vehicle_id == "uav-1.a" and legs.hash == h and legs.trajectory == traj, name
        assert np.array_equal(legs.m, vf.m) and np.array_equal(legs.b, vf.b)


def test_fnv1a32_matches_the_published_vectors_in_python_and_in_lua():
    # FNV-1a 32-bit reference values (Fowler, Noll, Vo): "" and "a" and "foobar"
    assert [fnv1a32(b""), fnv1a32(b"a"), fnv1a32(b"foobar")] == [0x811C9DC5, 0xE40C292C, 0xBF9CF968]
    for lua in (lua53, lua54):
        rt, P = player(lua)
        hx = rt.eval("function(P, s) return P.hex(P.fnv1a32(s)) end")
        assert [hx(P, s) for s in ("", "a", "foobar")] == ["811c9dc5", "e40c292c", "bf9cf968"]


@RUNTIMES
def test_lua_hashes_a_legs_file_as_python_does_in_chunks_or_whole(lua, plans):
    rt, P = player(lua)
    chunked = rt.eval("""function(P, s, n)
        local h = nil
        for i = 1, #s, n do h = P.fnv1a32(s, h, i, math.min(i + n - 1, #s)) end
        return P.hex(h) end""")
    for traj in plans.values():
        text = legs_text("uav1", traj, frame())
        payload = text[: text.rindex("fnv1a32 ")]
        want = format(fnv1a32(payload.encode()), "08x")
        assert text.endswith(f"fnv1a32 {want}\n")
        plan, err = lua_parse(rt, P, text)
        assert err is None and plan.hash == want
        assert chunked(P, payload, 7) == want and chunked(P, payload, 400) == want


def _rehash(payload: str) -> str:
    return payload + f"fnv1a32 {fnv1a32(payload.encode()):08x}\n"


@RUNTIMES
def test_a_corrupted_legs_file_is_refused_by_lua_and_python_naming_what(lua, plans):
    rt, P = player(lua)
    text = legs_text("uav1", plans["stop tau-g per-axis"], frame())
    payload = text[: text.rindex("fnv1a32 ")]
    lines = payload.splitlines(keepends=True)
    flipped = text.replace(" 7 ", " 8 ", 1)  # one digit of a leg's duration
    assert flipped != text
    cases = {
        "hash does not match": flipped,
        "last line": text[: len(text) // 2],  # cut short
        "line 6 (leg 1)": _rehash("".join(lines[:5]) + lines[5].replace("tau-g", "tau-x") + "".join(lines[6:])),
        "outside the admissible range": _rehash("".join(lines[:5]) + lines[5].rsplit(" ", 1)[0] + " 0.55\n" + "".join(lines[6:])),
        "'legs 2' but 1 leg lines": _rehash("".join(lines[:6])),
        "line 1": _rehash("gcs-tau-legs 2\n" + "".join(lines[1:])),
    }
    for expect, bad in cases.items():
        plan, err = lua_parse(rt, P, bad)
        assert plan is None and expect in err, (expect, err)
        with pytest.raises(InputError):
            parse_legs(bad)
    with pytest.raises(InputError, match="hash does not match"):
        parse_legs(flipped)


# ------------------------------------------------------------------ the vehicle glue, with fake bindings

FAKES = """
local P = ...
local F = { clock = 1000, mode = 4, files = {}, calls = {}, texts = {} }
local function vec()
  local v = { c = { 0.0, 0.0, 0.0 } }
  function v:x(q) if q == nil then return self.c[1] end self.c[1] = q end
  function v:y(q) if q == nil then return self.c[2] end self.c[2] = q end
  function v:z(q) if q == nil then return self.c[3] end self.c[3] = q end
  return v
end
F.env = {
  vehicle = {
    get_mode = function(self) return F.mode end,
    set_target_posvelaccel_NED = function(self, p, v, a, use_yaw, yaw, use_rate, rate, rel, extra)
      F.calls[#F.calls + 1] = { F.clock, p.c[1], p.c[2], p.c[3], v.c[1], v.c[2], v.c[3], a.c[1], a.c[2], a.c[3],
                                use_yaw, use_rate, rel, extra }
      return true
    end,
  },
  millis = function() return { toint = function(self) return F.clock end } end,
  gcs = { send_text = function(self, sev, text) F.texts[#F.texts + 1] = text end },
  Vector3f = vec,
  read_file = function(path) return F.files[path] end,
  legs_files = { "scripts/tau_legs.txt" }, start_files = { "scripts/tau_start.txt" },
}
F.glue = P.glue(F.env)
local next_fn = F.glue.update
function F.step()  -- one scheduler call: the delay asked for, or nil once the script has ended
  if next_fn == nil then return nil end
  local fn, delay = next_fn()
  next_fn = fn
  return delay
end
return F
"""


class Vehicle:
    """The glue driven as ArduPilot's scheduler would: each call after the delay it asked for."""

    def __init__(self, lua: Any) -> None:
        self.rt, self.P = player(lua)
        self.F = self.rt.execute(FAKES, self.P)

    def run_until(self, ms: int) -> int | None:
        delay: int | None = 0
        for _ in range(100_000):
            if self.F.clock >= ms:
                return delay
            delay = self.F.step()
            if delay is None:
                return None
            self.F.clock += max(int(delay), 1)
        raise AssertionError("the glue did not reach the time")

    def calls(self) -> np.ndarray:
        return np.array([[float(c[q]) for q in range(1, 11)] for c in self.F.calls.values()]).reshape(-1, 10)

    def texts(self) -> list[str]:
        return list(self.F.texts.values())


def _start_file(h: str, ms: int) -> str:
    return f"gcs-tau-start 1\nhash {h}\nstart_ms {ms}\n"


@RUNTIMES
def test_glue_waits_for_legs_and_start_then_plays_in_guided_and_stops_on_a_mode_change(lua, plans):
    traj = plans["pass per-axis"]
    vf = frame()
    text = legs_text("uav7", traj, vf)
    h = text.split()[-1]
    car = Vehicle(lua)
    car.run_until(3000)
    assert "tau: no legs file yet" in car.texts() and len(car.F.calls) == 0
    car.F.files["scripts/tau_legs.txt"] = text
    car.run_until(6000)
    assert f"tau: uav7 3 pass legs hash {h}" in car.texts()
    assert car.F.glue.state == "wait" and len(car.F.calls) == 0  # legs loaded, no start: nothing commanded
    car.F.files["scripts/tau_start.txt"] = _start_file("0badf00d", 9000)  # a start for other legs
    car.run_until(8000)
    assert any("tau start: for legs 0badf00d" in x for x in car.texts()) and len(car.F.calls) == 0
    car.F.files["scripts/tau_start.txt"] = _start_file(h, 7000)  # already 1 s past: flying it would jump
    car.run_until(10_000)
    assert "tau start: start_ms 7000 already past: refused" in car.texts() and len(car.F.calls) == 0
    start = 12_000
    car.F.files["scripts/tau_start.txt"] = _start_file(h, start)
    car.run_until(start - 1)
    assert len(car.F.calls) == 0 and car.F.glue.state == "wait"  # before the start: nothing
    car.run_until(start + 9_000)
    rows = car.calls()
    assert len(rows) > 400 and rows[0, 0] >= start
    assert np.all(np.diff(rows[:, 0]) == 20)  # 50 Hz on the vehicle's clock
    want = python_ned(traj, vf, (rows[:, 0] - start) / 1000.0)
    assert np.abs(rows[:, 1:] - want).max() <= 1e-6
    last = car.F.calls[len(car.F.calls)]
    assert (last[11], last[12], last[13], last[14]) == (False, False, False, None)  # no yaw, no yaw rate, 8 arguments
    n = len(car.F.calls)
    car.F.mode = 5  # LOITER: the pilot or the ground station took over
    assert car.run_until(start + 12_000) is None  # the script ended
    assert len(car.F.calls) == n and "tau: mode 5 is not GUIDED: stopped" in car.texts()


@RUNTIMES
def test_glue_plays_to_the_goal_then_ends(lua, plans):
    traj = next(tr for k, tr in plans.items() if k.startswith("cr-dst") and tr.t_start > 0)  # a delayed start
    vf = frame()
    text = legs_text("b", traj, vf)
    h = text.split()[-1]
    car = Vehicle(lua)
    car.F.files["scripts/tau_legs.txt"] = text
    car.F.files["scripts/tau_start.txt"] = _start_file(h, 5000)
    end_ms = 5000 + int(traj.t_end * 1000)
    assert car.run_until(end_ms + 10_000) is None
    rows = car.calls()
    assert rows[-1, 0] <= end_ms + 1000 + 20 and f"tau: done, hash {h}" in car.texts()
    goal = vf.to_local_ned(traj.goal[None, :])[0]
    assert np.allclose(rows[-1, 1:4], goal, atol=1e-9, rtol=0) and np.all(rows[-1, 4:] == 0.0)


@RUNTIMES
def test_glue_reports_a_corrupted_legs_file_and_commands_nothing(lua, plans):
    text = legs_text("uav1", plans["stop tau-g per-axis"], frame())
    car = Vehicle(lua)
    car.F.files["scripts/tau_legs.txt"] = text.replace(" 7 ", " 8 ", 1)
    car.run_until(5000)
    assert any("hash does not match" in x for x in car.texts())
    assert car.F.glue.state == "load" and len(car.F.calls) == 0


@RUNTIMES
def test_the_file_run_as_arducopter_runs_it_schedules_the_glue(lua):
    rt = lua.LuaRuntime(unpack_returned_tuples=True)
    rt.execute("""
        texts = {}
        vehicle = { get_mode = function() return 0 end }
        millis = function() return { toint = function() return 0 end } end
        gcs = { send_text = function(self, sev, text) texts[#texts + 1] = text end }
        Vector3f = function() return {} end""")
    fn, delay = rt.execute(player_source())
    assert delay == 1000 and rt.eval("texts[1]") == "tau: player loaded"
    again, d2 = fn()  # no legs file in the interpreter's folder: it asks again in a second
    assert again is not None and d2 == 1000


@RUNTIMES
@pytest.mark.parametrize("kind", ["pass chained", "150 stop legs"])
def test_every_glue_call_stays_well_inside_arducopters_instruction_budget(lua, plans, kind):
    """ArduPilot aborts a script call past SCR_VM_I_COUNT VM instructions (10,000 by default): loading
    (hashing, parsing) is spread over calls, and one playing tick is small."""
    if kind == "pass chained":
        traj = plans[kind]
    else:
        pts = np.cumsum(np.full((151, 3), 0.5), axis=0)
        traj = Trajectory.from_points("tau-h", pts, np.arange(151) * 0.5, np.full((150, 3), 0.7))
    text = legs_text("uav1", traj, frame())
    h = text.split()[-1]
    car = Vehicle(lua)
    car.F.files["scripts/tau_legs.txt"] = text
    car.F.files["scripts/tau_start.txt"] = _start_file(h, 60_000)  # after the loading
    worst = car.rt.execute("""
        local F = ...
        local worst = {}
        for i = 1, 3000 do
          local n, state = 0, F.glue.state
          debug.sethook(function() n = n + 1 end, "", 1)
          local d = F.step()
          debug.sethook()
          worst[state] = math.max(worst[state] or 0, n)
          if d == nil or #F.calls >= 200 then break end
          F.clock = F.clock + d
        end
        return worst""", car.F)
    got = {k: int(v) for k, v in worst.items()}
    print(f"{lua.__name__} {kind} ({len(text)} bytes): most VM instructions in one call, by state: {got}")
    assert len(car.F.calls) >= 200 and set(got) == {"load", "wait", "play"}
    assert max(got.values()) < 5000, got
