"""scikit-fmm's first-order travel-time march, compiled by numba: every arrival time scikit-fmm's to the bit
(tests/planner/test_first_order_march.py checks it against scikit-fmm itself).

Why a port: a cycle of a hundred vehicles marches a hundred small windows (a few thousand cells each), and
scikit-fmm spends ~330 ns a cell in its C++ loop (integer divisions for every neighbour it looks up, a heap
with back-pointers) plus ~0.1 ms a call in its Python wrapper (masked arrays in and out).

Read from scikit-fmm 2025.6.23 (base_marcher.cpp, distance_marcher.cpp, travel_time_marcher.cpp), order 1,
no periodic axes: the same quadratic with the same operations in the same order, the cells of equal time
frozen together before any neighbour is updated. Which heap holds the narrow band does not change a time:
each batch is every narrow cell of the lowest time, and each update reads only the frozen cells, which are
the same whichever order a batch is taken in; so the queue here is an indexed binary heap (``where[cell]``
its place, a lowered time sifted up in place), over a map padded with one layer of masked cells (a
neighbour outside the map is a masked one to every rule of the march).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_FAR, _NARROW, _FROZEN, _MASK = 0, 1, 2, 3
_EPSILON = float(np.finfo(np.float64).eps)
_MAX_DOUBLE = float(np.finfo(np.float64).max)


@njit(cache=True, nogil=True)
def _sift_up(keys, cells, where, pos, key, cell):
    """Moves ``(key, cell)`` from ``pos`` toward the root while lower than its parent; ``where[cell]``
    follows the cell's place in the heap."""
    while pos > 0:
        parent = (pos - 1) >> 1
        if key < keys[parent]:
            keys[pos] = keys[parent]
            cells[pos] = cells[parent]
            where[cells[pos]] = pos
            pos = parent
        else:
            break
    keys[pos] = key
    cells[pos] = cell
    where[cell] = pos


@njit(cache=True, nogil=True)
def _sift_down(keys, cells, where, size, pos, key, cell):
    """Moves ``(key, cell)`` from ``pos`` toward the leaves while higher than its lower child."""
    while True:
        child = 2 * pos + 1
        if child >= size:
            break
        if child + 1 < size and keys[child + 1] < keys[child]:
            child += 1
        if keys[child] < key:
            keys[pos] = keys[child]
            cells[pos] = cells[child]
            where[cells[pos]] = pos
            pos = child
        else:
            break
    keys[pos] = key
    cells[pos] = cell
    where[cell] = pos


@njit(cache=True, nogil=True)
def _update(i, flag, t, speed, strides, idx2):
    """distance_marcher.cpp's updatePointOrderOne with travel_time_marcher.cpp's quadratic: cell ``i``'s time
    from its frozen face neighbours (the one of lower time on each axis)."""
    a = 0.0
    b = 0.0
    c = 0.0
    for dim in range(3):
        value = _MAX_DOUBLE
        s = strides[dim]
        n = i - s
        if flag[n] == _FROZEN and abs(t[n]) < abs(value):
            value = t[n]
        n = i + s
        if flag[n] == _FROZEN and abs(t[n]) < abs(value):
            value = t[n]
        if value < _MAX_DOUBLE:
            a += idx2[dim]
            b -= idx2[dim] * 2 * value
            c += idx2[dim] * (value * value)
    c -= 1 / (speed[i] * speed[i])
    det = b * b - 4 * a * c
    if det >= 0:
        return (-b + math.sqrt(det)) / 2.0 / a
    return -b / (2.0 * a)  # scikit-fmm's fallback when the quadratic has no root: its minimum


@njit(cache=True, nogil=True)
def _march_padded(speed, flag, source, strides, dx, narrow):
    """The march over a padded map (flat ``speed``, ``flag`` with the border and the blocked cells masked):
    the flat times, ``inf`` where not frozen, and how many cells were frozen at the start (0: no front)."""
    n = speed.size
    t = np.zeros(n)
    idx2 = np.empty(3)
    for dim in range(3):
        idx2[dim] = 1 / dx[dim] / dx[dim]
    # initializeFrozen: phi is -1 at the source and +1 elsewhere, so the cells beside its sign change are the
    # source and its free face neighbours, each at half a cell from the zero crossing on each axis it crosses
    front = np.empty(7, dtype=np.int64)
    nfront = 0
    for q in range(7):
        i = source
        if q > 0:
            i = source + (strides[(q - 1) // 2] if q % 2 else -strides[(q - 1) // 2])
        if flag[i] == _MASK:
            continue
        phi_i = -1.0 if i == source else 1.0
        dsum = 0.0
        borders = False
        for dim in range(3):
            ld = 0.0
            for k in (i - strides[dim], i + strides[dim]):
                if flag[k] == _MASK:
                    continue
                phi_k = -1.0 if k == source else 1.0
                if phi_i * phi_k < 0:
                    borders = True
                    d = dx[dim] * phi_i / (phi_i - phi_k)
                    if ld == 0 or ld > d:
                        ld = d
            if ld > 0:
                dsum += 1 / ld / ld
        if borders:
            dist = -math.sqrt(1 / dsum) if phi_i < 0 else math.sqrt(1 / dsum)
            t[i] = abs(dist / speed[i])
            front[nfront] = i
            nfront += 1
    for q in range(nfront):
        flag[front[q]] = _FROZEN
    if nfront == 0:
        return t, 0
    keys = np.empty(n)
    cells = np.empty(n, dtype=np.int64)
    where = np.empty(n, dtype=np.int64)
    size = 0
    # initalizeNarrow: every far cell beside the front enters the queue
    for q in range(nfront):
        for dim in range(3):
            for k in (front[q] - strides[dim], front[q] + strides[dim]):
                if flag[k] == _FAR:
                    flag[k] = _NARROW
                    d = _update(k, flag, t, speed, strides, idx2)
                    t[k] = d
                    size += 1
                    _sift_up(keys, cells, where, size - 1, abs(d), k)
    batch = np.empty(n, dtype=np.int64)
    while size > 0:
        value = keys[0]
        count = 0
        while size > 0 and (count == 0 or keys[0] == value):  # every narrow cell of the same time together
            cell = cells[0]
            size -= 1
            if size > 0:
                _sift_down(keys, cells, where, size, 0, keys[size], cells[size])
            if count == 0 and narrow != 0 and value > narrow:
                count = -1
                break
            flag[cell] = _FROZEN
            batch[count] = cell
            count += 1
        if count < 0:
            break
        for q in range(count):
            addr = batch[q]
            for dim in range(3):
                for k in (addr - strides[dim], addr + strides[dim]):
                    fk = flag[k]
                    if fk == _NARROW:
                        d = _update(k, flag, t, speed, strides, idx2)
                        if d != 0 and d != t[k]:
                            t[k] = d
                            pos = where[k]
                            if abs(d) < keys[pos]:
                                _sift_up(keys, cells, where, pos, abs(d), k)
                            else:
                                _sift_down(keys, cells, where, size, pos, abs(d), k)
                    elif fk == _FAR:
                        d = _update(k, flag, t, speed, strides, idx2)
                        if d != 0:
                            t[k] = d
                            flag[k] = _NARROW
                            size += 1
                            _sift_up(keys, cells, where, size - 1, abs(d), k)
    for i in range(n):
        if flag[i] != _FROZEN:
            t[i] = np.inf
    return t, nfront


def travel_time_first_order(speed: np.ndarray, source_ijk: tuple[int, int, int], cell_m: float,
                            blocked: np.ndarray, narrow_s: float = 0.0) -> np.ndarray:
    """First-order arrival times of a wave leaving cell ``source_ijk``: scikit-fmm's
    ``travel_time(phi, speed, dx=cell_m, order=1, narrow=narrow_s)`` with phi -1 at the source and +1
    elsewhere, masked where ``blocked``, to the bit. ``speed``: float ``(n0, n1, n2)``; ``blocked``: bool, the
    same shape. Returns float ``(n0, n1, n2)``, ``inf`` where blocked or never reached. Raises ValueError when
    no cell can start the front (the source blocked, or with no free face neighbour), as scikit-fmm does."""
    shape = speed.shape
    padded = tuple(s + 2 for s in shape)
    sp = np.ones(padded)
    sp[1:-1, 1:-1, 1:-1] = speed
    flag = np.full(padded, _MASK, dtype=np.int8)
    inner = flag[1:-1, 1:-1, 1:-1]
    inner[...] = _FAR
    inner[blocked | ~(speed >= _EPSILON)] = _MASK  # (a NaN speed too: never a time)
    strides = np.array([padded[1] * padded[2], padded[2], 1], dtype=np.int64)
    src = int(sum((int(v) + 1) * int(s) for v, s in zip(source_ijk, strides)))
    t, nfront = _march_padded(sp.ravel(), flag.ravel(), src, strides, np.full(3, float(cell_m)), float(narrow_s))
    if nfront == 0:
        raise ValueError(f"no free cell beside the source {tuple(source_ijk)}: nothing to march from")
    return t.reshape(padded)[1:-1, 1:-1, 1:-1].copy()
