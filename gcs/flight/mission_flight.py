"""A formation flown as PX4 missions: each vehicle to its start, its waypoints uploaded there, all
started together, each tracked against its own path."""

from __future__ import annotations

import asyncio
import time

import numpy as np

from gcs.flight.errors import FlightAborted
from gcs.flight.options import FlightOptions
from gcs.flight.transfer import transfer_legs_ned
from gcs.flight.watch import check_sample, flown_enu
from gcs.protocol.geo import EnuFrame, GeoPoint
from gcs.protocol.px4 import FlightMode, LandedState
from gcs.vehicles import commands, mission
from gcs.flight.frames import trajectory_to_vehicle_ned
from planner.trajectory import Trajectory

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
            raise FlightAborted(f"{what}: {r}")
    far = max(float(np.linalg.norm(np.asarray(l.telemetry.local_ned_m) - tg)) for l, tg in zip(links, targets_ned))
    budget = far / 1.0 / opts.time_scale + 60.0  # at least 1 m/s, and a minute to settle
    end = time.monotonic() + budget
    while True:
        for l in links:
            if not l.connected:
                raise FlightAborted(f"link to vehicle {l.system_id} lost")
        gaps = [float(np.linalg.norm(np.asarray(l.telemetry.local_ned_m) - tg)) for l, tg in zip(links, targets_ned)]
        if max(gaps) <= 3.0:
            return
        if time.monotonic() > end:
            worst = int(np.argmax(gaps))
            raise FlightAborted(f"{what}: vehicle {links[worst].system_id} still {gaps[worst]:.0f} m away after "
                         f"{budget:.0f} s")
        await asyncio.sleep(0.2)


async def fly_missions(links, frames, plan, grid_frame, opts, log, say) -> None:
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
        flown = flown_enu(links, frames, grid_frame)
        if flown is None:
            continue
        # in formation from the start until the first vehicle lands: compared with its own path
        in_form = all(l.telemetry.mode is FlightMode.MISSION for l in links)
        planned = np.array([nearest_on_path(p, f) for p, f in zip(paths, flown)])
        log.record((time.monotonic() - t0) * opts.time_scale, flown, planned, in_form)
        why = check_sample(links, flown, planned, opts, in_form, offboard=False)
        if why is not None:
            raise FlightAborted(why)
        if (time.monotonic() - t0) * opts.time_scale > plan.trajectories[0].duration_s * 4 + 600:
            raise FlightAborted("the missions did not end in time")
