"""Geodesy: the planner's ENU grid <-> WGS84 <-> each vehicle's own local NED frame (pyproj).

Altitudes are named: ``alt_amsl_m`` (above mean sea level, as PX4's GLOBAL_POSITION_INT.alt),
``alt_rel_m`` (above the vehicle's home), ``agl`` (above ground). One vertical datum throughout:
AMSL, as PX4 reports it. The ENU transforms below hand those AMSL altitudes to pyproj's WGS84
(EPSG:4979) as if they were ellipsoidal heights, and read them back the same way. Over the few
kilometres of a flight the geoid is parallel to the ellipsoid to centimetres, so every height
difference keeps its AMSL meaning; the only effect of the undulation N (about 48 m in Zurich) is a
horizontal scale error of N / R (8 mm per km), far below GPS. No geoid model is needed, and none ships.

* :class:`EnuFrame`: the exact local tangent plane at an origin (WGS84 ellipsoid, via ECEF).
* :class:`NedFrame`: a vehicle's local frame as PX4 computes it: azimuthal equidistant projection
  on a sphere of radius 6371000 m about the vehicle's reference point (PX4's MapProjection),
  z down from the reference altitude. Setpoints in this frame land where PX4 puts them.

All functions take and return numpy arrays with the last axis the coordinate, vectorised.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from pyproj import Transformer

_TO_ECEF = Transformer.from_crs("EPSG:4979", "EPSG:4978", always_xy=True)
_FROM_ECEF = Transformer.from_crs("EPSG:4978", "EPSG:4979", always_xy=True)

#: PX4's CONSTANTS_RADIUS_OF_EARTH, the sphere of its local projection.
PX4_EARTH_RADIUS_M = 6371000.0


@dataclass(frozen=True)
class GeoPoint:
    """A geodetic position: latitude and longitude in degrees (WGS84), altitude AMSL in metres."""

    lat_deg: float
    lon_deg: float
    alt_amsl_m: float


@dataclass(frozen=True)
class EnuFrame:
    """A local ENU frame (x east, y north, z up, metres) at ``origin``."""

    origin: GeoPoint
    _rot: np.ndarray = field(init=False, repr=False, compare=False)
    _ecef0: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        lat, lon = np.radians(self.origin.lat_deg), np.radians(self.origin.lon_deg)
        sl, cl, so, co = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
        rot = np.array([[-so, co, 0.0], [-sl * co, -sl * so, cl], [cl * co, cl * so, sl]])
        object.__setattr__(self, "_rot", rot)
        object.__setattr__(self, "_ecef0", np.array(_TO_ECEF.transform(self.origin.lon_deg, self.origin.lat_deg, self.origin.alt_amsl_m)))

    def to_geodetic(self, enu_m) -> np.ndarray:
        """ENU metres ``(..., 3)`` -> ``(..., 3)`` of (lat_deg, lon_deg, alt_amsl_m)."""
        enu = np.asarray(enu_m, dtype=float)
        ecef = enu @ self._rot + self._ecef0
        lon, lat, alt = _FROM_ECEF.transform(ecef[..., 0], ecef[..., 1], ecef[..., 2])
        return np.stack([np.asarray(lat), np.asarray(lon), np.asarray(alt)], axis=-1)

    def from_geodetic(self, lla) -> np.ndarray:
        """(lat_deg, lon_deg, alt_amsl_m) ``(..., 3)`` -> ENU metres ``(..., 3)``."""
        p = np.asarray(lla, dtype=float)
        x, y, z = _TO_ECEF.transform(p[..., 1], p[..., 0], p[..., 2])
        d = np.stack([np.asarray(x), np.asarray(y), np.asarray(z)], axis=-1) - self._ecef0
        return d @ self._rot.T


@dataclass(frozen=True)
class NedFrame:
    """A vehicle's local NED frame as PX4 computes it, about reference point ``origin``."""

    origin: GeoPoint
    _proj: Transformer = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        crs = (f"+proj=aeqd +lat_0={self.origin.lat_deg!r} +lon_0={self.origin.lon_deg!r} "
               f"+R={PX4_EARTH_RADIUS_M} +units=m +no_defs")
        object.__setattr__(self, "_proj", Transformer.from_crs("+proj=longlat +R=6371000 +no_defs", crs, always_xy=True))

    def from_geodetic(self, lla) -> np.ndarray:
        """(lat_deg, lon_deg, alt_amsl_m) ``(..., 3)`` -> NED metres ``(..., 3)``."""
        p = np.asarray(lla, dtype=float)
        e, n = self._proj.transform(p[..., 1], p[..., 0])
        return np.stack([np.asarray(n), np.asarray(e), self.origin.alt_amsl_m - p[..., 2]], axis=-1)

    def to_geodetic(self, ned_m) -> np.ndarray:
        """NED metres ``(..., 3)`` -> (lat_deg, lon_deg, alt_amsl_m) ``(..., 3)``."""
        p = np.asarray(ned_m, dtype=float)
        lon, lat = self._proj.transform(p[..., 1], p[..., 0], direction="INVERSE")
        return np.stack([np.asarray(lat), np.asarray(lon), self.origin.alt_amsl_m - p[..., 2]], axis=-1)


def deg_to_e7(deg: float) -> int:
    """Degrees as MAVLink's integer degrees * 1e7 (x, y of MISSION_ITEM_INT, COMMAND_INT, ...)."""
    return int(round(float(deg) * 1e7))


def enu_to_ned(grid_frame: EnuFrame, vehicle_frame: NedFrame, enu_m) -> np.ndarray:
    """Points in the planner's ENU frame ``(..., 3)`` -> the same points in a vehicle's NED frame."""
    return vehicle_frame.from_geodetic(grid_frame.to_geodetic(enu_m))


def ned_to_enu(grid_frame: EnuFrame, vehicle_frame: NedFrame, ned_m) -> np.ndarray:
    """Inverse of :func:`enu_to_ned`."""
    return grid_frame.from_geodetic(vehicle_frame.to_geodetic(ned_m))


def enu_velocity_to_ned(v_enu) -> np.ndarray:
    """A velocity ``(..., 3)`` ENU -> NED (over a few km the frames' axes agree to < 0.1 degree)."""
    v = np.asarray(v_enu, dtype=float)
    return np.stack([v[..., 1], v[..., 0], -v[..., 2]], axis=-1)


def ground_distance_m(lat1: float, lon1: float, lat2: float, lon2: float) -> float:
    """Great-circle distance on PX4's sphere (PX4's get_distance_to_next_waypoint), in metres."""
    p1, p2 = math.radians(lat1), math.radians(lat2)
    a = math.sin((p2 - p1) / 2) ** 2 + math.cos(p1) * math.cos(p2) * math.sin(math.radians(lon2 - lon1) / 2) ** 2
    return 2.0 * PX4_EARTH_RADIUS_M * math.atan2(math.sqrt(a), math.sqrt(max(0.0, 1.0 - a)))
