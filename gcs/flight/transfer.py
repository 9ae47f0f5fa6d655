"""Transfers: from where a vehicle is to where its part of the plan starts, climbing first and never
through the ground, each leg rest to rest within the speed and acceleration limits."""

from __future__ import annotations

import numpy as np

from gcs.vehicles.offboard import NedTrajectory

TRANSFER_SPEED_MPS = 5.0


TRANSFER_CLIMB_MPS = 2.5


#: Transfer legs: (top speed m/s, acceleration m/s²) across, up and down (PX4's MPC_Z_VEL_MAX_UP 3 and
#: MPC_Z_VEL_MAX_DN 1.5 m/s, with margin).
TRANSFER_ACROSS = (TRANSFER_SPEED_MPS, 1.0)


TRANSFER_UP = (TRANSFER_CLIMB_MPS, 0.5)


TRANSFER_DOWN = (1.2, 0.5)


def transfer_legs_ned(start_ned: np.ndarray, end_ned: np.ndarray) -> list[np.ndarray]:
    """Corners of a transfer that never cuts through the ground between two points: climb first
    when the end is higher, then across; across first when it is lower, then down. ``(3,)`` NED
    points, ``start`` first and ``end`` last."""
    s, e = np.asarray(start_ned, float), np.asarray(end_ned, float)
    mid = np.array([s[0], s[1], e[2]]) if e[2] < s[2] else np.array([e[0], e[1], s[2]])
    if min(np.linalg.norm(mid - s), np.linalg.norm(mid - e)) <= 0.5:
        return [s, e]  # straight up, down or across
    return [s, mid, e]


def _leg_limits(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    d = b - a
    if np.linalg.norm(d[:2]) >= abs(d[2]):
        return TRANSFER_ACROSS
    return TRANSFER_UP if d[2] < 0 else TRANSFER_DOWN


def _trapezoid_min_s(length_m: float, vmax: float, amax: float) -> float:
    if length_m <= vmax * vmax / amax:
        return 2.0 * np.sqrt(length_m / amax)
    return length_m / vmax + vmax / amax


def _trapezoid(t: np.ndarray, length_m: float, duration_s: float, amax: float) -> tuple[np.ndarray, np.ndarray]:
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


def _transfer_legs(start_ned: np.ndarray, end_ned: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """Each leg of :func:`transfer_legs_ned` as (from, to, least seconds within its limits)."""
    pts = transfer_legs_ned(start_ned, end_ned)
    return [(a, b, _trapezoid_min_s(float(np.linalg.norm(b - a)), *_leg_limits(a, b))) for a, b in zip(pts, pts[1:])]


def transfer_duration_s(start_ned: np.ndarray, end_ned: np.ndarray) -> float:
    """Least time of the transfer of :func:`transfer_legs_ned`, each leg within its speed and acceleration."""
    return max(1.0, sum(m for _, _, m in _transfer_legs(start_ned, end_ned)))


def transfer_trajectory(start_ned: np.ndarray, end_ned: np.ndarray, duration_s: float | None = None) -> NedTrajectory:
    """From ``start`` to ``end`` (NED) along :func:`transfer_legs_ned`, each leg rest to rest within its
    limits; stretched to ``duration_s`` when given (so every vehicle arrives together)."""
    legs = _transfer_legs(start_ned, end_ned)
    total_min = sum(m for _, _, m in legs)
    total = max(1.0, total_min, duration_s or 0.0)
    t_all, p_all, v_all, t0 = [], [], [], 0.0
    for a, b, m in legs:
        dur = total * m / total_min if total_min > 1e-6 else total / len(legs)  # each leg stretched alike
        tl = np.linspace(0.0, dur, max(2, int(dur * 10) + 1))
        length = float(np.linalg.norm(b - a))
        s, ds = _trapezoid(tl, length, dur, _leg_limits(a, b)[1])
        u = (b - a) / length if length > 0 else np.zeros(3)
        keep = slice(1 if t_all else 0, None)  # joins share a point
        t_all.append(t0 + tl[keep])
        p_all.append(a[None, :] + s[keep, None] * u[None, :])
        v_all.append(ds[keep, None] * u[None, :])
        t0 += dur
    return NedTrajectory(np.concatenate(t_all), np.vstack(p_all), np.vstack(v_all))


def chain_trajectories(a: NedTrajectory, b: NedTrajectory) -> NedTrajectory:
    """``a`` then ``b`` (``b``'s times shifted to start just after ``a`` ends)."""
    tb = b.t_s + a.t_s[-1] + 0.1
    return NedTrajectory(np.concatenate([a.t_s, tb]), np.vstack([a.position_ned_m, b.position_ned_m]),
                         np.vstack([a.velocity_ned_mps, b.velocity_ned_mps]))
