"""Fly a planned formation over MAVLink: take off, go to the start, stream the timed trajectories in
step (or fly them as missions), watch, land, and measure what was flown.

Safe by default: on a lost link, a vehicle leaving offboard, a separation below the safe distance, a
tracking error above the bound, or a cancel (Ctrl-C), every vehicle holds, then lands or returns,
and nothing is left armed when :func:`fly_formation` returns.
"""

from __future__ import annotations

import asyncio
import time
from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from gcs import commands
from gcs.errors import GcsError
from gcs.geo import EnuFrame, GeoPoint, NedFrame, ned_to_enu
from gcs.link import VehicleLink
from gcs.offboard import Follow, NedTrajectory, OffboardStreamer, start_offboard, trajectory_to_vehicle_ned
from gcs.px4 import FlightMode, LandedState
from planner.formation import FormationPlan
from planner.trajectory import Trajectory

TAKEOFF_ALT_M = 10.0
TRANSFER_SPEED_MPS = 5.0
TRANSFER_CLIMB_MPS = 2.5


class FlyMode(Enum):
    """How the trajectories reach the vehicles."""

    OFFBOARD = "offboard"   # streamed setpoints, in step
    MISSION = "mission"     # each vehicle's waypoints uploaded, all started together


class AbortAction(Enum):
    """What the formation does after holding when something goes wrong."""

    LAND = "land"
    RETURN = "return"


@dataclass(frozen=True)
class FlightOptions:
    """How to fly: rates, bounds, the vehicles' time scale (a simulator's speed factor)."""

    mode: FlyMode = FlyMode.OFFBOARD
    rate_hz: float = 20.0
    time_scale: float = 1.0
    safe_distance_m: float = 30.0
    max_tracking_error_m: float = 45.0
    abort_action: AbortAction = AbortAction.LAND
    landing_timeout_s: float = 240.0


@dataclass
class FlightLog:
    """What was flown: per vehicle, samples (plan time s, ENU m) of the flown and planned positions."""

    names: list[str]
    t_s: list[float] = field(default_factory=list)
    flown_enu_m: list[np.ndarray] = field(default_factory=list)      # each (n_vehicles, 3)
    planned_enu_m: list[np.ndarray] = field(default_factory=list)
    in_formation: list[bool] = field(default_factory=list)
    events: list[str] = field(default_factory=list)
    aborted: str | None = None
    landed_disarmed: list[bool] = field(default_factory=list)

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(t (N,), flown (N, n, 3), planned (N, n, 3), in_formation (N,))."""
        if not self.t_s:
            z = np.zeros((0, len(self.names), 3))
            return np.zeros(0), z, z, np.zeros(0, bool)
        return (np.array(self.t_s), np.stack(self.flown_enu_m), np.stack(self.planned_enu_m),
                np.array(self.in_formation))


def transfer_duration_s(start_ned: np.ndarray, end_ned: np.ndarray, speed_mps: float = TRANSFER_SPEED_MPS,
                        climb_mps: float = TRANSFER_CLIMB_MPS) -> float:
    """Time a smoothstep transfer needs within the speed and climb limits (its peak is 1.5x the mean)."""
    d = end_ned - start_ned
    return max(np.linalg.norm(d[:2]) / speed_mps, abs(d[2]) / climb_mps, 1.0) * 1.5


def transfer_trajectory(start_ned: np.ndarray, end_ned: np.ndarray, speed_mps: float = TRANSFER_SPEED_MPS,
                        climb_mps: float = TRANSFER_CLIMB_MPS, duration_s: float | None = None) -> NedTrajectory:
    """Straight from ``start`` to ``end`` (NED) within the speed and climb limits, smoothstep in time;
    stretched to ``duration_s`` when given (so every vehicle arrives together)."""
    d = end_ned - start_ned
    dur = max(transfer_duration_s(start_ned, end_ned, speed_mps, climb_mps), duration_s or 0.0)
    t = np.linspace(0.0, dur, max(2, int(dur * 10) + 1))
    u = t / dur
    s = 3 * u**2 - 2 * u**3
    ds = (6 * u - 6 * u**2) / dur
    return NedTrajectory(t, start_ned[None, :] + s[:, None] * d[None, :], ds[:, None] * d[None, :])


def _chain(a: NedTrajectory, b: NedTrajectory) -> NedTrajectory:
    """``a`` then ``b`` (``b``'s times shifted to start just after ``a`` ends)."""
    tb = b.t_s + a.t_s[-1] + 0.1
    return NedTrajectory(np.concatenate([a.t_s, tb]), np.vstack([a.position_ned_m, b.position_ned_m]),
                         np.vstack([a.velocity_ned_mps, b.velocity_ned_mps]))


def _enu_of(link: VehicleLink, grid_frame: EnuFrame, frame: NedFrame) -> np.ndarray | None:
    """The vehicle's last local position in the grid's ENU frame (``frame``: the vehicle's own)."""
    if link.telemetry.local_ned_m is None:
        return None
    return ned_to_enu(grid_frame, frame, np.asarray(link.telemetry.local_ned_m))


async def _safe_end(links: list[VehicleLink], action: AbortAction, log: FlightLog, timeout_s: float,
                    hold_first: bool) -> None:
    """Hold, then land or return; wait until landed; disarm whatever is still armed on the ground."""
    if hold_first:
        for r in await asyncio.gather(*(commands.hold(l) for l in links), return_exceptions=True):
            if isinstance(r, Exception):
                log.events.append(f"hold: {r}")
    end = commands.land if action is AbortAction.LAND else commands.return_to_launch
    for r in await asyncio.gather(*(end(l) for l in links), return_exceptions=True):
        if isinstance(r, Exception):
            log.events.append(f"{action.value}: {r}")
    results = await asyncio.gather(*(commands.wait_landed_disarmed(l, timeout_s) for l in links),
                                   return_exceptions=True)
    log.landed_disarmed = [not isinstance(r, Exception) for r in results]
    for l, ok in zip(links, log.landed_disarmed):
        if not ok and l.telemetry.armed:
            try:
                await commands.disarm(l, force=not l.connected)
            except GcsError as e:
                log.events.append(f"vehicle {l.system_id}: could not disarm: {e}")


def _check(links, flown: np.ndarray, planned: np.ndarray, opts: FlightOptions, in_formation: bool,
           offboard: bool) -> str | None:
    for l in links:
        if not l.connected:
            return f"link to vehicle {l.system_id} lost"
        if offboard and l.telemetry.mode is not FlightMode.OFFBOARD and any(
                c.mode is FlightMode.OFFBOARD for c in l.telemetry.mode_changes):
            mode = l.telemetry.mode.name if l.telemetry.mode else "unknown"
            return f"vehicle {l.system_id} left offboard (now {mode})"
    n = len(links)
    for a in range(n):
        for b in range(a + 1, n):
            d = float(np.linalg.norm(flown[a] - flown[b]))
            if d < opts.safe_distance_m and in_formation:
                return (f"vehicles {links[a].system_id} and {links[b].system_id} only {d:.1f} m apart "
                        f"(safe distance {opts.safe_distance_m:g} m)")
    if in_formation:
        err = np.linalg.norm(flown - planned, axis=1)
        worst = int(np.argmax(err))
        if err[worst] > opts.max_tracking_error_m:
            return (f"vehicle {links[worst].system_id} {err[worst]:.1f} m off its trajectory "
                    f"(bound {opts.max_tracking_error_m:g} m)")
    return None


async def fly_formation(links: list[VehicleLink], plan: FormationPlan, grid_frame: EnuFrame,
                        opts: FlightOptions = FlightOptions(), progress=None) -> FlightLog:
    """Fly ``plan`` with ``links[k]`` flying the plan's vehicle ``k``; returns what was flown.

    Every vehicle must be on the ground, ready, with its own home. Ends with every vehicle landed
    and disarmed (or, after an abort, held then landed or returned).
    """
    if len(links) != len(plan.trajectories):
        raise GcsError(f"the plan has {len(plan.trajectories)} vehicles but {len(links)} are connected")
    say = progress or (lambda m: None)
    log = FlightLog(plan.vehicle_names)
    flying = False
    try:
        await asyncio.gather(*(commands.wait_ready(l, 30.0) for l in links))
        frames = [NedFrame(l.telemetry.local_origin) for l in links]  # each vehicle's own, built once
        trajs_ned = [trajectory_to_vehicle_ned(tr, grid_frame, f) for tr, f in zip(plan.trajectories, frames)]
        say("arming and taking off")
        await asyncio.gather(*(commands.arm(l) for l in links))
        flying = True
        await asyncio.gather(*(commands.takeoff(l, TAKEOFF_ALT_M) for l in links))
        await asyncio.gather(*(l.wait_until(lambda t: t.alt_rel_m is not None and t.alt_rel_m > TAKEOFF_ALT_M - 1.5,
                                  60.0 / opts.time_scale + 30.0, "at take-off height") for l in links))
        if opts.mode is FlyMode.MISSION:
            await _fly_missions(links, frames, plan, grid_frame, opts, log, say)
        else:
            await _fly_offboard(links, frames, trajs_ned, plan, grid_frame, opts, log, say)
        say("landing at the goal")
        await _safe_end(links, AbortAction.LAND, log, opts.landing_timeout_s, hold_first=False)
    except (Exception, asyncio.CancelledError) as e:
        log.aborted = "cancelled" if isinstance(e, asyncio.CancelledError) else str(e)
        say(f"ABORT: {log.aborted}: holding, then {opts.abort_action.value}")
        if flying:
            await asyncio.shield(_safe_end(links, opts.abort_action, log, opts.landing_timeout_s, hold_first=True))
        if isinstance(e, asyncio.CancelledError):
            raise
    return log


class _Abort(GcsError):
    pass


async def _fly_offboard(links, frames, trajs_ned, plan, grid_frame, opts, log, say) -> None:
    starts = [np.asarray(l.telemetry.local_ned_m, dtype=float) for l in links]
    transfer_s = max(transfer_duration_s(s, tr.position_ned_m[0]) for s, tr in zip(starts, trajs_ned))
    full = [_chain(transfer_trajectory(s, tr.position_ned_m[0], duration_s=transfer_s), tr)
            for s, tr in zip(starts, trajs_ned)]
    formation_t0 = full[0].t_s[len(full[0].t_s) - len(trajs_ned[0].t_s)]
    async with OffboardStreamer(rate_hz=opts.rate_hz) as streamer:
        say("streaming, switching to offboard")
        await asyncio.gather(*(start_offboard(streamer, l) for l in links))
        t0 = time.monotonic()
        follows = [Follow(tr, t0, opts.time_scale) for tr in full]
        for l, f in zip(links, follows):
            streamer.set_source(l, f)
        say(f"flying to the start ({transfer_s:.0f} s), then the formation ({plan.trajectories[0].duration_s:.0f} s)")
        last_report = -1
        while not all(f.finished(time.monotonic()) for f in follows):
            await asyncio.sleep(0.2 / max(1.0, opts.time_scale ** 0.5))
            now = time.monotonic()
            tp = follows[0].plan_time_s(now)
            flown = [_enu_of(l, grid_frame, fr) for l, fr in zip(links, frames)]
            if any(f is None for f in flown):
                continue
            flown = np.array(flown)
            planned = np.array([ned_to_enu(grid_frame, fr, f.at(now)[0]) for fr, f in zip(frames, follows)])
            in_form = tp >= formation_t0
            log.t_s.append(tp - formation_t0)
            log.flown_enu_m.append(flown)
            log.planned_enu_m.append(planned)
            log.in_formation.append(bool(in_form))
            why = _check(links, flown, planned, opts, in_form, offboard=True)
            if why is not None:
                raise _Abort(why)
            pct = int(100 * tp / full[0].t_s[-1])
            if pct // 10 != last_report:
                last_report = pct // 10
                say(f"{pct:3d} % of the flight, plan time {tp:5.0f} s")
        # the trajectory ended at the goal: hold there in offboard a moment, then land
        await asyncio.sleep(1.0 / opts.time_scale)


def geodetic_waypoints(traj: Trajectory, grid_frame: EnuFrame, max_points: int = 60) -> list[GeoPoint]:
    """Up to ``max_points`` samples of a planner trajectory, evenly spread, as geodetic points (AMSL)."""
    idx = np.linspace(0, len(traj.t_s) - 1, min(len(traj.t_s), max_points)).astype(int)
    return [GeoPoint(float(a), float(b), float(c)) for a, b, c in grid_frame.to_geodetic(traj.position_enu_m[idx])]


async def _fly_missions(links, frames, plan, grid_frame, opts, log, say) -> None:
    from gcs import mission

    for l, tr in zip(links, plan.trajectories):
        pts = geodetic_waypoints(tr, grid_frame)
        await mission.upload_verified(l, mission.waypoint_mission(pts, land=True, acceptance_radius_m=5.0))
    say("missions uploaded and verified; starting all together")
    await asyncio.gather(*(commands.set_mode(l, FlightMode.MISSION) for l in links))
    t0 = time.monotonic()
    while not all(l.telemetry.landed_state is LandedState.ON_GROUND for l in links):
        await asyncio.sleep(0.5)
        flown = [_enu_of(l, grid_frame, fr) for l, fr in zip(links, frames)]
        if any(f is None for f in flown):
            continue
        flown = np.array(flown)
        log.t_s.append((time.monotonic() - t0) * opts.time_scale)
        log.flown_enu_m.append(flown)
        log.planned_enu_m.append(flown)  # missions have no timing to compare against
        log.in_formation.append(False)
        why = _check(links, flown, flown, opts, False, offboard=False)
        if why is not None:
            raise _Abort(why)
        if (time.monotonic() - t0) * opts.time_scale > plan.trajectories[0].duration_s * 4 + 600:
            raise _Abort("the missions did not end in time")
