"""The compiled clearance checks of the spread-out answer as the numpy they replaced, to the bit."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs.flight.spread_clearance import closest_in_steps, first_clear_step, wave_clear


def _closest_numpy(rel):
    r0, dr = rel[:-1], np.diff(rel, axis=0)
    w = np.clip(-np.sum(r0 * dr, axis=2) / np.maximum(np.sum(dr * dr, axis=2), 1e-12), 0.0, 1.0)
    return np.linalg.norm(r0 + w[..., None] * dr, axis=2)


def _meets_numpy(theirs, theirs_high, mine, mine_high, low_m, need_m):
    """Every step measured at once: both high within ``need_m`` at a sample, or either low within ``low_m``
    between two."""
    rel = theirs[:, None, :, :] - mine[:, :, None, :]  # (S, k, m, 3)
    both_high = mine_high[:, :, None] & theirs_high[:, None, :]
    if np.any(both_high & (np.linalg.norm(rel, axis=3) < need_m)):
        return True
    low = ~(both_high[:-1] & both_high[1:])
    s, k, m = rel.shape[:3]
    closest = _closest_numpy(rel.reshape(s, k * m, 3)).reshape(s - 1, k, m)
    return bool(np.any(low & (closest < low_m[None])))


def _flights(rng, s, m, spread_m=30.0):
    """``m`` vehicles' random straight-ish flights over ``s`` steps, and whether each is high at each."""
    pos = np.cumsum(rng.normal(0.0, 2.0, (s, m, 3)), axis=0) + rng.uniform(-spread_m, spread_m, (1, m, 3))
    return pos, pos[:, :, 2] > rng.uniform(-5.0, 5.0)


@settings(max_examples=150, deadline=None)
@given(st.integers(0, 10**6))
def test_closest_in_steps_to_the_bit(seed):
    rng = np.random.default_rng(seed)
    rel = rng.normal(0.0, 10.0, (int(rng.integers(1, 30)), int(rng.integers(1, 6)), 3))
    if seed % 4 == 0:
        rel[1:] = rel[:1]  # at rest: no step to move along
    assert np.array_equal(closest_in_steps(rel), _closest_numpy(rel))


@settings(max_examples=150, deadline=None)
@given(st.integers(0, 10**6))
def test_first_clear_step_is_the_first_start_numpy_finds_clear(seed):
    rng = np.random.default_rng(seed)
    m, n_own, horizon = int(rng.integers(1, 6)), int(rng.integers(1, 25)), int(rng.integers(2, 80))
    positions, high_others = _flights(rng, horizon, m)
    own, high_own = _flights(rng, n_own, 1)
    own, high_own = own[:, 0], high_own[:, 0]
    low_m = rng.choice([0.0, 3.0, 5.0], m)
    need_m, end_step = float(rng.uniform(5.0, 30.0)), int(rng.integers(0, horizon))
    rest_clear_to = int(rng.integers(0, horizon + 1))
    want = None
    for j0 in range(end_step + 2):  # the search as it was written in numpy
        if j0 > rest_clear_to:
            break
        hi = max(j0 + n_own, end_step + 1)
        if hi > horizon:
            break
        idx = np.minimum(np.arange(hi - j0), n_own - 1)
        if not _meets_numpy(positions[j0:hi], high_others[j0:hi], own[idx][:, None], high_own[idx][:, None],
                            low_m[None], need_m):
            want = j0
            break
    assert first_clear_step(own, high_own, positions, high_others, low_m, need_m, rest_clear_to, end_step) == want


@settings(max_examples=150, deadline=None)
@given(st.integers(0, 10**6))
def test_wave_clear_as_numpy_over_every_step(seed):
    rng = np.random.default_rng(seed)
    k, m, s = int(rng.integers(1, 5)), int(rng.integers(1, 5)), int(rng.integers(2, 40))
    theirs, theirs_high = _flights(rng, s, m)
    first = int(rng.integers(0, 10))
    mine, mine_high = _flights(rng, first + s, k)
    n_steps = int(rng.integers(2, s + 1))
    low_m = rng.choice([0.0, 4.0, 8.0], (k, m))
    need_m = float(rng.uniform(5.0, 40.0))
    want = not _meets_numpy(theirs[:n_steps], theirs_high[:n_steps], mine[first:first + n_steps],
                            mine_high[first:first + n_steps], low_m, need_m)
    assert wave_clear(theirs, theirs_high, mine, mine_high, first, n_steps, low_m, need_m) is want
