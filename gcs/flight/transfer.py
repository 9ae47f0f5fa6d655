"""Transfer legs: rest to rest within the speed and acceleration limits (trapezoidal speed profiles),
and a transfer chained to the formation's trajectory. The transfers themselves: :mod:`gcs.flight.spread`."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gcs.vehicles.offboard import NedTrajectory
from planner.formation_model import VehicleLimits

TRANSFER_SPEED_MPS = 5.0
TRANSFER_CLIMB_MPS = 2.5


#: Transfer legs: (top speed m/s, acceleration m/s²) across, up and down (PX4's MPC_Z_VEL_MAX_UP 3 and
#: MPC_Z_VEL_MAX_DN 1.5 m/s, with margin).
TRANSFER_ACROSS = (TRANSFER_SPEED_MPS, 1.0)
TRANSFER_UP = (TRANSFER_CLIMB_MPS, 0.5)
TRANSFER_DOWN = (1.2, 0.5)


@dataclass(frozen=True)
class TransferLimits:
    """(top speed m/s, acceleration m/s²) of transfer legs across, up and down."""

    across: tuple[float, float] = TRANSFER_ACROSS
    up: tuple[float, float] = TRANSFER_UP
    down: tuple[float, float] = TRANSFER_DOWN

    @classmethod
    def within(cls, limits: VehicleLimits) -> "TransferLimits":
        """The default transfer profiles, slowed where the vehicles' own limits (as read from them,
        with headroom: :func:`gcs.flight.limits.formation_limits`) are tighter."""
        def cap(default, speed, accel):
            return (min(default[0], speed), min(default[1], accel))
        return cls(cap(TRANSFER_ACROSS, limits.max_speed_mps, limits.max_accel_mps2),
                   cap(TRANSFER_UP, limits.max_climb_mps, limits.max_accel_up_mps2),
                   cap(TRANSFER_DOWN, limits.max_descent_mps, limits.max_accel_down_mps2))


def trapezoid_min_s(length_m: float, vmax: float, amax: float) -> float:
    """Least time of a rest-to-rest leg of ``length_m`` with top speed ``vmax`` and acceleration ``amax``."""
    if length_m <= vmax * vmax / amax:
        return 2.0 * np.sqrt(length_m / amax)
    return length_m / vmax + vmax / amax


def trapezoid_profile(t: np.ndarray, length_m: float, duration_s: float, amax: float) -> tuple[np.ndarray, np.ndarray]:
    """Distance and speed along a rest-to-rest leg of ``length_m`` taking ``duration_s`` (at least its
    minimum) with acceleration ``amax``: accelerate, cruise, brake."""
    if length_m <= 0:
        return np.zeros_like(t), np.zeros_like(t)
    a, T = amax, duration_s
    disc = max(a * a * T * T - 4.0 * a * length_m, 0.0)
    v = (a * T - np.sqrt(disc)) / 2.0  # the cruise speed that makes the leg last T
    ta = v / a
    s = np.where(t < ta, 0.5 * a * t * t,
                 np.where(t < T - ta, 0.5 * a * ta * ta + v * (t - ta), length_m - 0.5 * a * (T - t) ** 2))
    ds = np.where(t < ta, a * t, np.where(t < T - ta, v, a * (T - t)))
    return np.clip(s, 0.0, length_m), np.clip(ds, 0.0, None)


def chain_trajectories(a: NedTrajectory, b: NedTrajectory) -> NedTrajectory:
    """``a`` then ``b`` (``b``'s times shifted to start just after ``a`` ends)."""
    tb = b.t_s + a.t_s[-1] + 0.1
    return NedTrajectory(np.concatenate([a.t_s, tb]), np.vstack([a.position_ned_m, b.position_ned_m]),
                         np.vstack([a.velocity_ned_mps, b.velocity_ned_mps]))
