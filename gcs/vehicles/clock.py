"""The vehicles' clock, as their ``time_boot_ms`` tells it, on the ground station's monotonic scale.

A flight's setpoints are functions of time, and the time that matters is the vehicles': a simulator
or PX4 SITL in lockstep runs slower than its speed factor when the machine is busy, and a ground
station that kept the wall clock x ``--speed`` would send setpoints ahead of where the vehicles can
be (the tracking bound then aborts the flight, or a timed stagger crosses two vehicles too close).
:class:`VehicleClock` reads every vehicle's latest timed message (GLOBAL_POSITION_INT,
LOCAL_POSITION_NED, ATTITUDE), takes the median of how far their clocks have run since it started,
and answers in wall-like seconds: ``now()`` advances as ``time.monotonic()`` does while the vehicles
run at ``time_scale``, slower when they run slower, stops when they fall silent, and never goes back.
"""

from __future__ import annotations

import statistics
import time
from collections import deque
from typing import Callable, Sequence

#: A vehicle whose clock goes back more than this rebooted (or its 32-bit millisecond counter wrapped):
#: it is followed again from where the fleet's clock is.
REBOOT_BACK_S = 2.0
#: No vehicle's clock is followed faster than this many times the nominal time scale (a vehicle's
#: ``time_boot_ms`` is a field from outside: one that jumps ahead must not rush the flight).
MAX_RATE_OVER_NOMINAL = 1.5
#: A vehicle's clock is run on past its latest message for this long at most (wall s), at the rate it
#: was seen to run over the last RATE_WINDOW_S: a vehicle that falls silent, or a simulator that stalls
#: (seen: one at 6x dropping to 0.3x for 6 s on a loaded machine), stops the clock rather than letting the
#: setpoints run ahead of it (run on at the nominal scale, they were 40 m ahead within a second).
EXTRAPOLATE_MAX_S = 0.25
#: ... and for this much of the vehicle's own time at most: at 12x a quarter of a wall second is 3 s of
#: the vehicles' time, and setpoints that far ahead put a vehicle 45.8 m off its trajectory (CI, the Zurich
#: flight on a busy machine); 0.3 s is three periods of a 10 Hz position stream, a real vehicle's jitter.
EXTRAPOLATE_MAX_VEHICLE_S = 0.3
RATE_WINDOW_S = 0.5


class VehicleClock:
    """The fleet's clock from the vehicles' own time (see the module's docstring).

    ``links``: the vehicles (each with ``telemetry.boot_s``/``boot_t_s``, ``connected`` and
    ``system_id``); ``time_scale``: the vehicles' nominal seconds per wall second (1 for real ones),
    used between their messages and while none is heard; ``wall``: the wall clock (monotonic seconds).
    """

    def __init__(self, links: Sequence, time_scale: float = 1.0, wall: Callable[[], float] = time.monotonic) -> None:
        if not time_scale > 0:
            raise ValueError(f"time scale must be > 0, got {time_scale}")
        self.links, self.time_scale, self._wall = list(links), float(time_scale), wall
        self.t0_wall_s = wall()
        self._zero_s: dict[int, float] = {}   # system id -> that vehicle's clock when it joined, less the fleet's
        self._last_s: dict[int, float] = {}   # system id -> its elapsed seconds at the last reading
        self._elapsed_s = 0.0                 # the fleet's vehicle seconds since t0, at the last reading
        self._read_wall_s = self.t0_wall_s
        self.reboots = 0
        self._seen: dict[int, deque] = {}     # system id -> its latest (arrival, boot) pairs, RATE_WINDOW_S of them
        for link in self.links:  # those heard already start now; the others when first heard
            here = self._vehicle_s(link, self.t0_wall_s)
            if here is not None:
                self._zero_s[link.system_id] = here

    def _vehicle_s(self, link, wall_s: float) -> float | None:
        """One vehicle's clock now: its latest ``time_boot_ms``, run on since it came (EXTRAPOLATE_MAX_S at
        most) at the rate it has been seen to run."""
        t = link.telemetry
        if t.boot_s is None or t.boot_t_s is None:
            return None
        run_on = min(max(0.0, wall_s - t.boot_t_s), EXTRAPOLATE_MAX_S) * self._rate(link)
        return t.boot_s + min(run_on, EXTRAPOLATE_MAX_VEHICLE_S)

    def _rate(self, link) -> float:
        """The vehicle's seconds per wall second over its last RATE_WINDOW_S of messages (the nominal scale
        until it has been heard that long), within 0 and MAX_RATE_OVER_NOMINAL x nominal."""
        t = link.telemetry
        seen = self._seen.setdefault(link.system_id, deque())
        if not seen or seen[-1][0] != t.boot_t_s:
            seen.append((t.boot_t_s, t.boot_s))
            while len(seen) > 2 and seen[-1][0] - seen[1][0] >= RATE_WINDOW_S:
                seen.popleft()
        (a0, b0), (a1, b1) = seen[0], seen[-1]
        if a1 - a0 < RATE_WINDOW_S / 2 or b1 < b0:
            return self.time_scale
        return min((b1 - b0) / (a1 - a0), self.time_scale * MAX_RATE_OVER_NOMINAL)

    def vehicle_elapsed_s(self) -> float:
        """The vehicles' seconds since the clock started (the median over the vehicles heard)."""
        wall = self._wall()
        if wall <= self._read_wall_s:
            return self._elapsed_s
        elapsed = []
        for link in self.links:
            here = self._vehicle_s(link, wall)
            if here is None or not link.connected:
                continue
            sid = link.system_id
            if sid not in self._zero_s:
                self._zero_s[sid] = here - self._elapsed_s
            e = here - self._zero_s[sid]
            if e < self._last_s.get(sid, e) - REBOOT_BACK_S:
                self.reboots += 1
                self._zero_s[sid] = here - self._elapsed_s
                e = self._elapsed_s
            self._last_s[sid] = e
            elapsed.append(e)
        nominal = self._elapsed_s + (wall - self._read_wall_s) * self.time_scale
        told = statistics.median(elapsed) if elapsed else nominal  # none heard: run on at the nominal scale
        cap = self._elapsed_s + (wall - self._read_wall_s) * self.time_scale * MAX_RATE_OVER_NOMINAL
        self._elapsed_s = max(self._elapsed_s, min(told, cap))
        self._read_wall_s = wall
        return self._elapsed_s

    def at_vehicle_time(self, link, boot_s: float | None) -> float | None:
        """Where on :meth:`now`'s scale that vehicle's clock read ``boot_s`` (its ``time_boot_ms`` in some
        message): the moment a position it sent was measured. None before the vehicle was first heard."""
        zero = self._zero_s.get(link.system_id)
        if boot_s is None or zero is None:
            return None
        return self.t0_wall_s + (boot_s - zero) / self.time_scale

    def now(self) -> float:
        """Wall-like seconds on the monotonic scale: ``t0 + vehicle_elapsed / time_scale``."""
        return self.t0_wall_s + self.vehicle_elapsed_s() / self.time_scale

    def measured_scale(self) -> float | None:
        """The vehicles' seconds per wall second since the clock started (None before 1 s of wall time)."""
        wall = self._wall() - self.t0_wall_s
        return self.vehicle_elapsed_s() / wall if wall >= 1.0 else None
