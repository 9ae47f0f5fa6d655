"""Where a plan lies on the Earth: the grid corner's geodetic origin, homes under the starts, the ground
of a plan's terrain as a function of latitude and longitude."""

from __future__ import annotations

import numpy as np

from gcs.protocol.geo import EnuFrame, GeoPoint
from planner.formation import FormationPlan

DEFAULT_ORIGIN = GeoPoint(47.3800, 8.5200, 0.0)


def terrain_function(plan: FormationPlan, origin: GeoPoint):
    """``(lat, lon) -> ground AMSL m`` of the plan's grid placed at ``origin`` (for the simulator)."""
    frame = EnuFrame(origin)
    g = plan.grid
    top = g.origin_enu_m[2] + (g.surface.astype(float) + 1.0) * g.cell_m  # (nx, ny): top of the ground cell

    def ground(lat_deg: float, lon_deg: float) -> float:
        e, n, _ = frame.from_geodetic([lat_deg, lon_deg, 0.0])
        i = int(np.clip((e - g.origin_enu_m[0]) // g.cell_m, 0, g.shape[0] - 1))
        j = int(np.clip((n - g.origin_enu_m[1]) // g.cell_m, 0, g.shape[1] - 1))
        return float(top[i, j])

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
