"""Time-stamped trajectories in the planner's ENU frame, ready to be streamed to a vehicle (pure)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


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

    def sample(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """(position (3,), velocity (3,)) at ``t_s``: linear between samples, held still outside them."""
        return sample_linear(self.t_s, self.position_enu_m, self.velocity_enu_mps, t_s)


def sample_linear(t: np.ndarray, position: np.ndarray, velocity: np.ndarray, t_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Sample ``(N,)`` times, ``(N, 3)`` positions and velocities at ``t_s``: linear between samples;
    before the first and after the last, the end position with zero velocity."""
    if t_s < t[0]:
        return position[0].copy(), np.zeros(3)
    if t_s >= t[-1] or len(t) == 1:
        return position[-1].copy(), np.zeros(3)
    i = int(np.searchsorted(t, t_s, side="right")) - 1
    w = (t_s - t[i]) / (t[i + 1] - t[i])
    return (1 - w) * position[i] + w * position[i + 1], (1 - w) * velocity[i] + w * velocity[i + 1]
