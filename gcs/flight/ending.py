"""The safe end of a flight: hold, then land or return, and wait as long as the descent takes.

Never a forced disarm: a vehicle is disarmed by the ground station only when it reports itself on
the ground (PX4 disarms by itself 2 s after landing). A vehicle that cannot be heard is in its own
failsafe (PX4: COM_OBL_RC_ACT after COM_OF_LOSS_T without setpoints; with HOLD it hovers until its
battery says otherwise), so the ground station keeps sending it the command down, with back-off, and
brings it down as soon as it hears it again; one never heard again is named in the end states.
"""

from __future__ import annotations

import asyncio
import logging
import time

import numpy as np

from gcs.flight.log import FlightLog
from gcs.flight.options import LOST_LINK_WAIT_S, AbortAction
from gcs.protocol.px4 import FlightMode, LandedState
from gcs.vehicles import commands
from gcs.vehicles.clock import VehicleClock
from gcs.vehicles.errors import VehicleError
from gcs.vehicles.link import VehicleLink

logger = logging.getLogger(__name__)

#: PX4's COM_DISARM_LAND default: it disarms itself this long after landing.
DISARM_LAND_S = 2.0


def end_state(link: VehicleLink) -> str:
    """How a vehicle ended, in words."""
    t = link.telemetry
    mode = t.mode.name if t.mode else "unknown mode"
    if not link.connected:
        height = f" at {t.alt_rel_m:.0f} m" if t.alt_rel_m is not None and t.armed else ""
        return (f"link lost: left to its own failsafe (last seen {'ARMED' if t.armed else 'disarmed'} in {mode}"
                f"{height})")
    if t.landed_state is LandedState.ON_GROUND and not t.armed:
        return "landed and disarmed"
    if t.landed_state is LandedState.ON_GROUND:
        return "on the ground, still armed"
    return f"still in the air ({mode})"


#: Back-off between the commands sent to a vehicle that cannot be heard (seconds of wall time).
LOST_FIRST_S, LOST_MAX_S = 1.0, 8.0


async def _bring_down(link: VehicleLink, action: AbortAction, hold_first: bool, time_scale: float,
                      log: FlightLog, lost_wait_s: float, fleet_clock: VehicleClock) -> None:
    """Hold (once, when asked), then land or return, until the vehicle is on the ground and disarmed.
    While it cannot be heard, the command goes on being sent with back-off for ``lost_wait_s``
    (seconds of the vehicles' time, ``fleet_clock``'s) from when it was found lost; as soon as it is heard
    again, it is brought down as any other. One already landing or returning (LAND, RETURN) is left to it
    and waited for."""
    held = not hold_first
    commanded = False
    while True:
        t = link.telemetry
        if not link.connected:
            if not await _while_lost(link, action, time_scale, log, lost_wait_s, fleet_clock):
                return  # not heard again: its own failsafe has it (end_state names it)
            commanded = False  # heard again: command it afresh, whatever it did meanwhile
            continue
        if not t.armed:
            return
        if t.landed_state is LandedState.ON_GROUND:
            await _disarm_on_ground(link, time_scale, log)
            return
        if not commanded and t.mode in (FlightMode.LAND, FlightMode.RETURN):
            held = commanded = True  # already on its way down (a lost follower, its failsafe): a HOLD would stop it
        if not held:
            held = True
            await _try(link, commands.hold(link), "hold", log)
        if not commanded:
            commanded = await _try(link, _command(link, action), action.value, log)
        if not await _while_coming_down(link, action, time_scale):
            log.events.append(f"vehicle {link.system_id}: stopped coming down: {end_state(link)}")
            return


#: A vehicle that moves less than this (3-D) for STALL_S of its own time has stopped coming down.
PROGRESS_M, STALL_S = 0.5, 20.0


def _position_m(link: VehicleLink):
    ned = link.telemetry.local_ned_m
    return None if ned is None else np.asarray(ned, dtype=float)


async def _while_coming_down(link: VehicleLink, action: AbortAction, time_scale: float) -> bool:
    """Wait while the vehicle comes down (it descends, or flies home and climbs to return first): True once it
    is on the ground or unheard (the caller goes on), False when it has not moved PROGRESS_M for STALL_S of its
    time (PX4's slowest landing, MPC_LAND_SPEED 0.7 m/s, moves that in under a second; its time, so that a
    simulator slowed by a busy machine is waited for)."""
    stall_wall_s = STALL_S / time_scale + 2.0
    mark, marked_at = _position_m(link), time.monotonic()
    while True:
        try:
            await link.wait_until(lambda t: t.landed_state is LandedState.ON_GROUND or not link.connected,
                                  min(1.0, stall_wall_s), "on the ground")
            return True
        except VehicleError:
            pass
        here = _position_m(link)
        if here is not None and (mark is None or np.linalg.norm(here - mark) > PROGRESS_M):
            mark, marked_at = here, time.monotonic()
        elif time.monotonic() - marked_at > stall_wall_s:
            logger.warning("vehicle %d: has not moved %.1f m in %.0f s while it should %s", link.system_id, PROGRESS_M,
                           stall_wall_s, action.value)
            return False


def down_command(action: AbortAction) -> tuple[int, tuple]:
    """The MAVLink command (id, params) that brings a vehicle down by ``action``: LAND or RETURN_TO_LAUNCH."""
    return commands.LAND if action is AbortAction.LAND else commands.RETURN_TO_LAUNCH


def _command(link: VehicleLink, action: AbortAction):
    return commands.land(link) if action is AbortAction.LAND else commands.return_to_launch(link)


async def _try(link: VehicleLink, command, what: str, log: FlightLog) -> bool:
    try:
        await command
        return True
    except VehicleError as e:
        log.events.append(f"vehicle {link.system_id}: {what}: {e}")
        return False


#: A lost vehicle is waited for at most this many times ``lost_wait_s`` of wall time (at the nominal scale),
#: however slowly the other vehicles' clocks run: a bound for a simulator that has stopped altogether.
LOST_WAIT_MAX_SLOWDOWN = 10.0


async def _while_lost(link: VehicleLink, action: AbortAction, time_scale: float, log: FlightLog,
                      lost_wait_s: float, fleet_clock: VehicleClock) -> bool:
    """Send the command with back-off (one try each, no ack awaited: the uplink may work while the
    downlink does not) until the vehicle is heard again (True) or ``lost_wait_s`` of the vehicles' time has
    passed (False): the others' clocks (``fleet_clock``), the nominal scale when none is heard. A cut that
    lasts 120 s of the vehicles' time is waited out on a machine that runs them at 3x instead of 10x."""
    logger.warning("vehicle %d: link lost; sending %s with back-off for %.0f s of the vehicles' time",
                   link.system_id, action.value, lost_wait_s)
    log.events.append(f"vehicle {link.system_id}: link lost while bringing it down")
    end_v = fleet_clock.vehicle_elapsed_s() + lost_wait_s
    wall_end = link.now() + LOST_WAIT_MAX_SLOWDOWN * lost_wait_s / time_scale
    pause = LOST_FIRST_S
    code, params = down_command(action)
    while fleet_clock.vehicle_elapsed_s() < end_v and link.now() < wall_end:
        link.send(commands.build_command_long(link, code, params))
        left_s = max(0.05, (end_v - fleet_clock.vehicle_elapsed_s()) / time_scale)
        try:
            await link.wait_until(lambda t: link.connected, min(pause, left_s), "heard again")
        except VehicleError:
            pause = min(2 * pause, LOST_MAX_S)
            continue
        logger.info("vehicle %d: heard again (%s, %s)", link.system_id,
                    link.telemetry.mode.name if link.telemetry.mode else "unknown mode",
                    "armed" if link.telemetry.armed else "disarmed")
        log.events.append(f"vehicle {link.system_id}: heard again")
        return True
    return False


async def _disarm_on_ground(link: VehicleLink, time_scale: float, log: FlightLog) -> None:
    """A vehicle on the ground: PX4 disarms itself COM_DISARM_LAND after landing; if it has not, a normal
    (never forced) disarm; done when its heartbeat shows it disarmed."""
    try:
        await commands.wait_landed_disarmed(link, (DISARM_LAND_S + 2.0) / time_scale + 1.0)
        return
    except VehicleError:
        pass
    try:
        await commands.disarm(link)
        await commands.wait_landed_disarmed(link, 3.0)
    except VehicleError as e:
        log.events.append(f"vehicle {link.system_id}: could not disarm on the ground: {e}")


def critical_battery(link: VehicleLink, below: float) -> bool:
    """The vehicle reports a charge (0-1) below ``below``."""
    charge = link.telemetry.battery_remaining
    return charge is not None and charge < below


async def bring_down(link: VehicleLink, action: AbortAction, hold_first: bool, time_scale: float, log: FlightLog,
                     lost_wait_s: float = LOST_LINK_WAIT_S, land_below_charge: float = 0.0,
                     fleet: list[VehicleLink] | VehicleClock | None = None) -> None:
    """One vehicle down as :func:`safe_end` brings each (a lost follower while the others fly on); one
    whose battery is below ``land_below_charge`` lands at once, without holding, whatever ``action``.
    ``fleet``: the vehicles whose clock times a lost link's wait (their :class:`VehicleClock`, or the
    links to make one of; None: this vehicle alone)."""
    fleet_clock = fleet if isinstance(fleet, VehicleClock) else VehicleClock(fleet or [link], time_scale)
    if critical_battery(link, land_below_charge):
        action, hold_first = AbortAction.LAND, False
        log.events.append(f"vehicle {link.system_id}: battery at {link.telemetry.battery_remaining:.0%}: "
                          f"landing where it is")
    await _bring_down(link, action, hold_first, time_scale, log, lost_wait_s, fleet_clock)


async def safe_end(links: list[VehicleLink], action: AbortAction, log: FlightLog, hold_first: bool,
                   time_scale: float = 1.0, lost_wait_s: float = LOST_LINK_WAIT_S,
                   land_below_charge: float = 0.0) -> None:
    """Bring every vehicle down (hold first when ``hold_first``), each waited for as long as its descent
    takes, one that cannot be heard commanded for ``lost_wait_s`` more, one whose battery is below
    ``land_below_charge`` landed at once; record how each ended in ``log.end_states`` and
    ``log.landed_disarmed``."""
    fleet_clock = VehicleClock(links, time_scale)
    try:
        results = await asyncio.gather(*(bring_down(l, action, hold_first, time_scale, log, lost_wait_s,
                                                    land_below_charge, fleet_clock) for l in links),
                                       return_exceptions=True)
        for l, r in zip(links, results):
            if isinstance(r, Exception):
                logger.error("vehicle %d: bringing it down failed: %s", l.system_id, r, exc_info=r)
                log.events.append(f"vehicle {l.system_id}: {r}")
    finally:  # abandoned too (gcs.flight.stop): how each vehicle was when it was left
        log.end_states = [end_state(l) for l in links]
        log.landed_disarmed = [s == "landed and disarmed" for s in log.end_states]
        for l, s in zip(links, log.end_states):
            logger.info("vehicle %d: %s", l.system_id, s)
