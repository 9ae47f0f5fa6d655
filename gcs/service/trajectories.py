"""Trajectories on the bus, kept bounded: the other fleets' ones this service heard (what a new plan must
keep clear of) and this service's own retained ones (cleared from the broker when they are over).

A hostile or careless client may publish as many trajectories as its login lets it: the store keeps at most
``max_tracks`` of them and ``max_points`` points in all (as numpy arrays, 32 bytes a point), refuses the
excess and counts it, and forgets a trajectory once its last moment is ``EXPIRED_AFTER_S`` in the past (it
can conflict with nothing any more).
"""

from __future__ import annotations

import time
from collections import Counter
from dataclasses import dataclass
from typing import Callable

import numpy as np

from gcs.service.deconflict import TrajectoryMessage

#: A trajectory message larger than this is refused unread (20,000 points take about 1.2 MB of JSON).
MAX_TRAJECTORY_BYTES = 2 * 1024 * 1024
#: A trajectory over for this long is forgotten (a little slack for clocks that differ between machines).
EXPIRED_AFTER_S = 60.0


@dataclass(frozen=True)
class HeardTrajectory:
    """Another fleet's trajectory as kept: ``t_unix_s`` float ``(N,)`` increasing, ``lla`` float ``(N, 3)``
    of (lat_deg, lon_deg, alt_amsl_m); both read-only."""

    fleet: str
    id: str
    t_unix_s: np.ndarray
    lla: np.ndarray

    @classmethod
    def of(cls, msg: TrajectoryMessage) -> "HeardTrajectory":
        """The compact copy of a checked message (its lists of floats take ~7x the memory)."""
        t, lla = np.asarray(msg.t_unix_s, dtype=float), np.asarray(msg.lla, dtype=float)
        t.setflags(write=False)
        lla.setflags(write=False)
        return cls(msg.fleet, msg.id, t, lla)

    @property
    def points(self) -> int:
        """How many points it has."""
        return len(self.t_unix_s)


class OtherFleetsTrajectories:
    """The other fleets' trajectories, by (fleet, id), bounded in count, points and age."""

    def __init__(self, max_tracks: int, max_points: int, counters: Counter,
                 clock: Callable[[], float] = time.time) -> None:
        self.max_tracks, self.max_points = max_tracks, max_points
        self.counters = counters
        self.clock = clock
        self._tracks: dict[tuple[str, str], HeardTrajectory] = {}
        self._points = 0

    def put(self, msg: TrajectoryMessage) -> bool:
        """Keep ``msg`` (replacing the same fleet's same id); False, counted, when it is over already or
        there is no room for it once the expired ones are gone."""
        now = self.clock()
        if msg.t_unix_s[-1] < now - EXPIRED_AFTER_S:
            self.counters["other_trajectories_expired"] += 1
            return False
        self._forget_expired(now)
        key = (msg.fleet, msg.id)
        old = self._tracks.get(key)  # a new version of a kept one takes its place
        others_points = self._points - (old.points if old is not None else 0)
        others_tracks = len(self._tracks) - (old is not None)
        if others_tracks + 1 > self.max_tracks or others_points + len(msg.t_unix_s) > self.max_points:
            self.counters["other_trajectories_refused_full"] += 1
            return False
        self.drop(*key)
        heard = HeardTrajectory.of(msg)
        self._tracks[key] = heard
        self._points += heard.points
        return True

    def drop(self, fleet: str, plan_id: str) -> None:
        """Forget one (its fleet cleared it)."""
        old = self._tracks.pop((fleet, plan_id), None)
        if old is not None:
            self._points -= old.points

    def current(self) -> list[HeardTrajectory]:
        """The trajectories not yet over."""
        self._forget_expired(self.clock())
        return list(self._tracks.values())

    def names(self) -> list[str]:
        """``fleet/id`` of each kept, sorted."""
        return sorted(f"{f}/{i}" for f, i in self._tracks)

    @property
    def points(self) -> int:
        """Points kept in all."""
        return self._points

    def _forget_expired(self, now: float) -> None:
        for key in [k for k, tr in self._tracks.items() if tr.t_unix_s[-1] < now - EXPIRED_AFTER_S]:
            self.drop(*key)
            self.counters["other_trajectories_expired"] += 1


class OwnRetainedTrajectories:
    """This service's retained trajectory topics and when each is over, so that they are cleared from the
    broker (an empty retained message) once they are, and the broker does not keep them for good."""

    def __init__(self, clock: Callable[[], float] = time.time) -> None:
        self.clock = clock
        self._ends: dict[str, float] = {}

    def published(self, topic: str, end_unix_s: float) -> None:
        """``topic`` now holds a trajectory whose last moment is ``end_unix_s``."""
        self._ends[topic] = end_unix_s

    def due(self) -> list[str]:
        """The topics whose trajectory is over (``EXPIRED_AFTER_S`` ago): to clear now, forgotten here."""
        now = self.clock()
        over = [topic for topic, end in self._ends.items() if end < now - EXPIRED_AFTER_S]
        for topic in over:
            del self._ends[topic]
        return over
