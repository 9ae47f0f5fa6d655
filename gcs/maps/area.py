"""A planning grid placed on the Earth: a DEM resampled into the planner's local ENU grid around a centre.

The ENU frame's origin is the area's centre at 0 m AMSL, so ENU ``z`` is the altitude AMSL up to the
Earth's curvature, which each column corrects (:attr:`MapArea.lift_m`: the tangent plane rises
``d^2 / 2R`` above the ground's datum, 0.3 m at 2 km from the centre). The grid's corner cell sits at
``origin_enu_m = (-width/2, -height/2, floor)`` in that frame; the floor is at least one cell below the
lowest ground, and the vertical extent holds the highest ground plus the headroom asked for.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gcs.errors import GcsError
from gcs.maps.dem import Dem
from gcs.protocol.geo import EnuFrame, GeoPoint
from planner.grid import MAX_CELLS, Grid, grid_from_heightmap

#: Most columns a DEM grid may have (a 10 km x 10 km area at 5 m): beyond it a plan would not fit memory.
MAX_COLUMNS = 4_000_000


@dataclass(frozen=True)
class AreaSpec:
    """Which area to grid: a centre and a size, or the box of some points plus a margin.

    Attributes:
        cell_m: cell edge in metres.
        headroom_m: height above the highest ground the grid must hold.
        centre: (lat_deg, lon_deg) of the area's centre, or None for the box of ``points``.
        size_m: (east-west, north-south) extent in metres (about the middle of ``points`` when there is no
            ``centre``), or None for the box of ``points``.
        points: (lat_deg, lon_deg) pairs the area must hold (start, goal, vehicles).
        margin_m: added around the box of ``points`` on every side.
    """

    cell_m: float
    headroom_m: float
    centre: tuple[float, float] | None = None
    size_m: tuple[float, float] | None = None
    points: tuple[tuple[float, float], ...] = ()
    margin_m: float = 300.0


@dataclass(frozen=True)
class MapArea:
    """A grid over real ground and where it lies.

    Attributes:
        grid: the occupancy grid, terrain only (zones are added by :mod:`gcs.maps.zones`).
        frame: the ENU frame (origin: the centre at 0 m AMSL).
        ground_amsl_m: float array ``(nx, ny)``, the DEM's ground at each column centre (AMSL m).
        lift_m: float array ``(nx, ny)``, ENU z of 0 m AMSL at each column centre (the curvature).
        source: the DEM file; ``datum``: what its heights are measured from.
    """

    grid: Grid
    frame: EnuFrame
    ground_amsl_m: np.ndarray
    lift_m: np.ndarray
    source: str
    datum: str

    @property
    def origin(self) -> GeoPoint:
        """The ENU frame's origin."""
        return self.frame.origin

    def column_of(self, lat_deg: float, lon_deg: float) -> tuple[int, int] | None:
        """The grid column ``(i, j)`` over a WGS84 point, None outside the grid."""
        e, n, _ = self.frame.from_geodetic([lat_deg, lon_deg, 0.0])
        i, j, _ = self.grid.enu_to_cell([e, n, self.grid.origin_enu_m[2]])
        nx, ny, _ = self.grid.shape
        return (int(i), int(j)) if 0 <= i < nx and 0 <= j < ny else None

    def amsl_to_enu_z(self, alt_amsl_m, ij) -> np.ndarray:
        """ENU z of an altitude AMSL over column(s) ``ij`` (int array ``(..., 2)``)."""
        ij = np.asarray(ij, dtype=int)
        return np.asarray(alt_amsl_m, dtype=float) - self.lift_m[ij[..., 0], ij[..., 1]]

    def ijk_of(self, lat_deg: float, lon_deg: float, height_agl_m: float, what: str = "point") -> tuple[int, int, int]:
        """The cell of a point given as latitude, longitude and height above the DEM's ground."""
        ij = self.column_of(lat_deg, lon_deg)
        if ij is None:
            raise GcsError(f"{what} {lat_deg:.6f},{lon_deg:.6f} is outside the grid of {self.source}")
        z = float(self.amsl_to_enu_z(self.ground_amsl_m[ij] + height_agl_m, ij))
        k = int(round((z - self.grid.origin_enu_m[2]) / self.grid.cell_m - 0.5))
        if not 0 <= k < self.grid.shape[2]:
            raise GcsError(f"{what} {height_agl_m:g} m above the ground is outside the grid's {self.grid.shape[2]} layers")
        if k <= self.grid.surface_at(*ij):
            k = self.grid.surface_at(*ij) + 1
        return (ij[0], ij[1], k)

    def to_geodetic(self, points_ijk) -> np.ndarray:
        """(lat_deg, lon_deg, alt_amsl_m) ``(..., 3)`` of index-space points ``(..., 3)``."""
        return self.frame.to_geodetic(self.grid.index_to_enu(points_ijk))


def _box(spec: AreaSpec) -> tuple[float, float, float, float]:
    """(lat, lon) of the centre and the east, north extents in metres."""
    if spec.centre is not None and spec.size_m is not None:
        return spec.centre[0], spec.centre[1], float(spec.size_m[0]), float(spec.size_m[1])
    if not spec.points:
        raise GcsError("a DEM grid needs --centre and --size-m, or a geographic start and goal to box")
    lats = [p[0] for p in spec.points]
    lons = [p[1] for p in spec.points]
    lat0, lon0 = (min(lats) + max(lats)) / 2, (min(lons) + max(lons)) / 2
    if spec.centre is not None:
        lat0, lon0 = spec.centre
    if spec.size_m is not None:  # an extent about the middle of the points
        return lat0, lon0, float(spec.size_m[0]), float(spec.size_m[1])
    frame = EnuFrame(GeoPoint(lat0, lon0, 0.0))
    enu = frame.from_geodetic(np.array([[la, lo, 0.0] for la, lo in spec.points]))
    half_e = float(np.abs(enu[:, 0]).max()) + spec.margin_m
    half_n = float(np.abs(enu[:, 1]).max()) + spec.margin_m
    return lat0, lon0, 2 * half_e, 2 * half_n


def bounds_lonlat(spec: AreaSpec) -> tuple[float, float, float, float]:
    """The WGS84 box (west, south, east, north) the area needs from the DEM, a little larger."""
    lat0, lon0, we, sn = _box(spec)
    dlat = (sn / 2 + 2 * spec.cell_m) / 111_000.0
    dlon = (we / 2 + 2 * spec.cell_m) / (111_000.0 * max(math.cos(math.radians(lat0)), 1e-6))
    return lon0 - dlon, lat0 - dlat, lon0 + dlon, lat0 + dlat


def area_from_dem(dem: Dem, spec: AreaSpec) -> MapArea:
    """The DEM resampled (bilinear) at the centre of every column of a grid of ``spec.cell_m`` cells."""
    lat0, lon0, we, sn = _box(spec)
    nx, ny = int(math.ceil(we / spec.cell_m)), int(math.ceil(sn / spec.cell_m))
    if nx < 2 or ny < 2:
        raise GcsError(f"the area {we:.0f} m x {sn:.0f} m is less than two cells of {spec.cell_m:g} m across")
    if nx * ny > MAX_COLUMNS:
        raise GcsError(f"the area {we:.0f} m x {sn:.0f} m at {spec.cell_m:g} m is {nx * ny:,} columns, more than "
                       f"{MAX_COLUMNS:,}: use larger cells or a smaller area")
    frame = EnuFrame(GeoPoint(lat0, lon0, 0.0))
    x0, y0 = -nx * spec.cell_m / 2, -ny * spec.cell_m / 2
    e = x0 + (np.arange(nx) + 0.5) * spec.cell_m
    n = y0 + (np.arange(ny) + 0.5) * spec.cell_m
    E, N = np.meshgrid(e, n, indexing="ij")
    lla = frame.to_geodetic(np.stack([E, N, np.zeros_like(E)], axis=-1))
    ground = dem.sample_amsl_m(lla[..., 0], lla[..., 1])
    if np.isnan(ground).any():
        i, j = np.argwhere(np.isnan(ground))[0]
        raise GcsError(f"{dem.source}: the DEM does not cover the area (no ground at {lla[i, j, 0]:.5f} N, "
                       f"{lla[i, j, 1]:.5f} E)")
    lift = lla[..., 2]
    ground_z = ground - lift
    floor = spec.cell_m * math.floor(float(ground_z.min()) / spec.cell_m) - spec.cell_m
    nz = int(math.ceil((float(ground_z.max()) + spec.headroom_m - floor) / spec.cell_m)) + 1
    if nx * ny * nz > MAX_CELLS:
        raise GcsError(f"the grid would be {nx} x {ny} x {nz} = {nx * ny * nz:,} cells, more than {MAX_CELLS:,}: "
                       f"use larger cells, a smaller area or less headroom")
    grid = grid_from_heightmap(ground_z - floor, spec.cell_m, nz, (x0, y0, floor))
    ground.setflags(write=False)
    lift.setflags(write=False)
    return MapArea(grid, frame, ground, lift, dem.source, dem.datum)


def area_of_grid(grid: Grid, frame: EnuFrame, source: str = "the plan's grid") -> MapArea:
    """A planner grid placed in ``frame`` (its ENU metres are the frame's), as a MapArea, so that zones given
    on the Earth become its cells (:func:`gcs.maps.zone_grid.zone_mask`): each column's ground is the top of
    its terrain (or the grid's floor), its lift the frame's height of 0 m AMSL there."""
    nx, ny, _ = grid.shape
    e = grid.origin_enu_m[0] + (np.arange(nx) + 0.5) * grid.cell_m
    n = grid.origin_enu_m[1] + (np.arange(ny) + 0.5) * grid.cell_m
    E, N = np.meshgrid(e, n, indexing="ij")
    lift = frame.to_geodetic(np.stack([E, N, np.zeros_like(E)], axis=-1))[..., 2]
    ground_z = grid.origin_enu_m[2] + (grid.surface + 1) * grid.cell_m
    return MapArea(grid, frame, lift + ground_z, lift, source, "the frame's AMSL")
