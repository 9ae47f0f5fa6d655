"""Plan time for a formation's transfer: the vehicles' clock, held while two vehicles are seen closer
than the spread-out keeps them, so that it goes on only as the vehicles are seen to fly it.

The spread (:mod:`gcs.flight.spread`) is timed: the next vehicle climbs once the one before is
``NEAR_GROUND_M`` + the stagger's spacing higher *by the plan*, and both climb alike. A vehicle that
climbs slower than planned (a heavy or weak one, wind, a lower ``MPC_Z_VEL_MAX_UP`` than read) would
have the next one climb into it. Held, every setpoint stops where it is (the feed-forward too): the
vehicle behind goes on to its setpoint above, the one below stops at its own, and the two draw apart;
the plan goes on once every pair is back at the stagger's spacing (or what the plan has for them).
Two vehicles seen by the same link with the same delay keep their distance whatever the delay, so
this holds on a busy machine and at any time scale, where a vehicle's lag behind its own setpoint
would not. A hold that brings no pair apart ends the flight (:class:`SpreadStalled`), as the safe
end's landing wait does.

A hold stops the setpoints, not the vehicles: a vehicle goes on for as long as the ground station takes
to see it (its position's age, the guard's period as the busy machine keeps it: :class:`LoopGaps`) and
then to brake. So the guard also judges where
each vehicle is headed (:func:`heading_to`: its position run on at its reported velocity for that
long) and holds when either is inside a bound. Without it a vehicle climbing at 2.5 m/s under a slow
one came 4 m closer than the hold's bound on a busy machine (CI: 29.7 m with a safe distance of 30).
"""

from __future__ import annotations

import time
from collections import deque
from typing import Callable

import numpy as np
from scipy.spatial import cKDTree

from gcs.flight.errors import FlightAborted

#: A pair planned closer than the stagger's spacing holds the plan this far (m) below its planned distance.
PLANNED_SLACK_M = 1.0
#: A hold ends once every pair is this much (m) outside its bound.
RELEASE_M = 0.5
#: Seconds of a vehicle's velocity that cover its braking distance (v^2 / 2a = v x v / 2a: at 5.6 m/s and
#: PX4's MPC_ACC_HOR of 3 m/s^2, 0.93 s; a climb at 2.5 m/s and MPC_ACC_UP_MAX 4 m/s^2, 0.3 s).
BRAKE_S = 1.0
#: A hold in which the closest pair draws apart less than PROGRESS_M in STALL_S of the vehicles' time stalls.
PROGRESS_M, STALL_S = 0.5, 20.0


class SpreadStalled(FlightAborted):
    """The spread-out was held and the vehicles it waited for stopped drawing apart."""


def closest_shortfall(flown_enu: np.ndarray, planned_enu: np.ndarray, spacing_m: float,
                      low: np.ndarray | None = None) -> tuple[float, int, int]:
    """``(shortfall m, a, b)``: how far the pair of vehicles most inside its bound is inside it (< 0: every
    pair is outside). A pair's bound is the stagger's ``spacing_m``, or its planned distance less
    PLANNED_SLACK_M when the plan has them closer (side by side at take-off). Arrays ``(n, 3)``; a pair
    both ``low (n,)`` (seen, headed and planned within NEAR_GROUND_M of their homes, where no separation
    is asked: crossing low to under their starts, lagging a little) holds nothing (a hold there only jerks
    their setpoints; a vehicle climbing into one above is planned high, so that pair is still held for).
    Only pairs seen within ``spacing_m`` + RELEASE_M of each other are measured (a k-d tree's, for a hundred
    vehicles at every tick): the others are at least RELEASE_M outside, which is all a hold asks of them;
    -inf when there is none."""
    flown = np.asarray(flown_enu, float)
    if len(flown) < 2:
        return -np.inf, 0, 0
    near = np.array(sorted(cKDTree(flown).query_pairs(spacing_m + RELEASE_M)), dtype=int).reshape(-1, 2)
    if low is not None:
        near = near[~(np.asarray(low, bool)[near[:, 0]] & np.asarray(low, bool)[near[:, 1]])]
    if not len(near):
        return -np.inf, 0, 0
    planned = np.asarray(planned_enu, float)
    a, b = near[:, 0], near[:, 1]
    bound = np.minimum(np.linalg.norm(planned[a] - planned[b], axis=1) - PLANNED_SLACK_M, spacing_m)
    short = bound - np.linalg.norm(flown[a] - flown[b], axis=1)
    k = int(np.argmax(short))
    return float(short[k]), int(a[k]), int(b[k])


def heading_to(flown_enu: np.ndarray, velocity_enu_mps: np.ndarray, run_on_s: np.ndarray) -> np.ndarray:
    """``(n, 3)``: each vehicle's position ``flown_enu (n, 3)`` run on at its ``velocity_enu_mps (n, 3)``
    for its ``run_on_s (n,)`` (vehicle seconds: its position's age, the guard's period, BRAKE_S)."""
    return flown_enu + velocity_enu_mps * np.asarray(run_on_s, float)[:, None]


class LoopGaps:
    """The longest gap (wall s) between the last ``keep`` calls of :meth:`tick`, at least ``period_s``: how
    long the guard may take to see a vehicle again, on a machine busy enough to stretch its sleeps."""

    def __init__(self, period_s: float, keep: int = 10, wall: Callable[[], float] = time.monotonic) -> None:
        self.period_s, self._wall = float(period_s), wall
        self._last = wall()
        self._gaps: deque[float] = deque(maxlen=keep)

    def tick(self) -> float:
        """Note a turn of the guard's loop; the longest recent gap."""
        now = self._wall()
        self._gaps.append(now - self._last)
        self._last = now
        return max(self.period_s, max(self._gaps))


class HeldClock:
    """``now()``: the ``base`` clock (wall-like seconds, :class:`gcs.vehicles.clock.VehicleClock`), stopped
    while held. ``rate`` is 0 while held, else 1 (the streamer scales the feed-forward by it); ``held_s``:
    base seconds held in all."""

    def __init__(self, base: Callable[[], float]) -> None:
        self._base = base
        self._base_last = base()
        self._t = self._base_last
        self.rate = 1.0
        self.held_s = 0.0
        self.holds = 0
        self._progress: tuple[float, float] | None = None  # (least shortfall in this hold, vehicle time then)

    def now(self) -> float:
        """The plan's clock now (never backwards)."""
        b = self._base()
        step = max(0.0, b - self._base_last)
        self._base_last = b
        self._t += step * self.rate
        self.held_s += step * (1.0 - self.rate)
        return self._t

    def guard(self, flown_enu: np.ndarray, planned_enu: np.ndarray, spacing_m: float, vehicle_s: float,
              names: list[str], heading_enu: np.ndarray | None = None, low: np.ndarray | None = None) -> None:
        """Hold or go on from where the vehicles are seen (``flown_enu``) and where they are headed
        (``heading_enu``, :func:`heading_to`; the worse of the two) against their setpoints now
        (``planned_enu``, all ``(n, 3)``); SpreadStalled when a hold draws no pair apart for STALL_S of
        ``vehicle_s`` (the vehicles' clock); pairs both ``low (n,)`` are not held for (:func:`closest_shortfall`)."""
        self.now()
        short, a, b = closest_shortfall(flown_enu, planned_enu, spacing_m, low)
        if heading_enu is not None:
            short, a, b = max((short, a, b), closest_shortfall(heading_enu, planned_enu, spacing_m, low))
        if self.rate == 1.0:
            if short > 0.0:
                self.rate, self.holds, self._progress = 0.0, self.holds + 1, (short, vehicle_s)
            return
        if short <= -RELEASE_M:
            self.rate, self._progress = 1.0, None
        elif short < self._progress[0] - PROGRESS_M:
            self._progress = (short, vehicle_s)
        elif vehicle_s - self._progress[1] > STALL_S:
            raise SpreadStalled(f"the spread-out held for {names[a]} and {names[b]} to draw apart "
                                f"({short:.1f} m short of {spacing_m:g} m), and they did not for {STALL_S:g} s")
