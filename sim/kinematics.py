"""A kinematic multicopter: position and velocity under speed and acceleration limits.

A pure step function: ``step(state, target, limits, dt_s) -> state``. NED metres about the
vehicle's home, z down; the ground is at ``z = ground_down_m`` (0 at home).
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class KinematicLimits:
    """Limits of the airframe (PX4 defaults: MPC_XY_VEL_MAX, MPC_Z_VEL_MAX_UP/DN, MPC_ACC_*)."""

    max_h_speed_mps: float = 12.0
    max_up_mps: float = 3.0
    max_down_mps: float = 1.5
    max_h_acc_mps2: float = 3.0
    max_v_acc_mps2: float = 4.0
    max_yaw_rate_dps: float = 45.0
    position_gain_per_s: float = 1.0


@dataclass(frozen=True)
class KinematicState:
    """Where the vehicle is: NED position (m) and velocity (m/s) about home, yaw (rad), ground contact."""

    n_m: float = 0.0
    e_m: float = 0.0
    d_m: float = 0.0
    vn_mps: float = 0.0
    ve_mps: float = 0.0
    vd_mps: float = 0.0
    yaw_rad: float = 0.0
    on_ground: bool = True


@dataclass(frozen=True)
class MotionTarget:
    """What the controller tracks: a position (NED m), a velocity feed-forward (m/s), or both.

    ``max_h_speed_mps`` caps the horizontal speed below the airframe's (cruise speed of a mode).
    A target with neither position nor velocity holds the current velocity at zero.
    """

    position_ned_m: tuple[float, float, float] | None = None
    velocity_ned_mps: tuple[float, float, float] | None = None
    yaw_rad: float | None = None
    max_h_speed_mps: float | None = None
    max_up_mps: float | None = None
    max_down_mps: float | None = None


def _toward(current: float, desired: float, max_delta: float) -> float:
    d = desired - current
    return desired if abs(d) <= max_delta else current + math.copysign(max_delta, d)


def step(state: KinematicState, target: MotionTarget, limits: KinematicLimits, dt_s: float,
         ground_down_m: float = 0.0) -> KinematicState:
    """Advance ``state`` by ``dt_s`` seconds toward ``target``."""
    vn_d = ve_d = vd_d = 0.0
    if target.velocity_ned_mps is not None:
        vn_d, ve_d, vd_d = target.velocity_ned_mps
    if target.position_ned_m is not None:
        k = limits.position_gain_per_s
        pn, pe, pd = target.position_ned_m
        vn_d += k * (pn - state.n_m)
        ve_d += k * (pe - state.e_m)
        vd_d += k * (pd - state.d_m)
    vmax = min(limits.max_h_speed_mps, target.max_h_speed_mps or limits.max_h_speed_mps)
    h = math.hypot(vn_d, ve_d)
    if h > vmax:
        vn_d, ve_d = vn_d * vmax / h, ve_d * vmax / h
    up = min(limits.max_up_mps, target.max_up_mps or limits.max_up_mps)
    down = min(limits.max_down_mps, target.max_down_mps or limits.max_down_mps)
    vd_d = max(-up, min(down, vd_d))
    # Horizontal acceleration limited as a vector, vertical on its own.
    dvn, dve = vn_d - state.vn_mps, ve_d - state.ve_mps
    dv = math.hypot(dvn, dve)
    amax = limits.max_h_acc_mps2 * dt_s
    if dv > amax:
        dvn, dve = dvn * amax / dv, dve * amax / dv
    vn, ve = state.vn_mps + dvn, state.ve_mps + dve
    vd = _toward(state.vd_mps, vd_d, limits.max_v_acc_mps2 * dt_s)
    n, e, d = state.n_m + vn * dt_s, state.e_m + ve * dt_s, state.d_m + vd * dt_s
    on_ground = False
    if d >= ground_down_m:
        d, on_ground = ground_down_m, True
        vd = min(vd, 0.0)
        if vd == 0.0:
            vn = ve = 0.0  # friction: a landed vehicle does not slide
    yaw = state.yaw_rad
    if target.yaw_rad is not None and not on_ground:
        err = (target.yaw_rad - yaw + math.pi) % (2 * math.pi) - math.pi
        yaw = yaw + max(-1, min(1, err / max(1e-9, math.radians(limits.max_yaw_rate_dps) * dt_s))) * math.radians(limits.max_yaw_rate_dps) * dt_s
        yaw = (yaw + math.pi) % (2 * math.pi) - math.pi
    return KinematicState(n, e, d, vn, ve, vd, yaw, on_ground)


@dataclass(frozen=True)
class Battery:
    """A draining battery: remaining share (0..1) and voltage of a 4S pack."""

    remaining: float = 1.0
    capacity_s: float = 1500.0  # seconds of hover from full
    cells: int = 4

    def drain(self, dt_s: float, armed: bool) -> "Battery":
        """The battery after ``dt_s`` seconds (idle draws a twentieth of flight)."""
        rate = 1.0 if armed else 0.05
        return Battery(max(0.0, self.remaining - rate * dt_s / self.capacity_s), self.capacity_s, self.cells)

    @property
    def voltage_v(self) -> float:
        """Pack voltage: 3.5 V a cell when empty to 4.2 V when full."""
        return self.cells * (3.5 + 0.7 * self.remaining)
