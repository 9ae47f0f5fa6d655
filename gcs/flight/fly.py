"""Fly a planned formation over MAVLink: take off, go to the start, stream the timed trajectories in
step (or fly them as missions), watch, land, and measure what was flown.

Safe by default: on a lost link, a vehicle leaving offboard, a separation below the safe distance, a
tracking error above the bound, or a cancel (Ctrl-C), every vehicle holds, then lands or returns,
and nothing is left armed when :func:`fly_formation` returns.
"""

from __future__ import annotations

import logging
import asyncio

from gcs.errors import GcsError
from gcs.flight.ending import safe_end
from gcs.flight.errors import FlightError
from gcs.flight.log import FlightLog
from gcs.flight.mission_flight import fly_missions
from gcs.flight.offboard_flight import fly_offboard
from gcs.flight.options import AbortAction, FlightOptions, FlyMode
from gcs.protocol.geo import EnuFrame, NedFrame
from gcs.vehicles import commands
from gcs.vehicles.link import VehicleLink
from gcs.flight.frames import trajectory_to_vehicle_ned
from planner.formation import FormationPlan

logger = logging.getLogger(__name__)

TAKEOFF_ALT_M = 10.0
CANCELLED = "cancelled (Ctrl-C)"


async def fly_formation(links: list[VehicleLink], plan: FormationPlan, grid_frame: EnuFrame,
                        opts: FlightOptions = FlightOptions(), progress=None, log: FlightLog | None = None) -> FlightLog:
    """Fly ``plan`` with ``links[k]`` flying the plan's vehicle ``k``; returns what was flown.

    Every vehicle must be on the ground, ready, with its own home. Ends with every vehicle landed
    and disarmed (or, after an abort, held then landed or returned). A cancel (Ctrl-C) does the
    same, then propagates; pass your own ``log`` to keep what was flown up to then.
    """
    if len(links) != len(plan.trajectories):
        raise FlightError(f"the plan has {len(plan.trajectories)} vehicles but {len(links)} are connected")
    say = progress or logger.info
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
            await fly_missions(links, frames, plan, grid_frame, opts, log, say)
        else:
            await fly_offboard(links, frames, trajs_ned, plan, grid_frame, opts, log, say)
        say("landing at the goal")
        await safe_end(links, AbortAction.LAND, log, opts.landing_timeout_s, hold_first=False)
    except (Exception, asyncio.CancelledError) as e:
        log.aborted = CANCELLED if isinstance(e, asyncio.CancelledError) else str(e)
        if not isinstance(e, (asyncio.CancelledError, GcsError)):  # a bug of ours: its traceback, then the safe end
            logger.exception("flight failed in our own code")
            log.aborted = f"internal error: {type(e).__name__}: {e}"
        say(f"ABORT: {log.aborted}: holding, then {opts.abort_action.value}")
        if flying:
            await asyncio.shield(safe_end(links, opts.abort_action, log, opts.landing_timeout_s, hold_first=True))
        if isinstance(e, asyncio.CancelledError):
            raise
    return log
