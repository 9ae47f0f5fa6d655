"""Before anything arms: every vehicle heard and healthy, its frames and limits known, the plan placed
where the vehicles stand and checked against the ground, the map, the distance and the battery.

A refusal is one :class:`PreflightRefused` naming the vehicle and the reason; nothing has been
armed and nothing written when it is raised.
"""

from __future__ import annotations

import asyncio
import logging
from dataclasses import dataclass

import numpy as np

from gcs.errors import GcsError
from gcs.flight.errors import PreflightRefused
from gcs.flight.limits import VehicleParams, read_vehicle_params
from gcs.vehicles.rates import check_rates
from gcs.flight.placement import anchored_origin, ground_amsl_m
from gcs.flight.spread import (NEAR_GROUND_M, PlannedSpread, crossings, least_separation_above_ground, plan_transfers,
                               segment_points, spread_trajectories)
from gcs.flight.transfer import TransferLimits
from gcs.protocol.geo import EnuFrame, GeoPoint
from gcs.protocol.px4 import LandedState
from gcs.protocol.px4 import SystemStatus
from gcs.vehicles import commands
from gcs.vehicles.errors import VehicleError
from gcs.vehicles.link import VehicleLink
from planner.formation import FormationPlan

logger = logging.getLogger(__name__)

GPS_3D_FIX = 3


@dataclass(frozen=True)
class PreflightOptions:
    """What the preflight accepts.

    ``max_distance_m``: the farthest a vehicle's home may be from its start; ``endurance_s``: flight
    time on a full battery; ``battery_reserve``: share of the flight's time kept in reserve;
    ``ground_tolerance_m``: how far a home may be from the map's ground under it (None: one cell);
    ``ready_timeout_s``: how long a vehicle may take to pass its checks.
    """

    max_distance_m: float = 1000.0
    endurance_s: float = 1200.0
    battery_reserve: float = 0.25
    ground_tolerance_m: float | None = None
    ready_timeout_s: float = 30.0


@dataclass(frozen=True)
class Placement:
    """Where the plan lies: the ENU ``frame`` about ``origin`` that the grid's ``origin_enu_m`` is measured in
    (the grid corner itself unless the grid is a DEM's), and how it was chosen."""

    origin: GeoPoint
    frame: EnuFrame
    how: str


def place_plan(plan: FormationPlan, links: list[VehicleLink], origin: GeoPoint | None,
               anchor_sysid: int | None) -> Placement:
    """The plan at ``origin`` when given, else anchored at a vehicle: plan vehicle ``k`` is flown by
    ``links[k]``; the anchor (the leader, or the vehicle with ``anchor_sysid``) has its start over its
    home, the terrain's ground there at the home's altitude."""
    if origin is not None:
        return Placement(origin, EnuFrame(origin), "the grid where it lies on the Earth (a DEM, flat ground at a home, or --origin)")
    ids = [l.system_id for l in links]
    if anchor_sysid is not None and anchor_sysid not in ids:
        raise PreflightRefused(f"--anchor {anchor_sysid}: no such vehicle (heard {ids})")
    k = ids.index(anchor_sysid) if anchor_sysid is not None else 0
    home = links[k].telemetry.home
    o = anchored_origin(plan.grid, plan.initial_positions[k], home)
    return Placement(o, EnuFrame(o), f"{plan.vehicle_names[k]}'s start over vehicle {ids[k]}'s home "
                                     f"({home.lat_deg:.6f}, {home.lon_deg:.6f}, {home.alt_amsl_m:.1f} m AMSL)")


async def _ready(link: VehicleLink, timeout_s: float) -> None:
    try:
        await commands.wait_ready(link, timeout_s)
    except VehicleError as e:
        t = link.telemetry
        why = "pre-arm checks failing" if t.system_status == SystemStatus.UNINIT else str(e)
        bad = t.unhealthy_sensors()
        raise PreflightRefused(f"vehicle {link.system_id}: not ready: {why}"
                               + (f" (unhealthy: {', '.join(bad)})" if bad else "")) from None


def check_vehicle(link: VehicleLink, needed_s: float, opts: PreflightOptions) -> None:
    """Health, GPS and battery of one ready vehicle; PreflightRefused naming it and the reason."""
    t, who = link.telemetry, f"vehicle {link.system_id}"
    if t.prearm_ok is False:
        raise PreflightRefused(f"{who}: SYS_STATUS says the pre-arm checks fail")
    if t.gps_fix is None or t.gps_fix < GPS_3D_FIX:
        raise PreflightRefused(f"{who}: no 3-D GPS fix (fix type {t.gps_fix})")
    if t.battery_remaining is None:
        raise PreflightRefused(f"{who}: reports no battery charge")
    want = min(1.0, needed_s * (1.0 + opts.battery_reserve) / opts.endurance_s)
    if t.battery_remaining < want:
        raise PreflightRefused(f"{who}: battery {t.battery_remaining:.0%}, the flight needs {want:.0%} "
                               f"({needed_s:.0f} s and {opts.battery_reserve:.0%} reserve of {opts.endurance_s:.0f} s)")


def not_on_the_ground(link: VehicleLink) -> str | None:
    """Why a vehicle may not start a flight (armed, or its landed state says it is not on the ground), or None."""
    t = link.telemetry
    if t.armed:
        mode = t.mode.name if t.mode else "unknown mode"
        return f"vehicle {link.system_id} is armed ({mode}, {t.landed_state.name if t.landed_state else 'landed state unknown'})"
    if t.landed_state in (LandedState.IN_AIR, LandedState.TAKEOFF, LandedState.LANDING):
        return f"vehicle {link.system_id} is not on the ground ({t.landed_state.name})"
    return None


async def vehicles_ready(links: list[VehicleLink], opts: PreflightOptions) -> list[VehicleParams]:
    """Every vehicle ready (checks pass, home, EKF origin, local position), on the ground and disarmed (a flight
    never takes a vehicle another flight or a pilot has in the air), and its limits read."""
    await asyncio.gather(*(_ready(l, opts.ready_timeout_s) for l in links))
    busy = [why for why in map(not_on_the_ground, links) if why]
    if busy:
        raise PreflightRefused("; ".join(busy) + ": a flight starts only with every vehicle disarmed on the ground")
    try:  # the streams counted while the parameters are read (a shorter preflight)
        async with asyncio.TaskGroup() as tg:
            tg.create_task(streams_fast_enough(links))
            params = [tg.create_task(read_vehicle_params(l)) for l in links]
    except* GcsError as eg:
        raise eg.exceptions[0] from None
    return [p.result() for p in params]


async def streams_fast_enough(links: list[VehicleLink]) -> None:
    """Ask every vehicle for the messages a flight reads (gcs.vehicles.rates) and count what comes;
    PreflightRefused naming each vehicle and message that comes slower than a flight needs."""
    try:
        rates = await asyncio.gather(*(check_rates(l) for l in links))
    except TimeoutError:
        raise PreflightRefused("a vehicle's clock (time_boot_ms) did not run while its streams were counted") from None
    slow = []
    for link, rs in zip(links, rates):
        logger.info("vehicle %d streams (Hz of its time): %s", link.system_id,
                    ", ".join(f"{r.name} {r.measured_hz:.1f} (asked {r.asked_hz:g}: {r.answer})" for r in rs))
        slow += [f"vehicle {link.system_id} sends {r.name} at {r.measured_hz:.1f} Hz of its time (asked {r.asked_hz:g} "
                 f"Hz: {r.answer}; a flight needs {r.needed_hz:g})" for r in rs if not r.enough]
    if slow:
        raise PreflightRefused("; ".join(slow) + ": a slow radio link? (PX4: raise its MAV_<n>_RATE, or connect faster)")


def check_plan(plan: FormationPlan, links: list[VehicleLink], place: Placement, takeoff_m: float,
               opts: PreflightOptions, timed: bool = True) -> PlannedSpread:
    """Every home on the map and on its ground, within reach of its start; every crossing of the
    transfers and every trajectory sample inside the map and at least the planner's clearance above
    the ground (half a cell under its clearance in cells: cells are measured at their centres).
    Returns the transfers, from each home the take-off height up. ``timed``: the transfers of a flight that
    streams them on one clock (offboard), else a mission flight's (:func:`gcs.flight.spread.plan_transfers`)."""
    g, frame = plan.grid, place.frame
    tol = opts.ground_tolerance_m if opts.ground_tolerance_m is not None else g.cell_m
    clearance_m = (plan.params.min_clearance_cells - 0.5) * g.cell_m - 0.5
    ups = []
    for k, (link, tr) in enumerate(zip(links, plan.trajectories)):
        who, home = f"vehicle {link.system_id} ({plan.vehicle_names[k]})", link.telemetry.home
        home_enu = frame.from_geodetic([home.lat_deg, home.lon_deg, home.alt_amsl_m])
        start = tr.position_enu_m[0]
        gap = float(np.linalg.norm(start[:2] - home_enu[:2]))
        if gap > opts.max_distance_m:
            raise PreflightRefused(f"{who}: its start is {gap:.0f} m from its home (at most {opts.max_distance_m:g} m; "
                                   f"{place.how})")
        ground, inside = ground_amsl_m(g, frame, [home.lat_deg, home.lon_deg, home.alt_amsl_m])
        if not inside:
            raise PreflightRefused(f"{who}: its home is off the map ({place.how})")
        if abs(home.alt_amsl_m - float(ground)) > tol:
            raise PreflightRefused(f"{who}: its home at {home.alt_amsl_m:.1f} m AMSL is {home.alt_amsl_m - ground:+.1f} m "
                                   f"from the map's ground there ({ground:.1f} m; tolerance {tol:g} m): the terrain "
                                   f"does not match where it stands ({place.how}); fly over the ground the vehicles "
                                   f"stand on: --goal LAT,LON,AGL (flat ground at the leader's home, as PX4 SITL's), "
                                   f"with --dem FILE for an elevation model of the place, or stand them where the "
                                   f"map's ground is at their height")
        _check_over_ground(g, tr.position_enu_m, clearance_m, f"{who}: its trajectory")
        ups.append(home_enu + [0.0, 0.0, takeoff_m])
    # the transfers as they will be flown (gcs.flight.spread): their crossings over the map and the ground
    ups_a = np.array(ups)
    spread = plan_transfers(plan, ups_a, timed)
    for k, legs in enumerate(spread):
        for crossing in crossings(legs):
            if crossing.low:  # at its hover height, over ground no higher than its home's (low_ways_allowed)
                continue
            pts = segment_points(crossing.a, crossing.b, g.cell_m / 2)
            _check_over_ground(g, pts, clearance_m, f"vehicle {links[k].system_id} ({plan.vehicle_names[k]}): "
                                                    f"its transfer")
    sep = least_separation_above_ground(spread_trajectories(spread), ups_a[:, 2] - takeoff_m)
    safe_m = plan.params.safe_distance_cells * g.cell_m
    if sep < safe_m:  # the spread keeps them apart by construction: this would be our own fault
        raise PreflightRefused(f"the transfers bring two vehicles within {sep:.1f} m above {NEAR_GROUND_M:g} m "
                               f"(safe distance {safe_m:g} m)")
    return PlannedSpread(ups_a, spread, TransferLimits.within(plan.params.limits))


def _check_over_ground(g, pts_enu: np.ndarray, clearance_m: float, what: str) -> None:
    cells = g.enu_to_cell(pts_enu)
    inside = np.all((cells[:, :2] >= 0) & (cells[:, :2] < np.array(g.shape[:2])), axis=1)
    if not inside.all():
        p = pts_enu[int(np.argmin(inside))]
        raise PreflightRefused(f"{what} leaves the map at E {p[0]:.0f} m, N {p[1]:.0f} m of the grid")
    height = pts_enu[:, 2] - g.ground_top_m(np.clip(cells, 0, np.array(g.shape) - 1))
    worst = int(np.argmin(height))
    if height[worst] < clearance_m:
        p = pts_enu[worst]
        raise PreflightRefused(f"{what} passes {height[worst]:.1f} m above the ground at E {p[0]:.0f} m, N {p[1]:.0f} m "
                               f"of the grid (clearance {clearance_m:.1f} m)")
