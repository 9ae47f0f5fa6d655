"""Mission protocol client (mavlink.io/en/services/mission.html): missions, fences, rally points.

Upload, download and clear with the protocol's time-outs and retries, an upload verified by a
download, and missions built from geodetic waypoints.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Sequence
from enum import IntEnum

from gcs.vehicles.errors import LinkTimeout, MissionError, mission_result_name
from gcs.protocol.geo import GeoPoint, deg_to_e7, ground_distance_m
from gcs.protocol.mission_item import (MissionItem, first_position, item_from_message, item_message, item_refusal,
                                       refusal_text)
from gcs.vehicles.link import VehicleLink
from gcs.vehicles.params import read_param
from gcs.protocol.px4 import MAVLINK as M
from gcs.protocol.tasks import within

#: One step's wait, and how often a step is retried: 9 x 0.5 s stays inside PX4's 5 s transfer time-out
#: (a vehicle that hears nothing for 5 s drops the transfer), on a link that loses a third of its packets.
ITEM_TIMEOUT_S = 0.5
RETRIES = 9
#: Whole transfers tried when the vehicle is busy (an earlier transfer not closed) or dropped this one.
ATTEMPTS = 4


class MissionType(IntEnum):
    """MAV_MISSION_TYPE: which plan a transfer is about."""

    MISSION = M.MAV_MISSION_TYPE_MISSION
    FENCE = M.MAV_MISSION_TYPE_FENCE
    RALLY = M.MAV_MISSION_TYPE_RALLY


def build_item_message(link: VehicleLink, seq: int, item: MissionItem, mission_type: MissionType):
    """MISSION_ITEM_INT for ``item`` at ``seq`` (the first mission item marked current)."""
    return item_message((link.system_id, link.component_id), seq, item, int(mission_type),
                        current=seq == 0 and mission_type == MissionType.MISSION)


def waypoint_mission(points: Sequence[GeoPoint], *, takeoff_alt_rel_m: float | None = None, land: bool = True,
                     acceptance_radius_m: float = 2.0, speed_mps: float | None = None,
                     leg_speeds_mps: Sequence[float] | None = None) -> list[MissionItem]:
    """A mission through geodetic waypoints (altitudes AMSL): optional takeoff first, optional land at the last.

    Waypoints use frame GLOBAL (AMSL), so the plan's altitudes need no home. ``speed_mps`` sets one
    ground speed for the whole mission; ``leg_speeds_mps[k]`` (one per leg, ``len(points) - 1``)
    puts a DO_CHANGE_SPEED before waypoint ``k + 1``, as MAVSDK does for per-item speeds, so that
    each leg takes the time the plan gives it.
    """
    if leg_speeds_mps is not None and len(leg_speeds_mps) != max(0, len(points) - 1):
        raise MissionError(f"{len(points)} waypoints need {max(0, len(points) - 1)} leg speeds, got {len(leg_speeds_mps)}")
    if not points:
        raise MissionError("a mission needs at least one waypoint")
    items: list[MissionItem] = []
    first = points[0]
    if takeoff_alt_rel_m is not None:
        items.append(MissionItem(M.MAV_CMD_NAV_TAKEOFF, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, (0.0, 0.0, 0.0, math.nan),
                                 deg_to_e7(first.lat_deg), deg_to_e7(first.lon_deg), float(takeoff_alt_rel_m)))
    if speed_mps is not None:
        items.append(MissionItem(M.MAV_CMD_DO_CHANGE_SPEED, M.MAV_FRAME_MISSION, (1.0, float(speed_mps), -1.0, 0.0)))
    for k, p in enumerate(points):
        if leg_speeds_mps is not None and k > 0:
            items.append(MissionItem(M.MAV_CMD_DO_CHANGE_SPEED, M.MAV_FRAME_MISSION,
                                     (1.0, float(leg_speeds_mps[k - 1]), -1.0, 0.0)))
        items.append(MissionItem(M.MAV_CMD_NAV_WAYPOINT, M.MAV_FRAME_GLOBAL, (0.0, acceptance_radius_m, 0.0, math.nan),
                                 deg_to_e7(p.lat_deg), deg_to_e7(p.lon_deg), float(p.alt_amsl_m)))
    if land:
        last = points[-1]
        items.append(MissionItem(M.MAV_CMD_NAV_LAND, M.MAV_FRAME_GLOBAL, (0.0, 0.0, 0.0, math.nan),
                                 deg_to_e7(last.lat_deg), deg_to_e7(last.lon_deg), float(last.alt_amsl_m)))
    return items


def _is(mission_type: MissionType):
    return lambda m: getattr(m, "mission_type", 0) == int(mission_type)


async def upload(link: VehicleLink, items: Sequence[MissionItem], mission_type: MissionType = MissionType.MISSION,
                 timeout_s: float = ITEM_TIMEOUT_S, retries: int = RETRIES) -> None:
    """Upload ``items`` (replaces the vehicle's plan of that type); raises MissionError (with the MAV_MISSION_RESULT) if the vehicle refuses.

    The vehicle drives the transfer with MISSION_REQUEST_INT (or legacy MISSION_REQUEST); a silent
    vehicle gets the COUNT again; a request for an item not in the plan fails the upload.
    """
    kind = mission_type.name.lower()
    for i, it in enumerate(items):  # never send what a vehicle must refuse (or, worse, keep)
        why = item_refusal(it)
        if why is not None:
            raise MissionError(f"vehicle {link.system_id}: {kind} item {i}: {refusal_text(why)}: {it}", why)
    queue: asyncio.Queue = asyncio.Queue()
    wanted = {"MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"}
    is_type = _is(mission_type)
    stop = link.on_message(lambda m: queue.put_nowait(m) if m.get_type() in wanted and is_type(m) else None)
    count = M.MAVLink_mission_count_message(link.system_id, link.component_id, len(items), int(mission_type))
    try:
        link.send(count)
        tries, last_sent = 0, None
        while True:
            try:
                m = await within(queue.get(), timeout_s)
            except TimeoutError:
                tries += 1
                if tries > retries:
                    raise LinkTimeout(f"vehicle {link.system_id}: {kind} upload timed out "
                                      f"({tries} waits of {timeout_s:g} s)") from None
                # a lost COUNT is sent again; a lost request is re-requested by the vehicle; a lost final
                # ack is answered again when the last item is sent again (PX4 does so)
                link.send(count if last_sent is None else build_item_message(link, last_sent, items[last_sent],
                                                                              mission_type))
                continue
            if m.get_type() == "MISSION_ACK":
                if m.type != M.MAV_MISSION_ACCEPTED:
                    raise MissionError(f"vehicle {link.system_id}: {kind} upload refused: {mission_result_name(m.type)}",
                                       m.type)
                if len(items) == 0 or last_sent is not None:
                    return
                continue  # a stale ack of an earlier transfer
            if not 0 <= m.seq < len(items):
                raise MissionError(f"vehicle {link.system_id}: {kind} upload: vehicle asked for item {m.seq} of {len(items)}")
            last_sent, tries = m.seq, 0
            for _ in range(link.copies()):  # the vehicle keeps the first, ignores the second
                link.send(build_item_message(link, m.seq, items[m.seq], mission_type))
    finally:
        stop()


async def _request(link: VehicleLink, send, msg_type: str, predicate, timeout_s: float, retries: int, what: str):
    """Send (twice on a lossy link) and wait for the answer, again while none comes (:meth:`VehicleLink.ask`):
    the waits together last ``timeout_s * (retries + 1)`` at most, whatever the round trip, so a lossy
    link costs lost round trips, not lost time-outs."""
    budget = timeout_s * (retries + 1)
    msg, tries = await link.ask(lambda _: [send() for _ in range(link.copies())], msg_type, predicate, timeout_s,
                                budget)
    if msg is None:
        raise LinkTimeout(f"vehicle {link.system_id}: no {what} after {tries} tries in {budget:g} s")
    return msg


async def download(link: VehicleLink, mission_type: MissionType = MissionType.MISSION,
                   timeout_s: float = ITEM_TIMEOUT_S, retries: int = RETRIES) -> list[MissionItem]:
    """The vehicle's plan of ``mission_type`` (the whole download tried again, up to :data:`ATTEMPTS`
    times, when the vehicle drops it on a lossy link)."""
    for attempt in range(ATTEMPTS):
        try:
            return await _download_once(link, mission_type, timeout_s, retries)
        except LinkTimeout:
            if attempt == ATTEMPTS - 1:
                raise
    raise AssertionError("unreachable")


async def _download_once(link: VehicleLink, mission_type: MissionType, timeout_s: float,
                         retries: int) -> list[MissionItem]:
    kind = mission_type.name.lower()
    is_type = _is(mission_type)
    count_msg = await _request(
        link, lambda: link.send(M.MAVLink_mission_request_list_message(link.system_id, link.component_id,
                                                                        int(mission_type))),
        "MISSION_COUNT", is_type, timeout_s, retries, f"{kind} count")
    items: list[MissionItem] = []
    for seq in range(count_msg.count):
        msg = await _request(
            link, lambda s=seq: link.send(M.MAVLink_mission_request_int_message(link.system_id, link.component_id, s,
                                                                                  int(mission_type))),
            "MISSION_ITEM_INT", lambda m, s=seq: m.seq == s and is_type(m), timeout_s, retries, f"{kind} item {seq}")
        items.append(item_from_message(msg))
    _close_download(link, mission_type)
    return items


def _close_download(link: VehicleLink, mission_type: MissionType) -> None:
    """The ack that ends a download, sent twice: a lost one leaves the vehicle busy for 5 s."""
    ack = M.MAVLink_mission_ack_message(link.system_id, link.component_id, M.MAV_MISSION_ACCEPTED, int(mission_type))
    link.send(ack)
    link.send(ack)


async def clear(link: VehicleLink, mission_type: MissionType = MissionType.MISSION,
                timeout_s: float = ITEM_TIMEOUT_S, retries: int = RETRIES) -> None:
    """Remove the vehicle's plan of ``mission_type``."""
    kind = mission_type.name.lower()
    ack = await _request(
        link, lambda: link.send(M.MAVLink_mission_clear_all_message(link.system_id, link.component_id,
                                                                     int(mission_type))),
        "MISSION_ACK", _is(mission_type), timeout_s, retries, f"answer to the {kind} clear")
    if ack.type != M.MAV_MISSION_ACCEPTED:
        raise MissionError(f"vehicle {link.system_id}: {kind} clear refused: {mission_result_name(ack.type)}", ack.type)


async def check_first_waypoint(link: VehicleLink, items: Sequence[MissionItem], timeout_s: float = 5.0) -> None:
    """What PX4's feasibility check will say of ``items``, before they are sent: with the vehicle's
    MIS_DIST_1WP > 0, the first item with a position must lie within it of where the vehicle is, or
    PX4 stores the mission and refuses to start it. MissionError naming the vehicle and the distance."""
    first = first_position(items)
    limit = await read_param(link, "MIS_DIST_1WP")
    if first is None or limit is None or not limit > 0:
        return
    await link.wait_until(lambda t: t.position is not None, timeout_s, "a position")
    here = link.telemetry.position
    dist = ground_distance_m(here.lat_deg, here.lon_deg, first.x / 1e7, first.y / 1e7)
    if dist >= limit:
        raise MissionError(f"vehicle {link.system_id}: the first waypoint is {dist:.0f} m from the vehicle, beyond "
                           f"its MIS_DIST_1WP of {limit:g} m: PX4 would store the mission and refuse to start it")


async def upload_verified(link: VehicleLink, items: Sequence[MissionItem],
                          mission_type: MissionType = MissionType.MISSION) -> None:
    """Upload, download again and compare item by item as the vehicle keeps them (PX4 hands frames back in
    their ``_INT`` form: :meth:`MissionItem.kept_as`); MissionError naming the first difference.

    On a lossy link the whole upload is tried again (up to :data:`ATTEMPTS` times) when the vehicle is
    busy with a transfer whose end it never heard (the ack that closes it is sent first) or a step
    times out; a vehicle that refuses an item, or holds something else, is not asked twice.
    """
    kind = mission_type.name.lower()
    for attempt in range(ATTEMPTS):
        try:
            await upload(link, items, mission_type)
            back = await download(link, mission_type)
            break
        except (LinkTimeout, MissionError) as e:
            if attempt == ATTEMPTS - 1 or (isinstance(e, MissionError) and not e.retryable):
                raise
            _close_download(link, mission_type)  # a download of ours the vehicle still waits to end
            await asyncio.sleep(0.2 * (attempt + 1))
    if len(back) != len(items):
        raise MissionError(f"vehicle {link.system_id}: {kind} verify: uploaded {len(items)} items, vehicle holds {len(back)}")
    for i, (a, b) in enumerate(zip(items, back)):
        if not a.as_px4_returns(fence=mission_type is MissionType.FENCE).kept_as(b):
            raise MissionError(f"vehicle {link.system_id}: {kind} verify: item {i} differs: sent {a}, vehicle holds {b}")


async def upload_lists(link: VehicleLink, mission_items: Sequence[MissionItem], fence: Sequence[MissionItem] = (),
                       rally: Sequence[MissionItem] = ()) -> list[str]:
    """Upload a vehicle's three lists (as a ``.plan`` holds them), each verified by a download, after checking
    the first waypoint against MIS_DIST_1WP before anything is sent; a line per list."""
    await check_first_waypoint(link, mission_items)
    lines = []
    for kind, items in ((MissionType.MISSION, mission_items), (MissionType.FENCE, fence), (MissionType.RALLY, rally)):
        await upload_verified(link, items, kind)
        lines.append(f"vehicle {link.system_id}: {kind.name.lower()}: {len(items)} items uploaded and verified")
    return lines
