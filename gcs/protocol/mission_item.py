"""One mission item as both ends keep it (the GCS's client and the simulator's mission server), and how
PX4 hands it back.

PX4 stores an uploaded item and, on download, sends it in the ``_INT`` form of its frame
(uploaded frame 0 GLOBAL comes back 5 GLOBAL_INT, 3 GLOBAL_RELATIVE_ALT comes back 6;
``gcs/protocol/px4_behaviour.md``, measured on SITL). Coordinates travel as integer degrees * 1e7
and parameters as float32, so a comparison of what was sent with what came back is one of the
frame's family, the integers and float32 values.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, replace

from gcs.protocol.px4 import MAVLINK as M

#: A frame and its ``_INT`` form (the form PX4 hands back on download).
INT_FRAME = {
    M.MAV_FRAME_GLOBAL: M.MAV_FRAME_GLOBAL_INT,
    M.MAV_FRAME_GLOBAL_RELATIVE_ALT: M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    M.MAV_FRAME_GLOBAL_TERRAIN_ALT: M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
}


def int_frame(frame: int) -> int:
    """The ``_INT`` form of ``frame`` (itself when it has none or is one already)."""
    return INT_FRAME.get(int(frame), int(frame))


def plain_frame(frame: int) -> int:
    """The frame without its ``_INT`` suffix, as QGroundControl writes it in a ``.plan`` (6 -> 3, 5 -> 0)."""
    for plain, integer in INT_FRAME.items():
        if int(frame) == integer:
            return plain
    return int(frame)


def _f32(v: float) -> float:
    return struct.unpack("<f", struct.pack("<f", float(v)))[0]


def _same_f32(a: float, b: float) -> bool:
    """Equal as float32 values (NaN equal to NaN): what survives a trip through a MAVLink float field."""
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return _f32(a) == _f32(b)


@dataclass(frozen=True)
class MissionItem:
    """One item as MISSION_ITEM_INT carries it.

    ``x``/``y``: latitude/longitude in integer degrees * 1e7 (or local metres * 1e4 in local frames,
    unused here); ``z``: metres in ``frame``'s altitude reference (GLOBAL = AMSL, GLOBAL_RELATIVE_ALT =
    above home); ``params``: param1-param4.
    """

    command: int
    frame: int = M.MAV_FRAME_GLOBAL_RELATIVE_ALT
    params: tuple[float, float, float, float] = (0.0, 0.0, 0.0, math.nan)
    x: int = 0
    y: int = 0
    z: float = 0.0
    autocontinue: bool = True

    def as_px4_returns(self, fence: bool = False) -> "MissionItem":
        """The item as PX4 hands it back on download: its frame in the ``_INT`` form, floats as float32. A
        ``fence`` item is kept as PX4's ``mission_fence_point_s`` (command, frame, position, and the vertex
        count or radius in param1): it comes back with autocontinue 0 and params 2-4 zero, whatever was sent
        (PX4's mavlink_mission.cpp; measured on SITL v1.17 alpha, 2026-12-17: gcs/protocol/px4_behaviour.md)."""
        params = tuple(_f32(p) for p in self.params)
        if fence:
            params = params[:1] + (0.0,) * (len(params) - 1)
        return replace(self, frame=int_frame(self.frame), params=params, z=_f32(self.z),
                       autocontinue=bool(self.autocontinue) and not fence)

    def kept_as(self, other: "MissionItem") -> bool:
        """True when ``other`` (what a vehicle holds) is this item as the vehicle keeps it: the same
        command, the same frame family (3 and 6 alike), the same integer coordinates and the same
        float32 altitude and parameters."""
        return (self.command == other.command and int_frame(self.frame) == int_frame(other.frame)
                and self.x == other.x and self.y == other.y and _same_f32(self.z, other.z)
                and bool(self.autocontinue) == bool(other.autocontinue)
                and all(_same_f32(a, b) for a, b in zip(self.params, other.params)))


#: Commands whose item carries a position (PX4's MissionBlock::item_contains_position).
POSITION_COMMANDS = frozenset((M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_LOITER_UNLIM, M.MAV_CMD_NAV_LOITER_TIME,
                               M.MAV_CMD_NAV_LAND, M.MAV_CMD_NAV_TAKEOFF, M.MAV_CMD_NAV_LOITER_TO_ALT,
                               M.MAV_CMD_NAV_VTOL_TAKEOFF, M.MAV_CMD_NAV_VTOL_LAND))


def first_position(items) -> "MissionItem | None":
    """The first item that carries a position (PX4's first waypoint), or None."""
    return next((it for it in items if it.command in POSITION_COMMANDS), None)


#: Frames whose x, y are latitude and longitude (degrees * 1e7) and z an altitude.
GLOBAL_FRAMES = frozenset((*INT_FRAME, *INT_FRAME.values()))
#: Farther than this from sea level no multicopter flies (metres, either way).
MAX_ALT_M = 100_000.0


def item_refusal(item: "MissionItem") -> int | None:
    """The MAV_MISSION_RESULT an item deserves (INVALID_PARAM1..4 for an infinite parameter,
    INVALID_PARAM5_X / PARAM6_Y for a latitude or longitude that is no place on Earth, INVALID_PARAM7
    for an altitude that is not finite or beyond 100 km), None when every field is in range. NaN
    parameters are allowed: MAVLink's "unused"."""
    for k, v in enumerate(item.params):
        if math.isinf(v):
            return M.MAV_MISSION_INVALID_PARAM1 + k
    if item.frame in GLOBAL_FRAMES:
        if not abs(item.x) <= 90 * 10**7:
            return M.MAV_MISSION_INVALID_PARAM5_X
        if not abs(item.y) <= 180 * 10**7:
            return M.MAV_MISSION_INVALID_PARAM6_Y
        if not (math.isfinite(item.z) and abs(item.z) <= MAX_ALT_M):
            return M.MAV_MISSION_INVALID_PARAM7
    return None


def refusal_text(result: int) -> str:
    """What :func:`item_refusal`'s answer says, in words."""
    if M.MAV_MISSION_INVALID_PARAM1 <= result <= M.MAV_MISSION_INVALID_PARAM4:
        return f"param{result - M.MAV_MISSION_INVALID_PARAM1 + 1} is infinite"
    return {M.MAV_MISSION_INVALID_PARAM5_X: "the latitude is no place on Earth",
            M.MAV_MISSION_INVALID_PARAM6_Y: "the longitude is no place on Earth",
            M.MAV_MISSION_INVALID_PARAM7: f"the altitude is not finite or beyond {MAX_ALT_M / 1000:g} km"}.get(
        result, f"MAV_MISSION_RESULT {result}")


def _e7(deg: float) -> int:
    """Degrees as MAVLink's integer degrees * 1e7; a value that is not finite becomes one out of range."""
    return int(round(deg * 1e7)) if math.isfinite(deg) and abs(deg) < 1e4 else 2**31 - 1


def item_from_message(msg) -> MissionItem:
    """A MissionItem from a MISSION_ITEM_INT, or from a legacy MISSION_ITEM (degrees as floats)."""
    if msg.get_type() == "MISSION_ITEM":
        x, y = _e7(msg.x), _e7(msg.y)
    else:
        x, y = int(msg.x), int(msg.y)
    return MissionItem(int(msg.command), int(msg.frame), (msg.param1, msg.param2, msg.param3, msg.param4),
                       x, y, float(msg.z), bool(msg.autocontinue))


def item_message(target: tuple[int, int], seq: int, item: MissionItem, mission_type: int, current: bool = False):
    """MISSION_ITEM_INT carrying ``item`` at ``seq`` to ``target`` (system id, component id)."""
    return M.MAVLink_mission_item_int_message(target[0], target[1], seq, item.frame, item.command, int(current),
                                              int(item.autocontinue), *item.params, item.x, item.y, item.z,
                                              int(mission_type))


def legacy_item_message(target: tuple[int, int], seq: int, item: MissionItem, mission_type: int,
                        current: bool = False):
    """MISSION_ITEM (float degrees) carrying ``item``: PX4 answers a legacy MISSION_REQUEST with frame 3."""
    return M.MAVLink_mission_item_message(target[0], target[1], seq, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, item.command,
                                          int(current), int(item.autocontinue), *item.params, item.x / 1e7,
                                          item.y / 1e7, item.z, int(mission_type))
