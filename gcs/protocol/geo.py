"""Geodesy: the planner's ENU grid <-> WGS84 (pyproj) <-> each vehicle's own local NED frame (PX4's formulas).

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

#: The WGS84 ellipsoid: semi-major axis and first eccentricity squared (from its flattening 1 / 298.257223563).
_WGS84_A_M = 6378137.0
_WGS84_E2 = (1.0 / 298.257223563) * (2.0 - 1.0 / 298.257223563)

#: PX4's CONSTANTS_RADIUS_OF_EARTH, the sphere of its local projection.
PX4_EARTH_RADIUS_M = 6371000.0


#: Altitudes a home or a grid corner may have: the Dead Sea's shore is at -430 m, the highest airfields
#: at 4400 m; beyond, a number is a typo or an attack.
MIN_ALT_AMSL_M, MAX_ALT_AMSL_M = -500.0, 9000.0


@dataclass(frozen=True)
class GeoPoint:
    """A geodetic position: latitude and longitude in degrees (WGS84), altitude AMSL in metres."""

    def is_on_earth(self) -> bool:
        """Whether it is a place a multicopter's home or grid may be (latitude, longitude and an altitude
        within ``MIN_ALT_AMSL_M..MAX_ALT_AMSL_M``)."""
        return (abs(self.lat_deg) <= 90 and abs(self.lon_deg) <= 180
                and MIN_ALT_AMSL_M <= self.alt_amsl_m <= MAX_ALT_AMSL_M)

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

    def east_north_of(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        """East and north (m) of one point on the ellipsoid, in plain floats (the simulator's ground under each
        vehicle, every tick: a few microseconds; within picometres of :meth:`from_geodetic`'s)."""
        x, y, z = geodetic_to_ecef(lat_deg, lon_deg, 0.0)
        x0, y0, z0 = self._ecef0.tolist()
        (r00, r01, r02), (r10, r11, r12) = self._rot[:2].tolist()
        dx, dy, dz = x - x0, y - y0, z - z0
        return r00 * dx + r01 * dy + r02 * dz, r10 * dx + r11 * dy + r12 * dz

    def to_geodetic(self, enu_m) -> np.ndarray:
        """ENU metres ``(..., 3)`` -> ``(..., 3)`` of (lat_deg, lon_deg, alt_amsl_m)."""
        enu = np.asarray(enu_m, dtype=float)
        ecef = enu @ self._rot + self._ecef0
        lon, lat, alt = _FROM_ECEF.transform(ecef[..., 0], ecef[..., 1], ecef[..., 2])
        return np.stack([np.asarray(lat), np.asarray(lon), np.asarray(alt)], axis=-1)

    def from_geodetic(self, lla) -> np.ndarray:
        """(lat_deg, lon_deg, alt_amsl_m) ``(..., 3)`` -> ENU metres ``(..., 3)``."""
        p = np.asarray(lla, dtype=float)
        if p.shape == (3,):  # one point: pyproj's formula in plain floats
            d = np.array(geodetic_to_ecef(float(p[0]), float(p[1]), float(p[2]))) - self._ecef0
            return d @ self._rot.T
        x, y, z = _TO_ECEF.transform(p[..., 1], p[..., 0], p[..., 2])
        d = np.stack([np.asarray(x), np.asarray(y), np.asarray(z)], axis=-1) - self._ecef0
        return d @ self._rot.T


def geodetic_to_ecef(lat_deg: float, lon_deg: float, h_m: float) -> tuple[float, float, float]:
    """One WGS84 point to ECEF metres in plain floats: the closed form PROJ evaluates for EPSG:4979 -> 4978
    (the same bits as ``_TO_ECEF``, at a fraction of a call's cost)."""
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    s, c = math.sin(lat), math.cos(lat)
    n = _WGS84_A_M / math.sqrt(1.0 - _WGS84_E2 * s * s)
    return (n + h_m) * c * math.cos(lon), (n + h_m) * c * math.sin(lon), (n * (1.0 - _WGS84_E2) + h_m) * s


@dataclass(frozen=True)
class NedFrame:
    """A vehicle's local NED frame as PX4 computes it, about reference point ``origin``: PX4's own
    MapProjection formulas (``src/lib/geo/geo.cpp``: azimuthal equidistant on its sphere), vectorised."""

    origin: GeoPoint
    _ref: tuple[float, float, float] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        lat, lon = math.radians(self.origin.lat_deg), math.radians(self.origin.lon_deg)
        object.__setattr__(self, "_ref", (lon, math.sin(lat), math.cos(lat)))

    def from_geodetic(self, lla) -> np.ndarray:
        """(lat_deg, lon_deg, alt_amsl_m) ``(..., 3)`` -> NED metres ``(..., 3)`` (MapProjection::project)."""
        p = np.asarray(lla, dtype=float)
        ref_lon, ref_sin, ref_cos = self._ref
        if p.shape == (3,):  # one point (a vehicle's, many times a second): the same formulas in scalars
            return np.array(_project(self._ref, *map(float, p)) + (self.origin.alt_amsl_m - float(p[2]),))
        lat, dlon = np.radians(p[..., 0]), np.radians(p[..., 1]) - ref_lon
        sin_lat, cos_lat, cos_d = np.sin(lat), np.cos(lat), np.cos(dlon)
        c = np.arccos(np.clip(ref_sin * sin_lat + ref_cos * cos_lat * cos_d, -1.0, 1.0))
        with np.errstate(invalid="ignore", divide="ignore"):
            k = np.where(c != 0, c / np.sin(c), 1.0)
        n = k * (ref_cos * sin_lat - ref_sin * cos_lat * cos_d) * PX4_EARTH_RADIUS_M
        e = k * cos_lat * np.sin(dlon) * PX4_EARTH_RADIUS_M
        return np.stack([n, e, self.origin.alt_amsl_m - p[..., 2]], axis=-1)

    def to_geodetic(self, ned_m) -> np.ndarray:
        """NED metres ``(..., 3)`` -> (lat_deg, lon_deg, alt_amsl_m) ``(..., 3)`` (MapProjection::reproject)."""
        p = np.asarray(ned_m, dtype=float)
        ref_lon, ref_sin, ref_cos = self._ref
        if p.shape == (3,):
            return np.array(_reproject(self._ref, float(p[0]), float(p[1])) + (self.origin.alt_amsl_m - float(p[2]),))
        x, y = p[..., 0] / PX4_EARTH_RADIUS_M, p[..., 1] / PX4_EARTH_RADIUS_M
        c = np.hypot(x, y)
        sin_c, cos_c = np.sin(c), np.cos(c)
        with np.errstate(invalid="ignore", divide="ignore"):
            lat = np.where(c != 0, np.arcsin(cos_c * ref_sin + np.where(c != 0, x * sin_c * ref_cos / c, 0.0)),
                           math.asin(ref_sin))
        lon = ref_lon + np.where(c != 0, np.arctan2(y * sin_c, c * ref_cos * cos_c - x * ref_sin * sin_c), 0.0)
        return np.stack([np.degrees(lat), np.degrees(lon), self.origin.alt_amsl_m - p[..., 2]], axis=-1)


def _project(ref, lat_deg: float, lon_deg: float, _alt=None) -> tuple[float, float]:
    ref_lon, ref_sin, ref_cos = ref
    lat, dlon = math.radians(lat_deg), math.radians(lon_deg) - ref_lon
    sin_lat, cos_lat, cos_d = math.sin(lat), math.cos(lat), math.cos(dlon)
    c = math.acos(max(-1.0, min(1.0, ref_sin * sin_lat + ref_cos * cos_lat * cos_d)))
    k = c / math.sin(c) if c != 0 else 1.0
    return (k * (ref_cos * sin_lat - ref_sin * cos_lat * cos_d) * PX4_EARTH_RADIUS_M,
            k * cos_lat * math.sin(dlon) * PX4_EARTH_RADIUS_M)


def _reproject(ref, n_m: float, e_m: float) -> tuple[float, float]:
    ref_lon, ref_sin, ref_cos = ref
    x, y = n_m / PX4_EARTH_RADIUS_M, e_m / PX4_EARTH_RADIUS_M
    c = math.hypot(x, y)
    if c == 0.0:  # the reference point itself (a NaN goes on to give NaN)
        return math.degrees(math.asin(ref_sin)), math.degrees(ref_lon)
    sin_c, cos_c = math.sin(c), math.cos(c)
    lat = math.asin(cos_c * ref_sin + x * sin_c * ref_cos / c)
    lon = ref_lon + math.atan2(y * sin_c, c * ref_cos * cos_c - x * ref_sin * sin_c)
    return math.degrees(lat), math.degrees(lon)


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
