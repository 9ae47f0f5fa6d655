"""Several ground stations on one broker: each publishes its planned trajectories (space and time, WGS84),
and a new plan that would come within the safe distance of another fleet's trajectory at the same time
is delayed until it does not, or refused, saying where and when.

Trajectories are compared at common times (a step of ``STEP_S``, positions linearly interpolated) in a
local ENU frame at the new plan's start (metres, pyproj's exact tangent plane over a few km).
"""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator

from gcs.protocol.geo import EnuFrame, GeoPoint
from planner.route_geometry import horizontal_arc_length

STEP_S = 1.0
#: Most points a trajectory message may carry (how many are kept: :mod:`gcs.service.trajectories`).
MAX_POINTS = 20_000


class TrajectoryMessage(BaseModel):
    """A published trajectory: ``t_unix_s[k]`` and ``lla[k]`` = (lat_deg, lon_deg, alt_amsl_m)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    fleet: str = Field(pattern=r"^[A-Za-z0-9_-]{1,64}$")
    id: str = Field(pattern=r"^[\x21-\x7e]{1,80}$")
    t_unix_s: list[float] = Field(min_length=2, max_length=MAX_POINTS)
    lla: list[tuple[float, float, float]] = Field(min_length=2, max_length=MAX_POINTS)

    @field_validator("t_unix_s")
    @classmethod
    def _times(cls, v):
        a = np.asarray(v)
        if not np.isfinite(a).all() or (np.diff(a) <= 0).any():
            raise ValueError("times must be finite and increasing")
        return v

    @field_validator("lla")
    @classmethod
    def _places(cls, v):
        a = np.asarray(v)
        if not np.isfinite(a).all() or (np.abs(a[:, 0]) > 90).any() or (np.abs(a[:, 1]) > 180).any():
            raise ValueError("positions must be finite latitudes, longitudes and altitudes")
        return v


@dataclass(frozen=True)
class Conflict:
    """The closest approach of two trajectories: distance, when, and where (on ours)."""

    distance_m: float
    t_unix_s: float
    where: tuple[float, float, float]
    fleet: str
    plan_id: str

    def describe(self) -> str:
        """One line: how close, to whose trajectory, where and when."""
        when = dt.datetime.fromtimestamp(self.t_unix_s, dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
        lat, lon, alt = self.where
        return (f"{self.distance_m:.1f} m from fleet {self.fleet}'s trajectory {self.plan_id} at {lat:.5f} N, "
                f"{lon:.5f} E, {alt:.0f} m AMSL, at {when}")


def timed_track(points_enu_m: np.ndarray, frame: EnuFrame, start_unix_s: float, speed_mps: float):
    """``(t_unix_s (N,), lla (N, 3))`` of a path flown at ``speed_mps`` from ``start_unix_s``."""
    s = horizontal_arc_length(points_enu_m)
    s = np.maximum.accumulate(s + np.arange(len(s)) * 1e-6)  # strictly increasing times
    return start_unix_s + s / speed_mps, frame.to_geodetic(points_enu_m)


def _at(t: np.ndarray, x: np.ndarray, ts: np.ndarray) -> np.ndarray:
    return np.stack([np.interp(ts, t, x[:, k]) for k in range(x.shape[1])], axis=-1)


def closest_approach(own_t, own_lla, other, delay_s: float = 0.0) -> Conflict | None:
    """The closest approach of our trajectory (delayed by ``delay_s``) to ``other`` (a
    :class:`TrajectoryMessage` or a kept :class:`gcs.service.trajectories.HeardTrajectory`) while both
    fly; None when they never fly at the same time."""
    t1 = np.asarray(own_t) + delay_s
    t2 = np.asarray(other.t_unix_s)
    lo, hi = max(t1[0], t2[0]), min(t1[-1], t2[-1])
    if hi < lo:
        return None
    ts = np.arange(lo, hi + STEP_S / 2, STEP_S)
    a, b = _at(t1, np.asarray(own_lla), ts), _at(t2, np.asarray(other.lla), ts)
    frame = EnuFrame(GeoPoint(*map(float, own_lla[0])))
    d = np.linalg.norm(frame.from_geodetic(a) - frame.from_geodetic(b), axis=1)
    k = int(np.argmin(d))
    return Conflict(float(d[k]), float(ts[k]), tuple(float(v) for v in a[k]), other.fleet, other.id)


def least_delay(own: list[tuple[np.ndarray, np.ndarray]], others: list, safe_m: float,
                max_delay_s: float, step_s: float = 10.0) -> tuple[float | None, Conflict | None]:
    """``(delay, None)``: the least delay (0, step_s, 2 step_s ... up to ``max_delay_s``) that keeps every
    one of our trajectories ``own`` (each ``(t_unix_s (N,), lla (N, 3))``) at the safe distance from every
    other trajectory; ``(None, worst)`` when none does (the closest conflict at no delay)."""
    first = None
    for delay in np.arange(0.0, max_delay_s + step_s / 2, step_s):
        worst = None
        for own_t, own_lla in own:
            for o in others:
                c = closest_approach(own_t, own_lla, o, float(delay))
                if c is not None and c.distance_m < safe_m and (worst is None or c.distance_m < worst.distance_m):
                    worst = c
        if worst is None:
            return float(delay), None
        first = first or worst
    return None, first
