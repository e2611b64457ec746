"""Vectorised quadrotor translational dynamics with a cascaded position/velocity controller.

All vehicles of a fleet are stepped together: every state is an array with one row per
vehicle. Positions are in each vehicle's own local NED frame (metres from its EKF origin,
z down; the ground is the plane z = 0 at the spawn point), velocities m/s, accelerations
m/s^2, angles rad.

Model (one step of ``dt`` s, exact exponential discretisation of the lags):

1. Controller (ArduPilot ``AC_PosControl`` / PX4 ``mc_pos_control`` structure): velocity
   command ``v_c = v_ff + Kp_pos * (p_t - p)`` (position term per axis only where a
   position target is used), limited to the horizontal/up/down speed limits; acceleration
   command ``a_c = a_ff + Kp_vel * (v_c - v) + I`` (integrator ``Ki_vel``, clamped),
   horizontal part limited to ``amax_xy``.
2. Thrust vector ``f = a_c - g`` (specific force, NED). The tilt is limited to
   ``tilt_max`` keeping the vertical component, the magnitude to [``t_min``, ``t_max``].
   Desired roll/pitch follow from ``f`` and the current yaw.
3. Attitude lag: roll/pitch follow the desired angles as first-order lags (``tau_att``),
   thrust magnitude with ``tau_thrust``, yaw toward its target rate-limited.
4. Acceleration ``a = T * e(roll, pitch, yaw) + g - c_drag * (v - wind)``; semi-implicit
   Euler. Ground contact: the vehicle sits on the ground (z = 0, v = 0) until the net
   vertical force lifts it.
5. Wind: mean wind plus seeded Ornstein-Uhlenbeck gusts (``gust_sigma``, ``gust_tau``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

G = 9.80665
"""Standard gravity, m/s^2."""

Array = NDArray[np.float64]


@dataclass(frozen=True)
class DynamicsParams:
    """Controller and airframe constants shared by the fleet (SI units)."""

    kp_pos_xy: float = 1.0
    kp_pos_z: float = 1.0
    kp_vel_xy: float = 2.5
    kp_vel_z: float = 4.0
    ki_vel_xy: float = 0.5
    ki_vel_z: float = 1.0
    i_max: float = 2.0
    amax_xy: float = 8.0
    tilt_max: float = np.radians(35.0)
    t_min: float = 0.1 * G
    t_max: float = 2.0 * G
    tau_att: float = 0.12
    tau_thrust: float = 0.04
    yaw_rate_max: float = np.radians(90.0)
    tau_yaw: float = 0.3
    c_drag: float = 0.05
    gust_sigma: float = 0.0
    gust_tau: float = 2.0
    mean_wind: tuple[float, float, float] = (0.0, 0.0, 0.0)


class FleetDynamics:
    """State and one-step integrator of ``n`` quadrotors (one row each).

    Targets are written by the autopilots: ``tgt_pos``, ``tgt_vel``, ``tgt_acc`` (n, 3),
    ``use_pos`` (n, 3) bool, ``tgt_yaw`` (n,), speed limits ``vmax_xy``, ``vmax_up``,
    ``vmax_dn`` (n,), and ``motors`` (n,) bool (armed, spinning).
    """

    def __init__(self, n: int, params: DynamicsParams | None = None, rng: np.random.Generator | None = None,
                 yaw0: Array | None = None) -> None:
        self.n = n
        self.prm = params or DynamicsParams()
        self.rng = rng or np.random.default_rng(0)
        z3 = lambda: np.zeros((n, 3))
        self.p, self.v, self.a = z3(), z3(), z3()
        self.roll, self.pitch = np.zeros(n), np.zeros(n)
        self.yaw = np.zeros(n) if yaw0 is None else np.asarray(yaw0, float).copy()
        self.rates = z3()
        self.thrust = np.zeros(n)
        self.integ = z3()
        self.gust = z3()
        self.landed = np.ones(n, dtype=bool)
        self.motors = np.zeros(n, dtype=bool)
        self.tgt_pos, self.tgt_vel, self.tgt_acc = z3(), z3(), z3()
        self.use_pos = np.ones((n, 3), dtype=bool)
        self.tgt_yaw = self.yaw.copy()
        self.vmax_xy = np.full(n, 12.0)
        self.vmax_up = np.full(n, 5.0)
        self.vmax_dn = np.full(n, 3.0)
        self.c_drag = np.full(n, float(self.prm.c_drag))
        """linear drag per unit mass (1/s) of each vehicle (``DynamicsParams.c_drag`` unless a personality sets its own)"""
        self.ki_vel_xy = np.full(n, float(self.prm.ki_vel_xy))
        """horizontal velocity integrator gain (1/s^2) of each vehicle (``DynamicsParams.ki_vel_xy`` unless a
        personality sets its own)"""
        self._g = np.array([0.0, 0.0, G])

    @property
    def wind(self) -> Array:
        """Current wind (n, 3) m/s NED: mean plus gusts."""
        return np.asarray(self.prm.mean_wind, float)[None, :] + self.gust

    def step(self, dt: float) -> None:
        """Advance every vehicle by ``dt`` seconds."""
        prm = self.prm
        n = self.n
        # --- wind gusts (Ornstein-Uhlenbeck, exact discretisation)
        if prm.gust_sigma > 0.0:
            phi = np.exp(-dt / prm.gust_tau)
            self.gust = self.gust * phi + prm.gust_sigma * np.sqrt(1.0 - phi * phi) * self.rng.standard_normal((n, 3))
        # --- outer loop: position -> velocity command
        kp = np.array([prm.kp_pos_xy, prm.kp_pos_xy, prm.kp_pos_z])
        perr = np.where(self.use_pos, self.tgt_pos - self.p, 0.0)
        vc = self.tgt_vel + kp * perr
        hs = np.hypot(vc[:, 0], vc[:, 1])
        scale = np.where(hs > self.vmax_xy, self.vmax_xy / np.maximum(hs, 1e-9), 1.0)
        vc[:, 0] *= scale
        vc[:, 1] *= scale
        vc[:, 2] = np.clip(vc[:, 2], -self.vmax_up, self.vmax_dn)
        # --- inner loop: velocity -> acceleration command
        verr = vc - self.v
        flying = self.motors & ~self.landed
        ki = np.column_stack([self.ki_vel_xy, self.ki_vel_xy, np.full(n, prm.ki_vel_z)])
        self.integ = np.where(flying[:, None], np.clip(self.integ + ki * verr * dt, -prm.i_max, prm.i_max), 0.0)
        kv = np.array([prm.kp_vel_xy, prm.kp_vel_xy, prm.kp_vel_z])
        ac = self.tgt_acc + kv * verr + self.integ
        ha = np.hypot(ac[:, 0], ac[:, 1])
        scale = np.where(ha > prm.amax_xy, prm.amax_xy / np.maximum(ha, 1e-9), 1.0)
        ac[:, 0] *= scale
        ac[:, 1] *= scale
        # --- thrust vector with tilt and thrust limits
        f = ac - self._g
        f[:, 2] = np.minimum(f[:, 2], -prm.t_min)
        hmax = -f[:, 2] * np.tan(prm.tilt_max)
        hf = np.hypot(f[:, 0], f[:, 1])
        scale = np.where(hf > hmax, hmax / np.maximum(hf, 1e-9), 1.0)
        f[:, 0] *= scale
        f[:, 1] *= scale
        t_des = np.clip(np.linalg.norm(f, axis=1), prm.t_min, prm.t_max)
        zb = -f / np.linalg.norm(f, axis=1)[:, None]  # desired body z axis (down)
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        zx = c * zb[:, 0] + s * zb[:, 1]
        zy = -s * zb[:, 0] + c * zb[:, 1]
        roll_d = np.arcsin(np.clip(-zy, -1.0, 1.0))
        pitch_d = np.arctan2(zx, zb[:, 2])
        # --- attitude / thrust / yaw lags
        a_att = 1.0 - np.exp(-dt / prm.tau_att)
        a_thr = 1.0 - np.exp(-dt / prm.tau_thrust)
        roll_prev, pitch_prev, yaw_prev = self.roll, self.pitch, self.yaw
        on = self.motors
        self.roll = np.where(on & ~self.landed, self.roll + a_att * (roll_d - self.roll), 0.0)
        self.pitch = np.where(on & ~self.landed, self.pitch + a_att * (pitch_d - self.pitch), 0.0)
        self.thrust = np.where(on, self.thrust + a_thr * (t_des - self.thrust), 0.0)
        dyaw = np.mod(self.tgt_yaw - self.yaw + np.pi, 2.0 * np.pi) - np.pi
        step_yaw = np.clip(dyaw * (1.0 - np.exp(-dt / prm.tau_yaw)), -prm.yaw_rate_max * dt, prm.yaw_rate_max * dt)
        self.yaw = np.where(on & ~self.landed, np.mod(self.yaw + step_yaw + np.pi, 2.0 * np.pi) - np.pi, self.yaw)
        self.rates = np.stack(
            [(self.roll - roll_prev) / dt, (self.pitch - pitch_prev) / dt,
             (np.mod(self.yaw - yaw_prev + np.pi, 2.0 * np.pi) - np.pi) / dt], axis=1)
        # --- translational dynamics
        cr, sr, cp, sp = np.cos(self.roll), np.sin(self.roll), np.cos(self.pitch), np.sin(self.pitch)
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        bx, by, bz = cr * sp, -sr, cr * cp  # body z in the yaw frame
        body_z = np.stack([c * bx - s * by, s * bx + c * by, bz], axis=1)
        acc = -self.thrust[:, None] * body_z + self._g - self.c_drag[:, None] * (self.v - self.wind)
        # ground contact: stay down unless the net force lifts the vehicle
        on_ground = self.landed & (acc[:, 2] >= 0.0)
        acc = np.where(on_ground[:, None], 0.0, acc)
        v = np.where(on_ground[:, None], 0.0, self.v + acc * dt)
        p = self.p + v * dt
        touch = (p[:, 2] >= 0.0) & (v[:, 2] >= 0.0)
        p[:, 2] = np.where(touch, 0.0, p[:, 2])
        v = np.where(touch[:, None], 0.0, v)
        self.landed = touch | on_ground
        self.a = acc
        self.v = v
        self.p = p

    def hold_here(self, i: int) -> None:
        """Make vehicle ``i`` hold its current position (targets = state, zero feed-forward)."""
        self.tgt_pos[i] = self.p[i]
        self.tgt_vel[i] = 0.0
        self.tgt_acc[i] = 0.0
        self.use_pos[i] = True
