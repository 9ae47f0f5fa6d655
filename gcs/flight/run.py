"""Before a flight: the vehicles of a plan heard on the sockets, ready, their limits read, the plan
placed where they stand, slowed to their limits where it must be, and every preflight check passed."""

from __future__ import annotations

import asyncio
import logging
import time
from dataclasses import replace

from gcs.flight.errors import PreflightRefused
from gcs.flight.fly import TAKEOFF_ALT_M
from gcs.flight.limits import formation_limits
from gcs.flight.options import FlightOptions, FlyMode
from gcs.flight.preflight import Placement, PreflightOptions, check_plan, check_vehicle, place_plan, vehicles_ready
from gcs.flight.spread import PlannedSpread
from gcs.protocol.geo import GeoPoint
from gcs.protocol.mission_item import MissionItem
from gcs.protocol.px4 import OffboardLossAction
from gcs.vehicles import mission
from gcs.vehicles.errors import LinkTimeout, MissionError
from gcs.vehicles.link import MavlinkSocket, VehicleLink
from planner.formation import FormationPlan
from planner.trajectory import fit_to_limits

logger = logging.getLogger(__name__)

HEAR_TIMEOUT_S = 30.0


async def hear_vehicles(socks: list[MavlinkSocket], n_vehicles: int, timeout_s: float = HEAR_TIMEOUT_S) -> list[VehicleLink]:
    """The links of the first ``n_vehicles`` system ids heard on the open sockets; LinkTimeout otherwise."""
    end = time.monotonic() + timeout_s
    while sum(len(s.vehicles) for s in socks) < n_vehicles:
        if time.monotonic() > end:
            raise LinkTimeout(f"heard {sum(len(s.vehicles) for s in socks)} of {n_vehicles} vehicles on "
                              f"{', '.join(str(s.spec) for s in socks)} within {timeout_s:g} s")
        await asyncio.sleep(0.1)
    links = sorted((v for s in socks for v in s.vehicles.values()), key=lambda v: v.system_id)[:n_vehicles]
    logger.info("%d vehicles connected: system ids %s", len(links), [l.system_id for l in links])
    return links


async def upload_fence(links: list[VehicleLink], fence: list[MissionItem]) -> None:
    """The same geofence to every vehicle (mission protocol, fence type), each verified by a download;
    PreflightRefused naming the vehicle that would not keep it."""
    async def one(link: VehicleLink) -> None:
        try:
            await mission.upload_verified(link, fence, mission.MissionType.FENCE)
        except (MissionError, LinkTimeout) as e:
            raise PreflightRefused(f"vehicle {link.system_id} did not take the geofence: {e}") from None

    try:
        async with asyncio.TaskGroup() as tg:
            for link in links:
                tg.create_task(one(link))
    except* PreflightRefused as eg:
        raise eg.exceptions[0] from None
    logger.info("geofence of %d items uploaded to and verified on vehicles %s", len(fence), [l.system_id for l in links])


async def prepare_flight(links: list[VehicleLink], plan: FormationPlan, origin: GeoPoint | None, anchor: int | None,
                         opts: FlightOptions, checks: PreflightOptions,
                         fence: list[MissionItem] = ()) -> tuple[FormationPlan, Placement, PlannedSpread]:
    """Preflight: every vehicle ready with its frames and limits; the plan placed and checked, its
    trajectories slowed (all alike) to the tightest of the vehicles' limits, its spread-out planned from
    the homes; the ``fence`` (when there is one) on every vehicle. PreflightRefused names the vehicle and
    the reason; nothing has been armed."""
    params = await vehicles_ready(links, checks)
    place = place_plan(plan, links, origin, anchor)
    logger.info("plan placed with %s: ENU frame origin %.6f, %.6f, %.1f m AMSL", place.how, place.origin.lat_deg,
                place.origin.lon_deg, place.origin.alt_amsl_m + 0.0)  # + 0.0: never "-0.0 m"
    limits = formation_limits(plan.params.limits, params)
    if limits != plan.params.limits:
        trajectories, slowdown = fit_to_limits(plan.trajectories, limits)
        if slowdown > 1.0 + 1e-6:
            logger.info("the vehicles' limits (%s) slow the formation %.2fx: %.0f s of flight, not %.0f s",
                        limits.describe(), slowdown, trajectories[0].duration_s, plan.trajectories[0].duration_s)
        # the plan's limits become the vehicles': a replan in flight keeps them too
        plan = replace(plan, trajectories=trajectories, slowdown=plan.slowdown * slowdown,
                       params=replace(plan.params, limits=limits))
    # a timed spread-out of many vehicles takes seconds to search: off the event loop, which keeps the links
    spread = await asyncio.to_thread(check_plan, plan, links, place, TAKEOFF_ALT_M, checks,
                                     opts.mode is FlyMode.OFFBOARD)
    for link in links:
        check_vehicle(link, spread.duration_s + plan.trajectories[0].duration_s, checks)
    if opts.mode is FlyMode.OFFBOARD:
        for p in params:
            if p.offboard_loss_action in (OffboardLossAction.TERMINATE, OffboardLossAction.DISARM):
                raise PreflightRefused(f"vehicle {p.system_id}: COM_OBL_RC_ACT = {p.offboard_loss_action} "
                                       f"({OffboardLossAction(p.offboard_loss_action).name.lower()}) would drop it "
                                       f"out of the sky on a gap in the setpoints: set 0-5 (5: hold)")
        loss = min(p.offboard_loss_s for p in params)
        needed = 5.0 * opts.time_scale / loss  # five setpoints within the vehicles' COM_OF_LOSS_T, in wall time
        if opts.rate_hz < needed:
            raise PreflightRefused(f"setpoints at {opts.rate_hz:g} Hz are too slow for COM_OF_LOSS_T = {loss:g} s at "
                                   f"{opts.time_scale:g}x (five within it): use --rate {needed:.0f} or more")
    if fence:
        await upload_fence(links, list(fence))
    return plan, place, spread
