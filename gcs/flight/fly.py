"""Fly a planned formation over MAVLink: take off, go to the start, stream the timed trajectories in
step (or fly them as missions), watch, land, and measure what was flown.

Safe by default: on a lost link, a vehicle leaving offboard, a separation below the safe distance, a
tracking error above the bound, or a cancel (Ctrl-C), every vehicle holds, then lands or returns,
and nothing is left armed when :func:`fly_formation` returns.
"""

from __future__ import annotations

import logging
import asyncio
import time

import numpy as np

from gcs.errors import GcsError
from gcs.flight.ending import safe_end
from gcs.flight.errors import FlightAborted, FlightError
from gcs.flight.log import FlightLog
from gcs.flight.mission_flight import fly_missions, takeoff_by_mission
from gcs.flight.offboard_flight import fly_offboard
from gcs.flight.options import AbortAction, FlightOptions, FlyMode
from gcs.flight.spread import PlannedSpread
from gcs.flight.stop import FlightStop
from gcs.protocol.geo import EnuFrame, NedFrame
from gcs.protocol.px4 import LandedState
from gcs.vehicles import commands
from gcs.vehicles.link import VehicleLink
from gcs.vehicles.rates import ask_rates
from planner.formation import FormationPlan

logger = logging.getLogger(__name__)

#: Take-off height above home: below NEAR_GROUND_M, so vehicles standing close may rise together.
TAKEOFF_ALT_M = 10.0
CANCELLED = "cancelled (Ctrl-C)"


def cancelled(by: str | None) -> str:
    """The abort reason of a flight cancelled by a signal (None: Ctrl-C)."""
    return f"cancelled ({by})" if by else CANCELLED


def homes_z_m(links: list[VehicleLink], grid_frame: EnuFrame) -> np.ndarray:
    """``(n,)`` grid ENU height of each vehicle's home."""
    return np.array([grid_frame.from_geodetic([h.lat_deg, h.lon_deg, h.alt_amsl_m])[2]
                     for h in (l.telemetry.home for l in links)])


async def _arm_all(links: list[VehicleLink], opts: FlightOptions) -> None:
    """Arm every vehicle (offboard) or start each one's take-off mission (mission: PX4 arms itself, as
    QGroundControl's "start mission" from the ground); FlightAborted naming the first that refused."""
    if opts.mode is FlyMode.MISSION:
        results = await asyncio.gather(*(takeoff_by_mission(l, TAKEOFF_ALT_M) for l in links), return_exceptions=True)
    else:
        results = await asyncio.gather(*(commands.arm(l) for l in links), return_exceptions=True)
    _abort_on_first(links, results, "did not arm")
    if opts.mode is FlyMode.OFFBOARD:
        results = await asyncio.gather(*(commands.takeoff(l, TAKEOFF_ALT_M) for l in links), return_exceptions=True)
        _abort_on_first(links, results, "did not take off")


def _abort_on_first(links: list[VehicleLink], results: list, what: str) -> None:
    """FlightAborted naming the first vehicle whose answer was a refusal or silence; a bug of ours propagates."""
    for l, r in zip(links, results):
        if isinstance(r, BaseException):
            if not isinstance(r, GcsError):
                raise r
            raise FlightAborted(f"vehicle {l.system_id} {what}: {r}")


async def _climbed(links: list[VehicleLink], opts: FlightOptions) -> None:
    """Until every vehicle is near its take-off height; FlightAborted naming a vehicle that disarmed or
    came down instead (PX4: "Landing detected" right after "Takeoff detected") or did not climb in time."""
    budget = TAKEOFF_ALT_M / 1.0 / opts.time_scale + 20.0  # PX4's MPC_TKO_SPEED is 1.5 m/s
    end = time.monotonic() + budget
    airborne: set[int] = set()
    armed_again: set[int] = set()
    while True:
        for l in links:
            t = l.telemetry
            if t.landed_state in (LandedState.TAKEOFF, LandedState.IN_AIR):
                airborne.add(l.system_id)
            came_down = l.system_id in airborne and t.landed_state is LandedState.ON_GROUND
            if (opts.mode is FlyMode.OFFBOARD and not t.armed and l.system_id not in airborne | armed_again
                    and any("preflight disarming" in x for _, _, x in t.statustexts[-3:])):
                # PX4 disarms a vehicle left on the ground COM_DISARM_PRFLT (10 s of its time, 1 s of wall
                # time at 10x) after arming, if its take-off came too late: armed and sent up once more
                armed_again.add(l.system_id)
                logger.info("vehicle %d disarmed itself before its take-off: arming it again", l.system_id)
                try:
                    await commands.arm(l)
                    await commands.takeoff(l, TAKEOFF_ALT_M)
                except GcsError as e:
                    raise FlightAborted(f"vehicle {l.system_id} did not take off when armed again: {e}") from None
                continue
            if not t.armed or came_down:
                texts = "; ".join(x for _, _, x in t.statustexts[-3:])
                raise FlightAborted(f"vehicle {l.system_id} did not climb: it is "
                                    f"{'disarmed' if not t.armed else 'back on the ground'} ({texts})")
        if all(l.telemetry.alt_rel_m is not None and l.telemetry.alt_rel_m > TAKEOFF_ALT_M - 1.5 for l in links):
            return
        if time.monotonic() > end:
            low = min(links, key=lambda l: l.telemetry.alt_rel_m or 0.0)
            raise FlightAborted(f"vehicle {low.system_id} did not climb to {TAKEOFF_ALT_M:g} m in {budget:.0f} s "
                                f"(at {low.telemetry.alt_rel_m or 0.0:.1f} m)")
        await asyncio.sleep(0.1)


async def fly_formation(links: list[VehicleLink], plan: FormationPlan, grid_frame: EnuFrame,
                        opts: FlightOptions = FlightOptions(), progress=None, log: FlightLog | None = None,
                        events=(), inbox=None, on_tracks=None, pool=None, stop: FlightStop | None = None,
                        spread: PlannedSpread | None = None) -> FlightLog:
    """Fly ``plan`` with ``links[k]`` flying the plan's vehicle ``k``; returns what was flown.

    Every vehicle must be on the ground, ready, with its home and EKF origin known (the preflight's
    job). Ends with every vehicle landed and disarmed, or, where it cannot be heard, left to its own
    failsafe, which ``log.end_states`` says. An abort holds, then lands or returns; a cancel (Ctrl-C,
    SIGTERM) does the same, then propagates; pass your own ``log`` to keep what was flown up to then.
    ``events`` (:class:`gcs.flight.events.FlightEvent`), and those put in ``inbox`` (an
    :class:`gcs.flight.events.EventInbox`) while it flies, replan the formation in flight (offboard only);
    ``on_tracks`` is told the formation's tracks as they are flown, replans run in ``pool`` when given
    (see :func:`gcs.flight.offboard_flight.fly_offboard`). ``stop`` (:class:`gcs.flight.stop.FlightStop`) is
    how signals and abort requests stop it; nothing cancels its safe end (a cancel then waits for it).
    ``spread``: the preflight's spread-out (:func:`gcs.flight.run.prepare_flight`), flown offboard when the
    vehicles hover where it planned them.
    """
    if len(links) != len(plan.trajectories):
        raise FlightError(f"the plan has {len(plan.trajectories)} vehicles but {len(links)} are connected")
    if (events or inbox is not None) and opts.mode is FlyMode.MISSION:
        raise FlightError("events replan the formation in flight, which only offboard streaming can follow")
    say = progress or logger.info
    log = log if log is not None else FlightLog(plan.vehicle_names)
    stop = stop if stop is not None else FlightStop(say)
    if stop.flight_task is None:
        stop.flight_task = asyncio.current_task()
    cancel: asyncio.CancelledError | None = None
    try:
        await asyncio.gather(*(commands.wait_ready(l, 30.0) for l in links))
        await asyncio.gather(*(ask_rates(l) for l in links))  # what the flight reads, at the rates it reads it
        frames = [NedFrame(l.telemetry.local_origin) for l in links]  # each vehicle's own, built once
        log.homes_z_m = homes_z_m(links, grid_frame)
        say(f"arming and taking off to {TAKEOFF_ALT_M:g} m")
        await _arm_all(links, opts)
        await _climbed(links, opts)
        if opts.mode is FlyMode.MISSION:
            await fly_missions(links, frames, plan, grid_frame, opts, log, say)
        else:
            await fly_offboard(links, frames, plan, grid_frame, opts, log, say, events, inbox, on_tracks, pool, spread)
        say("landing at the goal")
        action, hold_first = AbortAction.LAND, False
    except (Exception, asyncio.CancelledError) as e:
        if isinstance(e, asyncio.CancelledError):
            cancel = e
            stop.cancelled_by = stop.cancelled_by or "Ctrl-C"  # a plain cancel (asyncio.run's) is a Ctrl-C
            log.cancelled_by = stop.cancelled_by
            log.aborted = cancelled(log.cancelled_by)
        else:
            log.aborted = str(e)
        if not isinstance(e, (asyncio.CancelledError, GcsError)):  # a bug of ours: its traceback, then the safe end
            logger.exception("flight failed in our own code")
            log.aborted = f"internal error: {type(e).__name__}: {e}"
        say(f"ABORT: {log.aborted}: holding, then {opts.abort_action.value}")
        action, hold_first = opts.abort_action, True
    # the safe end owns the vehicles until each is down: a cancel meanwhile waits for it (see gcs.flight.stop)
    try:
        await stop.run_safe_end(safe_end(links, action, log, hold_first=hold_first, time_scale=opts.time_scale,
                                         lost_wait_s=opts.lost_link_wait_s,
                                         land_below_charge=opts.battery_critical), links, action)
    finally:
        if stop.abandoned_by:
            log.events.append(f"the safe end was abandoned by {stop.abandoned_by}")
    if cancel is not None:
        raise cancel
    return log
