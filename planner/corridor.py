"""A leader plan needs ``T`` only where its path can go: a coarse-to-fine corridor for the fine march.

On a grid ``factor`` times coarser (each coarse cell the mean speed of its block, blocked only where
the whole block is), two first-order marches give the arrival time from the goal ``Tg`` and from the
start ``Ts``. A coarse cell lies on a path no slower than the best one by a share ``slack`` exactly
when ``Tg + Ts <= (1 + slack) * T*`` (``T* = Tg(start)``); those cells, grown by ``grow_cells``
coarse cells, are the corridor. The fine march runs inside it only (everything else masked), and the
descent on it stays inside.

Why the path is the same: masking can only raise ``T``; on the whole-map optimal path, and on every
cell whose own optimal way to the goal stays in the corridor, ``T`` is unchanged. The coarse marches
put the fine optimum inside the corridor with margin (the slack and the growth cover the coarse
march's error). A path that comes within a cell of the corridor's wall (a cell only the corridor
blocks) is planned again in a wider corridor, then on the whole map; so is a corridor that does not
reach the start, and one whose time at the start is beyond the slack of the coarse best (the coarse
grid no longer vouches that the best way is inside: :func:`corridor_time`). ``fm2gcs bench planner`` measures the largest distance between the
corridor's path and the whole-map path on every grid it times.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from planner.eikonal import travel_time

#: Coarsening factor of the corridor's grid, and the least grid edge (cells) that gets it; smaller grids
#: are coarsened by 2 (a 4x block of a 20-layer grid misjudges routes that skim its ceiling).
FACTOR = 4
FACTOR_FROM_CELLS = 48
#: How much slower than the best coarse path a path in the corridor may be.
SLACK = 0.04
#: Coarse cells the near-optimal set is grown by.
GROW_CELLS = 2


def _coarse(a: np.ndarray, factor: int) -> np.ndarray:
    """Block maxima of ``a`` over ``factor``-cubes (the array padded with zeros to a multiple): each coarse
    cell as fast as its fastest fine cell, so a narrow fine way is never closed or slowed by the coarsening."""
    pad = [(0, (-n) % factor) for n in a.shape]
    p = np.pad(a, pad)
    nx, ny, nz = (n // factor for n in p.shape)
    return p.reshape(nx, factor, ny, factor, nz, factor).max(axis=(1, 3, 5))


def corridor_mask(w: np.ndarray, start_ijk, goal_ijk, cell_m: float, factor: int = FACTOR, slack: float = SLACK,
                  grow_cells: int = GROW_CELLS) -> np.ndarray | None:
    """Bool ``(nx, ny, nz)``: the fine cells of the near-optimal corridor from start to goal over speed
    ``w`` (0 at obstacles); None when the coarse grid finds no way (the caller marches the whole map)."""
    found = _corridor(w, start_ijk, goal_ijk, cell_m, factor, slack, grow_cells)
    return None if found is None else found[0]


def _corridor(w: np.ndarray, start_ijk, goal_ijk, cell_m: float, factor: int, slack: float,
              grow_cells: int) -> tuple[np.ndarray, float] | None:
    """(the corridor's mask, the coarse best time ``T*`` in s), or None (see :func:`corridor_mask`)."""
    wc = _coarse(w, factor)
    blocked_c = wc <= 0
    s = tuple(int(v) // factor for v in start_ijk)
    g = tuple(int(v) // factor for v in goal_ijk)
    if blocked_c[s] or blocked_c[g] or s == g:
        return None
    tg = travel_time(wc, g, cell_m * factor, blocked_c, order=1)
    t_star = tg[s]
    if not np.isfinite(t_star):
        return None
    ts = travel_time(wc, s, cell_m * factor, blocked_c, order=1)
    near = tg + ts <= (1.0 + slack) * t_star
    near = ndimage.binary_dilation(near, iterations=grow_cells) if grow_cells else near
    fine = near.repeat(factor, 0).repeat(factor, 1).repeat(factor, 2)
    return fine[: w.shape[0], : w.shape[1], : w.shape[2]], float(t_star)


#: (slack, grow) of each try: a path that touches the first corridor's wall gets a wider one, then the map.
ATTEMPTS = ((SLACK, GROW_CELLS), (3 * SLACK, 2 * GROW_CELLS))


def corridor_time(w: np.ndarray, occupied: np.ndarray, start_ijk, goal_ijk, cell_m: float, order: int = 2,
                  slack: float = SLACK, grow_cells: int = GROW_CELLS):
    """``(T, blocked, vouched)``: the fine arrival time from the goal inside the corridor (inf outside), the
    cells the descent must keep out of, and whether the corridor is sure to hold the whole map's best path;
    None when the corridor does not reach the start.

    Vouched when the corridor's time at the start is within the slack of the coarse best time ``T*``: the
    coarse grid is the faster (each block as fast as its fastest cell), so the whole map's best path, no
    slower than the corridor's, is within the slack on the coarse grid too, and every cell of it is in the
    near-optimal set. A corridor slower than that may have missed a better way elsewhere (a random hill
    field had one 26 cells away and 3 % faster): the caller tries a wider one, then the whole map (but for
    a flight level's plan: see :func:`planner.fm2.plan`)."""
    factor = FACTOR if min(w.shape) >= FACTOR_FROM_CELLS else 2
    found = _corridor(w, start_ijk, goal_ijk, cell_m, factor, slack, grow_cells)
    if found is None:
        return None
    mask, t_star = found
    blocked = occupied | ~mask
    if blocked[tuple(int(v) for v in start_ijk)] or blocked[tuple(int(v) for v in goal_ijk)]:
        return None
    t = travel_time(w, tuple(int(v) for v in goal_ijk), cell_m, blocked, order=order)
    t_start = t[tuple(int(v) for v in start_ijk)]
    if not np.isfinite(t_start):
        return None
    return t, blocked, bool(t_start <= (1.0 + slack) * t_star)


def touches_wall(points_ijk: np.ndarray, blocked: np.ndarray, occupied: np.ndarray) -> bool:
    """True when a path point has a cell within one cell (26-neighbourhood) that only the corridor
    blocks: the wall may have cut a better way off."""
    wall = blocked & ~occupied
    cells = np.unique(np.rint(points_ijk).astype(int), axis=0)
    hi = np.array(wall.shape) - 1
    for d in np.array(np.meshgrid([-1, 0, 1], [-1, 0, 1], [-1, 0, 1], indexing="ij")).reshape(3, -1).T:
        c = np.clip(cells + d, 0, hi)
        if wall[c[:, 0], c[:, 1], c[:, 2]].any():
            return True
    return False
