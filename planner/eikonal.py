"""The one place that solves Eikonal equations: scipy's exact distance transform, scikit-fmm's second-order
march and its first-order one compiled here (:mod:`planner.first_order_march`, the same times)."""

from __future__ import annotations

import numpy as np
import skfmm
from scipy import ndimage

from planner.first_order_march import travel_time_first_order


def distance_to_obstacles_m(occupied: np.ndarray, cell_m: float) -> np.ndarray:
    """Euclidean distance in metres from each cell centre to the nearest obstacle cell centre.

    ``occupied``: bool, any shape (here ``(nx, ny, nz)``). Obstacle cells get 0. A grid with no
    obstacle at all gets ``inf`` everywhere (nothing to keep away from).
    """
    if not occupied.any():
        return np.full(occupied.shape, np.inf)
    return ndimage.distance_transform_edt(~occupied, sampling=cell_m)


def travel_time(
    speed: np.ndarray,
    source_ijk: tuple[int, int, int],
    cell_m: float,
    blocked: np.ndarray,
    *,
    order: int = 2,
    narrow_s: float = 0.0,
) -> np.ndarray:
    """Arrival time (seconds per unit speed) of a wave leaving cell ``source_ijk`` over ``speed``.

    ``speed``: float, shape ``(nx, ny, nz)``, > 0 wherever ``blocked`` is False (zero speed
    cannot be given to an Eikonal solver, so obstacles are masked instead). ``narrow_s`` > 0 stops
    the march at that time (scikit-fmm's narrow band). Returns a float array of the same shape,
    ``inf`` at blocked cells and cells the wave never reaches.
    """
    if _isolated(blocked, source_ijk):
        # every neighbour of the source is an obstacle: no front to march (scikit-fmm refuses it)
        t = np.full(speed.shape, np.inf)
        t[source_ijk] = 0.0
        return t
    if order == 1:
        return travel_time_first_order(speed, source_ijk, cell_m, blocked, narrow_s)
    phi = np.ones(speed.shape)
    phi[source_ijk] = -1.0
    masked = np.ma.MaskedArray(phi, mask=blocked)
    safe_speed = np.where(blocked, 1.0, speed)
    t = skfmm.travel_time(masked, safe_speed, dx=cell_m, order=order, narrow=narrow_s)
    t = t.filled(np.inf) if isinstance(t, np.ma.MaskedArray) else np.asarray(t)
    t[np.isnan(t)] = np.inf
    return t


def _isolated(blocked: np.ndarray, cell: tuple[int, ...]) -> bool:
    """True when no face neighbour of ``cell`` inside the array is free."""
    for axis in range(blocked.ndim):
        for step in (-1, 1):
            n = list(cell)
            n[axis] += step
            if 0 <= n[axis] < blocked.shape[axis] and not blocked[tuple(n)]:
                return False
    return True
