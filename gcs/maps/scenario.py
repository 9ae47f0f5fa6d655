"""A plan over real ground: a DEM gridded around the start and goal (or a given centre), the zones as
obstacles, start and goal as cells; and the errors a zone causes, naming the zone."""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

from gcs.errors import GcsError
from gcs.maps.area import AreaSpec, MapArea, area_from_dem, bounds_lonlat
from gcs.maps.dem import MAX_VOID_PX, flat_dem, read_dem
from gcs.maps.zone_grid import ZonedGrid, ZoneError, check_endpoints, explain_blocked, zoned_grid
from gcs.maps.zones import Zone, load_zones
from planner.errors import PlanningError

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class GeoEndpoint:
    """A start or goal given as latitude, longitude (degrees) and height above the ground (metres)."""

    lat_deg: float
    lon_deg: float
    height_agl_m: float


#: An endpoint as the command line gives it: a GeoEndpoint or grid indices (i, j, k).
Endpoint = GeoEndpoint | tuple[int, int, int]


@dataclass(frozen=True)
class MapOptions:
    """How to build the grid from a DEM (see :class:`gcs.maps.area.AreaSpec`)."""

    cell_m: float = 15.0
    headroom_m: float = 200.0
    centre: tuple[float, float] | None = None
    size_m: tuple[float, float] | None = None
    margin_m: float = 300.0
    clearance_m: float = 15.0
    max_void_px: int = MAX_VOID_PX


@dataclass(frozen=True)
class MapScenario:
    """A plan's ground and endpoints.

    Attributes:
        area: the DEM's grid and where it lies; ``zoned``: the grid with the zones;
        start_ijk, goal_ijk: cells; ``zones``: as read.
    """

    area: MapArea
    zoned: ZonedGrid
    start_ijk: tuple[int, int, int]
    goal_ijk: tuple[int, int, int]

    @property
    def zones(self) -> tuple[Zone, ...]:
        """The zones of the plan."""
        return self.zoned.zones

    @property
    def name(self) -> str:
        """For titles: the DEM's file name."""
        return Path(self.area.source).name


def _cell(area: MapArea, p: Endpoint, what: str) -> tuple[int, int, int]:
    if isinstance(p, GeoEndpoint):
        return area.ijk_of(p.lat_deg, p.lon_deg, p.height_agl_m, what)
    if not area.grid.contains(p):
        raise GcsError(f"{what} {tuple(p)} is outside the grid of {area.grid.shape} cells")
    return tuple(int(v) for v in p)  # type: ignore[return-value]


def map_scenario(dem_path: str | Path | None, start: Endpoint, goal: Endpoint, opts: MapOptions = MapOptions(),
                 zone_files: list[str] = (), extra_points: tuple[tuple[float, float], ...] = (),
                 progress=None, flat_ground_amsl_m: float | None = None) -> MapScenario:
    """Read the zones and the DEM (or, ``dem_path`` None, flat ground at ``flat_ground_amsl_m``), grid the
    area, place start and goal; GcsError (one line) on bad input."""
    say = progress or logger.info
    zones: list[Zone] = []
    for f in zone_files:
        zones.extend(load_zones(f))
    pts = tuple((p.lat_deg, p.lon_deg) for p in (start, goal) if isinstance(p, GeoEndpoint)) + tuple(extra_points)
    spec = AreaSpec(opts.cell_m, opts.headroom_m, opts.centre, opts.size_m, pts, opts.margin_m)
    if dem_path is None:
        dem = flat_dem(bounds_lonlat(spec), flat_ground_amsl_m, f"flat ground at {flat_ground_amsl_m:.1f} m AMSL")
        dem_path = dem.source
    else:
        say(f"reading {dem_path}")
        dem = read_dem(dem_path, bounds_lonlat(spec), opts.max_void_px)
        say(f"resampling {dem.heights_m.shape[1]} x {dem.heights_m.shape[0]} posts into cells of {opts.cell_m:g} m")
    try:
        area = area_from_dem(dem, spec)
    except PlanningError as e:
        raise GcsError(f"{dem_path}: {e}") from None
    nx, ny, nz = area.grid.shape
    say(f"grid {nx} x {ny} x {nz} = {nx * ny * nz:,} cells, ground {area.ground_amsl_m.min():.0f}.."
        f"{area.ground_amsl_m.max():.0f} m AMSL ({dem.datum}){f'; {dem.filled_px} void posts filled' if dem.filled_px else ''}")
    s, g = _cell(area, start, "start"), _cell(area, goal, "goal")
    zoned = zoned_grid(area, zones, opts.clearance_m)
    if zones:
        say(f"{len(zones)} zones with a clearance of {opts.clearance_m:g} m")
    check_endpoints(zoned, {"start": s, "goal": g})
    ms = MapScenario(area, zoned, s, g)
    if zones:
        why = explain_blocked(zoned, area.grid, s, g)
        if why is not None:
            raise ZoneError(f"no way from the start {s} to the goal {g}: {why}")
    return ms


def explain_plan_failure(ms: MapScenario, error: PlanningError) -> GcsError:
    """The error to show for a plan that failed: ZoneError naming the zones that close the way, else the
    planner's own error."""
    why = explain_blocked(ms.zoned, ms.area.grid, ms.start_ijk, ms.goal_ijk)
    if why is None:
        return GcsError(str(error))
    return ZoneError(f"no way from the start {ms.start_ijk} to the goal {ms.goal_ijk}: {why}")
