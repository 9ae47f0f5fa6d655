"""The compiled first-order march gives scikit-fmm's arrival times to the bit, and its refusals."""

import numpy as np
import pytest
import skfmm
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.first_order_march import travel_time_first_order


def _skfmm_times(speed, source, cell_m, blocked, narrow_s=0.0):
    """scikit-fmm's own first-order march, phi -1 at the source, masked where blocked; inf where not reached."""
    phi = np.ones(speed.shape)
    phi[source] = -1.0
    t = skfmm.travel_time(np.ma.MaskedArray(phi, mask=blocked), np.where(blocked, 1.0, speed), dx=cell_m,
                          order=1, narrow=narrow_s)
    return t.filled(np.inf) if isinstance(t, np.ma.MaskedArray) else np.asarray(t)


def _case(seed: int):
    """A random map: shape 1-16 cells an axis, speeds in (0.05, 1] (rounded to tenths for every third seed,
    so equal times tie in the heap; all ones for every fifth), up to 40 % blocked, a free source."""
    rng = np.random.default_rng(seed)
    shape = tuple(int(v) for v in rng.integers(1, 17, 3))
    speed = rng.uniform(0.05, 1.0, shape)
    if seed % 3 == 0:
        speed = np.maximum(np.round(speed, 1), 0.1)
    if seed % 5 == 0:
        speed[:] = 1.0
    blocked = rng.random(shape) < rng.uniform(0.0, 0.4)
    source = tuple(int(rng.integers(0, s)) for s in shape)
    blocked[source] = False
    return speed, source, float(rng.choice([1.0, 2.5, 15.0])), blocked


@settings(max_examples=150, deadline=None)
@given(st.integers(0, 10**6))
def test_times_are_scikit_fmms_to_the_bit(seed):
    speed, source, cell_m, blocked = _case(seed)
    try:
        want = _skfmm_times(speed, source, cell_m, blocked)
    except ValueError:
        # scikit-fmm refuses a source with no free face neighbour: so does the port
        with pytest.raises(ValueError):
            travel_time_first_order(speed, source, cell_m, blocked)
        return
    got = travel_time_first_order(speed, source, cell_m, blocked)
    assert np.array_equal(got, want)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10**6), st.floats(0.5, 40.0))
def test_a_narrow_band_stops_where_scikit_fmms_does(seed, narrow_s):
    speed, source, cell_m, blocked = _case(seed)
    try:
        want = _skfmm_times(speed, source, cell_m, blocked, narrow_s)
    except ValueError:
        return
    assert np.array_equal(travel_time_first_order(speed, source, cell_m, blocked, narrow_s), want)


def test_a_window_of_a_cycle_is_marched_as_scikit_fmm_marches_it():
    """A cycle's window (30 x 30 x 8 cells, speeds of W's range, a few vehicles' keep-out blocked)."""
    rng = np.random.default_rng(3)
    speed = rng.uniform(0.2, 1.0, (30, 30, 8))
    blocked = rng.random(speed.shape) < 0.05
    blocked[15, 15, 4] = False
    assert np.array_equal(travel_time_first_order(speed, (15, 15, 4), 15.0, blocked),
                          _skfmm_times(speed, (15, 15, 4), 15.0, blocked))


def test_a_blocked_source_is_refused():
    speed = np.ones((4, 4, 4))
    blocked = np.zeros(speed.shape, dtype=bool)
    blocked[1, 1, 1] = True
    with pytest.raises(ValueError, match="nothing to march from"):
        travel_time_first_order(speed, (1, 1, 1), 1.0, blocked)
