"""Leader-followers formation planning with FM², as the paper's "UAVs formation algorithm" (pure).

The leader's route is an FM² path. Then a loop of cycles: in each, every vehicle ``i`` gets its own
``W_i`` (terrain plus every other vehicle as an obstacle), a partial goal (the leader's: its route a
cycle ahead; a follower's: the shape's offsets about the leader, the lateral one scaled by
``B = 2 - W_i`` at its own position), ``T_i`` from that goal, a gradient descent from where it is,
and an advance along that partial path bounded by its speed, acceleration and climb limits.

Two engines give the same answer:
- ``faithful`` recomputes the whole-map distance map and FMM per vehicle per cycle, as the paper;
- ``fast`` takes ``min(terrain distance, distance to the other vehicles)`` (the exact distance to
  their union, which is what the faithful map is: the authors' "minimum" trick) and marches only a
  window around the vehicle and its partial goal, widened whenever the window cuts the way off.

Readings (paper-notes "Formation"): every vehicle is one cell; a partial goal inside terrain, on
another vehicle or off the map moves to the nearest free cell; without a flight level followers
fly at the leader's height, with one at the terrain under them plus the level; heights are in
index space (integers = cell centres). With a flight level only the leader's ``W`` gets Algorithm
1's exponents ("the fixed flight level is maintained by the leader ... using p1 and p2 to modify
the map W"); a follower's level is imposed by its partial goals, so its ``W_i`` is the plain one
(with the band in it too, a follower left above the level by a terrain drop steeper than it may
descend turns back to where the band is near, and the formation falls apart).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from enum import Enum

import numpy as np
from scipy import ndimage

from planner.eikonal import distance_to_obstacles_m, travel_time
from planner.errors import PlanningError
from planner.fm2 import DescentStuck, FM2Params, descend, flight_level_mask, plan, speed_from_distance
from planner.grid import Grid
from planner.shapes import Shape
from planner.trajectory import Trajectory


class Engine(Enum):
    """How each cycle's maps are computed."""

    FAITHFUL = "faithful"
    FAST = "fast"


@dataclass(frozen=True)
class VehicleLimits:
    """Kinematic limits of the formation's vehicles (the leader keeps ``leader_speed_mps``)."""

    max_speed_mps: float = 8.0
    max_accel_mps2: float = 1.5
    max_climb_mps: float = 3.0      # PX4's MPC_Z_VEL_MAX_UP
    max_descent_mps: float = 1.5    # PX4's MPC_Z_VEL_MAX_DN


@dataclass(frozen=True)
class FormationParams:
    """A formation plan's settings.

    Attributes:
        shape: the followers' offsets (and whether the leader is a vehicle).
        fm2: the FM² settings for the leader's route and every ``W_i`` (flight level included).
        leader_speed_mps: speed of the leader's partial goal along its route.
        cycle_s: time between cycles (the leader's goal moves ``leader_speed * cycle_s`` a cycle).
        limits: vehicle limits bounding each advance.
        safe_distance_cells: least distance allowed between any two vehicles.
        min_clearance_cells: least height above the terrain top allowed (cells).
        engine: faithful or fast.
        window_margin_cells: the fast engine's margin around a vehicle and its partial goal.
        max_cycles: bound of the loop (an error when the route is not finished by then).
    """

    shape: Shape
    fm2: FM2Params = FM2Params()
    leader_speed_mps: float = 5.0
    cycle_s: float = 4.0
    limits: VehicleLimits = VehicleLimits()
    safe_distance_cells: float = 2.0
    min_clearance_cells: float = 1.0
    engine: Engine = Engine.FAST
    window_margin_cells: int = 6
    max_cycles: int = 2000

    def validate(self) -> None:
        """PlanningError naming the first bad setting."""
        if not self.leader_speed_mps > 0:
            raise PlanningError(f"leader speed must be > 0 m/s, got {self.leader_speed_mps}")
        if not self.cycle_s > 0:
            raise PlanningError(f"cycle time must be > 0 s, got {self.cycle_s}")
        lim = self.limits
        if not (lim.max_speed_mps > 0 and lim.max_accel_mps2 > 0 and lim.max_climb_mps > 0 and lim.max_descent_mps > 0):
            raise PlanningError("vehicle speed, acceleration, climb and descent limits must be > 0")
        if lim.max_speed_mps < self.leader_speed_mps:
            raise PlanningError(f"vehicles ({lim.max_speed_mps} m/s) cannot keep up with the leader's "
                                f"{self.leader_speed_mps} m/s")
        if self.fm2.saturation_m is None:
            raise PlanningError("formation planning needs a saturation distance (W must be local)")
        self.fm2.validate()


@dataclass(frozen=True)
class CycleRecord:
    """One cycle: positions ``(n_vehicles, 3)`` (index space, float), partial goals, ``B`` per
    follower, the formation's heading ``v`` (unit x-y), metrics."""

    t_s: float
    positions: np.ndarray
    partial_goals: np.ndarray
    b: np.ndarray
    heading_xy: np.ndarray
    formation_error_cells: float
    min_separation_cells: float
    min_clearance_cells: float
    height_above_ground_cells: np.ndarray
    seconds: float


@dataclass(frozen=True)
class FormationPlan:
    """The result: the leader's route, every cycle, and time-stamped trajectories per vehicle.

    ``vehicle_names[k]`` says which vehicle row ``k`` of the arrays is ("leader", "follower 1", ...).
    """

    grid: Grid
    params: FormationParams
    leader_route: np.ndarray
    initial_positions: np.ndarray
    cycles: list[CycleRecord]
    vehicle_names: list[str]
    trajectories: list[Trajectory] = field(default_factory=list)
    route_seconds: float = 0.0

    @property
    def positions(self) -> np.ndarray:
        """``(n_cycles, n_vehicles, 3)`` index-space positions."""
        return np.stack([c.positions for c in self.cycles])

    @property
    def per_cycle_seconds(self) -> float:
        """Mean computing time of a cycle (the first one excluded when there are more)."""
        s = [c.seconds for c in self.cycles[1:]] or [c.seconds for c in self.cycles]
        return float(np.mean(s))

    @property
    def total_seconds(self) -> float:
        """Route plus every cycle's computing time."""
        return self.route_seconds + sum(c.seconds for c in self.cycles)


#: Cycles the formation may take to settle at the goal after the leader's route has ended.
SETTLE_CYCLES = 60


class FormationError(PlanningError):
    """The formation cannot be planned safely; the message says when, where and which vehicles."""


def _fmt(p) -> str:
    return "(" + ", ".join(f"{float(v):.1f}" for v in p) + ")"


class _Unreachable(Exception):
    """A partial goal no way reaches (the caller adds when and which vehicle)."""


def _pairwise(points: np.ndarray) -> np.ndarray:
    """``(n, n)`` distances between the rows of ``points`` ``(n, 3)``."""
    return np.linalg.norm(points[:, None, :] - points[None, :, :], axis=2)


def _check_separation(positions: np.ndarray, names: list[str], cycle: int, t: float, safe: float) -> float:
    n = len(positions)
    if n < 2:
        return np.inf
    d = _pairwise(positions)
    d[np.tril_indices(n)] = np.inf
    a, c = np.unravel_index(int(np.argmin(d)), d.shape)
    min_sep = float(d[a, c])
    if min_sep < safe:
        raise FormationError(f"cycle {cycle} (t = {t:.0f} s): {names[a]} and {names[c]} only {min_sep:.2f} cells "
                             f"apart at {_fmt(positions[a])} and {_fmt(positions[c])} (safe distance {safe:g} cells)")
    return min_sep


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


def arc_length(points: np.ndarray) -> np.ndarray:
    """Cumulative length ``(N,)`` along points ``(N, 3)``, 0 first."""
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])


def _point_at(points: np.ndarray, s: np.ndarray, at: float) -> np.ndarray:
    at = float(np.clip(at, 0.0, s[-1]))
    i = int(np.searchsorted(s, at, side="right")) - 1
    if i >= len(points) - 1:
        return points[-1].copy()
    w = (at - s[i]) / max(s[i + 1] - s[i], 1e-12)
    return (1 - w) * points[i] + w * points[i + 1]


def direction_xy(points: np.ndarray, s: np.ndarray, at: float, span: float = 2.0) -> np.ndarray:
    """Unit x-y direction of travel along ``points`` (arc lengths ``s``) at ``at``, over +-``span``."""
    a, b = _point_at(points, s, at - span), _point_at(points, s, at + span)
    d = (b - a)[:2]
    n = np.linalg.norm(d)
    return d / n if n > 1e-9 else np.array([1.0, 0.0])


def horizontal_arc_length(points: np.ndarray) -> np.ndarray:
    """Cumulative x-y length ``(N,)`` along points ``(N, 3)``, 0 first (climbs and descents add nothing)."""
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points[:, :2], axis=0), axis=1))])


def heading_ahead_xy(points: np.ndarray, s: np.ndarray, sh: np.ndarray, at: float, ahead_cells: float) -> np.ndarray | None:
    """Unit x-y direction from the route's point at arc length ``at`` to the point ``ahead_cells``
    further along it horizontally (``s``, ``sh``: its 3-D and horizontal arc lengths); looking back
    instead near the end; None when the route has no horizontal extent there."""
    p = _point_at(points, s, at)[:2]
    h = float(np.interp(at, s, sh))
    for target in (min(h + ahead_cells, sh[-1]), max(h - ahead_cells, 0.0)):
        q = np.array([np.interp(target, sh, points[:, 0]), np.interp(target, sh, points[:, 1])])
        d = (q - p) if target >= h else (p - q)
        n = float(np.linalg.norm(d))
        if n > 0.5:
            return d / n
    return None


def _turn_towards(current: np.ndarray, target: np.ndarray | None, max_turn_rad: float) -> np.ndarray:
    """``current`` (unit x-y) turned towards ``target`` by at most ``max_turn_rad``."""
    if target is None:
        return current
    a = np.arctan2(current[1], current[0])
    delta = (np.arctan2(target[1], target[0]) - a + np.pi) % (2 * np.pi) - np.pi
    a += float(np.clip(delta, -max_turn_rad, max_turn_rad))
    return np.array([np.cos(a), np.sin(a)])


def w_params(params: FormationParams, leader: bool) -> FM2Params:
    """The FM² settings of a vehicle's ``W_i``: the leader's carry the flight level (Algorithm 1's
    exponents), a follower's do not (its level comes from its partial goals)."""
    return params.fm2 if leader or params.fm2.flight_level is None else replace(params.fm2, flight_level=None)


class _Maps:
    """What every cycle reuses: the terrain distance map, the free-cell lookup, the level band."""

    def __init__(self, grid: Grid, params: FormationParams, terrain: Grid) -> None:
        self.grid = grid          # terrain plus the clearance layers: what the vehicles plan in
        self.terrain = terrain    # the terrain itself: heights above ground are measured on it
        self.params = params
        self.terrain_d_m = distance_to_obstacles_m(grid.occupied, grid.cell_m)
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
        self.idx = np.indices(grid.shape, dtype=np.float32)

    def speed(self, d_m: np.ndarray, occupied: np.ndarray, window, leader: bool = True) -> np.ndarray:
        """``W`` of the window for the leader or a follower (see :func:`w_params`)."""
        fm2 = w_params(self.params, leader)
        band = self.band[window] if fm2.flight_level is not None else None
        return speed_from_distance(d_m, occupied, fm2, float(fm2.saturation_m), band)

    def nearest_free(self, cell: np.ndarray, taken: np.ndarray, keep_from: np.ndarray, radius: float) -> np.ndarray:
        """``cell`` clamped into the map, then moved to the nearest cell that is free, not ``taken``
        (cells ``(m, 3)``) and not closer than ``radius`` to any of ``keep_from`` (cells ``(k, 3)``).
        Only the boxes searched are built, so the cost does not grow with the map."""
        occupied = self.grid.occupied
        c = np.clip(np.rint(cell).astype(int), 0, self.shape - 1)
        taken = np.asarray(taken, dtype=int).reshape(-1, 3)
        keep_from = np.asarray(keep_from, dtype=int).reshape(-1, 3)
        for r in range(int(self.shape.max())):
            lo, hi = np.maximum(c - r, 0), np.minimum(c + r + 1, self.shape)
            box = occupied[lo[0]:hi[0], lo[1]:hi[1], lo[2]:hi[2]].copy()
            for p in taken[np.all((taken >= lo) & (taken < hi), axis=1)]:
                box[tuple(p - lo)] = True
            # balls whose cells can fall in the box: centre within radius of it
            gap = np.maximum(np.maximum(lo - keep_from, keep_from - (hi - 1)), 0)
            for p in keep_from[np.sum(gap * gap, axis=1) < radius * radius]:
                _block_ball(box, p - lo, radius)
            if r == 0 and not box[0, 0, 0]:
                return c
            free = np.argwhere(~box)
            if len(free):
                cand = free + lo
                return cand[np.argmin(np.linalg.norm(cand - c, axis=1))]
        raise FormationError(f"no free cell near {tuple(c)}")


def _block_ball(mask: np.ndarray, centre: np.ndarray, radius: float) -> None:
    """Set the cells of ``mask`` closer than ``radius`` to ``centre`` (in place; the centre may lie
    outside the mask)."""
    c = np.asarray(centre, dtype=int)
    r = int(np.ceil(radius))
    lo, hi = np.maximum(c - r, 0), np.minimum(c + r + 1, mask.shape)
    if np.any(lo >= hi):
        return
    ii, jj, kk = np.ogrid[lo[0]:hi[0], lo[1]:hi[1], lo[2]:hi[2]]
    mask[lo[0]:hi[0], lo[1]:hi[1], lo[2]:hi[2]] |= (ii - c[0]) ** 2 + (jj - c[1]) ** 2 + (kk - c[2]) ** 2 < radius ** 2


def _window(lo_pts: np.ndarray, margin: int, shape: np.ndarray) -> tuple[slice, slice, slice]:
    # half the margin vertically: partial paths are short in height (climb and descent limits)
    m = np.array([margin, margin, max(2, (margin + 1) // 2)])
    lo = np.maximum(np.floor(lo_pts.min(axis=0)).astype(int) - m, 0)
    hi = np.minimum(np.ceil(lo_pts.max(axis=0)).astype(int) + m + 1, shape)
    return tuple(slice(int(a), int(b)) for a, b in zip(lo, hi))  # type: ignore[return-value]


def _touches_edge(pts_local: np.ndarray, lo: np.ndarray, win_shape, map_shape: np.ndarray) -> bool:
    """True when a path comes within a cell of a window face that is not the map's own edge."""
    hi = np.array(win_shape) - 1
    for axis in range(3):
        if lo[axis] > 0 and pts_local[:, axis].min() <= 1.0:
            return True
        if lo[axis] + hi[axis] < map_shape[axis] - 1 and pts_local[:, axis].max() >= hi[axis] - 1.0:
            return True
    return False


def _nearest_other_sq(maps: _Maps, win, others: np.ndarray) -> np.ndarray:
    """Squared distance in cells from each cell of the window to the nearest other vehicle's cell
    (inf without others): exact, as the EDT of their cells gives it."""
    pts = maps.idx[(slice(None),) + win]
    best = np.full(pts.shape[1:], np.inf, dtype=np.float64)
    for o in others:
        np.minimum(best, (pts[0] - o[0]) ** 2 + (pts[1] - o[1]) ** 2 + (pts[2] - o[2]) ** 2, out=best)
    return best


def _keep_out(maps: _Maps, win, near_sq: np.ndarray, start: np.ndarray, radius: float) -> np.ndarray:
    """Bool mask of the window: cells closer than ``radius`` to another vehicle (``near_sq`` from
    :func:`_nearest_other_sq`), except those within a cell of ``start`` so that a vehicle already too
    close can still move away."""
    if radius <= 0:
        return np.zeros(near_sq.shape, dtype=bool)
    pts = maps.idx[(slice(None),) + win]
    near_start = (pts[0] - start[0]) ** 2 + (pts[1] - start[1]) ** 2 + (pts[2] - start[2]) ** 2 <= 1.0
    return (near_sq < radius * radius) & ~near_start


def _partial_path(maps: _Maps, me: int, cells: np.ndarray, start: np.ndarray, goal: np.ndarray,
                  engine: Engine, margin: int, keep_out_cells: float = 0.0, leader: bool = True) -> np.ndarray:
    """Gradient descent from ``start`` to ``goal`` (index space) on ``T_me``: ``W_me`` has the other
    vehicles as point obstacles (as the paper), and the march and the descent also keep out of the
    cells closer than ``keep_out_cells`` to them (the safe distance, kept by construction)."""
    grid = maps.grid
    others = np.delete(cells, me, axis=0)
    full = tuple(slice(0, int(n)) for n in maps.shape)
    while True:
        if engine is Engine.FAITHFUL:
            win = full
        else:
            win = _window(np.vstack([start, goal]), margin, maps.shape)
        lo = np.array([s.start for s in win])
        hi = np.array([s.stop for s in win])
        occ = grid.occupied[win].copy()
        inside = others[np.all((others >= lo) & (others < hi), axis=1)]
        occ[tuple((inside - lo).T)] = True
        # only vehicles within reach of the window change it: beyond the saturation distance W is
        # full anyway, and the keep-out is shorter
        gap = np.maximum(np.maximum(lo - others, others - (hi - 1)), 0)
        reach = max(maps.saturation_cells, keep_out_cells) + 1.0
        near_sq = _nearest_other_sq(maps, win, others[np.sum(gap * gap, axis=1) < reach * reach])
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
        if np.isfinite(t[tuple(np.rint(s_local).astype(int))]):
            try:
                pts_local = descend(t, Grid(blocked, grid.cell_m), s_local, np.rint(goal) - lo)
                if win == full or not _touches_edge(pts_local, lo, occ.shape, maps.shape):
                    return pts_local + lo
                # the path runs along the window's edge: a better way may lie outside, widen
            except DescentStuck:
                if win == full:
                    raise
        elif win == full:
            raise _Unreachable(f"at {_fmt(start)} cannot reach its partial goal {_fmt(np.rint(goal))}")
        margin *= 2  # the window cut the way off: widen it


def _segment_free(occupied: np.ndarray, a: np.ndarray, b: np.ndarray) -> bool:
    n = max(2, int(np.ceil(np.linalg.norm(b - a) / 0.25)) + 1)
    pts = np.rint(a[None, :] + np.linspace(0.0, 1.0, n)[:, None] * (b - a)[None, :]).astype(int)
    pts = np.clip(pts, 0, np.array(occupied.shape) - 1)
    return not occupied[pts[:, 0], pts[:, 1], pts[:, 2]].any()


def _advance(path: np.ndarray, max_step: float, max_climb: float, max_descent: float, occupied: np.ndarray) -> np.ndarray:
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
    p = _point_at(path, arc_length(path), max_step)
    p[2] = np.clip(p[2], start[2] - max_descent, start[2] + max_climb)
    return p if _segment_free(occupied, start, p) else start.copy()


def _names(shape: Shape) -> list[str]:
    names = ["leader"] if shape.has_leader else []
    return names + [f"{'vehicle' if not shape.has_leader else 'follower'} {k + 1}" for k in range(shape.n_followers)]


def plan_formation(grid: Grid, start_ijk, goal_ijk, params: FormationParams, progress=None,
                   only_cycles: int | None = None) -> FormationPlan:
    """Plan the whole formation flight from the leader's start to its goal.

    The followers start at their nominal places about the leader's start (snapped to free cells).
    ``progress(cycle, fraction_done)`` is called after each cycle when given. ``only_cycles`` stops
    after that many cycles (to time them) and returns the plan so far, without trajectories.
    Raises FormationError (when, where, which vehicles) instead of returning an unsafe plan.
    """
    params.validate()
    shape = params.shape
    terrain = grid
    grid = clearance_grid(grid, params.min_clearance_cells)
    for name, p in (("start", start_ijk), ("goal", goal_ijk)):
        if terrain.contains(p) and terrain.is_free(p) and not grid.is_free(p):
            raise FormationError(f"{name} {tuple(p)} is closer to the terrain than the "
                                 f"{params.min_clearance_cells:g}-cell clearance")
    t0 = time.perf_counter()
    route = plan(grid, start_ijk, goal_ijk, params.fm2).path.points_ijk
    route_s = time.perf_counter() - t0
    _check_fits(grid, shape)
    maps = _Maps(grid, params, terrain)
    s = arc_length(route)
    cell = grid.cell_m
    step_leader = params.leader_speed_mps * params.cycle_s / cell
    lim = params.limits
    max_step = lim.max_speed_mps * params.cycle_s / cell
    max_climb = lim.max_climb_mps * params.cycle_s / cell
    max_descent = lim.max_descent_mps * params.cycle_s / cell
    max_dstep = lim.max_accel_mps2 * params.cycle_s ** 2 / cell  # change of a cycle's advance
    names = _names(shape)
    n = shape.n_vehicles
    lead = 0 if shape.has_leader else None
    fol = np.arange(1, n) if shape.has_leader else np.arange(n)
    keep_radius = params.safe_distance_cells + 1.0  # partial goals and paths stay this far from the other vehicles

    def goals_for(leader_pos: np.ndarray, v: np.ndarray, b: np.ndarray, taken: list,
                  current: np.ndarray) -> np.ndarray:
        xy = shape.partial_goals_xy(leader_pos[:2], v, b)
        out = np.empty((len(fol), 3))
        for k in range(len(fol)):
            x, y = xy[k]
            if params.fm2.flight_level is not None:
                ci = np.clip(np.rint([x, y]).astype(int), 0, maps.shape[:2] - 1)
                if maps.level_column is not None and not maps.level_fits[ci[0], ci[1]]:
                    # terrain + level is above the map's top here: the nearest column where the
                    # level fits under it (the goal stays at the flight level, the shape gives way)
                    ci = maps.level_column[:, ci[0], ci[1]]
                    x, y = float(ci[0]), float(ci[1])
                z = terrain.surface[ci[0], ci[1]] + params.fm2.flight_level.level_cells
            else:
                z = leader_pos[2]
            z += shape.offsets_cells[k, 2]
            # never a goal within the safe distance of another vehicle
            others = np.delete(current, fol[k], axis=0) if len(current) else current
            out[k] = maps.nearest_free(np.array([x, y, z]), np.array(taken), others, keep_radius)
            taken.append(out[k].astype(int))
        return out

    # The formation's heading v: toward the route a formation-size ahead (the formation cannot follow
    # bends smaller than itself), turned no faster than the farthest follower can swing round with
    # the speed it has beyond the leader's.
    sh = horizontal_arc_length(route)
    ahead = max(4.0, shape.width_cells())
    reach = float(np.max(np.linalg.norm(shape.offsets_cells[:, :2], axis=1))) if shape.n_followers else 0.0
    spare = max_step - step_leader
    max_turn = spare / reach if reach > 0 and spare > 0 else np.pi
    at = 0.0
    first = heading_ahead_xy(route, s, sh, at, ahead)
    heading = first if first is not None else np.array([1.0, 0.0])
    # initial positions: leader at its start, followers at their nominal places
    positions = np.zeros((n, 3))
    leader_pos = route[0].copy()
    if lead is not None:
        positions[lead] = leader_pos
    taken = [np.rint(leader_pos).astype(int)] if lead is not None else []
    positions[fol] = goals_for(leader_pos, heading, np.ones(len(fol)), taken, np.zeros((0, 3), int))
    initial = positions.copy()
    _check_separation(initial, names, 0, 0.0, params.safe_distance_cells)
    cycles: list[CycleRecord] = []
    last_step = np.zeros(n)
    settle = 0  # cycles since the leader's partial goal reached the route's end
    for c in range(params.max_cycles):
        tc = time.perf_counter()
        at = min(at + step_leader, s[-1])
        route_goal = _point_at(route, s, at)
        heading = _turn_towards(heading, heading_ahead_xy(route, s, sh, at, ahead), max_turn)
        cells = np.rint(positions).astype(int)
        # B at each follower's own position, from its W_i (terrain and the other vehicles)
        near = _pairwise(cells.astype(float))
        np.fill_diagonal(near, np.inf)
        d = np.minimum(maps.terrain_d_m[tuple(cells[fol].T)], near[fol].min(axis=1) * cell)
        b = 2.0 - np.minimum(d, params.fm2.saturation_m) / params.fm2.saturation_m
        taken = [cells[lead]] if lead is not None else []
        goals = np.zeros((n, 3))
        if lead is not None:
            goals[lead] = maps.nearest_free(route_goal, np.zeros((0, 3), int), cells[fol], keep_radius)
        # a swarm's virtual leader is its route goal
        goals[fol] = goals_for(route_goal if lead is None else positions[lead], heading, b, taken, cells)
        new = positions.copy()
        for i in range(n):
            if np.linalg.norm(goals[i] - positions[i]) < 0.5:
                new[i] = goals[i]
                last_step[i] = 0.0
                continue
            try:
                path = _partial_path(maps, i, cells, positions[i], goals[i], params.engine,
                                     params.window_margin_cells, keep_radius, leader=i == lead)
            except _Unreachable as e:
                raise FormationError(f"cycle {c + 1} (t = {(c + 1) * params.cycle_s:.0f} s): {names[i]} {e} "
                                     f"(terrain and the other vehicles' safe distance close the way)") from None
            step = min(max_step, last_step[i] + max_dstep)
            new[i] = _advance(path, step, max_climb, max_descent, grid.occupied)
            last_step[i] = float(np.linalg.norm(new[i] - positions[i]))
        positions = new
        rec = _record(maps, params, c + 1, positions, goals, b, route_goal, heading, fol, lead,
                      time.perf_counter() - tc, names)
        cycles.append(rec)
        if progress is not None:
            progress(c + 1, at / s[-1] if s[-1] > 0 else 1.0)
        gaps = np.linalg.norm(positions - goals, axis=1)
        if at >= s[-1] and np.all(gaps < 1.0):
            break
        if at >= s[-1]:
            settle += 1
            if settle > SETTLE_CYCLES:
                k = int(np.argmax(gaps))
                raise FormationError(f"cycle {c + 1} (t = {(c + 1) * params.cycle_s:.0f} s): the leader's route ended "
                                     f"{SETTLE_CYCLES} cycles ago but {names[k]} at {_fmt(positions[k])} is still "
                                     f"{gaps[k]:.1f} cells from its place {_fmt(goals[k])}")
        if only_cycles is not None and len(cycles) >= only_cycles:
            return FormationPlan(terrain, params, route, initial, cycles, names, route_seconds=route_s)
    else:
        raise FormationError(f"the formation did not reach the goal in {params.max_cycles} cycles")
    result = FormationPlan(terrain, params, route, initial, cycles, names, route_seconds=route_s)
    return replace(result, trajectories=trajectories_from_cycles(result))


def vehicle_speed_map(fp: FormationPlan, cycle_index: int, vehicle: int) -> np.ndarray:
    """``W_i`` of ``vehicle`` at the start of cycle ``cycle_index`` (whole map; for figures)."""
    from planner.fm2 import velocity_map

    params = fp.params
    grid = clearance_grid(fp.grid, params.min_clearance_cells)
    before = fp.initial_positions if cycle_index == 0 else fp.cycles[cycle_index - 1].positions
    extra = np.zeros(grid.shape, dtype=bool)
    for k, p in enumerate(np.rint(before).astype(int)):
        if k != vehicle:
            extra[tuple(p)] = True
    return velocity_map(grid.with_obstacles(extra), w_params(params, params.shape.has_leader and vehicle == 0))


def _record(maps: _Maps, params: FormationParams, cycle: int, positions, goals, b, route_goal, heading,
            fol, lead, seconds: float, names) -> CycleRecord:
    grid = maps.grid
    t = cycle * params.cycle_s
    min_sep = _check_separation(positions, names, cycle, t, params.safe_distance_cells)
    cells = np.clip(np.rint(positions).astype(int), 0, np.array(grid.shape) - 1)
    hag = positions[:, 2] - maps.terrain.surface[cells[:, 0], cells[:, 1]]
    clear = [float(maps.terrain_d_m[tuple(c)]) / grid.cell_m for c in cells]
    worst = int(np.argmin(hag))
    if hag[worst] < params.min_clearance_cells - 1e-6:
        raise FormationError(f"cycle {cycle} (t = {t:.0f} s): {names[worst]} only {hag[worst]:.2f} cells above the "
                             f"terrain at {_fmt(positions[worst])} (need "
                             f"{params.min_clearance_cells:g})")
    # formation error: followers against the ideal shape (B = 1) about the leader (or virtual leader)
    ref = positions[lead] if lead is not None else route_goal
    ideal = params.shape.partial_goals_xy(ref[:2], heading, np.ones(len(fol)))
    err = float(np.mean(np.linalg.norm(positions[fol, :2] - ideal, axis=1))) if len(fol) else 0.0
    return CycleRecord(t, positions.copy(), goals.copy(), b.copy(), heading.copy(), err, float(min_sep),
                       float(min(clear)), hag, seconds)


def _check_fits(grid: Grid, shape: Shape) -> None:
    width = shape.width_cells()
    span = min(grid.shape[0], grid.shape[1])
    if width >= span:
        raise FormationError(f"the formation ({width:.1f} cells across with B up to 2) is wider than the map "
                             f"({grid.shape[0]} x {grid.shape[1]} cells)")


def trajectories_from_cycles(fp: FormationPlan, sample_s: float = 0.1) -> list[Trajectory]:
    """Time-stamped samples per vehicle in ENU metres: the positions at the cycle times (t = 0 the
    initial places) joined by straight segments, then smoothed twice by a moving average one cycle
    long, so that velocity is continuous and each cycle's change of speed is spread over a cycle
    (acceleration about ``max_accel``); the vehicle starts and ends at rest. Velocities are the
    derivative of the smoothed positions."""
    grid = fp.grid
    dt = fp.params.cycle_s
    pos = np.concatenate([[fp.initial_positions], fp.positions])  # (C + 1, n, 3) index space
    enu = grid.index_to_enu(pos.reshape(-1, 3)).reshape(pos.shape)
    times = np.arange(len(pos)) * dt
    width = max(1, int(round(dt / sample_s)))
    pad = 2 * width
    ts = np.arange(-pad * sample_s, times[-1] + pad * sample_s + 1e-9, sample_s)
    lin = np.stack([np.stack([np.interp(ts, times, enu[:, i, a]) for a in range(3)], axis=1)
                    for i in range(pos.shape[1])])  # (n, T, 3), held at the ends
    kernel = np.ones(width) / width
    smooth = lin
    for _ in range(2):
        padded = np.concatenate([np.repeat(smooth[:, :1], width, axis=1), smooth,
                                 np.repeat(smooth[:, -1:], width, axis=1)], axis=1)
        smooth = np.stack([np.stack([np.convolve(padded[i, :, a], kernel, mode="same")[width:-width]
                                     for a in range(3)], axis=1) for i in range(len(padded))])
    vel = np.gradient(smooth, sample_s, axis=1)
    t = ts - ts[0]
    return [Trajectory(t, smooth[i], vel[i]) for i in range(len(smooth))]
