"""The formation's safety checks and per-cycle measures (pure): separation, clearance above the terrain,
the formation error against the ideal shape, and a shape that does not fit the map."""

from __future__ import annotations

import numpy as np

from planner.formation_model import CycleRecord, FormationError, FormationParams
from planner.grid import Grid
from planner.metrics import pairwise_distances
from planner.partial_paths import CycleMaps, fmt_point
from planner.shapes import Shape

def check_separation(positions: np.ndarray, names: list[str], cycle: int, t: float, safe: float) -> float:
    n = len(positions)
    if n < 2:
        return np.inf
    d = pairwise_distances(positions)
    d[np.tril_indices(n)] = np.inf
    a, c = np.unravel_index(int(np.argmin(d)), d.shape)
    min_sep = float(d[a, c])
    if min_sep < safe:
        raise FormationError(f"cycle {cycle} (t = {t:.0f} s): {names[a]} and {names[c]} only {min_sep:.2f} cells "
                             f"apart at {fmt_point(positions[a])} and {fmt_point(positions[c])} (safe distance {safe:g} cells)")
    return min_sep


def cycle_record(maps: CycleMaps, params: FormationParams, cycle: int, positions, goals, b, route_goal, heading,
            fol, lead, seconds: float, names) -> CycleRecord:
    grid = maps.grid
    t = cycle * params.cycle_s
    min_sep = check_separation(positions, names, cycle, t, params.safe_distance_cells)
    cells = np.clip(np.rint(positions).astype(int), 0, np.array(grid.shape) - 1)
    hag = positions[:, 2] - maps.terrain.surface[cells[:, 0], cells[:, 1]]
    clear = [float(maps.terrain_d_m[tuple(c)]) / grid.cell_m for c in cells]
    worst = int(np.argmin(hag))
    if hag[worst] < params.min_clearance_cells - 1e-6:
        raise FormationError(f"cycle {cycle} (t = {t:.0f} s): {names[worst]} only {hag[worst]:.2f} cells above the "
                             f"terrain at {fmt_point(positions[worst])} (need "
                             f"{params.min_clearance_cells:g})")
    # formation error: followers against the ideal shape (B = 1) about the leader (or virtual leader)
    ref = positions[lead] if lead is not None else route_goal
    ideal = params.shape.partial_goals_xy(ref[:2], heading, np.ones(len(fol)))
    err = float(np.mean(np.linalg.norm(positions[fol, :2] - ideal, axis=1))) if len(fol) else 0.0
    return CycleRecord(t, positions.copy(), goals.copy(), b.copy(), heading.copy(), err, float(min_sep),
                       float(min(clear)), hag, seconds)


def check_fits(grid: Grid, shape: Shape) -> None:
    width = shape.width_cells()
    span = min(grid.shape[0], grid.shape[1])
    if width >= span:
        raise FormationError(f"the formation ({width:.1f} cells across with B up to 2) is wider than the map "
                             f"({grid.shape[0]} x {grid.shape[1]} cells)")
