"""The gradient descent on an arrival-time map ``T`` (pure): FM²'s path, a route's or a cycle's partial path.

Sub-cell steps along the trilinearly interpolated unit gradients at the 8 corners of the cell around the
point; a discrete step to the lowest 26-neighbour where a step would enter an obstacle, leave the grid, or
stall. The loop runs on plain floats (a partial path is a few dozen steps, where numpy's small arrays cost
more than the arithmetic); every product and sum is the one numpy's expressions make, in the same order,
so the path is the same to the bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planner.errors import PlanningError

_NEIGHBOURS = np.array([(a, b, c) for a in (-1, 0, 1) for b in (-1, 0, 1) for c in (-1, 0, 1) if (a, b, c) != (0, 0, 0)])

#: Maps up to this many cells get every cell's corner directions at once (a cycle's window: a few thousand
#: cells); larger ones (a route over a whole map) each cell's as the descent reaches it.
FIELD_CELLS = 1 << 18


class DescentStuck(PlanningError):
    """The descent found no way down: the time map is not monotone (a second-order march can do that)."""


@dataclass(frozen=True)
class Blocked:
    """What :func:`descend` reads of a grid: the cells it must not enter (terrain, outside the corridor, the
    other vehicles and their keep-out)."""

    occupied: np.ndarray


def _corner_directions(t: np.ndarray, base) -> tuple | None:
    """Unit central-difference gradients of ``t`` at the 8 corners of the cell at ``base``, as ``(gx / n,
    gy / n, gz / n)``, each 8 floats (the corners' ``(2, 2, 2)`` in C order); None where the neighbourhood
    holds no finite value. (Plain floats over the 4 x 4 x 4 block: the arithmetic of the array expressions
    ``(b[2:4] - b[0:2]) * 0.5`` and ``sqrt(gx * gx + gy * gy + gz * gz)``, at a fraction of their cost.)"""
    b0, b1, b2 = int(base[0]), int(base[1]), int(base[2])
    if b0 >= 1 and b1 >= 1 and b2 >= 1 and b0 + 3 <= t.shape[0] and b1 + 3 <= t.shape[1] and b2 + 3 <= t.shape[2]:
        block = t[b0 - 1:b0 + 3, b1 - 1:b1 + 3, b2 - 1:b2 + 3].tolist()
    else:
        idx = [np.clip(np.arange(b - 1, b + 3), 0, n - 1) for b, n in zip((b0, b1, b2), t.shape)]
        block = t[np.ix_(*idx)].tolist()
    finite = [v for plane in block for row in plane for v in row if math.isfinite(v)]
    if not finite:
        return None
    if len(finite) < 64:
        # Obstacles and unreached cells read as the block's highest time: they repel, never attract.
        top = max(finite)
        block = [[[v if math.isfinite(v) else top for v in row] for row in plane] for plane in block]
    ux, uy, uz = [], [], []
    for a in (1, 2):
        for b in (1, 2):
            for c in (1, 2):
                gx = (block[a + 1][b][c] - block[a - 1][b][c]) * 0.5
                gy = (block[a][b + 1][c] - block[a][b - 1][c]) * 0.5
                gz = (block[a][b][c + 1] - block[a][b][c - 1]) * 0.5
                # Interpolate directions, not raw gradients: |grad T| = 1 / W, so one slow corner (a darkened
                # cell next to the flight level, or one next to rock) would otherwise outweigh the seven
                # others and make the descent zig-zag across a narrow fast band.
                norm = math.sqrt(gx * gx + gy * gy + gz * gz) or 1.0
                ux.append(gx / norm)
                uy.append(gy / norm)
                uz.append(gz / norm)
    return ux, uy, uz


class _Corners:
    """Each cell's corner directions (:func:`_corner_directions`), kept as the descent reaches them. On a
    small map every cell's unit central differences come from one set of array expressions (the same
    elementwise arithmetic as a cell's own, so the same bits); a cell whose 8 corners have all six face
    neighbours finite, inside the map, reads them from there, where the cell-by-cell rule (non-finite
    neighbours read as the block's highest time) changes nothing."""

    def __init__(self, t: np.ndarray) -> None:
        self.t = t
        self.cache: dict[tuple[int, int, int], tuple | None] = {}
        self.field = None
        if t.size <= FIELD_CELLS and min(t.shape) >= 4:
            with np.errstate(invalid="ignore"):  # inf - inf where a neighbour is unreached: not valid there
                self.field = self._field(t)

    @staticmethod
    def _field(t: np.ndarray) -> tuple:
        """Every interior cell's unit central differences ``(ux, uy, uz)``, shape ``(nx - 2, ny - 2, nz - 2)``
        each, and which cells' 8 corners are all valid, ``(nx - 3, ny - 3, nz - 3)`` (both offset by one)."""
        fin = np.isfinite(t)
        gx = (t[2:, 1:-1, 1:-1] - t[:-2, 1:-1, 1:-1]) * 0.5  # at the interior cells, offset by one
        gy = (t[1:-1, 2:, 1:-1] - t[1:-1, :-2, 1:-1]) * 0.5
        gz = (t[1:-1, 1:-1, 2:] - t[1:-1, 1:-1, :-2]) * 0.5
        valid = (fin[2:, 1:-1, 1:-1] & fin[:-2, 1:-1, 1:-1] & fin[1:-1, 2:, 1:-1] & fin[1:-1, :-2, 1:-1]
                 & fin[1:-1, 1:-1, 2:] & fin[1:-1, 1:-1, :-2])
        norm = np.sqrt(gx * gx + gy * gy + gz * gz)
        norm[norm == 0] = 1.0
        # a cell's 8 corners (the interior cells base-1 .. base in these arrays) all valid
        block_ok = np.ones(tuple(n - 1 for n in valid.shape), dtype=bool)
        for a in (0, 1):
            for b in (0, 1):
                for c in (0, 1):
                    block_ok &= valid[a:valid.shape[0] - 1 + a, b:valid.shape[1] - 1 + b, c:valid.shape[2] - 1 + c]
        return gx / norm, gy / norm, gz / norm, block_ok

    def at(self, b0: int, b1: int, b2: int) -> tuple | None:
        """The corner directions of the cell at ``(b0, b1, b2)`` (its lowest corner)."""
        key = (b0, b1, b2)
        got = self.cache.get(key, False)
        if got is not False:
            return got
        f, t = self.field, self.t
        if (f is not None and b0 >= 1 and b1 >= 1 and b2 >= 1 and b0 + 3 <= t.shape[0] and b1 + 3 <= t.shape[1]
                and b2 + 3 <= t.shape[2] and f[3][b0 - 1, b1 - 1, b2 - 1]):
            got = tuple(u[b0 - 1:b0 + 1, b1 - 1:b1 + 1, b2 - 1:b2 + 1].ravel().tolist() for u in f[:3])
        else:
            got = _corner_directions(t, (b0, b1, b2))
        self.cache[key] = got
        return got


def _local_gradient(corners: _Corners, p0: float, p1: float, p2: float) -> tuple[float, float, float] | None:
    """Descent direction (up to scale) at index-space point ``p``: its cell's corner directions,
    trilinearly interpolated. None where the neighbourhood holds no finite value."""
    b0, b1, b2 = math.floor(p0), math.floor(p1), math.floor(p2)
    c = corners.at(b0, b1, b2)
    if c is None:
        return None
    f0, f1, f2 = p0 - b0, p1 - b1, p2 - b2
    wa, wb, wc = (1 - f0, f0), (1 - f1, f1), (1 - f2, f2)
    # the trilinear weights, products and sums in numpy's order (its pairwise sum of eight)
    w = [(wa[a] * wb[b]) * wc[k] for a in (0, 1) for b in (0, 1) for k in (0, 1)]
    out = []
    for u in c:
        q = [x * y for x, y in zip(u, w)]
        out.append(((q[0] + q[1]) + (q[2] + q[3])) + ((q[4] + q[5]) + (q[6] + q[7])))
    return out[0], out[1], out[2]


def _discrete_step(t: np.ndarray, cell: np.ndarray) -> np.ndarray | None:
    """The 26-neighbour of ``cell`` with the lowest arrival time, if lower than the cell's own."""
    nb = cell + _NEIGHBOURS
    ok = np.all((nb >= 0) & (nb < np.array(t.shape)), axis=1)
    nb = nb[ok]
    vals = t[nb[:, 0], nb[:, 1], nb[:, 2]]
    best = int(np.argmin(vals))
    if not vals[best] < t[tuple(cell)]:
        return None
    return nb[best]


def descend(t: np.ndarray, grid, start_ijk, goal_ijk, step_cells: float = 0.5,
            until_xy_cells: float | None = None) -> np.ndarray:
    """Gradient descent on ``t`` from the start to the goal; float ``(N, 3)`` index-space points.

    Sub-cell steps of ``step_cells`` (<= 0.5) along the trilinearly interpolated gradient. Guards:
    a step that would enter an obstacle or leave the grid, or a run of steps that does not lower
    the arrival time of the cell, is replaced by a discrete step to the lowest 26-neighbour, which
    always exists on a fast-marching time map and so always reaches the goal. ``grid``: anything with
    ``occupied`` (a :class:`planner.grid.Grid`, a :class:`Blocked`). With ``until_xy_cells``, the descent
    ends at its first point farther than that from the start horizontally (a cycle's partial path is
    flown that far only): the points up to there are the whole descent's.
    """
    if not 0 < step_cells <= 0.5:
        raise PlanningError(f"descent step must lie in (0, 0.5] cells, got {step_cells}")
    occupied = grid.occupied
    n0, n1, n2 = t.shape
    g0, g1, g2 = (float(v) for v in goal_ijk)
    p0, p1, p2 = (float(v) for v in start_ijk)
    points = [(p0, p1, p2)]
    s0, s1 = p0, p1
    best_t = t[round(p0), round(p1), round(p2)]  # round: half to even, as np.rint
    stalled = 0
    corners = _Corners(t)
    max_steps = int(20 * t.size ** (1 / 3) / step_cells) + 10 * (n0 + n1 + n2)
    for _ in range(max_steps):
        d0, d1, d2 = p0 - g0, p1 - g1, p2 - g2
        if math.sqrt(d0 * d0 + d1 * d1 + d2 * d2) <= 1.0:
            break
        g = _local_gradient(corners, p0, p1, p2)
        moved = False
        if g is not None and stalled < 8:
            norm = math.sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2])
            if norm > 0 and math.isfinite(norm):
                c0, c1, c2 = p0 - step_cells * g[0] / norm, p1 - step_cells * g[1] / norm, p2 - step_cells * g[2] / norm
                k0, k1, k2 = round(c0), round(c1), round(c2)
                if (0 <= k0 < n0 and 0 <= k1 < n1 and 0 <= k2 < n2 and not occupied[k0, k1, k2]
                        and math.isfinite(t[k0, k1, k2])):
                    p0, p1, p2, moved = c0, c1, c2, True
        if not moved:
            h0, h1, h2 = float(round(p0)), float(round(p1)), float(round(p2))
            if (h0, h1, h2) != (p0, p1, p2):
                points.append((h0, h1, h2))  # to the cell's centre first: every step stays short
                p0, p1, p2 = h0, h1, h2
            if max(abs(h0 - g0), abs(h1 - g1), abs(h2 - g2)) <= 1:
                break  # beside the goal (whose face neighbours share its start-up time)
            cell = _discrete_step(t, np.array([int(h0), int(h1), int(h2)]))
            if cell is None:
                raise DescentStuck(f"gradient descent stuck at cell {(int(h0), int(h1), int(h2))}: no lower neighbour")
            p0, p1, p2 = float(cell[0]), float(cell[1]), float(cell[2])
        points.append((p0, p1, p2))
        if until_xy_cells is not None and math.sqrt((p0 - s0) * (p0 - s0) + (p1 - s1) * (p1 - s1)) > until_xy_cells:
            return np.array(points)
        tc = t[round(p0), round(p1), round(p2)]
        if tc < best_t:
            best_t, stalled = tc, 0
        else:
            stalled += 1
    else:
        raise DescentStuck(f"gradient descent did not reach the goal in {max_steps} steps")
    if points[-1] != (g0, g1, g2):
        points.append((g0, g1, g2))
    return np.array(points)
