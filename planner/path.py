"""A planned path: index-space points and their ENU metres."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.grid import Grid


@dataclass(frozen=True)
class Path:
    """A geometric path over a grid.

    Attributes:
        points_ijk: float array shape ``(N, 3)``, index space ``(i, j, k)`` (integers at cell
            centres), from the start to the goal.
        grid: the grid the path was planned over.
    """

    points_ijk: np.ndarray
    grid: Grid

    @property
    def points_enu_m(self) -> np.ndarray:
        """ENU metres of the points, float shape ``(N, 3)`` (x east, y north, z up)."""
        return self.grid.index_to_enu(self.points_ijk)

    @property
    def length_m(self) -> float:
        """Length of the polyline in metres."""
        return float(np.linalg.norm(np.diff(self.points_ijk, axis=0), axis=1).sum() * self.grid.cell_m)
