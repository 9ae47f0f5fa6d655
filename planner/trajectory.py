"""Time-stamped trajectories in the planner's ENU frame, ready to be streamed to a vehicle (pure)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from scipy import ndimage
from scipy.interpolate import CubicSpline

if TYPE_CHECKING:
    from planner.formation_model import FormationPlan, VehicleLimits


@dataclass(frozen=True)
class Trajectory:
    """Samples of one vehicle's motion.

    Attributes:
        t_s: ``(N,)`` strictly increasing times, seconds from the start of the plan.
        position_enu_m: ``(N, 3)`` east, north, up in metres in the planner's ENU frame.
        velocity_enu_mps: ``(N, 3)`` the velocity at each sample, m/s.
    """

    t_s: np.ndarray
    position_enu_m: np.ndarray
    velocity_enu_mps: np.ndarray

    def __post_init__(self) -> None:
        t = np.asarray(self.t_s, dtype=float)
        p = np.asarray(self.position_enu_m, dtype=float)
        v = np.asarray(self.velocity_enu_mps, dtype=float)
        if t.ndim != 1 or len(t) < 1 or p.shape != (len(t), 3) or v.shape != (len(t), 3):
            raise ValueError("a trajectory needs N times and (N, 3) positions and velocities")
        if len(t) > 1 and not np.all(np.diff(t) > 0):
            raise ValueError("trajectory times must increase")
        if not (np.all(np.isfinite(p)) and np.all(np.isfinite(v))):
            raise ValueError("trajectory samples must be finite")
        object.__setattr__(self, "t_s", t)
        object.__setattr__(self, "position_enu_m", p)
        object.__setattr__(self, "velocity_enu_mps", v)

    @property
    def duration_s(self) -> float:
        """Time of the last sample."""
        return float(self.t_s[-1])


def trajectories_from_cycles(fp: FormationPlan, sample_s: float = 0.1,
                             start_velocity_enu_mps: np.ndarray | None = None) -> list[Trajectory]:
    """Time-stamped samples per vehicle in ENU metres: the positions at the cycle times (t = 0 the
    initial places) joined by straight segments, then smoothed twice by a moving average one cycle
    long, so that velocity is continuous and each cycle's change of speed is spread over a cycle
    (acceleration about ``max_accel``); the vehicle starts and ends at rest. Velocities are the
    derivative of the smoothed positions. With ``start_velocity_enu_mps (n, 3)`` (a formation already
    flying) the vehicles come from the past at that velocity, and the samples start at t = 0 with it."""
    grid = fp.grid
    dt = fp.params.cycle_s
    pos = np.concatenate([[fp.initial_positions], fp.positions])  # (C + 1, n, 3) index space
    enu = grid.index_to_enu(pos.reshape(-1, 3)).reshape(pos.shape)
    times = np.arange(len(pos)) * dt
    if start_velocity_enu_mps is not None:  # two cycles of the past, flown at the present velocity
        v0 = np.asarray(start_velocity_enu_mps, dtype=float)
        enu = np.concatenate([enu[:1] - 2 * dt * v0, enu[:1] - dt * v0, enu])
        times = np.concatenate([[-2 * dt, -dt], times])
    width = max(1, int(round(dt / sample_s)))
    pad = 2 * width
    ts = np.arange(times[0] - pad * sample_s, times[-1] + pad * sample_s + 1e-9, sample_s)
    lin = np.stack([np.stack([np.interp(ts, times, enu[:, i, a]) for a in range(3)], axis=1)
                    for i in range(pos.shape[1])])  # (n, T, 3), held at the ends
    kernel = np.ones(width) / width
    smooth = lin
    for _ in range(2):
        padded = np.concatenate([np.repeat(smooth[:, :1], width, axis=1), smooth,
                                 np.repeat(smooth[:, -1:], width, axis=1)], axis=1)
        smooth = np.stack([np.stack([np.convolve(padded[i, :, a], kernel, mode="same")[width:-width]
                                     for a in range(3)], axis=1) for i in range(len(padded))])
    vel = np.gradient(smooth, sample_s, axis=1)
    keep = ts >= -1e-9 if start_velocity_enu_mps is not None else np.ones(len(ts), bool)
    t = ts[keep] - ts[keep][0]
    return [Trajectory(t, smooth[i][keep], vel[i][keep]) for i in range(len(smooth))]


def limit_ratios(t_s: np.ndarray, position_m: np.ndarray, limits: "VehicleLimits") -> np.ndarray:
    """How far each sample is beyond the limits, as the slow-down that would bring it within them:
    ``(T,)`` over vehicles ``position_m (n, T, 3)`` sampled at ``t_s (T,)`` (ENU, z up), from the
    samples' own differences (a vehicle flies between the samples it is sent). Slowing time by ``k``
    divides speeds by ``k`` and accelerations by ``k**2``, so a speed counts as its ratio to the limit
    and an acceleration as the square root of its ratio."""
    dt = np.diff(t_s)
    v = np.diff(position_m, axis=1) / dt[None, :, None]                     # (n, T-1, 3) between samples
    a = np.diff(v, axis=1) / ((dt[1:] + dt[:-1]) / 2)[None, :, None]        # (n, T-2, 3) at inner samples
    rv = np.maximum.reduce([np.linalg.norm(v[..., :2], axis=-1) / limits.max_speed_mps,
                            np.maximum(v[..., 2], 0.0) / limits.max_climb_mps,
                            np.maximum(-v[..., 2], 0.0) / limits.max_descent_mps]).max(axis=0)
    ra = np.sqrt(np.maximum.reduce([np.linalg.norm(a[..., :2], axis=-1) / limits.max_accel_mps2,
                                    np.maximum(a[..., 2], 0.0) / limits.max_accel_up_mps2,
                                    np.maximum(-a[..., 2], 0.0) / limits.max_accel_down_mps2])).max(axis=0)
    r = np.zeros(len(t_s))
    r[:-1] = np.maximum(r[:-1], rv)
    r[1:] = np.maximum(r[1:], rv)
    r[1:-1] = np.maximum(r[1:-1], ra)
    return r


def fit_to_limits(trajectories: list[Trajectory], limits: "VehicleLimits", sample_s: float = 0.1,
                  spread_s: float = 4.0, rounds: int = 8, rest_at_start: bool = True) -> tuple[list[Trajectory], float]:
    """The trajectories slowed, all alike (so the formation stays in step), wherever a sample of any of
    them is beyond the vehicles' speed or acceleration limits; and the slow-down of the whole
    (new duration over old, 1 when nothing needed it).

    The clock is warped: each sample's time step is stretched by the slow-down it needs, spread over
    ``spread_s`` around it so that the warp itself adds little acceleration; this is repeated, and a
    last uniform stretch makes every sample hold. Positions are the same path in space; velocities are
    the derivative of the resampled positions, zero at the end (and at the start, unless not
    ``rest_at_start``: a formation already flying). The trajectories must share their sample times."""
    if not trajectories:
        return trajectories, 1.0
    t = trajectories[0].t_s
    if any(len(tr.t_s) != len(t) or not np.allclose(tr.t_s, t) for tr in trajectories):
        raise ValueError("trajectories to fit together must share their sample times")
    p = np.stack([tr.position_enu_m for tr in trajectories])  # (n, T, 3)
    tau = t.copy()
    width = max(1, int(round(spread_s / max(float(np.median(np.diff(t))), 1e-9)))) if len(t) > 1 else 1
    for _ in range(rounds):
        r = limit_ratios(tau, p, limits) if len(tau) > 2 else np.zeros(len(tau))
        if r.max() <= 1.0:
            break
        k = ndimage.maximum_filter1d(np.maximum(r * 1.02, 1.0), 2 * width + 1, mode="nearest")
        k = ndimage.uniform_filter1d(k, 2 * width + 1, mode="nearest")
        tau = np.concatenate([[tau[0]], tau[0] + np.cumsum(np.diff(tau) * (k[1:] + k[:-1]) / 2)])
    tn = np.arange(tau[0], tau[-1] + 1e-9, sample_s) if len(tau) > 1 else tau
    # a C2 spline through the warped samples: linear pieces would put a kink at every old sample
    spline = CubicSpline(tau, p, axis=1) if len(tau) > 3 else None
    pn = spline(tn) if spline is not None else np.stack([np.stack([np.interp(tn, tau, p[i, :, a]) for a in range(3)],
                                                                   axis=1) for i in range(len(p))])
    if len(tn) > 2:
        last = float(limit_ratios(tn, pn, limits).max())
        if last > 1.0:  # what the warp left over: one uniform stretch (speeds / k, accelerations / k**2)
            tn = tn * last * 1.001
    vn = np.gradient(pn, tn, axis=1) if len(tn) > 1 else np.zeros_like(pn)
    vn[:, [0, -1] if rest_at_start else [-1]] = 0.0  # at rest at the ends, as planned
    duration = float(t[-1] - t[0])
    slowdown = float(tn[-1] - tn[0]) / duration if duration > 0 else 1.0
    return [Trajectory(tn - tn[0], pn[i], vn[i]) for i in range(len(pn))], slowdown
