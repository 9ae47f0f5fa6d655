import numpy as np
import pytest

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
