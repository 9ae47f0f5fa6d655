import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.grid import Grid
from planner.metrics import level_stats, max_turn_rad_per_m, path_metrics


def flat(nz=12):
    occ = np.zeros((30, 5, nz), bool)
    occ[:, :, :2] = True  # Surface = 1 everywhere
    return Grid(occ, 10.0)


def test_straight_path_metrics():
    g = flat()
    p = np.array([[x, 2.0, 8.0] for x in np.arange(0, 20.25, 0.5)])
    m = path_metrics(g, p, level_cells=7)
    assert m.length_m == pytest.approx(200.0)
    assert m.max_turn_rad_per_m == pytest.approx(0.0, abs=1e-9)
    assert m.min_height_above_ground_m == pytest.approx((8.5 - 2) * 10)
    assert m.mean_cells_above_ground == pytest.approx(7.0)
    assert m.level.share_within_1 == 1.0 and m.level.worst_cells == pytest.approx(0.0)


def test_turn_rate_of_a_right_angle():
    pts = np.array([[0, 0, 0], [10, 0, 0], [10, 10, 0]], float)
    assert max_turn_rad_per_m(pts) == pytest.approx(np.pi / 2 / 10)


def test_level_stats_excludes_transitions_only():
    g = flat()
    # climbs from 2 cells above ground to the level 7, flies level, then is 3 cells off at the end.
    xs = np.arange(0, 26.0)
    z = np.where(xs < 5, 3 + xs, 8.0)
    z[-1] = 11
    p = np.stack([xs, np.full_like(xs, 2.0), z], axis=1)
    lv = level_stats(g, p, 7)
    assert lv.excluded_start_cells == pytest.approx(5) and lv.excluded_goal_cells == pytest.approx(3)
    assert lv.share_within_1 == 1.0
    assert lv.share_within_1_whole < 1.0


@settings(max_examples=150, deadline=None)
@given(st.integers(0, 120), st.integers(0, 2**32 - 1), st.floats(0.0, 1.0))
def test_the_closest_pair_by_k_d_tree_is_the_least_of_all_pairs(n, seed, share):
    """The watch's separation check (a k-d tree, not every pair): the same distance as the pairwise least,
    between two counted vehicles, for any number of vehicles, some at one spot."""
    from planner.metrics import closest_pair, least_separation, pairwise_distances

    rng = np.random.default_rng(seed)
    p = rng.uniform(-200, 200, (n, 3))
    if n > 3:
        p[1] = p[0]  # two at one spot
    counted = rng.random(n) < share
    d, a, b = closest_pair(p, counted)
    assert d == pytest.approx(float(least_separation(p, counted)), abs=1e-9) or (d == np.inf and counted.sum() < 2)
    if np.isfinite(d):
        assert a != b and counted[a] and counted[b] and pairwise_distances(p)[a, b] == pytest.approx(d)


def test_least_separation_in_chunks_is_the_same_as_at_once(monkeypatch):
    """Long flights of many vehicles are measured a few samples at a time (7000 samples of a hundred vehicles
    were 1.6 GB at once): the same least distances, counted or not, whatever the chunk."""
    import planner.metrics as metrics

    rng = np.random.default_rng(7)
    p = rng.uniform(0, 100, (5, 7, 12, 3))
    counted = rng.uniform(size=(5, 7, 12)) > 0.3
    whole = (metrics.least_separation(p), metrics.least_separation(p, counted))
    monkeypatch.setattr(metrics, "SEPARATION_CHUNK_PAIRS", 300)  # two samples a chunk
    chunked = (metrics.least_separation(p), metrics.least_separation(p, counted))
    for a, b in zip(whole, chunked):
        assert a.shape == (5, 7) and np.array_equal(a, b)
    brute = min(np.linalg.norm(p[2, 3, i] - p[2, 3, j]) for i in range(12) for j in range(i + 1, 12))
    assert chunked[0][2, 3] == pytest.approx(brute)
