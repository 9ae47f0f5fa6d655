"""``fm2gcs bench planner``: the whole FM² leader plan against the floor of one whole-map march, side by
side in one run, on the paper's grid, the 2x-finer one and a 9.6 M-cell DEM grid (2 km x 2 km at 5 m,
60 layers, over the Zurich DEM near PX4 SITL's home); the corridor's path against the whole-map path;
peak memory of a plan in a fresh process; a formation cycle with 4 followers on the DEM grid.

The floor is what a plan cannot go below without our corridor: one exact distance transform plus one
masked scikit-fmm march over the whole map. ``whole_plan_s`` is the plan marching the whole map.
"""

from __future__ import annotations

import multiprocessing as mp
import resource
import time
from pathlib import Path

import numpy as np

#: Targets of the issues: the plan within 0.7x the floor, the same path within 1 cell, the DEM plan
#: within 10 s and 2 GB, the DEM formation cycle within 50 ms, the paper plan within 200 MB.
RATIO_TARGET = 0.7
SAME_PATH_CELLS = 1.0
DEM_PLAN_S = 10.0
DEM_PLAN_MB = 2048.0
CYCLE_MS = 50.0
PAPER_MB = 200.0
DEFAULT_DEM = Path(__file__).resolve().parents[2] / "tests" / "data" / "zurich_srtm_1arcsec.tif"
DEM_CENTRE = (47.400, 8.545594)


def best_of(repeat: int, fn) -> float:
    """The least wall time of ``repeat`` calls of ``fn`` (seconds)."""
    best = float("inf")
    for _ in range(max(1, repeat)):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def dem_case(dem_path: Path = DEFAULT_DEM):
    """(name, grid, start, goal) of the DEM grid: 400 x 400 x 60 cells of 5 m, start and goal at opposite
    corners 30 m above the ground; and the seconds it took to read and resample the DEM."""
    from gcs.maps.area import AreaSpec, area_from_dem, bounds_lonlat
    from gcs.maps.dem import read_dem

    t0 = time.perf_counter()
    spec = AreaSpec(cell_m=5.0, headroom_m=65.0, centre=DEM_CENTRE, size_m=(2000.0, 2000.0))
    area = area_from_dem(read_dem(dem_path, bounds_lonlat(spec)), spec)
    secs = time.perf_counter() - t0
    (a, b), (c, d) = (area.frame.to_geodetic([x, x, 0.0])[:2] for x in (-800.0, 800.0))
    return ("dem", area.grid, area.ijk_of(a, b, 30.0), area.ijk_of(c, d, 30.0)), secs


def _case(name: str, dem_path: Path):
    from planner.scenarios import paper_scenario

    if name == "dem":
        return dem_case(dem_path)[0]
    sc = paper_scenario(1 if name == "paper" else 2)
    return name, sc.grid, sc.start_ijk, sc.goal_ijk


def _peak_child(name: str, dem_path: str, queue) -> None:
    from planner.fm2 import plan

    _, grid, s, g = _case(name, Path(dem_path))
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    plan(grid, s, g)
    queue.put((before, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024))


def peak_rss_mb(name: str, dem_path: Path) -> tuple[float, float]:
    """(peak RSS with the grid built, peak RSS after one plan) of a fresh process, MB."""
    ctx = mp.get_context("spawn")
    q = ctx.Queue()
    proc = ctx.Process(target=_peak_child, args=(name, str(dem_path), q))
    proc.start()
    try:
        return q.get(timeout=600)
    finally:
        proc.join(timeout=30)


def path_gap_cells(a: np.ndarray, b: np.ndarray) -> float:
    """The Hausdorff distance between two index-space polylines' points, in cells."""
    from scipy.spatial import cKDTree

    return float(max(cKDTree(a).query(b)[0].max(), cKDTree(b).query(a)[0].max()))


def _grid_row(name, grid, start, goal, repeat: int, dem_path: Path) -> dict:
    from planner.eikonal import distance_to_obstacles_m, travel_time
    from planner.fm2 import FM2Params, plan, velocity_map

    w = velocity_map(grid, FM2Params())

    def floor():
        distance_to_obstacles_m(grid.occupied, grid.cell_m)
        travel_time(w, tuple(goal), grid.cell_m, grid.occupied)

    results = {}
    floor_s = best_of(repeat, floor)
    plan_s = best_of(repeat, lambda: results.__setitem__("corridor", plan(grid, start, goal)))
    whole_s = best_of(repeat, lambda: results.__setitem__("whole", plan(grid, start, goal, FM2Params(corridor=False))))
    before_mb, peak_mb = peak_rss_mb(name, dem_path)
    gap = path_gap_cells(results["corridor"].path.points_ijk, results["whole"].path.points_ijk)
    return {"grid": name, "shape": list(grid.shape), "cells": int(np.prod(grid.shape)), "cell_m": grid.cell_m,
            "plan_s": round(plan_s, 3), "whole_plan_s": round(whole_s, 3), "floor_s": round(floor_s, 3),
            "ratio": round(plan_s / floor_s, 3), "corridor_share": round(results["corridor"].corridor_share, 3),
            "path_gap_cells": round(gap, 3), "peak_rss_mb": round(peak_mb, 1), "rss_before_plan_mb": round(before_mb, 1)}


def formation_cycle_ms(grid, start, goal, cycles: int = 12) -> float:
    """Mean seconds (as ms) of a formation cycle with 4 followers (the first cycle excluded)."""
    from planner.formation import plan_formation
    from planner.scenarios import case_params

    fp = plan_formation(grid, tuple(start), tuple(goal), case_params("case1", followers=4), only_cycles=cycles)
    return fp.per_cycle_seconds * 1000


def bench_planner(args) -> dict:
    """The planner benchmark (see the module docstring)."""
    quiet = getattr(args, "json", False)
    dem_path = Path(getattr(args, "dem", None) or DEFAULT_DEM)
    out: dict = {"benchmark": "planner", "repeat": args.repeat, "grids": []}
    names = ["paper", "paper-x2"] + (["dem"] if dem_path.is_file() else [])
    for name in names:
        if name == "dem":
            case, read_s = dem_case(dem_path)
            out["dem_read_resample_s"] = round(read_s, 3)
            if not quiet:
                print(f"DEM {dem_path.name} read and resampled into {case[1].shape} cells in {read_s:.2f} s", flush=True)
        else:
            case = _case(name, dem_path)
        if not quiet and name == "dem":
            print("planning the DEM grid (floor, corridor and whole-map plans twice, one in a fresh process, a formation; "
                  "about two minutes)...", flush=True)
        # the DEM grid's runs take seconds each: best of two (the first run of a 9.6 M-cell march pays its page faults)
        row = _grid_row(*case, args.repeat if name != "dem" else min(args.repeat, 2), dem_path)
        if name == "dem":
            row["formation_cycle_ms_4_followers"] = round(formation_cycle_ms(*case[1:]), 1)
        out["grids"].append(row)
        if not quiet:
            extra = f"  cycle (4 followers) {row['formation_cycle_ms_4_followers']:.1f} ms" if name == "dem" else ""
            print(f"{name:>9} {'x'.join(map(str, row['shape'])):>11} {row['cells']:>9,} cells  plan {row['plan_s']:7.3f} s  "
                  f"whole-map plan {row['whole_plan_s']:7.3f} s  floor {row['floor_s']:7.3f} s  ratio {row['ratio']:.2f}  "
                  f"corridor {row['corridor_share'] * 100:4.1f} %  path gap {row['path_gap_cells']:.2f} cells  "
                  f"peak RSS {row['peak_rss_mb']:7.1f} MB{extra}", flush=True)
    rows = {r["grid"]: r for r in out["grids"]}
    t = {"ratio_max": RATIO_TARGET, "ratio_met": all(r["ratio"] <= RATIO_TARGET for r in rows.values()),
         "same_path_cells_max": SAME_PATH_CELLS,
         "same_path_met": all(r["path_gap_cells"] <= SAME_PATH_CELLS for r in rows.values()),
         "paper_peak_rss_mb_max": PAPER_MB, "paper_memory_met": rows["paper"]["peak_rss_mb"] <= PAPER_MB}
    if "dem" in rows:
        d = rows["dem"]
        t.update({"dem_plan_s_max": DEM_PLAN_S, "dem_plan_met": d["plan_s"] <= DEM_PLAN_S,
                  "dem_peak_rss_mb_max": DEM_PLAN_MB, "dem_memory_met": d["peak_rss_mb"] <= DEM_PLAN_MB,
                  "cycle_ms_max": CYCLE_MS, "cycle_met": d["formation_cycle_ms_4_followers"] <= CYCLE_MS})
    out["targets"] = t
    if not quiet:
        met = lambda k: "met" if t[k] else "NOT met"  # noqa: E731
        line = (f"targets: plan <= {RATIO_TARGET}x floor {met('ratio_met')}; same path within {SAME_PATH_CELLS:g} cell "
                f"{met('same_path_met')}; paper peak <= {PAPER_MB:.0f} MB {met('paper_memory_met')}")
        if "dem" in rows:
            line += (f"; DEM plan <= {DEM_PLAN_S:g} s {met('dem_plan_met')}, <= {DEM_PLAN_MB / 1024:g} GB "
                     f"{met('dem_memory_met')}; cycle <= {CYCLE_MS:g} ms {met('cycle_met')}")
        print(line)
    return out
