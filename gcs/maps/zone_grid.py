"""Zones in a map's grid: each zone's cells (with a clearance), the grid with them as obstacles, the
zone a point lies in, the zones that close the way, and the zones as a PX4 geofence.

A column belongs to a zone when its cell touches the zone grown by the clearance (the test is on the
column's centre against the zone grown by the clearance plus half a cell's diagonal); vertically,
the cells from the floor minus the clearance to the ceiling plus the clearance. An inclusion zone
makes everything outside it (shrunk by the clearance), below its floor and above its ceiling an
obstacle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely
from scipy import ndimage
from shapely.geometry import Point, Polygon

from gcs.errors import GcsError
from gcs.maps.area import MapArea
from gcs.maps.zones import AltitudeRef, Zone, ZoneKind
from gcs.protocol.geo import deg_to_e7
from gcs.protocol.mission_item import MissionItem
from gcs.protocol.px4 import MAVLINK as M
from planner.grid import Grid


class ZoneError(GcsError):
    """A plan that a zone makes impossible: the start or goal inside one, or no way around."""


def outline_enu(area: MapArea, zone: Zone):
    """The zone's horizontal outline in the area's ENU metres, a shapely Polygon."""
    if zone.is_cylinder:
        e, n, _ = area.frame.from_geodetic([zone.centre[0], zone.centre[1], 0.0])
        return Point(e, n).buffer(zone.radius_m, quad_segs=32)
    enu = area.frame.from_geodetic(np.array([[lat, lon, 0.0] for lat, lon in zone.outline]))
    return Polygon(enu[:, :2])


def _columns(area: MapArea, zone: Zone, grow_m: float) -> np.ndarray:
    """Bool ``(nx, ny)``: columns whose centre lies within ``outline grown by grow_m`` (negative: shrunk)."""
    g = area.grid
    shape = outline_enu(area, zone).buffer(grow_m, quad_segs=32) if grow_m else outline_enu(area, zone)
    e = g.origin_enu_m[0] + (np.arange(g.shape[0]) + 0.5) * g.cell_m
    n = g.origin_enu_m[1] + (np.arange(g.shape[1]) + 0.5) * g.cell_m
    E, N = np.meshgrid(e, n, indexing="ij")
    if shape.is_empty:
        return np.zeros(E.shape, dtype=bool)
    return shapely.contains_xy(shape, E, N)


def _layers(area: MapArea, zone: Zone, clearance_m: float) -> tuple[np.ndarray, np.ndarray]:
    """(lowest, highest) ENU z of the zone over each column, ``(nx, ny)`` float, clearance included."""
    shape = area.grid.shape[:2]
    base = area.ground_amsl_m if zone.ref is AltitudeRef.AGL else np.zeros(shape)
    lo = np.full(shape, -np.inf) if zone.floor_m is None else base + zone.floor_m - area.lift_m - clearance_m
    hi = np.full(shape, np.inf) if zone.ceiling_m is None else base + zone.ceiling_m - area.lift_m + clearance_m
    return lo, hi


def zone_mask(area: MapArea, zone: Zone, clearance_m: float) -> np.ndarray:
    """Bool ``(nx, ny, nz)``: the cells the zone (with ``clearance_m``) makes obstacles."""
    g = area.grid
    half_diag = g.cell_m * math.sqrt(2) / 2
    z = g.origin_enu_m[2] + (np.arange(g.shape[2]) + 0.5) * g.cell_m
    if zone.kind is ZoneKind.EXCLUSION:
        cols = _columns(area, zone, clearance_m + half_diag)
        lo, hi = _layers(area, zone, clearance_m)
        return cols[:, :, None] & (z[None, None, :] >= lo[:, :, None]) & (z[None, None, :] <= hi[:, :, None])
    inside = _columns(area, zone, -(clearance_m + half_diag))
    lo, hi = _layers(area, zone, -clearance_m)
    return ~inside[:, :, None] | (z[None, None, :] < lo[:, :, None]) | (z[None, None, :] > hi[:, :, None])


@dataclass(frozen=True)
class ZonedGrid:
    """A map's grid with its zones as obstacles.

    Attributes:
        grid: terrain and zones.
        zones: the zones, in the order of ``masks``.
        masks: one bool ``(nx, ny, nz)`` per zone, its cells with the clearance.
        clearance_m: the clearance used.
    """

    grid: Grid
    zones: tuple[Zone, ...]
    masks: tuple[np.ndarray, ...]
    clearance_m: float

    def zone_at(self, ijk) -> Zone | None:
        """The first zone whose cells (clearance included) hold cell ``ijk``."""
        idx = tuple(int(v) for v in ijk)
        for z, m in zip(self.zones, self.masks):
            if m[idx]:
                return z
        return None


def zoned_grid(area: MapArea, zones: list[Zone], clearance_m: float) -> ZonedGrid:
    """The area's grid with every zone (grown by ``clearance_m``) an obstacle."""
    masks = tuple(zone_mask(area, z, clearance_m) for z in zones)
    extra = np.zeros(area.grid.shape, dtype=bool)
    for m in masks:
        extra |= m
    return ZonedGrid(area.grid.with_obstacles(extra) if zones else area.grid, tuple(zones), masks, clearance_m)


def _where(zone: Zone) -> str:
    return f"{zone.kind.value} zone {zone.name!r}"


def check_endpoints(zg: ZonedGrid, points: dict[str, tuple[int, int, int]]) -> None:
    """ZoneError when a named point (start, goal) lies in a zone or its clearance."""
    for what, ijk in points.items():
        z = zg.zone_at(ijk)
        if z is not None:
            inside = "outside" if z.kind is ZoneKind.INCLUSION else "inside"
            raise ZoneError(f"the {what} {tuple(int(v) for v in ijk)} is {inside} {_where(z)} "
                            f"(with the clearance of {zg.clearance_m:g} m)")


def _connected(free: np.ndarray, a, b) -> bool:
    labels, _ = ndimage.label(free)
    la, lb = labels[tuple(a)], labels[tuple(b)]
    return bool(la and la == lb)


def explain_blocked(zg: ZonedGrid, terrain: Grid, start, goal) -> str | None:
    """Why ``goal`` cannot be reached from ``start``: the zones that close the way, or None when the zones
    are not the reason (the terrain alone encloses it, or the way is open)."""
    if _connected(~zg.grid.occupied, start, goal):
        return None
    if not _connected(~terrain.occupied, start, goal):
        return None
    alone = [z for k, z in enumerate(zg.zones) if _connected(~_without(zg, terrain, k), start, goal)]
    if alone:
        return "closed by " + ", ".join(_where(z) for z in alone)
    return "closed by the zones together: " + ", ".join(_where(z) for z in zg.zones)


def _without(zg: ZonedGrid, terrain: Grid, skip: int) -> np.ndarray:
    occ = terrain.occupied.copy()
    for k, m in enumerate(zg.masks):
        if k != skip:
            occ |= m
    return occ


def fence_items(zones: list[Zone]) -> tuple[list[MissionItem], list[Zone]]:
    """(PX4 geofence items, zones left out): PX4's fence zones are full height, so a zone with a floor or
    ceiling stays in the plan only (uploaded, PX4 would act on the vehicles flying over it)."""
    items, left = [], []
    poly = {ZoneKind.INCLUSION: M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
            ZoneKind.EXCLUSION: M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION}
    circ = {ZoneKind.INCLUSION: M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, ZoneKind.EXCLUSION: M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION}
    for z in zones:
        if not z.full_height:
            left.append(z)
        elif z.is_cylinder:
            items.append(MissionItem(circ[z.kind], M.MAV_FRAME_GLOBAL, (z.radius_m, 0.0, 0.0, 0.0),
                                     deg_to_e7(z.centre[0]), deg_to_e7(z.centre[1]), 0.0))
        else:
            n = float(len(z.outline))
            items.extend(MissionItem(poly[z.kind], M.MAV_FRAME_GLOBAL, (n, 0.0, 0.0, 0.0), deg_to_e7(lat),
                                     deg_to_e7(lon), 0.0) for lat, lon in z.outline)
    return items, left
