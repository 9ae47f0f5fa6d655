"""A formation flown as PX4 missions: take-off by a mission (PX4 arms itself on MISSION_START), the
spread transfer by DO_REPOSITION, each vehicle's waypoints uploaded at its start, all started
together, each tracked against its own path; every sample recorded and watched."""

from __future__ import annotations

import asyncio
import logging
import math
import time

import numpy as np

from gcs.flight.errors import FlightAborted
from gcs.errors import GcsError
from gcs.flight.offboard_flight import hover_points
from gcs.flight.spread import NEAR_GROUND_M, SAFE_MARGIN_M, plan_transfers, starts_apart
from gcs.flight.watch import check_sample, flown_enu
from gcs.protocol.geo import EnuFrame, GeoPoint, deg_to_e7
from gcs.protocol.mission_item import MissionItem
from gcs.protocol.px4 import MAVLINK as M
from gcs.protocol.px4 import CommandResult, FlightMode, LandedState, MissionState
from gcs.vehicles import commands, mission
from gcs.vehicles.clock import VehicleClock
from gcs.vehicles.errors import CommandRefused
from gcs.vehicles.link import VehicleLink
from planner.trajectory import Trajectory

logger = logging.getLogger(__name__)

#: How long PX4 may take to check a new mission before it can be started (wall seconds).
MISSION_CHECK_S = 5.0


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
    """A vehicle's part of the formation as a PX4 mission: its waypoints (each reached within the
    vehicle's own NAV_ACC_RAD), each leg at the speed that keeps the plan's timing, then land at the goal."""
    return mission.waypoint_mission(geodetic_waypoints(traj, grid_frame, max_points), land=True,
                                    acceptance_radius_m=0.0, leg_speeds_mps=leg_speeds_mps(traj, max_points))


def nearest_on_path(points_enu: np.ndarray, p: np.ndarray) -> np.ndarray:
    """The point of the polyline ``points_enu`` ``(N, 3)`` nearest to ``p`` ``(3,)``."""
    a, b = points_enu[:-1], points_enu[1:]
    d = b - a
    L2 = np.maximum(np.einsum("ij,ij->i", d, d), 1e-12)
    u = np.clip(np.einsum("ij,ij->i", p[None, :] - a, d) / L2, 0.0, 1.0)
    q = a + u[:, None] * d
    return q[int(np.argmin(np.linalg.norm(q - p[None, :], axis=1)))]


async def wait_mission_checked(link: VehicleLink, n_items: int, what: str) -> None:
    """Until the vehicle says (MISSION_CURRENT) that its navigator has found the mission of ``n_items`` it
    was just sent feasible: PX4 denies MISSION_START and refuses the switch to Mission ("Switching to
    Mission is currently not available") until then. A GcsError after MISSION_CHECK_S."""
    await link.wait_until(lambda t: t.mission_state in (MissionState.NOT_STARTED, MissionState.UNKNOWN)
                          and t.mission_total == n_items, MISSION_CHECK_S, f"{what} found valid (MISSION_CURRENT)")


async def once_the_mission_is_checked(link: VehicleLink, attempt, what: str) -> None:
    """``attempt()`` (MISSION_START, or the switch to Mission), tried again while the vehicle refuses it
    and cannot say whether it has checked its new mission yet: a PX4 whose MISSION_CURRENT carries no
    mission_state (main of 2025-07, measured on SITL: MISSION_START DENIED right after the upload's ACK,
    ACCEPTED 0.05 s later at PX4_SIM_SPEED_FACTOR 4) is asked again every 0.25 s for MISSION_CHECK_S; one that says its state was
    waited for before (:func:`wait_mission_checked`), and its refusal is final."""
    end = time.monotonic() + MISSION_CHECK_S
    while True:
        try:
            return await attempt()
        except CommandRefused as e:
            unknown = link.telemetry.mission_state in (None, MissionState.UNKNOWN)
            if not unknown or e.result not in (CommandResult.DENIED, CommandResult.TEMPORARILY_REJECTED) \
                    or time.monotonic() + 0.25 > end:
                raise
            logger.info("vehicle %d: %s refused (%s) while its mission may still be checked: asked again",
                        link.system_id, what, CommandResult.name_of(e.result))
        await asyncio.sleep(0.25)


async def takeoff_by_mission(link: VehicleLink, alt_rel_m: float) -> None:
    """Take off as a PX4 mission does: a one-item mission (NAV_TAKEOFF over home, ``alt_rel_m`` above it)
    uploaded and verified, then MISSION_START, on which PX4 arms itself ("Armed by mission start")."""
    home = link.telemetry.home
    item = MissionItem(M.MAV_CMD_NAV_TAKEOFF, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, (0.0, 0.0, 0.0, math.nan),
                       deg_to_e7(home.lat_deg), deg_to_e7(home.lon_deg), float(alt_rel_m))
    await mission.upload_verified(link, [item])
    await wait_mission_checked(link, 1, "its take-off mission")
    await once_the_mission_is_checked(link, lambda: commands.start_mission(link), "MISSION_START")
    await link.wait_until(lambda t: t.armed, commands.MODE_CONFIRM_S, "armed by mission start")


async def _watch_until(links, frames, grid_frame, opts, log, done, budget_s: float, what: str, planned=None,
                       in_formation=lambda: False, bound_m: float = np.inf) -> None:
    """Record and watch every vehicle (links, separation above the take-off zone; tracking against
    ``planned(flown)`` while ``in_formation()``) until ``done()``; FlightAborted when the watch trips or
    after ``budget_s`` (naming ``what``)."""
    end = time.monotonic() + budget_s
    t0 = log.t_s[-1] if log.t_s else 0.0
    clock = VehicleClock(links, opts.time_scale)
    while not done():
        if time.monotonic() > end:
            raise FlightAborted(f"{what}: not done after {budget_s:.0f} s")
        await asyncio.sleep(0.2 / max(1.0, opts.time_scale ** 0.5))
        flown = flown_enu(links, frames, grid_frame)
        if flown is None:
            continue
        want = planned(flown) if planned is not None else flown
        now_in = in_formation()
        log.record(t0 + clock.vehicle_elapsed_s(), flown, want, now_in)
        why = check_sample(links, flown, want, opts, now_in, False, log.homes_z_m, bound_m)
        if why is not None:
            raise FlightAborted(why)


async def _reposition(links, frames, grid_frame, moving: list[int], targets_enu, opts, log, what: str,
                      done=None) -> None:
    """DO_REPOSITION vehicles ``moving`` (indices into ``links``) to their grid-ENU targets; record and watch
    every vehicle until each moving one is within 3 m of its target (or ``done()``)."""
    for k, tg in zip(moving, targets_enu):
        try:
            await commands.reposition(links[k], GeoPoint(*(float(v) for v in grid_frame.to_geodetic(tg))))
        except GcsError as e:
            raise FlightAborted(f"{what}: {e}") from None

    def gaps() -> np.ndarray:
        flown = flown_enu(links, frames, grid_frame)
        return np.full(len(moving), np.inf) if flown is None else np.linalg.norm(flown[moving] - np.asarray(targets_enu), axis=1)

    first = gaps()
    budget = (float(first.max()) if np.isfinite(first.max()) else 1000.0) / 1.0 / opts.time_scale + 60.0  # >= 1 m/s
    await _watch_until(links, frames, grid_frame, opts, log, done or (lambda: float(gaps().max()) <= 3.0), budget, what)


async def _transfer(links, frames, plan, grid_frame, opts, log) -> None:
    """The spread transfer (:mod:`gcs.flight.spread`) flown with DO_REPOSITION: climbs one after another
    (each next one once the last is high enough above it), crossings at staggered heights, then down."""
    ups = flown_enu(links, frames, grid_frame)
    legs = plan_transfers(plan, hover_points(links, frames, grid_frame), timed=False)
    starts = np.array([x[-1].b for x in legs])
    watch = dict(opts=opts, log=log)
    everyone = list(range(len(links)))
    if any(x[0].t0_s > 0 for x in legs):  # staggered: one climb after another, in the plan's order
        for k in sorted(everyone, key=lambda k: legs[k][0].t0_s):
            l = links[k]
            gain = min(legs[k][0].b[2] - 1.0, ups[k][2] + NEAR_GROUND_M + opts.safe_distance_m + 4.0)

            def high_enough(k=k, gain=gain) -> bool:
                flown = flown_enu(links, frames, grid_frame)
                return flown is not None and flown[k][2] >= gain

            await _reposition(links, frames, grid_frame, [k], [legs[k][0].b], what=f"vehicle {l.system_id} climbing",
                              done=high_enough, **watch)
    await _reposition(links, frames, grid_frame, everyone, [x[0].b for x in legs], what="climbing", **watch)
    await _reposition(links, frames, grid_frame, everyone, [x[1].b for x in legs], what="crossing to the starts", **watch)
    if starts_apart(starts, plan.params.safe_distance_cells * plan.grid.cell_m + SAFE_MARGIN_M):
        await _reposition(links, frames, grid_frame, everyone, [x[2].b for x in legs], what="going down to the starts",
                          **watch)
    else:  # one after another, the lowest first (as the offboard transfer does)
        for k in sorted(everyone, key=lambda k: legs[k][1].b[2]):
            await _reposition(links, frames, grid_frame, [k], [legs[k][2].b], what=f"vehicle {links[k].system_id} "
                              f"going down to its start", **watch)


def _landing(link: VehicleLink, n_items: int) -> bool:
    """Whether the vehicle flies its mission's last item, the NAV_LAND at the goal (PX4 lands it in Mission
    mode: the formation's tracking ends there, the descent is not in the plan)."""
    t = link.telemetry
    return (t.mission_seq is not None and t.mission_seq >= n_items - 1) or t.landed_state is LandedState.LANDING


async def fly_missions(links, frames, plan, grid_frame, opts, log, say) -> None:
    """Transfer, then each vehicle's waypoints uploaded at its start and all started together; each
    vehicle tracked against its own path until every one has landed."""
    say("spreading out to the starts (one after another to staggered heights)")
    await _transfer(links, frames, plan, grid_frame, opts, log)
    # uploaded at the start: PX4's feasibility check measures the first waypoint from where the vehicle is
    lengths = []
    for l, tr in zip(links, plan.trajectories):
        items = formation_mission(tr, grid_frame)
        lengths.append(len(items))
        try:
            await mission.check_first_waypoint(l, items)
        except GcsError as e:
            raise FlightAborted(str(e)) from None
        await mission.upload_verified(l, items)
    try:  # all uploaded first: the checks run side by side
        for l, n in zip(links, lengths):
            await wait_mission_checked(l, n, f"vehicle {l.system_id}'s mission")
    except GcsError as e:
        raise FlightAborted(str(e)) from None
    say("every vehicle at its start, missions uploaded, verified and found valid; starting the missions together")
    try:
        async with asyncio.TaskGroup() as tg:  # one refusing cancels the others' waits (the safe end follows)
            for l in links:
                tg.create_task(once_the_mission_is_checked(l, lambda l=l: commands.set_mode(l, FlightMode.MISSION),
                                                           "the switch to Mission"))
    except* GcsError as eg:
        raise eg.exceptions[0] from None
    paths = [tr.position_enu_m for tr in plan.trajectories]
    budget = plan.trajectories[0].duration_s * 4 / opts.time_scale + 600.0
    await _watch_until(links, frames, grid_frame, opts, log,
                       lambda: all(l.telemetry.landed_state is LandedState.ON_GROUND for l in links), budget,
                       "the missions", planned=lambda flown: np.array([nearest_on_path(p, f) for p, f in zip(paths, flown)]),
                       in_formation=lambda: all(l.telemetry.mode is FlightMode.MISSION and not _landing(l, n)
                                                for l, n in zip(links, lengths)),
                       bound_m=opts.tracking_bound_m(plan.grid.cell_m))
