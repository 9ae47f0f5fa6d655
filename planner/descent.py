"""The gradient descent on an arrival-time map ``T`` (pure): FM²'s path, a route's or a cycle's partial path.

Sub-cell steps along the trilinearly interpolated unit gradients at the 8 corners of the cell around the
point; a discrete step to the lowest 26-neighbour where a step would enter an obstacle, leave the grid, or
stall. Compiled by numba (a cycle descends a hundred times, a few dozen steps each, where Python's own
arithmetic cost more than the march): each product and sum in the order numpy's array expressions make
them (central differences, the trilinear weights, their pairwise sum of eight), so the path does not depend
on how it is computed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from planner.errors import PlanningError


class DescentStuck(PlanningError):
    """The descent found no way down: the time map is not monotone (a second-order march can do that)."""


@dataclass(frozen=True)
class Blocked:
    """What :func:`descend` reads of a grid: the cells it must not enter (terrain, outside the corridor, the
    other vehicles and their keep-out)."""

    occupied: np.ndarray


_REACHED, _STUCK, _TOO_LONG = 0, 1, 2


@njit(cache=True, nogil=True)
def _corner_directions(t, b0, b1, b2, out):
    """Unit central-difference gradients of ``t`` at the 8 corners of the cell ``(b0, b1, b2)`` (its lowest
    corner) into ``out (3, 8)`` (x, y, z; the corners' ``(2, 2, 2)`` in C order), over the 4 x 4 x 4 block
    around it (indices clipped to the map); False where the block holds no finite value. Obstacles and
    unreached cells read as the block's highest time: they repel, never attract."""
    n0, n1, n2 = t.shape
    block = np.empty((4, 4, 4))
    top = -np.inf
    for a in range(4):
        i = min(max(b0 - 1 + a, 0), n0 - 1)
        for b in range(4):
            j = min(max(b1 - 1 + b, 0), n1 - 1)
            for c in range(4):
                k = min(max(b2 - 1 + c, 0), n2 - 1)
                v = t[i, j, k]
                block[a, b, c] = v
                if math.isfinite(v) and v > top:
                    top = v
    if top == -np.inf:
        return False
    for a in range(4):
        for b in range(4):
            for c in range(4):
                if not math.isfinite(block[a, b, c]):
                    block[a, b, c] = top
    q = 0
    for a in (1, 2):
        for b in (1, 2):
            for c in (1, 2):
                gx = (block[a + 1, b, c] - block[a - 1, b, c]) * 0.5
                gy = (block[a, b + 1, c] - block[a, b - 1, c]) * 0.5
                gz = (block[a, b, c + 1] - block[a, b, c - 1]) * 0.5
                # Interpolate directions, not raw gradients: |grad T| = 1 / W, so one slow corner (a darkened
                # cell next to the flight level, or one next to rock) would otherwise outweigh the seven
                # others and make the descent zig-zag across a narrow fast band.
                norm = math.sqrt(gx * gx + gy * gy + gz * gz)
                if norm == 0:
                    norm = 1.0
                out[0, q] = gx / norm
                out[1, q] = gy / norm
                out[2, q] = gz / norm
                q += 1
    return True


@njit(cache=True, nogil=True)
def _local_gradient(t, p0, p1, p2, corners, g):
    """Descent direction (up to scale) at index-space point ``p`` into ``g (3,)``: its cell's corner
    directions, trilinearly interpolated; False where the neighbourhood holds no finite value."""
    b0, b1, b2 = math.floor(p0), math.floor(p1), math.floor(p2)
    if not _corner_directions(t, b0, b1, b2, corners):
        return False
    f0, f1, f2 = p0 - b0, p1 - b1, p2 - b2
    wa0, wa1, wb0, wb1, wc0, wc1 = 1 - f0, f0, 1 - f1, f1, 1 - f2, f2
    w = ((wa0 * wb0) * wc0, (wa0 * wb0) * wc1, (wa0 * wb1) * wc0, (wa0 * wb1) * wc1,
         (wa1 * wb0) * wc0, (wa1 * wb0) * wc1, (wa1 * wb1) * wc0, (wa1 * wb1) * wc1)
    for axis in range(3):
        u = corners[axis]
        g[axis] = (((u[0] * w[0] + u[1] * w[1]) + (u[2] * w[2] + u[3] * w[3]))
                   + ((u[4] * w[4] + u[5] * w[5]) + (u[6] * w[6] + u[7] * w[7])))
    return True


@njit(cache=True, nogil=True)
def _descend(t, occupied, start, goal, step_cells, until_xy_cells, max_steps):
    """The descent loop (see :func:`descend`): ``(status, points (N, 3), count, stuck cell (3,))``."""
    n0, n1, n2 = t.shape
    g0, g1, g2 = goal[0], goal[1], goal[2]
    p0, p1, p2 = start[0], start[1], start[2]
    points = np.empty((2 * max_steps + 2, 3))
    points[0, 0], points[0, 1], points[0, 2] = p0, p1, p2
    count = 1
    s0, s1 = p0, p1
    best_t = t[int(np.rint(p0)), int(np.rint(p1)), int(np.rint(p2))]
    stalled = 0
    corners = np.empty((3, 8))
    g = np.empty(3)
    stuck = np.zeros(3, dtype=np.int64)
    reached = False
    for _ in range(max_steps):
        d0, d1, d2 = p0 - g0, p1 - g1, p2 - g2
        if math.sqrt(d0 * d0 + d1 * d1 + d2 * d2) <= 1.0:
            reached = True
            break
        moved = False
        if stalled < 8 and _local_gradient(t, p0, p1, p2, corners, g):
            norm = math.sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2])
            if norm > 0 and math.isfinite(norm):
                c0 = p0 - step_cells * g[0] / norm
                c1 = p1 - step_cells * g[1] / norm
                c2 = p2 - step_cells * g[2] / norm
                k0, k1, k2 = int(np.rint(c0)), int(np.rint(c1)), int(np.rint(c2))
                if (0 <= k0 < n0 and 0 <= k1 < n1 and 0 <= k2 < n2 and not occupied[k0, k1, k2]
                        and math.isfinite(t[k0, k1, k2])):
                    p0, p1, p2, moved = c0, c1, c2, True
        if not moved:
            h0, h1, h2 = np.rint(p0), np.rint(p1), np.rint(p2)
            if h0 != p0 or h1 != p1 or h2 != p2:
                points[count, 0], points[count, 1], points[count, 2] = h0, h1, h2  # to the cell's centre first
                count += 1
                p0, p1, p2 = h0, h1, h2
            if max(abs(h0 - g0), abs(h1 - g1), abs(h2 - g2)) <= 1:
                reached = True
                break  # beside the goal (whose face neighbours share its start-up time)
            i0, i1, i2 = int(h0), int(h1), int(h2)
            # the 26-neighbour of lowest time (the first of equals, in (-1, 0, 1)^3 order), if below the cell's
            best_v = np.inf
            b0 = b1 = b2 = -1
            for a in (-1, 0, 1):
                for b in (-1, 0, 1):
                    for c in (-1, 0, 1):
                        if a == 0 and b == 0 and c == 0:
                            continue
                        m0, m1, m2 = i0 + a, i1 + b, i2 + c
                        if 0 <= m0 < n0 and 0 <= m1 < n1 and 0 <= m2 < n2:
                            v = t[m0, m1, m2]
                            if b0 < 0 or v < best_v:
                                best_v, b0, b1, b2 = v, m0, m1, m2
            if b0 < 0 or not best_v < t[i0, i1, i2]:
                stuck[0], stuck[1], stuck[2] = i0, i1, i2
                return _STUCK, points, count, stuck
            p0, p1, p2 = float(b0), float(b1), float(b2)
        points[count, 0], points[count, 1], points[count, 2] = p0, p1, p2
        count += 1
        if until_xy_cells >= 0 and math.sqrt((p0 - s0) * (p0 - s0) + (p1 - s1) * (p1 - s1)) > until_xy_cells:
            return _REACHED, points, count, stuck
        tc = t[int(np.rint(p0)), int(np.rint(p1)), int(np.rint(p2))]
        if tc < best_t:
            best_t, stalled = tc, 0
        else:
            stalled += 1
    if not reached:
        return _TOO_LONG, points, count, stuck
    if points[count - 1, 0] != g0 or points[count - 1, 1] != g1 or points[count - 1, 2] != g2:
        points[count, 0], points[count, 1], points[count, 2] = g0, g1, g2
        count += 1
    return _REACHED, points, count, stuck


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
    n0, n1, n2 = t.shape
    max_steps = int(20 * t.size ** (1 / 3) / step_cells) + 10 * (n0 + n1 + n2)
    until = -1.0 if until_xy_cells is None else float(until_xy_cells)
    status, points, count, stuck = _descend(
        np.ascontiguousarray(t, dtype=np.float64), np.ascontiguousarray(grid.occupied, dtype=np.bool_),
        np.asarray(start_ijk, dtype=np.float64), np.asarray(goal_ijk, dtype=np.float64),
        float(step_cells), until, max_steps)
    if status == _STUCK:
        raise DescentStuck(f"gradient descent stuck at cell {tuple(int(v) for v in stuck)}: no lower neighbour")
    if status == _TOO_LONG:
        raise DescentStuck(f"gradient descent did not reach the goal in {max_steps} steps")
    return points[:count].copy()
