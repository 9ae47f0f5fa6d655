"""Fast Marching Square (FM²): velocity map, adjustment exponent, flight level, arrival time, the plan
(its path: :mod:`planner.descent`).

Paper-notes, "FM²": ``W`` is the distance to the nearest obstacle, saturated at a distance in
metres and rescaled into ``[0, 1]``, raised to ``alpha``; ``T`` is the arrival time of a wave
from the goal over ``W`` with obstacles masked; the path is a gradient descent on ``T`` from the
start.

Paper-notes, "Flight-level constraint": Algorithm 1 is implemented as the general operation
(level cells ``W ** p1``, the rest ``W ** p2``). The paper's literal ``(p1, p2) = (1, 0.5)``
lightens the off-level cells and so cannot hold the level; our reading scales ``W`` into
``[0, w_max]`` first (headroom, so that cells at full speed can be darkened too), treats the
level as a band of ``+-band_cells`` around ``L_w + Surface(i, j)``, and defaults to ``p1 < p2``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.corridor import ATTEMPTS as CORRIDOR_ATTEMPTS
from planner.corridor import corridor_time, touches_wall
from planner.descent import Blocked, DescentStuck, descend
from planner.eikonal import distance_to_obstacles_m, travel_time
from planner.errors import PlanningError
from planner.grid import Grid
from planner.path import Path

#: Default saturation distance: beyond 10 cells of 15 m from terrain the speed is full. Without
#: saturation the farthest corner of the map sets the scale and the path is drawn to the sky.
DEFAULT_SATURATION_M = 150.0

#: Least speed of a free cell (see :func:`velocity_map`).
MIN_SPEED = 1e-6


@dataclass(frozen=True)
class FlightLevel:
    """Algorithm 1's flight level, as this project reads it (see the module docstring).

    Attributes:
        level_cells: ``L_w``, cells above ``Surface(i, j)``.
        p1: exponent of the level cells.
        p2: exponent of every other free cell.
        band_cells: half-width of the level band in cells (0 is the paper's single layer).
        w_max: ``W`` is scaled into ``[0, w_max]`` before the exponents (1 is the paper's literal).
    """

    level_cells: int
    p1: float = 1.0
    p2: float = 6.0
    band_cells: int = 1
    w_max: float = 0.5

    @classmethod
    def paper_literal(cls, level_cells: int) -> "FlightLevel":
        """The paper's Case 2 as printed: ``(p1, p2) = (1, 0.5)``, one layer, no headroom."""
        return cls(level_cells, p1=1.0, p2=0.5, band_cells=0, w_max=1.0)

    def validate(self) -> None:
        """Raise :class:`PlanningError` on exponents or values that make no sense."""
        if not (self.p1 > 0 and self.p2 > 0 and np.isfinite(self.p1) and np.isfinite(self.p2)):
            raise PlanningError(f"flight-level exponents must be > 0, got p1={self.p1}, p2={self.p2}")
        if self.level_cells < 1:
            raise PlanningError(f"flight level must be at least 1 cell above ground, got {self.level_cells}")
        if self.band_cells < 0:
            raise PlanningError(f"flight-level band must be >= 0 cells, got {self.band_cells}")
        if not 0 < self.w_max <= 1:
            raise PlanningError(f"w_max must lie in (0, 1], got {self.w_max}")


@dataclass(frozen=True)
class FM2Params:
    """Parameters of one FM² plan.

    Attributes:
        alpha: adjustment exponent of ``W`` (> 1 keeps further from obstacles, < 1 smoother).
        saturation_m: distance in metres beyond which the speed is full; None for the paper's
            unsaturated rescale (the largest distance in the map is speed 1).
        flight_level: Algorithm 1's constraint, or None.
        order: finite-difference order of the arrival-time march (1 or 2).
        corridor: march only the near-optimal corridor a coarse plan finds (:mod:`planner.corridor`);
            False marches the whole map.
    """

    alpha: float = 1.0
    saturation_m: float | None = DEFAULT_SATURATION_M
    flight_level: FlightLevel | None = None
    order: int = 2
    corridor: bool = True

    def validate(self) -> None:
        """Raise :class:`PlanningError` on bad values."""
        if not (np.isfinite(self.alpha) and self.alpha > 0):
            raise PlanningError(f"adjustment exponent alpha must be > 0, got {self.alpha}")
        if self.saturation_m is not None and not (np.isfinite(self.saturation_m) and self.saturation_m > 0):
            raise PlanningError(f"saturation distance must be > 0 m, got {self.saturation_m}")
        if self.order not in (1, 2):
            raise PlanningError(f"march order must be 1 or 2, got {self.order}")
        if self.flight_level is not None:
            self.flight_level.validate()

    def check_grid(self, grid: Grid) -> None:
        """Raise :class:`PlanningError` when these parameters make no sense on ``grid``: a saturation
        distance under one cell gives every free cell full speed, and the path would graze the ground."""
        if self.saturation_m is not None and self.saturation_m < grid.cell_m:
            raise PlanningError(f"saturation distance {self.saturation_m:g} m is less than one cell "
                                f"({grid.cell_m:g} m): the path would graze the ground")


def velocity_map(grid: Grid, params: FM2Params = FM2Params(), distance_m: np.ndarray | None = None) -> np.ndarray:
    """``W``: float array shape ``(nx, ny, nz)``, 0 at obstacles, up to 1 (or ``w_max``) in free space.

    ``distance_m`` may pass a distance map already computed for ``grid.occupied``.
    """
    params.check_grid(grid)
    d = distance_to_obstacles_m(grid.occupied, grid.cell_m) if distance_m is None else distance_m
    scale = params.saturation_m
    if scale is None:
        finite = d[np.isfinite(d)]
        scale = float(finite.max()) if finite.size else 1.0
    band = flight_level_mask(grid, params.flight_level) if params.flight_level is not None else None
    return speed_from_distance(d, grid.occupied, params, scale, band)


def speed_from_distance(distance_m: np.ndarray, occupied: np.ndarray, params: FM2Params, scale_m: float,
                        level_band: np.ndarray | None = None) -> np.ndarray:
    """``W`` of any box of cells from its distances to obstacles: ``min(d, scale) / scale``, then
    ``alpha``, then Algorithm 1 where ``level_band`` (bool, same shape) marks the level cells.

    The one formula for ``W``: whole maps (``velocity_map``) and the formation's windows share it.
    """
    w = np.minimum(distance_m, scale_m)
    w /= scale_m
    if params.alpha != 1.0:
        np.power(w, params.alpha, out=w)
    if params.flight_level is not None:
        w = _level_exponents(w, level_band, params.flight_level)
    # scikit-fmm loses its way below ~1e-7 (NaN times, or "no zero contour"), and a contrast
    # beyond a million says nothing more, so free cells keep at least MIN_SPEED.
    np.maximum(w, MIN_SPEED, out=w, where=~occupied)
    return w


def flight_level_mask(grid: Grid, level: FlightLevel) -> np.ndarray:
    """Bool array shape ``(nx, ny, nz)``: cells with ``|k - (L_w + Surface(i, j))| <= band_cells``."""
    k = np.arange(grid.shape[2])[None, None, :]
    target = grid.surface[:, :, None] + level.level_cells
    return np.abs(k - target) <= level.band_cells


def _level_exponents(w: np.ndarray, band: np.ndarray, level: FlightLevel) -> np.ndarray:
    scaled = w * level.w_max if level.w_max != 1.0 else w
    out = np.power(scaled, level.p2)
    out[band] = np.power(scaled[band], level.p1)
    return out


def arrival_time(w: np.ndarray, grid: Grid, goal_ijk, order: int = 2) -> np.ndarray:
    """``T`` from the goal over speed ``w``; float shape ``(nx, ny, nz)``, inf where unreachable."""
    return travel_time(w, tuple(int(v) for v in goal_ijk), grid.cell_m, w <= 0, order=order)


def check_endpoints(grid: Grid, start_ijk, goal_ijk) -> None:
    """Raise :class:`PlanningError` unless start and goal are distinct free cells inside the grid."""
    for name, ijk in (("start", start_ijk), ("goal", goal_ijk)):
        if len(ijk) != 3:
            raise PlanningError(f"{name} must have three indices i,j,k, got {ijk}")
        if not grid.contains(ijk):
            raise PlanningError(f"{name} {tuple(ijk)} is outside the grid of {grid.shape} cells")
        if grid.occupied[tuple(int(v) for v in ijk)]:
            i, j, _ = ijk
            raise PlanningError(
                f"{name} {tuple(ijk)} is inside terrain (ground at this column reaches k={grid.surface_at(i, j)})"
            )
    if tuple(start_ijk) == tuple(goal_ijk):
        raise PlanningError(f"start and goal are the same cell {tuple(start_ijk)}")


@dataclass(frozen=True)
class FM2Result:
    """One FM² plan: the path with the maps that made it.

    Attributes:
        path: the planned path.
        w: velocity map, float ``(nx, ny, nz)``.
        t: arrival time from the goal, float ``(nx, ny, nz)``, inf where unreachable (and outside the
            corridor when the plan marched one).
        params: the parameters used.
        corridor_share: the share of the grid's cells the march covered (1: the whole map).
    """

    path: Path
    w: np.ndarray
    t: np.ndarray
    params: FM2Params
    corridor_share: float = 1.0


def plan(grid: Grid, start_ijk, goal_ijk, params: FM2Params = FM2Params(),
         distance_m: np.ndarray | None = None) -> FM2Result:
    """Plan the FM² path from ``start_ijk`` to ``goal_ijk`` (integer cells) over ``grid`` (``distance_m``: its
    distance map, when the caller has it: :func:`velocity_map`)."""
    params.validate()
    check_endpoints(grid, start_ijk, goal_ijk)
    w = velocity_map(grid, params, distance_m)
    for slack, grow in CORRIDOR_ATTEMPTS if params.corridor else ():
        found = corridor_time(w, grid.occupied, start_ijk, goal_ijk, grid.cell_m, params.order, slack, grow)
        if found is None:
            break
        t, blocked, vouched = found
        if not vouched and params.flight_level is None:
            # slower than the coarse grid vouches for: a wider corridor, then the whole map. (Not with a flight
            # level: its one-cell band makes each coarse block as fast as its band cell, 1.39x too fast on the
            # paper's grid, and no corridor would ever be vouched for.)
            continue
        try:
            points = descend(t, Blocked(blocked), start_ijk, goal_ijk)
        except DescentStuck:
            break  # the whole map below, with its own fall-back
        if not touches_wall(points, blocked, grid.occupied):
            return FM2Result(Path(points, grid), w, t, params, float((~blocked).sum() / (~grid.occupied).sum()))
    t = arrival_time(w, grid, goal_ijk, params.order)
    if not np.isfinite(t[tuple(start_ijk)]):
        raise PlanningError(f"goal {tuple(goal_ijk)} cannot be reached from start {tuple(start_ijk)}: it is enclosed")
    try:
        points = descend(t, grid, start_ijk, goal_ijk)
    except DescentStuck:
        if params.order == 1:
            raise
        # A second-order march can leave a cell with no lower neighbour under extreme contrast;
        # a first-order march cannot (each update exceeds the neighbours it used), so replan on it.
        t = arrival_time(w, grid, goal_ijk, order=1)
        points = descend(t, grid, start_ijk, goal_ijk)
    return FM2Result(Path(points, grid), w, t, params)
