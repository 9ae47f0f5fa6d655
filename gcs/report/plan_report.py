"""The ``plan`` job: plan an FM² path on a scenario and write its files and figures."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path as FsPath

import numpy as np

from gcs.report.figures import plot_paths_3d, plot_profile
from gcs.files.plan_output import write_path_files
from planner.errors import PlanningError
from planner.fm2 import FM2Params, plan
from planner.metrics import PathMetrics, path_metrics
from planner.scenarios import Scenario, paper_scenario


def scenario_by_name(name: str) -> Scenario:
    """A built-in scenario: ``paper`` (120 x 90 x 40 of 15 m) or ``paper-x2`` (twice as fine)."""
    if name == "paper":
        return paper_scenario()
    if name == "paper-x2":
        return paper_scenario(refine=2)
    raise PlanningError(f"unknown scenario {name!r}: choose paper or paper-x2")


def scenario_from_files(grid_npz: str | None, heightmap_npy: str | None, cell_m: float | None, nz: int | None,
                        start, goal) -> Scenario:
    """A scenario over a saved grid (``grid.npz`` of a previous plan) or a heightmap ``.npy``.

    The heightmap is a float array ``(nx, ny)`` of ground heights in metres; ``cell_m`` and
    ``nz`` size the grid. Start and goal are required.
    """
    from gcs.files.plan_output import load_grid
    from planner.grid import grid_from_heightmap

    if start is None or goal is None:
        raise PlanningError("a grid or heightmap file needs --start and --goal")
    try:
        if grid_npz is not None:
            grid = load_grid(FsPath(grid_npz))
            name = FsPath(grid_npz).name
        else:
            if cell_m is None or nz is None:
                raise PlanningError("a heightmap needs --cell-m and --nz")
            heights = np.load(heightmap_npy, allow_pickle=False)
            if isinstance(heights, np.lib.npyio.NpzFile):
                heights.close()
                raise ValueError("an archive of arrays (.npz), not one heightmap (.npy)")
            try:
                grid = grid_from_heightmap(heights, cell_m, nz)
            except PlanningError as e:
                raise PlanningError(f"{heightmap_npy}: {e}") from None
            name = FsPath(heightmap_npy).name
    except PlanningError:
        raise
    except (OSError, ValueError, KeyError, EOFError) as e:
        raise PlanningError(f"cannot read {grid_npz or heightmap_npy}: {e}") from None
    return Scenario(name, grid, tuple(start), tuple(goal))


@dataclass(frozen=True)
class PlanJobResult:
    """What :func:`run_plan_job` made."""

    metrics: PathMetrics
    files: list[FsPath]


def run_plan_job(scenario: Scenario, params: FM2Params, out_dir: FsPath, start=None, goal=None) -> PlanJobResult:
    """Plan, then write ``path.csv``, ``path.json``, ``metrics.json``, ``grid.npz`` and two PNGs.

    Nothing is written when planning fails (the :class:`PlanningError` propagates first).
    """
    start = tuple(start) if start is not None else scenario.start_ijk
    goal = tuple(goal) if goal is not None else scenario.goal_ijk
    result = plan(scenario.grid, start, goal, params)
    level = params.flight_level.level_cells if params.flight_level else None
    metrics = path_metrics(scenario.grid, result.path.points_ijk, level)
    meta = {
        "scenario": scenario.name,
        "start_ijk": list(start),
        "goal_ijk": list(goal),
        "alpha": params.alpha,
        "saturation_m": params.saturation_m,
        "flight_level": None if params.flight_level is None else vars(params.flight_level),
    }
    files = write_path_files(out_dir, result.path, metrics, meta)
    enu = result.path.points_enu_m
    f3d = out_dir / "path_3d.png"
    plot_paths_3d(f3d, scenario.grid, {"FM² path": enu}, f"FM² path on {scenario.name}: {metrics.length_m:.0f} m")
    fprof = out_dir / "profile.png"
    band = params.flight_level.band_cells if params.flight_level else 1
    plot_profile(fprof, scenario.grid, {"FM² path": enu}, "altitude along the track", level, band)
    return PlanJobResult(metrics, files + [f3d, fprof])
