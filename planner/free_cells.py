"""The free cell nearest a point (pure, compiled by numba): the search behind every partial goal of a cycle
(a hundred followers a cycle, each a few boxes of cells around its place in the shape)."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def _nearest_free(occupied, c0, c1, c2, taken, keep_from, skip, radius):
    """See :func:`nearest_free_cell`; ``skip``: the row of ``keep_from`` not to keep from (-1: none).
    Returns the cell, or (-1, -1, -1) when the map holds none."""
    n0, n1, n2 = occupied.shape
    r2 = radius * radius
    far = max(n0, max(n1, n2))
    near = np.empty(len(keep_from), dtype=np.int64)
    for r in range(far):
        l0, l1, l2 = max(c0 - r, 0), max(c1 - r, 0), max(c2 - r, 0)
        h0, h1, h2 = min(c0 + r + 1, n0), min(c1 + r + 1, n1), min(c2 + r + 1, n2)
        # the balls that reach into the box (centre within the radius of it)
        nn = 0
        for q in range(len(keep_from)):
            if q == skip:
                continue
            g2 = 0
            for axis, lo, hi in ((0, l0, h0), (1, l1, h1), (2, l2, h2)):
                v = keep_from[q, axis]
                gap = max(max(lo - v, v - (hi - 1)), 0)
                g2 += gap * gap
            if g2 < r2:
                near[nn] = q
                nn += 1
        best = -1
        b0 = b1 = b2 = -1
        for i in range(l0, h0):
            for j in range(l1, h1):
                for k in range(l2, h2):
                    if max(abs(i - c0), max(abs(j - c1), abs(k - c2))) < r:
                        continue  # in the last box already: blocked, or this search had ended
                    if occupied[i, j, k]:
                        continue
                    free = True
                    for q in range(len(taken)):
                        if taken[q, 0] == i and taken[q, 1] == j and taken[q, 2] == k:
                            free = False
                            break
                    if not free:
                        continue
                    for q in range(nn):
                        o = near[q]
                        di, dj, dk = i - keep_from[o, 0], j - keep_from[o, 1], k - keep_from[o, 2]
                        if di * di + dj * dj + dk * dk < r2:
                            free = False
                            break
                    if not free:
                        continue
                    d2 = (i - c0) * (i - c0) + (j - c1) * (j - c1) + (k - c2) * (k - c2)
                    if best < 0 or d2 < best:  # the first of equals in C order
                        best, b0, b1, b2 = d2, i, j, k
        if best >= 0:
            return b0, b1, b2
    return -1, -1, -1


def nearest_free_cell(occupied: np.ndarray, cell, taken: np.ndarray, keep_from: np.ndarray, radius: float,
                      skip: int = -1) -> np.ndarray | None:
    """``cell`` (index space, rounded half to even) clamped into ``occupied``'s map, then moved to the nearest
    cell (Euclidean; the first in C order among equals) of the smallest cube around it holding one that is
    not occupied, not in ``taken`` (cells ``(m, 3)``) and not closer than ``radius`` to any row of
    ``keep_from`` (cells ``(k, 3)``) but row ``skip``. ``occupied``: bool ``(n0, n1, n2)``. None when no
    cell of the map is such."""
    shape = np.array(occupied.shape)
    c = np.clip(np.rint(np.asarray(cell, dtype=float)).astype(np.int64), 0, shape - 1)
    got = _nearest_free(occupied, int(c[0]), int(c[1]), int(c[2]),
                        np.ascontiguousarray(np.asarray(taken, dtype=np.int64).reshape(-1, 3)),
                        np.ascontiguousarray(np.asarray(keep_from, dtype=np.int64).reshape(-1, 3)),
                        int(skip), float(radius))
    return None if got[0] < 0 else np.array(got, dtype=np.int64)
