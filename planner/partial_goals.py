"""The followers' partial goals of a cycle (pure): the shape's offsets about the leader in the frame
of the heading ``v``, the lateral one scaled by ``B``; with a flight level at the terrain under the
goal plus the level (moved to the nearest column where the level fits under the map's top); never
inside terrain, on a cell already taken, or within the safe distance of another vehicle."""

from __future__ import annotations

import numpy as np

from planner.formation_model import FormationParams
from planner.grid import Grid
from planner.partial_paths import CycleMaps


class PartialGoals:
    """Partial goals of the followers ``fol`` (row indices of the vehicles) over one formation plan."""

    def __init__(self, maps: CycleMaps, params: FormationParams, terrain: Grid, fol: np.ndarray,
                 keep_radius: float) -> None:
        self.maps, self.params, self.terrain, self.fol, self.keep_radius = maps, params, terrain, fol, keep_radius

    def _height(self, x: float, y: float, leader_z: float) -> tuple[float, float, float]:
        """(x, y, z) of a goal column: at the flight level above the terrain there, else the leader's height."""
        level = self.params.fm2.flight_level
        if level is None:
            return x, y, leader_z
        maps = self.maps
        ci = np.clip(np.rint([x, y]).astype(int), 0, maps.shape[:2] - 1)
        if maps.level_column is not None and not maps.level_fits[ci[0], ci[1]]:
            # terrain + level is above the map's top here: the nearest column where the level fits
            # under it (the goal stays at the flight level, the shape gives way)
            ci = maps.level_column[:, ci[0], ci[1]]
            x, y = float(ci[0]), float(ci[1])
        return x, y, float(self.terrain.surface[ci[0], ci[1]] + level.level_cells)

    def places(self, leader_pos: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The shape's nominal places (B = 1) about ``leader_pos`` facing ``v``: their x-y ``(n_followers, 2)``,
        and ``(n_followers, 3)`` where the partial goals would put them before any keeps them apart: on the
        map, and with a flight level in the nearest column where it fits, at its height."""
        shape = self.params.shape
        xy = shape.partial_goals_xy(np.asarray(leader_pos, float)[:2], v, np.ones(len(self.fol)))
        top = self.maps.shape - 1
        out = np.array([self._height(float(np.clip(x, 0, top[0])), float(np.clip(y, 0, top[1])), float(leader_pos[2]))
                        for x, y in xy])
        out[:, 2] = np.clip(out[:, 2] + shape.offsets_cells[:, 2], 0, top[2])
        return xy, out

    def for_followers(self, leader_pos: np.ndarray, v: np.ndarray, b: np.ndarray, taken: list,
                      current: np.ndarray) -> np.ndarray:
        """``(n_followers, 3)`` goals about ``leader_pos`` facing unit x-y ``v`` with ``B`` per follower;
        each goal's cell is appended to ``taken``; ``current`` are the vehicles' cells ``(n, 3)`` (may be
        empty) that the goals keep the safe distance from."""
        shape = self.params.shape
        xy = shape.partial_goals_xy(leader_pos[:2], v, b)
        out = np.empty((len(self.fol), 3))
        first = len(taken)
        cells = np.empty((first + len(self.fol), 3), dtype=np.int64)  # taken so far, then each goal's
        cells[:first] = np.reshape(taken, (-1, 3))
        for k in range(len(self.fol)):
            x, y, z = self._height(float(xy[k][0]), float(xy[k][1]), float(leader_pos[2]))
            z += shape.offsets_cells[k, 2]
            out[k] = self.maps.nearest_free(np.array([x, y, z]), cells[:first + k], current, self.keep_radius,
                                            skip=int(self.fol[k]) if len(current) else -1)
            cells[first + k] = out[k]
        taken.extend(cells[first:])
        return out
