"""Where a plan lies on the Earth: the grid corner's geodetic origin, homes under the starts, the ground
of a plan's terrain as a function of latitude and longitude."""

from __future__ import annotations

import numpy as np

from gcs.protocol.geo import EnuFrame, GeoPoint
from planner.formation import FormationPlan
from planner.grid import Grid

DEFAULT_ORIGIN = GeoPoint(47.3800, 8.5200, 0.0)


def terrain_function(plan: FormationPlan, origin: GeoPoint):
    """``(lat, lon) -> ground AMSL m`` of the plan's grid placed at ``origin`` (for the simulator)."""
    frame = EnuFrame(origin)
    g = plan.grid
    top = (g.origin_enu_m[2] + (g.surface.astype(float) + 1.0) * g.cell_m).tolist()  # [i][j]: top of the ground cell
    e0, n0, cell = float(g.origin_enu_m[0]), float(g.origin_enu_m[1]), float(g.cell_m)
    ni, nj = g.shape[0] - 1, g.shape[1] - 1

    def ground(lat_deg: float, lon_deg: float) -> float:  # the simulator asks every tick, for every vehicle
        e, n = frame.east_north_of(lat_deg, lon_deg)
        return top[min(max(int((e - e0) // cell), 0), ni)][min(max(int((n - n0) // cell), 0), nj)]

    return ground


def homes_under_start(plan: FormationPlan, origin: GeoPoint) -> tuple[GeoPoint, ...]:
    """A home on the ground under each vehicle's first position."""
    frame = EnuFrame(origin)
    g = plan.grid
    out = []
    for p in plan.initial_positions:
        enu = g.index_to_enu(p)
        ground = float(g.ground_top_m(np.rint(p)[None, :])[0])
        lat, lon, alt = frame.to_geodetic([enu[0], enu[1], ground])
        out.append(GeoPoint(float(lat), float(lon), float(alt)))
    return tuple(out)


def anchored_origin(grid: Grid, start_ijk, home: GeoPoint, iterations: int = 4) -> GeoPoint:
    """The grid corner's geodetic origin that puts the column of ``start_ijk`` over ``home`` with the
    terrain's ground there at the home's altitude, so that a synthetic or relative terrain sits on the
    real ground where the vehicle stands. The tangent planes at the home and at the corner differ
    slightly, so the corner is corrected until the start lands on the home within a millimetre."""
    start = grid.index_to_enu(np.asarray(start_ijk, dtype=float))
    ground = float(grid.ground_top_m(np.rint(np.asarray(start_ijk, dtype=float))[None, :])[0])
    target = np.array([start[0], start[1], ground])
    at_home = EnuFrame(home)
    corner = -target  # the corner in the home's frame, first guess
    for _ in range(iterations):
        origin = GeoPoint(*(float(v) for v in at_home.to_geodetic(corner)))
        miss = at_home.from_geodetic(EnuFrame(origin).to_geodetic(target))  # where the start lands, from home
        if np.linalg.norm(miss) < 1e-3:
            break
        corner = corner - miss
    return origin


def ground_amsl_m(grid: Grid, frame: EnuFrame, lla) -> tuple[np.ndarray, np.ndarray]:
    """(ground AMSL m, inside the map) under geodetic points ``lla (..., 3)`` of the grid placed at
    ``frame``; outside the map the ground of the nearest edge column."""
    enu = frame.from_geodetic(lla)
    cells = grid.enu_to_cell(enu)
    inside = np.all((cells[..., :2] >= 0) & (cells[..., :2] < np.array(grid.shape[:2])), axis=-1)
    ground_enu = grid.ground_top_m(np.clip(cells, 0, np.array(grid.shape) - 1))
    # the ground's ENU height, as an altitude: the frame's up is the altitude over a few km
    up = np.zeros_like(enu)
    up[..., 0], up[..., 1], up[..., 2] = enu[..., 0], enu[..., 1], ground_enu
    return frame.to_geodetic(up)[..., 2], inside
