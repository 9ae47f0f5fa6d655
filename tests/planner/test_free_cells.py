"""The compiled nearest-free-cell search finds the cell a brute-force search over the whole map finds."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.free_cells import nearest_free_cell


def _brute_force(occupied, cell, taken, keep_from, radius, skip):
    """Every cell of the map judged: the smallest cube (Chebyshev radius) around the clamped cell holding a
    usable one, then the nearest of that cube's usable cells, the first in C order among equals."""
    shape = np.array(occupied.shape)
    c = np.clip(np.rint(np.asarray(cell, dtype=float)).astype(int), 0, shape - 1)
    ijk = np.indices(occupied.shape).reshape(3, -1).T  # C order
    usable = ~occupied.reshape(-1)
    for t in taken:
        usable &= ~np.all(ijk == t, axis=1)
    for q, o in enumerate(keep_from):
        if q != skip:
            usable &= np.sum((ijk - o) ** 2, axis=1) >= radius * radius
    if not usable.any():
        return None
    cheb = np.max(np.abs(ijk - c), axis=1)
    r = cheb[usable].min()
    inside = usable & (cheb == r)
    d2 = np.where(inside, np.sum((ijk - c) ** 2, axis=1), np.iinfo(np.int64).max)
    return ijk[int(np.argmin(d2))]


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 10**6))
def test_the_same_cell_as_a_search_of_the_whole_map(seed):
    rng = np.random.default_rng(seed)
    shape = tuple(int(v) for v in rng.integers(1, 12, 3))
    occupied = rng.random(shape) < rng.uniform(0.0, 0.9)
    cell = rng.uniform(-3.0, max(shape) + 3.0, 3)  # outside the map too: clamped
    taken = rng.integers(0, shape, (int(rng.integers(0, 6)), 3))
    keep_from = rng.integers(-2, np.array(shape) + 2, (int(rng.integers(0, 6)), 3))
    radius = float(rng.choice([0.0, 1.0, 1.5, 2.0, 3.2]))
    skip = int(rng.integers(-1, len(keep_from))) if len(keep_from) else -1
    got = nearest_free_cell(occupied, cell, taken, keep_from, radius, skip)
    want = _brute_force(occupied, cell, taken, keep_from, radius, skip)
    if want is None:
        assert got is None
    else:
        assert got is not None and tuple(got) == tuple(want)


def test_none_when_every_cell_is_occupied():
    assert nearest_free_cell(np.ones((3, 4, 2), dtype=bool), (1.0, 1.0, 1.0), np.empty((0, 3)), np.empty((0, 3)),
                             2.0) is None


def test_the_skipped_vehicle_does_not_keep_its_own_goal_away():
    occupied = np.zeros((9, 9, 3), dtype=bool)
    me = np.array([[4, 4, 1]])
    assert tuple(nearest_free_cell(occupied, (4, 4, 1), np.empty((0, 3)), me, 2.0, skip=0)) == (4, 4, 1)
    moved = nearest_free_cell(occupied, (4, 4, 1), np.empty((0, 3)), me, 2.0)
    assert np.sum((moved - me[0]) ** 2) >= 4
