"""QGroundControl ``.plan`` files (JSON): mission, geofence and rally points <-> MissionItems.

The format is QGroundControl's (``fileType: Plan``, mission version 2, geoFence version 2, rallyPoints
version 2). Only simple items travel over MAVLink: complex items (surveys, corridor scans) are refused.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

from gcs.files.atomic import write_text
from gcs.files.errors import FileFormatError
from gcs.files.outline import check_outline
from gcs.protocol.geo import GeoPoint, deg_to_e7
from gcs.protocol.mission_item import (POSITION_COMMANDS, MissionItem, item_refusal, plain_frame,
                                       refusal_text)
from gcs.protocol.px4 import MAVLINK as M

#: Frames whose x, y are latitude and longitude.
_GLOBAL_FRAMES = {M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_TERRAIN_ALT,
                  M.MAV_FRAME_GLOBAL_INT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT}
_POLYGON = {M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION: True, M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION: False}
_CIRCLE = {M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION: True, M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION: False}


@dataclass(frozen=True)
class Plan:
    """A QGroundControl plan: the three item lists a vehicle stores, and the planned home."""

    mission: list[MissionItem] = field(default_factory=list)
    fence: list[MissionItem] = field(default_factory=list)
    rally: list[MissionItem] = field(default_factory=list)
    home: GeoPoint | None = None


def _num(v) -> float:
    if v is None:
        return math.nan
    if not isinstance(v, (int, float)) or isinstance(v, bool):
        raise ValueError(f"{v!r} is not a number")
    return float(v)


def _json_num(v: float):
    return None if math.isnan(v) else (int(v) if float(v).is_integer() and abs(v) < 2**31 else v)


def _int_field(d: dict, name: str, limit: int) -> int:
    v = d[name]
    if not isinstance(v, int) or isinstance(v, bool) or not 0 <= v < limit:
        raise ValueError(f"{name} {v!r} is not an integer from 0 to {limit - 1}")
    return v


def _item_from_simple(d: dict) -> MissionItem:
    if not isinstance(d, dict):
        raise ValueError(f"{d!r} is not an item object")
    if not isinstance(d["params"], list) or len(d["params"]) != 7:
        raise ValueError(f"an item needs a list of 7 params, this one has {d['params']!r}")
    params = [_num(p) for p in d["params"]]
    frame, command = _int_field(d, "frame", 256), _int_field(d, "command", 65536)
    if command in POSITION_COMMANDS and frame in _GLOBAL_FRAMES and not all(map(math.isfinite, params[4:6])):
        raise ValueError(f"command {command} needs a latitude and longitude, got {params[4]}, {params[5]}")
    if command in POSITION_COMMANDS and not math.isfinite(params[6]):  # NaN must never become a waypoint at 0 m
        raise ValueError("the altitude is not finite")
    p5, p6, z = (0.0 if math.isnan(v) else v for v in params[4:7])  # null: not used by the command
    if frame in _GLOBAL_FRAMES:
        if not (abs(p5) <= 90 and abs(p6) <= 180):
            raise ValueError(f"latitude {p5}, longitude {p6} is no place on Earth")
        x, y = deg_to_e7(p5), deg_to_e7(p6)
    else:
        if not (math.isfinite(p5) and math.isfinite(p6) and abs(p5) < 2**31 and abs(p6) < 2**31):
            raise ValueError(f"x {p5}, y {p6} do not fit MAVLink's 32-bit integers")
        x, y = int(p5), int(p6)
    item = MissionItem(command, frame, tuple(params[:4]), x, y, z, bool(d.get("autoContinue", True)))
    return _checked(item, f"params {d['params']}")


def _simple_from_item(item: MissionItem, jump_id: int) -> dict:
    if item.frame in _GLOBAL_FRAMES:
        p56 = [item.x / 1e7, item.y / 1e7]
    else:
        p56 = [item.x, item.y]
    return {"autoContinue": bool(item.autocontinue), "command": item.command, "doJumpId": jump_id,
            "frame": plain_frame(item.frame), "params": [_json_num(p) for p in item.params] + p56 + [_json_num(item.z)],
            "type": "SimpleItem"}


def _section(doc: dict, name: str) -> dict:
    v = doc.get(name)
    if v is None:
        return {}
    if not isinstance(v, dict):
        raise ValueError(f"{name} is a {type(v).__name__}, not an object")
    return v


def _list(section: dict, name: str) -> list:
    v = section.get(name, [])
    if not isinstance(v, list):
        raise ValueError(f"{name} is a {type(v).__name__}, not a list")
    return v


def _e7(deg) -> int:
    v = _num(deg)
    if not math.isfinite(v):
        raise ValueError(f"coordinate {deg!r} is not a number")
    return deg_to_e7(v) if abs(v) <= 1000 else 2**31 - 1  # out of range: refused by the check


def _checked(item: MissionItem, shown: str | None = None) -> MissionItem:
    """``item`` if a vehicle would keep it (:func:`item_refusal`), else ValueError with ``shown`` (what the
    file says; by default the item's position)."""
    why = item_refusal(item)
    if why is not None:
        shown = shown or f"latitude {item.x / 1e7:g}, longitude {item.y / 1e7:g}, altitude {item.z:g}"
        raise ValueError(f"{refusal_text(why)} ({shown})")
    return item


def parse_plan(text: str, source: str = "plan") -> Plan:
    """A Plan from the text of a ``.plan`` file; FileFormatError with the reason for anything it cannot use."""
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as e:
        raise FileFormatError(f"{source}: not JSON ({e.msg} at line {e.lineno})") from None
    except RecursionError:
        raise FileFormatError(f"{source}: not a QGroundControl plan (JSON nested too deeply)") from None
    if not isinstance(doc, dict) or doc.get("fileType") != "Plan":
        raise FileFormatError(f"{source}: not a QGroundControl plan (fileType is not 'Plan')")
    where = "the plan"
    try:
        mission, home = [], None
        m = _section(doc, "mission")
        for i, d in enumerate(_list(m, "items")):
            where = f"mission item {i}"
            if not isinstance(d, dict) or d.get("type") != "SimpleItem":
                kind = repr(d.get("type")) if isinstance(d, dict) else f"{d!r}, not an item object"
                raise ValueError(f"is {kind}: only simple items can be flown "
                                 "(convert surveys to waypoints in QGroundControl first)")
            mission.append(_item_from_simple(d))
        where = "mission plannedHomePosition"
        if m.get("plannedHomePosition"):
            lat, lon, alt = (_num(v) for v in m["plannedHomePosition"])
            home = GeoPoint(lat, lon, alt)
        fence = []
        g = _section(doc, "geoFence")
        for k, poly in enumerate(_list(g, "polygons")):
            where = f"geoFence polygon {k}"
            verts = poly["polygon"]
            if len(verts) < 3:
                raise ValueError(f"a fence polygon needs 3 vertices, this one has {len(verts)}")
            cmd = (M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION if poly.get("inclusion", True)
                   else M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION)
            for lat, lon in verts:
                fence.append(_checked(MissionItem(cmd, M.MAV_FRAME_GLOBAL, (float(len(verts)), 0.0, 0.0, 0.0),
                                                  _e7(lat), _e7(lon), 0.0)))
            check_outline(tuple((float(lat), float(lon)) for lat, lon in verts))  # PX4 would take a crossing one
        for k, c in enumerate(_list(g, "circles")):
            where = f"geoFence circle {k}"
            circle = c["circle"]
            cmd = M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION if c.get("inclusion", True) else M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION
            lat, lon = circle["center"]
            radius = _num(circle["radius"])
            if not (math.isfinite(radius) and radius > 0):
                raise ValueError(f"radius {radius} is not a positive number of metres")
            fence.append(_checked(MissionItem(cmd, M.MAV_FRAME_GLOBAL, (radius, 0.0, 0.0, 0.0), _e7(lat), _e7(lon), 0.0)))
        rally = []
        for k, point in enumerate(_list(_section(doc, "rallyPoints"), "points")):
            where = f"rally point {k}"
            if not isinstance(point, list) or len(point) != 3:
                raise ValueError(f"{point!r} is not [latitude, longitude, altitude]")
            lat, lon, alt = point
            rally.append(_checked(MissionItem(M.MAV_CMD_NAV_RALLY_POINT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                                              (0.0, 0.0, 0.0, 0.0), _e7(lat), _e7(lon), _num(alt))))
    except (KeyError, TypeError, ValueError, OverflowError) as e:
        what = f"missing {e}" if isinstance(e, KeyError) else str(e)
        raise FileFormatError(f"{source}: {where}: {what}") from None
    return Plan(mission, fence, rally, home)


def load_plan(path: Path) -> Plan:
    """Read a ``.plan`` file."""
    from gcs.files.input_file import read_text_file

    return parse_plan(read_text_file(path, "plan"), str(path))


def plan_to_json(plan: Plan) -> dict:
    """The ``.plan`` document of a Plan."""
    polygons, circles, i = [], [], 0
    fence = plan.fence
    while i < len(fence):
        it = fence[i]
        if it.command in _POLYGON:
            n = max(int(it.params[0]), 1)
            verts = fence[i:i + n]
            polygons.append({"inclusion": _POLYGON[it.command], "polygon": [[v.x / 1e7, v.y / 1e7] for v in verts],
                             "version": 1})
            i += n
        elif it.command in _CIRCLE:
            circles.append({"circle": {"center": [it.x / 1e7, it.y / 1e7], "radius": it.params[0]},
                            "inclusion": _CIRCLE[it.command], "version": 1})
            i += 1
        else:
            raise FileFormatError(f"fence item {i} has command {it.command}, which is not a fence vertex or circle")
    home = plan.home
    return {
        "fileType": "Plan", "groundStation": "fm2gcs", "version": 1,
        "mission": {"cruiseSpeed": 15, "firmwareType": M.MAV_AUTOPILOT_PX4, "globalPlanAltitudeMode": 1,
                    "hoverSpeed": 5, "vehicleType": M.MAV_TYPE_QUADROTOR, "version": 2,
                    "items": [_simple_from_item(it, k + 1) for k, it in enumerate(plan.mission)],
                    "plannedHomePosition": [home.lat_deg, home.lon_deg, home.alt_amsl_m] if home else None},
        "geoFence": {"circles": circles, "polygons": polygons, "version": 2},
        "rallyPoints": {"points": [[r.x / 1e7, r.y / 1e7, r.z] for r in plan.rally], "version": 2},
    }


def save_plan(plan: Plan, path: Path) -> Path:
    """Write a ``.plan`` file."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    write_text(p, json.dumps(plan_to_json(plan), indent=4))
    return p
