"""Occupancy grids in a local ENU frame, built from heightmaps.

Paper-notes, "Grid and axes": index ``(i, j, k)`` runs along ENU ``(x, y, z)``; arrays are
``grid[i, j, k]`` with shape ``(nx, ny, nz)``; cell ``(i, j, k)`` covers ``[i, i+1) * cell_m`` and
so on from the origin, its centre at ``(i + 0.5) * cell_m``; layer ``k = 0`` is sea level and
``Surface(i, j)`` is the index of the highest terrain cell of the column.

Continuous positions in index space (``points_ijk``) put integer values at cell centres, so the
cell that holds a point is ``round(point)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from planner.errors import PlanningError

#: The most cells a grid may have: FM² keeps a few float arrays of the grid's size (8 bytes a cell each),
#: beyond it a plan would not fit a field computer's memory.
MAX_CELLS = 200_000_000


@dataclass(frozen=True)
class Grid:
    """A 3-D occupancy grid over terrain.

    Attributes:
        occupied: bool array, shape ``(nx, ny, nz)``, axis order ``(x east, y north, z up)``;
            True where the cell is terrain (or any other obstacle).
        cell_m: edge of a cubic cell in metres (> 0).
        origin_enu_m: ENU position in metres of the outer corner of cell ``(0, 0, 0)``.
    """

    occupied: np.ndarray
    cell_m: float
    origin_enu_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    _surface: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        occ = np.asarray(self.occupied)
        if occ.ndim != 3:
            raise PlanningError(f"occupancy grid must be 3-D (nx, ny, nz), got shape {occ.shape}")
        if occ.size == 0:
            raise PlanningError(f"occupancy grid is empty (shape {occ.shape})")
        if occ.size > MAX_CELLS:
            raise PlanningError(f"occupancy grid of {occ.size:,} cells: at most {MAX_CELLS:,}")
        if occ.dtype != bool:
            raise PlanningError(f"occupancy grid must hold booleans, got {occ.dtype}")
        if len(self.origin_enu_m) != 3 or not np.all(np.isfinite(self.origin_enu_m)):
            raise PlanningError(f"the grid's origin must be 3 finite ENU metres, got {self.origin_enu_m}")
        if not np.isfinite(self.cell_m) or self.cell_m <= 0:
            raise PlanningError(f"cell size must be a positive number of metres, got {self.cell_m}")
        occ = np.ascontiguousarray(occ, dtype=bool)
        occ.setflags(write=False)
        object.__setattr__(self, "occupied", occ)
        object.__setattr__(self, "cell_m", float(self.cell_m))
        object.__setattr__(self, "origin_enu_m", tuple(float(v) for v in self.origin_enu_m))
        nz = occ.shape[2]
        # Highest occupied layer per column; -1 where the column holds no terrain.
        top = nz - 1 - np.argmax(occ[:, :, ::-1], axis=2)
        surface = np.where(occ.any(axis=2), top, -1).astype(np.int32)
        surface.setflags(write=False)
        object.__setattr__(self, "_surface", surface)

    @property
    def shape(self) -> tuple[int, int, int]:
        """``(nx, ny, nz)`` in cells."""
        return tuple(self.occupied.shape)  # type: ignore[return-value]

    @property
    def surface(self) -> np.ndarray:
        """``Surface(i, j)``: int array shape ``(nx, ny)``, the highest terrain layer (-1 if none)."""
        return self._surface

    def surface_at(self, i: int, j: int) -> int:
        """``Surface(i, j)`` of the paper: the index of the highest terrain cell of column (i, j)."""
        return int(self._surface[i, j])

    def contains(self, ijk) -> bool:
        """True when the integer index ``ijk`` lies inside the grid."""
        return all(0 <= int(v) < n for v, n in zip(ijk, self.shape))

    def is_free(self, ijk) -> bool:
        """True when the integer index ``ijk`` is inside the grid and not an obstacle."""
        return self.contains(ijk) and not self.occupied[tuple(int(v) for v in ijk)]

    def index_to_enu(self, points_ijk) -> np.ndarray:
        """ENU metres of index-space points (integers are cell centres); shape ``(..., 3)``."""
        p = np.asarray(points_ijk, dtype=float)
        return np.asarray(self.origin_enu_m) + (p + 0.5) * self.cell_m

    def enu_to_index(self, points_enu_m) -> np.ndarray:
        """Index-space coordinates (float, integers at cell centres) of ENU points; shape ``(..., 3)``."""
        p = np.asarray(points_enu_m, dtype=float)
        return (p - np.asarray(self.origin_enu_m)) / self.cell_m - 0.5

    def enu_to_cell(self, points_enu_m) -> np.ndarray:
        """Integer index of the cell holding each ENU point; shape ``(..., 3)``."""
        return np.floor((np.asarray(points_enu_m, dtype=float) - np.asarray(self.origin_enu_m)) / self.cell_m).astype(int)

    def ground_top_m(self, points_ijk) -> np.ndarray:
        """Height (ENU z, metres) of the top face of the terrain under index-space points; shape ``(...)``."""
        p = np.asarray(points_ijk, dtype=float)
        i = np.clip(np.rint(p[..., 0]).astype(int), 0, self.shape[0] - 1)
        j = np.clip(np.rint(p[..., 1]).astype(int), 0, self.shape[1] - 1)
        return self.origin_enu_m[2] + (self._surface[i, j] + 1) * self.cell_m

    def cells_above_ground(self, points_ijk) -> np.ndarray:
        """``k - Surface(i, j)`` of index-space points (continuous in k); shape ``(...)``."""
        p = np.asarray(points_ijk, dtype=float)
        i = np.clip(np.rint(p[..., 0]).astype(int), 0, self.shape[0] - 1)
        j = np.clip(np.rint(p[..., 1]).astype(int), 0, self.shape[1] - 1)
        return p[..., 2] - self._surface[i, j]

    def with_obstacles(self, extra: np.ndarray) -> "Grid":
        """A copy with the cells of the bool mask ``extra`` (shape as the grid) also occupied. The
        terrain's ``Surface`` stays the terrain's: obstacles (a clearance layer, other vehicles) are not
        ground, and a flight level is measured from the ground."""
        out = Grid(self.occupied | extra, self.cell_m, self.origin_enu_m)
        object.__setattr__(out, "_surface", self._surface)
        return out


def grid_from_heightmap(
    ground_m: np.ndarray,
    cell_m: float,
    nz: int,
    origin_enu_m: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> Grid:
    """Build a 3-D grid from ground heights.

    Args:
        ground_m: float array shape ``(nx, ny)``: ground height in metres above the grid's floor
            (ENU z of the origin) at each column, x east first.
        cell_m: cell edge in metres.
        nz: number of layers.
        origin_enu_m: ENU of the corner of cell (0, 0, 0).

    A cell is terrain when its centre is at or below the ground; layer 0 (sea level) is always
    ground, so every column has ``Surface >= 0``.
    """
    if not np.isfinite(cell_m) or cell_m <= 0:
        raise PlanningError(f"cell size must be a positive number of metres, got {cell_m}")
    raw = np.asarray(ground_m)
    if raw.dtype.kind not in "iuf":
        raise PlanningError(f"heightmap must hold real numbers (metres), got {raw.dtype}")
    h = raw.astype(float)
    if h.ndim != 2 or h.size == 0:
        raise PlanningError(f"heightmap must be a non-empty 2-D array (nx, ny), got shape {h.shape}")
    if nz <= 0:
        raise PlanningError(f"grid needs at least one layer, got nz={nz}")
    if h.size * nz > MAX_CELLS:
        raise PlanningError(f"the grid would be {h.shape[0]} x {h.shape[1]} x {nz} = {h.size * nz:,} cells, "
                            f"more than {MAX_CELLS:,}: use fewer layers or larger cells")
    bad = ~np.isfinite(h)
    if bad.any():
        i, j = np.argwhere(bad)[0]
        raise PlanningError(f"heightmap has {int(bad.sum())} NaN/infinite heights (first at column i={i}, j={j})")
    top_m = nz * cell_m
    if h.min() < 0:
        i, j = np.unravel_index(np.argmin(h), h.shape)
        raise PlanningError(f"height {h[i, j]:.1f} m at column i={i}, j={j} is below the grid's floor (0 m)")
    if h.max() >= top_m - cell_m / 2:
        i, j = np.unravel_index(np.argmax(h), h.shape)
        raise PlanningError(
            f"height {h[i, j]:.1f} m at column i={i}, j={j} fills the grid's vertical extent "
            f"({nz} cells x {cell_m:g} m = {top_m:g} m)"
        )
    centres = (np.arange(nz) + 0.5) * cell_m
    occupied = centres[None, None, :] <= h[:, :, None]
    occupied[:, :, 0] = True
    return Grid(occupied, cell_m, origin_enu_m)
