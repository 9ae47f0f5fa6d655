"""PX4's geofence on a simulated vehicle: the fence items a GCS uploaded (mission type FENCE), the test of
a position against them, and what GF_ACTION makes of a breach.

As PX4's navigator (geofence.cpp): a polygon's inside is the PNPOLY test on latitude and longitude, a
circle's is the great-circle distance to its centre (``get_distance_to_next_waypoint``); a position is
outside the fence when it lies in an exclusion zone, or when there are inclusion zones and it lies in
none of them. GF_ACTION (geofence_params.c): 0 none, 1 warning, 2 hold, 3 return, 4 terminate, 5 land.
Not modelled: GF_PREDICT (PX4 may act a braking distance early), GF_MAX_HOR_DIST / GF_MAX_VER_DIST.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

from gcs.protocol.geo import ground_distance_m
from gcs.protocol.px4 import MAVLINK as M
from gcs.protocol.px4 import FlightMode
from sim.offboard_control import FailsafeCause

_POLYGON = {M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION: True, M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION: False}
_CIRCLE = {M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION: True, M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION: False}


class GeofenceAction(IntEnum):
    """GF_ACTION: what PX4 does on a breach."""

    NONE = 0
    WARNING = 1
    HOLD = 2
    RETURN = 3
    TERMINATE = 4
    LAND = 5


@dataclass(frozen=True)
class FenceZone:
    """One zone of a stored fence: ``vertices`` ((lat, lon), ...) of a polygon, or a circle's centre
    (one vertex) and ``radius_m``."""

    index: int
    inclusion: bool
    vertices: tuple[tuple[float, float], ...]
    radius_m: float = 0.0

    def contains(self, lat: float, lon: float) -> bool:
        """True when (lat, lon) lies in the zone (PX4's tests)."""
        if self.radius_m > 0:
            (clat, clon), = self.vertices
            return ground_distance_m(lat, lon, clat, clon) < self.radius_m
        inside, n = False, len(self.vertices)
        for i in range(n):
            lat_i, lon_i = self.vertices[i]
            lat_j, lon_j = self.vertices[i - 1]
            if (lon_i >= lon) != (lon_j >= lon) and lat <= (lat_j - lat_i) * (lon - lon_i) / (lon_j - lon_i) + lat_i:
                inside = not inside
        return inside


def fence_zones(items) -> list[FenceZone]:
    """The zones of a stored fence item list (a polygon is ``params[0]`` consecutive vertices)."""
    out, i = [], 0
    while i < len(items):
        it = items[i]
        if it.command in _POLYGON:
            n = max(int(it.params[0]), 1)
            verts = tuple((v.x / 1e7, v.y / 1e7) for v in items[i:i + n])
            if len(verts) >= 3:
                out.append(FenceZone(len(out), _POLYGON[it.command], verts))
            i += n
        elif it.command in _CIRCLE:
            out.append(FenceZone(len(out), _CIRCLE[it.command], ((it.x / 1e7, it.y / 1e7),), float(it.params[0])))
            i += 1
        else:
            i += 1
    return out


def breached(zones: list[FenceZone], lat: float, lon: float) -> FenceZone | None:
    """The zone a position breaches (the exclusion it is in, or the first inclusion when it is outside
    them all), None when it is inside the fence."""
    for z in zones:
        if not z.inclusion and z.contains(lat, lon):
            return z
    inclusions = [z for z in zones if z.inclusion]
    if inclusions and not any(z.contains(lat, lon) for z in inclusions):
        return inclusions[0]
    return None


class GeofenceGuard:
    """The geofence part of :class:`sim.autopilot.Autopilot` (which supplies ``fence``, ``fence_breach``,
    the position, parameters and modes)."""

    def geofence_logic(self) -> None:
        """GF_ACTION on entering a breach, once per breach (as PX4's navigator)."""
        if not self.fence or not self.armed or self.kin.on_ground:
            self.fence_breach = None
            return
        lat, lon, _ = self.frame.to_geodetic(self.position_ned)
        zone = breached(self.fence, float(lat), float(lon))
        new, self.fence_breach = zone is not None and self.fence_breach is None, zone
        if not new:
            return
        action = int(self.param("GF_ACTION"))
        if action == GeofenceAction.NONE:
            return
        kind = "inclusion" if zone.inclusion else "exclusion"
        self.say(f"Geofence breached: {kind} zone {zone.index}", M.MAV_SEVERITY_CRITICAL)
        if action == GeofenceAction.WARNING:
            return
        self.failsafe, self.failsafe_cause = True, FailsafeCause.GEOFENCE  # setpoints do not end it
        if action == GeofenceAction.TERMINATE:
            self.say("Flight termination active", M.MAV_SEVERITY_CRITICAL)
            self._disarm("geofence failsafe")
        else:
            mode = {GeofenceAction.HOLD: FlightMode.HOLD, GeofenceAction.RETURN: FlightMode.RETURN}
            self._set_mode(mode.get(GeofenceAction(action), FlightMode.LAND))
