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


def check_places_fit(grid: Grid, shape: Shape, names: list[str], where: str, leader_ijk: np.ndarray,
                     nominal_xy: np.ndarray, places: np.ndarray, safe_cells: float) -> None:
    """Refuse (FormationError, one line) a formation whose nominal places (``nominal_xy (n_followers, 2)``)
    about ``leader_ijk`` must move (``places (n_followers, 3)``: onto the map, or to a column where the
    flight level fits; ``where``: "where it starts", "at its goal") so that two vehicles come within
    ``safe_cells``: the shape does not fit there."""
    if shape.n_followers == 0:
        return
    lead = np.asarray(leader_ijk, float)
    shift = np.linalg.norm(places[:, :2] - nominal_xy, axis=1)
    pts = np.vstack([lead, places]) if shape.has_leader else places
    nominal = np.vstack([lead[:2], nominal_xy]) if shape.has_leader else nominal_xy
    shift = np.concatenate([[0.0], shift]) if shape.has_leader else shift
    moved = shift > 1e-6
    d = pairwise_distances(pts)
    d[np.tril_indices(len(d))] = np.inf
    a, b = np.unravel_index(int(np.argmin(d)), d.shape)
    if d[a, b] >= safe_cells:
        return
    if not (moved[a] or moved[b]):
        raise FormationError(f"the formation ({shape.name}) puts {names[a]} and {names[b]} only {d[a, b]:.2f} cells "
                             f"apart {where} (safe distance {safe_cells:g} cells of {grid.cell_m:g} m): give it a "
                             f"larger spacing")
    k = a if shift[a] >= shift[b] else b
    off = np.any((nominal[k] < 0) | (nominal[k] > np.array(grid.shape[:2]) - 1))
    why = f"off the map ({' x '.join(str(n) for n in grid.shape[:2])} cells)" if off else "where the flight level fits"
    raise FormationError(f"the formation ({shape.name}, {shape.width_cells():.0f} cells across) does not fit "
                         f"{where}: {names[k]}'s place {fmt_point(nominal[k])} is {why}; moved {shift[k]:.1f} "
                         f"cells it comes {d[a, b]:.1f} cells from {names[b if k == a else a]}'s (safe distance "
                         f"{safe_cells:g}); take fewer vehicles, a smaller spacing, or a start and goal farther "
                         f"from the map's edge and its high ground")


def check_fits(grid: Grid, shape: Shape) -> None:
    width = shape.width_cells()
    span = min(grid.shape[0], grid.shape[1])
    if width >= span:
        raise FormationError(f"the formation ({width:.1f} cells across with B up to 2) is wider than the map "
                             f"({grid.shape[0]} x {grid.shape[1]} cells)")
