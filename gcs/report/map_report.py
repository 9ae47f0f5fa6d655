"""The ``plan`` job over real ground: an FM² path (or a formation) over a DEM around the zones, written
in grid indices, ENU metres and WGS84 with AMSL altitudes, exported to KML, GeoJSON and ``.plan``, with a
map and a profile showing the ground, the zones and the tracks."""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from pathlib import Path as FsPath

import numpy as np

from gcs.files.atomic import write_text
from gcs.files.plan_output import path_of_points, write_path_files
from gcs.flight.planning_pool import plan_processes
from gcs.maps.exports import write_exports, zone_ring_lonlat
from gcs.maps.scenario import MapScenario, explain_plan_failure
from gcs.maps.zone_grid import zone_mask
from gcs.protocol.geo import GeoPoint
from planner.errors import PlanningError
from planner.fm2 import FM2Params, plan
from planner.formation import FormationParams, FormationPlan, plan_formation
from planner.metrics import PathMetrics, path_metrics

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class MapPlanResult:
    """What :func:`run_map_plan_job` made: the leader's metrics, the tracks (name -> index-space points
    ``(N, 3)``), cells of a track inside a zone (clearance not counted; 0 unless a bug), the files."""

    metrics: PathMetrics
    tracks_ijk: dict[str, np.ndarray]
    zone_hits: dict[str, int]
    files: list[FsPath]


def zone_hits(ms: MapScenario, tracks_ijk: dict[str, np.ndarray]) -> dict[str, int]:
    """Per zone, how many track points lie in its cells without the clearance."""
    out = {}
    for z in ms.zones:
        m = zone_mask(ms.area, z, 0.0)
        idx = np.concatenate([np.rint(t).astype(int) for t in tracks_ijk.values()])
        idx = np.clip(idx, 0, np.array(m.shape) - 1)
        out[z.name] = int(m[idx[:, 0], idx[:, 1], idx[:, 2]].sum())
    return out


def _tenths(say):
    """A plan_formation progress callback that says each tenth of the route once."""
    said = set()

    def progress(cycle: int, fraction: float) -> None:
        tenth = int(fraction * 10)
        if tenth not in said:
            said.add(tenth)
            say(f"  {tenth * 10:3d} % of the route planned (cycle {cycle})")

    return progress


def _plan_tracks(ms: MapScenario, fm2: FM2Params, formation: FormationParams | None, say):
    grid = ms.zoned.grid
    try:
        if formation is None:
            r = plan(grid, ms.start_ijk, ms.goal_ijk, fm2)
            return {"FM² path": r.path.points_ijk}, r.path.points_ijk, None
        fp = plan_formation(grid, ms.start_ijk, ms.goal_ijk, formation, progress=_tenths(say), workers=plan_processes())
    except PlanningError as e:
        raise explain_plan_failure(ms, e) from None
    tracks = {n: grid.enu_to_index(t.position_enu_m) for n, t in zip(fp.vehicle_names, fp.trajectories)}
    return tracks, fp.leader_route, fp


def _missions(ms: MapScenario, tracks_lla: dict[str, np.ndarray], fp: FormationPlan | None) -> dict[str, list]:
    from gcs.flight.mission_flight import formation_mission
    from gcs.vehicles.mission import waypoint_mission

    if fp is None:
        (name, lla), = tracks_lla.items()
        idx = np.linspace(0, len(lla) - 1, min(len(lla), 60)).astype(int)
        return {"path": waypoint_mission([GeoPoint(*map(float, p)) for p in lla[idx]], land=True, acceptance_radius_m=0.0)}
    return {n: formation_mission(t, ms.area.frame) for n, t in zip(fp.vehicle_names, fp.trajectories)}


def run_map_plan_job(ms: MapScenario, fm2: FM2Params, out: FsPath, formation: FormationParams | None = None,
                     progress=None) -> MapPlanResult:
    """Plan over the map and write everything into ``out``; nothing is written when the plan fails."""
    say = progress or logger.info
    say(f"planning {'a path' if formation is None else formation.shape.name} over {ms.zoned.grid.shape} cells")
    tracks, leader_ijk, fp = _plan_tracks(ms, fm2, formation, say)
    level = fm2.flight_level.level_cells if fm2.flight_level else None
    metrics = path_metrics(ms.zoned.grid, leader_ijk, level)
    hits = zone_hits(ms, tracks)
    lla = {n: ms.area.to_geodetic(t) for n, t in tracks.items()}
    meta = {"dem": ms.area.source, "heights_datum": ms.area.datum,
            "frame_origin": {"lat_deg": ms.area.origin.lat_deg, "lon_deg": ms.area.origin.lon_deg, "alt_amsl_m": 0.0},
            "start_ijk": list(ms.start_ijk), "goal_ijk": list(ms.goal_ijk),
            "zones": [z.name for z in ms.zones], "zone_clearance_m": ms.zoned.clearance_m, "zone_hits": hits}
    files = write_path_files(out, path_of_points(ms.zoned.grid, leader_ijk), metrics, meta, ms.area.to_geodetic(leader_ijk))
    if fp is not None:
        from gcs.report.formation_report import write_trajectories

        files.append(write_trajectories(out, fp))
    start, goal = (GeoPoint(*map(float, ms.area.to_geodetic(np.asarray(p, dtype=float)))) for p in (ms.start_ijk, ms.goal_ijk))
    files += write_exports(out, lla, list(ms.zones), start, goal, _missions(ms, lla, fp), f"fm2gcs plan over {ms.name}")
    files += plot_map(out, ms, tracks, level)
    write_text(out / "zones.json", json.dumps(hits, indent=2))
    return MapPlanResult(metrics, tracks, hits, files + [out / "zones.json"])


def plot_map(out: FsPath, ms: MapScenario, tracks_ijk: dict[str, np.ndarray], level_cells: int | None) -> list[FsPath]:
    """``map.png`` (the DEM's ground, the zones, the tracks, from above) and ``profile.png`` (each track's
    altitude AMSL over the DEM's ground along it)."""
    g = ms.zoned.grid
    files = [map_figure(out / "map.png", ms, {n: g.index_to_enu(t) for n, t in tracks_ijk.items()},
                        f"{ms.name}: tracks, no-fly zones (red), fences (blue)")]
    files.append(_profile_figure(out / "profile.png", ms, tracks_ijk, level_cells))
    return files


def map_figure(file: FsPath, ms: MapScenario, tracks_enu: dict[str, np.ndarray], title: str) -> FsPath:
    """The DEM's ground from above with the zones and ENU tracks (each float ``(N, 3)``) over it."""
    import matplotlib.pyplot as plt

    from gcs.report.figures import save_png

    g, area = ms.zoned.grid, ms.area
    fig, ax = plt.subplots(figsize=(11, 7))
    ox, oy = g.origin_enu_m[:2]
    extent = (ox, ox + g.shape[0] * g.cell_m, oy, oy + g.shape[1] * g.cell_m)
    im = ax.imshow(area.ground_amsl_m.T, origin="lower", extent=extent, cmap="terrain", aspect="equal")
    plt.colorbar(im, ax=ax, shrink=0.8, label="ground (m AMSL)")
    for z in ms.zones:
        ring = np.array([[la, lo, 0.0] for lo, la in zone_ring_lonlat(z)])
        enu = area.frame.from_geodetic(ring)
        colour = "red" if z.kind.value == "exclusion" else "blue"
        ax.fill(enu[:, 0], enu[:, 1], color=colour, alpha=0.25)
        ax.plot(enu[:, 0], enu[:, 1], color=colour, lw=1.5)
        ax.annotate(z.name, enu[:, :2].mean(axis=0), color=colour, ha="center", fontsize=9)
    for name, enu in tracks_enu.items():
        ax.plot(enu[:, 0], enu[:, 1], lw=2, label=name)
        ax.plot(*enu[0, :2], "o", color="k", ms=4)
        ax.plot(*enu[-1, :2], "*", color="k", ms=9)
    ax.set_xlim(extent[0], extent[1])
    ax.set_ylim(extent[2], extent[3])
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_title(title)
    ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    save_png(fig, file, 110)
    plt.close(fig)
    return file


def _profile_figure(file: FsPath, ms: MapScenario, tracks_ijk: dict[str, np.ndarray], level_cells: int | None) -> FsPath:
    import matplotlib.pyplot as plt

    from gcs.report.figures import save_png
    from planner.route_geometry import horizontal_arc_length

    g, area = ms.zoned.grid, ms.area
    fig, axes = plt.subplots(len(tracks_ijk), 1, figsize=(10, 3 * len(tracks_ijk)), squeeze=False)
    for ax, (name, t) in zip(axes[:, 0], tracks_ijk.items()):
        lla = area.to_geodetic(t)
        s = horizontal_arc_length(g.index_to_enu(t))
        ij = np.clip(np.rint(t[:, :2]).astype(int), 0, np.array(g.shape[:2]) - 1)
        ground = area.ground_amsl_m[ij[:, 0], ij[:, 1]]
        ax.fill_between(s, ground.min() - 20, ground, color="tab:brown", alpha=0.5, label="ground (DEM)")
        if level_cells:
            ax.plot(s, ground + (level_cells - 0.5) * g.cell_m, "--", color="tab:green", lw=1, label=f"flight level {level_cells}")
        ax.plot(s, lla[:, 2], lw=2, label=name)
        ax.set_ylabel("m AMSL")
        ax.legend(fontsize=8, loc="upper right")
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("along track (m)")
    fig.tight_layout()
    save_png(fig, file, 110)
    plt.close(fig)
    return file
