"""One vehicle's partial path in a cycle (pure): its ``W_i`` (terrain plus the other vehicles), ``T_i``
from its partial goal, the descent, and the advance its limits allow. The ``fast`` engine marches
only a window around the vehicle and its goal, widened whenever the window cuts the way off."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from scipy import ndimage

from planner.eikonal import distance_to_obstacles_m, travel_time
from planner.descent import Blocked, DescentStuck, descend
from planner.fm2 import FM2Params, flight_level_mask, speed_from_distance
from planner.formation_model import Engine, FormationError, FormationParams
from planner.free_cells import nearest_free_cell
from planner.nearest_vehicle import nearest_other_sq
from planner.grid import Grid
from planner.route_geometry import arc_length, point_at

def fmt_point(p) -> str:
    return "(" + ", ".join(f"{float(v):.1f}" for v in p) + ")"


class Unreachable(Exception):
    """A partial goal no way reaches (the caller adds when and which vehicle)."""


def clearance_grid(grid: Grid, min_clearance_cells: float) -> Grid:
    """``grid`` with the layers up to ``ceil(min_clearance)`` above the ground blocked too: a descent may
    pass half a cell from a blocked cell, so a free cell at ``Surface + c + 1`` keeps every point of
    a path at least ``c`` cells above the ground (heights as ``k - Surface``)."""
    c = int(np.ceil(min_clearance_cells))
    if c <= 0:
        return grid
    k = np.arange(grid.shape[2])[None, None, :]
    near = (k <= grid.surface[:, :, None] + c) & (grid.surface[:, :, None] >= 0)
    return grid.with_obstacles(near)


def w_params(params: FormationParams, leader: bool) -> FM2Params:
    """The FM² settings of a vehicle's ``W_i``: the leader's carry the flight level (Algorithm 1's
    exponents), a follower's do not (its level comes from its partial goals)."""
    return params.fm2 if leader or params.fm2.flight_level is None else replace(params.fm2, flight_level=None)


class CycleMaps:
    """What every cycle reuses: the terrain distance map, the free-cell lookup, the level band."""

    def __init__(self, grid: Grid, params: FormationParams, terrain: Grid, distance_m: np.ndarray | None = None) -> None:
        self.grid = grid          # terrain plus the clearance layers: what the vehicles plan in
        self.terrain = terrain    # the terrain itself: heights above ground are measured on it
        self.params = params
        params.fm2.check_grid(grid)
        # ``distance_m``: the map's distance map when the caller has it (the leader's route was planned on it)
        self.terrain_d_m = distance_to_obstacles_m(grid.occupied, grid.cell_m) if distance_m is None else distance_m
        self.band = flight_level_mask(grid, params.fm2.flight_level) if params.fm2.flight_level is not None else None
        self.shape = np.array(grid.shape)
        self.saturation_cells = float(params.fm2.saturation_m) / grid.cell_m
        # columns whose flight level fits under the map's top, and each column's nearest such one
        self.level_fits = self.level_column = None
        if params.fm2.flight_level is not None:
            self.level_fits = terrain.surface + params.fm2.flight_level.level_cells <= grid.shape[2] - 1
            if self.level_fits.any() and not self.level_fits.all():
                self.level_column = ndimage.distance_transform_edt(~self.level_fits, return_distances=False,
                                                                   return_indices=True)

    def speed(self, d_m: np.ndarray, occupied: np.ndarray, window, leader: bool = True) -> np.ndarray:
        """``W`` of the window for the leader or a follower (see :func:`w_params`)."""
        fm2 = w_params(self.params, leader)
        band = self.band[window] if fm2.flight_level is not None else None
        return speed_from_distance(d_m, occupied, fm2, float(fm2.saturation_m), band)

    def nearest_free(self, cell: np.ndarray, taken: np.ndarray, keep_from: np.ndarray, radius: float,
                     skip: int = -1) -> np.ndarray:
        """``cell`` clamped into the map, then moved to the nearest cell that is free, not ``taken``
        (cells ``(m, 3)``) and not closer than ``radius`` to any of ``keep_from`` (cells ``(k, 3)``) but
        its row ``skip`` (:func:`planner.free_cells.nearest_free_cell`). Only the boxes searched are read,
        so the cost does not grow with the map."""
        got = nearest_free_cell(self.grid.occupied, cell, taken, keep_from, radius, skip)
        if got is None:
            c = np.clip(np.rint(cell).astype(int), 0, self.shape - 1)
            raise FormationError(f"no free cell near {tuple(int(v) for v in c)}")
        return got


def _window(lo_pts: np.ndarray, margin, shape: np.ndarray) -> tuple[slice, slice, slice]:
    """The box around ``lo_pts`` (``(m, 3)`` index space) with ``margin`` cells beyond it, clipped to the map:
    an int (half of it vertically: partial paths are short in height, climb and descent limits) or the
    margins of each face, ``(2, 3)`` (low faces, high faces; axes i, j, k)."""
    if np.ndim(margin) == 0:
        margin = np.tile(initial_margins(int(margin)), (2, 1))
    m = np.asarray(margin, dtype=int)
    lo = np.maximum(np.floor(lo_pts.min(axis=0)).astype(int) - m[0], 0)
    hi = np.minimum(np.ceil(lo_pts.max(axis=0)).astype(int) + m[1] + 1, shape)
    return tuple(slice(int(a), int(b)) for a, b in zip(lo, hi))  # type: ignore[return-value]


def initial_margins(margin: int) -> np.ndarray:
    """The window's first margin on each axis (i, j, k): ``margin``, half of it vertically."""
    return np.array([margin, margin, max(2, (margin + 1) // 2)])


def _faces_touched(pts_local: np.ndarray, lo: np.ndarray, win_shape, map_shape: np.ndarray) -> np.ndarray:
    """Bool ``(2, 3)`` (low faces, high faces; axes i, j, k): the window faces, not the map's own edge,
    that a path comes within a cell of."""
    hi = np.array(win_shape) - 1
    low = (lo > 0) & (pts_local.min(axis=0) <= 1.0)
    high = (lo + hi < map_shape - 1) & (pts_local.max(axis=0) >= hi - 1.0)
    return np.vstack([low, high])


def _walled_in(blocked: np.ndarray, ends_local: np.ndarray, lo: np.ndarray, map_shape: np.ndarray) -> bool:
    """Of a start and its goal ``ends_local (2, 3)`` that the march did not join, one's free cells in the
    window (face-connected, as the march spreads) touch no window face but the map's own edges: no wider
    window joins them either (the window's cells are blocked as the map's are), so the window is not widened
    to the whole map to find that out. A start inside the keep-out is left to the widening."""
    cells = np.clip(np.rint(ends_local).astype(int), 0, np.array(blocked.shape) - 1)
    if blocked[tuple(cells[0])]:
        return False
    labels, _ = ndimage.label(~blocked)
    hi = lo + np.array(blocked.shape)
    for c in cells:
        mine = labels == labels[tuple(c)]
        if not any((lo[axis] > 0 and np.take(mine, 0, axis=axis).any())
                   or (hi[axis] < map_shape[axis] and np.take(mine, -1, axis=axis).any()) for axis in range(3)):
            return True
    return False


def _nearest_other_sq(maps: CycleMaps, win, others: np.ndarray, reach_cells: float | None = None) -> np.ndarray:
    """Squared distance in cells from each cell of the window to the nearest other vehicle's cell
    (inf without others): exact, as the EDT of their cells gives it. With ``reach_cells``, exact up to it
    (rounded up), int32's largest beyond (each other is taken within that distance only): ``W`` saturates
    closer (:func:`reach_cells`), so ``W`` and the keep-out are the same to the bit, for a neighbour's cost
    that does not grow with the window."""
    lo = np.array([w.start for w in win])
    hi = np.array([w.stop for w in win])
    return nearest_other_sq(lo, hi, others, None if reach_cells is None else int(np.ceil(reach_cells)))


def reach_cells(maps: CycleMaps, keep_out_cells: float) -> float:
    """Cells beyond which another vehicle changes neither ``W_i`` (saturated) nor the keep-out: the
    saturation distance (or the keep-out radius, if longer) plus a cell."""
    return max(maps.saturation_cells, keep_out_cells) + 1.0


def others_within_reach(maps: CycleMaps, win, others: np.ndarray, keep_out_cells: float) -> np.ndarray:
    """The rows of ``others`` (vehicle cells ``(m, 3)``) that can change ``W_i`` or the keep-out in the
    window ``win``: those nearer to it than the saturation distance (or the keep-out radius, if longer)
    plus a cell. Farther ones leave every cell of the window at least that far from them, where ``W`` is
    full whatever they do, so the plan is the same as with every vehicle in ``W_i``; a vehicle's cost
    then grows with its neighbours within that distance, not with the formation."""
    lo = np.array([w.start for w in win])
    hi = np.array([w.stop for w in win])
    gap = np.maximum(np.maximum(lo - others, others - (hi - 1)), 0)
    reach = reach_cells(maps, keep_out_cells)
    return others[np.sum(gap * gap, axis=1) < reach * reach]


def _keep_out(maps: CycleMaps, win, near_sq: np.ndarray, start: np.ndarray, radius: float) -> np.ndarray:
    """Bool mask of the window: cells closer than ``radius`` to another vehicle (``near_sq`` from
    :func:`_nearest_other_sq`), except those within a cell of ``start`` so that a vehicle already too
    close can still move away."""
    if radius <= 0:
        return np.zeros(near_sq.shape, dtype=bool)
    dx, dy, dz = ((np.arange(w.start, w.stop) - c) ** 2 for w, c in zip(win, np.asarray(start, float)))
    near_start = dx[:, None, None] + dy[None, :, None] + dz[None, None, :] <= 1.0
    return (near_sq < radius * radius) & ~near_start


def partial_path(maps: CycleMaps, me: int, cells: np.ndarray, start: np.ndarray, goal: np.ndarray,
                  engine: Engine, margin: int, keep_out_cells: float = 0.0, leader: bool = True,
                  until_xy_cells: float | None = None) -> np.ndarray:
    """Gradient descent from ``start`` to ``goal`` (index space) on ``T_me``: ``W_me`` has the other
    vehicles as point obstacles (as the paper), and the march and the descent also keep out of the
    cells closer than ``keep_out_cells`` to them (the safe distance, kept by construction).

    With ``until_xy_cells`` (the cycle's advance), the path ends at its first point that far from the start
    horizontally: what the vehicle flies this cycle (:func:`advance_along`). The window is then widened
    only where that part of the path runs along a face: the way beyond it is planned again next cycle,
    from where the vehicle is (a crowd to pass over half a window away no longer widens every window)."""
    grid = maps.grid
    others = np.delete(cells, me, axis=0)
    full = tuple(slice(0, int(n)) for n in maps.shape)
    margins = np.tile(initial_margins(margin), (2, 1))
    while True:
        if engine is Engine.FAITHFUL:
            win = full
        else:
            win = _window(np.vstack([start, goal]), margins, maps.shape)
        lo = np.array([s.start for s in win])
        hi = np.array([s.stop for s in win])
        occ = grid.occupied[win].copy()
        inside = others[np.all((others >= lo) & (others < hi), axis=1)]
        occ[tuple((inside - lo).T)] = True
        near_sq = _nearest_other_sq(maps, win, others_within_reach(maps, win, others, keep_out_cells),
                                    reach_cells(maps, keep_out_cells))
        keep_out = _keep_out(maps, win, near_sq, start, keep_out_cells)
        if engine is Engine.FAITHFUL:
            d = distance_to_obstacles_m(occ, grid.cell_m)
        else:
            # the distance to terrain and vehicles is the smaller of the two (the authors' minimum)
            d = np.minimum(maps.terrain_d_m[win], np.sqrt(near_sq) * grid.cell_m)
        w = maps.speed(d, occ, win, leader)
        blocked = occ | keep_out
        g_local = tuple(int(v) for v in np.rint(goal).astype(int) - lo)
        if blocked[g_local]:
            blocked[g_local] = False  # goals are chosen outside the keep-out; never mask the source
        t = travel_time(w, g_local, grid.cell_m, blocked, order=1)
        s_local = start - lo
        widen = np.ones((2, 3), dtype=bool)  # the window cut the way off: widen it on every side
        if np.isfinite(t[tuple(np.rint(s_local).astype(int))]):
            try:
                pts_local = descend(t, Blocked(blocked), s_local, np.rint(goal) - lo, until_xy_cells=until_xy_cells)
                if win == full:
                    return pts_local + lo
                widen = _faces_touched(pts_local, lo, occ.shape, maps.shape)
                if not widen.any():
                    return pts_local + lo
                # the path runs along a face of the window: a better way may lie beyond it, widen that side
                # (a path held under the window's top is not widened sideways too)
            except DescentStuck:
                if win == full:
                    raise
        elif win == full or _walled_in(blocked, np.vstack([s_local, g_local]), lo, maps.shape):
            raise Unreachable(f"at {fmt_point(start)} cannot reach its partial goal {fmt_point(np.rint(goal))}")
        margins = np.where(widen, margins * 2, margins)


def _segment_free(occupied: np.ndarray, a: np.ndarray, b: np.ndarray) -> bool:
    n = max(2, int(np.ceil(np.linalg.norm(b - a) / 0.25)) + 1)
    pts = np.rint(a[None, :] + np.linspace(0.0, 1.0, n)[:, None] * (b - a)[None, :]).astype(int)
    pts = np.clip(pts, 0, np.array(occupied.shape) - 1)
    return not occupied[pts[:, 0], pts[:, 1], pts[:, 2]].any()


def advance_along(path: np.ndarray, max_step: float, max_climb: float, max_descent: float, occupied: np.ndarray) -> np.ndarray:
    """Where a vehicle gets along its partial path in one cycle: the last point of the path before it
    first leaves ``max_step`` horizontally, its height change held within the climb and descent
    limits, reached in a straight free line from the start. (A descent may wiggle on a plateau, and a
    flight-level path may drop faster than a vehicle can descend: arc length is not progress, height
    is clamped. A path that leaves the reach and comes back later is not cut short to its return.)"""
    start = path[0]
    horiz = np.linalg.norm(path[:, :2] - start[None, :2], axis=1)
    out = np.flatnonzero(horiz > max_step)
    last = int(out[0]) - 1 if len(out) else len(path) - 1
    for i in range(last, -1, -1):
        cand = path[i].copy()
        cand[2] = np.clip(cand[2], start[2] - max_descent, start[2] + max_climb)
        if i > 0 and _segment_free(occupied, start, cand):
            return cand
    # nothing straight and free: along the path, by arc length
    p = point_at(path, arc_length(path), max_step)
    p[2] = np.clip(p[2], start[2] - max_descent, start[2] + max_climb)
    return p if _segment_free(occupied, start, p) else start.copy()
