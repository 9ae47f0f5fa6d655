"""The spread-out's clearance checks, compiled by numba: each vehicle's earliest clear start among those
placed before it (:func:`gcs.flight.spread_timed._earliest_start`, for every crossing height of every
vehicle), each wave's clear delay (:func:`gcs.flight.spread_waves.earliest_shift_s`) and the least distance
within each step. In numpy a hundred vehicles' spread-out took 106 s of checks on this project's machine.

The same arithmetic as the numpy they replaced (distances as ``numpy.linalg.norm``: the squares summed in
axis order), so the same starts to the bit; a start is given up at its first meeting instead of after
measuring every step of it."""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def _closest_in_step(a0, a1, a2, b0, b1, b2):
    """The least distance of a relative position moving straight from ``a`` to ``b``."""
    d0, d1, d2 = b0 - a0, b1 - a1, b2 - a2
    w = -(a0 * d0 + a1 * d1 + a2 * d2) / max(d0 * d0 + d1 * d1 + d2 * d2, 1e-12)
    w = min(max(w, 0.0), 1.0)
    c0, c1, c2 = a0 + w * d0, a1 + w * d1, a2 + w * d2
    return math.sqrt(c0 * c0 + c1 * c1 + c2 * c2)


@njit(cache=True, nogil=True)
def _meets(own, high_own, positions, high_others, low_m, need_m, checks_low, j0, hi):
    """Whether the vehicle leaving at step ``j0`` meets a placed one up to step ``hi`` (see
    :func:`first_clear_step`)."""
    n_own = len(own)
    m = positions.shape[1]
    for s in range(hi - j0):
        mine = own[min(s, n_own - 1)]
        mine_high = high_own[min(s, n_own - 1)]
        nxt = own[min(s + 1, n_own - 1)]
        nxt_high = high_own[min(s + 1, n_own - 1)]
        for q in range(m):
            r0 = positions[j0 + s, q, 0] - mine[0]
            r1 = positions[j0 + s, q, 1] - mine[1]
            r2 = positions[j0 + s, q, 2] - mine[2]
            both_high = high_others[j0 + s, q] and mine_high
            if both_high and math.sqrt(r0 * r0 + r1 * r1 + r2 * r2) < need_m:
                return True
            if checks_low and s + 1 < hi - j0:
                next_high = high_others[j0 + s + 1, q] and nxt_high
                if not (both_high and next_high):
                    b0 = positions[j0 + s + 1, q, 0] - nxt[0]
                    b1 = positions[j0 + s + 1, q, 1] - nxt[1]
                    b2 = positions[j0 + s + 1, q, 2] - nxt[2]
                    if _closest_in_step(r0, r1, r2, b0, b1, b2) < low_m[q]:
                        return True
    return False


@njit(cache=True, nogil=True)
def _first_clear_step(own, high_own, positions, high_others, low_m, need_m, checks_low, rest_clear_to, end_step):
    for j0 in range(0, end_step + 2):
        if j0 > rest_clear_to:
            return -1
        hi = max(j0 + len(own), end_step + 1)
        if hi > len(positions):
            return -1
        if not _meets(own, high_own, positions, high_others, low_m, need_m, checks_low, j0, hi):
            return j0
    return -1


@njit(cache=True, nogil=True)
def _closest_in_steps(rel):
    s, m = rel.shape[0], rel.shape[1]
    out = np.empty((max(s - 1, 0), m))
    for i in range(s - 1):
        for q in range(m):
            out[i, q] = _closest_in_step(rel[i, q, 0], rel[i, q, 1], rel[i, q, 2],
                                         rel[i + 1, q, 0], rel[i + 1, q, 1], rel[i + 1, q, 2])
    return out


def closest_in_steps(rel_enu: np.ndarray) -> np.ndarray:
    """``(S - 1, m)`` the least distance within each step, of relative positions ``(S, m, 3)`` at its
    ends, both vehicles moving straight between samples."""
    return _closest_in_steps(np.ascontiguousarray(rel_enu, dtype=np.float64))


@njit(cache=True, nogil=True)
def _wave_clear(theirs, theirs_high, mine, mine_high, first, n_steps, low_m, need_m):
    for i in range(n_steps):
        for a in range(mine.shape[1]):
            for b in range(theirs.shape[1]):
                r0 = theirs[i, b, 0] - mine[first + i, a, 0]
                r1 = theirs[i, b, 1] - mine[first + i, a, 1]
                r2 = theirs[i, b, 2] - mine[first + i, a, 2]
                both_high = theirs_high[i, b] and mine_high[first + i, a]
                if both_high and math.sqrt(r0 * r0 + r1 * r1 + r2 * r2) < need_m:
                    return False
                if i + 1 < n_steps:
                    if not (both_high and theirs_high[i + 1, b] and mine_high[first + i + 1, a]):
                        b0 = theirs[i + 1, b, 0] - mine[first + i + 1, a, 0]
                        b1 = theirs[i + 1, b, 1] - mine[first + i + 1, a, 1]
                        b2 = theirs[i + 1, b, 2] - mine[first + i + 1, a, 2]
                        if _closest_in_step(r0, r1, r2, b0, b1, b2) < low_m[a, b]:
                            return False
    return True


def wave_clear(theirs: np.ndarray, theirs_high: np.ndarray, mine: np.ndarray, mine_high: np.ndarray, first: int,
               n_steps: int, low_m: np.ndarray, need_m: float) -> bool:
    """Whether over steps 0 to ``n_steps - 1`` the wave's vehicles, at ``mine[first + i] (k, 3)`` at step
    ``i`` (``mine (S', k, 3)``, ``mine_high (S', k)``: above their hover heights), keep ``need_m`` from
    every vehicle at ``theirs[i] (m, 3)`` (``theirs_high (S, m)``) while both are high, and ``low_m (k,
    m)`` within each step while either is not, both moving straight."""
    return bool(_wave_clear(np.ascontiguousarray(theirs, dtype=np.float64), np.ascontiguousarray(theirs_high, dtype=np.bool_),
                            np.ascontiguousarray(mine, dtype=np.float64), np.ascontiguousarray(mine_high, dtype=np.bool_),
                            int(first), int(n_steps), np.ascontiguousarray(low_m, dtype=np.float64), float(need_m)))


def first_clear_step(own: np.ndarray, high_own: np.ndarray, positions: np.ndarray, high_others: np.ndarray,
                     low_m: np.ndarray, need_m: float, rest_clear_to: int, end_step: int) -> int | None:
    """The first step ``j0`` (0 to ``end_step + 1``) at which a vehicle leaving with its samples ``own (S,
    3)`` (ENU metres a step apart; then at rest at the last) and whether it is above its hover height
    ``high_own (S,)`` keeps, from step ``j0`` to ``max(j0 + S, end_step + 1)``, ``need_m`` from every
    placed vehicle (``positions (H, m, 3)``, ``high_others (H, m)``) while both are high, and ``low_m
    (m,)`` within each step while either is not (both moving straight); None when none does, a start
    after ``rest_clear_to`` (waiting at its hover point meets one by then) or one past the horizon ``H``
    ending the search."""
    got = _first_clear_step(np.ascontiguousarray(own, dtype=np.float64), np.ascontiguousarray(high_own, dtype=np.bool_),
                            np.ascontiguousarray(positions, dtype=np.float64),
                            np.ascontiguousarray(high_others, dtype=np.bool_),
                            np.ascontiguousarray(low_m, dtype=np.float64), float(need_m), bool(np.any(low_m > 0)),
                            int(rest_clear_to), int(end_step))
    return None if got < 0 else int(got)
