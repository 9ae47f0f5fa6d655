"""Offboard setpoint streaming: position with velocity feed-forward, in each vehicle's own NED frame.

One :class:`OffboardStreamer` drives any number of vehicles from one clock, so a formation's
setpoints leave in step. PX4 refuses OFFBOARD without a recent stream, so :func:`start_offboard`
streams first and switches after.
"""

from __future__ import annotations

import asyncio
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from gcs.vehicles.commands import set_mode
from gcs.vehicles.errors import CommandRefused, VehicleError
from gcs.vehicles.link import VehicleLink
from gcs.vehicles.quiet_gc import stream_ended, stream_started
from gcs.protocol.px4 import MAVLINK as M
from gcs.protocol.px4 import FlightMode, TypeMask
from gcs.protocol.tasks import cancel_and_wait

DEFAULT_RATE_HZ = 20.0
#: How long the stream runs before OFFBOARD is asked for (PX4 wants a few setpoints; 2 s was measured fine).
PRE_STREAM_S = 0.5
#: How many times OFFBOARD is asked for while PX4 says it is temporarily not available.
OFFBOARD_TRIES = 4


@dataclass(frozen=True)
class NedTrajectory:
    """Setpoints over time in one vehicle's local NED frame: ``t_s (N,)`` increasing seconds,
    ``position_ned_m (N, 3)``, ``velocity_ned_mps (N, 3)`` (this part's own type: it streams what it
    is given and knows nothing of the planner)."""

    t_s: np.ndarray
    position_ned_m: np.ndarray
    velocity_ned_mps: np.ndarray

    def sample(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """(position (3,), velocity (3,)) at ``t_s``: linear between samples; before the first and after
        the last, that end's position with zero velocity."""
        t = self.t_s
        if t_s < t[0] or t_s >= t[-1] or len(t) == 1:
            end = 0 if t_s < t[0] else -1
            return self.position_ned_m[end].copy(), np.zeros(3)
        i = int(np.searchsorted(t, t_s, side="right")) - 1
        w = (t_s - t[i]) / (t[i + 1] - t[i])
        p, v = self.position_ned_m, self.velocity_ned_mps
        return (1 - w) * p[i] + w * p[i + 1], (1 - w) * v[i] + w * v[i + 1]

    def positions(self, t_s: np.ndarray) -> np.ndarray:
        """``(N, 3)`` positions at the times ``t_s (N,)``, as :meth:`sample` gives them one by one."""
        t = np.asarray(t_s, dtype=float)
        return np.stack([np.interp(t, self.t_s, self.position_ned_m[:, a]) for a in range(3)], axis=-1)


class Hold:
    """Setpoint source: one NED point, zero velocity."""

    def __init__(self, position_ned_m) -> None:
        self.position = np.asarray(position_ned_m, dtype=float)

    def at(self, now_s: float) -> tuple[np.ndarray, np.ndarray | None]:
        """(position, velocity) to send at monotonic time ``now_s``."""
        return self.position, None


class Follow:
    """Setpoint source: a NED trajectory whose t=0 is monotonic time ``t0_s``.

    ``time_scale`` is the vehicle's seconds per wall second (a simulator's or PX4 SITL's speed factor).
    """

    def __init__(self, trajectory: NedTrajectory, t0_s: float, time_scale: float = 1.0) -> None:
        self.trajectory, self.t0_s, self.time_scale = trajectory, t0_s, time_scale

    def plan_time_s(self, now_s: float) -> float:
        """Trajectory time at monotonic time ``now_s``."""
        return (now_s - self.t0_s) * self.time_scale

    def at(self, now_s: float) -> tuple[np.ndarray, np.ndarray | None]:
        """(position, velocity feed-forward) to send at monotonic time ``now_s``."""
        return self.trajectory.sample(self.plan_time_s(now_s))

    def finished(self, now_s: float) -> bool:
        """True once the trajectory's last sample is due."""
        return self.plan_time_s(now_s) >= float(self.trajectory.t_s[-1])


def build_setpoint(link: VehicleLink, time_boot_ms: int, position_ned_m, velocity_ned_mps=None):
    """SET_POSITION_TARGET_LOCAL_NED: position, with velocity feed-forward when given."""
    x, y, z = (float(v) for v in position_ned_m)
    if velocity_ned_mps is None:
        mask, (vx, vy, vz) = TypeMask.POSITION, (0.0, 0.0, 0.0)
    else:
        mask, (vx, vy, vz) = TypeMask.POSITION_VELOCITY, (float(v) for v in velocity_ned_mps)
    return M.MAVLink_set_position_target_local_ned_message(
        time_boot_ms & 0xFFFFFFFF, link.system_id, link.component_id, M.MAV_FRAME_LOCAL_NED, int(mask),
        x, y, z, vx, vy, vz, 0.0, 0.0, 0.0, 0.0, 0.0)


class OffboardStreamer:
    """Sends every vehicle's current setpoint at ``rate_hz`` from one clock, until closed.

    ``async with OffboardStreamer(rate_hz=20) as s:`` then ``s.set_source(link, Hold(...))``. Sends are
    paced by the wall clock; the sources are asked at ``clock()`` (monotonic seconds unless the caller
    follows the vehicles' own time, :class:`gcs.vehicles.clock.VehicleClock`), whose ``pace()`` (1 unless a
    governor slows it, :mod:`gcs.flight.plan_clock`) scales the velocity feed-forward.
    Send times are kept per vehicle (``send_times_s``) to measure the period's jitter.
    """

    def __init__(self, rate_hz: float = DEFAULT_RATE_HZ, keep_times: bool = False,
                 clock: Callable[[], float] = time.monotonic, pace: Callable[[], float] = lambda: 1.0) -> None:
        if not rate_hz > 0:
            raise VehicleError(f"setpoint rate must be > 0 Hz, got {rate_hz}")
        self.period_s = 1.0 / rate_hz
        self.sources: dict[int, tuple[VehicleLink, Hold | Follow]] = {}
        self.keep_times = keep_times
        self.clock = clock  # the time the sources are asked at (the vehicles' clock, gcs.vehicles.clock)
        self.pace = pace    # how fast that clock runs now (0-1): the velocity feed-forward is scaled by it
        self.send_times_s: dict[int, list[float]] = {}
        self.sent = 0
        self.late = 0
        self._t0 = time.monotonic()
        self._task: asyncio.Task | None = None
        self._quiet = False  # this stream holds the collector off (gcs.vehicles.quiet_gc) until it stops

    def set_source(self, link: VehicleLink, source: Hold | Follow) -> None:
        """What ``link``'s vehicle is sent from now on (it joins the stream if new)."""
        self.sources[link.system_id] = (link, source)

    def remove(self, link: VehicleLink) -> None:
        """Stop streaming to one vehicle."""
        self.sources.pop(link.system_id, None)

    async def __aenter__(self) -> "OffboardStreamer":
        self._task = asyncio.create_task(self._run(), name="offboard-stream")
        stream_started()  # no full collection pauses the stream (gcs.vehicles.quiet_gc)
        self._quiet = True
        return self

    async def __aexit__(self, *exc) -> None:
        await self.stop()

    def check(self) -> None:
        """Raise the stream's own error if its task has died (VehicleError if it ended without one): a
        flight loop calls this on every step, so a dead stream is seen at once, not at ``stop()``."""
        t = self._task
        if t is not None and t.done():
            self._task = None  # told once, here (stop() has nothing left to raise)
            if not t.cancelled() and t.exception() is not None:
                raise t.exception()
            raise VehicleError("the setpoint stream stopped")

    async def stop(self) -> None:
        """Stop the stream (the vehicles' offboard-loss failsafe takes over if they are still in OFFBOARD)."""
        try:
            await cancel_and_wait(self._task)
        finally:
            self._task = None
            if self._quiet:
                self._quiet = False
                stream_ended()

    def send_all(self, now_s: float) -> None:
        """Send one setpoint to every vehicle (one tick of the stream)."""
        ms = int((now_s - self._t0) * 1000)
        pace = self.pace()
        for sysid, (link, source) in list(self.sources.items()):
            pos, vel = source.at(now_s)
            if vel is not None and pace != 1.0:
                vel = vel * pace
            for _ in range(link.copies()):  # a lossy link: twice, so that COM_OF_LOSS_T is not met by chance
                link.send(build_setpoint(link, ms, pos, vel))
            self.sent += 1
            if self.keep_times:
                self.send_times_s.setdefault(sysid, []).append(time.monotonic())

    async def _run(self) -> None:
        next_s = time.monotonic()
        while True:
            self.send_all(self.clock())
            next_s += self.period_s
            delay = next_s - time.monotonic()
            if delay < 0:
                self.late += 1
                if delay < -self.period_s:  # far behind: restart the clock instead of sending a burst
                    next_s = time.monotonic()
                delay = 0.0
            await asyncio.sleep(delay)


def current_local_ned(link: VehicleLink) -> np.ndarray:
    """The vehicle's last LOCAL_POSITION_NED (VehicleError if none yet)."""
    if link.telemetry.local_ned_m is None:
        raise VehicleError(f"vehicle {link.system_id}: no local position yet")
    return np.asarray(link.telemetry.local_ned_m, dtype=float)


async def start_offboard(streamer: OffboardStreamer, link: VehicleLink, source: Hold | Follow | None = None,
                         pre_stream_s: float = PRE_STREAM_S) -> None:
    """Stream (holding the current position unless ``source`` says otherwise), then switch to OFFBOARD.
    PX4 answers TEMPORARILY_REJECTED while it has not had a setpoint within COM_OF_LOSS_T (setpoints lost
    on a lossy link): the switch is asked again, streaming on, up to OFFBOARD_TRIES times."""
    if link.telemetry.local_ned_m is None:
        await link.wait_until(lambda t: t.local_ned_m is not None, 5.0, "reporting a local position")
    streamer.set_source(link, source if source is not None else Hold(current_local_ned(link)))
    await asyncio.sleep(pre_stream_s)
    for attempt in range(OFFBOARD_TRIES):
        try:
            await set_mode(link, FlightMode.OFFBOARD)
            return
        except CommandRefused as e:
            if not e.retryable or attempt == OFFBOARD_TRIES - 1:
                raise
            await asyncio.sleep(pre_stream_s)


def jitter_ms(send_times_s: list[float], period_s: float) -> np.ndarray:
    """|interval - period| of consecutive sends, milliseconds."""
    t = np.asarray(send_times_s, dtype=float)
    return np.abs(np.diff(t) - period_s) * 1000 if len(t) > 1 else np.zeros(0)
