"""Time-stamped trajectories in the planner's ENU frame, ready to be streamed to a vehicle (pure)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from planner.formation_model import FormationPlan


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


def trajectories_from_cycles(fp: FormationPlan, sample_s: float = 0.1) -> list[Trajectory]:
    """Time-stamped samples per vehicle in ENU metres: the positions at the cycle times (t = 0 the
    initial places) joined by straight segments, then smoothed twice by a moving average one cycle
    long, so that velocity is continuous and each cycle's change of speed is spread over a cycle
    (acceleration about ``max_accel``); the vehicle starts and ends at rest. Velocities are the
    derivative of the smoothed positions."""
    grid = fp.grid
    dt = fp.params.cycle_s
    pos = np.concatenate([[fp.initial_positions], fp.positions])  # (C + 1, n, 3) index space
    enu = grid.index_to_enu(pos.reshape(-1, 3)).reshape(pos.shape)
    times = np.arange(len(pos)) * dt
    width = max(1, int(round(dt / sample_s)))
    pad = 2 * width
    ts = np.arange(-pad * sample_s, times[-1] + pad * sample_s + 1e-9, sample_s)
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
    t = ts - ts[0]
    return [Trajectory(t, smooth[i], vel[i]) for i in range(len(smooth))]
