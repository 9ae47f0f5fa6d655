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

from gcs.vehicles import commands
from gcs.errors import GcsError
from gcs.protocol.geo import EnuFrame, GeoPoint, NedFrame, ned_to_enu
from gcs.vehicles.link import VehicleLink
from gcs.vehicles.offboard import Follow, NedTrajectory, OffboardStreamer, start_offboard, trajectory_to_vehicle_ned
from gcs.protocol.px4 import FlightMode, LandedState
from planner.formation import FormationPlan
from planner.trajectory import Trajectory

TAKEOFF_ALT_M = 10.0
CANCELLED = "cancelled (Ctrl-C)"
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

    def record(self, t_s: float, flown_enu_m: np.ndarray, planned_enu_m: np.ndarray, in_formation: bool) -> None:
        """One sample of every vehicle (each ``(n_vehicles, 3)``)."""
        self.t_s.append(t_s)
        self.flown_enu_m.append(flown_enu_m)
        self.planned_enu_m.append(planned_enu_m)
        self.in_formation.append(bool(in_formation))

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(t (N,), flown (N, n, 3), planned (N, n, 3), in_formation (N,))."""
        if not self.t_s:
            z = np.zeros((0, len(self.names), 3))
            return np.zeros(0), z, z, np.zeros(0, bool)
        return (np.array(self.t_s), np.stack(self.flown_enu_m), np.stack(self.planned_enu_m),
                np.array(self.in_formation))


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


def _flown_enu(links, frames, grid_frame: EnuFrame) -> np.ndarray | None:
    """``(n_vehicles, 3)`` grid-ENU positions of every vehicle; None until each has reported one."""
    flown = [_enu_of(l, grid_frame, fr) for l, fr in zip(links, frames)]
    return None if any(f is None for f in flown) else np.array(flown)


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
                        opts: FlightOptions = FlightOptions(), progress=None, log: FlightLog | None = None) -> FlightLog:
    """Fly ``plan`` with ``links[k]`` flying the plan's vehicle ``k``; returns what was flown.

    Every vehicle must be on the ground, ready, with its own home. Ends with every vehicle landed
    and disarmed (or, after an abort, held then landed or returned). A cancel (Ctrl-C) does the
    same, then propagates; pass your own ``log`` to keep what was flown up to then.
    """
    if len(links) != len(plan.trajectories):
        raise GcsError(f"the plan has {len(plan.trajectories)} vehicles but {len(links)} are connected")
    say = progress or (lambda m: None)
    log = log if log is not None else FlightLog(plan.vehicle_names)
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
        log.aborted = CANCELLED if isinstance(e, asyncio.CancelledError) else str(e)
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
            flown = _flown_enu(links, frames, grid_frame)
            if flown is None:
                continue
            planned = np.array([ned_to_enu(grid_frame, fr, f.at(now)[0]) for fr, f in zip(frames, follows)])
            in_form = tp >= formation_t0
            log.record(tp - formation_t0, flown, planned, in_form)
            why = _check(links, flown, planned, opts, in_form, offboard=True)
            if why is not None:
                raise _Abort(why)
            pct = int(100 * tp / full[0].t_s[-1])
            if pct // 10 != last_report:
                last_report = pct // 10
                say(f"{pct:3d} % of the flight, plan time {tp:5.0f} s")
        # the trajectory ended at the goal: hold there in offboard a moment, then land
        await asyncio.sleep(1.0 / opts.time_scale)


def _waypoint_indices(traj: Trajectory, max_points: int) -> np.ndarray:
    return np.linspace(0, len(traj.t_s) - 1, min(len(traj.t_s), max_points)).astype(int)


def geodetic_waypoints(traj: Trajectory, grid_frame: EnuFrame, max_points: int = 60) -> list[GeoPoint]:
    """Up to ``max_points`` samples of a planner trajectory, evenly spread in time, as geodetic points (AMSL)."""
    idx = _waypoint_indices(traj, max_points)
    return [GeoPoint(float(a), float(b), float(c)) for a, b, c in grid_frame.to_geodetic(traj.position_enu_m[idx])]


def leg_speeds_mps(traj: Trajectory, max_points: int = 60, least_mps: float = 0.5) -> list[float]:
    """Ground speed of each leg between :func:`geodetic_waypoints` so that it takes the plan's time
    (at least ``least_mps``: PX4 ignores a speed of zero)."""
    idx = _waypoint_indices(traj, max_points)
    p, t = traj.position_enu_m[idx], traj.t_s[idx]
    h = np.linalg.norm(np.diff(p[:, :2], axis=0), axis=1)
    return [float(max(least_mps, v)) for v in h / np.maximum(np.diff(t), 1e-6)]


def formation_mission(traj: Trajectory, grid_frame: EnuFrame, max_points: int = 60) -> list:
    """A vehicle's part of the formation as a PX4 mission: its waypoints, each leg at the speed that
    keeps the plan's timing, then land at the goal."""
    from gcs.vehicles import mission

    return mission.waypoint_mission(geodetic_waypoints(traj, grid_frame, max_points), land=True,
                                    acceptance_radius_m=5.0, leg_speeds_mps=leg_speeds_mps(traj, max_points))


def nearest_on_path(points_enu: np.ndarray, p: np.ndarray) -> np.ndarray:
    """The point of the polyline ``points_enu`` ``(N, 3)`` nearest to ``p`` ``(3,)``."""
    a, b = points_enu[:-1], points_enu[1:]
    d = b - a
    L2 = np.maximum(np.einsum("ij,ij->i", d, d), 1e-12)
    u = np.clip(np.einsum("ij,ij->i", p[None, :] - a, d) / L2, 0.0, 1.0)
    q = a + u[:, None] * d
    return q[int(np.argmin(np.linalg.norm(q - p[None, :], axis=1)))]


async def _reposition_all(links, frames, targets_ned: list[np.ndarray], opts: FlightOptions, what: str) -> None:
    """DO_REPOSITION every vehicle to its target (its own NED), wait until each is within 3 m."""
    for r in await asyncio.gather(*(commands.reposition(l, GeoPoint(*(float(v) for v in f.to_geodetic(tg))))
                                    for l, f, tg in zip(links, frames, targets_ned)), return_exceptions=True):
        if isinstance(r, Exception):
            raise _Abort(f"{what}: {r}")
    far = max(float(np.linalg.norm(np.asarray(l.telemetry.local_ned_m) - tg)) for l, tg in zip(links, targets_ned))
    budget = far / 1.0 / opts.time_scale + 60.0  # at least 1 m/s, and a minute to settle
    end = time.monotonic() + budget
    while True:
        for l in links:
            if not l.connected:
                raise _Abort(f"link to vehicle {l.system_id} lost")
        gaps = [float(np.linalg.norm(np.asarray(l.telemetry.local_ned_m) - tg)) for l, tg in zip(links, targets_ned)]
        if max(gaps) <= 3.0:
            return
        if time.monotonic() > end:
            worst = int(np.argmax(gaps))
            raise _Abort(f"{what}: vehicle {links[worst].system_id} still {gaps[worst]:.0f} m away after "
                         f"{budget:.0f} s")
        await asyncio.sleep(0.2)


async def _fly_missions(links, frames, plan, grid_frame, opts, log, say) -> None:
    from gcs.vehicles import mission

    say("flying every vehicle to its start (climb first)")
    starts = [trajectory_to_vehicle_ned(tr, grid_frame, f).position_ned_m[0] for tr, f in zip(plan.trajectories, frames)]
    here = [np.asarray(l.telemetry.local_ned_m, dtype=float) for l in links]
    legs = [transfer_legs_ned(h, s)[1:] for h, s in zip(here, starts)]
    for k in range(max(len(x) for x in legs)):
        await _reposition_all(links, frames, [x[min(k, len(x) - 1)] for x in legs], opts, "going to the start")
    # uploaded at the start: PX4's feasibility check measures the first waypoint from where the vehicle is
    for l, tr in zip(links, plan.trajectories):
        await mission.upload_verified(l, formation_mission(tr, grid_frame))
    say("every vehicle at its start, missions uploaded and verified; starting the missions together")
    await asyncio.gather(*(commands.set_mode(l, FlightMode.MISSION) for l in links))
    paths = [tr.position_enu_m for tr in plan.trajectories]
    t0 = time.monotonic()
    while not all(l.telemetry.landed_state is LandedState.ON_GROUND for l in links):
        await asyncio.sleep(0.5 / max(1.0, opts.time_scale ** 0.5))
        flown = _flown_enu(links, frames, grid_frame)
        if flown is None:
            continue
        # in formation from the start until the first vehicle lands: compared with its own path
        in_form = all(l.telemetry.mode is FlightMode.MISSION for l in links)
        planned = np.array([nearest_on_path(p, f) for p, f in zip(paths, flown)])
        log.record((time.monotonic() - t0) * opts.time_scale, flown, planned, in_form)
        why = _check(links, flown, planned, opts, in_form, offboard=False)
        if why is not None:
            raise _Abort(why)
        if (time.monotonic() - t0) * opts.time_scale > plan.trajectories[0].duration_s * 4 + 600:
            raise _Abort("the missions did not end in time")
