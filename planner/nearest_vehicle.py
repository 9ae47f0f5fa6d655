"""Squared distance from each cell of a window to the nearest other vehicle (pure, compiled by numba): what
every ``W_i`` and keep-out of a cycle is made of (integers, exact, as the EDT of the vehicles' cells)."""

from __future__ import annotations

import numpy as np
from numba import njit

#: A cell farther than ``half`` from every other vehicle (int32's largest, as the array it replaced held).
FAR_SQ = int(np.iinfo(np.int32).max)


@njit(cache=True, nogil=True)
def _nearest_sq(lo, hi, others, half):
    """``(hi - lo)`` float squared distances to the nearest row of ``others``, exact; where that is more than
    ``half`` squared, FAR_SQ (``half`` >= 0) or exact still (``half`` < 0).

    The vehicles of a formation sit on a few heights: the nearest of those at height ``l`` is a 2-D
    search over the window's columns, ``f_l(i, j)``, and each cell's is then the least of ``f_l(i, j) +
    (k - l)^2`` over the heights, not a search over every vehicle for every cell (the same integers)."""
    s0, s1, s2 = hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]
    heights = np.unique(others[:, 2])
    flat = np.full((len(heights), s0, s1), FAR_SQ, dtype=np.int64)
    dj = np.empty(s1, dtype=np.int64)
    for q in range(len(others)):
        o0, o1, o2 = others[q, 0], others[q, 1], others[q, 2]
        level = np.searchsorted(heights, o2)
        for j in range(s1):
            dj[j] = (lo[1] + j - o1) * (lo[1] + j - o1)
        for i in range(s0):
            di = (lo[0] + i - o0) * (lo[0] + i - o0)
            row = flat[level, i]
            for j in range(s1):
                d = di + dj[j]
                if d < row[j]:
                    row[j] = d
    best = np.full((s0, s1, s2), FAR_SQ, dtype=np.int64)
    for li in range(len(heights)):
        for k in range(s2):
            dk = (lo[2] + k - heights[li]) * (lo[2] + k - heights[li])
            for i in range(s0):
                for j in range(s1):
                    d = flat[li, i, j] + dk
                    if d < best[i, j, k]:
                        best[i, j, k] = d
    out = best.astype(np.float64)
    if half >= 0:
        h2 = half * half
        for i in range(s0):
            for j in range(s1):
                for k in range(s2):
                    if best[i, j, k] > h2:
                        out[i, j, k] = FAR_SQ
    return out


def nearest_other_sq(lo: np.ndarray, hi: np.ndarray, others: np.ndarray, half: int | None) -> np.ndarray:
    """Float ``tuple(hi - lo)``: over the window of cells ``lo`` to ``hi`` (exclusive; axes i, j, k), the
    squared distance in cells to the nearest row of ``others`` (vehicle cells ``(m, 3)``), ``inf`` without
    any. With ``half``, exact where the nearest is at most ``half`` away, :data:`FAR_SQ` elsewhere (a cost
    that does not depend on how far they are); without, exact everywhere."""
    lo = np.asarray(lo, dtype=np.int64)
    hi = np.asarray(hi, dtype=np.int64)
    if not len(others):
        return np.full(tuple(int(v) for v in hi - lo), np.inf)
    return _nearest_sq(lo, hi, np.ascontiguousarray(np.asarray(others, dtype=np.int64).reshape(-1, 3)),
                       -1 if half is None else int(half))
