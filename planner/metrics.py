"""Measures of a path: length, clearance, smoothness and height above ground (flight level)."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy import ndimage

from planner.eikonal import distance_to_obstacles_m
from planner.grid import Grid


@dataclass(frozen=True)
class LevelStats:
    """How a path holds a flight level, start and goal transitions excluded.

    Attributes:
        level_cells: the level ``L_w`` in cells above ``Surface``.
        mean_cells: mean of ``k - Surface(i, j)`` over the judged part.
        worst_cells: the largest ``|k - Surface - L_w|`` over the judged part.
        share_within_1: share of the judged points within +-1 cell of the level.
        share_within_1_whole: the same over the whole path, transitions included.
        excluded_start_cells, excluded_goal_cells: horizontal track (cells) left out at each end:
            as long as the endpoint's height off the level (a 45-degree climb or descent).
        judged_points: how many points were judged.
    """

    level_cells: int
    mean_cells: float
    worst_cells: float
    share_within_1: float
    share_within_1_whole: float
    excluded_start_cells: float
    excluded_goal_cells: float
    judged_points: int


@dataclass(frozen=True)
class PathMetrics:
    """Measures of one path (metres unless named otherwise)."""

    length_m: float
    points: int
    min_clearance_m: float
    min_height_above_ground_m: float
    max_turn_rad_per_m: float
    mean_cells_above_ground: float
    min_cells_above_ground: float
    max_cells_above_ground: float
    level: LevelStats | None

    def to_dict(self) -> dict:
        """Plain dict for JSON."""
        return asdict(self)


def clearance_m(grid: Grid, points_ijk: np.ndarray, distance_m: np.ndarray | None = None) -> np.ndarray:
    """Distance in metres from each point to the nearest terrain cell's face, float shape ``(N,)``.

    Trilinear reading of the centre-to-centre distance map, less half a cell.
    """
    d = distance_to_obstacles_m(grid.occupied, grid.cell_m) if distance_m is None else distance_m
    vals = ndimage.map_coordinates(d, np.asarray(points_ijk, dtype=float).T, order=1, mode="nearest")
    return vals - grid.cell_m / 2


def max_turn_rad_per_m(points_m: np.ndarray) -> float:
    """Largest change of heading between successive segments divided by their mean length (rad/m)."""
    seg = np.diff(points_m, axis=0)
    lengths = np.linalg.norm(seg, axis=1)
    keep = lengths > 1e-9
    seg, lengths = seg[keep], lengths[keep]
    if len(seg) < 2:
        return 0.0
    unit = seg / lengths[:, None]
    cos = np.clip((unit[1:] * unit[:-1]).sum(axis=1), -1.0, 1.0)
    ang = np.arccos(cos)
    return float((ang / ((lengths[1:] + lengths[:-1]) / 2)).max())


def level_stats(grid: Grid, points_ijk: np.ndarray, level_cells: int) -> LevelStats:
    """:class:`LevelStats` of a path for level ``level_cells``."""
    p = np.asarray(points_ijk, dtype=float)
    agl = grid.cells_above_ground(p)
    off = agl - level_cells
    ex_start = abs(off[0])
    ex_goal = abs(off[-1])
    horiz_from_start = np.linalg.norm(p[:, :2] - p[0, :2], axis=1)
    horiz_from_goal = np.linalg.norm(p[:, :2] - p[-1, :2], axis=1)
    judged = (horiz_from_start >= ex_start) & (horiz_from_goal >= ex_goal)
    if not judged.any():
        judged = np.ones(len(p), bool)
    return LevelStats(
        level_cells=level_cells,
        mean_cells=float(agl[judged].mean()),
        worst_cells=float(np.abs(off[judged]).max()),
        share_within_1=float((np.abs(off[judged]) <= 1.0).mean()),
        share_within_1_whole=float((np.abs(off) <= 1.0).mean()),
        excluded_start_cells=float(ex_start),
        excluded_goal_cells=float(ex_goal),
        judged_points=int(judged.sum()),
    )


def path_metrics(grid: Grid, points_ijk: np.ndarray, level_cells: int | None = None) -> PathMetrics:
    """All measures of a path of index-space points ``(N, 3)`` over ``grid``."""
    p = np.asarray(points_ijk, dtype=float)
    pts_m = grid.index_to_enu(p)
    agl = grid.cells_above_ground(p)
    return PathMetrics(
        length_m=float(np.linalg.norm(np.diff(pts_m, axis=0), axis=1).sum()),
        points=len(p),
        min_clearance_m=float(clearance_m(grid, p).min()),
        min_height_above_ground_m=float((pts_m[:, 2] - grid.ground_top_m(p)).min()),
        max_turn_rad_per_m=max_turn_rad_per_m(pts_m),
        mean_cells_above_ground=float(agl.mean()),
        min_cells_above_ground=float(agl.min()),
        max_cells_above_ground=float(agl.max()),
        level=None if level_cells is None else level_stats(grid, p, level_cells),
    )


def pairwise_distances(points: np.ndarray) -> np.ndarray:
    """Distances between every two vehicles: points ``(..., n, 3)`` -> ``(..., n, n)`` (the diagonal 0).
    The one place separation is computed, for the planner's cycles and the flown samples alike."""
    p = np.asarray(points, dtype=float)
    return np.linalg.norm(p[..., :, None, :] - p[..., None, :, :], axis=-1)


#: Pairs of distances :func:`least_separation` holds at once (bounds its memory to some 100 MB).
SEPARATION_CHUNK_PAIRS = 4_000_000


def least_separation(points: np.ndarray, counted: np.ndarray | None = None) -> np.ndarray:
    """Least distance between any two vehicles: points ``(..., n, 3)`` -> ``(...)``; with ``counted``
    ``(..., n)`` only between vehicles both counted there (inf where fewer than two are)."""
    p = np.asarray(points, dtype=float)
    n = p.shape[-2]
    if n < 2:
        return np.full(p.shape[:-2], np.inf)
    lead = p.shape[:-2]
    flat = p.reshape(-1, n, 3)
    c = None if counted is None else np.broadcast_to(np.asarray(counted, dtype=bool), lead + (n,)).reshape(-1, n)
    iu = np.triu_indices(n, 1)
    out = np.empty(len(flat))
    step = max(1, SEPARATION_CHUNK_PAIRS // max(1, n * n))  # a hundred vehicles' 7000 samples were 1.6 GB at once
    for lo in range(0, len(flat), step):
        d = pairwise_distances(flat[lo:lo + step])
        if c is not None:
            cc = c[lo:lo + step]
            d = np.where(cc[:, :, None] & cc[:, None, :], d, np.inf)
        out[lo:lo + step] = d[:, iu[0], iu[1]].min(axis=-1)
    return out.reshape(lead)


def pairs_closer_than(points: np.ndarray, distance: float) -> list[tuple[int, int]]:
    """Every pair ``(a, b)``, ``a < b``, of ``points (n, 3)`` strictly closer than ``distance``, sorted; a k-d
    tree's, O(n log n) for vehicles spread apart."""
    from scipy.spatial import cKDTree

    p = np.asarray(points, dtype=float)
    if len(p) < 2 or not distance > 0:
        return []
    near = cKDTree(p).query_pairs(np.nextafter(distance, 0.0))  # query_pairs counts a pair at the distance itself
    return sorted((min(a, b), max(a, b)) for a, b in near)


def closest_pair(points: np.ndarray, counted: np.ndarray | None = None) -> tuple[float, int, int]:
    """``(distance, a, b)``: the two closest of ``points (n, 3)`` (only those ``counted (n,)``), or
    ``(inf, -1, -1)`` when fewer than two are; a k-d tree's nearest neighbours, O(n log n), for the watch of
    a hundred vehicles at every sample."""
    from scipy.spatial import cKDTree

    p = np.asarray(points, dtype=float)
    idx = np.arange(len(p)) if counted is None else np.flatnonzero(np.asarray(counted, dtype=bool))
    if len(idx) < 2:
        return float("inf"), -1, -1
    d, j = cKDTree(p[idx]).query(p[idx], k=2)
    i = int(np.argmin(d[:, 1]))
    other = j[i, 1] if j[i, 1] != i else j[i, 0]  # two at one spot: either may come first
    return float(d[i, 1]), int(idx[i]), int(idx[other])
