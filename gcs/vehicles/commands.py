"""MAVLink commands to a vehicle: COMMAND_LONG / COMMAND_INT matched to COMMAND_ACK, with retries.

The command protocol (mavlink.io/en/services/command.html): resend after a time-out with
``confirmation`` counting the attempts; IN_PROGRESS means "wait longer"; any other result than
ACCEPTED ends the command with :class:`CommandRefused` naming the command and the answer.
"""

from __future__ import annotations

import asyncio
import math

from gcs.vehicles.errors import CommandRefused, LinkTimeout, VehicleError
from gcs.protocol.geo import GeoPoint, deg_to_e7
from gcs.vehicles.link import VehicleLink
from gcs.protocol.px4 import MAVLINK as M
from gcs.protocol.px4 import CommandResult, FlightMode, LandedState, SystemStatus
from gcs.protocol.tasks import within

ACK_TIMEOUT_S = 1.0
RETRIES = 5
IN_PROGRESS_TIMEOUT_S = 30.0
#: PX4 acks DO_SET_MODE twice; the second (commander's) answer or the heartbeat follows within this.
MODE_CONFIRM_S = 3.0


def command_name(command: int) -> str:
    """``MAV_CMD_COMPONENT_ARM_DISARM`` -> ``COMPONENT_ARM_DISARM`` (the number if unknown)."""
    entry = M.enums["MAV_CMD"].get(command)
    return entry.name.removeprefix("MAV_CMD_") if entry is not None else f"command {command}"


def build_command_long(link: VehicleLink, command: int, params, confirmation: int = 0):
    """COMMAND_LONG to the link's vehicle; ``params`` padded to seven with zeros."""
    p = [float(x) for x in params] + [0.0] * (7 - len(params))
    return M.MAVLink_command_long_message(link.system_id, link.component_id, command, confirmation, *p)


def build_command_int(link: VehicleLink, command: int, params, lat_deg: float, lon_deg: float, alt_m: float,
                      frame: int = M.MAV_FRAME_GLOBAL_INT):
    """COMMAND_INT to the link's vehicle with a geodetic position (PX4 takes only frame 5)."""
    p = [float(x) for x in params] + [0.0] * (4 - len(params))
    return M.MAVLink_command_int_message(link.system_id, link.component_id, frame, command, 0, 0, *p,
                                         deg_to_e7(lat_deg), deg_to_e7(lon_deg), float(alt_m))


def _recent_text(link: VehicleLink, since_s: float) -> str:
    texts = [t for ts, _, t in link.telemetry.statustexts if ts >= since_s]
    return "; ".join(texts[-2:])


async def send_command(link: VehicleLink, command: int, params=(), *, position: GeoPoint | None = None,
                       timeout_s: float = ACK_TIMEOUT_S, retries: int = RETRIES,
                       in_progress_timeout_s: float = IN_PROGRESS_TIMEOUT_S, label: str | None = None):
    """Send a command until its COMMAND_ACK arrives; returns the ACCEPTED ack.

    With ``position`` the command goes as COMMAND_INT in frame GLOBAL_INT (altitude AMSL).
    Raises CommandRefused for any other result, LinkTimeout when no ack came after the retries;
    both name the command (or ``label``).
    """
    name = label or command_name(command)
    sent_s = link.now()
    budget = timeout_s * (retries + 1)  # the tries together; each waits a few round trips of this link

    def send(attempt: int) -> None:
        if position is None:
            link.send(build_command_long(link, command, params, confirmation=min(attempt, 255)))
        else:
            link.send(build_command_int(link, command, params, position.lat_deg, position.lon_deg,
                                        position.alt_amsl_m))

    ack, tries = await link.ask(send, "COMMAND_ACK", lambda m: m.command == command, timeout_s, budget)
    if ack is None:
        raise LinkTimeout(f"vehicle {link.system_id}: no answer to {name} after {tries} tries in {budget:g} s")
    while ack.result == CommandResult.IN_PROGRESS:
        try:
            ack = await link.wait_for("COMMAND_ACK", lambda m: m.command == command, in_progress_timeout_s)
        except LinkTimeout:
            raise LinkTimeout(f"vehicle {link.system_id}: {name} still in progress after "
                              f"{in_progress_timeout_s:g} s") from None
    if ack.result != CommandResult.ACCEPTED:
        raise CommandRefused(link.system_id, command, name, ack.result, _recent_text(link, sent_s))
    return ack


async def _arm_disarm(link: VehicleLink, armed: bool, force: bool, timeout_s: float) -> None:
    await send_command(link, M.MAV_CMD_COMPONENT_ARM_DISARM, (1 if armed else 0, 21196 if force else 0))
    # done when a heartbeat says so (PX4 acks first), so the telemetry agrees with the vehicle
    await link.wait_until(lambda t: t.armed is armed, timeout_s, "armed" if armed else "disarmed")


async def arm(link: VehicleLink, force: bool = False, timeout_s: float = MODE_CONFIRM_S) -> None:
    """Arm, done when a heartbeat shows it armed (``force`` skips the pre-arm checks: PX4's magic 21196)."""
    await _arm_disarm(link, True, force, timeout_s)


async def disarm(link: VehicleLink, force: bool = False, timeout_s: float = MODE_CONFIRM_S) -> None:
    """Disarm, done when a heartbeat shows it disarmed (PX4 refuses in the air unless forced)."""
    await _arm_disarm(link, False, force, timeout_s)


#: The highest take-off the ground station asks for (m above home; PX4 takes any altitude it is given).
MAX_TAKEOFF_REL_M = 1000.0


async def takeoff(link: VehicleLink, alt_rel_m: float | None = None) -> None:
    """Take off to ``alt_rel_m`` above home (PX4's MIS_TAKEOFF_ALT if None); PX4 wants it AMSL."""
    alt_amsl = math.nan
    if alt_rel_m is not None:
        if not (math.isfinite(alt_rel_m) and 0.0 < alt_rel_m <= MAX_TAKEOFF_REL_M):
            raise VehicleError(f"vehicle {link.system_id}: take-off height {alt_rel_m} m above home: "
                               f"must be a number over 0 and at most {MAX_TAKEOFF_REL_M:g} m (nothing sent)")
        home = link.telemetry.home
        if home is None:
            await link.wait_until(lambda t: t.home is not None, 5.0, "reporting a home")
            home = link.telemetry.home
        alt_amsl = home.alt_amsl_m + alt_rel_m
    await send_command(link, M.MAV_CMD_NAV_TAKEOFF, (math.nan,) * 6 + (alt_amsl,))


#: (command, params) of landing where the vehicle is, and of returning home to land.
LAND = (M.MAV_CMD_NAV_LAND, (0, 0, 0, math.nan, math.nan, math.nan, math.nan))
RETURN_TO_LAUNCH = (M.MAV_CMD_NAV_RETURN_TO_LAUNCH, ())


async def land(link: VehicleLink) -> None:
    """Land where it is."""
    await send_command(link, *LAND)


async def return_to_launch(link: VehicleLink) -> None:
    """Return to home and land."""
    await send_command(link, *RETURN_TO_LAUNCH)


async def reposition(link: VehicleLink, target: GeoPoint) -> None:
    """Fly to ``target`` (altitude AMSL) and hold there (DO_REPOSITION as COMMAND_INT, as QGC does)."""
    await send_command(link, M.MAV_CMD_DO_REPOSITION, (-1, M.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE, 0, math.nan),
                       position=target)


async def set_mode(link: VehicleLink, mode: FlightMode, timeout_s: float = MODE_CONFIRM_S) -> None:
    """Switch to a PX4 mode and wait until the vehicle confirms it.

    PX4 acks DO_SET_MODE twice: ACCEPTED from its MAVLink module, then the commander's real answer
    (e.g. TEMPORARILY_REJECTED for offboard without a setpoint stream). Done when a heartbeat shows
    the new mode (so the telemetry agrees); a refusal raises CommandRefused, silence LinkTimeout.
    """
    main, sub = mode.value
    label = f"DO_SET_MODE {mode.name}"
    sent_s = link.now()
    # listen before sending: the heartbeat in the new mode, or a later ack that refuses
    outcome = link.expect(lambda m: (m.get_type() == "HEARTBEAT" and m.custom_mode == mode.custom_mode)
                          or (m.get_type() == "COMMAND_ACK" and m.command == M.MAV_CMD_DO_SET_MODE
                              and m.result not in (CommandResult.ACCEPTED, CommandResult.IN_PROGRESS)))
    try:
        await send_command(link, M.MAV_CMD_DO_SET_MODE, (M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, int(main), int(sub)),
                           label=label)
        try:
            msg = await within(outcome, timeout_s)
        except TimeoutError:
            raise LinkTimeout(f"vehicle {link.system_id}: {label} accepted but the vehicle did not switch "
                              f"within {timeout_s:g} s") from None
    finally:
        outcome.cancel()
    if msg.get_type() == "COMMAND_ACK":
        raise CommandRefused(link.system_id, M.MAV_CMD_DO_SET_MODE, label, msg.result, _recent_text(link, sent_s))


async def hold(link: VehicleLink) -> None:
    """Hold position (PX4's AUTO.LOITER)."""
    await set_mode(link, FlightMode.HOLD)


async def start_mission(link: VehicleLink) -> None:
    """MISSION_START (PX4 arms itself if it is on the ground with a valid mission)."""
    await send_command(link, M.MAV_CMD_MISSION_START, (0, 0))


async def request_message(link: VehicleLink, message_id: int, timeout_s: float = ACK_TIMEOUT_S) -> None:
    """MAV_CMD_REQUEST_MESSAGE: the vehicle sends the message once (then acks); CommandRefused if it will not."""
    await send_command(link, M.MAV_CMD_REQUEST_MESSAGE, (message_id,), timeout_s=timeout_s,
                       label=f"REQUEST_MESSAGE {message_id}")


async def request_frames(link: VehicleLink, timeout_s: float = 5.0) -> None:
    """Ask for GPS_GLOBAL_ORIGIN and HOME_POSITION until both are known (PX4 sends the origin only once,
    at boot, and home every 2 s); LinkTimeout naming what is missing."""
    end = link.now() + timeout_s
    wanted = (("GPS_GLOBAL_ORIGIN", M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN, lambda t: t.ekf_origin),
              ("HOME_POSITION", M.MAVLINK_MSG_ID_HOME_POSITION, lambda t: t.home))
    while True:
        missing = [(name, mid) for name, mid, known in wanted if known(link.telemetry) is None]
        if not missing:
            return
        if link.now() > end:
            raise LinkTimeout(f"vehicle {link.system_id}: no {' and no '.join(n for n, _ in missing)} "
                              f"within {timeout_s:g} s")
        for _, mid in missing:
            try:
                await request_message(link, mid)
            except LinkTimeout:
                pass
        await asyncio.sleep(0.1)


async def wait_ready(link: VehicleLink, timeout_s: float = 30.0) -> None:
    """Until the vehicle passes its pre-arm checks (HEARTBEAT standby or active) and reports its home, its
    EKF origin (asked for) and a local position: what PX4 needs before it arms and flies offboard."""
    await request_frames(link, min(timeout_s, 10.0))
    ready = (SystemStatus.STANDBY, SystemStatus.ACTIVE)
    await link.wait_until(lambda t: t.system_status in ready and t.local_ned_m is not None,
                          timeout_s, "ready to arm (pre-arm checks, local position)")


async def wait_in_air(link: VehicleLink, timeout_s: float = 30.0) -> None:
    """Until EXTENDED_SYS_STATE says in the air."""
    await link.wait_until(lambda t: t.landed_state is LandedState.IN_AIR, timeout_s, "in the air")


async def wait_landed_disarmed(link: VehicleLink, timeout_s: float = 60.0) -> None:
    """Until the vehicle is on the ground and disarmed."""
    await link.wait_until(lambda t: t.landed_state is LandedState.ON_GROUND and not t.armed
                          and t.heartbeat_t_s is not None, timeout_s, "landed and disarmed")
