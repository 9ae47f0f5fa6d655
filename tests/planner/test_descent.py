"""The descent on a time map: a cycle's descent ends where the vehicle's flight of the cycle does."""

import numpy as np
import pytest

from planner.descent import Blocked, descend
from planner.eikonal import travel_time
from planner.grid import grid_from_heightmap


def _time_map(seed: int):
    """A time map over a rough 30 x 30 x 10 grid from a goal near one corner, and a start near the other."""
    rng = np.random.default_rng(seed)
    grid = grid_from_heightmap(rng.uniform(0.0, 45.0, (30, 30)), 15.0, 10)
    speed = rng.uniform(0.3, 1.0, grid.shape)
    goal = (3, 4, 6)
    start = np.array([26.0, 25.0, 6.0])
    occupied = grid.occupied.copy()
    occupied[goal] = occupied[tuple(start.astype(int))] = False
    return travel_time(speed, goal, 15.0, occupied, order=1), Blocked(occupied), start, np.array(goal, float)


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("until", [0.4, 2.0, 5.5])
def test_a_descent_cut_at_a_horizontal_reach_is_the_whole_descents_beginning(seed, until):
    """The points up to the first one farther than ``until`` from the start horizontally are the whole
    descent's, to the bit, and that point is the last."""
    t, blocked, start, goal = _time_map(seed)
    whole = descend(t, blocked, start, goal)
    cut = descend(t, blocked, start, goal, until_xy_cells=until)
    horizontal = np.linalg.norm(whole[:, :2] - start[:2], axis=1)
    first_out = int(np.flatnonzero(horizontal > until)[0])
    assert np.array_equal(cut, whole[:first_out + 1])


def test_a_descent_that_never_leaves_the_reach_runs_to_the_goal():
    t, blocked, start, goal = _time_map(0)
    whole = descend(t, blocked, start, goal)
    assert np.array_equal(descend(t, blocked, start, goal, until_xy_cells=1e6), whole)
    assert np.array_equal(whole[-1], goal)
