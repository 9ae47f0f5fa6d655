"""The compiled nearest-other-vehicle distances are every cell's brute-force minimum, cut at ``half``."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import ndimage

from planner.nearest_vehicle import FAR_SQ, nearest_other_sq


def _brute_force(lo, hi, others):
    ijk = np.stack(np.meshgrid(*(np.arange(a, b) for a, b in zip(lo, hi)), indexing="ij"), axis=-1)
    return np.min(np.sum((ijk[..., None, :] - others) ** 2, axis=-1), axis=-1).astype(float)


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 10**6))
def test_each_cell_the_nearest_vehicles_squared_distance(seed):
    rng = np.random.default_rng(seed)
    lo = rng.integers(-5, 20, 3)
    hi = lo + rng.integers(1, 12, 3)
    heights = rng.integers(lo[2] - 4, hi[2] + 4, int(rng.integers(1, 4)))  # formations fly on a few heights
    m = int(rng.integers(1, 30))
    others = np.column_stack([rng.integers(lo[:2] - 10, hi[:2] + 10, (m, 2)), rng.choice(heights, m)])
    want = _brute_force(lo, hi, others)
    assert np.array_equal(nearest_other_sq(lo, hi, others, None), want)
    half = int(rng.integers(0, 12))
    assert np.array_equal(nearest_other_sq(lo, hi, others, half), np.where(want > half * half, FAR_SQ, want))


def test_the_squared_edt_of_the_vehicles_cells():
    rng = np.random.default_rng(7)
    others = rng.integers(0, 20, (15, 3))
    free = np.ones((20, 20, 20), dtype=bool)
    free[tuple(others.T)] = False
    edt_sq = np.rint(ndimage.distance_transform_edt(free) ** 2)
    lo, hi = np.array([3, 5, 0]), np.array([17, 20, 9])
    assert np.array_equal(nearest_other_sq(lo, hi, others, None), edt_sq[3:17, 5:20, 0:9])


def test_no_others_is_infinitely_far():
    got = nearest_other_sq(np.zeros(3, int), np.array([2, 3, 4]), np.empty((0, 3), int), 5)
    assert got.shape == (2, 3, 4) and np.isinf(got).all()
