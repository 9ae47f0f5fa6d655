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

from gcs.flight.log import FlightLog
from gcs.flight.options import LOST_LINK_WAIT_S, AbortAction
from gcs.protocol.geo import NedFrame
from gcs.protocol.px4 import LandedState
from gcs.vehicles import commands
from gcs.vehicles.errors import VehicleError
from gcs.vehicles.link import VehicleLink

logger = logging.getLogger(__name__)

#: PX4's landing descent (MPC_Z_V_AUTO_DN above MPC_LAND_ALT1, MPC_LAND_SPEED below MPC_LAND_ALT2) and
#: COM_DISARM_LAND, as the defaults of px4-behaviour.md.
LAND_FAST_MPS, LAND_SLOW_MPS, LAND_ALT1_M, LAND_ALT2_M, DISARM_LAND_S = 1.5, 0.7, 10.0, 5.0, 2.0
RETURN_SPEED_MPS, RETURN_ALT_M = 5.0, 30.0


def landing_time_s(height_m: float, distance_m: float = 0.0, returning: bool = False) -> float:
    """How long PX4 takes to come down from ``height_m`` (and to fly ``distance_m`` home first when
    ``returning``), at its landing speeds, plus the disarm delay and a margin of a third."""
    h = max(0.0, height_m)
    t = max(0.0, h - LAND_ALT1_M) / LAND_FAST_MPS
    t += max(0.0, min(h, LAND_ALT1_M) - LAND_ALT2_M) * 2 / (LAND_FAST_MPS + LAND_SLOW_MPS)
    t += min(h, LAND_ALT2_M) / LAND_SLOW_MPS
    if returning:
        t += max(0.0, RETURN_ALT_M - h) / 2.5 + distance_m / RETURN_SPEED_MPS + (max(h, RETURN_ALT_M) - h) / LAND_FAST_MPS
    return 1.33 * (t + DISARM_LAND_S) + 10.0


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
                      log: FlightLog, lost_wait_s: float) -> None:
    """Hold (once, when asked), then land or return, until the vehicle is on the ground and disarmed.
    While it cannot be heard, the command goes on being sent with back-off for ``lost_wait_s``
    (simulated seconds) from when it was found lost; as soon as it is heard again, it is brought
    down as any other."""
    held = not hold_first
    commanded = False
    while True:
        t = link.telemetry
        if not link.connected:
            if not await _while_lost(link, action, time_scale, log, lost_wait_s):
                return  # not heard again: its own failsafe has it (end_state names it)
            commanded = False  # heard again: command it afresh, whatever it did meanwhile
            continue
        if not t.armed:
            return
        if t.landed_state is LandedState.ON_GROUND:
            await _disarm_on_ground(link, time_scale, log)
            return
        if not held:
            held = True
            await _try(link, commands.hold(link), "hold", log)
        if not commanded:
            commanded = await _try(link, _command(link, action), action.value, log)
        budget = _landing_budget_s(link, action) / time_scale + 10.0
        try:
            await link.wait_until(lambda t: t.landed_state is LandedState.ON_GROUND or not link.connected,
                                  budget, "on the ground")
        except VehicleError:
            log.events.append(f"vehicle {link.system_id}: not down after {budget:.0f} s: {end_state(link)}")
            return


def _command(link: VehicleLink, action: AbortAction):
    return commands.land(link) if action is AbortAction.LAND else commands.return_to_launch(link)


async def _try(link: VehicleLink, command, what: str, log: FlightLog) -> bool:
    try:
        await command
        return True
    except VehicleError as e:
        log.events.append(f"vehicle {link.system_id}: {what}: {e}")
        return False


def _landing_budget_s(link: VehicleLink, action: AbortAction) -> float:
    t = link.telemetry
    home_d = 0.0
    if t.home is not None and t.position is not None:
        n, e, _ = NedFrame(t.home).from_geodetic([t.position.lat_deg, t.position.lon_deg, t.position.alt_amsl_m])
        home_d = float((n * n + e * e) ** 0.5)
    return landing_time_s(t.alt_rel_m or 0.0, home_d, action is AbortAction.RETURN)


async def _while_lost(link: VehicleLink, action: AbortAction, time_scale: float, log: FlightLog,
                      lost_wait_s: float) -> bool:
    """Send the command with back-off (one try each, no ack awaited: the uplink may work while the
    downlink does not) until the vehicle is heard again (True) or ``lost_wait_s`` has passed (False)."""
    logger.warning("vehicle %d: link lost; sending %s with back-off for %.0f s", link.system_id, action.value,
                   lost_wait_s / time_scale)
    log.events.append(f"vehicle {link.system_id}: link lost while bringing it down")
    end = link.now() + lost_wait_s / time_scale
    pause = LOST_FIRST_S
    code, params = commands.LAND if action is AbortAction.LAND else commands.RETURN_TO_LAUNCH
    while link.now() < end:
        link.send(commands.build_command_long(link, code, params))
        try:
            await link.wait_until(lambda t: link.connected, min(pause, max(0.05, end - link.now())), "heard again")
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


async def safe_end(links: list[VehicleLink], action: AbortAction, log: FlightLog, hold_first: bool,
                   time_scale: float = 1.0, lost_wait_s: float = LOST_LINK_WAIT_S) -> None:
    """Bring every vehicle down (hold first when ``hold_first``), each waited for as long as its descent
    takes, one that cannot be heard commanded for ``lost_wait_s`` more; record how each ended in
    ``log.end_states`` and ``log.landed_disarmed``."""
    results = await asyncio.gather(*(_bring_down(l, action, hold_first, time_scale, log, lost_wait_s)
                                     for l in links), return_exceptions=True)
    for l, r in zip(links, results):
        if isinstance(r, Exception):
            logger.error("vehicle %d: bringing it down failed: %s", l.system_id, r, exc_info=r)
            log.events.append(f"vehicle {l.system_id}: {r}")
    log.end_states = [end_state(l) for l in links]
    log.landed_disarmed = [s == "landed and disarmed" for s in log.end_states]
    for l, s in zip(links, log.end_states):
        logger.info("vehicle %d: %s", l.system_id, s)
