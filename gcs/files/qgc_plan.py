"""QGroundControl ``.plan`` files (JSON): mission, geofence and rally points <-> MissionItems.

The format is QGroundControl's (``fileType: Plan``, mission version 2, geoFence version 2, rallyPoints
version 2). Only simple items travel over MAVLink: complex items (surveys, corridor scans) are refused.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

from gcs.files.errors import FileFormatError
from gcs.protocol.geo import GeoPoint, deg_to_e7
from gcs.protocol.mission_item import MissionItem, plain_frame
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


def _item_from_simple(d: dict) -> MissionItem:
    params = [_num(p) for p in d["params"]]
    if len(params) != 7:
        raise ValueError(f"an item needs 7 params, this one has {len(params)}")
    frame, command = int(d["frame"]), int(d["command"])
    p5, p6, z = (0.0 if math.isnan(v) else v for v in params[4:7])  # null: not used by the command
    x, y = (deg_to_e7(p5), deg_to_e7(p6)) if frame in _GLOBAL_FRAMES else (int(p5), int(p6))
    return MissionItem(command, frame, tuple(params[:4]), x, y, z, bool(d.get("autoContinue", True)))


def _simple_from_item(item: MissionItem, jump_id: int) -> dict:
    if item.frame in _GLOBAL_FRAMES:
        p56 = [item.x / 1e7, item.y / 1e7]
    else:
        p56 = [item.x, item.y]
    return {"autoContinue": bool(item.autocontinue), "command": item.command, "doJumpId": jump_id,
            "frame": plain_frame(item.frame), "params": [_json_num(p) for p in item.params] + p56 + [_json_num(item.z)],
            "type": "SimpleItem"}


def parse_plan(text: str, source: str = "plan") -> Plan:
    """A Plan from the text of a ``.plan`` file; FileFormatError with the reason for anything it cannot use."""
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as e:
        raise FileFormatError(f"{source}: not JSON ({e.msg} at line {e.lineno})") from None
    if not isinstance(doc, dict) or doc.get("fileType") != "Plan":
        raise FileFormatError(f"{source}: not a QGroundControl plan (fileType is not 'Plan')")
    try:
        mission, home = [], None
        m = doc.get("mission") or {}
        for i, d in enumerate(m.get("items", [])):
            if d.get("type") != "SimpleItem":
                raise ValueError(f"mission item {i} is a {d.get('type')!r}: only simple items can be flown "
                                 "(convert surveys to waypoints in QGroundControl first)")
            mission.append(_item_from_simple(d))
        if m.get("plannedHomePosition"):
            lat, lon, alt = (_num(v) for v in m["plannedHomePosition"])
            home = GeoPoint(lat, lon, alt)
        fence = []
        g = doc.get("geoFence") or {}
        for poly in g.get("polygons", []):
            verts = poly["polygon"]
            if len(verts) < 3:
                raise ValueError(f"a fence polygon needs 3 vertices, this one has {len(verts)}")
            cmd = (M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION if poly.get("inclusion", True)
                   else M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION)
            for lat, lon in verts:
                fence.append(MissionItem(cmd, M.MAV_FRAME_GLOBAL, (float(len(verts)), 0.0, 0.0, 0.0),
                                         deg_to_e7(_num(lat)), deg_to_e7(_num(lon)), 0.0))
        for c in g.get("circles", []):
            circle = c["circle"]
            cmd = M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION if c.get("inclusion", True) else M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION
            lat, lon = circle["center"]
            fence.append(MissionItem(cmd, M.MAV_FRAME_GLOBAL, (_num(circle["radius"]), 0.0, 0.0, 0.0),
                                     deg_to_e7(_num(lat)), deg_to_e7(_num(lon)), 0.0))
        rally = []
        for lat, lon, alt in (doc.get("rallyPoints") or {}).get("points", []):
            rally.append(MissionItem(M.MAV_CMD_NAV_RALLY_POINT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, (0.0, 0.0, 0.0, 0.0),
                                     deg_to_e7(_num(lat)), deg_to_e7(_num(lon)), _num(alt)))
    except (KeyError, TypeError, ValueError) as e:
        what = f"missing {e}" if isinstance(e, KeyError) else str(e)
        raise FileFormatError(f"{source}: bad plan: {what}") from None
    return Plan(mission, fence, rally, home)


def load_plan(path: Path) -> Plan:
    """Read a ``.plan`` file."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as e:
        raise FileFormatError(f"cannot read {p}: {e.strerror}") from None
    return parse_plan(text, str(p))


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
    p.write_text(json.dumps(plan_to_json(plan), indent=4))
    return p
